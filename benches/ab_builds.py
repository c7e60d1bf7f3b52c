"""Benchmark: two builds of the Rust core side by side in one process (A/B of a kernel change).

On a shared, noisy machine two criterion runs minutes apart can differ by 2x, and two runs
at the same time on the two cores by 1.6x for identical code. This script loads both builds
of ``fimrs._core`` (the compiled extension, e.g. a copy kept from before a change and the
current one) into one Python process and times the same calls on each, interleaved in
blocks, alternating which build goes first, so that the load hits both alike. It reports
per kernel the median time of each build and the median and quartiles of the per-block
ratio new / base, and checks that both builds compute the same values.

Run ``python benches/ab_builds.py BASE.so [NEW.so] [--blocks 40] [--calls 20]``; ``NEW``
defaults to the installed ``fimrs._core``. Keep a base with
``cp python/fimrs/_core.abi3.so /tmp/base_core.abi3.so`` before rebuilding.
"""

from __future__ import annotations

import argparse
import importlib.util
import platform
import statistics
import sys
import time
import types

import numpy as np

import fimrs

THETA = {
    "principal": np.array([9.7, 7.0, 7.0, 10.0]),
    "full": np.array([9.7, 0.05, -0.03, 0.08, 7.0, 7.5, 10.0, 0.3, -0.2, 0.4]),
}
SIGMA = np.diag(np.full(6, 0.005**2))


def load_core(package: str, path: str) -> types.ModuleType:
    """The extension at ``path`` as ``package._core`` (its init symbol is ``PyInit__core``,
    so the module's own name must stay ``_core``; the parent package tells builds apart)."""
    parent = types.ModuleType(package)
    parent.__path__ = []
    sys.modules[package] = parent
    spec = importlib.util.spec_from_file_location(f"{package}._core", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"{path}: not a loadable extension module")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def kernels(core: types.ModuleType, inertia: str) -> dict:
    """The calls timed for one build: rollout and information gradient, N = 40."""
    model = core.RigidBody6("inertial", inertia=inertia)
    x0 = np.zeros(13)
    x0[6] = 1.0
    U = 0.3 * np.random.default_rng(0).standard_normal((40, 6))
    theta = THETA[inertia]
    prior = np.eye(theta.size)
    return {
        "rollout": lambda: model.rollout(x0, U, theta, 1.0).theta_jac,
        "info_cost+gradient": lambda: core.info_cost(
            model, x0, U, theta, 1.0, SIGMA, prior, gradient=True
        )[1],
    }


def block(f, calls: int) -> float:
    """Mean time of one call over ``calls`` calls (µs)."""
    t = time.perf_counter()
    for _ in range(calls):
        f()
    return (time.perf_counter() - t) / calls * 1e6


def compare(fa, fb, blocks: int, calls: int) -> tuple[list[float], list[float]]:
    ta, tb = [], []
    for rep in range(blocks):
        order = ((fa, ta), (fb, tb)) if rep % 2 else ((fb, tb), (fa, ta))
        for f, times in order:
            times.append(block(f, calls))
    return ta, tb


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("base", help="the base build's _core extension (.so)")
    ap.add_argument("new", nargs="?", default=fimrs._core.__file__, help="the new build's")
    ap.add_argument("--blocks", type=int, default=40)
    ap.add_argument("--calls", type=int, default=20)
    args = ap.parse_args()
    base, new = load_core("fimrs_base", args.base), load_core("fimrs_new", args.new)
    print(f"machine: {platform.platform()}, Python {platform.python_version()}")
    print(f"base {args.base}\nnew  {args.new}")
    for inertia in ("principal", "full"):
        ka, kb = kernels(base, inertia), kernels(new, inertia)
        for name in ka:
            va, vb = ka[name](), kb[name]()
            diff = float(np.abs(va - vb).max() / max(np.abs(va).max(), 1e-300))
            ta, tb = compare(ka[name], kb[name], args.blocks, args.calls)
            r = np.array(tb) / np.array(ta)
            print(
                f"{inertia:9s} {name:18s} base {statistics.median(ta):7.1f} µs  "
                f"new {statistics.median(tb):7.1f} µs  new/base {np.median(r):.3f} "
                f"(quartiles {np.percentile(r, 25):.3f}-{np.percentile(r, 75):.3f}); "
                f"values differ by {diff:.1e} relative"
            )


if __name__ == "__main__":
    main()
