"""Benchmark: one NMPC planning step, fimrs (``rti``, ``sqp``) against casadi/IPOPT.

The paper's 6DoF problem (RigidBody6 with inertial-frame forces, N = 40, dt = 1 s, γ > 0
from the paper's schedule with τ = 20 s, A-optimality scaled by the nominal parameters,
10 measurements per planning interval) in a closed loop of ``--steps`` planning steps:
the truth (θ = [9.7, 7, 7, 10]) is driven by the first input of fimrs's ``sqp`` plan, and at
every visited state each planner solves from its own warm start (its previous plan shifted
by one interval): fimrs ``rti``, fimrs ``sqp`` and ``fimrs.reference.CasadiNMPC``
(IPOPT, exact Hessian, multiple shooting). The estimate stays at the poor initial guess
θ̂ = [12, 5, 5, 13] with σ = 3 (no estimator: this times the planner alone, and keeps the
information term active over the whole loop).

The first step (the cold start) is reported separately; medians are over the warm steps.
Run ``python benches/bench_nmpc.py [--steps 30] [--no-ipopt] [--coupled]``.
Targets (issue 4): rti ≤ 5 ms, sqp ≤ 20 ms median, ≥ 6x faster than warm-started IPOPT.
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--no-ipopt", action="store_true", help="skip the casadi/IPOPT reference")
    ap.add_argument(
        "--coupled",
        action="store_true",
        help="also time fimrs with one coupled QP instead of the decoupled groups",
    )
    args = ap.parse_args()

    model = fimrs.RigidBody6("inertial")
    planners: dict[str, object] = {
        "rti": fimrs.NMPC(model, mode="rti", **problem()),
        "sqp": fimrs.NMPC(model, mode="sqp", **problem()),
    }
    if args.coupled:
        planners["rti-coupled"] = fimrs.NMPC(model, mode="rti", decouple=False, **problem())
        planners["sqp-coupled"] = fimrs.NMPC(model, mode="sqp", decouple=False, **problem())
    if not args.no_ipopt:
        t0 = time.perf_counter()
        planners["ipopt"] = fimrs.reference.CasadiNMPC(model, **problem())
        print(f"CasadiNMPC build: {time.perf_counter() - t0:.2f} s")
    groups = planners["sqp"].groups
    print(
        "fimrs QP groups (error-state idx, input idx):",
        [(g[0].tolist(), g[1].tolist()) for g in groups],
    )

    rec: dict[str, dict[str, list]] = {
        k: {"time": [], "cost": [], "iters": [], "status": [], "timing": []} for k in planners
    }
    x = start_state()
    for k in range(args.steps):
        t = float(k)
        for name, pl in planners.items():
            plan = pl.solve(x, THETA0, P0, t=t)
            r = rec[name]
            r["time"].append(plan.solve_time)
            r["cost"].append(plan.cost)
            r["iters"].append(plan.iterations)
            r["status"].append(str(plan.status))
            r["timing"].append(plan.timing)
            if name == "sqp":
                u0 = plan.u0
        x = model.step(x, u0, THETA_TRUE, 1.0, substeps=10)

    print(
        f"\nmachine: {platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}"
    )
    print(
        f"closed loop: {args.steps} planning steps; medians over steps 2..{args.steps} "
        "(step 1 is the cold start)\n"
    )
    med = {}
    hdr = (
        f"{'planner':12s} {'cold (ms)':>10s} {'median (ms)':>12s} {'p90 (ms)':>9s} "
        f"{'iters':>6s}  statuses"
    )
    print(hdr)
    for name, r in rec.items():
        warm = np.array(r["time"][1:]) * 1e3
        med[name] = float(np.median(warm))
        sts = {s: r["status"].count(s) for s in sorted(set(r["status"]))}
        print(
            f"{name:12s} {r['time'][0] * 1e3:10.1f} {med[name]:12.2f} "
            f"{np.percentile(warm, 90):9.2f} {statistics.median(r['iters'][1:]):6.0f}  {sts}"
        )
    print("\nfimrs time breakdown (median ms per solve):")
    for name in planners:
        if name == "ipopt":
            continue
        keys = rec[name]["timing"][0].keys()
        parts = {kk: np.median([tm[kk] for tm in rec[name]["timing"][1:]]) * 1e3 for kk in keys}
        print(f"  {name:12s} " + ", ".join(f"{kk} {v:.2f}" for kk, v in parts.items()))
    if "ipopt" in rec:
        ref = np.array(rec["ipopt"]["cost"])
        print("\nspeed-up over warm-started IPOPT (ratio of medians):")
        for name in planners:
            if name != "ipopt":
                print(f"  {name:12s} {med['ipopt'] / med[name]:6.1f}x")
        print("\ncost relative to IPOPT at the same state, (J_fimrs − J_ipopt)/|J_ipopt|:")
        for name in planners:
            if name == "ipopt":
                continue
            rel = (np.array(rec[name]["cost"]) - ref) / np.abs(ref)
            print(
                f"  {name:12s} median {np.median(rel):+.2e}, max {np.max(rel):+.2e}, "
                f"min {np.min(rel):+.2e}"
            )
    print("\ntargets: rti <= 5 ms, sqp <= 20 ms median, >= 6x faster than warm-started IPOPT")


if __name__ == "__main__":
    main()
