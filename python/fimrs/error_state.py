"""Error to the goal and the error-state (tangent) coordinates of the QP.

The tracking cost is written on the error ``e`` to the goal. The map reads the model's
description (:mod:`fimrs.models`): the unit quaternion ``x[q:q+4]`` (if ``quaternion`` is
not None) gives a three-component attitude error, the states in ``angles`` a wrapped
difference ``wrap(a) = atan2(sin a, cos a)``, every other state a plain difference, so
``e`` has ``nx − 1`` entries with a quaternion and ``nx`` without. For the built-ins:

* RigidBody6 (12 values): ``[r − r_g, e_q, v − v_g, ω − ω_g]``. With the error quaternion
  ``q_e = s·(q_g* ⊗ q)``, ``s = ±1`` chosen so that its scalar part is ``>= 0``, the
  attitude error ``e_q`` is

  - ``"rotvec"`` (default): the rotation vector ``Log(q_e) = θ a``, angle ``θ ∈ [0, π]``
    about the unit axis ``a``, so ``|e_q|² = θ²`` is the squared geodesic distance on
    SO(3); or
  - ``"quaternion"``: the vector part ``vec(q_e) = sin(θ/2) a``.

  The vector part saturates: ``|vec(q_e)|² = sin²(θ/2)`` is flat near 180°, and its
  Jacobian ``½(w I + [v]×)`` nearly vanishes there, so a Gauss-Newton step from a large
  attitude error asks for several turns and a plan that has spun up pays little for
  continuing round the long way through the quaternion sign. The rotation vector's
  Jacobian ``J_r⁻¹(e_q)`` (the inverse right Jacobian of SO(3)) is well conditioned up to
  180° and a full turn costs up to ``π²`` per node, so neither happens;
* Planar3 (6 values): ``[px, py, wrap(ψ − ψ_g), vx, vy, ωz]`` minus the goal.

The QP uses error-state coordinates ``δx`` (the same layout, so the quaternion needs no
unit-norm constraint): the attitude is perturbed on the right, ``q = q_k ⊗ (δϑ/2, 1)``
to first order, i.e. ``δq = G(q_k) δϑ`` with ``G(q) = ½ L(q)[:, :3]``.
:func:`tangent_dynamics` maps the rollout's ``A_k``, ``B_k`` to these coordinates and
:func:`error_jacobian` gives ``∂e/∂δx``. A state without a quaternion is its own error
state.

All functions are vectorized over a trajectory of shape ``(n, nx)``.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from fimrs import models
from fimrs.errors import fail
from fimrs.models import ModelDescription

__all__ = [
    "ATTITUDE_ERRORS",
    "error_dim",
    "position_indices",
    "default_goal",
    "quat_left",
    "tangent_index",
    "error",
    "error_jacobian",
    "error_quaternion_scalar",
    "check_attitude_error",
    "tangent_dynamics",
    "tangent_difference",
]

#: The attitude error maps of a model with a quaternion (see the module docstring).
ATTITUDE_ERRORS = ("rotvec", "quaternion")
# Below this vector-part norm the rotation-vector formulas use their series.
_SMALL = 1e-6


class _Layout(NamedTuple):
    """Where the parts of a model's state sit in the state and in the error state."""

    q: int | None  # first quaternion component in the state (None: no quaternion)
    full: np.ndarray  # state indices of everything but the quaternion
    tangent: np.ndarray  # their error-state indices
    angles: np.ndarray  # error-state indices of the angles (wrapped differences)


@functools.lru_cache(maxsize=64)
def _layout_of(nx: int, q: int | None, angles: tuple[int, ...]) -> _Layout:
    full = np.arange(nx) if q is None else np.r_[0:q, q + 4 : nx]
    tangent = np.arange(nx) if q is None else np.r_[0:q, q + 3 : nx - 1]
    ang = np.asarray(angles, dtype=int)
    if q is not None:
        ang = np.where(ang < q, ang, ang - 1)
    return _Layout(q, full, tangent, ang)


