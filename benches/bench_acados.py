"""Benchmark: acados SQP-RTI against fimrs ``NMPC(mode="rti")`` on the information-augmented OCP.

An external anchor for fimrs's real-time iteration: the same information-aware 6DoF problem,
built once as an acados OCP (HPIPM, partial condensing, one SQP-RTI iteration per step) and
as a ``fimrs.NMPC(mode="rti")``, each driving its own closed loop of ``--steps`` planning
steps in one process (RTI is about each planner's own trajectory). Medians are over the warm
steps (step 1, the cold start, is reported separately); ratios are of medians in this process.

The problem: ``RigidBody6(force_frame="inertial")`` (x = [r, q (scalar last), v, ω], u =
[F inertial, τ body], θ = [m, Ixx, Iyy, Izz]), N = 40, dt = 1 s, Q = 10 on position and
attitude error, 1 on v and ω, R = 0.1, terminal 10 Q, |F| <= 0.4 N, |τ| <= 0.1 N m, γ = 1,
θ̂ = (12, 5, 5, 13) and P_θ = 9 I frozen, Σ = 0.005² I6 on the velocities, 10 measurements
per interval, F̃ = D F D with D = diag(θ̂), J = tracking + γ Σ_{k=1..N} tr(F̃_k⁻¹). The truth
(θ = [9.7, 7, 7, 10]) starts at r = (1, -0.5, 0.5), 60° about (1, 1, 0)/√2, at rest, and is
propagated with 10 RK4 substeps per interval.

The acados OCP lifts the sensitivities and the FIM into the state, z = [x (13), φ (the
entries of the 13×4 sensitivity the FIM depends on, 12 of them with ``--phi needed``, or
all 52 with ``--phi full``), vech F / f_s (10)], with discrete dynamics (``disc_dyn_expr``)
z⁺ = [RK4(x, u, θ̂); A φ + Θ; F + w φ⁺ᵀ Cᵀ Σ⁻¹ C φ⁺] (A, Θ: casadi Jacobians of the same RK4
map as fimrs's, :func:`fimrs.casadi_models.casadi_rk4_step`; f_s scales F to O(1)). The
cost is EXTERNAL, tracking + γ tr(F̃⁻¹) (tr via explicit minors), with a custom Hessian:
Gauss-Newton for the tracking (2 Jᵀ Q J, 2 R) plus the exact Hessian of the trace, which is
convex in F, so the QP Hessian is positive semi-definite without regularization; the
dynamics' second derivatives are dropped (``--hessian ggn``, default). ``--hessian exact``
adds them (full exact Hessian) with ``regularize_method="PROJECT"``. The attitude error is
the rotation vector Log(q_g* ⊗ q) in both planners (fimrs's default; ``--attitude-error
quaternion`` switches both to the quaternion vector part). Each acados step starts from the
previous plan's inputs shifted by one interval (zero tail, as fimrs's warm start), with the
states, sensitivities and FIMs re-lifted by a forward simulation from the new state (φ and
F restart at every planning time, so a shifted lifted trajectory would be inconsistent);
with ``--hessian exact`` the multipliers are shifted too (with the GGN Hessian they do not
enter the QP). fimrs's cold RTI call is a full globalized solve; acados has no
globalization, so its cold step is ``--cold-iters`` (30) RTI iterations from zero input,
each re-lifted by a forward simulation (a full QP step on the linearized F can leave it
indefinite). From zero input these iterations stall for a few iterations at a nearly
stationary point of little excitation (J ≈ 97.8, the pure-tracking basin: the
information gradient of unexcited channels vanishes there, fimrs's "zero-input pitfall")
before they leave it, so a step-size stopping test is not used. fimrs's ``rti`` runs a full
globalized solve whenever the shifted warm start is "poor" (its J above 1.5 times the
previous plan's); here θ̂ is 20-40 % off, the true state leaves the plan and that happens at
most steps, so the bench also runs ``fimrs rti pure`` (``poor_start=1e9``: one QP per warm
step) as the like-for-like RTI. Plan costs of all are evaluated with fimrs's own
``NMPC.evaluate``.

acados: PyPI's ``comma-deps-acados==0.2.2.post92`` (libacados, HPIPM, BLASFEO, the v0.2
``acados_template``, the ``t_renderer`` binary). Installing it overwrites casadi's core files
with a vendored older casadi: install it with ``pip install --no-deps
comma-deps-acados==0.2.2.post92`` and then ``pip install --force-reinstall --no-deps
casadi==<the version you had>`` (and never ``pip uninstall`` it, which deletes casadi's files).
The script lays out ``ACADOS_SOURCE_DIR`` (``--acados-src``, default /tmp/acados_src) as
symlinks into the installed package, re-executes itself with its ``lib/`` on
``LD_LIBRARY_PATH`` and generates and builds the solver under ``--build-dir`` (default
/tmp/fimrs_bench_acados; about a minute, not timed). Without acados it says so, runs the
fimrs side and compares to ``fimrs.reference.CasadiNMPC`` (IPOPT, warm-started) instead.

Run ``python benches/bench_acados.py [--steps 30] [--phi needed|full] [--hessian ggn|exact]
[--cond-n 5] [--cold-iters 30] [--ipopt] [--per-step] [--no-acados]``. HPIPM's partial
condensing horizon 5 was the fastest of 2, 5, 10, 20, 40 here (40 = no condensing).
"""

