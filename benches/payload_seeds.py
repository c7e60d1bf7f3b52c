"""The payload-grasp claims over measurement-noise seeds: identification before and after
an unannounced grasp, with and without information weighting.

``fimrs compare payload-grasp`` runs one seed. This script runs the scenario's
"detection, info" and "detection, γ=0" variants (full inertial model, MuJoCo truth) for
several seeds and prints a Markdown table per variant: the worst parameter error over its
tolerance and over its σ just before the grasp and at the end, the detection delay, the
alarm times, the time until every parameter is back within tolerance, and the NEES per
parameter outside the change windows. ``--holdoff`` overrides the detector's holdoff (in
measurements) to show how the response depends on it.

    python benches/payload_seeds.py [--seeds 8] [--holdoff N]
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

import fimrs
from fimrs.change_metrics import parameter_tolerances, result_change_metrics
from fimrs.compare_changes import CHANGE_RUNS, change_variant
from fimrs.sim import machine, simulate

VARIANTS = ("detection, info", "detection, γ=0")


def scenario(holdoff: int | None) -> fimrs.Scenario:
    """The shipped payload-grasp scenario, its detector's holdoff optionally replaced."""
    sc = fimrs.load_scenario("payload-grasp")
    if holdoff is None:
        return sc
    d = sc.to_dict()
    d["estimator"]["detector"]["holdoff"] = holdoff
    return fimrs.Scenario.from_dict(d, name=sc.name)


def _worst(err: np.ndarray, scale: np.ndarray, names: list[str]) -> str:
    ratio = err / scale
    return f"{ratio.max():.2f} ({names[int(np.argmax(ratio))]})"


def row(sc: fimrs.Scenario, label: str, seed: int) -> dict[str, Any]:
    """One run's figures (see the module docstring)."""
    spec = CHANGE_RUNS[label]
    r = simulate(change_variant(sc, spec), info=spec.info, seed=seed, progress=False)
    m = result_change_metrics(r)
    names = list(sc.model.describe().param_names)
    truth = r.theta_truth
    err = np.abs(r.theta_hat - truth)
    tol = parameter_tolerances(truth, names, sc.metrics)
    grasp = min(e["t"] for e in r.events if e["kind"] == "grasp")
    pre = int(np.searchsorted(r.t, grasp)) - 1
    fmt = lambda v: "never" if v is None else f"{v:.1f}"  # noqa: E731
    return {
        "seed": seed,
        "before: err/tol": _worst(err[pre], tol[pre], names),
        "before: err/σ": _worst(err[pre], r.theta_std[pre], names),
        "delay [s]": fmt(m["detection_delay_max_s"]),
        "alarms [s]": ", ".join(f"{d['t']:.1f}" for d in r.detections) or "none",
        "back within tolerance [s]": fmt(m["recovery_time_max_s"]),
        "final: err/tol": _worst(err[-1], tol[-1], names),
        "final: err/σ": _worst(err[-1], r.theta_std[-1], names),
        "NEES/nθ calm": f"{m['nees_outside_changes_per_parameter']:.2f}",
    }


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of the rows."""
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8, help="seeds 0 .. N-1")
    ap.add_argument("--holdoff", type=int, default=None, help="detector holdoff override")
    args = ap.parse_args()
    sc = scenario(args.holdoff)
    print(f"machine: {machine()}")
    print(f"payload-grasp, detector {sc.estimator.detector}")
    for label in VARIANTS:
        print(f"\n### {label}\n")
        print(table([row(sc, label, seed) for seed in range(args.seeds)]))


if __name__ == "__main__":
    main()
