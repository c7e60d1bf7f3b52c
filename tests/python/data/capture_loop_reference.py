"""Capture reference closed-loop arrays (run on the loop before plants: commit c5d3c16).

Usage: ``python capture_loop_reference.py loop_reference.npz``. test_plant.py checks that the
loop stepping a ModelPlant poses the same first planning problem (the first plan's cost); the
later arrays depend on every detail of the planner's iterations, which have changed since.
"""

import sys

import numpy as np

import fimrs
from fimrs.faults import StuckThruster
from fimrs.sim import simulate

SHORT = {"t_final": 6.0, "planner": {"horizon": 8}}
ARRAYS = ("x", "u", "u_applied", "y", "theta_hat", "theta_std", "nis", "u_plan", "cost")


def main(path: str) -> None:
    out = {}
    for name in ("paper-3dof", "paper-6dof"):
        sc = fimrs.load_scenario(name).updated(SHORT)
        faults = [StuckThruster(input=1, value=0.2, t=2.0)] if name == "paper-6dof" else []
        r = simulate(sc, seed=3, faults=faults)
        key = name.replace("-", "_")
        out.update({f"{key}_{a}": getattr(r, a) for a in ARRAYS})
    np.savez_compressed(path, **out)


if __name__ == "__main__":
    main(sys.argv[1])