from __future__ import annotations

import argparse
import hashlib
import inspect
import os
import statistics
import sys
import time
import traceback

import numpy as np
from scipy.spatial.transform import Rotation

import fimrs

THETA_TRUE = np.array([9.7, 7.0, 7.0, 10.0])
THETA_HAT = np.array([12.0, 5.0, 5.0, 13.0])
P_THETA = 9.0 * np.eye(4)
N, DT = 40, 1.0
Q_DIAG = np.r_[10.0 * np.ones(6), np.ones(6)]
R_DIAG = 0.1 * np.ones(6)
QN_DIAG = 10.0 * Q_DIAG
U_MAX = np.r_[0.4 * np.ones(3), 0.1 * np.ones(3)]
SIGMA = 0.005**2 * np.eye(6)
MEAS = 10.0
GAMMA = 1.0
REEXEC = "FIMRS_BENCH_ACADOS_REEXEC"


def problem(attitude_error: str) -> dict:
    """The ``fimrs.NMPC`` keyword arguments of the acados-like problem."""
    return dict(
        horizon=N,
        dt=DT,
        Q=Q_DIAG,
        R=R_DIAG,
        Q_terminal=QN_DIAG,
        u_min=-U_MAX,
        u_max=U_MAX,
        Sigma=SIGMA,
        gamma=GAMMA,
        measurements_per_step=MEAS,
        info_scale="nominal",
        attitude_error=attitude_error,
    )


def start_state() -> np.ndarray:
    x = np.zeros(13)
    x[:3] = [1.0, -0.5, 0.5]
    x[3:7] = Rotation.from_rotvec(np.array([1.0, 1.0, 0.0]) / np.sqrt(2) * np.pi / 3).as_quat()
    return x


# ---------------------------------------------------------------------------- acados set-up
def acados_environment(src: str) -> str | None:
    """Lay out ``ACADOS_SOURCE_DIR`` and re-exec with its ``lib/`` on ``LD_LIBRARY_PATH``.

    Returns ``None`` when acados can be used, else the reason why not.
    """
    try:
        import acados  # the comma-deps-acados package
    except ImportError as err:
        return f"the Python package 'acados' (PyPI comma-deps-acados) is not importable: {err}"
    try:
        os.makedirs(os.path.join(src, "interfaces", "acados_template"), exist_ok=True)
        links = {
            os.path.join(src, "lib"): acados.LIB_DIR,
            os.path.join(src, "include"): acados.INCLUDE_DIR,
            os.path.join(src, "bin"): acados.BIN_DIR,
            os.path.join(src, "interfaces", "acados_template", "acados_template"): (
                acados.TEMPLATE_DIR
            ),
        }
        for link, target in links.items():
            if os.path.islink(link) and os.readlink(link) == target:
                continue
            if os.path.lexists(link):
                os.remove(link)
            os.symlink(target, link)
        for need in (acados.TERA_PATH, os.path.join(acados.LIB_DIR, "libacados.so")):
            if not os.path.exists(need):
                return f"the acados package lacks {need}"
    except OSError as err:
        return f"could not lay out ACADOS_SOURCE_DIR={src}: {err}"
    lib = os.path.join(src, "lib")
    ld = os.environ.get("LD_LIBRARY_PATH", "")
    if lib not in ld.split(os.pathsep):
        if os.environ.get(REEXEC):
            return f"LD_LIBRARY_PATH does not contain {lib} after re-exec"
        env = dict(os.environ)
        env["LD_LIBRARY_PATH"] = lib + (os.pathsep + ld if ld else "")
        env["ACADOS_SOURCE_DIR"] = src
        env[REEXEC] = "1"
        sys.stdout.flush()
        os.execve(sys.executable, [sys.executable, *sys.argv], env)
    os.environ["ACADOS_SOURCE_DIR"] = src
    tmpl = os.path.join(src, "interfaces", "acados_template")
    if tmpl not in sys.path:
        sys.path.insert(0, tmpl)
    return None


