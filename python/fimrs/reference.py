"""The casadi/IPOPT reference planner: the same discretized NLP as :class:`fimrs.NMPC`.

:class:`CasadiNMPC` takes the same constructor arguments and returns the same
:class:`fimrs.Plan`. It states the problem of :mod:`fimrs.problem` in casadi with
multiple shooting and solves it with IPOPT (exact Hessian):

* decision variables ``U``, the states ``x_1..x_N``, the sensitivity entries
  ``φ_k[i, j]`` that the FIM needs (the rows that the measured rows depend on through
  the RK4 map, and of those only the structurally non-zero ones: 12 of 52 for
  RigidBody6 with inertial-frame forces) and the accumulated FIMs ``F_1..F_N``
  (upper triangles), all lifted so that the Hessian stays banded;
* shooting constraints ``x_{k+1} = RK4(x_k, u_k, θ)`` (:func:`fimrs.casadi_models.casadi_rk4_step`,
  the same map as the Rust core), ``φ_{k+1} = A_k φ_k + Θ_k`` with ``A_k``, ``Θ_k`` the
  casadi Jacobians of that map, and ``F_k = F_{k−1} + w φ_kᵀ Cᵀ Σ⁻¹ C φ_k``, ``F_0 = P_θ⁻¹``;
* the cost ``J`` of :mod:`fimrs.problem` and the keep-out constraints
  ``|r_k − c|² >= radius²``.

The NLP is built once per planner with ``x_0``, ``θ̂``, ``P_θ⁻¹``, ``γ`` and the
information scaling as parameters. Warm start: the previous plan shifted by the elapsed
intervals (the same guess as fimrs's, :meth:`fimrs.problem.Problem.initial_guess`),
with the states, sensitivities and FIMs of its Rust rollout, so the start is consistent.

casadi is imported when a planner is built, not when :mod:`fimrs` is imported.
Criteria ``"A"`` and ``"D"`` are supported (``"E"``, the largest eigenvalue, is not
smooth).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from fimrs import error_state as es
from fimrs._core import fisher_information
from fimrs.errors import as_positive_int, fail
from fimrs.feedback import feedback_guess
from fimrs.gamma import Schedule
from fimrs.models import ModelDescription
from fimrs.nmpc import Plan, Status
from fimrs.problem import Problem

__all__ = ["CasadiNMPC", "MAX_NTHETA"]

#: The most parameters the casadi reference is built for (see :class:`CasadiNMPC`).
MAX_NTHETA = 4


def _needed_sensitivities(problem: Problem) -> np.ndarray:
    """Boolean ``(nx, ntheta)`` mask of the ``φ`` entries the FIM depends on."""
    model = problem.model
    A_pat = np.zeros((model.nx, model.nx), dtype=bool)
    T_pat = np.zeros((model.nx, model.ntheta), dtype=bool)
    for r in problem.generic_rollouts():
        A_pat |= np.any(r.A != 0, axis=0)
        T_pat |= np.any(r.theta_jac != 0, axis=0)
    rows = np.zeros(model.nx, dtype=bool)
    rows[model.measured] = True
    while True:  # rows that the needed rows depend on
        new = rows | np.any(A_pat[rows], axis=0)
        if np.array_equal(new, rows):
            break
        rows = new
    nz = T_pat.copy()
    while True:  # structurally non-zero entries of φ_k = A φ_{k-1} + Θ
        new = nz | ((A_pat.astype(int) @ nz.astype(int)) > 0)
        if np.array_equal(new, nz):
            break
        nz = new
    return nz & rows[:, None]


def _casadi_error(model: ModelDescription, x: Any, g: np.ndarray, attitude: str) -> Any:
    """The error of :func:`fimrs.error_state.error` to the goal ``g`` as a casadi expression.

    The quaternion ``x[q:q+4]`` (if any) gives the three attitude components, the angles a
    wrapped difference, every other state a plain difference.
    """
    import casadi as ca

    q, angles = model.quaternion, set(model.angles)
    parts: list[Any] = []
    i = 0
    while i < model.nx:
        if i == q:
            gc = [-g[q], -g[q + 1], -g[q + 2], g[q + 3]]
            qe = ca.mtimes(ca.DM(es.quat_left(np.array(gc))), x[q : q + 4])
            s = ca.if_else(qe[3] >= 0, 1.0, -1.0)
            eq = s * qe[0:3]
            if attitude == "rotvec":
                eq = _casadi_log_scale(s * qe) * eq
            parts.append(eq)
            i += 4
            continue
        d = x[i] - g[i]
        parts.append(ca.atan2(ca.sin(d), ca.cos(d)) if i in angles else d)
        i += 1
    return ca.vertcat(*parts)


def _casadi_log_scale(qe):
    """``k`` with ``Log(q_e) = k·vec(q_e)`` (scalar part ``w >= 0``), casadi-differentiable.

    The same formulas as :mod:`fimrs.error_state`; both branches are evaluated by casadi,
    so each is kept finite (with its derivatives) where it is not selected.
    """
    import casadi as ca

    v2 = ca.dot(qe[0:3], qe[0:3])
    w = qe[3]
    n = ca.sqrt(ca.fmax(v2, 1e-30))
    series = 2.0 / w * (1.0 - v2 / (3.0 * w * w))
    return ca.if_else(n < 1e-6 * ca.fmax(w, 1e-6), series, 2.0 * ca.atan2(n, w) / n)


class CasadiNMPC:
    """IPOPT on the same discretized NLP as :class:`fimrs.NMPC` (the oracle and baseline).

    Parameters
    ----------
    model, horizon, dt, Q, R, Q_terminal, u_min, u_max, Sigma, gamma, goal, criterion,
    accumulate, keep_out, substeps, measurements_per_step, info_scale, info_mask :
        As in :class:`fimrs.NMPC`; they define the NLP and the initial guess.
    mode : str, optional
        Accepted for signature compatibility; IPOPT always solves to ``tol``.
    max_iter : int, optional
        IPOPT iteration cap.
    tol : float, optional
        IPOPT's ``tol``.
    time_limit : float, optional
        IPOPT's ``max_wall_time`` (s).
    ipopt_options : dict, optional
        Extra IPOPT options (``{"ipopt.xxx": value}`` keys are passed through).
    warm_duals : bool, optional
        Warm-start IPOPT's multipliers too (shifted like the inputs), with
        ``warm_start_init_point`` and ``mu_init = 1e-4``; otherwise only the primal guess.
    attitude_error, du_max, x_max, soft_weight, globalize :
        As in :class:`fimrs.NMPC` (the same error map, rate limits, soft state bounds
        with slacks, and initialization strategy).
    **_ignored :
        The SQP's algorithm options (``qp_tol``, ``rho``, ``excitation``, ...) are
        accepted and ignored, so that one set of keyword arguments builds either planner.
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
        max_iter: int = 500,
        tol: float = 1e-9,
        substeps: int = 1,
        measurements_per_step: float = 1.0,
        info_scale=None,
        info_mask=None,
        time_limit: float | None = None,
        ipopt_options: dict[str, Any] | None = None,
        warm_duals: bool = True,
        attitude_error: str = "rotvec",
        du_max=None,
        x_max=None,
        soft_weight: float = 1e3,
        globalize: bool = True,
        **_ignored: Any,
    ) -> None:
        import casadi as ca  # noqa: F401  (fail early if casadi is missing)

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
        if self.problem.criterion == "E":
            raise fail("criterion", "'A' or 'D' for the casadi reference", "'E'")
        if model.ntheta > MAX_NTHETA:
            # the criterion is written with explicit minors, whose cofactor expansion grows
            # like ntheta! (about 2e7 instructions per node for 10 parameters): refuse
            # before building, instead of exhausting memory
            raise fail(
                "CasadiNMPC model",
                f"at most {MAX_NTHETA} parameters (the casadi reference writes the "
                "criterion with explicit minors)",
                f"{model.ntheta} ({model.name})",
            )
        if mode not in ("sqp", "rti"):
            raise fail("mode", "'sqp' or 'rti'", repr(mode))
        self.max_iter = as_positive_int(max_iter, "max_iter")
        if not (math.isfinite(tol) and tol > 0):
            raise fail("tol", "a positive number", tol)
        self.tol = float(tol)
        self.time_limit = time_limit
        self.ipopt_options = dict(ipopt_options or {})
        self.warm_duals = bool(warm_duals)
        self._u_prev: np.ndarray | None = None
        self.globalize = bool(globalize)
        self._warm: tuple[float, np.ndarray] | None = None
        self._build()

    # ------------------------------------------------------------------ NLP
    def _stage_functions(self):
        """casadi Functions of one stage: error, RK4, sensitivity step, criterion."""
        import casadi as ca

        from fimrs.casadi_models import casadi_rk4_step

        p, m = self.problem, self.problem.model
        nx, nu, nth = m.nx, m.nu, m.ntheta
        x = ca.SX.sym("x", nx)
        u = ca.SX.sym("u", nu)
        th = ca.SX.sym("theta", nth)
        step = casadi_rk4_step(m, p.dt, p.substeps)
        xn = step(x, u, th)
        # error to the goal
        err = _casadi_error(m, x, p.goal, p.attitude_error)
        self._f_err = ca.Function("err", [x], [err])
        self._f_step = ca.Function("step", [x, u, th], [xn])
        # sensitivity step on the needed entries
        nphi = int(self._phi_mask.sum())
        phv = ca.SX.sym("phi", nphi)
        phi = self._phi_matrix(phv)
        A = ca.jacobian(xn, x)
        Th = ca.jacobian(xn, th)
        phin = ca.mtimes(A, phi) + Th
        self._f_phi = ca.Function("phi_step", [x, u, th, phv], [phin[self._mask_index()]])
        # FIM increment and criterion
        C = np.zeros((len(m.measured), nx))
        C[np.arange(len(m.measured)), m.measured] = 1.0
        Minfo = p.weight * C.T @ np.linalg.inv(p.Sigma) @ C
        # The FIM variables are stored divided by f_s (the information of one unit of
        # sensitivity) so that IPOPT sees O(1) shooting constraints.
        self._f_s = f_s = max(1.0, float(np.max(np.abs(Minfo))))
        inc = self._sym_vec(ca.mtimes([phi.T, ca.DM(Minfo / f_s), phi]))
        self._f_inc = ca.Function("inc", [phv], [inc])
        fv = ca.SX.sym("F", nth * (nth + 1) // 2)
        D = ca.SX.sym("D", nth)
        F = f_s * self._sym_mat(fv)
        Ft = ca.mtimes([ca.diag(D), F, ca.diag(D)])
        # Explicit minors instead of a symbolic inverse keep the expression (and its exact
        # Hessian) small: with S the selected parameters,
        #   tr(F̃⁻¹)_S = Σ_{i∈S} det F̃_{−i,−i} / det F̃,
        #   log det (F̃⁻¹)_S = log det F̃_{−S,−S} − log det F̃   (Schur complement).
        sel = [i for i in range(nth) if p.info_mask is None or p.info_mask[i]]
        rest = [i for i in range(nth) if i not in sel]
        detF = ca.det(Ft)
        if p.criterion == "A":
            crit = 0
            for i in sel:
                keep = [j for j in range(nth) if j != i]
                crit += ca.det(Ft[keep, keep]) if keep else 1.0
            crit = crit / detF
        else:
            crit = (ca.log(ca.det(Ft[rest, rest])) if rest else 0.0) - ca.log(detF)
        self._f_crit = ca.Function("crit", [fv, D], [crit])

    def _mask_index(self) -> list[int]:
        # column-major (casadi) linear indices of the needed φ entries, in row-major order
        nx = self.problem.model.nx
        r, c = np.nonzero(self._phi_mask)
        return [int(ci * nx + ri) for ri, ci in zip(r, c, strict=True)]

    def _phi_matrix(self, phv):
        import casadi as ca

        m = self.problem.model
        phi = ca.SX.zeros(m.nx, m.ntheta)
        for n, (i, j) in enumerate(zip(*np.nonzero(self._phi_mask), strict=True)):
            phi[int(i), int(j)] = phv[n]
        return phi

    def _sym_vec(self, F):
        import casadi as ca

        n = F.shape[0]
        return ca.vertcat(*[F[i, j] for i in range(n) for j in range(i, n)])

    def _sym_mat(self, fv):
        import casadi as ca

        n = self.problem.model.ntheta
        F = ca.SX.zeros(n, n)
        k = 0
        for i in range(n):
            for j in range(i, n):
                F[i, j] = fv[k]
                F[j, i] = fv[k]
                k += 1
        return F

    def _build(self) -> None:
        import casadi as ca

        p, m = self.problem, self.problem.model
        nx, nu, nth, N = m.nx, m.nu, m.ntheta, p.N
        self._phi_mask = _needed_sensitivities(p)
        self._stage_functions()
        nphi = int(self._phi_mask.sum())
        nf = nth * (nth + 1) // 2
        self._sizes = (nu, nx, nphi, nf)
        # parameters: x0, theta, prior (upper triangle), gamma, scale
        x0 = ca.SX.sym("x0", nx)
        th = ca.SX.sym("theta", nth)
        F0 = ca.SX.sym("F0", nf)
        gam = ca.SX.sym("gamma")
        D = ca.SX.sym("D", nth)
        u_prev = ca.SX.sym("u_prev", nu)
        par = ca.vertcat(x0, th, F0, gam, D, u_prev)
        # variables, stage-interleaved: [u_k, x_{k+1}, φ_{k+1}, F_{k+1}, s_{k+1}] with s
        # the slacks of the soft state bounds
        soft = p.soft
        nsb = 0 if soft is None else soft.index.size
        nrate = 0 if p.du_max is None else nu
        nb = nu + nx + nphi + nf + nsb
        w = ca.SX.sym("w", N * nb)
        Q, R = ca.DM(p.Q), ca.DM(p.R)
        QN = None if p.Q_terminal is None else ca.DM(p.Q_terminal)
        J_track = 0
        J_info = 0
        g = []
        x_prev, phi_prev, F_prev, u_last = x0, ca.SX.zeros(nphi), F0, u_prev
        for k in range(N):
            o = k * nb
            u = w[o : o + nu]
            x = w[o + nu : o + nu + nx]
            ph = w[o + nu + nx : o + nu + nx + nphi]
            F = w[o + nu + nx + nphi : o + nb - nsb]
            sl = w[o + nb - nsb : o + nb]
            g.append(x - self._f_step(x_prev, u, th))
            g.append(ph - self._f_phi(x_prev, u, th, phi_prev))
            g.append(F - F_prev - self._f_inc(ph))
            for ko in p.keep_out:
                d = x[p.pos] - ca.DM(ko.center)
                g.append(ca.dot(d, d) - ko.radius**2)
            if nrate:
                g.append(u - u_last)
            if nsb:  # |x_i| <= bound + s_i, s >= 0 (exact L1 penalty)
                xi = x[[int(i) for i in soft.index]]
                g.append(xi - sl)
                g.append(xi + sl)
                J_track += soft.weight * ca.sum1(sl)
            e = self._f_err(x)
            J_track += ca.bilin(Q, e, e) + ca.bilin(R, u, u)
            u_last = u
            if p.accumulate == "sum" or k == N - 1:
                J_info += self._f_crit(F, D)
            x_prev, phi_prev, F_prev = x, ph, F
        if QN is not None:
            e = self._f_err(x_prev)
            J_track += ca.bilin(QN, e, e)
        J = J_track + gam * J_info
        g = ca.vertcat(*g)
        n_ko = len(p.keep_out)
        ng_stage = nx + nphi + nf + n_ko + nrate + 2 * nsb
        lbg = np.zeros((N, ng_stage))
        ubg = np.zeros((N, ng_stage))
        o = nx + nphi + nf
        ubg[:, o : o + n_ko] = np.inf
        o += n_ko
        if nrate:
            lbg[:, o : o + nu], ubg[:, o : o + nu] = -p.du_max, p.du_max
            o += nu
        if nsb:
            lbg[:, o : o + nsb], ubg[:, o : o + nsb] = -np.inf, soft.bound
            lbg[:, o + nsb : o + 2 * nsb], ubg[:, o + nsb : o + 2 * nsb] = -soft.bound, np.inf
        self._rate_rows = nx + nphi + nf + n_ko  # first rate row of a stage
        self._lbg, self._ubg = lbg.ravel(), ubg.ravel()
        lbx = np.full((N, nb), -np.inf)
        ubx = np.full((N, nb), np.inf)
        lbx[:, :nu] = p.u_min
        ubx[:, :nu] = p.u_max
        lbx[:, nb - nsb :] = 0.0
        self._lbx, self._ubx = lbx.ravel(), ubx.ravel()
        self._nb = nb
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.tol": self.tol,
            "ipopt.max_iter": self.max_iter,
        }
        if self.time_limit is not None:
            opts["ipopt.max_wall_time"] = float(self.time_limit)
        opts.update(self.ipopt_options)
        self._nlp = {"x": w, "p": par, "f": J, "g": g}
        self._opts = opts
        self._ng_stage = ng_stage
        self._solver = ca.nlpsol("fimrs_reference", "ipopt", self._nlp, opts)
        self._warm_solver = None
        self._f_parts = ca.Function("parts", [w, par], [J_track, J_info])

    def _warm_nlpsol(self):
        """IPOPT set up for a primal-dual warm start (built on first use)."""
        import casadi as ca

        if self._warm_solver is None:
            opts = dict(self._opts)
            opts.setdefault("ipopt.warm_start_init_point", "yes")
            for k in (
                "bound_push",
                "bound_frac",
                "mult_bound_push",
                "slack_bound_push",
                "slack_bound_frac",
            ):
                opts.setdefault(f"ipopt.warm_start_{k}", 1e-6)
            opts.setdefault("ipopt.mu_init", 1e-4)
            opts.update(self.ipopt_options)
            self._warm_solver = ca.nlpsol("fimrs_reference_warm", "ipopt", self._nlp, opts)
        return self._warm_solver

    def _shift_stages(self, a: np.ndarray, width: int, k: int) -> np.ndarray:
        """A stage-ordered vector shifted ``k`` stages ahead, zero tail."""
        a = a.reshape(self.problem.N, width)
        out = np.zeros_like(a)
        if k < self.problem.N:
            out[: self.problem.N - k] = a[k:]
        return out.ravel()

    # ------------------------------------------------------------------ helpers
    def _soft_slacks(self, X: np.ndarray) -> np.ndarray:
        """The optimal slacks ``max(0, |x_i| − bound_i)`` of the nodes ``X (N, nx)``."""
        sb = self.problem.soft
        if sb is None:
            return np.zeros((X.shape[0], 0))
        return np.maximum(np.abs(X[:, sb.index]) - sb.bound, 0.0)

    def _params(self, x, theta, prior, gamma, u_prev=None) -> np.ndarray:
        nth = self.problem.model.ntheta
        iu = np.triu_indices(nth)
        D = self.problem.scale_for(theta)
        D = np.ones(nth) if D is None else np.asarray(D, dtype=float)
        up = np.zeros(self.problem.model.nu) if u_prev is None else u_prev
        return np.concatenate([x, theta, prior[iu] / self._f_s, [gamma], D, up])

    def _lift(self, x, U, theta, prior) -> np.ndarray:
        """The variable vector of inputs ``U`` and their Rust rollout (consistent start)."""
        p, m = self.problem, self.problem.model
        nu, nx, nphi, nf = self._sizes
        roll = m.rollout(x, U, theta, p.dt, p.substeps)
        F = fisher_information(roll, p.Sigma, prior, weights=p.weight)
        iu = np.triu_indices(m.ntheta)
        Fv = F[:, iu[0], iu[1]] / self._f_s
        S = self._soft_slacks(roll.x[1:])
        w = np.concatenate([U, roll.x[1:], roll.phi[1:][:, self._phi_mask], Fv, S], axis=1)
        return w.ravel()

    def reset(self) -> None:
        """Forget the warm start."""
        self._warm = None

    # ------------------------------------------------------------------ API
    def solve(self, x, theta, P_theta, t: float, *, u_guess=None, u_prev=None) -> Plan:
        """Solve the NLP with IPOPT; the same signature and result as :meth:`fimrs.NMPC.solve`.

        The same initialization strategy as :class:`fimrs.NMPC`: on a cold start with
        ``γ > 0``, IPOPT also solves the ``γ = 0`` problem from the guess and from the
        feedback guess (the goal's LQR flown closed loop, :mod:`fimrs.feedback`) and
        continues from each solution at ``γ``; the plan with the lowest ``J`` is kept.

        The status is ``"converged"`` when IPOPT reports success, ``"max_iter"`` or
        ``"time_limit"`` when it stops on its budget, and ``"qp_failed"`` otherwise (the
        plan is then the initial guess if IPOPT's iterate is unusable).
        """
        t_start = time.perf_counter()
        p = self.problem
        x, theta, prior = p.check(x, theta, P_theta)
        gamma = p.gamma(t, x, P_theta)
        if u_guess is not None:
            U0 = p.clip(p.check_inputs(u_guess))
        else:
            U0 = p.initial_guess(t, None if self._warm is None else self._warm[:2])
        k = None if self._warm is None else p.elapsed_intervals(t, self._warm[0])
        if u_prev is not None:
            u_prev = p.clip(np.asarray(u_prev, dtype=float).reshape(p.model.nu))
        elif k == 1:
            u_prev = self._warm[1][0].copy()
        self._u_prev = u_prev
        U0 = p.rate_feasible(U0, u_prev)
        shift = (
            k if (u_guess is None and self.warm_duals and k is not None and 0 <= k <= p.N) else None
        )
        U, status, iters = self._ipopt(x, theta, prior, gamma, U0, shift)
        J = p.evaluate(x, U, theta, prior, gamma)[0]
        cold = self._warm is None and u_guess is None
        if self.globalize and gamma > 0 and cold:
            for start in (U0, feedback_guess(p, x, theta, self._u_prev)):
                if start is None:
                    continue
                duals = self._duals
                U_h, status_h, J_h, it_h = self._continuation(x, theta, prior, gamma, start)
                iters += it_h
                if J_h < J:
                    U, status, J = U_h, status_h, J_h
                else:
                    self._duals = duals
        J, track, info = p.evaluate(x, U, theta, prior, gamma)
        self._warm = (float(t), U.copy())
        X = p.model.propagate(x, U, theta, p.dt, p.substeps)
        info_term = gamma * info if gamma > 0 else 0.0
        return Plan(
            u=U,
            x=X,
            cost=track + info_term,
            tracking_cost=track,
            info_cost=info_term,
            information=info,
            gamma=gamma,
            status=status,
            iterations=iters,
            qp_iterations=0,
            solve_time=time.perf_counter() - t_start,
            timing={"nlp": time.perf_counter() - t_start},
            violation=p.violation(X),
        )

    def _continuation(self, x, theta, prior, gamma: float, U0):
        """IPOPT at ``γ = 0`` from ``U0``, continued at ``γ``: ``(U, status, J, iterations)``."""
        U_track, _, it0 = self._ipopt(x, theta, prior, 0.0, U0, None)
        U, status, it1 = self._ipopt(x, theta, prior, gamma, U_track, None)
        J = self.problem.evaluate(x, U, theta, prior, gamma)[0]
        return U, status, J, it0 + it1

    def _ipopt(self, x, theta, prior, gamma: float, U0, shift: int | None):
        """One IPOPT solve from ``U0`` (multipliers shifted by ``shift`` stages if given).

        Returns ``(U, status, iterations)``; ``U`` is ``U0`` if IPOPT's iterate is unusable.
        """
        p = self.problem
        par = self._params(x, theta, prior, gamma, self._u_prev)
        w0 = self._lift(x, U0, theta, prior)
        lbg, ubg = self._lbg, self._ubg
        if p.du_max is not None and self._u_prev is None:  # no limit on u_0
            lbg, ubg = lbg.copy(), ubg.copy()
            r = self._rate_rows
            lbg[r : r + p.model.nu], ubg[r : r + p.model.nu] = -np.inf, np.inf
        args = dict(x0=w0, p=par, lbx=self._lbx, ubx=self._ubx, lbg=lbg, ubg=ubg)
        solver = self._solver
        if shift is not None:
            # shift the multipliers with the primal guess (stage-ordered vectors)
            solver = self._warm_nlpsol()
            args["lam_g0"] = self._shift_stages(self._duals[0], self._ng_stage, shift)
            args["lam_x0"] = self._shift_stages(self._duals[1], self._nb, shift)
        sol = solver(**args)
        self._duals = (np.asarray(sol["lam_g"]).ravel(), np.asarray(sol["lam_x"]).ravel())
        stats = solver.stats()
        ret = str(stats.get("return_status", ""))
        w = np.asarray(sol["x"]).ravel()
        U = p.clip(w.reshape(p.N, self._nb)[:, : p.model.nu])
        if ret in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            status = Status.CONVERGED
        elif ret == "Maximum_Iterations_Exceeded":
            status = Status.MAX_ITER
        elif ret == "Maximum_WallTime_Exceeded":
            status = Status.TIME_LIMIT
        else:
            status = Status.QP_FAILED
        if not np.all(np.isfinite(U)):
            U = U0
        return U, status, int(stats.get("iter_count", 0))

    def evaluate(self, x, theta, P_theta, U, t: float) -> tuple[float, float, float]:
        """``(J, tracking cost, Σ crit)`` of the inputs ``U``, computed in casadi.

        The states, sensitivities and FIMs are propagated with the casadi stage functions
        (independently of the Rust core), then the NLP's own cost function is evaluated.
        """
        p, m = self.problem, self.problem.model
        x, theta, prior = p.check(x, theta, P_theta)
        gamma = p.gamma(t, x, P_theta)
        U = p.check_inputs(U)
        nu, nx, nphi, nf = self._sizes
        iu = np.triu_indices(m.ntheta)
        w = np.zeros((p.N, self._nb))
        xk, phk, Fk = x, np.zeros(nphi), prior[iu] / self._f_s
        for k in range(p.N):
            xn = np.asarray(self._f_step(xk, U[k], theta)).ravel()
            phn = np.asarray(self._f_phi(xk, U[k], theta, phk)).ravel()
            Fn = Fk + np.asarray(self._f_inc(phn)).ravel()
            w[k] = np.concatenate([U[k], xn, phn, Fn, self._soft_slacks(xn[None, :])[0]])
            xk, phk, Fk = xn, phn, Fn
        track, info = self._f_parts(w.ravel(), self._params(x, theta, prior, gamma))
        track, info = float(track), float(info)
        return track + gamma * info, track, info
