"""Models from casadi at the documented size limits, and twins of the built-in models in the
closed loop.

A chain of ten carts (nx = 20, nu = 12, ntheta = 16) runs every kernel: the rollout's
derivatives against casadi's AD of the same RK4 step, the information gradient against
central differences, the Gauss-Newton residuals against the information cost, and the UKF.
The built-in models' casadi twins, run through a scenario of kind "python", close the loop
to the built-in models' numbers.
"""

from __future__ import annotations

import textwrap

import casadi as ca
import numpy as np
import pytest

import fimrs
from fimrs.casadi_models import casadi_rk4_step
from fimrs.scenario import load_scenario

N_CARTS = 10


def chain() -> fimrs.CasadiModel:
    """Ten carts on a line, springs between neighbours, twelve actuators, 16 parameters:
    masses m_0..m_9 (positive), a spring stiffness k, a damping d (positive), and four
    signed actuator gains g_0..g_3 mixing the two extra inputs into carts 0..3."""
    p = ca.SX.sym("p", N_CARTS)
    v = ca.SX.sym("v", N_CARTS)
    u = ca.SX.sym("u", 12)
    th = ca.SX.sym("th", 16)
    m, k, d, g = th[:N_CARTS], th[10], th[11], th[12:16]
    acc = []
    for i in range(N_CARTS):
        f = u[i] - d * v[i] * ca.sqrt(1 + v[i] ** 2)
        if i > 0:
            f -= k * ca.sin(p[i] - p[i - 1])
        if i < N_CARTS - 1:
            f += k * ca.sin(p[i + 1] - p[i])
        if i < 4:
            f += g[i] * ca.tanh(u[10 + i % 2])
        acc.append(f / m[i])
    return fimrs.CasadiModel(
        ca.vertcat(p, v),
        u,
        th,
        ca.vertcat(v, *acc),
        measured=list(range(N_CARTS, 2 * N_CARTS)),
        positions=[0],
        positive=list(range(12)),
        name="CartChain",
    )


THETA = np.r_[np.linspace(1.0, 2.0, N_CARTS), 3.0, 0.4, 0.5, -0.3, 0.2, -0.1]
X0 = np.r_[0.1 * np.sin(np.arange(N_CARTS)), 0.05 * np.cos(np.arange(N_CARTS))]


@pytest.fixture(scope="module")
def model():
    return chain()


def test_the_largest_documented_model_fits(model):
    assert (model.nx, model.nu, model.ntheta) == (20, 12, 16)
    assert model.positive == list(range(12)) and model.cyclic == []


def test_its_rollout_is_casadis_ad_of_the_same_rk4_step(model):
    U = 0.3 * np.sin(0.7 * np.arange(4 * 12)).reshape(4, 12)
    dt = 0.2
    r = model.rollout(X0, U, THETA, dt, substeps=2)
    step = casadi_rk4_step(model, dt, substeps=2)
    x, u, t = ca.SX.sym("x", 20), ca.SX.sym("u", 12), ca.SX.sym("t", 16)
    y = step(x, u, t)
    jac = ca.Function("j", [x, u, t], [y, ca.jacobian(y, x), ca.jacobian(y, u), ca.jacobian(y, t)])
    xk, phi = X0, np.zeros((20, 16))
    for k in range(4):
        y, A, B, T = (np.array(a) for a in jac(xk, U[k], THETA))
        phi = A @ phi + T
        for got, want in ((r.x[k + 1], y.ravel()), (r.A[k], A), (r.B[k], B), (r.theta_jac[k], T)):
            assert np.max(np.abs(got - want)) < 1e-10 * max(1.0, np.max(np.abs(want)))
        assert np.max(np.abs(r.phi[k + 1] - phi)) < 1e-10 * max(1.0, np.max(np.abs(phi)))
        xk = y.ravel()


