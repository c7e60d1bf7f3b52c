"""Rollout derivatives, Fisher information and information cost against casadi's
automatic differentiation of the same discretized expressions."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import fimrs
from conftest import case, inputs
from fimrs.casadi_models import casadi_dynamics, casadi_fim_increment, casadi_rk4_step

SUBSTEPS = [1, 2]


def rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


@pytest.fixture(params=["rb6-inertial", "rb6-body", "planar3"])
def model(request):
    return {
        "rb6-inertial": fimrs.RigidBody6(),
        "rb6-body": fimrs.RigidBody6("body"),
        "planar3": fimrs.Planar3(),
    }[request.param]


@pytest.mark.parametrize("substeps", SUBSTEPS)
def test_jacobians_match_casadi_ad(model, substeps):
    x0, theta = case(model)
    U = inputs(model, 4)
    dt = 0.8
    r = model.rollout(x0, U, theta, dt, substeps=substeps)
    step = casadi_rk4_step(model, dt, substeps)
    x, u, th = (ca.SX.sym(n, d) for n, d in [("x", model.nx), ("u", model.nu), ("t", model.ntheta)])
    y = step(x, u, th)
    jac = ca.Function("J", [x, u, th], [ca.jacobian(y, x), ca.jacobian(y, u), ca.jacobian(y, th)])
    for k in range(4):
        A, B, T = (np.array(m) for m in jac(r.x[k], U[k], theta))
        assert rel(r.A[k], A) < 1e-10
        assert rel(r.B[k], B) < 1e-10
        assert rel(r.theta_jac[k], T) < 1e-10


@pytest.mark.parametrize("substeps", SUBSTEPS)
def test_phi_equals_rk4_of_the_augmented_sensitivity_system(model, substeps):
    """The paper's sensitivity ODE  φ' = f_x φ + f_θ, integrated by RK4 with x."""
    nx, nt = model.nx, model.ntheta
    f = casadi_dynamics(model)
    x, u, th = (ca.SX.sym(n, d) for n, d in [("x", nx), ("u", model.nu), ("t", nt)])
    phi = ca.SX.sym("phi", nx, nt)
    xd = f(x, u, th)
    phid = ca.mtimes(ca.jacobian(xd, x), phi) + ca.jacobian(xd, th)
    aug = ca.Function("aug", [x, phi, u, th], [xd, phid])
    x0, theta = case(model)
    U = inputs(model, 6)
    dt = 1.0
    h = dt / substeps
    r = model.rollout(x0, U, theta, dt, substeps=substeps)
    xs, ps = ca.DM(x0), ca.DM.zeros(nx, nt)
    for k in range(6):
        for _ in range(substeps):
            k1 = aug(xs, ps, U[k], theta)
            k2 = aug(xs + h / 2 * k1[0], ps + h / 2 * k1[1], U[k], theta)
            k3 = aug(xs + h / 2 * k2[0], ps + h / 2 * k2[1], U[k], theta)
            k4 = aug(xs + h * k3[0], ps + h * k3[1], U[k], theta)
            xs = xs + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            ps = ps + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        np.testing.assert_allclose(r.phi[k + 1], np.array(ps), rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.x[k + 1], np.array(xs).ravel(), rtol=0, atol=1e-12)


def casadi_info(
    model,
    x0,
    theta,
    n,
    dt,
    substeps,
    Sigma,
    prior,
    weights,
    criterion,
    accumulate,
    scale=None,
    mask=None,
):
    """J(U) over the horizon in casadi: x_k, φ_k = ∂x_k/∂θ, F_i, crit(F_i)."""
    U = ca.SX.sym("U", n, model.nu)
    th = ca.SX.sym("theta", model.ntheta)
    step = casadi_rk4_step(model, dt, substeps)
    sigma_inv = np.linalg.inv(Sigma)
    xs = ca.DM(x0)
    F = ca.DM(prior)
    D = np.diag(scale) if scale is not None else np.eye(model.ntheta)
    sel = [i for i in range(model.ntheta) if mask is None or mask[i]]
    J = 0
    Fs = []
    for k in range(n):
        xs = step(xs, U[k, :].T, th)
        phi = ca.jacobian(xs, th)
        F = F + weights[k] * casadi_fim_increment(model, phi, sigma_inv)
        Fs.append(F)
        if accumulate == "sum" or k == n - 1:
            cov = ca.inv(ca.mtimes([D, F, D]))[sel, sel]
            J += ca.trace(cov) if criterion == "A" else ca.log(ca.det(cov))
    fun = ca.Function("J", [U, th], [J, ca.gradient(J, U), *Fs])
    return fun


@pytest.mark.parametrize(
    "criterion, accumulate, scaled_masked",
    [
        ("A", "sum", False),
        ("A", "terminal", False),
        ("D", "sum", False),
        ("A", "sum", True),
        ("D", "terminal", True),
    ],
)
def test_fim_and_info_cost_match_casadi(model, criterion, accumulate, scaled_masked):
    n, dt, substeps = 8, 1.0, 2
    x0, theta = case(model)
    U = inputs(model, n)
    m = len(model.measured)
    Sigma = np.diag(np.linspace(1e-3, 3e-3, m))
    prior = np.diag(np.linspace(0.5, 2.0, model.ntheta))
    weights = np.linspace(1.0, 3.0, n)
    scale = 1.0 / theta if scaled_masked else None
    mask = [i != 0 for i in range(model.ntheta)] if scaled_masked else None
    fun = casadi_info(
        model, x0, theta, n, dt, substeps, Sigma, prior, weights, criterion, accumulate, scale, mask
    )
    out = fun(U, theta)
    J_ref, g_ref = float(out[0]), np.array(out[1])
    F_ref = np.stack([np.array(o) for o in out[2:]])
    r = model.rollout(x0, U, theta, dt, substeps=substeps)
    F = fimrs.fisher_information(r, Sigma, prior, weights)
    assert rel(F, F_ref) < 1e-8
    J, g = fimrs.info_cost(
        model,
        x0,
        U,
        theta,
        dt,
        Sigma,
        prior,
        criterion,
        accumulate,
        substeps,
        weights=weights,
        scale=scale,
        mask=mask,
    )
    assert abs(J - J_ref) / abs(J_ref) < 1e-8
    assert rel(g, g_ref) < 1e-8


def test_info_gradient_matches_central_differences(model):
    n, dt = 10, 1.0
    x0, theta = case(model)
    U = inputs(model, n)
    Sigma = 1e-3 * np.eye(len(model.measured))
    prior = np.eye(model.ntheta)
    for criterion in ["A", "D", "E"]:
        J, g = fimrs.info_cost(model, x0, U, theta, dt, Sigma, prior, criterion)
        fd = np.zeros_like(U)
        for idx in np.ndindex(*U.shape):
            h = 1e-5
            Up, Um = U.copy(), U.copy()
            Up[idx] += h
            Um[idx] -= h
            fp = fimrs.info_cost(model, x0, Up, theta, dt, Sigma, prior, criterion, gradient=False)[
                0
            ]
            fm = fimrs.info_cost(model, x0, Um, theta, dt, Sigma, prior, criterion, gradient=False)[
                0
            ]
            fd[idx] = (fp - fm) / (2 * h)
        assert rel(g, fd) < 1e-5, criterion


def test_zero_input_from_rest_gives_zero_information_gradient():
    """The zero-input pitfall: at u = 0, ω = 0 the sensitivities and the gradient vanish."""
    model = fimrs.Planar3()
    J, g = fimrs.info_cost(
        model, np.zeros(6), np.zeros((5, 3)), [9.7, 10.0], 1.0, np.eye(3), np.eye(2)
    )
    assert J == pytest.approx(5 * 2.0)
    assert np.all(g == 0)