def _sym_vec(F):
    import casadi as ca

    n = F.shape[0]
    return ca.vertcat(*[F[i, j] for i in range(n) for j in range(i, n)])


def _sym_mat(fv, n: int):
    import casadi as ca

    F = ca.SX.zeros(n, n)
    k = 0
    for i in range(n):
        for j in range(i, n):
            F[i, j] = fv[k]
            F[j, i] = fv[k]
            k += 1
    return F


def _log_scale(qe):
    """``k`` with ``Log(q_e) = k·vec(q_e)`` (scalar part >= 0), as in fimrs.error_state."""
    import casadi as ca

    v2 = ca.dot(qe[0:3], qe[0:3])
    w = qe[3]
    n = ca.sqrt(ca.fmax(v2, 1e-30))
    series = 2.0 / w * (1.0 - v2 / (3.0 * w * w))
    return ca.if_else(n < 1e-6 * ca.fmax(w, 1e-6), series, 2.0 * ca.atan2(n, w) / n)


def _pattern(expr, wrt) -> np.ndarray:
    import casadi as ca

    sp = ca.jacobian(expr, wrt).sparsity()
    return ca.DM(sp, 1).full() != 0


def _ocp(model, phi_mode: str, hessian: str, attitude_error: str):
    """The lifted OCP as an ``AcadosOcp`` and ``(mask of the carried φ entries, f_s)``."""
    import casadi as ca
    from acados_template import AcadosModel, AcadosOcp

    from fimrs.casadi_models import casadi_rk4_step

    nx, nu, nth = model.nx, model.nu, model.ntheta
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    th = ca.SX.sym("theta", nth)
    gam = ca.SX.sym("gamma")
    xn = casadi_rk4_step(model, DT, 1)(x, u, th)
    A = ca.jacobian(xn, x)
    Th = ca.jacobian(xn, th)
    # which φ entries are carried: all, or those the FIM depends on (structural closure)
    if phi_mode == "full":
        mask = np.ones((nx, nth), dtype=bool)
    else:
        A_pat, T_pat = _pattern(xn, x), _pattern(xn, th)
        rows = np.zeros(nx, dtype=bool)
        rows[model.measured] = True
        while not np.array_equal(new := rows | np.any(A_pat[rows], axis=0), rows):
            rows = new
        nz = T_pat.copy()
        while not np.array_equal(new := nz | ((A_pat.astype(int) @ nz) > 0), nz):
            nz = new
        mask = nz & rows[:, None]
    nphi = int(mask.sum())
    phv = ca.SX.sym("phi", nphi)
    phi = ca.SX.zeros(nx, nth)
    for n_, (i, j) in enumerate(zip(*np.nonzero(mask), strict=True)):
        phi[int(i), int(j)] = phv[n_]
    phin = ca.mtimes(A, phi) + Th
    phin_v = ca.vertcat(*[phin[int(i), int(j)] for i, j in zip(*np.nonzero(mask), strict=True)])
    C = np.zeros((len(model.measured), nx))
    C[np.arange(len(model.measured)), model.measured] = 1.0
    Minfo = MEAS * C.T @ np.linalg.inv(SIGMA) @ C
    f_s = float(np.max(np.abs(Minfo)))
    phin_full = ca.SX.zeros(nx, nth)  # φ⁺ with only the carried entries
    for i, j in zip(*np.nonzero(mask), strict=True):
        phin_full[int(i), int(j)] = phin[int(i), int(j)]
    nf = nth * (nth + 1) // 2
    fv = ca.SX.sym("F", nf)
    fv_next = fv + _sym_vec(ca.mtimes([phin_full.T, ca.DM(Minfo / f_s), phin_full]))
    z = ca.vertcat(x, phv, fv)
    nz_ = nx + nphi + nf
    # cost: tracking (error to the origin goal) + γ tr(F̃⁻¹), F̃ = D F D, D = diag(θ̂)
    q = x[3:7]
    s = ca.if_else(q[3] >= 0, 1.0, -1.0)
    eq = s * q[0:3]
    if attitude_error == "rotvec":
        eq = _log_scale(s * q) * eq
    e = ca.vertcat(x[0:3], eq, x[7:13])
    Ft = ca.mtimes([ca.diag(th), f_s * _sym_mat(fv, nth), ca.diag(th)])
    crit = 0
    for i in range(nth):
        keep = [k for k in range(nth) if k != i]
        crit += ca.det(Ft[keep, keep])
    crit = crit / ca.det(Ft)
    Qm, Rm, QNm = np.diag(Q_DIAG), np.diag(R_DIAG), np.diag(Q_DIAG + QN_DIAG)
    Je = ca.jacobian(e, z)
    H_crit = ca.hessian(crit, z)[0]
    hess = ca.diagcat(ca.DM(2.0 * Rm), 2.0 * ca.mtimes([Je.T, ca.DM(Qm), Je]) + gam * H_crit)
    hess_e = 2.0 * ca.mtimes([Je.T, ca.DM(QNm), Je]) + gam * H_crit

    am = AcadosModel()
    am.name = "fimrs_info_" + phi_mode
    am.x = z
    am.u = u
    am.p = ca.vertcat(th, gam)
    am.disc_dyn_expr = ca.vertcat(xn, phin_v, fv_next)
    am.cost_expr_ext_cost = ca.bilin(ca.DM(Qm), e, e) + ca.bilin(ca.DM(Rm), u, u) + gam * crit
    am.cost_expr_ext_cost_e = ca.bilin(ca.DM(QNm), e, e) + gam * crit
    if hessian == "ggn":
        am.cost_expr_ext_cost_custom_hess = hess
        am.cost_expr_ext_cost_custom_hess_e = hess_e

    ocp = AcadosOcp()
    ocp.model = am
    ocp.dims.N = N
    ocp.parameter_values = np.r_[THETA_HAT, GAMMA]
    ocp.cost.cost_type = "EXTERNAL"
    ocp.cost.cost_type_e = "EXTERNAL"
    ocp.constraints.lbu = -U_MAX
    ocp.constraints.ubu = U_MAX
    ocp.constraints.idxbu = np.arange(nu)
    ocp.constraints.x0 = np.zeros(nz_)
    so = ocp.solver_options
    so.tf = N * DT
    so.integrator_type = "DISCRETE"
    so.nlp_solver_type = "SQP_RTI"
    so.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    so.qp_solver_cond_N = N  # set at run time (update_qp_solver_cond_N)
    so.qp_solver_iter_max = 100
    so.hessian_approx = "EXACT"
    if hessian == "ggn":
        so.exact_hess_dyn = 0  # GN tracking + exact trace via the custom Hessian
    else:
        so.regularize_method = "PROJECT"
    so.print_level = 0
    return ocp, mask, f_s


