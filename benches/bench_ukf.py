"""Benchmark: fimrs.UKF predict + update against filterpy on the same problem, and the
batch entry point over 1,000 steps: the paper's 6DoF free flyer (``--model principal``,
10 filter states) or the free flyer with full inertial parameters (``--model full``, 16
filter states in log-Cholesky coordinates); ``--detector`` adds the change detector.

Run with ``python benches/bench_ukf.py [--model full] [--detector]``. Prints medians and
ratios.
"""

import argparse
import platform
import time

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

import fimrs
from fimrs import inertia

DT, SV = 0.1, 0.002
#: model name -> (model, truth, guess, chart η -> θ used by the filterpy twin)
MODELS = {
    "principal": (
        lambda: fimrs.RigidBody6(),
        np.array([9.7, 7.0, 7.0, 10.0]),
        np.array([6.0, 5.0, 5.0, 7.0]),
        np.exp,
    ),
    "full": (
        lambda: fimrs.RigidBody6(inertia="full"),
        np.array([9.7, 0.03, -0.05, 0.08, 7.0, 7.0, 10.0, 0.2, -0.1, 0.1]),
        np.array([6.0, 0.0, 0.0, 0.0, 5.0, 5.0, 7.0, 0.0, 0.0, 0.0]),
        inertia.from_log_cholesky,
    ),
}
MODEL = "principal"
DETECTOR = False


def setup():
    make, truth, guess, chart = MODELS[MODEL]
    return make(), truth, guess, chart


def data(steps, seed=0):
    model, truth, _, _ = setup()
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.standard_normal((steps // 10 + 1, 6)), 10, axis=0)[:steps]
    x = np.zeros(13)
    x[6] = 1.0
    poses, Y = [], []
    for u in U:
        poses.append(x[:7].copy())
        x = model.step(x, u, truth, DT, 4)
        Y.append(x[7:] + SV * rng.standard_normal(6))
    return model, U, np.array(poses), np.array(Y)


def make_fimrs(model):
    _, _, guess, _ = setup()
    std = 0.4 * np.maximum(np.abs(guess), 0.25)
    detector = fimrs.ChangeDetector() if DETECTOR else None
    return fimrs.UKF(model, guess, np.diag(std**2), R=np.eye(6) * SV**2, detector=detector)


def make_filterpy(model, ukf):
    meas, ny, n = list(model.measured), 6, 6 + model.ntheta
    chart = setup()[3]

    def fx(s, dt, u, pose):
        x = np.empty(13)
        x[:7], x[7:] = pose, s[:ny]
        xn = model.step(x, u, chart(s[ny:]), dt, 1, renormalize=False)
        out = s.copy()
        out[:ny] = xn[meas]
        return out

    points = MerweScaledSigmaPoints(n, alpha=1.0, beta=2.0, kappa=0.0)
    kf = UnscentedKalmanFilter(n, ny, DT, hx=lambda s: s[:ny], fx=fx, points=points)
    kf.x, kf.P, kf.R = ukf.x_filter.copy(), ukf.P_filter.copy(), ukf.R
    return kf


def per_step(run, steps, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        run()
        times.append((time.perf_counter() - t) / steps)
    return float(np.median(times))


def main():
    global MODEL, DETECTOR
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=sorted(MODELS), default="principal")
    ap.add_argument("--detector", action="store_true", help="with fimrs.ChangeDetector()")
    args = ap.parse_args()
    MODEL, DETECTOR = args.model, args.detector
    cpu = platform.processor() or platform.machine()
    print(f"machine: {cpu}, python {platform.python_version()}")
    print(f"model: {MODEL}, detector: {DETECTOR}")
    steps = 1000
    model, U, poses, Y = data(steps)

    def fimrs_loop():
        f = make_fimrs(model)
        for k in range(steps):
            f.predict(U[k], DT, poses[k])
            f.update(Y[k])

    def filterpy_loop(n=100):
        f = make_filterpy(model, make_fimrs(model))
        for k in range(n):
            # Q in filter coordinates at the current mean (what fimrs does internally)
            f.Q = np.diag(np.r_[np.full(6, 1e-4 * SV**2), np.full(model.ntheta, 1e-10)])
            f.predict(u=U[k], pose=poses[k])
            f.update(Y[k])

    def fimrs_batch():
        make_fimrs(model).batch_filter(U, poses, Y, DT)

    t_fimrs = per_step(fimrs_loop, steps, 15)
    t_fpy = per_step(filterpy_loop, 100, 5)
    t_batch = per_step(fimrs_batch, steps, 15)
    print(f"predict+update, fimrs.UKF from Python : {t_fimrs * 1e6:8.2f} us/step (median)")
    print(f"predict+update, filterpy UKF          : {t_fpy * 1e6:8.2f} us/step (median)")
    print(
        f"batch_filter over {steps} steps        : {t_batch * steps * 1e3:8.3f} ms "
        f"({t_batch * 1e6:.2f} us/step)"
    )
    print(f"ratio filterpy / fimrs (per call)     : {t_fpy / t_fimrs:8.1f}x")
    print(f"ratio filterpy / fimrs (batch)        : {t_fpy / t_batch:8.1f}x")
    print(f"ratio per-call / batch                : {t_fimrs / t_batch:8.2f}x")


if __name__ == "__main__":
    main()
