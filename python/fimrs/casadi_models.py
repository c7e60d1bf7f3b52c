"""The fimrs models and their discretization written in casadi.

These are the *same* expressions as the Rust core (continuous dynamics, classic
RK4 with ``substeps`` substeps and zero-order-hold input, no quaternion
re-normalization inside a horizon), written symbolically so that casadi can
differentiate them. They serve as the automatic-differentiation oracle in the
tests, the baseline in the benchmarks, and the dynamics of the IPOPT reference
planner (:mod:`fimrs.reference`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from fimrs.models import ModelDescription

__all__ = [
    "CASADI_DYNAMICS",
    "casadi_dynamics",
    "casadi_rk4_step",
    "casadi_fim_increment",
    "quat_mul",
]


def quat_mul(p: Any, q: Any) -> Any:
    """Hamilton product ``p ⊗ q`` of scalar-last quaternions (casadi or numpy 4-vectors)."""
    px, py, pz, pw = p[0], p[1], p[2], p[3]
    qx, qy, qz, qw = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
        pw * qw - px * qx - py * qy - pz * qz,
    )


def _rotate(q: Any, v: Any) -> Any:
    """``q ⊗ (v, 0) ⊗ q*`` (``R(q) v`` for a unit ``q``, scaled by ``|q|²`` otherwise)."""
    qc = ca.vertcat(-q[0], -q[1], -q[2], q[3])
    return quat_mul(quat_mul(q, ca.vertcat(v, 0)), qc)[0:3]


def _sym_solve(s: Any, b: Any) -> Any:
    """``S⁻¹ b`` for a symmetric ``S`` given by ``[xx, yy, zz, xy, xz, yz]`` (adjugate)."""
    xx, yy, zz, xy, xz, yz = s
    adj = ca.vertcat(
        ca.horzcat(yy * zz - yz * yz, xz * yz - xy * zz, xy * yz - xz * yy),
        ca.horzcat(xz * yz - xy * zz, xx * zz - xz * xz, xy * xz - xx * yz),
        ca.horzcat(xy * yz - xz * yy, xy * xz - xx * yz, xx * yy - xy * xy),
    )
    det = xx * adj[0, 0] + xy * adj[0, 1] + xz * adj[0, 2]
    return ca.mtimes(adj, b) / det


def _rigid_body6_full(model: ModelDescription, x: Any, u: Any, th: Any) -> Any:
    """The full inertial parameters: Newton-Euler about the body origin (see
    :class:`fimrs.RigidBody6`)."""
    q, v, w = x[3:7], x[7:10], x[10:13]
    m, c = th[0], th[1:4]
    s = [th[i] for i in range(4, 10)]
    xx, yy, zz, xy, xz, yz = s
    i_c = ca.vertcat(ca.horzcat(xx, xy, xz), ca.horzcat(xy, yy, yz), ca.horzcat(xz, yz, zz))
    qd = 0.5 * quat_mul(q, ca.vertcat(w, 0))
    F = u[0:3]
    if model.force_frame == "body":
        Fb, Fw = F, _rotate(q, F)
    else:
        Fb, Fw = _rotate(ca.vertcat(-q[0], -q[1], -q[2], q[3]), F), F
    wd = _sym_solve(s, u[3:6] - ca.cross(c, Fb) - ca.cross(w, ca.mtimes(i_c, w)))
    a_rel = ca.cross(c, wd) - ca.cross(w, ca.cross(w, c))
    return ca.vertcat(v, qd, Fw / m + _rotate(q, a_rel), wd)


def _rigid_body6(model: ModelDescription, x: Any, u: Any, th: Any) -> Any:
    if getattr(model, "inertia", "principal") == "full":
        return _rigid_body6_full(model, x, u, th)
    q, v, w = x[3:7], x[7:10], x[10:13]
    m, inertia = th[0], th[1:4]
    qd = 0.5 * quat_mul(q, ca.vertcat(w, 0))
    F = u[0:3]
    if model.force_frame == "body":
        qc = ca.vertcat(-q[0], -q[1], -q[2], q[3])
        F = quat_mul(quat_mul(q, ca.vertcat(F, 0)), qc)[0:3]
    h = inertia * w
    wd = (u[3:6] - ca.cross(w, h)) / inertia
    return ca.vertcat(v, qd, F / m, wd)


def _planar3(model: ModelDescription, x: Any, u: Any, th: Any) -> Any:
    return ca.vertcat(x[3], x[4], x[5], u[0] / th[0], u[1] / th[0], u[2] / th[1])


#: The casadi twins of the built-in models, by model name: ``(model, x, u, theta) -> xdot``.
CASADI_DYNAMICS: dict[str, Callable[[ModelDescription, Any, Any, Any], Any]] = {
    "RigidBody6": _rigid_body6,
    "Planar3": _planar3,
}


def casadi_dynamics(model: ModelDescription) -> ca.Function:
    """Continuous dynamics ``f(x, u, theta)`` of a fimrs model as a casadi SX Function.

    Parameters
    ----------
    model : ModelDescription
        A model defined in casadi (a :class:`fimrs.CasadiModel`: its ``function``), or a
        built-in model with a casadi twin in :data:`CASADI_DYNAMICS` (by its ``name``; a
        RigidBody6's ``force_frame`` and ``inertia`` are honoured).

    Returns
    -------
    casadi.Function
        ``f(x, u, theta) -> xdot`` with column vectors of sizes ``nx, nu, ntheta``.

    Raises
    ------
    TypeError
        The model has neither a casadi ``function`` nor a twin.
    """
    own = getattr(model, "function", None)
    if isinstance(own, ca.Function):
        return own
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    th = ca.SX.sym("theta", model.ntheta)
    twin = CASADI_DYNAMICS.get(getattr(model, "name", None))  # type: ignore[arg-type]
    if twin is None:
        known = ", ".join(f"fimrs.{k}" for k in CASADI_DYNAMICS)
        raise TypeError(
            f"model: expected one of {known} or a fimrs.CasadiModel (a model with a casadi "
            f"`function`), got {type(model).__name__} {getattr(model, 'name', '')!r}"
        )
    xd = twin(model, x, u, th)
    return ca.Function("f", [x, u, th], [xd], ["x", "u", "theta"], ["xdot"])


def casadi_rk4_step(model: ModelDescription, dt: float, substeps: int = 1) -> ca.Function:
    """One RK4 interval of length ``dt`` with ``substeps`` substeps, as a casadi SX Function.

    Parameters
    ----------
    model : ModelDescription
        As for :func:`casadi_dynamics`.
    dt : float
        Interval length in seconds.
    substeps : int
        RK4 substeps per interval (input held constant).

    Returns
    -------
    casadi.Function
        ``F(x, u, theta) -> x_next``; exactly the map ``model.rollout`` differentiates.
    """
    f = casadi_dynamics(model)
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    th = ca.SX.sym("theta", model.ntheta)
    h = dt / substeps
    xs = x
    for _ in range(substeps):
        k1 = f(xs, u, th)
        k2 = f(xs + 0.5 * h * k1, u, th)
        k3 = f(xs + 0.5 * h * k2, u, th)
        k4 = f(xs + h * k3, u, th)
        xs = xs + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4", [x, u, th], [xs], ["x", "u", "theta"], ["x_next"])


def casadi_fim_increment(model: ModelDescription, phi: Any, sigma_inv: Any) -> Any:
    """``φᵀ Cᵀ Σ⁻¹ C φ`` for a (symbolic) sensitivity ``φ`` of shape ``(nx, ntheta)``."""
    cphi = phi[model.measured, :]
    return ca.mtimes([cphi.T, sigma_inv, cphi])
