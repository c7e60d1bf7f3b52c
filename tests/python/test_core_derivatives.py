"""Rollout derivatives against central finite differences of ``step``."""

from __future__ import annotations

import numpy as np
import pytest

import fimrs
from conftest import case, inputs


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def fd_jacobian(fun, z: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(z.size):
        dz = np.zeros_like(z)
        dz[i] = h * max(1.0, abs(z[i]))
        cols.append((fun(z + dz) - fun(z - dz)) / (2 * dz[i]))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("kind", ["rb6", "planar3"])
def test_jacobians_match_central_differences(kind, substeps, rb6, planar3):
    model = rb6 if kind == "rb6" else planar3
    x0, theta = case(model)
    U = inputs(model, 3)
    dt = 0.7
    r = model.rollout(x0, U, theta, dt, substeps=substeps)
    for k in range(3):
        xk, uk = r.x[k], U[k]

        def step(x=xk, u=uk, th=theta):
            return model.step(x, u, th, dt, substeps=substeps, renormalize=False)

        A = fd_jacobian(lambda z: step(x=z), xk)
        B = fd_jacobian(lambda z: step(u=z), uk)
        T = fd_jacobian(lambda z: step(th=z), theta)
        assert rel_err(r.A[k], A) < 1e-6
        assert rel_err(r.B[k], B) < 1e-6
        assert rel_err(r.theta_jac[k], T) < 1e-6


def test_rollout_states_are_the_step_map(rb6):
    x0, theta = case(rb6)
    U = inputs(rb6, 5)
    r = rb6.rollout(x0, U, theta, 1.0, substeps=2)
    x = x0
    for k in range(5):
        x = rb6.step(x, U[k], theta, 1.0, substeps=2, renormalize=False)
        np.testing.assert_allclose(r.x[k + 1], x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(
        rb6.propagate(x0, U, theta, 1.0, substeps=2), r.x, rtol=0, atol=1e-14
    )


def test_phi_is_the_discrete_sensitivity_recursion(rb6):
    x0, theta = case(rb6)
    U = inputs(rb6, 8)
    r = rb6.rollout(x0, U, theta, 1.0)
    assert np.all(r.phi[0] == 0)
    for k in range(8):
        np.testing.assert_allclose(r.phi[k + 1], r.A[k] @ r.phi[k] + r.theta_jac[k], atol=1e-13)
    # and phi is the total derivative of x_k in theta (finite differences over the horizon)
    fd = fd_jacobian(lambda th: rb6.propagate(x0, U, th, 1.0), theta)
    assert rel_err(r.phi, fd) < 1e-6


def test_shapes_and_names(rb6, planar3):
    for model, dims in [(rb6, (13, 6, 4)), (planar3, (6, 3, 2))]:
        assert (model.nx, model.nu, model.ntheta) == dims
        assert len(model.state_names) == model.nx
        assert len(model.input_names) == model.nu
        assert len(model.param_names) == model.ntheta
        x0, theta = case(model)
        r = model.rollout(x0, inputs(model, 4), theta, 1.0)
        assert r.x.shape == (5, dims[0])
        assert r.A.shape == (4, dims[0], dims[0])
        assert r.B.shape == (4, dims[0], dims[1])
        assert r.theta_jac.shape == (4, dims[0], dims[2])
        assert r.phi.shape == (5, dims[0], dims[2])
        assert r.N == len(r) == 4
    assert fimrs.RigidBody6().param_names == ["m", "Ixx", "Iyy", "Izz"]
    assert fimrs.Planar3().measured == [3, 4, 5]
    assert fimrs.RigidBody6().measured == [7, 8, 9, 10, 11, 12]
