"""Fault injection on a shipped scenario: the table of faults and measured outcomes.

Runs the closed loop once without faults and once per fault (same seed, so the same
measurement noise), and prints a Markdown table: the largest change of a final estimate
against the clean run, the largest error against the truth, the final attitude error, what
the estimator reported (gated, dropped, mean NIS of the accepted measurements) and the run's
warnings. The README's "Faults and what fimrs does" table is this script's output.

    python benches/faults.py [--scenario paper-6dof] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np

import fimrs
from fimrs.faults import (
    Dropouts,
    NaNMeasurement,
    NoiseScale,
    Outlier,
    Outliers,
    StuckThruster,
)
from fimrs.sim import machine

FAULTS = {
    "none": [],
    "one 100σ outlier on every channel at t = 0.5 s": [Outlier(t=0.5, magnitude=100.0)],
    "one 1 m/s glitch on vx at t = 37.3 s": [Outlier(t=37.3, magnitude=200.0, channels=[0])],
    "outliers of 1000σ on 1 in 50 measurements": [Outliers(rate=1 / 50, magnitude=1000.0)],
    "one NaN measurement at t = 3 s": [NaNMeasurement(t=3.0)],
    "10% of the measurements dropped (NaN)": [Dropouts(rate=0.1)],
    "true noise 5x the filter's R": [NoiseScale(5.0)],
    "τz stuck at 0 from t = 0": [StuckThruster(input=5, value=0.0)],
}


def row(name: str, r: fimrs.SimResult, clean: fimrs.SimResult, truth: np.ndarray) -> str:
    """One table row of a run."""
    th, base = r.theta_hat[-1], clean.theta_hat[-1]
    change = 100 * np.max(np.abs(th / base - 1))
    err = 100 * np.abs(th / truth - 1)
    worst = r.scenario.model.build().param_names[int(np.argmax(err))]
    h = r.metrics["estimator"]
    nis = h["nis_mean_accepted"]
    warned = "yes" if r.metrics["warnings"] else "no"
    return (
        f"| {name} | {change:.2f} | {err.max():.2f} ({worst}) | "
        f"{r.metrics['final_attitude_error_deg']:.2g} | {h['gated']} / {h['dropped']} | "
        f"{nis:.3g} | {warned} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-6dof")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sc = fimrs.load_scenario(args.scenario)
    truth = np.asarray(sc.truth.theta)
    runs = {name: fimrs.simulate(sc, seed=args.seed, faults=f) for name, f in FAULTS.items()}
    clean = runs["none"]
    print(f"{sc.name}, seed {args.seed}, {len(clean.t) - 1} measurements; {machine()}\n")
    print(
        "| fault | change of final θ̂ vs no fault [%] | worst error vs truth [%] | "
        "final attitude error [deg] | gated / dropped | mean NIS (6 expected) | warned |"
    )
    print("|---|---:|---:|---:|---:|---:|:---:|")
    for name, r in runs.items():
        print(row(name, r, clean, truth))
    for name, r in runs.items():
        for w in r.metrics["warnings"]:
            print(f"\n- {name}: {w}")


if __name__ == "__main__":
    main()