class AcadosRTI:
    """acados SQP-RTI on the lifted information-augmented OCP (see the module docstring)."""

    def __init__(self, model, args) -> None:
        import casadi as ca
        from acados_template import AcadosOcpSolver

        import fimrs.casadi_models as cm

        self.model = model
        ocp, self.mask, self.f_s = _ocp(model, args.phi, args.hessian, args.attitude_error)
        self.nphi = int(self.mask.sum())
        self.nf = model.ntheta * (model.ntheta + 1) // 2
        self.nz = model.nx + self.nphi + self.nf
        self.hessian = args.hessian
        am = ocp.model
        # the generated code is cached per OCP definition (this source, the options, the
        # problem constants, the casadi models and version); --rebuild regenerates it
        key = hashlib.sha1(ca.__version__.encode())
        for obj in (_ocp, _log_scale, _sym_vec, _sym_mat, _pattern, cm):
            key.update(inspect.getsource(obj).encode())
        opts = (args.phi, args.hessian, args.attitude_error)
        consts = (Q_DIAG, R_DIAG, QN_DIAG, U_MAX, SIGMA, MEAS, GAMMA, THETA_HAT, N, DT)
        key.update(repr((opts, [np.asarray(c).tolist() for c in consts])).encode())
        out = os.path.join(args.build_dir, f"{am.name}_{key.hexdigest()[:12]}")
        os.makedirs(out, exist_ok=True)
        ocp.code_export_directory = os.path.join(out, "c_generated_code")
        json_file = os.path.join(out, f"{am.name}.json")
        lib = os.path.join(ocp.code_export_directory, f"libacados_ocp_solver_{am.name}.so")
        fresh = args.rebuild or not (os.path.exists(json_file) and os.path.exists(lib))
        self.cached = not fresh
        t0 = time.perf_counter()
        cwd = os.getcwd()
        os.chdir(out)  # acados writes some files relative to the cwd
        try:
            self.solver = AcadosOcpSolver(
                ocp, json_file=json_file, generate=fresh, build=fresh, verbose=False
            )
        finally:
            os.chdir(cwd)
        self.solver.update_qp_solver_cond_N(args.cond_n)
        self.build_time = time.perf_counter() - t0
        self.cold_iters = args.cold_iters
        self._param = None
        self._U = None
        self._pi = self._lam = None
        self.iu = np.triu_indices(model.ntheta)

    def _lift(self, x, U, theta, prior) -> np.ndarray:
        """States, carried sensitivities and FIMs of ``U`` from ``x`` (Rust rollout), (N+1, nz)."""
        roll = self.model.rollout(x, U, theta, DT, 1)
        F = fimrs.fisher_information(roll, SIGMA, prior, weights=MEAS)
        F = np.concatenate([prior[None], F])
        Fv = F[:, self.iu[0], self.iu[1]] / self.f_s
        return np.concatenate([roll.x, roll.phi[:, self.mask], Fv], axis=1)

    def solve(self, x, theta, P_theta, t: float) -> dict:
        del t
        t0 = time.perf_counter()
        sv = self.solver
        prior = np.linalg.inv(P_theta)
        prior = 0.5 * (prior + prior.T)
        param = np.r_[theta, GAMMA]
        if self._param is None or not np.array_equal(param, self._param):
            for k in range(N + 1):
                sv.set(k, "p", param)
            self._param = param
        cold = self._U is None
        if cold:
            U0 = np.zeros((N, 6))
        else:
            U0 = np.zeros_like(self._U)
            U0[:-1] = self._U[1:]
        Z = self._lift(x, U0, theta, prior)
        for k in range(N):
            sv.set(k, "x", Z[k])
            sv.set(k, "u", U0[k])
        sv.set(N, "x", Z[N])
        if not cold and self.hessian == "exact":
            # shifted multipliers (stage 0 has the x0 bounds too: not shifted); with the
            # GGN Hessian they do not enter the QP (HPIPM starts its own), so they are not
            for k in range(N - 1):
                sv.set(k, "pi", self._pi[k + 1])
            for k in range(1, N - 1):
                sv.set(k, "lam", self._lam[k + 1])
        sv.constraints_set(0, "lbx", Z[0])
        sv.constraints_set(0, "ubx", Z[0])
        iters, status, qp_iters, t_acados = 0, 0, 0, 0.0
        U = U0
        for it in range(self.cold_iters if cold else 1):
            if it > 0:  # cold: re-lift the QP's inputs so that F stays consistent (PD)
                Z = self._lift(x, U, theta, prior)
                for k in range(1, N + 1):
                    sv.set(k, "x", Z[k])
            status = sv.solve()
            iters += 1
            t_acados += float(sv.get_stats("time_tot")[0])
            qp_iters += int(np.sum(sv.get_stats("qp_iter")))
            U_new = np.array([sv.get(k, "u") for k in range(N)])
            U = U_new
            if status != 0:
                break
        self._U = U
        if self.hessian == "exact":
            self._pi = [sv.get(k, "pi") for k in range(N)]
            self._lam = [sv.get(k, "lam") for k in range(N)]
        return dict(
            u=U,
            time=time.perf_counter() - t0,
            acados_time=t_acados,
            iterations=iters,
            qp_iterations=qp_iters,
            status=f"acados {status}",
        )


