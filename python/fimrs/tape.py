"""Read a casadi ``SX`` function into fimrs's Rust tape.

casadi lists the algorithm of an ``SX`` function as instructions (``n_instructions``,
``instruction_id``, ``instruction_input``, ``instruction_output``,
``instruction_constant``). :func:`from_casadi` hands that list to :class:`fimrs._core.Tape`,
which evaluates ``f``, its forward Jacobians and its vector-Jacobian product in Rust on the
same scalar types as the built-in models. An operation the tape does not implement is a
clear error here, naming it.

Examples
--------
>>> import casadi as ca
>>> from fimrs.tape import from_casadi
>>> x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p")
>>> tape = from_casadi(ca.Function("f", [x, u, p], [ca.vertcat(x[1], u * ca.sin(x[0]) / p)]))
>>> tape.eval([0.5, 0.0], [2.0], [4.0])
array([0.       , 0.2397128])
"""

from __future__ import annotations

from typing import Any

from fimrs._core import Tape
from fimrs.errors import fail

__all__ = ["from_casadi", "Tape"]


def _op_names(ca: Any) -> dict[int, str]:
    """casadi's operation codes → names without ``OP_``."""
    return {getattr(ca, n): n[3:] for n in dir(ca) if n.startswith("OP_")}


def _dense_vector_sizes(f: Any) -> tuple[tuple[int, int, int], int]:
    """Check three dense column-vector inputs and one dense column-vector output."""
    if f.n_in() != 3 or f.n_out() != 1:
        raise fail(
            "casadi function", "3 inputs (x, u, theta) and 1 output", f"{f.n_in()} and {f.n_out()}"
        )
    sizes = []
    for i in range(3):
        sp = f.sparsity_in(i)
        if sp.size2() != 1 or not sp.is_dense():
            raise fail(f"input {i} ({f.name_in(i)})", "a dense column vector", sp.dim())
        sizes.append(sp.size1())
    out = f.sparsity_out(0)
    if out.size2() != 1 or not out.is_dense():
        raise fail("output", "a dense column vector (use densify)", out.dim())
    return (sizes[0], sizes[1], sizes[2]), out.size1()


def from_casadi(f: Any) -> Tape:
    """The Rust tape of a casadi ``SX`` function ``y = f(x, u, theta)``.

    Parameters
    ----------
    f : casadi.Function
        An ``SX`` function with three dense column-vector inputs and one dense column-vector
        output (use ``casadi.densify`` on an output with structural zeros).

    Returns
    -------
    fimrs._core.Tape

    Raises
    ------
    fimrs.FimrsError
        ``f`` is not an ``SX`` function of that shape, or it uses an operation the tape does
        not implement (the message names it and lists the supported ones).
    """
    import casadi as ca

    if not isinstance(f, ca.Function) or not f.is_a("SXFunction"):
        raise fail("f", "a casadi SX Function", type(f).__name__)
    sizes, n_out = _dense_vector_sizes(f)
    names = _op_names(ca)
    instructions = []
    for k in range(f.n_instructions()):
        code = f.instruction_id(k)
        op = names.get(code, f"#{code}")
        const = float(f.instruction_constant(k)) if code == ca.OP_CONST else 0.0
        instructions.append(
            (op, list(f.instruction_input(k)), list(f.instruction_output(k)), const)
        )
    return Tape(sizes, n_out, instructions)
