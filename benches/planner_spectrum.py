"""Diagnostic: why the SQP converges linearly on the frozen-model stress loop.

The SQP's QP models the reduced Hessian of ``J`` in the inputs by ``H₀``: the Gauss-Newton
tracking Hessian (condensed through the linearized dynamics), ``2R`` and the proximal
``ρ I``; the information term contributes only its gradient. Near a minimizer the
iteration ``δU = −H₀⁻¹ ∇J`` contracts the error along each eigenvector of ``H₀⁻¹ H`` (``H``
the exact reduced Hessian) by ``|1 − λ|``, so its rate is set by the eigenvalues ``λ`` far
from 1.

This script flies the frozen-model loop of ``bench_nmpc.py --estimator frozen`` (``sqp``
driving) to ``--step``, solves that step's problem to a tight tolerance (the reference
optimum), and at that optimum builds

- ``H`` by central differences of the exact reduced gradient ``∇J`` (the Rust rollout, the
  information gradient and the adjoint sweep of the QP's linear model),
- ``H₀⁻¹`` column by column from the QP step's response to perturbations of its linear
  term (on the free inputs, whose bounds are inactive),

and prints the spread of ``λ(H₀⁻¹ H)``, how many modes contract slowly, the eigenvalues of
the missing curvature ``H − H₀`` (its sign and rank say whether a positive semi-definite
or low-rank correction could capture it), and how far the default solve's ``J`` is from
the reference.

Run ``python benches/planner_spectrum.py [--step 14] [--rho 1e-6]``.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import fimrs

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_nmpc as loop  # noqa: E402  (the stress loop's problem and truth)


def fly_to(step: int, planner: fimrs.NMPC, model) -> tuple[np.ndarray, fimrs.Plan]:
    """The state at ``step`` of the frozen loop driven by ``planner``, and its plan there."""
    x = loop.start_state()
    for k in range(step):
        plan = planner.solve(x, loop.THETA0, loop.P0, t=float(k))
        x = model.step(x, plan.u0, loop.THETA_TRUE, 1.0, substeps=10)
    return x, planner.solve(x, loop.THETA0, loop.P0, t=float(step))


class ReducedModel:
    """The exact reduced gradient of ``J`` and the QP step at one state of the loop."""

    def __init__(self, planner: fimrs.NMPC, model, x, t: float) -> None:
        self.pl, self.model, self.p = planner, model, planner.problem
        self.x, self.theta, self.prior = self.p.check(x, loop.THETA0, loop.P0)
        self.gamma = self.p.gamma(t, x, loop.P0)

    def gradient(self, U: np.ndarray):
        """``(∇J (N, nu), rollout, γ ∇ Σ crit)`` at ``U``."""
        p = self.p
        roll = self.model.rollout(self.x, U, self.theta, p.dt, p.substeps)
        _, g = p.information(self.x, U, self.theta, self.prior, gradient=True)
        self.pl._sync_objective()
        self.pl._stage.assemble(roll.x, roll.A, roll.B, U, self.gamma * g, 1e-6, 1.0)
        return self.pl._stage.reduced_gradient.copy(), roll, self.gamma * g

    def hessian(self, U: np.ndarray, free: np.ndarray, h: float = 1e-6) -> np.ndarray:
        """``H`` on the ``free`` inputs by central differences of :meth:`gradient`."""
        H = np.zeros((free.size, free.size))
        for j, i in enumerate(free):
            e = np.zeros(U.size)
            e[i] = h
            gp = self.gradient(U + e.reshape(U.shape))[0].ravel()
            gm = self.gradient(U - e.reshape(U.shape))[0].ravel()
            H[:, j] = ((gp - gm) / (2.0 * h))[free]
        return 0.5 * (H + H.T)

    def model_inverse(self, U, free, rho: float, h: float = 1e-4) -> np.ndarray:
        """``H₀⁻¹`` on the ``free`` inputs from the QP step's response to its linear term."""
        _, roll, g_info = self.gradient(U)

        def step(g):
            dU, *_ = self.pl._stage.solve_at(roll.x, roll.A, roll.B, U, g, rho, 1.0)
            return dU.ravel()

        d0 = step(g_info)
        M = np.zeros((free.size, free.size))
        for j, i in enumerate(free):
            e = np.zeros(U.size)
            e[i] = h
            M[:, j] = -(step(g_info + e.reshape(U.shape)) - d0)[free] / h
        return 0.5 * (M + M.T)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--step", type=int, default=14, help="loop step to analyse")
    ap.add_argument("--rho", type=float, default=1e-6, help="proximal weight of H₀")
    args = ap.parse_args()
    model = fimrs.RigidBody6("inertial")
    kw = loop.problem()
    planner = fimrs.NMPC(model, mode="sqp", **kw)
    x, plan = fly_to(args.step, planner, model)
    tight = fimrs.NMPC(model, mode="sqp", tol=1e-12, stat_tol=1e-7, max_iter=400, **kw)
    ref = tight.solve(x, loop.THETA0, loop.P0, t=float(args.step), u_guess=plan.u)
    print(
        f"step {args.step}: default sqp {plan.status} after {plan.iterations} iterations, "
        f"J = {plan.cost:.8g}; tight solve {ref.status} after {ref.iterations}, "
        f"J = {ref.cost:.8g} (default {plan.cost / ref.cost - 1:+.1e} relative)"
    )
    U = ref.u.copy()
    red = ReducedModel(planner, model, x, float(args.step))
    p = red.p
    eps = 1e-6 * (p.u_max - p.u_min)
    free = np.flatnonzero(((U > p.u_min + eps) & (U < p.u_max - eps)).ravel())
    g = red.gradient(U)[0].ravel()
    print(f"free inputs {free.size} of {U.size}; max |∇J| on them {np.abs(g[free]).max():.1e}")
    H = red.hessian(U, free)
    M = red.model_inverse(U, free, args.rho)
    H0 = np.linalg.inv(M)
    ev_h, ev_0 = np.linalg.eigvalsh(H), np.linalg.eigvalsh(H0)
    print(f"eig H  (exact): min {ev_h[0]:.3e}, max {ev_h[-1]:.3e}")
    print(f"eig H₀ (model): min {ev_0[0]:.3e}, max {ev_0[-1]:.3e}")
    lam = np.sort(np.linalg.eigvals(M @ H).real)
    rate = np.abs(1.0 - lam)
    print(
        f"λ(H₀⁻¹ H): {lam[0]:.3f} .. {lam[-1]:.3f}; modes with |1 − λ| > 0.5: "
        f"{int(np.sum(rate > 0.5))}, > 0.2: {int(np.sum(rate > 0.2))}, "
        f"> 0.1: {int(np.sum(rate > 0.1))} (of {free.size})"
    )
    ev_d = np.linalg.eigvalsh(H - H0)
    print(
        f"missing curvature H − H₀: eigenvalues {ev_d[0]:.3g} .. {ev_d[-1]:.3g}; "
        f"{int(np.sum(ev_d < -1e-2))} below −0.01, {int(np.sum(ev_d > 1e-2))} above 0.01"
    )


if __name__ == "__main__":
    main()