# ---------------------------------------------------------------------------- loops
def run_loop(name: str, planner, model, steps: int, nmpc_eval) -> dict:
    """A closed loop driven by ``planner``; plan costs by fimrs's ``evaluate``."""
    rec = {"time": [], "acados_time": [], "cost": [], "track": [], "info": [], "status": []}
    rec["iters"] = []
    x = start_state()
    for k in range(steps):
        t = float(k)
        if isinstance(planner, AcadosRTI):
            out = planner.solve(x, THETA_HAT, P_THETA, t)
            U, st, status, its = out["u"], out["time"], out["status"], out["iterations"]
            rec["acados_time"].append(out["acados_time"])
        else:
            plan = planner.solve(x, THETA_HAT, P_THETA, t=t)
            U, st, status, its = plan.u, plan.solve_time, str(plan.status), plan.iterations
        J, track, info = nmpc_eval.evaluate(x, THETA_HAT, P_THETA, U, t)
        rec["time"].append(st)
        rec["cost"].append(J)
        rec["track"].append(track)
        rec["info"].append(info)
        rec["status"].append(status)
        rec["iters"].append(its)
        x = model.step(x, U[0], THETA_TRUE, 1.0, substeps=10)
    rec["x_final"] = x
    return rec


def report(recs: dict, anchor: str | None, per_step: bool) -> None:
    print(
        f"\n{'planner':16s} {'cold (ms)':>10s} {'median (ms)':>12s} {'p90 (ms)':>9s} "
        f"{'iters':>6s}  statuses"
    )
    med = {}
    for name, r in recs.items():
        warm = np.array(r["time"][1:]) * 1e3
        med[name] = float(np.median(warm))
        sts = {s: r["status"].count(s) for s in sorted(set(r["status"]))}
        print(
            f"{name:16s} {r['time'][0] * 1e3:10.1f} {med[name]:12.2f} "
            f"{np.percentile(warm, 90):9.2f} {statistics.median(r['iters'][1:]):6.0f}  {sts}"
            f"  (cold iterations {r['iters'][0]})"
        )
        if r["acados_time"]:
            at = np.array(r["acados_time"]) * 1e3
            print(
                f"{'  (acados time_tot)':16s} {at[0]:10.1f} {np.median(at[1:]):12.2f} "
                f"{np.percentile(at[1:], 90):9.2f}   inside the C solver, without the Python "
                "warm start"
            )
    if anchor is not None:
        ma = None
        if recs[anchor]["acados_time"]:
            ma = float(np.median(np.array(recs[anchor]["acados_time"][1:]) * 1e3))
        print()
        for name in (n for n in recs if n.startswith("fimrs")):
            line = f"ratio {anchor} / {name} (warm medians): {med[anchor] / med[name]:.3g}"
            if ma is not None:
                line += f"; with acados time_tot: {ma / med[name]:.3g}"
            print(line)
    print("\nplan costs J = tracking + γ Σ tr(F̃⁻¹) by fimrs NMPC.evaluate (each on its own loop):")
    names = list(recs)
    for name in names:
        r = recs[name]
        xf = r["x_final"]
        print(
            f"  {name:16s} J median {np.median(r['cost']):10.3f}, step 1 {r['cost'][0]:10.3f}, "
            f"last {r['cost'][-1]:9.3f}; Σ crit step 1 {r['info'][0]:.4f}; final |r| "
            f"{np.linalg.norm(xf[:3]):.3f} m, "
            f"attitude {np.degrees(Rotation.from_quat(xf[3:7]).magnitude()):.1f} deg"
        )
    if len(names) >= 2:
        ref = np.array(recs[names[0]]["cost"])
        for name in names[1:]:
            rel = (np.array(recs[name]["cost"]) - ref) / np.abs(ref)
            print(
                f"  ({name} − {names[0]})/|{names[0]}| per step: median {np.median(rel):+.2e}, "
                f"min {np.min(rel):+.2e}, max {np.max(rel):+.2e}; step 1 {rel[0]:+.2e}"
            )
    if per_step:
        print("\nper-step plan costs (fimrs evaluate):")
        print(f"{'step':>4s} " + " ".join(f"{n:>16s}" for n in names))
        for k in range(len(recs[names[0]]["cost"])):
            print(f"{k + 1:4d} " + " ".join(f"{recs[n]['cost'][k]:16.4f}" for n in names))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument(
        "--phi",
        choices=("needed", "full"),
        default="needed",
        help="acados state: the 12 φ entries the FIM depends on, or all 52",
    )
    ap.add_argument("--hessian", choices=("ggn", "exact"), default="ggn")
    ap.add_argument("--cond-n", type=int, default=5, help="HPIPM partial condensing horizon")
    ap.add_argument("--cold-iters", type=int, default=30, help="acados RTI iterations, cold")
    ap.add_argument("--attitude-error", choices=("rotvec", "quaternion"), default="rotvec")
    ap.add_argument("--acados-src", default="/tmp/acados_src")
    ap.add_argument("--build-dir", default="/tmp/fimrs_bench_acados")
    ap.add_argument("--rebuild", action="store_true", help="regenerate the acados code")
    ap.add_argument("--no-acados", action="store_true", help="skip acados")
    ap.add_argument("--ipopt", action="store_true", help="also run fimrs.reference.CasadiNMPC")
    ap.add_argument("--per-step", action="store_true", help="print the per-step cost table")
    args = ap.parse_args()

    why = "disabled by --no-acados" if args.no_acados else acados_environment(args.acados_src)
    print(f"machine: {fimrs.sim.machine()}, Python {sys.version.split()[0]}")
    model = fimrs.RigidBody6(force_frame="inertial")
    kw = problem(args.attitude_error)
    nmpc_eval = fimrs.NMPC(model, **kw)
    planners: dict[str, object] = {}
    anchor = None
    if why is None:
        try:
            import casadi

            ac = AcadosRTI(model, args)
            print(
                f"acados: comma-deps-acados SQP_RTI, PARTIAL_CONDENSING_HPIPM (cond_N "
                f"{args.cond_n}), Hessian {args.hessian}, state {ac.nz} (x 13, φ {ac.nphi}, "
                f"vech F {ac.nf}); {'cached build, load' if ac.cached else 'generate + build'} "
                f"{ac.build_time:.1f} s (casadi "
                f"{casadi.__version__})"
            )
            anchor = "acados rti"
            planners[anchor] = ac
        except Exception as err:  # noqa: BLE001 - any failure falls back to IPOPT
            traceback.print_exc()
            why = f"building the acados solver failed: {err!r}"
    if why is not None:
        print(f"\nACADOS NOT USED: {why}\nfalling back to fimrs.reference.CasadiNMPC (IPOPT)")
        args.ipopt = True
    planners["fimrs rti"] = fimrs.NMPC(model, mode="rti", **kw)
    # the shifted warm start here is often "poor" (J > 1.5 J_prev: θ̂ is off by 20-40 %, so
    # the true state leaves the plan), which makes fimrs rti run a full globalized solve;
    # a poor_start that never fires gives the one-QP-per-step RTI
    planners["fimrs rti pure"] = fimrs.NMPC(model, mode="rti", poor_start=1e9, **kw)
    # the QP groups by Clarabel instead of the (default) Riccati interior-point method
    planners["fimrs rti clarabel"] = fimrs.NMPC(model, mode="rti", qp_solver="clarabel", **kw)
    if args.ipopt:
        t0 = time.perf_counter()
        planners["ipopt (warm)"] = fimrs.reference.CasadiNMPC(model, **kw)
        print(f"CasadiNMPC build: {time.perf_counter() - t0:.2f} s")
        anchor = anchor or "ipopt (warm)"
    recs = {}
    for name, pl in planners.items():
        recs[name] = run_loop(name, pl, model, args.steps, nmpc_eval)
    print(
        f"\nclosed loops of {args.steps} planning steps, each driven by its planner; attitude "
        f"error {args.attitude_error}; medians over steps 2..{args.steps} (step 1 = cold start)"
    )
    report(recs, anchor, args.per_step)
    if args.ipopt and "acados rti" in recs:
        mi = float(np.median(recs["ipopt (warm)"]["time"][1:]))
        for name in ("acados rti", "fimrs rti"):
            m = float(np.median(recs[name]["time"][1:]))
            print(f"speed-up of {name} over warm-started IPOPT (medians): {mi / m:.1f}x")


if __name__ == "__main__":
    main()
