"""Error to the goal and the error-state (tangent) coordinates of the QP.

The tracking cost of issue 4 is written on the error ``e`` to the goal:

* RigidBody6 (12 values): ``[r − r_g, s·vec(q_g* ⊗ q), v − v_g, ω − ω_g]`` with
  ``s = ±1`` chosen so that the scalar part of ``s·(q_g* ⊗ q)`` is ``>= 0``;
* Planar3 (6 values): ``[px, py, wrap(ψ − ψ_g), vx, vy, ωz]`` minus the goal, with
  ``wrap(a) = atan2(sin a, cos a)``.

The QP uses error-state coordinates ``δx`` (12 for RigidBody6, so the quaternion needs no
unit-norm constraint): the attitude is perturbed on the right, ``q = q_k ⊗ (δϑ/2, 1)``
to first order, i.e. ``δq = G(q_k) δϑ`` with ``G(q) = ½ L(q)[:, :3]``.
:func:`tangent_dynamics` maps the rollout's ``A_k``, ``B_k`` to these coordinates and
:func:`error_jacobian` gives ``∂e/∂δx``. Planar3's state is its own error state.

All functions are vectorized over a trajectory of shape ``(n, nx)``.
"""

from __future__ import annotations

import numpy as np

from fimrs._core import Planar3, RigidBody6

__all__ = [
    "error_dim",
    "position_indices",
    "default_goal",
    "quat_left",
    "error",
    "error_jacobian",
    "tangent_dynamics",
]

# RigidBody6: tangent index -> full state index for everything but the attitude.
_RB_T = np.r_[0:3, 6:12]
_RB_F = np.r_[0:3, 7:13]


def error_dim(model: RigidBody6 | Planar3) -> int:
    """Dimension of the error ``e`` and of the QP's error state (12 or 6)."""
    return 12 if isinstance(model, RigidBody6) else 6


def position_indices(model: RigidBody6 | Planar3) -> np.ndarray:
    """Indices of the position in both the state and the error state."""
    return np.arange(3) if isinstance(model, RigidBody6) else np.arange(2)


def default_goal(model: RigidBody6 | Planar3) -> np.ndarray:
    """The paper's goal: the origin, identity attitude, at rest."""
    g = np.zeros(model.nx)
    if isinstance(model, RigidBody6):
        g[6] = 1.0
    return g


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
    return np.array([-q[0], -q[1], -q[2], q[3]])


def error(model: RigidBody6 | Planar3, X: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Errors ``e`` of the states ``X (n, nx)`` to ``goal``, shape ``(n, ne)``."""
    X = np.atleast_2d(X)
    if isinstance(model, RigidBody6):
        qe = X[:, 3:7] @ quat_left(_conj(goal[3:7])).T
        s = np.where(qe[:, 3:4] >= 0.0, 1.0, -1.0)
        d = X - goal
        return np.concatenate([d[:, 0:3], s * qe[:, :3], d[:, 7:13]], axis=1)
    e = X - goal
    e[:, 2] = np.arctan2(np.sin(e[:, 2]), np.cos(e[:, 2]))
    return e


def error_jacobian(model: RigidBody6 | Planar3, X: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``E_k = ∂e/∂δx`` at each state, shape ``(n, ne, ne)`` (identity but the attitude)."""
    X = np.atleast_2d(X)
    ne = error_dim(model)
    E = np.broadcast_to(np.eye(ne), (X.shape[0], ne, ne)).copy()
    if isinstance(model, RigidBody6):
        lg = quat_left(_conj(goal[3:7]))
        qe = X[:, 3:7] @ lg.T
        s = np.where(qe[:, 3] >= 0.0, 1.0, -1.0)
        # e_q = s vec(L(q_g*) q) and δq = ½ L(q_k)[:, :3] δϑ
        E[:, 3:6, 3:6] = 0.5 * s[:, None, None] * (lg @ quat_left(X[:, 3:7]))[:, :3, :3]
    return E


def tangent_dynamics(
    model: RigidBody6 | Planar3, X: np.ndarray, A: np.ndarray, B: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The linearized dynamics in error-state coordinates.

    ``Ã_k = T⁺_{k+1} A_k T_k`` and ``B̃_k = T⁺_{k+1} B_k`` with ``T_k`` mapping ``δx`` to a
    full-state perturbation (``δq = ½ L(q_k)[:, :3] δϑ``) and ``T⁺`` its left inverse
    (``δϑ = 2 (L(q)ᵀ δq)[:3] / |q|²``).

    Parameters
    ----------
    model : RigidBody6 or Planar3
    X : ndarray, shape (N+1, nx)
        The rollout's states.
    A, B : ndarray, shapes (N, nx, nx), (N, nx, nu)
        The rollout's discrete Jacobians.

    Returns
    -------
    At, Bt : ndarray, shapes (N, ne, ne), (N, ne, nu)
    """
    if not isinstance(model, RigidBody6):
        return A, B
    L = quat_left(X[:, 3:7])
    G = 0.5 * L[:, :, :3]  # (N+1, 4, 3)
    Gp = 2.0 * np.swapaxes(L, 1, 2)[:, :3, :] / np.sum(X[:, 3:7] ** 2, axis=1)[:, None, None]
    n = A.shape[0]
    # columns: x_k in tangent coordinates
    AT = np.empty((n, 13, 12))
    AT[:, :, _RB_T] = A[:, :, _RB_F]
    AT[:, :, 3:6] = A[:, :, 3:7] @ G[:-1]
    At = np.empty((n, 12, 12))
    At[:, _RB_T, :] = AT[:, _RB_F, :]
    At[:, 3:6, :] = Gp[1:] @ AT[:, 3:7, :]
    Bt = np.empty((n, 12, B.shape[2]))
    Bt[:, _RB_T, :] = B[:, _RB_F, :]
    Bt[:, 3:6, :] = Gp[1:] @ B[:, 3:7, :]
    return At, Bt
