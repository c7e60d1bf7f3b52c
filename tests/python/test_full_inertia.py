"""RigidBody6 with full inertial parameters: derivatives against casadi AD, the principal
limit, conservation laws, an independent derivation from a cloud of point masses, errors,
pickling, scenarios and the UKF."""

from __future__ import annotations

import pickle

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import fimrs
from conftest import rb_state
from fimrs.casadi_models import casadi_dynamics, casadi_rk4_step
from fimrs.models import nonphysical
from fimrs.scenario import ScenarioError

#: m, c (m), I_C (kg m²): an asymmetric body with its centre of mass off the origin.
M, C = 9.7, np.array([0.12, -0.07, 0.05])
I_C = np.array([[7.0, 0.4, -0.3], [0.4, 7.5, 0.25], [-0.3, 0.25, 10.0]])


def full_theta(m=M, c=C, i_c=I_C) -> np.ndarray:
    """``[m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``."""
    return np.array([m, *c, i_c[0, 0], i_c[1, 1], i_c[2, 2], i_c[0, 1], i_c[0, 2], i_c[1, 2]])


THETA = full_theta()


def rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


@pytest.fixture(params=["inertial", "body"])
def full(request) -> fimrs.RigidBody6:
    return fimrs.RigidBody6(force_frame=request.param, inertia="full")


def inputs(n: int, seed: int = 1, scale: float = 0.3) -> np.ndarray:
    return scale * np.random.default_rng(seed).normal(size=(n, 6))


# --- the description ------------------------------------------------------------------------


def test_description(full):
    assert (full.nx, full.nu, full.ntheta) == (13, 6, 10)
    assert full.name == "RigidBody6" and full.inertia == "full"
    assert full.param_names == ["m", "cx", "cy", "cz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz"]
    assert full.positive == [0, 4, 5, 6]
    assert full.constraints == []
    assert fimrs.RigidBody6().inertia == "principal"
    assert repr(full) == f"RigidBody6(force_frame={full.force_frame!r}, inertia='full')".replace(
        "'", '"'
    )


# --- derivatives ------------------------------------------------------------------------------


def test_f_matches_the_casadi_twin(full):
    f = casadi_dynamics(full)
    for seed in range(3):
        x, u = rb_state(seed), inputs(1, seed)[0]
        np.testing.assert_allclose(
            full.f(x, u, THETA), np.array(f(x, u, THETA)).ravel(), rtol=0, atol=1e-14
        )


@pytest.mark.parametrize("substeps", [1, 2])
def test_rollout_matches_casadi_ad(full, substeps):
    dt, n = 0.8, 4
    x0, U = rb_state(), inputs(n)
    r = full.rollout(x0, U, THETA, dt, substeps=substeps)
    step = casadi_rk4_step(full, dt, substeps)
    x, u, th = ca.SX.sym("x", 13), ca.SX.sym("u", 6), ca.SX.sym("t", 10)
    y = step(x, u, th)
    jac = ca.Function(
        "J", [x, u, th], [y, ca.jacobian(y, x), ca.jacobian(y, u), ca.jacobian(y, th)]
    )
    phi = np.zeros((13, 10))
    for k in range(n):
        xn, A, B, T = (np.array(m) for m in jac(r.x[k], U[k], THETA))
        assert rel(r.x[k + 1], xn.ravel()) < 1e-13
        assert rel(r.A[k], A) < 1e-10
        assert rel(r.B[k], B) < 1e-10
        assert rel(r.theta_jac[k], T) < 1e-10
        phi = A @ phi + T
        assert rel(r.phi[k + 1], phi) < 1e-10


@pytest.mark.parametrize("criterion", ["A", "D", "E"])
def test_info_gradient_matches_central_differences(criterion):
    model = fimrs.RigidBody6(inertia="full")
    x0, U, dt = rb_state(2), inputs(5, seed=3), 1.0
    Sigma = np.diag([1e-2] * 3 + [1e-3] * 3)
    prior = np.eye(10) * 0.5
    J, g = fimrs.info_cost(model, x0, U, THETA, dt, Sigma, prior, criterion, substeps=2)
    fd, h = np.zeros_like(U), 1e-5
    for idx in np.ndindex(U.shape):
        Up, Um = U.copy(), U.copy()
        Up[idx] += h
        Um[idx] -= h

        def cost(V):
            return fimrs.info_cost(
                model, x0, V, THETA, dt, Sigma, prior, criterion, substeps=2, gradient=False
            )[0]

        fd[idx] = (cost(Up) - cost(Um)) / (2 * h)
    assert np.isfinite(J)
    assert rel(g, fd) < 1e-6, criterion


