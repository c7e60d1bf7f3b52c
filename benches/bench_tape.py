"""A model from casadi run by the Rust kernels: RigidBody6 as a CasadiModel vs the
built-in RigidBody6 and vs casadi SX functions of the same computations, side by side.

RigidBody6 (inertial forces and body forces), N = 40, dt = 1 s, the paper's truth
parameters. The CasadiModel is the casadi twin of the built-in dynamics
(``fimrs.casadi_models.casadi_dynamics``), read into a Rust tape; every kernel then runs
that tape on the same dual numbers as the hand-written model. Computations, checked to
agree first and then timed interleaved in one process:

* ``rollout``: the trajectory with A_k, B_k, Θ_k and φ_k (casadi: an SX Function of
  the unrolled RK4 with its Jacobians by casadi's AD);
* ``info_cost``: Σ_i tr(F_i⁻¹) with its gradient with respect to the 240 inputs
  (casadi: reverse-mode AD of the same expression);
* ``info_gauss_newton``: the A-criterion's residuals with their input Jacobian (the
  planner's curvature; built-in only as the reference).

Run: ``python benches/bench_tape.py``. Reports medians and the ratios tape/built-in
(target ≤ 3) and casadi/tape (target ≥ 2).
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

import casadi as ca
import numpy as np

import fimrs
from fimrs.casadi_models import casadi_dynamics

sys.path.insert(0, str(Path(__file__).parent))
import bench_core  # noqa: E402  (the casadi rollout and information functions)

N, DT = bench_core.N, bench_core.DT
THETA, SIGMA, PRIOR, W = bench_core.THETA, bench_core.SIGMA, bench_core.PRIOR, bench_core.W
X0, U = bench_core.X0, bench_core.U


def twin(model: fimrs.RigidBody6) -> fimrs.CasadiModel:
    """The built-in model's casadi expression as a CasadiModel."""
    f = casadi_dynamics(model)
    x, u, th = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate(("x", "u", "theta")))
    return fimrs.CasadiModel(
        x,
        u,
        th,
        f(x, u, th),
        measured=model.measured,
        quaternion=model.quaternion,
        positions=model.positions,
        constraints=model.constraints,
        name=f"{model.name} (casadi)",
    )


def check(model, tape, croll, cinfo) -> None:
    """The three implementations agree before anything is timed."""
    a, b = model.rollout(X0, U, THETA, DT), tape.rollout(X0, U, THETA, DT)
    for k in ("x", "A", "B", "theta_jac", "phi"):
        ref = getattr(a, k)
        assert np.max(np.abs(getattr(b, k) - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref))), k
    xs, As = croll(U, THETA)[:2]
    assert np.allclose(np.array(xs).T, a.x, atol=1e-10)
    assert np.allclose(np.array(As).reshape(N, 13, 13), a.A, atol=1e-10)
    J, g = fimrs.info_cost(model, X0, U, THETA, DT, SIGMA, PRIOR, weights=W)
    Jt, gt = fimrs.info_cost(tape, X0, U, THETA, DT, SIGMA, PRIOR, weights=W)
    Jc, gc = cinfo(U, THETA)
    assert abs(Jt - J) <= 1e-12 * J and np.allclose(gt, g, rtol=1e-10, atol=1e-14)
    assert abs(float(Jc) - J) <= 1e-9 * J and np.allclose(np.array(gc), g, rtol=1e-7, atol=1e-12)


def interleaved(funs: dict[str, object], repeat: int, number: int) -> dict[str, float]:
    """Median µs per call of each function, the functions timed in turn per repeat."""
    import time

    samples: dict[str, list[float]] = {k: [] for k in funs}
    for _ in range(repeat):
        for k, fun in funs.items():
            t0 = time.perf_counter()
            for _ in range(number):
                fun()  # type: ignore[operator]
            samples[k].append((time.perf_counter() - t0) / number * 1e6)
    return {k: float(np.median(v)) for k, v in samples.items()}


def kernels(model, tape, croll, cinfo) -> dict[str, tuple]:
    """``name: (built-in, tape, casadi or None, (repeat, number))``."""

    def info(m):
        return lambda: fimrs.info_cost(m, X0, U, THETA, DT, SIGMA, PRIOR, weights=W)

    def gauss_newton(m):
        return lambda: fimrs.info_gauss_newton(m, X0, U, THETA, DT, SIGMA, PRIOR, weights=W)

    return {
        "rollout with derivatives (N=40)": (
            lambda: model.rollout(X0, U, THETA, DT),
            lambda: tape.rollout(X0, U, THETA, DT),
            lambda: croll(U, THETA),
            (15, 40),
        ),
        "info_cost with gradient (N=40)": (
            info(model),
            info(tape),
            lambda: cinfo(U, THETA),
            (9, 15),
        ),
        "info_gauss_newton (N=40)": (gauss_newton(model), gauss_newton(tape), None, (9, 15)),
    }


def main() -> None:
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
        f"Python {sys.version.split()[0]}, {platform.system()} {platform.release()}"
    )
    print(
        f"{'force frame / kernel':40s} {'built-in':>10s} {'tape':>10s} {'casadi SX':>10s} "
        f"{'tape/built-in':>14s} {'casadi/tape':>12s}"
    )
    for frame in ("inertial", "body"):
        model = fimrs.RigidBody6(force_frame=frame)
        tape = twin(model)
        _, croll, cinfo = bench_core.casadi_functions(model)
        check(model, tape, croll, cinfo)
        cases = kernels(model, tape, croll, cinfo)
        for name, (fb, ft, fc, (rep, num)) in cases.items():
            funs = {"built-in": fb, "tape": ft}
            if fc is not None:
                funs["casadi"] = fc
            t = interleaved(funs, rep, num)
            tc = t.get("casadi")
            casadi = f"{tc:8.1f}us" if tc else f"{'-':>10s}"
            ratio = f"{tc / t['tape']:11.1f}x" if tc else f"{'-':>12s}"
            print(
                f"{frame + ' / ' + name:40s} {t['built-in']:8.1f}us {t['tape']:8.1f}us "
                f"{casadi} {t['tape'] / t['built-in']:13.2f}x {ratio}"
            )


if __name__ == "__main__":
    main()
