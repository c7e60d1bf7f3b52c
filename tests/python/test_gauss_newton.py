"""Gauss-Newton residuals of the A-criterion: against info_cost, casadi's automatic
differentiation of the same discretized residuals, and central differences."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import fimrs
from conftest import THETA6, case, inputs, rb_state
from fimrs.casadi_models import casadi_fim_increment, casadi_rk4_step


def rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


@pytest.fixture(params=["rb6-inertial", "rb6-body", "planar3"])
def model(request):
    return {
        "rb6-inertial": fimrs.RigidBody6(),
        "rb6-body": fimrs.RigidBody6("body"),
        "planar3": fimrs.Planar3(),
    }[request.param]


def problem(model, n, scaled_masked):
    """Sigma (correlated), prior, per-stage weights, and optional scale and mask."""
    x0, theta = case(model)
    m = len(model.measured)
    Sigma = np.diag(np.linspace(1e-3, 3e-3, m))
    Sigma[0, 1] = Sigma[1, 0] = 4e-4
    prior = np.diag(np.linspace(0.5, 2.0, model.ntheta))
    weights = np.linspace(1.0, 3.0, n)
    scale = 1.0 / theta if scaled_masked else None
    mask = [i != 0 for i in range(model.ntheta)] if scaled_masked else None
    return x0, theta, Sigma, prior, weights, scale, mask


def casadi_residuals(
    model, x0, theta, n, dt, substeps, Sigma, prior, weights, accumulate, scale, mask
):
    """r(U) in casadi: x_k, φ_k = ∂x_k/∂θ, F_i, F^ = Π D F D Πᵀ, L⁻¹ by hand, vech of its
    trailing (selected) block. U is flattened row by row."""
    nu, p = model.nu, model.ntheta
    Uf = ca.SX.sym("U", n * nu)
    th = ca.SX.sym("theta", p)
    step = casadi_rk4_step(model, dt, substeps)
    sigma_inv = np.linalg.inv(Sigma)
    sel = [i for i in range(p) if mask is None or mask[i]]
    order = [i for i in range(p) if i not in sel] + sel
    d = np.ones(p) if scale is None else np.asarray(scale)
    s0 = p - len(sel)
    xs, F, res = ca.DM(x0), ca.DM(prior), []
    for k in range(n):
        xs = step(xs, Uf[k * nu : (k + 1) * nu], th)
        F = F + weights[k] * casadi_fim_increment(model, ca.jacobian(xs, th), sigma_inv)
        if accumulate == "sum" or k == n - 1:
            Fh = [[d[a] * F[a, b] * d[b] for b in order] for a in order]
            L = [[0] * p for _ in range(p)]
            for j in range(p):
                L[j][j] = ca.sqrt(Fh[j][j] - sum(L[j][c] ** 2 for c in range(j)))
                for i in range(j + 1, p):
                    L[i][j] = (Fh[i][j] - sum(L[i][c] * L[j][c] for c in range(j))) / L[j][j]
            X = [[0] * p for _ in range(p)]
            for b in range(p):
                X[b][b] = 1 / L[b][b]
                for a in range(b + 1, p):
                    X[a][b] = -sum(L[a][c] * X[c][b] for c in range(b, a)) / L[a][a]
            res += [X[a][b] for a in range(s0, p) for b in range(s0, a + 1)]
    r = ca.vertcat(*res)
    return ca.Function("r", [Uf, th], [r, ca.jacobian(r, Uf)])


def gauss_newton(model, x0, U, theta, dt, Sigma, prior, weights, accumulate, substeps, scale, mask):
    return fimrs.info_gauss_newton(
        model,
        x0,
        U,
        theta,
        dt,
        Sigma,
        prior,
        accumulate,
        substeps,
        weights=weights,
        scale=scale,
        mask=mask,
    )


@pytest.mark.parametrize("accumulate", ["sum", "terminal"])
@pytest.mark.parametrize("scaled_masked", [False, True])
@pytest.mark.parametrize("substeps", [1, 2])
def test_value_and_gradient_are_those_of_info_cost(model, accumulate, scaled_masked, substeps):
    n, dt = 12, 0.9
    x0, theta, Sigma, prior, weights, scale, mask = problem(model, n, scaled_masked)
    U = inputs(model, n)
    value, grad, r, J = gauss_newton(
        model, x0, U, theta, dt, Sigma, prior, weights, accumulate, substeps, scale, mask
    )
    ref, g_ref = fimrs.info_cost(
        model,
        x0,
        U,
        theta,
        dt,
        Sigma,
        prior,
        "A",
        accumulate,
        substeps,
        weights=weights,
        scale=scale,
        mask=mask,
    )
    assert abs(value - ref) <= 1e-12 * abs(ref)
    assert abs(r @ r - ref) <= 1e-12 * abs(ref)
    assert rel(grad, g_ref) < 1e-9
    assert rel(2 * J.T @ r, g_ref.ravel()) < 1e-9
    s = model.ntheta - (0 if mask is None else mask.count(False))
    stages = n if accumulate == "sum" else 1
    assert r.shape == (stages * s * (s + 1) // 2,)
    assert J.shape == (r.size, n * model.nu)
    assert grad.shape == (n, model.nu)


@pytest.mark.parametrize(
    "accumulate, scaled_masked", [("sum", False), ("terminal", False), ("sum", True)]
)
def test_jacobian_matches_casadi_ad(model, accumulate, scaled_masked):
    n, dt, substeps = 5, 1.0, 2
    x0, theta, Sigma, prior, weights, scale, mask = problem(model, n, scaled_masked)
    U = inputs(model, n)
    fun = casadi_residuals(
        model, x0, theta, n, dt, substeps, Sigma, prior, weights, accumulate, scale, mask
    )
    r_ref, J_ref = (np.array(o) for o in fun(U.ravel(), theta))
    _, _, r, J = gauss_newton(
        model, x0, U, theta, dt, Sigma, prior, weights, accumulate, substeps, scale, mask
    )
    assert rel(r, r_ref.ravel()) < 1e-12
    assert rel(J, J_ref) < 1e-9


def test_jacobian_matches_central_differences(model):
    n, dt = 8, 1.0
    x0, theta, Sigma, prior, weights, scale, mask = problem(model, n, True)
    U = inputs(model, n)
    args = (x0, theta, dt, Sigma, prior, weights, "sum", 1, scale, mask)

    def res(V):
        x0, theta, dt, Sigma, prior, weights, acc, sub, scale, mask = args
        return gauss_newton(model, x0, V, theta, dt, Sigma, prior, weights, acc, sub, scale, mask)

    _, _, r, J = res(U)
    fd = np.zeros_like(J)
    h = 1e-6
    for c in range(U.size):
        Up, Um = U.copy().ravel(), U.copy().ravel()
        Up[c] += h
        Um[c] -= h
        fd[:, c] = (res(Up.reshape(U.shape))[2] - res(Um.reshape(U.shape))[2]) / (2 * h)
    assert rel(J, fd) < 1e-6


def test_gauss_newton_hessian_is_psd_and_causal(model):
    n = 10
    x0, theta, Sigma, prior, weights, scale, mask = problem(model, n, False)
    U = inputs(model, n)
    _, _, r, J = gauss_newton(model, x0, U, theta, 1.0, Sigma, prior, weights, "sum", 1, None, None)
    ev = np.linalg.eigvalsh(2 * J.T @ J)
    assert ev.min() >= -1e-12 * ev.max()
    # F_i depends on u_0..u_{i-1} only
    nres = model.ntheta * (model.ntheta + 1) // 2
    for i in range(1, n + 1):
        assert np.all(J[(i - 1) * nres : i * nres, i * model.nu :] == 0)
        assert np.any(J[(i - 1) * nres : i * nres, (i - 1) * model.nu : i * model.nu] != 0)


M = fimrs.RigidBody6()
X0 = rb_state()
U5 = np.full((5, 6), 0.1)
S = 1e-2 * np.eye(6)
P = np.eye(4)


@pytest.mark.parametrize(
    "call, pattern",
    [
        (
            lambda: fimrs.info_gauss_newton(object(), X0, U5, THETA6, 1.0, S, P),
            r"model: expected a fimrs model \(fimrs.RigidBody6, fimrs.Planar3, fimrs.CasadiModel .*\), got object",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0[:12], U5, THETA6, 1.0, S, P),
            r"x0: expected shape \(13,\), got \[12\]",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5[:, :5], THETA6, 1.0, S, P),
            r"U: expected shape \(N, 6\), got \[5, 5\]",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, np.where(U5 > 0, np.nan, 0), THETA6, 1.0, S, P),
            r"U must be finite, got NaN at index 0",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6[:3], 1.0, S, P),
            r"theta: expected shape \(4,\), got \[3\]",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, [9.7, 7, -7, 10], 1.0, S, P),
            r"theta\[2\] \(Iyy\): expected a strictly positive value, got -7",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6, 0.0, S, P),
            r"dt: expected a finite positive time step, got 0",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6, 1.0, S[:3, :3], P),
            r"Sigma: expected shape \(6, 6\), got \[3, 3\]",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6, 1.0, -S, P),
            r"Sigma: expected a symmetric positive definite matrix, got smallest eigenvalue",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6, 1.0, S, -P),
            r"prior_information: expected a symmetric positive semi-definite matrix, got smallest",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6, 1.0, S, P, "max"),
            r"accumulate: expected 'sum' or 'terminal', got \"max\"",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6, 1.0, S, P, weights=np.ones(4)),
            r"weights: expected shape \(5,\), got \[4\]",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6, 1.0, S, P, scale=[1, 1, 0, 1]),
            r"scale\[2\]: expected a positive value, got 0",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6, 1.0, S, P, mask=[True] * 3),
            r"mask: expected length 4, got 3",
        ),
        (
            lambda: fimrs.info_gauss_newton(M, X0, U5, THETA6, 1.0, S, P, substeps=0),
            r"substeps: expected an integer >= 1, got 0",
        ),
    ],
)
def test_bad_input_message(call, pattern):
    with pytest.raises(fimrs.FimrsError, match=pattern):
        call()


def test_singular_information_is_a_numerical_error():
    x0 = np.zeros(13)
    x0[6] = 1.0
    with pytest.raises(fimrs.NumericalError, match="not positive definite"):
        fimrs.info_gauss_newton(M, x0, np.zeros((5, 6)), THETA6, 1.0, S, None)
