"""Linear feedback about a plan or about the goal: LQR gains and closed-loop guesses.

Two users in the planner: the warm start of a real-time step flown closed loop about its
predicted states (:meth:`fimrs.NMPC.solve` after a drift), and the *feedback guess* of the
globalization, the goal's LQR flown closed loop from the current state. Started from rest
the zero-input guess is the natural start of a tracking solve; started from a tumbling or
drifting state it is not: its rollout keeps spinning for the whole horizon, and the
tracking solve from it settles in a basin that turns the body through full revolutions
(the error map sees 360° as no error) at tens of times the cost of braking first. The
feedback guess brakes and steers to the goal the short way, whatever the initial rates.
"""

from __future__ import annotations

import numpy as np

from fimrs import error_state as es
from fimrs._core import NumericalError

__all__ = ["lqr_gains", "goal_lqr", "goal_feedback_inputs", "feedback_guess"]

#: Relative floor added to the input weight of the feedback guess's LQR (``R`` may be 0).
R_FLOOR = 1e-6


def lqr_gains(H: np.ndarray, Hu: np.ndarray, At: np.ndarray, Bt: np.ndarray) -> np.ndarray:
    """Feedback gains ``K_k`` (``δu_k = K_k δx_k``) of an unconstrained LQ problem.

    Backward Riccati recursion on ``Σ ½ δx_kᵀ H_k δx_k + ½ δu_kᵀ H_u δu_k`` subject to
    ``δx_{k+1} = Ã_k δx_k + B̃_k δu_k`` (``H[k]`` weighs ``δx_{k+1}``); shape ``(N, nu, ne)``.
    """
    N = len(At)
    S = H[-1].copy()
    K = np.empty((N, Bt.shape[2], At.shape[1]))
    for k in range(N - 1, -1, -1):
        SB = S @ Bt[k]
        Quu = Hu + Bt[k].T @ SB
        Qux = SB.T @ At[k]
        K[k] = -np.linalg.solve(Quu, Qux)
        if k:
            S = H[k - 1] + At[k].T @ S @ At[k] + Qux.T @ K[k]
            S = 0.5 * (S + S.T)
    return K


def goal_lqr(problem, theta: np.ndarray) -> np.ndarray:
    """Gains of the tracking cost's LQR about the last target, ``(N, nu, ne)``.

    The dynamics are linearized once, at the last node target with its reference input
    (zero without one): for a goal at rest that is the equilibrium the plan ends in.
    The weights are the problem's ``Q`` (and ``Q_terminal``) in error coordinates at the
    targets and ``R`` with a small floor, so that ``R = 0`` still gives finite gains.
    """
    p, m = problem, problem.model
    G = np.ascontiguousarray(p.node_targets())
    u_end = np.zeros(m.nu) if p.U_ref is None else p.U_ref[-1]
    roll = m.rollout(G[-1], u_end[None, :], theta, p.dt, p.substeps)
    At, Bt = es.tangent_dynamics(m, np.vstack([G[-1], roll.x[-1]]), roll.A, roll.B)
    E = p.node_error_jacobian(G)
    H = 2.0 * np.swapaxes(E, 1, 2) @ p.Q @ E
    if p.Q_terminal is not None:
        H[-1] += 2.0 * E[-1].T @ p.Q_terminal @ E[-1]
    floor = R_FLOOR * max(1.0, float(np.max(np.abs(np.diag(p.R)))))
    Hu = 2.0 * (p.R + floor * np.eye(m.nu))
    return lqr_gains(H, Hu, np.repeat(At, p.N, axis=0), np.repeat(Bt, p.N, axis=0))


def goal_feedback_inputs(problem, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The goal's LQR flown closed loop from ``x`` on the model: the feedback guess.

    ``u_j = clip(u_ref,j + K_j (x_j ⊖ g_j))`` with ``g_j`` the target of node ``j`` (the
    first target for ``x_0``) and ``x_{j+1}`` the model's step from ``x_j`` with the
    estimate ``theta``; inputs ``(N, nu)``, within the bounds.
    """
    p, m = problem, problem.model
    K = goal_lqr(p, theta)
    G = np.asarray(p.node_targets())
    U = np.zeros((p.N, m.nu)) if p.U_ref is None else p.U_ref.copy()
    xj = np.asarray(x, dtype=float)
    for j in range(p.N):
        d = es.tangent_difference(m, xj[None, :], G[max(j - 1, 0)][None, :])[0]
        U[j] = np.clip(U[j] + K[j] @ d, p.u_min, p.u_max)
        xj = np.asarray(m.step(xj, U[j], theta, p.dt, p.substeps, renormalize=True))
    return U


def feedback_guess(problem, x: np.ndarray, theta: np.ndarray, u_prev=None) -> np.ndarray | None:
    """:func:`goal_feedback_inputs` made to satisfy the input-rate limits from ``u_prev``.

    ``None`` when the guess cannot be made: the model's linearization or rollout overflows,
    or the LQR's Riccati recursion is singular.
    """
    try:
        U = goal_feedback_inputs(problem, x, theta)
    except (NumericalError, np.linalg.LinAlgError):
        return None
    if not np.all(np.isfinite(U)):
        return None
    return problem.rate_feasible(U, u_prev)
