"""Benchmark: one NMPC planning step, fimrs (``rti``, ``sqp``) against casadi/IPOPT.

The paper's 6DoF problem (RigidBody6 with inertial-frame forces, N = 40, dt = 1 s, γ > 0
from the paper's schedule with τ = 20 s, A-optimality scaled by the nominal parameters,
10 measurements per planning interval), in two closed loops of ``--steps`` planning steps
each. The truth (θ = [9.7, 7, 7, 10]) starts at the paper-6dof start; the planners start
from θ̂ = [12, 5, 5, 13] with σ = 3.

* loop A is driven by the first input of fimrs ``sqp``; at every visited state fimrs ``sqp``,
  ``sqp`` with a 20 ms budget, ``sqp`` with Clarabel for the QPs (``qp_solver="clarabel"``;
  the default is the Riccati method) and ``fimrs.reference.CasadiNMPC`` (IPOPT, exact Hessian,
  multiple shooting, primal-dual warm start) each solve from their own warm start (their
  previous plan shifted by one interval), so times and costs compare at the same states;
* loop B is driven by fimrs ``rti`` (one QP per step along its own trajectory, as in a real
  RTI loop); ``rti`` with Clarabel for the QPs and a tightly converged ``sqp`` (the quality
  reference) solve at the same states.

``--estimator frozen`` keeps θ̂ and P_θ at the initial guess (the paper's no-update case: the
information term keeps pulling, the hard case); ``proxy`` (default) stands in for the UKF
(see :func:`run_loop`). The first step (the cold start) is reported separately; medians are
over the warm steps. ``--scenario paper-6dof`` adds the shipped scenario's full closed loop
(``fimrs.sim.simulate``: truth, UKF updates, NMPC; ``--scenario-ipopt`` includes IPOPT there).
Run ``python benches/bench_nmpc.py [--steps 30] [--estimator proxy|frozen] [--no-ipopt]
[--coupled] [--scenario paper-6dof [--scenario-ipopt]]``. Targets: rti <= 5 ms,
sqp <= 20 ms median, >= 6x faster than warm-started IPOPT.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
from scipy.spatial.transform import Rotation

import fimrs

THETA_TRUE = np.array([9.7, 7.0, 7.0, 10.0])
THETA0 = np.array([12.0, 5.0, 5.0, 13.0])
P0 = np.diag(np.full(4, 3.0**2))


def problem(**extra) -> dict:
    """The planner settings of the paper's 6DoF setup (as in ``paper-6dof.toml``)."""
    return dict(
        horizon=40,
        dt=1.0,
        Q=np.ones(12),
        R=np.full(6, 0.01),
        u_min=-1.0,
        u_max=1.0,
        Sigma=np.diag(np.full(6, 0.005**2)),
        gamma=fimrs.gamma.paper(20.0),
        measurements_per_step=10.0,
        info_scale="nominal",
        **extra,
    )


def start_state() -> np.ndarray:
    x = np.zeros(13)
    x[:3] = [1.0, -0.5, 0.5]
    x[3:7] = Rotation.from_rotvec(np.array([1.0, 1.0, 0.0]) / np.sqrt(2) * np.pi / 3).as_quat()
    return x


#: The planner of ``run_loop`` that IPOPT solves from the driver's plan (``u_guess``).
POLISH = "ipopt (from driver)"


def keep(r: dict, plan) -> None:
    """Record one plan's time, cost, iterations, status and timing."""
    r["time"].append(plan.solve_time)
    r["cost"].append(plan.cost)
    r["iters"].append(plan.iterations)
    r["status"].append(str(plan.status))
    r["timing"].append(plan.timing)


