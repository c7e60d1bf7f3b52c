"""MkDocs hooks: the README's sections as guide pages.

A guide page holds lines ``--8<-- "README.md:name"``; each becomes the README's text
between the markers ``<!-- --8<-- [start:name] -->`` and ``<!-- --8<-- [end:name] -->``
(the syntax of ``pymdownx.snippets``). The README links to the documentation's files from
the repository's top level (``docs/compare/...``): those links are rewritten relative to
the guide pages, which sit at the top of ``docs/``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

README = Path(__file__).resolve().parents[2] / "README.md"
#: A line that includes a README section.
_INCLUDE = re.compile(r'^--8<-- "README\.md:([a-z][-_0-9a-z]*)"[ \t]*$', re.M)
#: A Markdown link or image target that starts at the repository's ``docs/`` folder.
_DOCS_LINK = re.compile(r"\]\(docs/")


def readme_section(name: str, text: str | None = None) -> str:
    """The README's section ``name`` (between its start and end markers), its links to
    ``docs/`` made relative to the documentation's top level.

    Raises
    ------
    ValueError
        The README has no such section (so a stale page fails the build).
    """
    text = README.read_text(encoding="utf-8") if text is None else text
    start, end = f"<!-- --8<-- [start:{name}] -->", f"<!-- --8<-- [end:{name}] -->"
    if start not in text or end not in text:
        raise ValueError(f"README.md has no section {name!r} (markers {start!r} ... {end!r})")
    body = text.split(start, 1)[1].split(end, 1)[0]
    return _DOCS_LINK.sub("](", body.strip("\n")) + "\n"


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    """Expand the README includes of a page."""
    if '--8<-- "README.md:' not in markdown:
        return markdown
    if "/" in page.file.src_uri:
        raise ValueError(f"{page.file.src_uri}: README sections go on top-level pages only")
    text = README.read_text(encoding="utf-8")
    return _INCLUDE.sub(lambda m: readme_section(m.group(1), text), markdown)
