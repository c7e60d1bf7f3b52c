"""The sequential-QP iteration of :class:`fimrs.NMPC`, as small named steps on a state.

One :class:`SQP` run minimizes ``J`` of one planning problem (fixed ``x_0``, ``θ̂``, prior
and ``γ``) from an input guess. Each iteration is::

    linearize   Rust rollout: trajectory, Ã_k, B̃_k, the information term and its gradient
    propose     the QP step δU, its predicted decrease and the stationarity measure χ
    probe       (once) the excitation probe for input channels stuck at zero
    converged   predicted decrease below tol AND χ below stat_tol (if ρ alone keeps the
                step small, ρ is lowered and the QP solved again)
    line_search Armijo backtracking on the true nonlinear J
    adapt       Levenberg-Marquardt ρ and the input trust region from the step's quality

in the manner of an interior-point solver's main loop (each step reads and updates one
:class:`SQPState`, and each can be read and tested alone). The QP itself (structure and
Clarabel solve) belongs to the planner: :meth:`fimrs.NMPC._qp_data` and
:meth:`fimrs.NMPC._solve_qps`.

The stationarity measure is the projected gradient in inputs scaled to their half range,
``χ = max |clip(ũ − ∇_ũ J) − ũ|`` with ``ũ = u / ((u_max − u_min)/2)``, from one adjoint
sweep of the QP's linear model (whose gradient at ``δU = 0`` is the exact ``∇J``). It is
independent of ``ρ``: a predicted decrease can be small only because the proximal term
is large, and without this test such a point was reported as converged.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from fimrs._core import NumericalError, info_gauss_newton

if TYPE_CHECKING:  # pragma: no cover
    from fimrs.nmpc import NMPC

__all__ = ["Iterate", "Proposal", "SQPState", "SQP", "RHO_MIN", "RHO_MAX"]

#: Bounds of the Levenberg-Marquardt weight ``ρ``.
RHO_MIN, RHO_MAX = 1e-6, 1e8
#: Armijo constant of the line search (sufficient decrease as a fraction of predicted).
ARMIJO = 1e-4
#: Share of the predicted decrease above which the proximal term blocks a step
#: (:meth:`SQP.stalled`).
PROX_SHARE = 0.1
#: Probe amplitudes tried, as fractions of ``excitation`` (smallest first).
PROBE_STEPS = (0.1, 1.0 / 3.0, 1.0)


@dataclass
class Iterate:
    """An input sequence and its true cost."""

    U: np.ndarray
    X: np.ndarray
    track: float
    info: float
    J: float
    viol: float


@dataclass
class Proposal:
    """A QP step at the current linearization."""

    dU: np.ndarray
    pred: float
    chi: float


@dataclass
class SQPState:
    """Everything one SQP run reads and updates."""

    it: Iterate
    rho: float
    trust: float
    status: str
    roll: object = None
    g_info: np.ndarray | None = None
    fresh: bool = False
    probed: bool = False
    iterations: int = 0
    qp_iterations: int = 0
    qp_data: tuple | None = None  # the numpy-assembled QP (None when Rust assembles it)
    lin: tuple | None = None  # the last QP's linearization: NMPC._qp_data's arguments
    lift: np.ndarray | None = None
    crossed: bool = False
    message: str = ""
    timing: dict[str, float] = field(
        default_factory=lambda: {
            "rollout": 0.0,
            "qp_assembly": 0.0,
            "qp_solve": 0.0,
            "line_search": 0.0,
        }
    )


def all_finite(arrays) -> bool:
    """True if every array of ``arrays`` (``None`` entries are skipped) is finite."""
    return all(a is None or bool(np.all(np.isfinite(a))) for a in arrays)


#: Why a run ends with ``numerical_error`` although its guess could be evaluated.
NONFINITE_LINEARIZATION = (
    "the linearization or the information gradient is not finite at this estimate "
    "(theta or P_theta far outside the range the problem is scaled for)"
)
NONFINITE_QP = "the QP data is not finite at this estimate (theta or P_theta far out of range)"


class SQP:
    """One SQP run of ``planner`` on the problem ``(x, θ̂, prior, γ)``.

    Parameters
    ----------
    planner : NMPC
        Owns the problem, the QP structure and the algorithm settings.
    x, theta, prior : ndarray
        Validated start state, estimate and prior information ``P_θ⁻¹``.
    gamma : float
        The information weight of this run.
    deadline : float or None
        ``time.perf_counter()`` value after which no iteration starts.
    cut_guard : bool, optional
        Reject trial steps that carry a node's attitude error across 180° (see
        :meth:`crosses_cut`).
    """

    def __init__(
        self, planner: NMPC, x, theta, prior, gamma: float, deadline=None, cut_guard=False
    ) -> None:
        self.planner, self.problem = planner, planner.problem
        self.cut_guard = bool(cut_guard)
        self.x, self.theta, self.prior, self.gamma = x, theta, prior, float(gamma)
        self.deadline = deadline
        p = self.problem
        self.half = 0.5 * (p.u_max - p.u_min)
        self.viol_tol = 1e-6 * min((ko.radius for ko in p.keep_out), default=1.0)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, U: np.ndarray) -> Iterate | None:
        """The true cost of ``U``; ``None`` when the dynamics or the FIM overflow."""
        p, m = self.problem, self.problem.model
        try:
            X = m.propagate(self.x, U, self.theta, p.dt, p.substeps)
            if self.gamma > 0:
                info = float(p.information(self.x, U, self.theta, self.prior)[0])
        except NumericalError:
            return None
        return self._iterate(U, X, info if self.gamma > 0 else self._info_value(U))

    def _iterate(self, U: np.ndarray, X: np.ndarray, info: float) -> Iterate:
        """The iterate of ``U`` with states ``X`` and criterion value ``info``."""
        track = self.planner._tracking(X, U)
        J = track + (self.gamma * info if self.gamma > 0 else 0.0)
        return Iterate(U, X, track, info, J, self.problem.violation(X))

    def start(self, U0: np.ndarray, rho: float, trust: float) -> SQPState | None:
        """The state at the guess ``U0``, linearized there; ``None`` if the guess itself
        cannot be evaluated.

        The rollout with derivatives and the information gradient that the first
        iteration needs also give the true cost, so the guess is not evaluated twice
        (with the Gauss-Newton lift the first iteration linearizes on its own).
        """
        if self.gamma > 0 and self.planner.lift_rank:
            return self._start_unlinearized(U0, rho, trust)
        p, m = self.problem, self.problem.model
        t0 = time.perf_counter()
        try:
            roll = m.rollout(self.x, U0, self.theta, p.dt, p.substeps)
            if self.gamma > 0:
                info, g = p.information(self.x, U0, self.theta, self.prior, gradient=True)
            else:
                info, g = self._info_value(U0), np.zeros_like(U0)
        except NumericalError:
            # the cost alone may still be defined; the first iteration then reports
            # what overflowed
            return self._start_unlinearized(U0, rho, trust)
        seconds = time.perf_counter() - t0
        s = SQPState(
            it=self._iterate(U0, roll.x, float(info)), rho=rho, trust=trust, status="max_iter"
        )
        s.timing["rollout"] += seconds
        g_info = self.gamma * g if self.gamma > 0 else g
        if all_finite((roll.x, roll.A, roll.B, g_info)):
            s.roll, s.g_info, s.fresh = roll, g_info, True
        return s

    def _start_unlinearized(self, U0: np.ndarray, rho: float, trust: float) -> SQPState | None:
        it = self.evaluate(U0)
        return None if it is None else SQPState(it=it, rho=rho, trust=trust, status="max_iter")

    def _info_value(self, U: np.ndarray) -> float:
        """``Σ crit`` of ``U`` for a ``γ = 0`` run (only reported): ``inf`` if it overflows."""
        p = self.problem
        try:
            return float(p.information(self.x, U, self.theta, self.prior)[0])
        except NumericalError:
            return math.inf

    # ------------------------------------------------------------------ steps
    def linearize(self, s: SQPState) -> bool:
        """Rollout with derivatives and the (γ-weighted) information gradient at ``s.it``."""
        if s.fresh:
            return True
        p, m = self.problem, self.problem.model
        t0 = time.perf_counter()
        try:
            s.roll = m.rollout(self.x, s.it.U, self.theta, p.dt, p.substeps)
            s.lift = None
            if self.gamma > 0 and self.planner.lift_rank:
                g, s.lift = self.gauss_newton(s.it.U)
                s.g_info = self.gamma * g
            elif self.gamma > 0:
                _, g = p.information(self.x, s.it.U, self.theta, self.prior, gradient=True)
                s.g_info = self.gamma * g
            else:
                s.g_info = np.zeros_like(s.it.U)
        except NumericalError as exc:
            s.message = str(exc)
            return False
        finally:
            s.timing["rollout"] += time.perf_counter() - t0
        roll = s.roll
        if not all_finite((roll.x, roll.A, roll.B, s.g_info, s.lift)):
            s.message = NONFINITE_LINEARIZATION
            return False
        s.fresh = True
        return True

    def gauss_newton(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gradient of ``Σ crit`` and a rank-``r`` factor ``L`` of ``γ``'s GN Hessian.

        ``Σ tr(F̃_i⁻¹) = |r|²`` with ``r`` the stacked ``vech(L_i⁻¹)`` residuals
        (:func:`fimrs.info_gauss_newton`); the Gauss-Newton Hessian of ``γ |r|²`` is
        ``2γ JᵀJ``, truncated to its ``r`` leading directions by a randomized range
        finder (``J`` is low-rank: a few directions carry 99% of its trace on the paper's
        problems). Returns ``(gradient (N, nu), L (N, nu, r))`` with ``L Lᵀ ≈ 2γ JᵀJ``.
        """
        p, r = self.problem, self.planner.lift_rank
        _, grad, _, J = info_gauss_newton(
            p.model, self.x, U, self.theta, p.dt, p.Sigma, self.prior, p.accumulate,
            p.substeps, weights=p.weight, scale=p.scale_for(self.theta), mask=p.info_mask,
        )  # fmt: skip
        rng = np.random.default_rng(0)
        Y = J @ rng.standard_normal((J.shape[1], r + 5))
        Qy, _ = np.linalg.qr(J.T @ (J @ (J.T @ Y)))  # one power iteration, (N·nu, r+5)
        _, sv, Vt = np.linalg.svd(J @ Qy, full_matrices=False)
        V = Qy @ Vt.T[:, :r]
        L = V * (np.sqrt(2.0 * self.gamma) * sv[:r])
        return grad, L.reshape(U.shape[0], U.shape[1], r)

    def propose(self, s: SQPState) -> Proposal | None:
        """Solve the QP at the current linearization; ``None`` if the QP failed or its
        data is not finite (then ``s.message`` says so and nothing is solved).

        The Rust stage assembles and solves the QP in one call when it can (no optional
        QP blocks); otherwise the QP is assembled in numpy (:meth:`fimrs.NMPC._qp_data`).
        """
        pl = self.planner
        s.lin = (s.roll, s.it.U, s.g_info, s.rho, s.trust, s.lift)
        t1 = time.perf_counter()
        if pl._sync_objective():
            r = s.roll
            dU, value, its, ok, status, grad = pl._stage.solve_at(
                r.x, r.A, r.B, s.it.U, s.g_info, s.rho, s.trust
            )
            s.qp_data = None
            if status == "NonFiniteData":
                s.message = NONFINITE_QP
                return None
        else:
            data = s.qp_data = pl._qp_data(*s.lin)
            s.timing["qp_assembly"] += time.perf_counter() - t1
            if not all_finite(data):
                s.message = NONFINITE_QP
                return None
            t1 = time.perf_counter()
            dU, value, its, ok = pl._solve_qps(data, s.it.U)
            grad = None if self.problem.keep_out else reduced_gradient(data)
        s.qp_iterations += its
        s.timing["qp_solve"] += time.perf_counter() - t1
        if not ok:
            return None
        # predicted decrease of J (the proximal term is not part of J's model)
        pred = -(value - s.rho * float(np.sum(dU * dU)))
        return Proposal(dU, pred, self.stationarity(s.it.U, grad))

    def stationarity(self, U: np.ndarray, grad: np.ndarray | None) -> float:
        """``χ``: the projected gradient ``grad`` w.r.t. the input bounds, in half-range units.

        With keep-out constraints, whose multipliers it does not see, it is not a
        stationarity measure and is reported as 0 (the predicted decrease decides).
        """
        if self.problem.keep_out or grad is None:
            return 0.0
        return float(np.max(np.abs(self.problem.clip(U - grad * self.half**2) - U) / self.half))

    def probe(self, s: SQPState, prop: Proposal) -> bool:
        """Try the excitation probe once (see :class:`fimrs.NMPC`); True if it was taken."""
        pl, p = self.planner, self.problem
        if s.probed or self.gamma <= 0 or pl.excitation <= 0:
            return False
        eps = 1e-9 * (p.u_max - p.u_min)
        idle = np.all(np.abs(s.it.U) <= eps, axis=0) & np.all(np.abs(prop.dU) <= eps, axis=0)
        if not idle.any():
            return False
        s.probed = True
        t0 = time.perf_counter()
        try:
            J, viol = s.it.J, s.it.viol
            # the smallest amplitude that lowers J: escape the stationary point without
            # jumping into a far basin
            for a in PROBE_STEPS:
                Ut = p.rate_feasible(s.it.U + p.probe(idle, a * pl.excitation), pl._u_prev)
                trial = self.evaluate(Ut)
                if (
                    trial is not None
                    and trial.viol <= max(viol, self.viol_tol)
                    and trial.J < J - 1e-9 * (1.0 + abs(J))
                ):
                    s.it, s.fresh = trial, False
                    return True
            return False
        finally:
            s.timing["line_search"] += time.perf_counter() - t0

    def converged(self, s: SQPState, prop: Proposal) -> bool:
        """First-order optimal: small predicted decrease, small χ, feasible."""
        pl = self.planner
        small = prop.pred <= pl.tol * (1.0 + abs(s.it.J))
        return small and prop.chi <= pl.stat_tol and s.it.viol <= self.viol_tol

    def stalled(self, s: SQPState, prop: Proposal) -> bool:
        """The QP predicts almost nothing although χ is not small because ``ρ`` blocks it.

        ``ρ`` blocks the step when its proximal term ``ρ‖δU‖²`` carries more than
        :data:`PROX_SHARE` of the predicted decrease: in a direction of model curvature
        ``h`` that share is ``2ρ/(h + 4ρ)``, so above 0.1 ``ρ`` is more than about ``h/16``.
        A smaller ``ρ`` does not limit the step, and lowering it would only solve the same
        QP again (the step is then taken as it is).
        """
        small = prop.pred <= self.planner.tol * (1.0 + abs(s.it.J))
        if not small or s.rho <= RHO_MIN:
            return False
        prox = s.rho * float(np.sum(prop.dU * prop.dU))
        return prox > PROX_SHARE * max(prop.pred, 0.0)

    def line_search(self, s: SQPState, prop: Proposal) -> tuple[Iterate, float] | None:
        """Backtracking on the true ``J`` along ``δU``: ``(accepted iterate, α)`` or None."""
        J, viol = s.it.J, s.it.viol
        t0 = time.perf_counter()
        alpha = 1.0
        try:
            while alpha >= 1e-3:
                trial = self.evaluate(self.problem.clip(s.it.U + alpha * prop.dU))
                crossed = trial is not None and self.crosses_cut(s.it.X, trial.X)
                if crossed and self.cut_guard:
                    trial = None
                if trial is not None:
                    if viol <= self.viol_tol:
                        ok = trial.viol <= self.viol_tol and trial.J <= J - ARMIJO * alpha * max(
                            prop.pred, 0.0
                        )
                    else:
                        ok = trial.viol < viol
                    if ok:
                        s.crossed = s.crossed or crossed
                        return trial, alpha
                alpha *= 0.5
            return None
        finally:
            s.timing["line_search"] += time.perf_counter() - t0

    def crosses_cut(self, X: np.ndarray, Xt: np.ndarray) -> bool:
        """True if a node's attitude error passes 180° between ``X`` and the trial ``Xt``.

        There the error map jumps (``θ a`` becomes ``−θ a``) while the QP's linear model is
        continuous: a step across it was not predicted by the model, and a plan whose
        nodes were carried across it by early, inaccurate steps turns round the long way
        (a full turn in the tail of the horizon is a local minimum).
        """
        w = self.problem.attitude_cut_side
        a, b = w(X[1:]), w(Xt[1:])
        return a is not None and bool(np.any(a * b < 0))

    def adapt(self, s: SQPState, prop: Proposal, accepted: Iterate | None, alpha: float) -> None:
        """Levenberg-Marquardt ``ρ`` and the trust region from the step's quality.

        ÷3 after a full step whose actual decrease is more than half the predicted one
        (and the trust region doubles), ×4 after backtracking or a poor ratio; after a
        failed line search ×10 and the trust region shrinks fourfold.
        """
        if accepted is None:
            s.rho = min(s.rho * 10.0, RHO_MAX)
            s.trust = max(s.trust * 0.25, 1e-6)
            return
        ratio = (s.it.J - accepted.J) / prop.pred if prop.pred > 0 else 0.0
        if alpha == 1.0 and ratio > 0.5:
            s.rho = max(s.rho / 3.0, RHO_MIN)
            s.trust = min(s.trust * 2.0, 1.0)
        elif alpha < 1.0 or ratio < 0.25:
            s.rho = min(s.rho * 4.0, RHO_MAX)

    # ------------------------------------------------------------------ loop
    def out_of_time(self, s: SQPState, last_iteration: float) -> bool:
        """True if the next iteration (as long as the last one) would miss the deadline."""
        return self.deadline is not None and time.perf_counter() + last_iteration > self.deadline

    def run(self, s: SQPState, max_iter: int) -> SQPState:
        """Iterate from ``s`` until converged or ``max_iter`` QPs; returns ``s`` updated.

        ``s.status`` ends as one of the :class:`fimrs.Status` values. The excitation probe
        does not consume an iteration, so a one-iteration (real-time) run still takes the
        QP step from the probed point.
        """
        budget = s.iterations + max_iter
        last_iteration = 0.0
        while s.iterations < budget:
            if self.out_of_time(s, last_iteration):
                s.status = "time_limit"
                break
            t_iter = time.perf_counter()
            if not self.linearize(s):
                s.status = "numerical_error"
                break
            prop = self.propose(s)
            s.iterations += 1
            if prop is None:
                s.status = "numerical_error" if s.message else "qp_failed"
                break
            if self.probe(s, prop):
                s.iterations -= 1
                continue
            if self.converged(s, prop):
                s.status = "converged"
                break
            if self.stalled(s, prop):
                s.rho = max(s.rho / 10.0, RHO_MIN)
                last_iteration = time.perf_counter() - t_iter
                continue
            step = self.line_search(s, prop)
            self.adapt(s, prop, None if step is None else step[0], 0.0 if step is None else step[1])
            if step is None:
                s.status = "line_search_failed"
            else:
                s.it, s.fresh = step[0], False
                s.status = "max_iter"
            last_iteration = time.perf_counter() - t_iter
        return s


def reduced_gradient(qp_data) -> np.ndarray:
    """``∇_U J`` of the QP model at ``δU = 0`` (the exact gradient of ``J``), ``(N, nu)``.

    One adjoint sweep of the linearized dynamics: ``λ_N = h_N``,
    ``λ_k = h_k + Ã_kᵀ λ_{k+1}``, ``∇_{u_k} J = g_k + B̃_kᵀ λ_{k+1}`` (with ``g_k`` the
    input cost and information gradient, ``h_k`` the tracking gradient of node ``k``).
    """
    h, gu, At, Bt = qp_data[1], qp_data[3], qp_data[4], qp_data[5]
    N = len(At)
    grad = np.empty_like(gu)
    lam = h[N - 1].copy()
    for k in range(N - 1, -1, -1):
        grad[k] = gu[k] + Bt[k].T @ lam
        if k:
            lam = h[k - 1] + At[k].T @ lam
    return grad
