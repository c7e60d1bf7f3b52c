"""Information-aware NMPC: a sequential-QP planner with Clarabel subproblems.

Each planning step solves the problem of :mod:`fimrs.problem` (tracking error, input
effort and ``γ Σ_i crit(F_i)``) from the current state and parameter estimate:

1. Rust rollout of the current input guess: trajectory, ``A_k``, ``B_k`` (exact
   derivatives of the RK4 map) and the information cost with its exact input gradient
   ``g`` (one adjoint sweep, :func:`fimrs.info_cost`).
2. A convex QP in error-state coordinates (three tangent components for a quaternion,
   12 for RigidBody6, so the quaternion needs no norm constraint): Gauss-Newton tracking
   ``(e_k + E_k δx_k)ᵀ Q (·)``, ``(u + δu)ᵀ R (·)``, the information term as ``γ gᵀ δu``
   plus a proximal ``ρ ‖δu‖²`` (Levenberg-Marquardt ``ρ``), the linearized dynamics,
   input bounds intersected with a box trust region, and linearized keep-out half-spaces
   (which lie outside the spheres, so a QP step that meets them keeps the nodes outside).
   The QP splits into independent groups when the structure allows it (with
   inertial-frame forces: each translation axis and the rotation), each a sparse
   Clarabel QP built once and updated in place. The Rust :class:`fimrs._core.QpStage`
   updates and solves all groups of an iteration in one
   call (``qp_backend="python"``: one :class:`fimrs.qp.HorizonQP` per group).
3. Armijo backtracking on the true nonlinear ``J`` (Rust propagation), adaptation of
   ``ρ`` and the trust region from the ratio of actual to predicted decrease.
4. ``mode="sqp"`` repeats to ``tol``; ``mode="rti"`` does one QP per call (real-time
   iteration). The next call warm-starts from the plan shifted by the elapsed intervals
   and always re-linearizes from the new state.

Failures inside a loop are statuses (:class:`Status`), not exceptions: the plan then holds
the best iterate found, which is at worst the (shifted) warm start.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from fimrs import error_state as es
from fimrs._core import NumericalError, QpStage
from fimrs.errors import as_positive_int, as_vector, fail
from fimrs.feedback import feedback_guess, fly_closed_loop, lqr_gains
from fimrs.gamma import Schedule
from fimrs.models import ModelDescription
from fimrs.problem import Problem
from fimrs.qp import HorizonQP
from fimrs.sqp import SQP, SQPState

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
    #: The dynamics, the information term or the QP data are not finite at the guess or
    #: at an iterate (e.g. ``θ̂`` or ``P_θ`` far out of range); best iterate (at worst the
    #: guess, within the bounds) returned, :attr:`Plan.message` says why.
    NUMERICAL_ERROR = "numerical_error"

    def __str__(self) -> str:
        return self.value


@dataclass(repr=False)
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
        ``qp_assembly`` (numpy assembly; zero when the Rust stage assembles the QP),
        ``qp_solve`` (with the Rust assembly when it is used) and ``line_search``.
    violation : float
        Keep-out violation ``Σ max(0, radius − |r_k − c|)`` of the nodes (0 when clear).
    message : str
        Why the status is ``numerical_error`` (empty otherwise).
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
    message: str = ""

    @property
    def u0(self) -> np.ndarray:
        """The input to apply now, ``u[0]``."""
        return self.u[0]

    def __repr__(self) -> str:
        """One line: status, iterations, cost and its parts, solve time, array shapes (the
        arrays themselves are in the fields)."""
        message = f", message={self.message!r}" if self.message else ""
        return (
            f"Plan(status={str(self.status)!r}, iterations={self.iterations}, "
            f"cost={self.cost:.6g}, tracking_cost={self.tracking_cost:.6g}, "
            f"info_cost={self.info_cost:.6g}, gamma={self.gamma:.3g}, "
            f"solve_time={self.solve_time:.3g} s, u.shape={np.shape(self.u)}, "
            f"x.shape={np.shape(self.x)}{message})"
        )


@dataclass
class _Warm:
    """What the next solve starts from: the last plan, its time and algorithm state."""

    t: float
    U: np.ndarray
    J: float
    rho: float
    trust: float
    X: np.ndarray | None = None  # predicted states of the plan
    qp: tuple | None = None  # its last linearization: the arguments of NMPC._qp_data


@dataclass(frozen=True)
class _Linearized:
    """The parts of a :class:`fimrs.Rollout` a stored linearization needs (picklable)."""

    x: np.ndarray
    A: np.ndarray
    B: np.ndarray


def _hold_last(a: np.ndarray, k: int) -> np.ndarray:
    """``a`` shifted ``k`` entries ahead along its first axis, the last entry held."""
    return np.concatenate([a[k:], np.repeat(a[-1:], k, axis=0)])


#: Models of the information term's curvature in the QP.
HESSIANS = ("proximal", "gauss-newton")
#: Rank of the lifted Gauss-Newton factor.
GN_RANK = 10
#: Input trust region of a cold start, as a fraction of the input range.
COLD_TRUST = 0.1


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
    model : ModelDescription
        The dynamics (:class:`fimrs.RigidBody6`, :class:`fimrs.Planar3`, ...); the planner
        reads only its description (:mod:`fimrs.models`).
    horizon : int, optional
        Number of intervals ``N``.
    dt : float, optional
        Interval length (s).
    Q : array_like
        Error weight, ``(ne, ne)`` or its diagonal ``(ne,)``; ``ne = nx − 1`` with a
        quaternion (RigidBody6: 12, ``[r, attitude error, v, ω]``), else ``nx`` (Planar3:
        6). Positive semi-definite.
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
        ``tr(F⁻¹)``, ``log det F⁻¹`` or ``λ_max(F⁻¹)`` (see :func:`fimrs.info_cost`);
        either case, as there.
    accumulate : {"sum", "terminal"}, optional
        ``Σ_i crit(F_i)`` (the paper's) or ``crit(F_N)``.
    keep_out : sequence of (center, radius), optional
        Spheres on the position states ``model.positions`` (discs for a planar model) the
        nodes ``x_1..x_N`` must stay outside.
    mode : {"sqp", "rti"}, optional
        Iterate to ``tol``, or one QP per call (real-time iteration).
    max_iter : int, optional
        QP budget per call in ``"sqp"`` mode (ignored by ``"rti"``).
    tol : float, optional
        Convergence: the QP's predicted decrease of ``J`` below ``tol·(1 + |J|)`` ...
    stat_tol : float, optional
        ... and the stationarity measure ``χ`` (the projected gradient in inputs scaled
        to their half range, see :mod:`fimrs.sqp`) below ``stat_tol``.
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
        one would not fit in the remaining time; status ``"time_limit"``. A time-limited
        solve never carries a node across the 180° attitude cut, and where the solve would
        be globalized (or its guess costs more than ``poor_start`` above the last plan) it
        starts from the guess or the feedback guess, whichever costs less, before any
        globalization candidate that still fits (see Notes).
    excitation : float, optional
        Amplitude of the excitation probe against the zero-input pitfall, as a fraction
        of the half input range (0 disables it); see Notes.
    qp_tol : float, optional
        Clarabel tolerance.
    rho : float, optional
        Initial proximal weight ``ρ``.
    decouple : bool, optional
        Split the QP into its independent groups (same solution, smaller QPs).
    attitude_error : {"rotvec", "quaternion"}, optional
        Quaternion attitude error of the tracking cost: the rotation vector (geodesic,
        default) or the quaternion vector part (see :mod:`fimrs.error_state`).
    globalize : bool, optional
        Run the globalization candidates on cold starts, after the problem changed and
        after a poor warm start (see Notes).
    poor_start : float, optional
        In ``"sqp"`` mode, a warm-started solve is poor when it ends with a ``J`` more than
        this fraction above the previous plan's (default: double); in both modes a
        shifted warm start that costs more than this fraction above the previous plan
        competes with its feedback shift (see Notes).
    hessian : {"proximal", "gauss-newton"}, optional
        Curvature of the information term in the QP: only the Levenberg-Marquardt
        proximal ``ρ‖δu‖²`` (default), or in addition the Gauss-Newton model of the
        A-criterion, ``2γ JᵀJ`` with ``J`` the exact Jacobian of the residuals
        ``vech(L_i⁻¹)`` (``F̃_i = L_i L_iᵀ``, :func:`fimrs.info_gauss_newton`), truncated to
        rank 10 and lifted into the QP (one coupled QP).
    du_max : array_like or float, optional
        Input-rate limits ``|u_k − u_{k−1}| <= du_max`` per interval (hard, to the QP
        tolerance; the initial guess is made to satisfy them, so every QP is feasible),
        with ``u_{−1}`` the input applied before the solve (see :meth:`solve`).
    x_max : array_like, shape (nx,), optional
        Soft bounds ``|x_{k,i}| <= x_max[i]`` on the nodes (``inf``: none; not on the
        quaternion), e.g. speed and rate limits, with the exact L1 penalty
        ``soft_weight · Σ max(0, |x_{k,i}| − x_max[i])`` in ``J`` and slacks in the QP
        (so it stays feasible).
    soft_weight : float, optional
        The penalty weight of ``x_max`` (above the constraint's multiplier the bound
        holds exactly wherever it can).
    qp_backend : {"rust", "python"}, optional
        Assemble, update and solve the QP groups with the Rust
        :class:`fimrs._core.QpStage` (one call per iteration, the groups on two threads),
        or with one Python :class:`fimrs.qp.HorizonQP` per group (the same QPs and
        Clarabel settings, assembled in numpy; slower). With input-rate limits, soft
        state bounds or the Gauss-Newton lift, the Rust stage solves QPs assembled in
        numpy.
    qp_solver : {"riccati", "clarabel"}, optional
        The interior-point method of the QP groups: Mehrotra's predictor-corrector with
        each Newton step a Riccati recursion over the horizon, which exploits the
        groups' optimal-control structure (default with the Rust backend), or Clarabel on
        the sparse KKT system (default, and the only choice, with the Python backend).
        Both stop at the same tolerance and reach the same optimum; a group with keep-out
        rows, rate limits, soft bounds or the lift is always solved by Clarabel.

    Notes
    -----
    **Globalization.** The NLP has several local minima (an information-seeking plan
    can settle in a basin of large excitation that ruins tracking). A cold solve, and
    any solve whose warm start was made for another problem (after :meth:`set_goal`,
    :meth:`set_reference`, :meth:`set_weights` or :meth:`set_bounds`), and in ``"sqp"``
    mode any warm-started solve that ends with a ``J`` more than ``poor_start`` above the
    previous plan's (a receding-horizon plan normally costs less than its predecessor),
    runs the candidates and keeps the one with the lower true ``J`` (feasible first):

    1. the SQP at ``γ`` from the guess (the warm start, or zero input);
    2. the homotopy: the SQP at ``γ = 0`` (pure tracking, whose basin from rest is the
       direct motion to the goal) from the same guess, continued at the actual ``γ``;
    3. the same homotopy from the *feedback guess*: the goal's LQR (the tracking cost's
       weights, the dynamics linearized at the goal) flown closed loop on the model from
       the current state (:mod:`fimrs.feedback`). From rest it is close to the direct
       motion; from a tumbling or drifting state it brakes first, where the zero-input
       rollout keeps turning for the whole horizon and the tracking solve from it
       settles in plans that turn the body through full revolutions (360° is no
       attitude error) at tens of times the cost;
    4. for either homotopy, only if its tracking solve carried a node's attitude error
       across 180° (where the error map jumps and the QP's linear model does not see it,
       so early inaccurate steps can leave a full turn in the tail of the horizon): the
       same homotopy with such steps rejected.

    On the shipped paper problems and random cold 6DoF problems started near rest a
    homotopy is the better candidate in most cases; from tumbling starts the feedback
    guess's is (``benches/planner_quality.py [--tumbling]`` measures both sets against
    IPOPT, which :class:`fimrs.reference.CasadiNMPC` runs with the same candidates); the
    cost is three to five solves on those calls and nothing on warm steps. A
    cold start also begins with a small input trust region (a tenth of the range), so
    the first Gauss-Newton step cannot spin the body into a far basin. Together with the
    geodesic attitude error, a plan from a large attitude error does not go round the
    long way. In ``"rti"`` mode the cold (first) call is a full globalized solve; every
    later call is one QP step, unless the problem changed, and never a step that
    carries a node across the attitude cut (with a wrong model, a single step from the
    shifted plan otherwise left a full turn in the plan that the following steps kept and
    eventually flew: excursions of 50-100° every 40 s at the goal).

    **Warm starts.** A warm-started solve in either mode starts from the previous plan
    shifted by the elapsed intervals, or from its *feedback shift*: the shifted plan
    flown closed loop about its predicted states, with the LQR gains of its last QP.
    The feedback shift replaces the shifted plan when that plan's rollout crosses the
    attitude cut where the plan did not, and competes with it on ``J`` whenever the
    shifted plan costs more than ``poor_start`` above the last plan (a wrong model's
    open-loop tail no longer fits the state the robot reached); the cheaper start is
    taken. On the frozen-model stress loop of ``benches/bench_nmpc.py`` the shifted plan
    starts at a median 260 times (70-1300) the ``J`` the solve reaches and the feedback
    shift at 2.5 times (1.0-8); the median SQP solve there needs 26 iterations instead
    of 30. Whether a
    warm-started ``"sqp"`` solve was poor (and is globalized) is decided on the cost it
    reaches, not on the cost of its start: with a poor estimate, the shifted open-loop
    plan from the true state costs tens of times its prediction on every step of the
    paper's loop, yet it is usually a good start.

    **The zero-input pitfall**: with a translation-only goal the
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
    carries over to the next. The probe does not consume an SQP iteration: a real-time
    step still takes its QP step from the probed point.
    """

    def __init__(
        self,
        model: ModelDescription,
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
        attitude_error: str = "rotvec",
        du_max=None,
        x_max=None,
        soft_weight: float = 1e3,
        stat_tol: float = 1e-3,
        globalize: bool = True,
        poor_start: float = 1.0,
        qp_backend: str = "rust",
        qp_solver: str | None = None,
        hessian: str = "proximal",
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
            attitude_error=attitude_error,
            du_max=du_max,
            x_max=x_max,
            soft_weight=soft_weight,
        )
        if mode not in ("sqp", "rti"):
            raise fail("mode", "'sqp' or 'rti'", repr(mode))
        self.mode = mode
        self.max_iter = as_positive_int(max_iter, "max_iter")
        for name, v in (
            ("tol", tol),
            ("qp_tol", qp_tol),
            ("rho", rho),
            ("stat_tol", stat_tol),
            ("poor_start", poor_start),
        ):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise fail(name, "a positive number", v)
        self.tol, self.qp_tol, self.rho0 = float(tol), float(qp_tol), float(rho)
        self.stat_tol, self.poor_start = float(stat_tol), float(poor_start)
        self._changed = False  # the problem changed since the warm start was planned
        self.globalize = bool(globalize)
        if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
            raise fail("time_limit", "a positive number of seconds or None", time_limit)
        self.time_limit = time_limit
        if not (math.isfinite(excitation) and excitation >= 0):
            raise fail("excitation", "a non-negative fraction of the input range", excitation)
        self.excitation = float(excitation)
        self.decouple = bool(decouple)
        if qp_backend not in ("rust", "python"):
            raise fail("qp_backend", "'rust' or 'python'", repr(qp_backend))
        if qp_solver is None:
            qp_solver = "riccati" if qp_backend == "rust" else "clarabel"
        if qp_solver not in ("clarabel", "riccati"):
            raise fail("qp_solver", "'clarabel' or 'riccati'", repr(qp_solver))
        if qp_solver == "riccati" and qp_backend != "rust":
            raise fail("qp_solver", "'clarabel' with qp_backend='python'", repr(qp_solver))
        self.qp_solver = qp_solver
        if hessian not in HESSIANS:
            raise fail("hessian", f"one of {HESSIANS}", repr(hessian))
        if hessian == "gauss-newton" and self.problem.criterion != "A":
            raise fail("hessian", "'proximal' with criterion 'D' or 'E'", repr(hessian))
        self.hessian = hessian
        # the Gauss-Newton model couples every input: one QP, lifted
        self.lift_rank = GN_RANK if hessian == "gauss-newton" else 0
        if self.lift_rank:
            self.decouple = False
        self.qp_backend = qp_backend
        self._u_prev: np.ndarray | None = None
        self._groups = self._build_groups()
        self._warm: _Warm | None = None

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
        q = m.quaternion
        if q is not None:  # the attitude block of ∂e/∂δx is dense
            E_pat[q : q + 3, q : q + 3] = True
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
                edges += [(int(p.pos_tangent[0]), int(i)) for i in p.pos_tangent[1:]]
            comps = _components(ne + nu, edges)
        else:
            comps = [np.arange(ne + nu)]
        # a group without inputs is dropped: no input reaches its states, their δx stays 0
        defs = [(c[c < ne], c[c >= ne] - ne) for c in comps if np.any(c >= ne)]
        pats = (H_pat, R_pat, A_pat, B_pat, p.pos_tangent, len(p.keep_out))
        self._stage = None
        blocks = {
            "lift_rank": self.lift_rank,
            "rate_limits": p.du_max is not None,
            "soft": None if p.soft is None else p.soft.tangent,
        }
        # the Rust stage assembles its QPs itself unless they have optional blocks
        self._objective_of: tuple | None = None
        self._assembles = not (blocks["lift_rank"] or blocks["rate_limits"]) and p.soft is None
        if self.qp_backend == "rust":
            self._stage = QpStage(
                p.N, defs, *pats, tol=self.qp_tol, solver=self.qp_solver, **blocks
            )
            return [_Group(sx, su) for sx, su in defs]
        self._assembles = False
        return [HorizonQP(p.N, sx, su, *pats, tol=self.qp_tol, **blocks) for sx, su in defs]

    def _sync_objective(self) -> bool:
        """Give the Rust stage the problem's objective if it changed; False if the stage
        does not assemble its QPs (Python backend, or optional QP blocks)."""
        if not self._assembles:
            return False
        p = self.problem
        of = (p.goal, p.X_ref, p.U_ref, p.Q, p.R, p.Q_terminal, p.u_min, p.u_max, p.keep_out,
              p.attitude_error)  # fmt: skip
        if self._objective_of is None or any(
            a is not b for a, b in zip(of, self._objective_of, strict=True)
        ):
            centers = np.array([ko.center for ko in p.keep_out]).reshape(-1, p.pos.size)
            radii = np.array([ko.radius for ko in p.keep_out])
            self._stage.set_objective(
                p.model, p.goal, p.Q, p.R, p.u_min, p.u_max, p.Q_terminal, centers, radii,
                X_ref=p.X_ref, U_ref=p.U_ref, attitude_error=p.attitude_error,
            )  # fmt: skip
            self._objective_of = of
        return True

    def _tracking(self, X: np.ndarray, U: np.ndarray) -> float:
        """The tracking cost of ``(X, U)`` (:meth:`fimrs.problem.Problem.tracking`)."""
        if self._sync_objective():
            return self._stage.tracking(X, U)
        return self.problem.tracking(X, U)

    @property
    def groups(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The independent QP groups as ``(error-state indices, input indices)``."""
        return [(g.sx, g.su) for g in self._groups]

    # ---------------------------------------------------------------- pickling
    def __getstate__(self) -> dict:
        """The planner without its QP solvers (rebuilt on unpickling).

        The warm start (last plan, its time, ρ, trust region and last linearization) is
        kept, so a planner restored on another node continues exactly where it stopped.
        """
        state = dict(self.__dict__)
        for key in ("_stage", "_groups", "_objective_of"):
            state.pop(key, None)
        w = self._warm
        if w is not None and w.qp is not None:
            roll = _Linearized(np.asarray(w.qp[0].x), np.asarray(w.qp[0].A), np.asarray(w.qp[0].B))
            state["_warm"] = dataclasses.replace(w, qp=(roll, *w.qp[1:]))
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._groups = self._build_groups()

    def reset(self) -> None:
        """Forget the warm start and the last time (the next solve starts cold)."""
        self._warm = None

    # ---------------------------------------------------------------- changes between solves
    def set_goal(self, x_goal) -> None:
        """Replace the goal state ``(nx,)`` (validated as in the constructor).

        The warm start is kept as a candidate, and the next solve is globalized.
        """
        self.problem.set_goal(x_goal)
        self._changed = True

    def set_reference(self, X_ref=None, U_ref=None) -> None:
        """Track a time-varying reference over the next horizon.

        Parameters
        ----------
        X_ref : array_like, shape (N, nx) or (N+1, nx), optional
            Targets of the nodes ``x_1..x_N`` (the first row of an ``(N+1, nx)`` array,
            the current state, is dropped). ``None`` returns to the constant goal.
        U_ref : array_like, shape (N, nu), optional
            Input reference: the input cost becomes ``(u − u_ref)ᵀ R (u − u_ref)``.

        Notes
        -----
        The reference holds for the next solves until it is replaced: a moving reference
        is passed again (shifted by the caller) before each solve.
        """
        self.problem.set_reference(X_ref, U_ref)
        self._changed = True

    def set_weights(self, Q=None, R=None, Q_terminal=None) -> None:
        """Replace tracking weights; ``None`` keeps a weight (validated as in the constructor)."""
        self.problem.set_weights(Q, R, Q_terminal)
        self._changed = True
        self._groups = self._build_groups()  # the sparsity of the QP may have changed

    def set_bounds(self, u_min, u_max) -> None:
        """Replace the input bounds (finite, ``u_min < u_max``, scalars broadcast)."""
        self.problem.set_bounds(u_min, u_max)
        self._changed = True

    def set_sigma(self, Sigma) -> None:
        """Replace the measurement covariance ``Sigma`` of the planned FIM (SPD)."""
        self.problem.set_sigma(Sigma)

    # ---------------------------------------------------------------- solve
    def initial_guess(self, t: float) -> np.ndarray:
        """The guess of a solve at time ``t`` (see :meth:`fimrs.problem.Problem.initial_guess`)."""
        prev = None if self._warm is None else (self._warm.t, self._warm.U)
        return self.problem.initial_guess(t, prev)

    def solve(
        self, x, theta, P_theta, t: float, *, u_guess=None, x_guess=None, u_prev=None
    ) -> Plan:
        """Plan from state ``x`` with estimate ``theta`` and covariance ``P_theta``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            Current state.
        theta : array_like, shape (ntheta,)
            Parameter estimate ``θ̂`` (positive).
        P_theta : array_like, shape (ntheta, ntheta)
            Its covariance (SPD); the FIM's prior is ``P_theta⁻¹``.
        t : float
            Time of this step in seconds since the manoeuvre started: it feeds the γ
            schedule and shifts the warm start by the elapsed planning intervals. A ``t``
            that does not advance past the previous solve's gives a warning (the warm
            start is then not shifted, and a time-decaying γ does not decay).
        u_guess : array_like, shape (N, nu), optional
            Initial inputs (clipped to the bounds) instead of the warm start.
        x_guess : array_like, shape (N+1, nx) or (N, nx), optional
            A state guess (e.g. a path from a global planner or the previous plan of
            another planner): the initial inputs are those whose rollout tracks it, found
            by a pure-tracking solve with ``x_guess`` as the reference, started from
            ``u_guess`` (or the warm start). The solve is then globalized as a cold one.
        u_prev : array_like, shape (nu,), optional
            The input applied over the last interval, from which ``du_max`` limits
            ``u_0``; default: the previous plan's first input if ``t`` advanced by one
            interval, otherwise none (no limit on ``u_0``).

        Returns
        -------
        Plan

        Raises
        ------
        fimrs.FimrsError
            Bad arguments (a ``ValueError``): shapes, a NaN state, a non-SPD ``P_theta``,
            a negative ``γ``, a ``t`` that is not a finite number. Valid arguments for which
            the problem cannot be evaluated (e.g. ``P_theta = 1e300 I`` or a ``theta`` many
            orders of magnitude off) do not raise: the plan's status is
            ``"numerical_error"`` and its inputs are the best iterate, at worst the guess.
        """
        t_start = time.perf_counter()
        p = self.problem
        x, theta, prior = p.check(x, theta, P_theta)
        t = self._check_time(t)
        gamma = p.gamma(t, x, P_theta)
        deadline = None if self.time_limit is None else t_start + self.time_limit
        if u_guess is not None:
            U0, rho, trust = p.clip(p.check_inputs(u_guess)), self.rho0, 1.0
        elif self._warm is None:
            U0, rho, trust = self.initial_guess(t), self.rho0, COLD_TRUST
        else:
            U0, rho, trust = self.initial_guess(t), self._warm.rho, self._warm.trust
        self._u_prev = self._previous_input(t, u_prev)
        if x_guess is not None:
            U0 = self._inputs_tracking(x, theta, prior, x_guess, U0, deadline)
            rho, trust = self.rho0, 1.0
        U0 = p.rate_feasible(U0, self._u_prev)
        cold = (self._warm is None and u_guess is None) or x_guess is not None
        poor = self._changed and self._warm is not None
        full = self.mode == "sqp" or cold or poor
        self._changed = False
        # a real-time step never carries a node across the 180° attitude cut: the next
        # single steps could not remove the turn it would leave in the plan; nor does a
        # solve with a time limit, which may not have the time for the candidates that
        # would compare it with a plan that does not turn
        guard_cut = self.time_limit is not None
        main = SQP(self, x, theta, prior, gamma, deadline, cut_guard=not full or guard_cut)
        state = main.start(U0, rho, trust)
        if state is not None and not cold and u_guess is None:
            state = self._warm_start(main, state, x, theta, t)
        if state is None:  # the guess itself overflows the dynamics or the FIM
            return self._failed_plan(x, theta, U0, gamma, t, t_start)
        if self.time_limit is not None and self.globalize and full:
            state = self._timed_start(main, state, x, theta, cold or poor)
        best = main.run(state, self.max_iter if full else 1)
        if self.mode == "rti" and not full and best.status == "max_iter":
            best.status = Status.RTI.value
        # a warm-started SQP that ends well above the last plan's cost started poorly
        poor = poor or (
            self.mode == "sqp"
            and self._warm is not None
            and best.it.J > (1.0 + self.poor_start) * self._warm.J
        )
        if self.globalize and gamma > 0 and (cold or poor):
            best = self._better(best, self._homotopy(x, theta, prior, gamma, U0, deadline))
        self._warm = _Warm(
            float(t), best.it.U.copy(), best.it.J, best.rho, best.trust, best.it.X, best.lin
        )
        return self._plan(best, gamma, t_start)

    def _timed_start(self, main: SQP, state: SQPState, x, theta, requested: bool) -> SQPState:
        """With a time limit, the guess or the feedback guess, whichever has the lower ``J``.

        Only when the solve would be globalized (``requested``: a cold start or a changed
        problem) or its guess costs more than ``poor_start`` above the last plan: the
        candidates of the globalization may not fit in the budget, and a plan left in a
        far basin (a full turn, say) is then kept by every later warm start.
        """
        if not (requested or self._poor_guess(state)) or main.out_of_time(state, 0.0):
            return state
        U = feedback_guess(self.problem, x, theta, self._u_prev)
        fb = None if U is None else main.start(U, self.rho0, 1.0)
        return fb if fb is not None and fb.it.J < state.it.J else state

    def _warm_start(self, main: SQP, state: SQPState, x, theta, t: float):
        """The start of a warm-started solve: the shifted plan, or its feedback shift.

        The feedback shift replaces the shifted plan when that plan's rollout crosses the
        attitude cut (:meth:`_drifted`), and competes with it on ``J`` when the shifted
        plan costs more than ``poor_start`` above the last plan (the model drifted from
        the state the robot reached, so the open-loop tail no longer fits). Returns
        ``None`` if the start that must be taken cannot be evaluated.
        """
        if not self._shiftable(t):
            return state
        drifted = self._drifted(state.it.X, t)
        if not (drifted or self._poor_guess(state)):
            return state
        try:
            U = self._feedback_shift(x, theta, t)
        except NumericalError:  # the closed loop overflows the model: keep the plan
            return state
        shifted = main.start(U, state.rho, state.trust)
        if drifted:
            return shifted
        return shifted if shifted is not None and shifted.it.J < state.it.J else state

    def _poor_guess(self, state: SQPState) -> bool:
        """The start costs more than ``poor_start`` above the last plan."""
        w = self._warm
        return w is not None and state.it.J > (1.0 + self.poor_start) * w.J

    def _shiftable(self, t: float) -> bool:
        """The last plan can be feedback-shifted to ``t``: it has predicted states and a
        linearization, and ``t`` lies within its horizon."""
        w, p = self._warm, self.problem
        if w is None or w.X is None or w.qp is None:
            return False
        return 0 < p.elapsed_intervals(t, w.t) < p.N

    def _drifted(self, X: np.ndarray, t: float) -> bool:
        """The shifted warm start's rollout crosses the attitude cut where its plan did not.

        With a wrong model the open-loop tail of the shifted plan drifts from the state
        the robot actually reached, and it can go round through 180° of attitude error.
        """
        w, p = self._warm, self.problem
        if p.attitude_cut_side(X[1:]) is None:
            return False
        k = p.elapsed_intervals(t, w.t)
        g, n = p.node_targets(), p.N - k
        side = p.attitude_cut_side
        before, after = side(w.X[k + 1 :], g[:n]), side(X[1 : n + 1], g[:n])
        return bool(np.any(before * after < 0) or np.any(side(X[n + 1 :], g[n:]) < 0))

    def _feedback_shift(self, x, theta, t: float) -> np.ndarray:
        """The shifted plan flown closed loop about its predicted states.

        ``u_j = clip(u_j + K_j (x_j ⊖ x̂_j))``, with ``K`` the LQR gains of the plan's
        last QP (its Gauss-Newton tracking Hessians and linear dynamics, shifted like the
        inputs) and ``x̂`` the plan's predicted states: the warm start then stays near the
        plan instead of drifting open loop.
        """
        p, w = self.problem, self._warm
        k = p.elapsed_intervals(t, w.t)
        U = p.shifted(w.U, k)
        H, Hu, At, Bt = self._lq_arrays(w.qp)
        K = lqr_gains(_hold_last(H, k), Hu, _hold_last(At, k), _hold_last(Bt, k))
        U = fly_closed_loop(p, x, theta, U, K, _hold_last(w.X[1:], k - 1))
        return p.rate_feasible(U, self._u_prev)

    def _lq_arrays(self, lin: tuple):
        """``H, Hu, Ã, B̃`` of the QP at the linearization ``lin`` (assembled in Rust when
        the stage assembles its QPs, otherwise in numpy)."""
        roll, U, g_info, rho, trust, lift = lin
        if lift is None and self._sync_objective():
            self._stage.assemble(roll.x, roll.A, roll.B, U, g_info, rho, trust)
            data = self._stage.assembled
        else:
            data = self._qp_data(*lin)
        return data[0], data[2], data[4], data[5]

    def _previous_input(self, t: float, u_prev) -> np.ndarray | None:
        p = self.problem
        if u_prev is not None:
            return p.clip(as_vector(u_prev, "u_prev", p.model.nu))
        if self._warm is not None and p.elapsed_intervals(t, self._warm.t) == 1:
            return self._warm.U[0].copy()
        return None

    @staticmethod
    def _valid_time(t) -> float:
        """``t`` as a float: a finite real number of seconds (``bool`` is rejected)."""
        number = isinstance(t, (int, float, np.floating, np.integer)) and not isinstance(
            t, (bool, np.bool_)
        )
        if not (number and math.isfinite(t)):
            raise fail("t", "a finite time in seconds", repr(t))
        return float(t)

    def _check_time(self, t) -> float:
        t = self._valid_time(t)
        if self._warm is not None and t <= self._warm.t:
            warnings.warn(
                f"NMPC.solve: t = {t:g} s does not advance past the previous solve's "
                f"t = {self._warm.t:g} s; the warm start is not shifted and a time-based γ "
                "schedule does not decay (pass the time since the manoeuvre started, or "
                "call reset() to start over)",
                RuntimeWarning,
                stacklevel=3,
            )
        return t

    def _inputs_tracking(self, x, theta, prior, X_guess, U0, deadline) -> np.ndarray:
        """Inputs whose rollout tracks the state guess ``X_guess`` (a γ = 0 solve)."""
        p = self.problem
        saved = (p.X_ref, p.U_ref)
        p.set_reference(X_guess, None, what="x_guess")  # validates the guess
        try:
            track = SQP(self, x, theta, prior, 0.0, deadline)
            s = track.start(U0, self.rho0, COLD_TRUST)
            if s is None:
                return U0
            return track.run(s, self.max_iter).it.U
        finally:
            p.X_ref, p.U_ref = saved

    def _homotopy(self, x, theta, prior, gamma, U0, deadline) -> SQPState | None:
        """The γ = 0 solutions from ``U0`` and from the feedback guess, continued at ``γ``.

        The better continuation is kept (see Notes). If a tracking solve carried a node
        across the 180° attitude cut, it is run again with the cut guarded.
        """
        best = None
        for guess in (lambda: U0, lambda: feedback_guess(self.problem, x, theta, self._u_prev)):
            if deadline is not None and time.perf_counter() > deadline:
                break
            start = guess()
            if start is not None:
                best = self._better_of(
                    best, self._continuation(x, theta, prior, gamma, start, deadline)
                )
        return best

    def _continuation(self, x, theta, prior, gamma, U0, deadline) -> SQPState | None:
        """The γ = 0 solution from ``U0`` continued at ``γ`` (the cut guarded if needed)."""
        best = None
        for guard in (False, True):
            track = SQP(self, x, theta, prior, 0.0, deadline, cut_guard=guard)
            s0 = track.start(U0, self.rho0, COLD_TRUST)
            if s0 is None:
                return best
            s0 = track.run(s0, self.max_iter)
            cont = SQP(self, x, theta, prior, gamma, deadline)
            s1 = cont.start(s0.it.U, self.rho0, 1.0)
            if s1 is not None:
                s1.iterations, s1.qp_iterations = s0.iterations, s0.qp_iterations
                for k, v in s0.timing.items():
                    s1.timing[k] += v
                s1 = cont.run(s1, self.max_iter)
                best = self._better_of(best, s1)
            if not s0.crossed:
                break
        return best

    @classmethod
    def _better_of(cls, a: SQPState | None, b: SQPState | None) -> SQPState | None:
        """:meth:`_better` where either candidate may be missing."""
        if a is None:
            return b
        return cls._better(a, b)

    @staticmethod
    def _better(a: SQPState, b: SQPState | None) -> SQPState:
        """The candidate with lower ``J`` (a feasible one first); work of both is counted."""
        if b is None:
            return a
        viol_a, viol_b = a.it.viol > 1e-9, b.it.viol > 1e-9
        keep_b = (viol_b, b.it.J) < (viol_a, a.it.J)
        win, lose = (b, a) if keep_b else (a, b)
        win.iterations += lose.iterations
        win.qp_iterations += lose.qp_iterations
        for k, v in lose.timing.items():
            win.timing[k] += v
        return win

    def _plan(self, s: SQPState, gamma: float, t_start: float) -> Plan:
        it = s.it
        info_term = gamma * it.info if gamma > 0 else 0.0
        return Plan(
            u=it.U, x=it.X, cost=it.track + info_term, tracking_cost=it.track,
            info_cost=info_term, information=it.info, gamma=gamma, status=Status(s.status),
            iterations=s.iterations, qp_iterations=s.qp_iterations,
            solve_time=time.perf_counter() - t_start, timing=s.timing, violation=it.viol,
            message=s.message if s.status == Status.NUMERICAL_ERROR else "",
        )  # fmt: skip

    def _failed_plan(self, x, theta, U, gamma, t, t_start) -> Plan:
        """The plan of a guess that cannot be evaluated (status ``numerical_error``)."""
        p, m = self.problem, self.problem.model
        try:
            X = m.propagate(x, U, theta, p.dt, p.substeps)
            track = p.tracking(X, U)
        except NumericalError:  # the guess itself overflows the dynamics
            X, track = np.full((len(U) + 1, m.nx), np.nan), math.inf
        self._warm = _Warm(float(t), U.copy(), math.inf, self.rho0, COLD_TRUST)
        return Plan(
            u=U, x=X, cost=math.inf, tracking_cost=track, info_cost=math.inf,
            information=math.inf, gamma=gamma, status=Status.NUMERICAL_ERROR, iterations=0,
            qp_iterations=0, solve_time=time.perf_counter() - t_start,
            timing={"rollout": 0.0, "qp_assembly": 0.0, "qp_solve": 0.0, "line_search": 0.0},
            violation=p.violation(X) if np.all(np.isfinite(X)) else math.inf,
            message="the dynamics or the information term overflow at the initial guess",
        )  # fmt: skip

    def _qp_data(
        self, roll, U: np.ndarray, g_info: np.ndarray, rho: float, trust: float, lift=None
    ):
        """The QP's stacked arrays at the rollout ``roll`` of ``U`` (see :class:`HorizonQP`).

        The stationarity test of :mod:`fimrs.sqp` reads them too (the reduced gradient).
        """
        p, model = self.problem, self.problem.model
        Xr = roll.x
        At, Bt = es.tangent_dynamics(model, Xr, roll.A, roll.B)
        e = p.node_error(Xr[1:])
        E = p.node_error_jacobian(Xr[1:])
        QE = p.Q @ E  # (N, ne, ne)
        H = 2.0 * np.swapaxes(E, 1, 2) @ QE  # Gauss-Newton: 2 Eᵀ Q E
        h = 2.0 * np.einsum("kji,kj->ki", QE, e)  # 2 Eᵀ Q e
        if p.Q_terminal is not None:
            QNE = p.Q_terminal @ E[-1]
            H[-1] += 2.0 * E[-1].T @ QNE
            h[-1] += 2.0 * QNE.T @ e[-1]
        Hu = 2.0 * (p.R + rho * np.eye(model.nu))
        gu = 2.0 * p.input_error(U) @ p.R + g_info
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
                ko_n[s][:, p.pos_tangent] = nrm
                # n·(r + δr − c) >= radius (1 + 1e-6): the half-space lies outside the sphere
                ko_d[s] = np.sum(nrm * d, axis=1) - ko.radius * (1.0 + 1e-6)
        return (H, h, Hu, gu, At, Bt, lo, hi, ko_n, ko_d, lift, *self._rate_rows(U),
                *self._soft_rows(Xr))  # fmt: skip

    def _rate_rows(self, U: np.ndarray):
        """Bounds of ``δu_k − δu_{k−1}`` from ``|u_k − u_{k−1}| <= du_max`` (or Nones)."""
        p = self.problem
        if p.du_max is None:
            return None, None
        prev = np.vstack([U[:1] if self._u_prev is None else self._u_prev[None, :], U[:-1]])
        d = U - prev
        hi, lo = p.du_max - d, -p.du_max - d
        if self._u_prev is None:  # nothing applied before: no limit on u_0
            big = 1e3 * (p.u_max - p.u_min)
            hi[0], lo[0] = big, -big
        return lo, hi

    def _soft_rows(self, Xr: np.ndarray):
        """Soft bounds of ``δx_k`` from ``|x_{k,i}| <= bound_i``, and the penalty weights."""
        p = self.problem
        if p.soft is None:
            return None, None, None
        sb = p.soft
        val = np.zeros((p.N, p.ne))
        val[:, sb.tangent] = Xr[1:, sb.index]
        bound = np.full(p.ne, 1e9)
        bound[sb.tangent] = sb.bound
        weight = np.zeros(p.ne)
        weight[sb.tangent] = sb.weight
        return -bound - val, bound - val, weight

    def _solve_qps(self, qp_data, U: np.ndarray):
        """Solve every group's QP: ``(δU, model value, IPM iterations, ok)``."""
        if self._stage is not None:
            dU, value, its, ok, _ = self._stage.solve(*qp_data)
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

    def evaluate(self, x, theta, P_theta, U, t: float) -> tuple[float, float, float]:
        """``(J, tracking cost, Σ crit)`` of the inputs ``U`` from ``x`` (γ from the schedule)."""
        p = self.problem
        x, theta, prior = p.check(x, theta, P_theta)
        gamma = p.gamma(self._valid_time(t), x, P_theta)
        return p.evaluate(x, p.check_inputs(U), theta, prior, gamma, self._tracking)
