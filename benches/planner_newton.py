"""Diagnostic: how many iterations an SQP with the exact Hessian needs on the stress loop.

The frozen-model stress loop of ``bench_nmpc.py --estimator frozen`` takes a median of 26
SQP iterations per solve with the QP's model ``H₀`` (Gauss-Newton tracking, ``2R``, the
proximal ``ρ I``; the information term contributes its gradient only). This script asks
what exact second-order information would buy: at the chosen steps of that loop it takes
the planner's own first iteration from its warm start, then iterates

    δU = argmin ½ δUᵀ |H| δU + ∇Jᵀ δU   subject to the input bounds

with ``H`` the exact reduced Hessian of ``J`` in the inputs (central differences of the
exact gradient, :class:`planner_spectrum.ReducedModel`), ``|H|`` its eigenvalues taken by
absolute value (a positive definite model where ``J`` is not convex), the box QP solved by
Clarabel, Armijo backtracking on the true ``J`` and the planner's own convergence test
(predicted decrease below ``tol (1 + |J|)``, projected gradient below ``stat_tol``).

Each iteration costs ``2 N nu`` gradient evaluations, so this measures iterations, not
time. Run ``python benches/planner_newton.py [--steps 5 9 11 14 17 20 25]``.
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import sys

import clarabel
import numpy as np
import scipy.sparse as sp

import fimrs

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_nmpc as loop  # noqa: E402  (the stress loop's problem and truth)
from planner_spectrum import ReducedModel  # noqa: E402


def box_qp(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``argmin ½ dᵀ H d + gᵀ d`` subject to ``lo ≤ d ≤ hi`` (Clarabel)."""
    n = g.size
    A = sp.vstack([sp.eye(n), -sp.eye(n)]).tocsc()
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    cones = [clarabel.NonnegativeConeT(2 * n)]
    solver = clarabel.DefaultSolver(
        sp.csc_matrix(np.triu(H)), g, A, np.concatenate([hi, -lo]), cones, settings
    )
    return np.asarray(solver.solve().x)


class ExactNewton:
    """The exact-Hessian SQP at one state of the loop."""

    def __init__(self, planner: fimrs.NMPC, model, x, t: float) -> None:
        self.pl, self.x, self.t = planner, x, t
        self.red = ReducedModel(planner, model, x, t)
        p = self.red.p
        self.lo = np.broadcast_to(p.u_min, (p.N, model.nu)).ravel()
        self.hi = np.broadcast_to(p.u_max, (p.N, model.nu)).ravel()
        self.half = 0.5 * (self.hi - self.lo)

    def cost(self, U: np.ndarray) -> float:
        return self.pl.evaluate(self.x, loop.THETA0, loop.P0, U, self.t)[0]

    def step(self, U: np.ndarray, J: float) -> tuple[np.ndarray, float, bool]:
        """One iteration from ``U``: ``(U⁺, J⁺, converged at U)``."""
        g = self.red.gradient(U)[0].ravel()
        H = self.red.hessian(U, np.arange(U.size), h=1e-5)
        w, V = np.linalg.eigh(H)
        Hc = (V * np.maximum(np.abs(w), 1e-8 * np.abs(w).max())) @ V.T
        u = U.ravel()
        d = box_qp(Hc, g, self.lo - u, self.hi - u)
        pred = -(g @ d + 0.5 * d @ Hc @ d)
        chi = np.max(np.abs(np.clip(u - g * self.half**2, self.lo, self.hi) - u) / self.half)
        if pred <= self.pl.tol * (1.0 + abs(J)) and chi <= self.pl.stat_tol:
            return U, J, True
        alpha = 1.0
        while alpha > 1e-3:
            Ut = np.clip(u + alpha * d, self.lo, self.hi).reshape(U.shape)
            Jt = self.cost(Ut)
            if Jt <= J - 1e-4 * alpha * pred:
                return Ut, Jt, False
            alpha *= 0.5
        return U, J, True  # no descent along the step: as far as this model goes

    def run(self, U: np.ndarray, max_iter: int = 40) -> tuple[int, float]:
        """Iterations (including the planner's first) until converged, and the final J."""
        J = self.cost(U)
        for it in range(1, max_iter):
            U, J, done = self.step(U, J)
            if done:
                return it, J
        return max_iter, J


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, nargs="+", default=[5, 9, 11, 14, 17, 20, 25])
    args = ap.parse_args()
    model = fimrs.RigidBody6("inertial")
    kw = loop.problem()
    planner = fimrs.NMPC(model, mode="sqp", **kw)
    tight = fimrs.NMPC(model, mode="sqp", tol=1e-12, stat_tol=1e-7, max_iter=400, **kw)
    x, counts = loop.start_state(), []
    for k in range(max(args.steps) + 1):
        if k in args.steps:
            first = copy.deepcopy(planner)
            first.max_iter, first.globalize = 1, False
            U1 = first.solve(x, loop.THETA0, loop.P0, t=float(k)).u
            its, J = ExactNewton(planner, model, x, float(k)).run(U1)
        plan = planner.solve(x, loop.THETA0, loop.P0, t=float(k))
        if k in args.steps:
            ref = tight.solve(x, loop.THETA0, loop.P0, t=float(k), u_guess=plan.u)
            counts.append(its)
            print(
                f"step {k}: exact Hessian {its} iterations, J {J / ref.cost - 1:+.1e} from "
                f"the tight optimum; the planner {plan.iterations} iterations, "
                f"J {plan.cost / ref.cost - 1:+.1e}",
                flush=True,
            )
        x = model.step(x, plan.u0, loop.THETA_TRUE, 1.0, substeps=10)
    print(f"exact Hessian: median {statistics.median(counts)} iterations, {counts}")


if __name__ == "__main__":
    main()