def run_loop(driver: str, planners: dict, steps: int, model, estimator: str) -> dict:
    """A closed loop driven by ``planners[driver]``; every planner solves at every state.

    ``estimator="frozen"`` keeps ``θ̂ = THETA0`` and ``P_θ = P0`` (the paper's no-update case:
    the prior stays small and the information term keeps pulling). ``"proxy"`` stands in for
    the UKF: ``P_θ⁻¹`` gains the Fisher information of every executed interval (one-interval
    sensitivities, 10 measurements) and ``θ̂`` approaches the truth as ``σ`` shrinks,
    ``θ̂ = θ + (θ0 − θ) σ/σ0``, so γ's information pull fades as in the updating loop.
    A planner under the key :data:`POLISH` solves each state from the driver's plan.
    """
    polish = planners.pop(POLISH, None)
    names = [*planners, *([POLISH] if polish is not None else [])]
    rec = {k: {"time": [], "cost": [], "iters": [], "status": [], "timing": []} for k in names}
    x = start_state()
    theta, P = THETA0.copy(), P0.copy()
    sigma = problem()["Sigma"]
    for k in range(steps):
        for name, pl in planners.items():
            plan = pl.solve(x, theta, P, t=float(k))
            keep(rec[name], plan)
            if name == driver:
                u0, U_driver = plan.u0, plan.u
        if polish is not None:  # IPOPT started from the driver's plan
            keep(rec[POLISH], polish.solve(x, theta, P, t=float(k), u_guess=U_driver))
        if estimator == "proxy":
            roll = model.rollout(x, u0[None, :], theta, 1.0)
            F = fimrs.fisher_information(roll, sigma, np.linalg.inv(P), weights=10.0)[0]
            P = np.linalg.inv(F)
            P = 0.5 * (P + P.T)
            ratio = np.sqrt(np.diag(P) / np.diag(P0))
            theta = THETA_TRUE + (THETA0 - THETA_TRUE) * ratio
        x = model.step(x, u0, THETA_TRUE, 1.0, substeps=10)
    return rec


def report(title: str, rec: dict, reference: str | None) -> dict[str, float]:
    """Print the timing table, the breakdown and the cost relative to ``reference``."""
    print(f"\n== {title} ==")
    print(
        f"{'planner':14s} {'cold (ms)':>10s} {'median (ms)':>12s} {'p90 (ms)':>9s} "
        f"{'iters':>6s}  statuses"
    )
    med = {}
    for name, r in rec.items():
        warm = np.array(r["time"][1:]) * 1e3
        med[name] = float(np.median(warm))
        sts = {s: r["status"].count(s) for s in sorted(set(r["status"]))}
        print(
            f"{name:14s} {r['time'][0] * 1e3:10.1f} {med[name]:12.2f} "
            f"{np.percentile(warm, 90):9.2f} {statistics.median(r['iters'][1:]):6.0f}  {sts}"
        )
    print("time breakdown of fimrs (median ms per solve):")
    for name, r in rec.items():
        if "rollout" not in r["timing"][0]:
            continue
        parts = {kk: np.median([tm[kk] for tm in r["timing"][1:]]) * 1e3 for kk in r["timing"][0]}
        other = med[name] - sum(parts.values())
        print(
            f"  {name:14s} "
            + ", ".join(f"{kk} {v:.2f}" for kk, v in parts.items())
            + f", rest {other:.2f}"
        )
    if reference is not None:
        ref = np.array(rec[reference]["cost"])
        print(f"cost relative to {reference} at the same state, (J − J_ref)/|J_ref|, all steps:")
        for name, r in rec.items():
            if name == reference:
                continue
            rel = (np.array(r["cost"]) - ref) / np.abs(ref)
            print(
                f"  {name:14s} median {np.median(rel):+.2e}, max {np.max(rel):+.2e}, "
                f"min {np.min(rel):+.2e}"
            )
    return med