def _layout(model: ModelDescription) -> _Layout:
    return _layout_of(int(model.nx), model.quaternion, tuple(int(i) for i in model.angles))


def error_dim(model: ModelDescription) -> int:
    """Dimension of the error ``e`` and of the QP's error state (``nx`` less one for a
    quaternion: 12 for RigidBody6, 6 for Planar3)."""
    return models.error_dim(model)


def position_indices(model: ModelDescription) -> np.ndarray:
    """State indices of the position (``model.positions``)."""
    return np.asarray(model.positions, dtype=int)


def default_goal(model: ModelDescription) -> np.ndarray:
    """The paper's goal: the origin, identity attitude, at rest."""
    g = np.zeros(model.nx)
    if model.quaternion is not None:
        g[model.quaternion + 3] = 1.0
    return g


def tangent_index(model: ModelDescription, state_index: np.ndarray) -> np.ndarray:
    """Error-state indices of full-state indices (quaternion entries have none: error)."""
    idx = np.asarray(state_index, dtype=int)
    q = model.quaternion
    if q is None:
        return idx
    if np.any((idx >= q) & (idx < q + 4)):
        raise fail("state bounds", f"no bound on the quaternion x[{q}:{q + 4}]", idx.tolist())
    return np.where(idx < q, idx, idx - 1)


def _wrap(a: np.ndarray) -> np.ndarray:
    """``atan2(sin a, cos a)``: an angle difference in ``[−π, π]``."""
    return np.arctan2(np.sin(a), np.cos(a))


def quat_left(q: np.ndarray) -> np.ndarray:
    """Left-multiplication matrices ``L(q)`` with ``q ⊗ p = L(q) p`` (scalar last).

    ``q`` has shape ``(..., 4)``; the result has shape ``(..., 4, 4)``.
    """
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    L = np.empty(q.shape[:-1] + (4, 4))
    L[..., 0, 0], L[..., 0, 1], L[..., 0, 2], L[..., 0, 3] = w, -z, y, x
    L[..., 1, 0], L[..., 1, 1], L[..., 1, 2], L[..., 1, 3] = z, w, -x, y
    L[..., 2, 0], L[..., 2, 1], L[..., 2, 2], L[..., 2, 3] = -y, x, w, z
    L[..., 3, 0], L[..., 3, 1], L[..., 3, 2], L[..., 3, 3] = -x, -y, -z, w
    return L


def _conj(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=float) * np.array([-1.0, -1.0, -1.0, 1.0])


