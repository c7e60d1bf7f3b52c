"""Benchmark: a Monte Carlo campaign on Dask against the same campaign on local processes.

Both run the same campaign (default: 200 runs of the full paper-6dof scenario) side by side in
this process, alternating when repeated:

* **local**: ``fimrs.montecarlo(jobs=W)``, ``W`` spawned worker processes (started within the
  timing, as the campaign does);
* **dask**: ``fimrs.montecarlo(client=...)`` on a ``distributed.LocalCluster`` of ``W`` worker
  processes with one thread each, started before the timing (a campaign is sent to a running
  cluster); its workers are fresh, so they import fimrs within the timing as the local workers do.
  The cluster's start-up time is printed apart.

Run ``python benches/bench_campaign.py [--runs 200] [--workers 2] [--repeat 1]
[--set KEY=VALUE ...]``. It prints each backend's median wall time, the ratio dask / local, and
the machine, and checks that both gave the same per-run table (wall-clock timings aside).
Target: Dask within 10% of local processes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import fimrs
from fimrs.campaign_io import WALL_CLOCK, read_runs, runs_table
from fimrs.cli import parse_overrides
from fimrs.sim import machine


def reproducible_table(log: Path) -> str:
    """The per-run table without its wall-clock columns, as text."""
    table = runs_table(read_runs(log))
    return json.dumps({k: v for k, v in table.items() if not k.startswith(WALL_CLOCK)})


def time_local(sc: fimrs.Scenario, runs: int, workers: int, log: Path) -> float:
    t0 = time.perf_counter()
    fimrs.montecarlo(sc, runs, jobs=workers, progress=False, log=log)
    return time.perf_counter() - t0


def time_dask(sc: fimrs.Scenario, runs: int, workers: int, log: Path) -> tuple[float, float]:
    """The campaign's wall time on a fresh cluster, and the cluster's start-up time."""
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with (
        LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster, set_as_default=False) as client,
    ):
        client.wait_for_workers(workers)
        startup = time.perf_counter() - t0
        t1 = time.perf_counter()
        fimrs.montecarlo(sc, runs, client=client, progress=False, log=log)
        return time.perf_counter() - t1, startup


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    ap.add_argument("--scenario", default="paper-6dof")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    sc = fimrs.load_scenario(args.scenario)
    if args.set:
        sc = sc.updated(parse_overrides(args.set))
    walls: dict[str, list[float]] = {"local": [], "dask": []}
    startups: list[float] = []
    tables: set[str] = set()
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            local_log, dask_log = Path(tmp, f"local{k}.jsonl"), Path(tmp, f"dask{k}.jsonl")
            walls["local"].append(time_local(sc, args.runs, args.workers, local_log))
            wall, startup = time_dask(sc, args.runs, args.workers, dask_log)
            walls["dask"].append(wall)
            startups.append(startup)
            tables |= {reproducible_table(local_log), reproducible_table(dask_log)}
            done = f"local {walls['local'][-1]:.1f} s, dask {wall:.1f} s"
            print(f"repeat {k + 1}: {done}", flush=True)
    report(args, sc, walls, startups, len(tables) == 1)


def report(
    args: Any, sc: fimrs.Scenario, walls: dict[str, list[float]], startups: list[float], same: bool
) -> None:
    local, dask = (statistics.median(walls[k]) for k in ("local", "dask"))
    print(f"\n{sc.name}: {args.runs} runs on {args.workers} workers, {args.repeat} repeat(s)")
    print(f"machine: {machine()}")
    print("| backend | median wall [s] | per run [s] |")
    print("|---|---:|---:|")
    for name, wall in (("local processes", local), ("dask LocalCluster", dask)):
        print(f"| {name} | {wall:.1f} | {wall / args.runs:.3f} |")
    print(f"dask / local = {dask / local:.3f} (target <= 1.10)")
    print(f"dask cluster start-up (not in its wall time): {statistics.median(startups):.1f} s")
    print(f"identical per-run tables (wall-clock timings aside): {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()
