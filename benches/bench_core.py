"""Core kernels from Python: fimrs vs a casadi SX function and plain numpy, side by side.

RigidBody6 (inertial forces), N = 40, dt = 1 s, the paper's truth parameters.
Three computations, each implemented three ways, checked to agree, then timed
in one process, interleaved:

* ``step``: one RK4 interval;
* ``rollout``: the trajectory with A_k, B_k, Θ_k and φ_k;
* ``info_cost``: Σ_i tr(F_i⁻¹) with its gradient with respect to the 240 inputs.

Baselines: casadi SX Functions of the same expressions (``fimrs.casadi_models``;
Jacobians and the reverse-mode gradient by casadi's AD), and numpy (vectorized
complex-step derivatives: exact to rounding, the usual way to get derivatives
from plain numpy code). A second table times the rollout and the information cost of
``RigidBody6(inertia="full")`` (10 parameters: mass, centre of mass, inertia tensor)
against casadi SX. Run: ``python benches/bench_core.py``.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time

import casadi as ca
import numpy as np

import fimrs
from fimrs.casadi_models import casadi_fim_increment, casadi_rk4_step

N, DT = 40, 1.0
MODEL = fimrs.RigidBody6()
THETA = np.array([9.7, 7.0, 7.0, 10.0])
SIGMA = 1e-4 * np.eye(6)
PRIOR = np.eye(4)
W = 10.0  # measurements per interval
X0 = np.array([1.0, -0.5, 0.5, 0.35355339, 0.35355339, 0.0, 0.8660254, 0, 0, 0, 0, 0, 0])
U = 0.1 * np.sin(0.37 * np.arange(N * 6)).reshape(N, 6)
FULL = fimrs.RigidBody6(inertia="full")
#: The paper's truth with the centre of mass 5 cm off the origin and small products.
THETA_FULL = np.array([9.7, 0.05, -0.03, 0.02, 7.0, 7.0, 10.0, 0.2, -0.1, 0.15])
PRIOR_FULL = np.eye(10)


# ---------------------------------------------------------------- numpy
def f_np(x, u, th):
    """RigidBody6 dynamics, batched over leading axes, complex-safe."""
    q, v, w = x[..., 3:7], x[..., 7:10], x[..., 10:13]
    qx, qy, qz, qw = (q[..., i] for i in range(4))
    wx, wy, wz = (w[..., i] for i in range(3))
    qd = 0.5 * np.stack(
        [
            qw * wx + qy * wz - qz * wy,
            qw * wy - qx * wz + qz * wx,
            qw * wz + qx * wy - qy * wx,
            -qx * wx - qy * wy - qz * wz,
        ],
        axis=-1,
    )
    inertia = th[..., 1:4]
    h = inertia * w
    wd = (u[..., 3:6] - np.cross(w, h)) / inertia
    return np.concatenate([v, qd, u[..., 0:3] / th[..., :1], wd], axis=-1)


def rk4_np(x, u, th, dt=DT):
    k1 = f_np(x, u, th)
    k2 = f_np(x + 0.5 * dt * k1, u, th)
    k3 = f_np(x + 0.5 * dt * k2, u, th)
    k4 = f_np(x + dt * k3, u, th)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


H = 1e-30
EYE = np.eye(13 + 6 + 4)


def rollout_np(x0, U, th):
    """A, B, Θ by one batched complex-step evaluation (23 directions) per interval."""
    xs, A, B, T, phi = [x0], [], [], [], [np.zeros((13, 4))]
    for k in range(N):
        z = np.concatenate([xs[-1], U[k], th]) + 1j * H * EYE
        y = rk4_np(z[:, :13], z[:, 13:19], z[:, 19:])
        J = y.imag.T / H
        xs.append(y[0].real)
        A.append(J[:, :13])
        B.append(J[:, 13:19])
        T.append(J[:, 19:])
        phi.append(A[-1] @ phi[-1] + T[-1])
    return np.array(xs), np.array(A), np.array(B), np.array(T), np.array(phi)


def info_np(x0, U, th):
    """Σ tr(F_i⁻¹) and its gradient: complex step in θ inside, in U outside (batched)."""
    nb = N * 6 + 1
    dU = np.concatenate([np.zeros((1, N, 6)), (1j * H * np.eye(N * 6)).reshape(-1, N, 6)])
    Ub = U[None] + dU  # (nb, N, 6): the nominal plus one perturbation per input
    # φ from RK4 on the augmented system [x; φ] with analytic f_x, f_θ (the same numbers
    # as the discrete recursion); the complex step in U then differentiates through it.
    x = np.broadcast_to(x0, (nb, 13)).astype(complex)
    phi = np.zeros((nb, 13, 4), dtype=complex)
    F = np.broadcast_to(PRIOR, (nb, 4, 4)).astype(complex)
    J = np.zeros(nb, dtype=complex)
    sinv = np.linalg.inv(SIGMA)
    for k in range(N):
        x, phi = rk4_aug_np(x, phi, Ub[:, k], th)
        cphi = phi[:, 7:13, :]
        F = F + W * np.einsum("bri,rs,bsj->bij", cphi, sinv, cphi)
        J = J + np.trace(np.linalg.inv(F), axis1=1, axis2=2)
    return J[0].real, (J[1:].imag / H).reshape(N, 6)


def jac_f_np(x, u, th):
    """Analytic f_x (13x13) and f_θ (13x4), batched, complex-safe."""
    b = x.shape[0]
    q, w = x[:, 3:7], x[:, 10:13]
    fx = np.zeros((b, 13, 13), dtype=x.dtype)
    ft = np.zeros((b, 13, 4), dtype=x.dtype)
    fx[:, 0:3, 7:10] = np.eye(3)
    qx, qy, qz, qw = q.T
    wx, wy, wz = w.T
    # q̇ = ½ Ω(ω) q  and  q̇ = ½ Ξ(q) ω
    Om = 0.5 * np.stack(
        [
            np.stack([0 * wx, wz, -wy, wx], -1),
            np.stack([-wz, 0 * wx, wx, wy], -1),
            np.stack([wy, -wx, 0 * wx, wz], -1),
            np.stack([-wx, -wy, -wz, 0 * wx], -1),
        ],
        axis=1,
    )
    Xi = 0.5 * np.stack(
        [
            np.stack([qw, -qz, qy], -1),
            np.stack([qz, qw, -qx], -1),
            np.stack([-qy, qx, qw], -1),
            np.stack([-qx, -qy, -qz], -1),
        ],
        axis=1,
    )
    fx[:, 3:7, 3:7] = Om
    fx[:, 3:7, 10:13] = Xi
    m, I1, I2, I3 = th
    ft[:, 7:10, 0] = -u[:, 0:3] / m**2
    # ω̇ = I⁻¹(τ − ω × Iω)
    Iv = np.array([I1, I2, I3])
    c = np.cross(w, Iv * w)
    fx[:, 10, 11], fx[:, 10, 12] = -(I3 - I2) * wz / I1, -(I3 - I2) * wy / I1
    fx[:, 11, 10], fx[:, 11, 12] = -(I1 - I3) * wz / I2, -(I1 - I3) * wx / I2
    fx[:, 12, 10], fx[:, 12, 11] = -(I2 - I1) * wy / I3, -(I2 - I1) * wx / I3
    a = u[:, 3:6] - c
    # ∂c/∂I: c = ((I3−I2) wy wz, (I1−I3) wx wz, (I2−I1) wx wy)
    dc = np.zeros((b, 3, 3), dtype=x.dtype)
    dc[:, 0, 1], dc[:, 0, 2] = -wy * wz, wy * wz
    dc[:, 1, 0], dc[:, 1, 2] = wx * wz, -wx * wz
    dc[:, 2, 0], dc[:, 2, 1] = -wx * wy, wx * wy
    for i in range(3):
        ft[:, 10 + i, 1:4] = -dc[:, i, :] / Iv[i]
        ft[:, 10 + i, 1 + i] += -a[:, i] / Iv[i] ** 2
    return fx, ft


def rk4_aug_np(x, phi, u, th, dt=DT):
    def g(xs, ps):
        fx, ft = jac_f_np(xs, u, th)
        return f_np(xs, u, th), fx @ ps + ft

    k1 = g(x, phi)
    k2 = g(x + dt / 2 * k1[0], phi + dt / 2 * k1[1])
    k3 = g(x + dt / 2 * k2[0], phi + dt / 2 * k2[1])
    k4 = g(x + dt * k3[0], phi + dt * k3[1])
    return (
        x + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
        phi + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
    )


# ---------------------------------------------------------------- casadi
def casadi_functions(model=MODEL, prior=PRIOR):
    nt = model.ntheta
    step = casadi_rk4_step(model, DT)
    x, u, th = ca.SX.sym("x", 13), ca.SX.sym("u", 6), ca.SX.sym("t", nt)
    y = step(x, u, th)
    step_jac = ca.Function(
        "sj", [x, u, th], [y, ca.jacobian(y, x), ca.jacobian(y, u), ca.jacobian(y, th)]
    )
    Us = ca.SX.sym("U", N, 6)
    xs, phi = ca.SX(X0), ca.SX.zeros(13, nt)
    outs = [xs]
    As, Bs, Ts, phis = [], [], [], [phi]
    for k in range(N):
        y, A, B, T = step_jac(xs, Us[k, :].T, th)
        phi = ca.mtimes(A, phi) + T
        xs = y
        outs.append(xs)
        As.append(A)
        Bs.append(B)
        Ts.append(T)
        phis.append(phi)
    rollout = ca.Function(
        "rollout",
        [Us, th],
        [ca.horzcat(*outs), ca.vertcat(*As), ca.vertcat(*Bs), ca.vertcat(*Ts), ca.vertcat(*phis)],
    )
    F = ca.SX(prior)
    J = 0
    sinv = np.linalg.inv(SIGMA)
    for k in range(N):
        F = F + W * casadi_fim_increment(model, phis[k + 1], sinv)
        J += ca.trace(ca.inv(F))
    info = ca.Function("info", [Us, th], [J, ca.gradient(J, Us)])
    return ca.Function("step", [x, u, th], [step(x, u, th)]), rollout, info


def median_us(fun, repeat: int, number: int) -> float:
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fun()
        samples.append((time.perf_counter() - t0) / number * 1e6)
    return statistics.median(samples)


def main() -> None:
    cstep, croll, cinfo = casadi_functions()
    # agreement first
    r = MODEL.rollout(X0, U, THETA, DT)
    xs, A, B, T, phi = rollout_np(X0, U, THETA)
    assert np.allclose(r.A, A, atol=1e-10) and np.allclose(r.phi, phi, atol=1e-10)
    J, g = fimrs.info_cost(MODEL, X0, U, THETA, DT, SIGMA, PRIOR, weights=W)
    Jc, gc = cinfo(U, THETA)
    Jn, gn = info_np(X0, U, THETA)
    assert abs(J - float(Jc)) < 1e-9 * J and np.allclose(g, np.array(gc), rtol=1e-7, atol=1e-12)
    assert abs(J - Jn) < 1e-9 * J and np.allclose(g, gn, rtol=1e-6, atol=1e-10)

    cases = {
        "step": (
            lambda: MODEL.step(X0, U[0], THETA, DT),
            lambda: cstep(X0, U[0], THETA),
            lambda: rk4_np(X0, U[0], THETA),
            (15, 2000),
        ),
        "rollout with derivatives (N=40)": (
            lambda: MODEL.rollout(X0, U, THETA, DT),
            lambda: croll(U, THETA),
            lambda: rollout_np(X0, U, THETA),
            (15, 50),
        ),
        "info_cost with gradient (N=40)": (
            lambda: fimrs.info_cost(MODEL, X0, U, THETA, DT, SIGMA, PRIOR, weights=W),
            lambda: cinfo(U, THETA),
            lambda: info_np(X0, U, THETA),
            (9, 20),
        ),
    }
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
        f"Python {sys.version.split()[0]}, {platform.system()} {platform.release()}"
    )
    print(
        f"{'kernel':34s} {'fimrs':>10s} {'casadi SX':>10s} {'numpy':>10s} "
        f"{'vs casadi':>10s} {'vs numpy':>10s}"
    )
    for name, (fr, fc, fn, (rep, num)) in cases.items():
        tr = median_us(fr, rep, num * 4)
        tc = median_us(fc, rep, num)
        tn = median_us(fn, max(3, rep // 3), max(1, num // 10))
        print(f"{name:34s} {tr:8.1f}us {tc:8.1f}us {tn:8.1f}us {tc / tr:9.1f}x {tn / tr:9.1f}x")


def full_inertia() -> None:
    """fimrs vs casadi SX on the model with full inertial parameters."""
    _, croll, cinfo = casadi_functions(FULL, PRIOR_FULL)
    r = FULL.rollout(X0, U, THETA_FULL, DT)
    _, A, _, _, phi = (np.array(m) for m in croll(U, THETA_FULL))
    assert np.allclose(r.A.reshape(-1, 13), A, atol=1e-10)
    assert np.allclose(r.phi.reshape(-1, 10), phi, atol=1e-10)
    J, g = fimrs.info_cost(FULL, X0, U, THETA_FULL, DT, SIGMA, PRIOR_FULL, weights=W)
    Jc, gc = cinfo(U, THETA_FULL)
    assert abs(J - float(Jc)) < 1e-9 * J and np.allclose(g, np.array(gc), rtol=1e-7, atol=1e-12)
    cases = {
        "rollout with derivatives (N=40)": (
            lambda: FULL.rollout(X0, U, THETA_FULL, DT),
            lambda: croll(U, THETA_FULL),
            (15, 50),
        ),
        "info_cost with gradient (N=40)": (
            lambda: fimrs.info_cost(FULL, X0, U, THETA_FULL, DT, SIGMA, PRIOR_FULL, weights=W),
            lambda: cinfo(U, THETA_FULL),
            (9, 20),
        ),
    }
    print('\nRigidBody6(inertia="full"), 10 parameters')
    print(f"{'kernel':34s} {'fimrs':>10s} {'casadi SX':>10s} {'vs casadi':>10s}")
    for name, (fr, fc, (rep, num)) in cases.items():
        tr = median_us(fr, rep, num * 4)
        tc = median_us(fc, rep, num)
        print(f"{name:34s} {tr:8.1f}us {tc:8.1f}us {tc / tr:9.1f}x")


if __name__ == "__main__":
    main()
    full_inertia()