def _apply_left(q: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``q ⊗ x`` for the rows of ``X (n, 4)``; ``q`` is ``(4,)`` or per row ``(n, 4)``."""
    L = quat_left(q)
    if L.ndim == 2:
        return X @ L.T
    return np.einsum("kij,kj->ki", L, X)


def _error_quaternion(X: np.ndarray, goal: np.ndarray, q: int = 3) -> np.ndarray:
    """``q_e = s·(q_g* ⊗ q)`` with ``s`` making the scalar part non-negative, ``(n, 4)``.

    The quaternion is ``x[q:q+4]`` of the states and of the goal.
    """
    qe = _apply_left(_conj(goal[..., q : q + 4]), X[:, q : q + 4])
    return np.where(qe[:, 3:4] >= 0.0, 1.0, -1.0) * qe


def error_quaternion_scalar(X: np.ndarray, goal: np.ndarray, index: int = 3) -> np.ndarray:
    """Scalar part of ``q_g* ⊗ q`` for the rows of ``X`` (negative beyond 180° of error).

    The quaternion is ``x[index:index+4]`` (the model's ``quaternion``).
    """
    q = index
    # (q_g* ⊗ q)_w = g_w q_w + g_v · q_v: a dot product of the two quaternions
    g = np.asarray(goal, dtype=float)[..., q : q + 4]
    return np.sum(np.atleast_2d(X)[:, q : q + 4] * g, axis=-1)


def _log_scale(qe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(k, θ)`` with ``Log(q_e) = k·vec(q_e)`` and ``θ = 2 atan2(|v|, w)``, ``w >= 0``.

    Scale-invariant in ``q_e`` (the rollout does not re-normalize inside a horizon).
    """
    v2 = np.sum(qe[:, :3] ** 2, axis=1)
    n = np.sqrt(v2)
    w = qe[:, 3]
    theta = 2.0 * np.arctan2(n, w)
    small = n < _SMALL * np.maximum(w, _SMALL)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(small, 2.0 / w * (1.0 - v2 / (3.0 * w * w)), theta / n)
    return k, theta


def _skew(a: np.ndarray) -> np.ndarray:
    """``[a]×`` for each row of ``a (n, 3)``, shape ``(n, 3, 3)``."""
    S = np.zeros(a.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -a[..., 2], a[..., 1]
    S[..., 1, 0], S[..., 1, 2] = a[..., 2], -a[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -a[..., 1], a[..., 0]
    return S


def _inverse_right_jacobian(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """``J_r⁻¹(φ) = I + ½[φ]× + c(θ)[φ]×²``, ``c = 1/θ² − cot(θ/2)/(2θ)``, ``(n, 3, 3)``."""
    S = _skew(phi)
    small = theta < 1e-4
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(
            small,
            1.0 / 12.0 + theta**2 / 720.0,
            1.0 / theta**2 - 1.0 / (2.0 * theta * np.tan(0.5 * theta)),
        )
    return np.eye(3) + 0.5 * S + c[:, None, None] * (S @ S)


def check_attitude_error(attitude: str) -> str:
    """Validate an attitude error name (one of :data:`ATTITUDE_ERRORS`)."""
    if attitude not in ATTITUDE_ERRORS:
        raise fail("attitude_error", f"one of {ATTITUDE_ERRORS}", repr(attitude))
    return attitude


def error(
    model: ModelDescription, X: np.ndarray, goal: np.ndarray, attitude: str = "rotvec"
) -> np.ndarray:
    """Errors ``e`` of the states ``X (n, nx)`` to ``goal``, shape ``(n, ne)``.

    ``goal`` is one state ``(nx,)`` or one per row ``(n, nx)`` (a time-varying reference);
    ``attitude`` selects the quaternion's attitude error (``"rotvec"`` or ``"quaternion"``).
    The quaternion (if any) gives three components, the angles a wrapped difference, every
    other state a plain difference.
    """
    X = np.atleast_2d(X)
    lay = _layout(model)
    d = X - goal
    if lay.q is None:
        e = d
    else:
        qe = _error_quaternion(X, goal, lay.q)
        eq = qe[:, :3]
        if attitude == "rotvec":
            eq = _log_scale(qe)[0][:, None] * eq
        e = np.empty((X.shape[0], error_dim(model)))
        e[:, lay.tangent] = d[:, lay.full]
        e[:, lay.q : lay.q + 3] = eq
    if lay.angles.size:
        e[:, lay.angles] = _wrap(e[:, lay.angles])
    return e


def error_jacobian(
    model: ModelDescription, X: np.ndarray, goal: np.ndarray, attitude: str = "rotvec"
) -> np.ndarray:
    """``E_k = ∂e/∂δx`` at each state, shape ``(n, ne, ne)`` (identity but the attitude).

    The attitude block is ``J_r⁻¹(e_q)`` for ``"rotvec"`` (exact for a unit quaternion;
    ``e_q`` is scale-invariant, so also for the rollout's slightly non-unit ones) and
    ``½ s (L(q_g*) L(q_k))[:3, :3]`` for ``"quaternion"``.
    """
    X = np.atleast_2d(X)
    ne = error_dim(model)
    E = np.broadcast_to(np.eye(ne), (X.shape[0], ne, ne)).copy()
    q = model.quaternion
    if q is None:
        return E
    t = slice(q, q + 3)
    if attitude == "rotvec":
        qe = _error_quaternion(X, goal, q)
        k, theta = _log_scale(qe)
        E[:, t, t] = _inverse_right_jacobian(k[:, None] * qe[:, :3], theta)
    else:
        lg = quat_left(_conj(goal[..., q : q + 4]))
        qe = _apply_left(_conj(goal[..., q : q + 4]), X[:, q : q + 4])
        s = np.where(qe[:, 3] >= 0.0, 1.0, -1.0)
        # e_q = s vec(L(q_g*) q) and δq = ½ L(q_k)[:, :3] δϑ
        E[:, t, t] = 0.5 * s[:, None, None] * (lg @ quat_left(X[:, q : q + 4]))[:, :3, :3]
    return E


def tangent_dynamics(
    model: ModelDescription, X: np.ndarray, A: np.ndarray, B: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The linearized dynamics in error-state coordinates.

    ``Ã_k = T⁺_{k+1} A_k T_k`` and ``B̃_k = T⁺_{k+1} B_k`` with ``T_k`` mapping ``δx`` to a
    full-state perturbation (``δq = ½ L(q_k)[:, :3] δϑ``) and ``T⁺`` its left inverse
    (``δϑ = 2 (L(q)ᵀ δq)[:3] / |q|²``); the identity for a model without a quaternion.

    Parameters
    ----------
    model : ModelDescription
        The model (a :class:`fimrs.RigidBody6`, :class:`fimrs.Planar3`, ...).
    X : ndarray, shape (N+1, nx)
        The rollout's states.
    A, B : ndarray, shapes (N, nx, nx), (N, nx, nu)
        The rollout's discrete Jacobians.

    Returns
    -------
    At, Bt : ndarray, shapes (N, ne, ne), (N, ne, nu)
    """
    lay = _layout(model)
    if lay.q is None:
        return A, B
    qs, qt = slice(lay.q, lay.q + 4), slice(lay.q, lay.q + 3)
    F, T = lay.full, lay.tangent
    nx, ne = model.nx, error_dim(model)
    L = quat_left(X[:, qs])
    G = 0.5 * L[:, :, :3]  # (N+1, 4, 3)
    Gp = 2.0 * np.swapaxes(L, 1, 2)[:, :3, :] / np.sum(X[:, qs] ** 2, axis=1)[:, None, None]
    n = A.shape[0]
    # columns: x_k in tangent coordinates
    AT = np.empty((n, nx, ne))
    AT[:, :, T] = A[:, :, F]
    AT[:, :, qt] = A[:, :, qs] @ G[:-1]
    At = np.empty((n, ne, ne))
    At[:, T, :] = AT[:, F, :]
    At[:, qt, :] = Gp[1:] @ AT[:, qs, :]
    Bt = np.empty((n, ne, B.shape[2]))
    Bt[:, T, :] = B[:, F, :]
    Bt[:, qt, :] = Gp[1:] @ B[:, qs, :]
    return At, Bt


def tangent_difference(model: ModelDescription, X: np.ndarray, Xref: np.ndarray) -> np.ndarray:
    """Error-state coordinates ``δx`` of the states ``X`` relative to ``Xref`` (both ``(n, nx)``).

    The inverse of the QP's perturbation ``q = q_ref ⊗ (δϑ/2, 1)`` to first order:
    ``δϑ = 2 s·vec(q_ref* ⊗ q)/|q_ref|²``; plain differences otherwise (angles wrapped).
    """
    X, Xref = np.atleast_2d(X), np.atleast_2d(Xref)
    lay = _layout(model)
    d = X - Xref
    if lay.q is not None:
        qs = slice(lay.q, lay.q + 4)
        qr = Xref[:, qs] * np.array([-1.0, -1.0, -1.0, 1.0])
        qd = np.einsum("kij,kj->ki", quat_left(qr), X[:, qs])
        s = np.where(qd[:, 3:4] >= 0.0, 1.0, -1.0)
        dth = 2.0 * s * qd[:, :3] / np.sum(Xref[:, qs] ** 2, axis=1)[:, None]
        out = np.empty((X.shape[0], error_dim(model)))
        out[:, lay.tangent] = d[:, lay.full]
        out[:, lay.q : lay.q + 3] = dth
        d = out
    if lay.angles.size:
        d[:, lay.angles] = _wrap(d[:, lay.angles])
    return d
