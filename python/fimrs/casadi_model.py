"""Your own robot: continuous dynamics written in casadi, run by every Rust kernel.

:class:`CasadiModel` turns casadi ``SX`` symbols ``x, u, theta`` and an expression
``xdot = f(x, u, theta)`` into a fimrs model. casadi's instruction list of ``f`` is read
into the Rust tape (:func:`fimrs.tape.from_casadi`), and the model runs it through the
same kernels as the built-in models: RK4 with the exact derivatives of the discrete map,
the parameter sensitivities, the Fisher information and the exact gradient of the
information cost, the UKF and the NMPC. The model also describes itself (which states are
measured, angles, positions, a quaternion; which parameters must be positive), which is all
that the planner, the error state, the scenarios and the plots read.

casadi is imported when this module is imported, not when :mod:`fimrs` is imported.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca

from fimrs._core import TapeModel
from fimrs.errors import fail
from fimrs.tape import from_casadi

__all__ = ["CasadiModel"]

#: Sizes the Rust kernels accept: states, inputs, parameters, and the number of
#: directions of their forward derivatives (the states ``f`` depends on, plus every input
#: and parameter).
MAX_NX, MAX_NU, MAX_NTHETA, MAX_DIRECTIONS = 32, 32, 16, 64

_DESCRIPTION = (
    "measured",
    "quaternion",
    "angles",
    "positions",
    "positive",
    "constraints",
    "name",
    "state_names",
    "input_names",
    "param_names",
)


# --------------------------------------------------------------------------- validation


def _function_name(name: str) -> str:
    """A valid casadi Function name from a model name (any text): letters, digits and
    single underscores, starting with a letter."""
    import re

    body = re.sub(r"_+", "_", re.sub(r"[^0-9A-Za-z]", "_", name)).strip("_")
    return f"f_{body}" if body else "f"


def _symbols(v: Any, what: str, *, max_size: int) -> list[Any]:
    """The scalar symbols of a column vector of pure ``SX`` symbols."""
    if not isinstance(v, ca.SX):
        raise fail(what, "a casadi SX column vector of symbols (casadi.SX.sym)", type(v).__name__)
    if v.size2() != 1 or v.size1() < 1:
        raise fail(what, "a column vector of shape (n, 1) with n >= 1", f"shape {v.shape}")
    if v.size1() > max_size:
        raise fail(what, f"at most {max_size} elements", v.size1())
    if not v.is_valid_input():
        raise fail(
            what,
            "purely symbolic entries (casadi.SX.sym, or a vertcat of scalar symbols)",
            f"an expression {v}",
        )
    return [v[i] for i in range(v.size1())]


def _check_distinct(groups: Sequence[tuple[str, list[Any]]]) -> None:
    seen: dict[int, str] = {}
    for what, syms in groups:
        for i, s in enumerate(syms):
            key = s.element_hash()
            if key in seen:
                raise fail(
                    f"{what}[{i}] ({s.name()})",
                    "a symbol that appears once among x, u and theta",
                    f"the symbol of {seen[key]} again",
                )
            seen[key] = f"{what}[{i}]"


def _xdot(xdot: Any, nx: int) -> Any:
    if isinstance(xdot, list | tuple):
        xdot = ca.vertcat(*xdot)
    if isinstance(xdot, ca.DM | float | int):
        xdot = ca.SX(xdot)
    if not isinstance(xdot, ca.SX):
        raise fail("xdot", "a casadi SX expression", type(xdot).__name__)
    if xdot.shape != (nx, 1):
        raise fail("xdot", f"shape ({nx}, 1) (one derivative per state)", f"shape {xdot.shape}")
    return xdot


def _check_free_symbols(xdot: Any, known: Sequence[Any]) -> None:
    keys = {s.element_hash() for s in known}
    free = [s.name() for s in ca.symvar(xdot) if s.element_hash() not in keys]
    if free:
        raise fail(
            "xdot",
            "an expression of x, u and theta only",
            f"the free symbol{'s' if len(free) > 1 else ''} {', '.join(free)}",
        )


def _check_directions(xdot: Any, x: Any, nu: int, ntheta: int) -> None:
    used = sorted(set(ca.jacobian_sparsity(xdot, x).get_col()))
    n = len(used) + nu + ntheta
    if n > MAX_DIRECTIONS:
        raise fail(
            "model size",
            f"at most {MAX_DIRECTIONS} derivative directions (states that xdot depends on "
            "+ inputs + parameters)",
            f"{len(used)} + {nu} + {ntheta} = {n}",
        )


def _index(v: Any, what: str, n: int, size: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < n:
        raise fail(what, f"an index in [0, {n}) ({size})", repr(v))
    return int(v)


def _indices(v: Any, what: str, n: int, size: str) -> list[int]:
    if isinstance(v, str | bytes) or not isinstance(v, Sequence):
        try:
            v = list(v)
        except TypeError:
            raise fail(what, "a list of indices", type(v).__name__) from None
    out = [_index(i, f"{what}[{k}]", n, size) for k, i in enumerate(v)]
    dup = sorted({i for i in out if out.count(i) > 1})
    if dup:
        raise fail(what, "distinct indices", f"{dup[0]} more than once in {out}")
    return out


def _names(v: Any, what: str, default: list[str]) -> list[str]:
    if v is None:
        return default
    if isinstance(v, str) or not isinstance(v, Sequence):
        raise fail(what, f"a list of {len(default)} strings", type(v).__name__)
    names = list(v)
    if len(names) != len(default) or not all(isinstance(s, str) for s in names):
        raise fail(what, f"{len(default)} strings", names)
    return names


def _constraints(v: Any, ntheta: int) -> list[tuple[str, list[float]]]:
    out = []
    for k, item in enumerate(v):
        where = f"constraints[{k}]"
        if not isinstance(item, Sequence) or isinstance(item, str) or len(item) != 2:
            raise fail(where, "a pair (name, a) meaning a @ theta >= 0", repr(item))
        name, a = item
        if not isinstance(name, str):
            raise fail(f"{where} name", "a string", repr(name))
        try:
            coef = [float(c) for c in a]
        except (TypeError, ValueError):
            raise fail(f"{where} ({name})", f"{ntheta} coefficients", repr(a)) from None
        if len(coef) != ntheta:
            raise fail(f"{where} ({name})", f"{ntheta} coefficients", len(coef))
        out.append((name, coef))
    return out


def _description(
    nx: int,
    nu: int,
    ntheta: int,
    *,
    measured: Any,
    quaternion: Any,
    angles: Any,
    positions: Any,
    positive: Any,
    constraints: Any,
    name: Any,
    state_names: Any,
    input_names: Any,
    param_names: Any,
    defaults: tuple[list[str], list[str], list[str]],
) -> dict[str, Any]:
    """The checked description keywords of :class:`fimrs._core.TapeModel`."""
    size = f"nx = {nx}"
    meas = _indices(measured, "measured", nx, size)
    if not meas:
        raise fail("measured", "at least one measured state", meas)
    q = None
    if quaternion is not None:
        q = _index(quaternion, "quaternion", nx - 3, f"four states from it, nx = {nx}")
    ang = _indices(angles, "angles", nx, size)
    pos = _indices(positions, "positions", nx, size)
    pose = {"angles": ang, "positions": pos}
    if q is not None:
        pose["quaternion"] = list(range(q, q + 4))
    seen: dict[int, str] = {i: "measured" for i in meas}
    for what, idx in pose.items():
        for i in idx:
            if i in seen:
                raise fail(what, f"states that are not also {seen[i]}", f"state {i} in both")
            seen[i] = what
    pos_th = (
        None if positive is None else _indices(positive, "positive", ntheta, f"ntheta = {ntheta}")
    )
    if not isinstance(name, str) or not name:
        raise fail("name", "a non-empty string", repr(name))
    sx, su, st = defaults
    return {
        "measured": meas,
        "quaternion": q,
        "angles": ang,
        "positions": pos,
        "positive": pos_th,
        "constraints": _constraints(constraints, ntheta),
        "name": name,
        "state_names": _names(state_names, "state_names", sx),
        "input_names": _names(input_names, "input_names", su),
        "param_names": _names(param_names, "param_names", st),
    }


# --------------------------------------------------------------------------- the model


class CasadiModel(TapeModel):
    """A fimrs model whose continuous dynamics are a casadi ``SX`` expression.

    ``xdot = f(x, u, theta)`` is read into the Rust tape once; integration (RK4 with the
    exact derivatives of the discrete map), sensitivities, Fisher information, the UKF and
    the NMPC then run it in Rust exactly as they run the built-in models.

    Parameters
    ----------
    x, u, theta : casadi.SX
        Column vectors of pure symbols (``casadi.SX.sym("x", 6)``, or a ``vertcat`` of
        scalar symbols): the state, the input and the uncertain parameters. Every symbol
        appears once among the three.
    xdot : casadi.SX
        The state derivative, shape ``(nx, 1)``, an expression of ``x``, ``u`` and
        ``theta`` only, with the operations of :func:`fimrs.tape.from_casadi`.
    measured : sequence of int
        The measured states (the velocities, one linear velocity per position axis first,
        then the angular velocities); the others are the pose, which the UKF is given.
    quaternion : int, optional
        Index of a unit quaternion ``(x, y, z, w)`` in the state (four states from it).
    angles : sequence of int
        Angle states (their error wraps at ±π).
    positions : sequence of int
        Position states (the goal region's position error, keep-out zones).
    positive : sequence of int, optional
        Parameters that must be positive (the UKF estimates their logarithm); None means
        every parameter. The others may take either sign and are estimated as they are.
    constraints : sequence of (str, sequence of float)
        Linear constraints ``a @ theta >= 0`` that every physical parameter vector meets,
        as ``(name, a)``.
    name : str
        The model's name.
    state_names, input_names, param_names : sequence of str, optional
        Names of the entries; by default the casadi names of the symbols.

    Raises
    ------
    fimrs.FimrsError
        A symbol vector that is not a column of pure, distinct ``SX`` symbols; ``xdot`` of
        the wrong shape or with free symbols (named); an index out of range or repeated;
        an operation the tape does not implement (named); a model beyond the kernels'
        sizes (``nx <= 32``, ``nu <= 32``, ``ntheta <= 16``, at most 64 derivative
        directions: states that ``xdot`` depends on + inputs + parameters).

    See Also
    --------
    fimrs.tape.from_casadi : the tape of a casadi function.
    fimrs.models.ModelDescription : the attributes fimrs reads of a model.

    Notes
    -----
    The model pickles (also into worker processes) as its serialized casadi function and
    its description, and is rebuilt from them; the tape is read again from the function.

    Examples
    --------
    A planar free flyer with forces in the inertial frame (the built-in
    :class:`fimrs.Planar3`, written in casadi):

    >>> import casadi as ca
    >>> import fimrs
    >>> px, py, psi, vx, vy, wz = (ca.SX.sym(n) for n in ("px", "py", "psi", "vx", "vy", "wz"))
    >>> x = ca.vertcat(px, py, psi, vx, vy, wz)
    >>> u, theta = ca.SX.sym("u", 3), ca.SX.sym("theta", 2)
    >>> xdot = ca.vertcat(vx, vy, wz, u[0] / theta[0], u[1] / theta[0], u[2] / theta[1])
    >>> model = fimrs.CasadiModel(
    ...     x, u, theta, xdot, measured=[3, 4, 5], angles=[2], positions=[0, 1],
    ...     param_names=["m", "Izz"], name="MyPlanar")
    >>> model.state_names
    ['px', 'py', 'psi', 'vx', 'vy', 'wz']
    >>> model.f([0, 0, 0, 1, 0, 0], [2.0, 0, 0], [4.0, 1.0])
    array([1. , 0. , 0. , 0.5, 0. , 0. ])
    >>> r = model.rollout([0, 0, 0, 0, 0, 0], [[1.0, 0, 0.1]] * 5, [4.0, 1.0], dt=0.5)
    >>> r.phi.shape
    (6, 6, 2)
    """

    def __new__(
        cls,
        x: Any,
        u: Any,
        theta: Any,
        xdot: Any,
        *,
        measured: Sequence[int],
        quaternion: int | None = None,
        angles: Sequence[int] = (),
        positions: Sequence[int] = (),
        positive: Sequence[int] | None = None,
        constraints: Sequence[tuple[str, Sequence[float]]] = (),
        name: str = "CasadiModel",
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        param_names: Sequence[str] | None = None,
    ) -> CasadiModel:
        sx = _symbols(x, "x", max_size=MAX_NX)
        su = _symbols(u, "u", max_size=MAX_NU)
        st = _symbols(theta, "theta", max_size=MAX_NTHETA)
        _check_distinct((("x", sx), ("u", su), ("theta", st)))
        nx, nu, nth = len(sx), len(su), len(st)
        xdot = _xdot(xdot, nx)
        _check_free_symbols(xdot, sx + su + st)
        _check_directions(xdot, x, nu, nth)
        desc = _description(
            nx,
            nu,
            nth,
            measured=measured,
            quaternion=quaternion,
            angles=angles,
            positions=positions,
            positive=positive,
            constraints=constraints,
            name=name,
            state_names=state_names,
            input_names=input_names,
            param_names=param_names,
            defaults=tuple([s.name() for s in v] for v in (sx, su, st)),  # type: ignore[arg-type]
        )
        f = ca.Function(
            _function_name(desc["name"]),
            [x, u, theta],
            [ca.densify(xdot)],
            ["x", "u", "theta"],
            ["xdot"],
        )
        return cls._from_function(f, desc)

    @classmethod
    def _from_function(cls, f: Any, desc: dict[str, Any]) -> CasadiModel:
        """The model of an already checked casadi function and description."""
        self = super().__new__(
            cls,
            from_casadi(f),
            desc["measured"],
            desc["quaternion"],
            desc["angles"],
            desc["positions"],
            desc["positive"],
            desc["constraints"],
            desc["name"],
            desc["state_names"],
            desc["input_names"],
            desc["param_names"],
        )
        self._function = f
        return self

    @property
    def function(self) -> ca.Function:
        """The continuous dynamics as a casadi ``SX`` Function.

        ``f(x, u, theta) -> xdot`` with inputs named ``x``, ``u``, ``theta`` and the output
        ``xdot`` (dense); the function the tape was read from. The casadi/IPOPT reference
        planner (:mod:`fimrs.reference`) integrates it.

        Returns
        -------
        casadi.Function
        """
        return self._function

    def _describe(self) -> dict[str, Any]:
        return {
            "measured": list(self.measured),
            "quaternion": self.quaternion,
            "angles": list(self.angles),
            "positions": list(self.positions),
            "positive": list(self.positive),
            "constraints": [(n, list(a)) for n, a in self.constraints],
            "name": self.name,
            "state_names": list(self.state_names),
            "input_names": list(self.input_names),
            "param_names": list(self.param_names),
        }

    def __reduce__(self) -> tuple[Any, ...]:
        state = {k: v for k, v in self.__dict__.items() if k != "_function"}
        return (_rebuild, (type(self), self._function.serialize(), self._describe()), state or None)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(name={self.name!r}, nx={self.nx}, nu={self.nu}, "
            f"ntheta={self.ntheta}, measured={list(self.measured)})"
        )


def _rebuild(cls: type, serialized: str, desc: dict[str, Any]) -> CasadiModel:
    """Unpickle a :class:`CasadiModel` (or a subclass) from its serialized casadi function."""
    return cls._from_function(ca.Function.deserialize(serialized), dict(desc))
