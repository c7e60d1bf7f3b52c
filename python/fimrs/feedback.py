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

from fimrs import _core
from fimrs import error_state as es
from fimrs._core import NumericalError

__all__ = [
    "StateDifference",
    "feedback_guess",
    "fly_closed_loop",
    "goal_feedback_inputs",
    "goal_lqr",
    "lqr_gains",
]

#: Relative floor added to the input weight of the feedback guess's LQR (``R`` may be 0).
R_FLOOR = 1e-6


def lqr_gains(H: np.ndarray, Hu: np.ndarray, At: np.ndarray, Bt: np.ndarray) -> np.ndarray:
    """Feedback gains ``K_k`` (``δu_k = K_k δx_k``) of an unconstrained LQ problem.

    Backward Riccati recursion on ``Σ ½ δx_kᵀ H_k δx_k + ½ δu_kᵀ H_u δu_k`` subject to
    ``δx_{k+1} = Ã_k δx_k + B̃_k δu_k`` (``H[k]`` weighs ``δx_{k+1}``), in Rust
    (:func:`fimrs._core.lqr_gains`); shape ``(N, nu, ne)``.

    Raises
    ------
    fimrs.NumericalError
        ``H_u + B̃_kᵀ S_{k+1} B̃_k`` is singular.
    """
    return _core.lqr_gains(H, Hu, At, Bt)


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


class StateDifference:
    """``x ⊖ x_ref`` of single states: one row of :func:`fimrs.error_state.tangent_difference`.

    The same map (the rotation's tangent coordinates ``δϑ = 2 s·vec(q_ref* ⊗ q)/|q_ref|²``
    with the short-way sign ``s``, wrapped angles, plain differences otherwise) with the
    state layout resolved once, for the closed loops below that call it once per node.
    """

    def __init__(self, model) -> None:
        lay = es._layout(model)
        self.q, self.full, self.tangent, self.angles = lay.q, lay.full, lay.tangent, lay.angles
        self.ne = es.error_dim(model)

    def __call__(self, x: np.ndarray, xref: np.ndarray) -> np.ndarray:
        if self.q is None:
            d = x - xref
        else:
            qx, qy, qz, qw = x[self.q : self.q + 4].tolist()
            rx, ry, rz, rw = xref[self.q : self.q + 4].tolist()
            # vec(r* ⊗ q) = r_w q_v − q_w r_v − r_v × q_v, scalar part r_w q_w + r_v·q_v
            vec = (
                rw * qx - qw * rx - (ry * qz - rz * qy),
                rw * qy - qw * ry - (rz * qx - rx * qz),
                rw * qz - qw * rz - (rx * qy - ry * qx),
            )
            sign = 1.0 if rw * qw + rx * qx + ry * qy + rz * qz >= 0.0 else -1.0
            scale = 2.0 * sign / (rx * rx + ry * ry + rz * rz + rw * rw)
            d = np.empty(self.ne)
            d[self.tangent] = x[self.full] - xref[self.full]
            d[self.q : self.q + 3] = (scale * vec[0], scale * vec[1], scale * vec[2])
        if self.angles.size:
            a = d[self.angles]
            d[self.angles] = np.arctan2(np.sin(a), np.cos(a))
        return d


def fly_closed_loop(problem, x, theta, U: np.ndarray, K: np.ndarray, Xref: np.ndarray):
    """``u_j = clip(U_j + K_j (x_j ⊖ Xref_j))`` flown on the model from ``x``: the inputs.

    ``x_{j+1}`` is the model's step from ``x_j`` with ``theta`` (the quaternion
    re-normalized); ``⊖`` is :class:`StateDifference`. ``U`` (``(N, nu)``, not modified),
    ``K`` (``(N, nu, ne)``) and ``Xref`` (``(N, nx)``, the reference of ``x_j``). The loop
    runs in Rust (:func:`fimrs._core.fly_closed_loop`).
    """
    p = problem
    lo, hi = (np.broadcast_to(b, (p.model.nu,)) for b in (p.u_min, p.u_max))
    return _core.fly_closed_loop(p.model, x, U, K, Xref, theta, p.dt, lo, hi, p.substeps)


def goal_feedback_inputs(problem, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The goal's LQR flown closed loop from ``x`` on the model: the feedback guess.

    ``u_j = clip(u_ref,j + K_j (x_j ⊖ g_j))`` with ``g_j`` the target of node ``j`` (the
    first target for ``x_0``) and ``x_{j+1}`` the model's step from ``x_j`` with the
    estimate ``theta``; inputs ``(N, nu)``, within the bounds.
    """
    p = problem
    G = np.asarray(p.node_targets())
    U = np.zeros((p.N, p.model.nu)) if p.U_ref is None else p.U_ref
    return fly_closed_loop(p, x, theta, U, goal_lqr(p, theta), np.vstack([G[:1], G[:-1]]))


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
