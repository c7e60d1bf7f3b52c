"""Benchmark: the NMPC's QP backends, Rust ``QpStage`` against Python ``HorizonQP`` groups.

Five variants of the same planner: ``rust`` (the Rust stage assembles the QPs and solves
the groups with Clarabel on two threads), ``rust-riccati`` (the same with the Riccati
interior-point method, ``qp_solver="riccati"``: the default), ``rust-serial`` (Rust
assembly, Clarabel, one thread), ``rust-numpy`` (numpy assembly, Rust update and solve on
one thread: the path before the Rust assembly) and ``python`` (numpy assembly, one
Clarabel Python solver per group).

The paper's 6DoF problem (the settings of ``bench_nmpc.py``) in an RTI loop with the
estimate frozen at the poor initial guess (the information term keeps pulling, so every
step is an active RTI step). Both backends plan at every state, interleaved step by step
in one process, each from its own warm start; the loop follows the Rust plan (the plans
agree to 1e-7). Reported per backend: the median wall and CPU (process) time of a step
and the median ``Plan.timing`` parts. On a shared machine the CPU time is the steadier
figure (preemption inflates the wall times). Run
``python benches/bench_qp.py [--steps 30] [--loops 3]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
from bench_nmpc import P0, THETA0, problem, start_state

import fimrs

VARIANTS = ("rust", "rust-riccati", "rust-serial", "rust-numpy", "python")


def variant(model, name: str) -> fimrs.NMPC:
    """The RTI planner of one variant (see the module docstring)."""
    solver = "riccati" if name == "rust-riccati" else "clarabel"
    nmpc = fimrs.NMPC(
        model, mode="rti", qp_backend=name.split("-")[0], qp_solver=solver, **problem()
    )
    if name in ("rust-serial", "rust-numpy"):
        nmpc._stage.parallel = False
    if name == "rust-numpy":
        nmpc._assembles = False
    return nmpc


def run(steps: int, loops: int) -> dict[str, dict[str, list]]:
    """Per backend: wall and CPU times and the timing dicts of the warm steps."""
    model = fimrs.RigidBody6("inertial")
    rec: dict[str, dict[str, list]] = {b: {"wall": [], "cpu": [], "timing": []} for b in VARIANTS}
    for _ in range(loops):
        planners = {b: variant(model, b) for b in rec}
        x = start_state()
        for k in range(steps):
            plans = {}
            for b, nmpc in planners.items():
                c0 = time.process_time()
                plans[b] = nmpc.solve(x, THETA0, P0, t=float(k))
                cpu = time.process_time() - c0
                if k:  # step 0 is the cold start
                    rec[b]["wall"].append(plans[b].solve_time)
                    rec[b]["cpu"].append(cpu)
                    rec[b]["timing"].append(plans[b].timing)
            x = model.propagate(x, plans["rust"].u[:1], THETA0, 1.0, 1)[-1]
            x[3:7] /= np.linalg.norm(x[3:7])
    return rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--loops", type=int, default=3)
    args = ap.parse_args()
    cpus, py = os.cpu_count(), platform.python_version()
    print(f"machine: {platform.platform()}, {cpus} CPUs, Python {py}")
    rec = run(args.steps, args.loops)

    def ms(v: list[float]) -> float:
        return statistics.median(v) * 1e3

    print(f"RTI steps, medians over {args.loops} loops x {args.steps - 1} warm steps (ms):")
    for b, r in rec.items():
        parts = {k: ms([t[k] for t in r["timing"]]) for k in r["timing"][0]}
        print(
            f"  {b:11s} wall {ms(r['wall']):7.3f}  cpu {ms(r['cpu']):7.3f}  "
            + ", ".join(f"{k} {v:.3f}" for k, v in parts.items())
        )
    for key in ("wall", "cpu"):
        base = ms(rec["python"][key])
        print(
            f"  / python ({key}): "
            + ", ".join(f"{b} {ms(rec[b][key]) / base:.2f}" for b in VARIANTS if b != "python")
        )
    print(
        "  rust / rust-numpy (wall, the Rust assembly and two threads against the path "
        f"before them): {ms(rec['rust']['wall']) / ms(rec['rust-numpy']['wall']):.2f}"
    )
    print(
        "  rust-riccati / rust (wall, the Riccati method against Clarabel): "
        f"{ms(rec['rust-riccati']['wall']) / ms(rec['rust']['wall']):.2f}"
    )


if __name__ == "__main__":
    main()
