"""Physical invariants of the propagation."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import fimrs
from conftest import THETA6


def momentum_energy(x: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, float]:
    inertia = theta[1:]
    w = x[10:13]
    L_inertial = Rotation.from_quat(x[3:7]).apply(inertia * w)
    return L_inertial, 0.5 * float(w @ (inertia * w))


@pytest.mark.parametrize("dt", [0.1, 0.05])
def test_torque_free_tumbling_conserves_momentum_energy_and_unit_quaternion(dt):
    model = fimrs.RigidBody6()
    theta = np.array([9.7, 5.0, 7.0, 10.0])  # asymmetric: genuine tumbling
    x = np.zeros(13)
    x[3:7] = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_quat()
    x[10:13] = [0.4, 0.05, -0.3]
    L0, E0 = momentum_energy(x, theta)
    T = 20.0
    for _ in range(round(T / dt)):
        x = model.step(x, np.zeros(6), theta, dt)
        assert abs(np.linalg.norm(x[3:7]) - 1.0) < 1e-14
    L, E = momentum_energy(x, theta)
    # RK4: global error O(dt^4); with |ω| ~ 0.5 rad/s these bounds are ~10x the observed drift
    bound = 50 * dt**4
    assert np.linalg.norm(L - L0) / np.linalg.norm(L0) < bound
    assert abs(E - E0) / E0 < bound


def test_rk4_error_is_fourth_order():
    model = fimrs.RigidBody6()
    theta = np.array([9.7, 5.0, 7.0, 10.0])
    x0 = np.zeros(13)
    x0[6] = 1.0
    x0[10:13] = [0.4, 0.05, -0.3]

    def drift(dt):
        x = x0.copy()
        for _ in range(round(10.0 / dt)):
            x = model.step(x, np.zeros(6), theta, dt)
        return abs(momentum_energy(x, theta)[1] - momentum_energy(x0, theta)[1])

    ratio = drift(0.2) / drift(0.1)
    assert 8 < ratio < 40  # 2^4 = 16 for a fourth-order method


def test_constant_force_gives_exact_uniform_acceleration():
    model = fimrs.RigidBody6()
    x0 = np.zeros(13)
    x0[:3] = [1.0, -2.0, 0.5]
    x0[6] = 1.0
    x0[7:10] = [0.1, 0.0, -0.2]
    F = np.array([0.3, -0.1, 0.2])
    u = np.concatenate([F, np.zeros(3)])
    m = THETA6[0]
    X = model.propagate(x0, np.tile(u, (10, 1)), THETA6, 1.5)
    t = 1.5 * np.arange(11)[:, None]
    np.testing.assert_allclose(X[:, :3], x0[:3] + x0[7:10] * t + 0.5 * F / m * t**2, atol=1e-12)
    np.testing.assert_allclose(X[:, 7:10], x0[7:10] + F / m * t, atol=1e-13)
    np.testing.assert_allclose(X[:, 3:7], np.tile(x0[3:7], (11, 1)), atol=0)


def test_body_frame_force_is_rotated():
    body = fimrs.RigidBody6(force_frame="body")
    rot = Rotation.from_rotvec([0.0, 0.0, np.pi / 2])
    x = np.zeros(13)
    x[3:7] = rot.as_quat()
    u = np.array([1.0, 0.0, 0.0, 0, 0, 0])
    np.testing.assert_allclose(
        body.f(x, u, THETA6)[7:10], rot.apply([1.0, 0, 0]) / THETA6[0], atol=1e-15
    )
    assert body.force_frame == "body" and fimrs.RigidBody6().force_frame == "inertial"


def test_planar_motion_of_rigid_body6_matches_planar3():
    rb, pl = fimrs.RigidBody6(), fimrs.Planar3()
    theta6 = np.array([9.7, 7.0, 7.0, 10.0])
    theta3 = theta6[[0, 3]]
    rng = np.random.default_rng(3)
    U3 = 0.3 * rng.normal(size=(25, 3))
    U6 = np.zeros((25, 6))
    U6[:, [0, 1, 5]] = U3
    psi0 = 0.4
    x3 = np.array([0.5, -0.3, psi0, 0.02, 0.01, 0.05])
    x6 = np.zeros(13)
    x6[[0, 1]] = x3[:2]
    x6[3:7] = Rotation.from_rotvec([0, 0, psi0]).as_quat()
    x6[[7, 8, 12]] = x3[3:]
    X3 = pl.propagate(x3, U3, theta3, 1.0, substeps=4)
    X6 = rb.propagate(x6, U6, theta6, 1.0, substeps=4)
    np.testing.assert_allclose(X6[:, [0, 1, 7, 8, 12]], X3[:, [0, 1, 3, 4, 5]], atol=1e-12)
    psi6 = Rotation.from_quat(X6[:, 3:7]).as_rotvec()[:, 2]
    np.testing.assert_allclose(
        np.unwrap(psi6), X3[:, 2], atol=1e-8
    )  # quaternion RK4 vs exact angle
    np.testing.assert_allclose(X6[:, [2, 9, 10, 11]], 0.0, atol=0)


def test_models_pickle():
    for m in [fimrs.RigidBody6("body"), fimrs.Planar3()]:
        m2 = pickle.loads(pickle.dumps(m))
        assert m2 == m and repr(m2) == repr(m)
