"""The discretized planning problem shared by :class:`fimrs.NMPC` and the reference.

Over ``N`` intervals of length ``dt`` from state ``x`` with parameter estimate ``θ̂`` and
covariance ``P_θ``, choose ``u_0..u_{N-1}`` in ``[u_min, u_max]`` to minimize

.. math::

    J = \\sum_{i=1}^{N} \\big[ e_i^T Q e_i + u_{i-1}^T R u_{i-1}
        + \\gamma\\,\\mathrm{crit}(F_i) \\big] + e_N^T Q_N e_N

subject to the RK4 dynamics (``substeps`` per interval, no quaternion re-normalization
inside the horizon: the map that is differentiated is the map that is optimized) and
keep-out spheres on the nodes' positions, with
``F_i = P_θ⁻¹ + Σ_{k<=i} w φ_kᵀ Cᵀ Σ⁻¹ C φ_k`` (``w = measurements_per_step``).

:class:`Problem` validates the settings once, evaluates ``J`` (tracking in numpy, the
information term in Rust through :func:`fimrs.info_cost`), and owns the warm start
(shift of the previous plan), so that fimrs's SQP and the casadi/IPOPT reference start
from the same guess.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fimrs import error_state as es
from fimrs._core import info_cost
from fimrs.errors import as_bounds, as_positive_int, as_psd, as_real, as_spd, as_vector, fail
from fimrs.gamma import Schedule, as_schedule
from fimrs.models import MODEL_KINDS, ModelDescription, is_model

__all__ = ["Problem", "KeepOut", "SoftBounds", "check_criterion"]

CRITERIA = ("A", "D", "E")
ACCUMULATE = ("sum", "terminal")
KNOWN_MODELS = ", ".join(f"fimrs.{k}" for k in MODEL_KINDS) + ", fimrs.CasadiModel"


@dataclass(frozen=True)
class KeepOut:
    """A keep-out sphere on the position states (a disc for a planar model)."""

    center: np.ndarray
    radius: float


@dataclass(frozen=True)
class SoftBounds:
    """Soft bounds ``|x_i| <= bound_i`` on the nodes, with the exact L1 penalty.

    ``J += weight · Σ_k Σ_i max(0, |x_{k,i}| − bound_i)``: with a weight above the
    largest multiplier the bounds hold exactly whenever they can, and the QP stays
    feasible when they cannot (a slack takes the excess).
    """

    index: np.ndarray  # full-state indices
    tangent: np.ndarray  # their error-state indices
    bound: np.ndarray
    weight: float


def check_criterion(criterion: str) -> str:
    """The optimality criterion in upper case: ``"A"``, ``"D"`` or ``"E"``, given in either
    case (as :func:`fimrs.info_cost` accepts it)."""
    if not isinstance(criterion, str) or criterion.upper() not in CRITERIA:
        raise fail("criterion", "one of 'A', 'D', 'E' (either case)", repr(criterion))
    return criterion.upper()


class Problem:
    """Validated settings of the planning problem (see the module docstring).

    The parameters are those of :class:`fimrs.NMPC` that define the NLP; see there.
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
        substeps: int = 1,
        measurements_per_step: float = 1.0,
        info_scale=None,
        info_mask=None,
        attitude_error: str = "rotvec",
        du_max=None,
        x_max=None,
        soft_weight: float = 1e3,
    ) -> None:
        if not is_model(model):
            raise fail("model", f"a fimrs model ({KNOWN_MODELS})", type(model).__name__)
        self.model = model
        nu, nth = model.nu, model.ntheta
        self.ne = es.error_dim(model)
        self.N = as_positive_int(horizon, "horizon")
        self.dt = as_real(dt, "dt", minimum=0.0, strict=True)
        self.substeps = as_positive_int(substeps, "substeps")
        self.Q = as_psd(Q, "Q", self.ne)
        self.R = as_psd(R, "R", nu)
        self.Q_terminal = None if Q_terminal is None else as_psd(Q_terminal, "Q_terminal", self.ne)
        self.u_min, self.u_max = as_bounds(u_min, u_max, nu)
        self.Sigma = as_spd(Sigma, "Sigma", len(model.measured))
        self.schedule = as_schedule(gamma)
        self.goal = self._check_goal(es.default_goal(model) if goal is None else goal, "goal")
        self.X_ref: np.ndarray | None = None
        self.U_ref: np.ndarray | None = None
        self.criterion = check_criterion(criterion)
        if accumulate not in ACCUMULATE:
            raise fail("accumulate", f"one of {ACCUMULATE}", repr(accumulate))
        self.accumulate = accumulate
        self.weight = as_real(measurements_per_step, "measurements_per_step", minimum=0.0)
        if info_scale is None or (isinstance(info_scale, str) and info_scale == "nominal"):
            self.info_scale = info_scale
        else:
            s = as_vector(info_scale, "info_scale", nth)
            if np.any(s <= 0):
                raise fail("info_scale", "positive values or 'nominal'", s)
            self.info_scale = s
        if info_mask is None:
            self.info_mask = None
        else:
            m = np.asarray(info_mask)
            if m.shape != (nth,) or m.dtype != bool or not m.any():
                raise fail("info_mask", f"{nth} booleans, at least one True", info_mask)
            self.info_mask = [bool(v) for v in m]
        self.attitude_error = es.check_attitude_error(attitude_error)
        self.pos = es.position_indices(model)
        self.pos_tangent = es.tangent_index(model, self.pos)
        self.keep_out = tuple(self._keep_out(k, i) for i, k in enumerate(keep_out))
        self.du_max = None
        if du_max is not None:
            d = as_vector(du_max, "du_max", nu, allow_scalar=True)
            if np.any(d <= 0):
                raise fail("du_max", "positive input-rate limits (per interval)", d)
            self.du_max = d
        self.soft = None
        if x_max is not None:
            xm = np.array(x_max, dtype=float)
            if xm.shape != (model.nx,) or np.any(np.isnan(xm)) or np.any(xm <= 0):
                raise fail("x_max", f"{model.nx} positive bounds (inf: none)", x_max)
            idx = np.flatnonzero(np.isfinite(xm))
            if not (math.isfinite(soft_weight) and soft_weight > 0):
                raise fail("soft_weight", "a positive penalty weight", soft_weight)
            if idx.size:
                self.soft = SoftBounds(idx, es.tangent_index(model, idx), xm[idx], soft_weight)

    # ------------------------------------------------------------------ validation
    def _check_goal(self, goal, what: str) -> np.ndarray:
        g = as_vector(goal, what, self.model.nx)
        q = self.model.quaternion
        if q is not None:
            nq = float(np.linalg.norm(g[q : q + 4]))
            if abs(nq - 1.0) > 1e-6:
                raise fail(f"{what}[{q}:{q + 4}]", "a unit quaternion", f"norm {nq}")
        return g

    def set_goal(self, goal) -> None:
        """Replace the goal state (validated as in the constructor; keep-out spheres too)."""
        g = self._check_goal(goal, "goal")
        for i, ko in enumerate(self.keep_out):
            self._goal_outside(g, ko.center, ko.radius, i)
        self.goal = g

    def set_reference(self, X_ref=None, U_ref=None, *, what: str = "X_ref") -> None:
        """A time-varying reference for the nodes ``x_1..x_N`` and inputs ``u_0..u_{N-1}``.

        ``X_ref`` has shape ``(N, nx)`` (or ``(N+1, nx)``, whose first row is dropped);
        ``U_ref`` has shape ``(N, nu)``. ``None`` returns to the constant goal (states) or
        to zero input. The γ schedule keeps measuring the current error to the goal.
        """
        N, nx, nu = self.N, self.model.nx, self.model.nu
        if X_ref is None:
            self.X_ref = None
        else:
            X = np.array(X_ref, dtype=float)
            if X.ndim == 2 and X.shape == (N + 1, nx):
                X = X[1:]
            if X.shape != (N, nx):
                raise fail(what, f"shape ({N}, {nx}) or ({N + 1}, {nx})", f"shape {X.shape}")
            if not np.all(np.isfinite(X)):
                raise fail(what, "finite values", "non-finite entries")
            q = self.model.quaternion
            if q is not None:
                nq = np.linalg.norm(X[:, q : q + 4], axis=1)
                if np.any(np.abs(nq - 1.0) > 1e-3):
                    bad = float(nq[np.argmax(np.abs(nq - 1.0))])
                    where = f"{what}[:, {q}:{q + 4}]"
                    raise fail(where, "unit quaternions (within 1e-3)", f"norm {bad}")
                X[:, q : q + 4] /= nq[:, None]
            self.X_ref = X
        if U_ref is None:
            self.U_ref = None
        else:
            U = np.array(U_ref, dtype=float)
            if U.shape != (N, nu):
                raise fail("U_ref", f"shape ({N}, {nu})", f"shape {U.shape}")
            if not np.all(np.isfinite(U)):
                raise fail("U_ref", "finite values", "non-finite entries")
            self.U_ref = U

    def set_weights(self, Q=None, R=None, Q_terminal=None) -> None:
        """Replace tracking weights (``None`` keeps a weight; validated as in the constructor)."""
        newQ = self.Q if Q is None else as_psd(Q, "Q", self.ne)
        newR = self.R if R is None else as_psd(R, "R", self.model.nu)
        newQN = self.Q_terminal if Q_terminal is None else as_psd(Q_terminal, "Q_terminal", self.ne)
        self.Q, self.R, self.Q_terminal = newQ, newR, newQN

    def set_bounds(self, u_min, u_max) -> None:
        """Replace the input bounds (finite, ``u_min < u_max``)."""
        self.u_min, self.u_max = as_bounds(u_min, u_max, self.model.nu)

    def set_sigma(self, Sigma) -> None:
        """Replace the measurement covariance of the FIM (SPD)."""
        self.Sigma = as_spd(Sigma, "Sigma", len(self.model.measured))

    def _goal_outside(self, goal: np.ndarray, c: np.ndarray, r: float, i: int) -> None:
        d = float(np.linalg.norm(goal[self.pos] - c))
        if d <= r:
            raise fail(
                f"keep_out[{i}]",
                "a sphere that does not contain the goal",
                f"goal at distance {d:.6g} <= radius {r:.6g}",
            )

    def _keep_out(self, item, i: int) -> KeepOut:
        try:
            center, radius = item
        except (TypeError, ValueError):
            raise fail(f"keep_out[{i}]", "a (center, radius) pair", item) from None
        c = as_vector(center, f"keep_out[{i}] center", self.pos.size)
        r = float(radius)
        if not (math.isfinite(r) and r > 0):
            raise fail(f"keep_out[{i}] radius", "a positive finite radius", radius)
        self._goal_outside(self.goal, c, r, i)
        return KeepOut(c, r)

    def check(self, x, theta, P_theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validate a solve's inputs; returns ``(x, theta, prior_information)``."""
        m = self.model
        x = as_vector(x, "x", m.nx)
        theta = as_vector(theta, "theta", m.ntheta)
        if np.any(theta[m.positive] <= 0):
            raise fail("theta", "strictly positive mass and inertias", theta)
        q = m.quaternion
        if q is not None:
            nq = float(np.linalg.norm(x[q : q + 4]))
            if abs(nq - 1.0) > 1e-3:
                raise fail(f"x[{q}:{q + 4}]", "a unit quaternion (within 1e-3)", f"norm {nq}")
        P = as_spd(P_theta, "P_theta", m.ntheta)
        prior = np.linalg.inv(P)
        return x, theta, 0.5 * (prior + prior.T)

    def gamma(self, t: float, x: np.ndarray, P_theta: np.ndarray) -> float:
        """``γ`` of the schedule at ``(t, e(x), P_θ)``; must be finite and >= 0."""
        e = self.error(x[None, :])[0]
        g = float(self.schedule(float(t), e, np.asarray(P_theta, dtype=float)))
        if not (math.isfinite(g) and g >= 0):
            raise fail("gamma schedule", "a finite value >= 0", g)
        return g

    def check_inputs(self, U) -> np.ndarray:
        """Validate an input sequence ``(N, nu)``."""
        try:
            U = np.array(U, dtype=float)
        except (TypeError, ValueError):
            what = f"an ({self.N}, {self.model.nu}) array"
            raise fail("u_guess", what, type(U).__name__) from None
        if U.shape != (self.N, self.model.nu):
            raise fail("u_guess", f"shape ({self.N}, {self.model.nu})", f"shape {U.shape}")
        if not np.all(np.isfinite(U)):
            raise fail("u_guess", "finite values", "non-finite entries")
        return U

    # ------------------------------------------------------------------ cost
    def error(self, X: np.ndarray) -> np.ndarray:
        """Errors ``e`` of states ``X (n, nx)`` to the goal (see :mod:`fimrs.error_state`)."""
        return es.error(self.model, X, self.goal, self.attitude_error)

    def node_targets(self) -> np.ndarray:
        """The targets of the nodes ``x_1..x_N``: the reference, or the goal ``(N, nx)``."""
        if self.X_ref is not None:
            return self.X_ref
        return np.broadcast_to(self.goal, (self.N, self.model.nx))

    def node_error(self, Xn: np.ndarray) -> np.ndarray:
        """Errors of the nodes ``Xn = X[1:] (N, nx)`` to their targets, ``(N, ne)``."""
        return es.error(self.model, Xn, self.node_targets(), self.attitude_error)

    def node_error_jacobian(self, Xn: np.ndarray) -> np.ndarray:
        """``∂e/∂δx`` at the nodes ``Xn = X[1:]``, shape ``(N, ne, ne)``."""
        return es.error_jacobian(self.model, Xn, self.node_targets(), self.attitude_error)

    def attitude_cut_side(self, Xn: np.ndarray, targets=None) -> np.ndarray | None:
        """Scalar part of ``q_target* ⊗ q`` at the nodes (its sign flips at 180° error).

        ``targets`` defaults to :meth:`node_targets`; ``None`` for models without a
        quaternion.
        """
        q = self.model.quaternion
        if q is None:
            return None
        g = self.node_targets() if targets is None else targets
        return es.error_quaternion_scalar(Xn, g, q)

    def input_error(self, U: np.ndarray) -> np.ndarray:
        """``u − u_ref`` (``u`` when there is no input reference)."""
        return U if self.U_ref is None else U - self.U_ref

    def scale_for(self, theta: np.ndarray):
        """The ``scale`` argument of :func:`fimrs.info_cost` for this estimate."""
        if isinstance(self.info_scale, str):
            return theta
        return self.info_scale

    def tracking(self, X: np.ndarray, U: np.ndarray) -> float:
        """``Σ_i e_iᵀ Q e_i + Δu_{i-1}ᵀ R Δu_{i-1}`` (+ terminal) for states ``X (N+1, nx)``.

        ``e_i`` is the error to the node's target (:meth:`node_targets`) and ``Δu`` the
        input minus its reference (:meth:`input_error`); the soft-bound penalty
        (:meth:`soft_penalty`) is included.
        """
        e = self.node_error(X[1:])
        du = self.input_error(U)
        J = float(np.einsum("ki,ij,kj->", e, self.Q, e)) + float(
            np.einsum("ki,ij,kj->", du, self.R, du)
        )
        if self.Q_terminal is not None:
            J += float(e[-1] @ self.Q_terminal @ e[-1])
        return J + self.soft_penalty(X)

    def soft_penalty(self, X: np.ndarray) -> float:
        """``weight · Σ max(0, |x_{k,i}| − bound_i)`` over the nodes ``x_1..x_N`` (0 if none)."""
        if self.soft is None:
            return 0.0
        over = np.abs(X[1:, self.soft.index]) - self.soft.bound
        return self.soft.weight * float(np.sum(np.maximum(over, 0.0)))

    def rate_feasible(self, U: np.ndarray, u_prev: np.ndarray | None) -> np.ndarray:
        """``U`` clipped in sequence so that ``|u_k − u_{k−1}| <= du_max`` (from ``u_prev``)."""
        if self.du_max is None:
            return U
        out = self.clip(U)
        prev = u_prev
        for k in range(len(out)):
            if prev is not None:
                lo = np.maximum(prev - self.du_max, self.u_min)
                hi = np.minimum(prev + self.du_max, self.u_max)
                out[k] = np.clip(out[k], lo, hi)
            prev = out[k]
        return out

    def information(self, x0, U, theta, prior, gradient: bool = False):
        """``Σ_i crit(F_i)`` (or the terminal criterion) and optionally its input gradient."""
        return info_cost(
            self.model,
            x0,
            U,
            theta,
            self.dt,
            self.Sigma,
            prior,
            self.criterion,
            self.accumulate,
            self.substeps,
            weights=self.weight,
            scale=self.scale_for(theta),
            mask=self.info_mask,
            gradient=gradient,
        )

    def evaluate(
        self, x0, U, theta, prior, gamma: float, tracking=None
    ) -> tuple[float, float, float]:
        """``(J, tracking, Σ crit)`` of inputs ``U`` (``J = tracking + γ Σ crit``).

        ``tracking(X, U)`` replaces :meth:`tracking` (e.g. a planner's Rust evaluation of
        the same cost, so that its plans and this evaluation agree to the last bit).
        """
        X = self.model.propagate(x0, U, theta, self.dt, self.substeps)
        track = (self.tracking if tracking is None else tracking)(X, U)
        info, _ = self.information(x0, U, theta, prior)
        return track + gamma * info, track, info

    def generic_rollouts(self, count: int = 2, seed: int = 12345) -> list:
        """Rollouts (two intervals) at random generic states, inputs and parameters.

        Entries of ``A_k``, ``B_k``, ``Θ_k`` that are zero at all of them are structural
        zeros of the RK4 map (the forward-mode derivatives give exact zeros), which the
        planners use to fix sparsity patterns.
        """
        m = self.model
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(count):
            x = rng.normal(size=m.nx)
            q = m.quaternion
            if q is not None:
                x[q : q + 4] /= np.linalg.norm(x[q : q + 4])
            U = rng.normal(size=(2, m.nu))
            out.append(m.rollout(x, U, 1.0 + rng.random(m.ntheta), self.dt, self.substeps))
        return out

    def violation(self, X: np.ndarray) -> float:
        """Total keep-out violation ``Σ_k max(0, radius − |r_k − c|)`` over ``x_1..x_N``."""
        v = 0.0
        for ko in self.keep_out:
            d = np.linalg.norm(X[1:, self.pos] - ko.center, axis=1)
            v += float(np.sum(np.maximum(ko.radius - d, 0.0)))
        return v

    # ------------------------------------------------------------------ initial guess
    def initial_guess(self, t: float, previous: tuple[float, np.ndarray] | None) -> np.ndarray:
        """The guess of a solve at time ``t``.

        The previous plan ``(t_prev, U_prev)`` shifted by the elapsed intervals
        ``⌊(t − t_prev)/dt + ½⌋`` (zero tail; halves round up, not to even); zeros on a
        cold start or when the elapsed time is negative or beyond the horizon; clipped
        to the bounds.
        """
        U = np.zeros((self.N, self.model.nu))
        if previous is not None:
            t_prev, U_prev = previous
            k = self.elapsed_intervals(t, t_prev)
            if 0 <= k <= self.N:
                U = self.shifted(U_prev, k)
        return self.clip(U)

    def elapsed_intervals(self, t: float, t_prev: float) -> int:
        """Planning intervals between ``t_prev`` and ``t``, rounded half up."""
        return math.floor((t - t_prev) / self.dt + 0.5)

    def shifted(self, U: np.ndarray, k: int) -> np.ndarray:
        """``U`` shifted ``k`` intervals ahead, the tail padded with zero input (clipped)."""
        out = np.zeros_like(U)
        if k < self.N:
            out[: self.N - k] = U[k:]
        return self.clip(out)

    def clip(self, U: np.ndarray) -> np.ndarray:
        return np.clip(U, self.u_min, self.u_max)

    def probe(self, idle: np.ndarray, amplitude: float) -> np.ndarray:
        """The excitation probe of the idle input channels ``idle`` (boolean ``(nu,)``).

        A zero-mean pattern ``a_j sin(4π (k + ½) / N)`` (two periods over the horizon, so
        it adds no net momentum) with ``a_j = amplitude · (u_max − u_min)_j / 2``, zero in
        the other channels. See :class:`fimrs.NMPC` (the zero-input pitfall).
        """
        k = np.arange(self.N)
        s = np.sin(4.0 * np.pi * (k + 0.5) / self.N)
        out = np.zeros((self.N, self.model.nu))
        half = 0.5 * (self.u_max - self.u_min)
        out[:, idle] = np.outer(s, amplitude * half[idle])
        return out
