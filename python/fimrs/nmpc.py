"""Information-aware NMPC: a sequential-QP planner with Clarabel subproblems.

Each planning step solves the problem of :mod:`fimrs.problem` (tracking error, input
effort and ``γ Σ_i crit(F_i)``) from the current state and parameter estimate:

1. Rust rollout of the current input guess: trajectory, ``A_k``, ``B_k`` (exact
   derivatives of the RK4 map) and the information cost with its exact input gradient
   ``g`` (one adjoint sweep, :func:`fimrs.info_cost`).
2. A convex QP in error-state coordinates (12 for RigidBody6, so the quaternion needs no
   norm constraint): Gauss-Newton tracking ``(e_k + E_k δx_k)ᵀ Q (·)``, ``(u + δu)ᵀ R (·)``,
   the information term as ``γ gᵀ δu`` plus a proximal ``ρ ‖δu‖²`` (Levenberg-Marquardt
   ``ρ``), the linearized dynamics, input bounds intersected with a box trust region, and
   linearized keep-out half-spaces (which lie outside the spheres, so a QP step that meets
   them keeps the nodes outside). The QP splits into independent groups when the
   structure allows it (with inertial-frame forces: each translation axis and the
   rotation), each a sparse Clarabel QP built once and updated in place. The Rust
   :class:`fimrs._core.QpStage` assembles these arrays from the rollout and solves all
   groups of an iteration in one call (``qp_backend="python"``: numpy assembly and one
   :class:`fimrs.qp.HorizonQP` per group).
3. Armijo backtracking on the true nonlinear ``J`` (Rust propagation), adaptation of
   ``ρ`` and the trust region from the ratio of actual to predicted decrease.
4. ``mode="sqp"`` repeats to ``tol``; ``mode="rti"`` does one QP per call (real-time
   iteration). The next call warm-starts from the plan shifted by the elapsed intervals
   and always re-linearizes from the new state.

Failures inside a loop are statuses (:class:`Status`), not exceptions: the plan then holds
the best iterate found, which is at worst the (shifted) warm start.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from fimrs import error_state as es
from fimrs._core import NumericalError, Planar3, QpStage, RigidBody6
from fimrs.errors import as_positive_int, fail
from fimrs.gamma import Schedule
from fimrs.problem import Problem
from fimrs.qp import HorizonQP

__all__ = ["NMPC", "Plan", "Status"]


class Status(str, Enum):
    """Outcome of one planning step (compares equal to its string value)."""

    #: The SQP met ``tol``.
    CONVERGED = "converged"
    #: ``mode="rti"``: one QP step was taken.
    RTI = "rti"
    #: ``max_iter`` QPs without meeting ``tol``; the plan is the last accepted iterate.
    MAX_ITER = "max_iter"
    #: The time budget ran out; the plan is the last accepted iterate.
    TIME_LIMIT = "time_limit"
    #: A QP failed (Clarabel did not solve it); best iterate returned.
    QP_FAILED = "qp_failed"
    #: No step along the QP direction decreased ``J``; best iterate returned.
    LINE_SEARCH_FAILED = "line_search_failed"
    #: The information cost could not be evaluated at the guess; guess returned.
    NUMERICAL_ERROR = "numerical_error"

    def __str__(self) -> str:
        return self.value


@dataclass
class Plan:
    """The result of :meth:`NMPC.solve`.

    Attributes
    ----------
    u : ndarray, shape (N, nu)
        Planned inputs, within ``[u_min, u_max]``.
    x : ndarray, shape (N+1, nx)
        Predicted states (RK4 with ``θ̂``, no re-normalization inside the horizon).
    cost : float
        ``J = tracking_cost + info_cost``.
    tracking_cost : float
        ``Σ e_iᵀ Q e_i + u_{i-1}ᵀ R u_{i-1}`` (+ terminal).
    info_cost : float
        ``γ Σ_i crit(F_i)`` (or ``γ crit(F_N)`` with ``accumulate="terminal"``).
    information : float
        ``Σ_i crit(F_i)`` without the weight (so it is informative also when ``γ = 0``).
    gamma : float
        The weight used for this step.
    status : Status
    iterations : int
        QPs solved (all groups of one SQP iteration count as one).
    qp_iterations : int
        Interior-point iterations, summed over all QPs.
    solve_time : float
        Wall time of the call (s).
    timing : dict of str to float
        Seconds spent in ``rollout`` (rollout and information gradient),
        ``qp_assembly``, ``qp_solve`` and ``line_search``.
    violation : float
        Keep-out violation ``Σ max(0, radius − |r_k − c|)`` of the nodes (0 when clear).
    """

    u: np.ndarray
    x: np.ndarray
    cost: float
    tracking_cost: float
    info_cost: float
    information: float
    gamma: float
    status: Status
    iterations: int
    qp_iterations: int
    solve_time: float
    timing: dict[str, float] = field(default_factory=dict)
    violation: float = 0.0

    @property
    def u0(self) -> np.ndarray:
        """The input to apply now, ``u[0]``."""
        return self.u[0]


def _components(n: int, edges: Sequence[tuple[int, int]]) -> list[np.ndarray]:
    """Connected components of a graph on ``0..n-1`` (union-find)."""
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in edges:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
    roots: dict[int, list[int]] = {}
    for i in range(n):
        roots.setdefault(find(i), []).append(i)
    return [np.array(v) for v in roots.values()]


@dataclass(frozen=True)
class _Group:
    """The indices of one QP group solved by the Rust stage."""

    sx: np.ndarray
    su: np.ndarray


class NMPC:
    """Information-aware NMPC solved by sequential quadratic programming.

    Parameters
    ----------
    model : RigidBody6 or Planar3
        The dynamics.
    horizon : int, optional
        Number of intervals ``N``.
    dt : float, optional
        Interval length (s).
    Q : array_like
        Error weight, ``(ne, ne)`` or its diagonal ``(ne,)``; ``ne = 12`` (RigidBody6:
        ``[r, attitude vector part, v, ω]``) or 6 (Planar3). Positive semi-definite.
    R : array_like
        Input weight ``(nu, nu)`` or ``(nu,)``, positive semi-definite.
    Q_terminal : array_like, optional
        Extra weight ``e_Nᵀ Q_N e_N`` on the last error.
    u_min, u_max : array_like
        Finite input bounds (scalars are broadcast).
    Sigma : array_like
        Covariance of the velocity measurements (the rows of ``model.measured``), SPD.
    gamma : float or callable
        The information weight: a number, or a schedule ``(t, e, P_theta) -> float``
        (see :mod:`fimrs.gamma`), evaluated once per solve.
    goal : array_like, optional
        Goal state ``(nx,)``; default: origin, identity attitude, at rest.
    criterion : {"A", "D", "E"}, optional
        ``tr(F⁻¹)``, ``log det F⁻¹`` or ``λ_max(F⁻¹)`` (see :func:`fimrs.info_cost`).
    accumulate : {"sum", "terminal"}, optional
        ``Σ_i crit(F_i)`` (the paper's) or ``crit(F_N)``.
    keep_out : sequence of (center, radius), optional
        Spheres (discs for Planar3) the nodes ``x_1..x_N`` must stay outside.
    mode : {"sqp", "rti"}, optional
        Iterate to ``tol``, or one QP per call (real-time iteration).
    max_iter : int, optional
        QP budget per call in ``"sqp"`` mode (ignored by ``"rti"``).
    tol : float, optional
        Convergence: the QP's predicted decrease of ``J`` (with ``ρ`` back at its initial
        value or lower), or the decrease of a full accepted step, below ``tol·(1 + |J|)``.
        The information term makes the SQP converge linearly near the optimum, so each
        decade of ``tol`` costs a few iterations; ``1e-5`` is within ~1e-5 of IPOPT's
        optimum on the shared problems.
    substeps : int, optional
        RK4 substeps per interval.
    measurements_per_step : float, optional
        FIM weight ``w_k = dt / dt_meas``: the estimator sees this many measurements per
        planning interval (without it the planned information is undervalued against the
        prior by that factor).
    info_scale : array_like or "nominal", optional
        Parameter scaling ``D`` in ``F̃ = D F D`` (relative uncertainty); ``"nominal"``
        uses the ``theta`` of each solve.
    info_mask : sequence of bool, optional
        Only these parameters count in the criterion.
    time_limit : float, optional
        Wall-time budget per call (s): no new SQP iteration is started when the previous
        one would not fit in the remaining time; status ``"time_limit"``.
    excitation : float, optional
        Amplitude of the excitation probe against the zero-input pitfall, as a fraction
        of the half input range (0 disables it); see Notes.
    qp_tol : float, optional
        Clarabel tolerance.
    rho : float, optional
        Initial proximal weight ``ρ``.
    decouple : bool, optional
        Split the QP into its independent groups (same solution, smaller QPs).
    qp_backend : {"rust", "python"}, optional
        Assemble and solve the QP groups with the Rust :class:`fimrs._core.QpStage`, or
        in numpy with one Python :class:`fimrs.qp.HorizonQP` per group (the same QPs and
        Clarabel settings; slower).

    Notes
    -----
    The zero-input pitfall (DESIGN section 3): with a translation-only goal the
    information gradient of an unexcited axis is exactly zero at zero input and rest, so
    an SQP started there never excites it. fimrs answers with a *probe*, a
    negative-curvature test along a fixed direction: when ``γ > 0`` and some input
    channels are identically zero in both the iterate and its QP step (stationary only
    because their information gradient vanishes), the SQP tries the zero-mean excitation
    ``a sin(4π (k + ½)/N)`` in those channels (``a`` = ``excitation/10``, ``excitation/3``,
    ``excitation`` of the half range, see :meth:`fimrs.problem.Problem.probe`) and
    continues from the first (smallest) one that lowers the true ``J``; the SQP then grows
    the excitation if it pays. Taking the probe with the lowest ``J`` instead jumped the
    6DoF problem into a local minimum 3x IPOPT's cost. It is tried once per solve;
    it never fires with ``γ = 0`` (an axis the goal does not drive then stays exactly
    zero), and, unlike a seeded initial guess, it does not push channels that tracking
    drives anyway (a seed on every channel sent the 6DoF problem into a local minimum
    three times IPOPT's cost). With the shifted warm start, excitation found in one step
    carries over to the next.
    """

    def __init__(
        self,
        model: RigidBody6 | Planar3,
        *,
        horizon: int = 40,
        dt: float = 1.0,
        Q,
        R,
        Q_terminal=None,
        u_min,
        u_max,
        Sigma,
        gamma: float | Schedule,
        goal=None,
        criterion: str = "A",
        accumulate: str = "sum",
        keep_out: Sequence = (),
        mode: str = "sqp",
        max_iter: int = 30,
        tol: float = 1e-5,
        substeps: int = 1,
        measurements_per_step: float = 1.0,
        info_scale=None,
        info_mask=None,
        time_limit: float | None = None,
        excitation: float = 0.1,
        qp_tol: float = 1e-6,
        rho: float = 1.0,
        decouple: bool = True,
        qp_backend: str = "rust",
    ) -> None:
        self.problem = Problem(
            model,
            horizon=horizon,
            dt=dt,
            Q=Q,
            R=R,
            Q_terminal=Q_terminal,
            u_min=u_min,
            u_max=u_max,
            Sigma=Sigma,
            gamma=gamma,
            goal=goal,
            criterion=criterion,
            accumulate=accumulate,
            keep_out=keep_out,
            substeps=substeps,
            measurements_per_step=measurements_per_step,
            info_scale=info_scale,
            info_mask=info_mask,
        )
        if mode not in ("sqp", "rti"):
            raise fail("mode", "'sqp' or 'rti'", repr(mode))
        self.mode = mode
        self.max_iter = as_positive_int(max_iter, "max_iter")
        for name, v in (("tol", tol), ("qp_tol", qp_tol), ("rho", rho)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise fail(name, "a positive number", v)
        self.tol, self.qp_tol, self.rho0 = float(tol), float(qp_tol), float(rho)
        if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
            raise fail("time_limit", "a positive number of seconds or None", time_limit)
        self.time_limit = time_limit
        if not (math.isfinite(excitation) and excitation >= 0):
            raise fail("excitation", "a non-negative fraction of the input range", excitation)
        self.excitation = float(excitation)
        self.decouple = bool(decouple)
        if qp_backend not in ("rust", "python"):
            raise fail("qp_backend", "'rust' or 'python'", repr(qp_backend))
        self.qp_backend = qp_backend
        self._groups = self._build_groups()
        self._warm: tuple[float, np.ndarray, float, float] | None = None

    # ---------------------------------------------------------------- structure
    def _structure(self) -> tuple[np.ndarray, np.ndarray]:
        """Structural patterns of ``Ã``, ``B̃`` from two generic points."""
        p, m = self.problem, self.problem.model
        A_pat = np.zeros((p.ne, p.ne), dtype=bool)
        B_pat = np.zeros((p.ne, m.nu), dtype=bool)
        for r in p.generic_rollouts():
            At, Bt = es.tangent_dynamics(m, r.x, r.A, r.B)
            A_pat |= np.any(At != 0, axis=0)
            B_pat |= np.any(Bt != 0, axis=0)
        return A_pat, B_pat

    def _build_groups(self) -> list[HorizonQP] | list[_Group]:
        p, m = self.problem, self.problem.model
        ne, nu = p.ne, m.nu
        A_pat, B_pat = self._structure()
        E_pat = np.eye(ne, dtype=bool)
        if isinstance(m, RigidBody6):
            E_pat[3:6, 3:6] = True
        Qs = p.Q != 0
        if p.Q_terminal is not None:
            Qs = Qs | (p.Q_terminal != 0)
        H_pat = (E_pat.T.astype(int) @ Qs.astype(int) @ E_pat.astype(int)) > 0
        R_pat = p.R != 0
        self._H_pat = H_pat
        if self.decouple:
            edges = [(i, j) for i, j in zip(*np.nonzero(A_pat | H_pat), strict=True)]
            edges += [(i, ne + j) for i, j in zip(*np.nonzero(B_pat), strict=True)]
            edges += [(ne + i, ne + j) for i, j in zip(*np.nonzero(R_pat), strict=True)]
            if p.keep_out:
                edges += [(int(p.pos[0]), int(i)) for i in p.pos[1:]]
            comps = _components(ne + nu, edges)
        else:
            comps = [np.arange(ne + nu)]
        # a group without inputs is dropped: no input reaches its states, their δx stays 0
        defs = [(c[c < ne], c[c >= ne] - ne) for c in comps if np.any(c >= ne)]
        pats = (H_pat, R_pat, A_pat, B_pat, p.pos, len(p.keep_out))
        self._stage = None
        if self.qp_backend == "rust":
            self._stage = QpStage(p.N, defs, *pats, tol=self.qp_tol)
            centers = np.array([ko.center for ko in p.keep_out]).reshape(-1, p.pos.size)
            radii = np.array([ko.radius for ko in p.keep_out])
            self._stage.set_objective(
                m, p.goal, p.Q, p.R, p.u_min, p.u_max, p.Q_terminal, centers, radii
            )
            return [_Group(sx, su) for sx, su in defs]
        return [HorizonQP(p.N, sx, su, *pats, tol=self.qp_tol) for sx, su in defs]

    @property
    def groups(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The independent QP groups as ``(error-state indices, input indices)``."""
        return [(g.sx, g.su) for g in self._groups]

    def reset(self) -> None:
        """Forget the warm start (the next solve starts cold)."""
        self._warm = None

    # ---------------------------------------------------------------- solve
    def initial_guess(self, t: float) -> np.ndarray:
        """The guess of a solve at time ``t`` (see :meth:`fimrs.problem.Problem.initial_guess`)."""
        prev = None if self._warm is None else self._warm[:2]
        return self.problem.initial_guess(t, prev)

    def solve(self, x, theta, P_theta, t: float = 0.0, *, u_guess=None) -> Plan:
        """Plan from state ``x`` with estimate ``theta`` and covariance ``P_theta``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            Current state.
        theta : array_like, shape (ntheta,)
            Parameter estimate ``θ̂`` (positive).
        P_theta : array_like, shape (ntheta, ntheta)
            Its covariance (SPD); the FIM's prior is ``P_theta⁻¹``.
        t : float, optional
            Time of this step (s): feeds the γ schedule and the warm-start shift.
        u_guess : array_like, shape (N, nu), optional
            Initial inputs (clipped to the bounds) instead of the warm start.

        Returns
        -------
        Plan

        Raises
        ------
        ValueError
            Bad shapes or values (NaN state, non-SPD ``P_theta``, negative ``γ``).
        """
        t_start = time.perf_counter()
        p, model = self.problem, self.problem.model
        x, theta, prior = p.check(x, theta, P_theta)
        gamma = p.gamma(t, x, P_theta)
        if u_guess is not None:
            U = p.clip(p.check_inputs(u_guess))
            rho, trust = self.rho0, 1.0
        else:
            U = self.initial_guess(t)
            rho, trust = (self.rho0, 1.0) if self._warm is None else self._warm[2:]
        timing = {"rollout": 0.0, "qp_assembly": 0.0, "qp_solve": 0.0, "line_search": 0.0}
        deadline = None if self.time_limit is None else t_start + self.time_limit
        max_iter = 1 if self.mode == "rti" else self.max_iter
        span = p.u_max - p.u_min
        viol_tol = 1e-6 * min((ko.radius for ko in p.keep_out), default=1.0)

        def evaluate(Ut):
            try:  # a trial step that overflows the dynamics or the FIM is rejected
                Xt = model.propagate(x, Ut, theta, p.dt, p.substeps)
                track_t = p.tracking(Xt, Ut)
                info_t, _ = p.information(x, Ut, theta, prior)
            except NumericalError:
                return None
            return Xt, track_t, info_t, track_t + gamma * info_t, p.violation(Xt)

        def linearize(Ut):
            t0 = time.perf_counter()
            r = model.rollout(x, Ut, theta, p.dt, p.substeps)
            info_t, g = p.information(x, Ut, theta, prior, gradient=gamma > 0)
            g = gamma * g if gamma > 0 else np.zeros_like(Ut)
            timing["rollout"] += time.perf_counter() - t0
            return r, info_t, g

        def finish(status: Status) -> Plan:
            # the late-bound locals are the best (last accepted) iterate
            self._warm = (float(t), U.copy(), rho, trust)
            info_term = gamma * info if gamma > 0 else 0.0
            return Plan(
                u=U, x=X, cost=track + info_term, tracking_cost=track, info_cost=info_term,
                information=info, gamma=gamma, status=status, iterations=iterations,
                qp_iterations=qp_iterations, solve_time=time.perf_counter() - t_start,
                timing=timing, violation=p.violation(X),
            )  # fmt: skip

        iterations = qp_iterations = 0
        try:
            roll, info, g_info = linearize(U)
        except NumericalError:
            try:
                X = model.propagate(x, U, theta, p.dt, p.substeps)
                track = p.tracking(X, U)
            except NumericalError:  # the guess itself overflows the dynamics
                X, track = np.full((len(U) + 1, model.nx), np.nan), math.inf
            info = math.inf
            return finish(Status.NUMERICAL_ERROR)
        X = roll.x
        track = p.tracking(X, U)
        J = track + gamma * info
        viol = p.violation(X)
        fresh = True  # roll and g_info belong to U
        status = Status.MAX_ITER
        last_iteration = last_start = 0.0  # duration and start of the latest SQP iteration
        probed = gamma <= 0 or self.excitation <= 0
        while iterations < max_iter:
            now = time.perf_counter()
            if iterations:
                last_iteration = now - last_start
            if deadline is not None and now + last_iteration > deadline:
                status = Status.TIME_LIMIT
                break
            iterations += 1
            last_start = now
            if not fresh:
                try:
                    roll, _, g_info = linearize(U)
                except NumericalError:
                    status = Status.NUMERICAL_ERROR
                    break
                fresh = True
            t1 = time.perf_counter()
            qp_data = self._qp_data(roll, U, g_info, rho, trust)
            t2 = time.perf_counter()
            timing["qp_assembly"] += t2 - t1
            dU, model_value, its, ok = self._solve_qps(qp_data, U)
            qp_iterations += its
            t3 = time.perf_counter()
            timing["qp_solve"] += t3 - t2
            if not ok:
                status = Status.QP_FAILED
                break
            # predicted decrease of J (the proximal term is not part of J's model)
            pred = -(model_value - rho * float(np.sum(dU * dU)))
            if not probed:
                # the zero-input pitfall: a channel that is zero and that the QP leaves at
                # zero is stationary only because its information gradient vanishes there
                eps = 1e-9 * span
                idle = np.all(np.abs(U) <= eps, axis=0) & np.all(np.abs(dU) <= eps, axis=0)
                if idle.any():
                    probed = True
                    best = None
                    # the smallest amplitude that lowers J: escape the stationary point
                    # without jumping into a far basin
                    for a in (0.1, 1.0 / 3.0, 1.0):
                        Ut = p.clip(U + p.probe(idle, a * self.excitation))
                        trial = evaluate(Ut)
                        if (
                            trial is not None
                            and trial[4] <= max(viol, viol_tol)
                            and trial[3] < J - 1e-9 * (1.0 + abs(J))
                        ):
                            best = (Ut, *trial)
                            break
                    timing["line_search"] += time.perf_counter() - t3
                    if best is not None:
                        U, X, track, info, J, viol = best
                        fresh = False
                        status = Status.RTI if self.mode == "rti" else Status.MAX_ITER
                        continue
            if (
                pred <= self.tol * (1.0 + abs(J))
                and viol <= viol_tol
                and rho <= max(self.rho0, 1.0)
            ):
                status = Status.CONVERGED
                break
            # line search on the true J
            accepted = None
            alpha = 1.0
            while alpha >= 1e-3:
                Ut = p.clip(U + alpha * dU)
                trial = evaluate(Ut)
                if trial is not None:
                    Jt, vt = trial[3], trial[4]
                    if viol <= viol_tol:
                        ok_t = vt <= viol_tol and Jt <= J - 1e-4 * alpha * max(pred, 0.0)
                    else:
                        ok_t = vt < viol
                    if ok_t:
                        accepted = (Ut, *trial)
                        break
                alpha *= 0.5
            timing["line_search"] += time.perf_counter() - t3
            if accepted is None:
                # shrink the step and try again with the next QP, if the budget allows
                rho = min(rho * 10.0, 1e8)
                trust = max(trust * 0.25, 1e-6)
                status = Status.LINE_SEARCH_FAILED
                continue
            decrease = J - accepted[4]
            ratio = decrease / pred if pred > 0 else 0.0
            U, X, track, info, J, viol = accepted
            fresh = False
            # Levenberg-Marquardt ρ (DESIGN section 8): ÷3 after a good full step, ×4 after
            # backtracking or a poor model ratio, floor 1e-4
            if alpha == 1.0 and ratio > 0.5:
                rho = max(rho / 3.0, 1e-4)
                trust = min(trust * 2.0, 1.0)
            elif alpha < 1.0 or ratio < 0.25:
                rho = min(rho * 4.0, 1e8)
            status = Status.RTI if self.mode == "rti" else Status.MAX_ITER
            if alpha == 1.0 and decrease <= self.tol * (1.0 + abs(J)) and viol <= viol_tol:
                status = Status.CONVERGED
                break
        return finish(status)

    def _qp_data(self, roll, U: np.ndarray, g_info: np.ndarray, rho: float, trust: float):
        """The QP's stacked arrays at the rollout ``roll`` of ``U`` (see :class:`HorizonQP`).

        The Rust stage assembles the same arrays itself and keeps them (returns ``None``).
        """
        if self._stage is not None:
            self._stage.assemble(roll.x, roll.A, roll.B, U, g_info, rho, trust)
            return None
        p, model = self.problem, self.problem.model
        Xr = roll.x
        At, Bt = es.tangent_dynamics(model, Xr, roll.A, roll.B)
        e = es.error(model, Xr[1:], p.goal)
        E = es.error_jacobian(model, Xr[1:], p.goal)
        QE = p.Q @ E  # (N, ne, ne)
        H = 2.0 * np.swapaxes(E, 1, 2) @ QE  # Gauss-Newton: 2 Eᵀ Q E
        h = 2.0 * np.einsum("kji,kj->ki", QE, e)  # 2 Eᵀ Q e
        if p.Q_terminal is not None:
            QNE = p.Q_terminal @ E[-1]
            H[-1] += 2.0 * E[-1].T @ QNE
            h[-1] += 2.0 * QNE.T @ e[-1]
        Hu = 2.0 * (p.R + rho * np.eye(model.nu))
        gu = 2.0 * U @ p.R + g_info
        delta = trust * (p.u_max - p.u_min)
        lo = np.maximum(p.u_min - U, -delta)
        hi = np.minimum(p.u_max - U, delta)
        ko_n = ko_d = None
        if p.keep_out:
            ko_n = np.zeros((len(p.keep_out), p.N, p.ne))
            ko_d = np.zeros((len(p.keep_out), p.N))
            for s, ko in enumerate(p.keep_out):
                d = Xr[1:, p.pos] - ko.center
                dist = np.linalg.norm(d, axis=1)
                nrm = d / np.maximum(dist, 1e-12)[:, None]
                nrm[dist < 1e-12] = np.eye(p.pos.size)[0]
                ko_n[s][:, p.pos] = nrm
                # n·(r + δr − c) >= radius (1 + 1e-6): the half-space lies outside the sphere
                ko_d[s] = np.sum(nrm * d, axis=1) - ko.radius * (1.0 + 1e-6)
        return H, h, Hu, gu, At, Bt, lo, hi, ko_n, ko_d

    def _solve_qps(self, qp_data, U: np.ndarray):
        """Solve every group's QP: ``(δU, model value, IPM iterations, ok)``."""
        if self._stage is not None:
            dU, value, its, ok, _ = self._stage.solve_assembled()
            return dU, value, its, ok
        dU = np.zeros_like(U)
        value = 0.0
        its = 0
        for grp in self._groups:
            res, du = grp.solve(*qp_data)
            its += res.iterations
            if du is None:
                return dU, value, its, False
            dU[:, grp.su] = du
            value += res.objective
        return dU, value, its, True

    def evaluate(self, x, theta, P_theta, U, t: float = 0.0) -> tuple[float, float, float]:
        """``(J, tracking cost, Σ crit)`` of the inputs ``U`` from ``x`` (γ from the schedule)."""
        p = self.problem
        x, theta, prior = p.check(x, theta, P_theta)
        gamma = p.gamma(t, x, P_theta)
        return p.evaluate(x, p.check_inputs(U), theta, prior, gamma)