# --- the principal limit --------------------------------------------------------------------


@pytest.mark.parametrize("frame", ["inertial", "body"])
def test_without_offset_and_products_it_is_the_principal_model(frame):
    full = fimrs.RigidBody6(frame, "full")
    principal = fimrs.RigidBody6(frame)
    th4 = np.array([9.7, 5.0, 7.0, 10.0])
    th10 = np.array([9.7, 0, 0, 0, 5.0, 7.0, 10.0, 0, 0, 0])
    x0, U = rb_state(1), inputs(6)
    np.testing.assert_allclose(
        full.f(x0, U[0], th10), principal.f(x0, U[0], th4), rtol=1e-14, atol=1e-14
    )
    a, b = full.rollout(x0, U, th10, 0.7, 2), principal.rollout(x0, U, th4, 0.7, 2)
    for name in ("x", "A", "B"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-14, atol=1e-14)
    cols = [0, 4, 5, 6]
    np.testing.assert_allclose(a.theta_jac[..., cols], b.theta_jac, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(a.phi[..., cols], b.phi, rtol=1e-14, atol=1e-14)


# --- conservation laws ----------------------------------------------------------------------


def momenta_energy(x: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Linear momentum, angular momentum about the world origin, kinetic energy."""
    m, c = theta[0], theta[1:4]
    i_c = np.array(
        [
            [theta[4], theta[7], theta[8]],
            [theta[7], theta[5], theta[9]],
            [theta[8], theta[9], theta[6]],
        ]
    )
    R = Rotation.from_quat(x[3:7]).as_matrix()
    w = x[10:13]
    r_c = x[:3] + R @ c
    v_c = x[7:10] + R @ np.cross(w, c)
    L = R @ i_c @ w + m * np.cross(r_c, v_c)
    return m * v_c, L, 0.5 * m * v_c @ v_c + 0.5 * w @ i_c @ w


@pytest.mark.parametrize("frame", ["inertial", "body"])
def test_torque_free_motion_conserves_momenta_and_energy(frame):
    """No input: m v_C, R I_C ω + m r_C × v_C and the kinetic energy are constant.

    RK4 is not symplectic: each step errs by O((|ω| dt)^5) relative (|ω| ≈ 0.6 rad/s,
    dt = 0.02 s, 5000 steps over T = 100 s), and ``step`` re-normalises the quaternion
    after each step. Observed drift: 1.8e-10 (linear momentum), 1.2e-10 (angular
    momentum), 8e-13 (energy). The bound 1e-8 leaves a factor 50 for other platforms and
    is far below the effect of a wrong term (a sign error in c × ω̇, ω × (ω × c) or
    c × F_b changes the momenta by O(1) within a second).
    """
    model = fimrs.RigidBody6(frame, "full")
    x = np.zeros(13)
    x[:3] = [0.3, -0.4, 0.2]
    x[3:7] = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_quat()
    x[7:10] = [0.02, -0.01, 0.03]
    x[10:13] = [0.4, 0.25, -0.35]
    p0, L0, E0 = momenta_energy(x, THETA)
    dt = 0.02
    for _ in range(round(100.0 / dt)):
        x = model.step(x, np.zeros(6), THETA, dt)
    p, L, E = momenta_energy(x, THETA)
    assert np.linalg.norm(p - p0) / np.linalg.norm(p0) < 1e-8
    assert np.linalg.norm(L - L0) / np.linalg.norm(L0) < 1e-8
    assert abs(E - E0) / E0 < 1e-8
    # the centre of mass moves uniformly, the origin does not
    assert np.linalg.norm(x[7:10] - p0 / M) > 1e-3


# --- an independent derivation: a rigid cloud of point masses -------------------------------


def point_masses(m: float, c: np.ndarray, i_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Six masses of ``m / 6`` at ``c ± d_k e_k`` along the principal axes ``e_k`` of the
    second moment ``Σ_C = ½ tr(I_C) 1 − I_C = Σ m_i (ρ_i − c)(ρ_i − c)ᵀ``."""
    sigma = 0.5 * np.trace(i_c) * np.eye(3) - i_c
    s, V = np.linalg.eigh(sigma)
    d = np.sqrt(3.0 * s / m)
    rho = np.array([c + sgn * d[k] * V[:, k] for k in range(3) for sgn in (1.0, -1.0)])
    return np.full(6, m / 6), rho


def test_the_point_mass_cloud_has_the_given_inertial_parameters():
    mi, rho = point_masses(M, C, I_C)
    assert np.isclose(mi.sum(), M)
    np.testing.assert_allclose(mi @ rho / M, C, atol=1e-15)
    i_o = sum(m * (r @ r * np.eye(3) - np.outer(r, r)) for m, r in zip(mi, rho, strict=True))
    i_from_c = i_o - M * (C @ C * np.eye(3) - np.outer(C, C))  # parallel axes
    np.testing.assert_allclose(i_from_c, I_C, atol=1e-13)


def particle_accelerations(x, u, frame, mi, rho):
    """``(v̇, ω̇)`` from Newton's law for each particle of a rigid cloud.

    Particle ``i`` sits at ``p_i = r + R ρ_i`` with acceleration
    ``p̈_i = v̇ + R (ω̇ × ρ_i + ω × (ω × ρ_i))``. With central internal forces, the
    external force is the rate of the total momentum, ``Σ m_i p̈_i = F``, and the
    external torque about the moving origin is ``Σ m_i (R ρ_i) × p̈_i = R τ``. Both are
    linear in ``(v̇, ω̇)``: six equations, solved numerically. No centre of mass or
    inertia tensor appears.
    """
    R = Rotation.from_quat(x[3:7] / np.linalg.norm(x[3:7])).as_matrix()
    w = x[10:13]
    F = u[:3] if frame == "inertial" else R @ u[:3]
    tau_world = R @ u[3:6]

    def residual(z):
        vd, wd = z[:3], z[3:]
        force, torque = np.zeros(3), np.zeros(3)
        for m, r in zip(mi, rho, strict=True):
            acc = vd + R @ (np.cross(wd, r) + np.cross(w, np.cross(w, r)))
            force += m * acc
            torque += m * np.cross(R @ r, acc)
        return np.concatenate([force - F, torque - tau_world])

    r0 = residual(np.zeros(6))
    A = np.stack([residual(e) - r0 for e in np.eye(6)], axis=1)
    return np.linalg.solve(A, -r0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_f_matches_the_dynamics_of_a_point_mass_cloud(full, seed):
    mi, rho = point_masses(M, C, I_C)
    x = rb_state(seed)
    x[10:13] *= 5.0  # rates of ~1 rad/s: the centripetal terms matter
    u = inputs(1, seed, scale=1.0)[0]
    z = particle_accelerations(x, u, full.force_frame, mi, rho)
    xd = full.f(x, u, THETA)
    np.testing.assert_allclose(xd[7:13], z, rtol=0, atol=1e-10)


# --- errors, physical checks, pickling ------------------------------------------------------


def test_bad_inertia_string_is_a_clear_error():
    with pytest.raises(fimrs.FimrsError, match=r"inertia: expected 'principal' or 'full', got"):
        fimrs.RigidBody6(inertia="diagonal")
    with pytest.raises(fimrs.FimrsError, match="force_frame"):
        fimrs.RigidBody6(force_frame="world", inertia="full")


def test_nonphysical_theta_is_a_clear_error():
    model = fimrs.RigidBody6(inertia="full")
    model.check_physical(THETA)
    assert model.physical_violation(THETA) is None
    assert nonphysical(model, THETA) is None
    # a thin plate sits on the boundary of the triangle inequality and is physical
    assert nonphysical(model, [1.0, 0.2, 0, 0, 5.0, 5.0, 10.0, 0, 0, 0]) is None
    not_pd = THETA.copy()
    not_pd[7] = 9.0  # |Ixy| > sqrt(Ixx Iyy)
    with pytest.raises(fimrs.FimrsError, match=r"theta: expected a physical rigid body.*not pos"):
        model.check_physical(not_pd)
    assert "not positive definite" in nonphysical(model, not_pd)
    triangle = full_theta(i_c=np.diag([1.0, 1.0, 3.0]))
    why = nonphysical(model, triangle)
    assert "triangle inequality violated" in why and "eigenvalues of I_C" in why
    with pytest.raises(fimrs.FimrsError, match="triangle"):
        fimrs.UKF(model, triangle, np.eye(10), R=np.eye(6))
    assert nonphysical(model, [-1.0, *THETA[1:]]) == "positive numbers"
    # the centre of mass and the products may be negative
    assert nonphysical(model, full_theta(c=-C)) is None


def test_pickle_eq_hash():
    models = [fimrs.RigidBody6(f, i) for f in ("inertial", "body") for i in ("principal", "full")]
    for m in models:
        m2 = pickle.loads(pickle.dumps(m))
        assert m2 == m and repr(m2) == repr(m) and hash(m2) == hash(m)
        assert m2.inertia == m.inertia and m2.force_frame == m.force_frame
    assert len({hash(m) for m in models}) == 4
    assert models[0] != models[1] and models[0] == fimrs.RigidBody6()


# --- scenarios --------------------------------------------------------------------------------


def test_scenario_with_full_inertia():
    base = fimrs.load_scenario("paper-6dof")
    th0 = [12.0, 0.0, 0.0, 0.0, 5.0, 5.0, 7.0, 0.0, 0.0, 0.0]
    sc = base.updated(
        {
            "model": {"inertia": "full"},
            "truth": {"theta": list(THETA)},
            "estimator": {"theta0": th0, "theta_std0": [3.0, *[0.1] * 3, *[3.0] * 3, *[0.5] * 3]},
        }
    )
    assert sc.model.inertia == "full" and sc.model.ntheta == 10
    model = sc.build_model()
    assert model.inertia == "full" and model.ntheta == 10
    assert sc.to_dict()["model"]["inertia"] == "full"
    assert fimrs.Scenario.from_dict(sc.to_dict()) == sc
    with pytest.raises(ScenarioError, match=r"\[model\]\.inertia: expected one of"):
        base.updated({"model": {"inertia": "diagonal"}})
    bad = list(THETA)
    bad[7] = 9.0
    with pytest.raises(ScenarioError, match=r"\[truth\]\.theta: expected a physical rigid"):
        sc.updated({"truth": {"theta": bad}})
    with pytest.raises(ScenarioError, match=r"\[truth\]\.theta: expected 10 numbers"):
        sc.updated({"truth": {"theta": [9.7, 7.0, 7.0, 10.0]}})
    with pytest.raises(ScenarioError, match=r"\[model\]\.inertia: Planar3 has no inertia"):
        fimrs.load_scenario("paper-3dof").updated({"model": {"inertia": "full"}})


# --- the UKF on the full model --------------------------------------------------------------


def test_ukf_learns_mass_and_centre_of_mass():
    """Plumbing: on an excited trajectory the filter moves m and c to the truth."""
    model = fimrs.RigidBody6("body", "full")
    rng = np.random.default_rng(7)
    dt, steps, sigma = 0.1, 600, 1e-3
    U = np.repeat(rng.uniform(-1.0, 1.0, size=(steps // 10, 6)), 10, axis=0)
    x = np.zeros(13)
    x[6] = 1.0
    poses, Y = [], []
    for u in U:
        poses.append(x[:7].copy())
        x = model.step(x, u, THETA, dt)
        Y.append(x[7:] + sigma * rng.standard_normal(6))
    theta0 = full_theta(m=12.0, c=np.zeros(3), i_c=np.diag([6.0, 6.0, 9.0]))
    std0 = np.array([3.0, 0.2, 0.2, 0.2, 2.0, 2.0, 2.0, 0.5, 0.5, 0.5])
    ukf = fimrs.UKF(model, theta0, np.diag(std0**2), R=np.eye(6) * sigma**2)
    hist = ukf.batch_filter(U, np.array(poses), np.array(Y), dt)
    est, std = hist.theta[-1], hist.theta_std[-1]
    # observed: m within 0.03 %, c within 3e-4 m, I_C within 0.005 kg m² (σ of that order)
    assert abs(est[0] - M) < 0.01 * M, est
    np.testing.assert_allclose(est[1:4], C, atol=5e-3)
    np.testing.assert_allclose(est[4:], THETA[4:], atol=0.1)
    assert np.all(std[:4] < 0.05 * std0[:4])
    model.check_physical(est)