def test_its_information_gradient_and_curvature(model):
    U = 0.3 * np.sin(0.7 * np.arange(5 * 12)).reshape(5, 12)
    Sigma, prior, dt = 1e-2 * np.eye(10), np.eye(16), 0.3
    J, g = fimrs.info_cost(model, X0, U, THETA, dt, Sigma, prior)
    h = 1e-6
    for c in [(0, 0), (2, 5), (4, 11), (1, 10)]:
        Up, Um = U.copy(), U.copy()
        Up[c] += h
        Um[c] -= h
        fd = (
            fimrs.info_cost(model, X0, Up, THETA, dt, Sigma, prior, gradient=False)[0]
            - fimrs.info_cost(model, X0, Um, THETA, dt, Sigma, prior, gradient=False)[0]
        ) / (2 * h)
        assert abs(g[c] - fd) < 1e-5 * max(1.0, np.max(np.abs(g))), c
    value, grad, _, _ = fimrs.info_gauss_newton(model, X0, U, THETA, dt, Sigma, prior)
    assert abs(value - J) < 1e-12 * J
    assert np.max(np.abs(grad - g)) < 1e-9 * np.max(np.abs(g))


def test_its_filter_learns_from_excited_motion(model):
    R = 1e-6 * np.eye(10)
    guess = THETA * np.r_[np.full(12, 1.2), np.ones(4)] + np.r_[np.zeros(12), np.full(4, 0.05)]
    P = np.diag(np.r_[(0.3 * THETA[:12]) ** 2, np.full(4, 0.2**2)])
    ukf = fimrs.UKF(model, guess, P, R=R)
    rng = np.random.default_rng(3)
    x = X0.copy()
    for k in range(200):
        u = 0.5 * np.sin(0.3 * k + np.arange(12))
        ukf.predict(u, 0.1, x[:10])
        x = model.step(x, u, THETA, 0.1, substeps=2)
        ukf.update(x[10:] + 1e-3 * rng.standard_normal(10))
    err = np.abs(ukf.theta - THETA) / ukf.theta_std
    assert np.all(err < 4), err
    # learned: the standard deviations fell well below the prior's
    assert np.all(ukf.theta_std < 0.5 * np.sqrt(np.diag(P)))


TWINS = """
import casadi as ca
import fimrs
from fimrs.casadi_models import casadi_dynamics


def make_model(kind="Planar3", force_frame="inertial"):
    m = fimrs.Planar3() if kind == "Planar3" else fimrs.RigidBody6(force_frame=force_frame)
    f = casadi_dynamics(m)
    x, u, th = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate(("x", "u", "theta")))
    return fimrs.CasadiModel(
        x, u, th, f(x, u, th),
        measured=m.measured, quaternion=m.quaternion, angles=m.angles,
        positions=m.positions, constraints=m.constraints, name=m.name + " twin",
        state_names=m.state_names, input_names=m.input_names, param_names=m.param_names,
    )
"""


@pytest.mark.parametrize(
    ("name", "options"),
    [("paper-3dof", {"kind": "Planar3"}), ("paper-6dof", {"kind": "RigidBody6"})],
)
def test_a_twin_closes_the_loop_as_the_built_in(tmp_path, name, options):
    (tmp_path / "twins.py").write_text(textwrap.dedent(TWINS), encoding="utf-8")
    builtin = load_scenario(name).updated({"t_final": 6.0})
    d = builtin.to_dict()
    d["model"] = {
        "kind": "python",
        "path": str(tmp_path / "twins.py"),
        "factory": "make_model",
        "options": options,
    }
    twin = type(builtin).from_dict(d)
    assert twin.build_model().name.endswith("twin")
    a, b = fimrs.simulate(builtin, seed=4), fimrs.simulate(twin, seed=4)
    assert a.x.shape == b.x.shape
    for key in ("x", "u", "theta_hat", "theta_std", "nis", "u_plan", "cost"):
        got, want = getattr(b, key), getattr(a, key)
        scale = max(1e-12, float(np.max(np.abs(want))))
        assert np.max(np.abs(got - want)) < 1e-7 * scale, key
    assert a.status == b.status