def best_ipopt_ratio(rec: dict, name: str) -> None:
    """Per-step ``J_name / min(J_ipopt, J_ipopt from the driver's plan)``."""
    best = np.minimum(rec["ipopt"]["cost"], rec[POLISH]["cost"])
    ratio = np.array(rec[name]["cost"]) / best
    print(
        f"\n{name} cost / the better IPOPT solve (its own warm start, or started from "
        f"the driver's plan), per step: median {np.median(ratio):.4f}, p90 "
        f"{np.percentile(ratio, 90):.4f}, max {np.max(ratio):.4f}, min {np.min(ratio):.4f} "
        "(target: median <= 1.01)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--no-ipopt", action="store_true", help="skip the casadi/IPOPT reference")
    ap.add_argument(
        "--coupled",
        action="store_true",
        help="also time fimrs with one coupled QP instead of the decoupled groups",
    )
    ap.add_argument(
        "--estimator",
        choices=("proxy", "frozen"),
        default="proxy",
        help="how θ̂ and P_θ evolve over the loop (see run_loop)",
    )
    ap.add_argument(
        "--scenario",
        default="",
        help="also run this shipped scenario's full loop (e.g. paper-6dof)",
    )
    ap.add_argument(
        "--scenario-ipopt", action="store_true", help="include IPOPT in the scenario loop (slow)"
    )
    args = ap.parse_args()
    print(f"estimator: {args.estimator}")

    print(
        f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}"
    )
    model = fimrs.RigidBody6("inertial")
    print(
        "fimrs QP groups (error-state idx, input idx):",
        [(g[0].tolist(), g[1].tolist()) for g in fimrs.NMPC(model, **problem()).groups],
    )

    # loop A: driven by fimrs sqp; IPOPT at the same states
    planners: dict[str, object] = {
        "sqp": fimrs.NMPC(model, mode="sqp", **problem()),
        "sqp-20ms": fimrs.NMPC(model, mode="sqp", time_limit=0.02, **problem()),
        "sqp-clarabel": fimrs.NMPC(model, mode="sqp", qp_solver="clarabel", **problem()),
    }
    if args.coupled:
        planners["sqp-coupled"] = fimrs.NMPC(model, mode="sqp", decouple=False, **problem())
    if not args.no_ipopt:
        t0 = time.perf_counter()
        planners["ipopt"] = fimrs.reference.CasadiNMPC(model, **problem())
        planners[POLISH] = fimrs.reference.CasadiNMPC(model, **problem())
        print(f"CasadiNMPC build: {time.perf_counter() - t0:.2f} s (x2)")
    rec_a = run_loop("sqp", planners, args.steps, model, args.estimator)
    # loop B: driven by fimrs rti (its own warm starts along its own trajectory)
    planners_b: dict[str, object] = {
        "rti": fimrs.NMPC(model, mode="rti", **problem()),
        "rti-clarabel": fimrs.NMPC(model, mode="rti", qp_solver="clarabel", **problem()),
        "sqp (ref)": fimrs.NMPC(model, mode="sqp", tol=1e-7, max_iter=100, **problem()),
    }
    if args.coupled:
        planners_b["rti-coupled"] = fimrs.NMPC(model, mode="rti", decouple=False, **problem())
    rec_b = run_loop("rti", planners_b, args.steps, model, args.estimator)

    print(
        f"\nclosed loops of {args.steps} planning steps; medians over steps 2..{args.steps} "
        "(step 1 is the cold start)"
    )
    med_a = report("loop A, driven by fimrs sqp", rec_a, None if args.no_ipopt else "ipopt")
    med_b = report("loop B, driven by fimrs rti", rec_b, "sqp (ref)")
    if not args.no_ipopt:
        best_ipopt_ratio(rec_a, "sqp")
        best_ipopt_ratio(rec_a, "sqp-clarabel")
        print("\nspeed-up over warm-started IPOPT (ratio of medians):")
        for name, m in [*med_a.items(), *med_b.items()]:
            if name not in ("ipopt", "sqp (ref)", POLISH):
                print(f"  {name:14s} {med_a['ipopt'] / m:6.1f}x")
    if args.scenario:
        scenario_loop(args.scenario, with_ipopt=args.scenario_ipopt)
    print("\ntargets: rti <= 5 ms, sqp <= 20 ms median, >= 6x faster than warm-started IPOPT")


def scenario_loop(name: str, with_ipopt: bool) -> None:
    """The shipped scenario's full closed loop (truth, UKF updates, NMPC): planner times."""
    from fimrs.sim import simulate

    print(f"\n== scenario {name}: fimrs.sim.simulate (UKF updates, γ on), all planning steps ==")
    med = {}
    for planner in ("rti", "sqp", *(("ipopt",) if with_ipopt else ())):
        r = simulate(name, planner=planner)
        st = np.asarray(r.solve_time) * 1e3
        med[planner] = float(np.median(st[1:]))
        sts = {s: r.status.count(s) for s in sorted(set(r.status))}
        print(
            f"  {planner:6s} steps {st.size}, cold {st[0]:.1f} ms, median {med[planner]:.2f} ms, "
            f"p90 {np.percentile(st[1:], 90):.2f} ms, max {st.max():.1f} ms, "
            f"median iterations {np.median(r.iterations):.0f}, {sts}; "
            f"final σ_θ {np.array2string(r.theta_std[-1], precision=3)}"
        )
    if with_ipopt:
        for planner in ("rti", "sqp"):
            print(
                f"  speed-up of {planner} over IPOPT (medians): {med['ipopt'] / med[planner]:.1f}x"
            )


if __name__ == "__main__":
    main()
