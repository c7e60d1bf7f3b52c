"""Griffe extensions for the API reference: Sphinx roles in docstrings as inline code, and
the constructors of the Rust classes.

fimrs's docstrings are numpydoc with Sphinx cross-reference roles (``:class:`fimrs.NMPC```);
mkdocstrings renders Markdown, where a role would print as written. This extension turns
each role into inline code of its target (``:class:`~fimrs.plant.Plant``` into ``Plant``,
as Sphinx shows it).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import griffe

#: ``:role:`target``` and ``:role:`~target```, the roles fimrs's docstrings use.
ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|data|mod|obj|exc|const):`(~?)([^`]+)`")


def _code(match: re.Match[str]) -> str:
    short, target = match.group(1), match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if short else target}`"


def convert(text: str) -> str:
    """The docstring ``text`` with every Sphinx role replaced by inline code."""
    return ROLE.sub(_code, text)


def _objects(obj: griffe.Object) -> Iterator[griffe.Object]:
    """``obj`` and every object it defines (aliases excluded)."""
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _objects(member)  # type: ignore[arg-type]


class SphinxRoles(griffe.Extension):
    """Replace Sphinx roles by inline code in every docstring of the package."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:  # noqa: D102
        for obj in _objects(pkg):
            if obj.docstring is not None:
                obj.docstring.value = convert(obj.docstring.value)


class NewAsInit(griffe.Extension):
    """Document a class constructed by ``__new__`` (pyo3 classes) by that signature.

    The Rust classes take their arguments in ``__new__``; their docstrings list them under
    Parameters. The class gets an ``__init__`` with ``__new__``'s parameters (without
    ``cls``), which ``merge_init_into_class`` shows as the class's signature.
    """

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:  # noqa: D102
        for obj in _objects(pkg):
            if obj.is_class and "__init__" not in obj.members and "__new__" in obj.members:
                _add_init(obj)  # type: ignore[arg-type]


def _add_init(cls: griffe.Class) -> None:
    new = cls.members["__new__"]
    if new.is_alias or not new.is_function:
        return
    params = [p for p in new.parameters if p.name != "cls"]  # type: ignore[union-attr]
    init = griffe.Function(
        "__init__",
        lineno=new.lineno,
        endlineno=new.endlineno,
        parameters=griffe.Parameters(
            griffe.Parameter("self", kind=griffe.ParameterKind.positional_or_keyword), *params
        ),
        returns="None",
    )
    cls.set_member("__init__", init)


class StubOverloads(griffe.Extension):
    """Document a function of a stub that has only ``@overload`` signatures.

    A stub has no implementation to hang the overloads on, so griffe keeps them aside; the
    last overload (the general signature, which carries the docstring) becomes the
    function, with every overload shown.
    """

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:  # noqa: D102
        for obj in _objects(pkg):
            pending = getattr(obj, "overloads", None)
            if not isinstance(pending, dict):
                continue
            for name, overloads in list(pending.items()):
                if overloads and name not in obj.members:
                    func = overloads[-1]
                    func.overloads = list(overloads)
                    obj.set_member(name, func)
                    del pending[name]
