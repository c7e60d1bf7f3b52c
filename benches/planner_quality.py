"""Planner quality: fimrs ``sqp`` cost against IPOPT on the same NLP.

Two sets of problems, each solved cold by ``fimrs.NMPC(mode="sqp")`` and by
``fimrs.reference.CasadiNMPC`` (IPOPT, exact Hessian) from the same start:

* the first solve of every shipped scenario (``t = 0``, the scenario's estimate and prior);
* ``--random N`` random cold problems of the paper's 6DoF free flyer (seeded, so the set is
  reproducible but not tuned for): start position in a 2 m cube, attitude error uniform up
  to 170° about a random axis, small random velocities, a physical estimate (mass
  5-20 kg, principal inertias 2-15 kg m² satisfying the triangle inequalities), a random
  diagonal prior (σ 5-50% of the estimate), the paper's weights and γ schedule at t = 0;
* with ``--tumbling``, the same random problems started from a tumbling, drifting state:
  body rates up to 0.3 rad/s and velocities up to 0.1 m/s per axis (a free flyer released
  by a manipulator, or after a collision). From such a start the zero-input rollout keeps
  turning for the whole horizon; IPOPT started from zero input often settles in a plan
  that turns the body through full revolutions, so there ``sqp`` is often far below it.

For each problem it prints both costs, the ratio, the SQP's status, iterations and time,
and at the end the counts within 1% and 5% of IPOPT. Run
``python benches/planner_quality.py [--random 20] [--seed 2026] [--tumbling] [--no-scenarios]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from bench_nmpc import problem
from scipy.spatial.transform import Rotation

import fimrs
from fimrs.reference import CasadiNMPC
from fimrs.sim import build_planner

#: Above this many parameters the casadi/IPOPT reference's information term is too large to
#: build (measured: the 10-parameter full-inertia model exceeds 8 GB of memory).
MAX_IPOPT_NTHETA = 4


def random_theta(rng: np.random.Generator) -> np.ndarray:
    """A physical estimate: mass and principal inertias with strict triangle inequalities."""
    while True:
        inertia = rng.uniform(2.0, 15.0, size=3)
        s = inertia.sum()
        if np.all(2.0 * inertia < s * 0.98):
            return np.concatenate([[rng.uniform(5.0, 20.0)], inertia])


def random_problem(rng: np.random.Generator, rate: float = 0.02, speed: float = 0.02):
    """``(x0, theta, P_theta)`` of one random cold 6DoF problem.

    ``rate`` and ``speed`` bound the initial body rates (rad/s) and velocities (m/s) per axis.
    """
    x = np.zeros(13)
    x[:3] = rng.uniform(-1.0, 1.0, size=3)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = np.deg2rad(rng.uniform(0.0, 170.0))
    x[3:7] = Rotation.from_rotvec(axis * angle).as_quat()
    x[7:10] = rng.uniform(-speed, speed, size=3)
    x[10:13] = rng.uniform(-rate, rate, size=3)
    theta = random_theta(rng)
    sigma = theta * rng.uniform(0.05, 0.5, size=4)
    return x, theta, np.diag(sigma**2)


def paper_kwargs() -> dict:
    """The paper's 6DoF planner settings (the same as ``bench_nmpc.py``)."""
    return problem()


def compare(name: str, sqp, ipopt, x, theta, P) -> dict:
    sqp.reset()
    ipopt.reset()
    t0 = time.perf_counter()
    a = sqp.solve(x, theta, P, t=0.0)
    ts = time.perf_counter() - t0
    t0 = time.perf_counter()
    b = ipopt.solve(x, theta, P, t=0.0)
    ti = time.perf_counter() - t0
    ratio = a.cost / b.cost
    print(
        f"{name:>14s}  sqp {a.cost:10.5g}  ipopt {b.cost:10.5g}  ratio {ratio:7.4f}  "
        f"{str(a.status):>18s} it {a.iterations:3d}  {1e3 * ts:7.1f} ms  "
        f"ipopt {str(b.status):>9s} {1e3 * ti:7.0f} ms"
    )
    return {"name": name, "ratio": ratio, "sqp_time": ts, "ipopt_time": ti, "iters": a.iterations}


def summary(rows: list[dict], label: str) -> None:
    if not rows:
        return
    r = np.array([row["ratio"] for row in rows])
    print(
        f"{label}: {np.sum(r <= 1.01)}/{r.size} within 1% of IPOPT, {np.sum(r <= 1.05)}/{r.size}"
        f" within 5%; median ratio {np.median(r):.4f}, worst {r.max():.4f}, best {r.min():.4f};"
        f" median sqp {1e3 * statistics.median(row['sqp_time'] for row in rows):.1f} ms,"
        f" median ipopt {1e3 * statistics.median(row['ipopt_time'] for row in rows):.0f} ms"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--no-scenarios", action="store_true")
    ap.add_argument(
        "--tumbling",
        action="store_true",
        help="random starts with body rates up to 0.3 rad/s and velocities up to 0.1 m/s",
    )
    args = ap.parse_args()
    if not args.no_scenarios:
        rows = []
        for name in fimrs.scenario.list_scenarios():
            sc = fimrs.load_scenario(name)
            if sc.build_model().ntheta > MAX_IPOPT_NTHETA:
                print(
                    f"{name:>14s}  skipped: the casadi reference of a model with "
                    f"{sc.build_model().ntheta} parameters needs more than 8 GB to build"
                )
                continue
            sqp, ipopt = build_planner(sc, planner="sqp"), build_planner(sc, planner="ipopt")
            theta = np.asarray(sc.estimator.theta0)
            rows.append(compare(name, sqp, ipopt, sc.x0, theta, sc.P_theta0))
        summary(rows, "shipped scenarios")
    if args.random:
        rng = np.random.default_rng(args.seed)
        model = fimrs.RigidBody6(force_frame="inertial")
        sqp = fimrs.NMPC(model, mode="sqp", **paper_kwargs())
        ipopt = CasadiNMPC(model, **paper_kwargs())
        spin = dict(rate=0.3, speed=0.1) if args.tumbling else {}
        rows = [
            compare(f"random {i}", sqp, ipopt, *random_problem(rng, **spin))
            for i in range(args.random)
        ]
        kind = "tumbling" if args.tumbling else "cold"
        summary(rows, f"random {kind} (seed {args.seed})")


if __name__ == "__main__":
    main()
