"""Benchmark: the whole 100 s paper-6dof closed loop, fimrs against a reference loop.

Both loops are :func:`fimrs.sim.run_loop` on the same scenario (100 planning steps at 1 Hz,
1,000 UKF predict + update steps at 10 Hz, the truth simulation at 100 Hz, γ > 0, updating):

* **fimrs**: ``fimrs.NMPC`` (``mode="rti"`` by default) and the Rust ``fimrs.UKF``;
* **reference**: ``fimrs.reference.CasadiNMPC`` (casadi/IPOPT on the same discretized NLP,
  warm-started) and filterpy's ``UnscentedKalmanFilter`` on the same joint state
  ``[v, ω, log θ]`` with the same sigma-point parameters, process and measurement noise,
  its process model the same RK4 (``model.step``).

Run ``python benches/bench_loop.py [--scenario paper-6dof] [--repeat 5] [--ref-repeat 1]
[--planner rti|sqp]``. It prints the median wall time of each loop, the time split (planner /
estimator / rest), the ratio and the machine. Targets: fimrs ≤ 2 s and ≥ 10x faster than the
reference loop. ``--scenario payload-grasp`` (90 s, 180 plans at 2 Hz, 900 UKF steps of the
10-parameter model, MuJoCo truth) runs without the reference (the casadi reference is built
for at most 4 parameters); its target is ≤ 5 s.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from typing import Any

import numpy as np

import fimrs
from fimrs.sim import build_estimator, build_planner, machine, run_loop


class Timed:
    """Wrap a planner or an estimator and accumulate the time spent in its methods."""

    def __init__(self, inner: Any, methods: tuple[str, ...]) -> None:
        self._inner = inner
        self.seconds = 0.0
        for name in methods:
            setattr(self, name, self._wrap(getattr(inner, name)))

    def _wrap(self, fn: Any) -> Any:
        def call(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0

        return call

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


class FilterpyUKF:
    """filterpy's UKF on ``[velocities, log θ]`` with the loop's estimator interface.

    Log-parameters keep every sigma point physical (m, I > 0), as fimrs's UKF does with its own
    (pseudo-inertia) coordinates; the speed comparison is like for like: same state size,
    sigma points, RK4 process model and noises.
    """

    def __init__(
        self, scenario: fimrs.Scenario, *, alpha: float, beta: float, kappa: float
    ) -> None:
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        model = scenario.build_model()
        self.model = model
        self.nm = len(model.measured)
        self.measured = np.asarray(model.measured)
        self.pose_idx = np.asarray(model.pose_indices)
        e = scenario.estimator
        n = self.nm + model.ntheta
        points = MerweScaledSigmaPoints(n, alpha=alpha, beta=beta, kappa=kappa)
        self.f = UnscentedKalmanFilter(
            dim_x=n, dim_z=self.nm, dt=scenario.dt_meas, hx=self._hx, fx=self._fx, points=points
        )
        theta0 = np.asarray(e.theta0)
        self.f.x = np.concatenate([scenario.x0[self.measured], np.log(theta0)])
        # log θ has variance (σ/θ)² to first order.
        self.f.P = np.diag(
            np.concatenate([np.diag(scenario.Sigma), np.square(np.asarray(e.theta_std0) / theta0)])
        )
        self.f.Q = np.diag(
            np.concatenate(
                [
                    e.velocity_process_fraction * np.diag(scenario.Sigma),
                    np.full(model.ntheta, e.param_process_std**2),
                ]
            )
        )
        self.f.R = scenario.Sigma.copy()
        self._nis = float("nan")

    def _fx(self, z: np.ndarray, dt: float, *, u: np.ndarray, pose: np.ndarray) -> np.ndarray:
        x = np.empty(self.model.nx)
        x[self.pose_idx] = pose
        x[self.measured] = z[: self.nm]
        x1 = self.model.step(x, u, np.exp(z[self.nm :]), dt)
        return np.concatenate([x1[self.measured], z[self.nm :]])

    def _hx(self, z: np.ndarray) -> np.ndarray:
        return z[: self.nm]

    def predict(self, u: np.ndarray, dt: float, pose: np.ndarray) -> None:
        self.f.predict(dt=dt, u=u, pose=pose)

    def update(self, y: np.ndarray) -> None:
        self.f.update(y)
        r = self.f.y
        self._nis = float(r @ np.linalg.solve(self.f.S, r))

    @property
    def theta(self) -> np.ndarray:
        return np.exp(self.f.x[self.nm :])

    @property
    def P_theta(self) -> np.ndarray:
        J = np.diag(self.theta)  # dθ/d log θ
        return J @ self.f.P[self.nm :, self.nm :] @ J

    @property
    def theta_std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.P_theta))

    @property
    def nis(self) -> float:
        return self._nis


def _ukf_parameters(ukf: Any) -> tuple[float, float, float]:
    return tuple(float(getattr(ukf, k)) for k in ("alpha", "beta", "kappa"))  # type: ignore[return-value]


def one_loop(sc: fimrs.Scenario, *, reference: bool, planner: str) -> dict[str, float]:
    fim_ukf = build_estimator(sc)
    if reference:
        nmpc = build_planner(sc, planner="ipopt")
        alpha, beta, kappa = _ukf_parameters(fim_ukf)
        est: Any = FilterpyUKF(sc, alpha=alpha, beta=beta, kappa=kappa)
    else:
        nmpc = build_planner(sc, planner=planner)
        est = fim_ukf
    tp = Timed(nmpc, ("solve",))
    te = Timed(est, ("predict", "update"))
    t0 = time.perf_counter()
    r = run_loop(sc, tp, te, update=True, seed=0)
    wall = time.perf_counter() - t0
    return {
        "wall": wall,
        "planner": tp.seconds,
        "estimator": te.seconds,
        "rest": wall - tp.seconds - te.seconds,
        "plans": float(len(r.t_plan)),
        "ukf_steps": float(len(r.nis)),
        "final_pos_mm": 1e3 * r.metrics["final_position_error_m"],
        "Izz_err_pct": r.metrics["theta_error_pct"]["Izz"],
    }


def _median(runs: list[dict[str, float]], key: str) -> float:
    return statistics.median(r[key] for r in runs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-6dof")
    ap.add_argument("--planner", choices=("rti", "sqp"), default="rti")
    ap.add_argument("--repeat", type=int, default=5, help="fimrs loops")
    ap.add_argument("--ref-repeat", type=int, default=1, help="reference loops")
    args = ap.parse_args()

    sc = fimrs.load_scenario(args.scenario).updated({"goal_region": {"stop": False}})
    print(f"machine: {machine()}, Python {platform.python_version()}, numpy {np.__version__}")
    print(
        f"scenario {sc.name}: {sc.t_final:g} s, {round(sc.t_final / sc.planner.dt)} plans, "
        f"{round(sc.t_final * sc.estimator.rate_hz)} UKF steps, truth at "
        f"{1 / sc.truth.dt:g} Hz"
    )
    one_loop(sc, reference=False, planner=args.planner)  # warm-up: imports, first allocation
    ours = [one_loop(sc, reference=False, planner=args.planner) for _ in range(args.repeat)]
    ntheta = sc.build_model().ntheta
    if ntheta > fimrs.reference.MAX_NTHETA and args.ref_repeat:
        print(
            f"no reference loop: the casadi/IPOPT reference is built for at most "
            f"{fimrs.reference.MAX_NTHETA} parameters, this model has {ntheta}"
        )
        args.ref_repeat = 0
    ref = [one_loop(sc, reference=True, planner=args.planner) for _ in range(args.ref_repeat)]
    rows = [(f"fimrs ({args.planner} + Rust UKF)", ours), ("reference (IPOPT + filterpy)", ref)]
    rows = [(name, runs) for name, runs in rows if runs]
    print(
        "\n| loop | runs | median wall [s] | planner [s] | estimator [s] | rest [s] | "
        "final pos. err. [mm] | Izz err. [%] |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, runs in rows:
        print(
            f"| {name} | {len(runs)} | {_median(runs, 'wall'):.3f} | "
            f"{_median(runs, 'planner'):.3f} | {_median(runs, 'estimator'):.3f} | "
            f"{_median(runs, 'rest'):.3f} | {_median(runs, 'final_pos_mm'):.3g} | "
            f"{_median(runs, 'Izz_err_pct'):+.2f} |"
        )
    limit = 5.0 if sc.name == "payload-grasp" else 2.0
    if not ref:
        verdict = "met" if _median(ours, "wall") <= limit else "missed"
        print(f"\ntarget: fimrs <= {limit:g} s: {verdict}")
        return
    ratio = _median(ref, "wall") / _median(ours, "wall")
    print(
        f"\nspeed-up (reference / fimrs, median wall): {ratio:.1f}x "
        f"(planner {_median(ref, 'planner') / _median(ours, 'planner'):.1f}x, estimator "
        f"{_median(ref, 'estimator') / _median(ours, 'estimator'):.1f}x)"
    )
    print(
        f"targets: fimrs <= {limit:g} s: "
        f"{'met' if _median(ours, 'wall') <= limit else 'missed'}; "
        f">= 10x: {'met' if ratio >= 10 else 'missed'}"
    )


if __name__ == "__main__":
    main()
