"""fimrs.UKF measurement noise: a settable R, a per-measurement R (filterpy's
``update(z, R=...)`` as the oracle), and the velocity estimate."""

from __future__ import annotations

import numpy as np
import pytest
from test_ukf import CASES, eta_to_theta, physical_covariance, simulate, to_physical

import fimrs


def random_spd(rng, n: int, scale: float) -> np.ndarray:
    A = rng.standard_normal((n, n))
    return scale * (A @ A.T / n + 0.5 * np.eye(n))


@pytest.mark.parametrize("case", list(CASES))
def test_per_measurement_and_replaced_r_match_filterpy(case):
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    make, truth, theta0 = CASES[case]
    model = make()
    rng = np.random.default_rng(7)
    ny, nth = len(model.measured), model.ntheta
    n = ny + nth
    meas, pose_idx = list(model.measured), list(model.pose_indices)
    dt, steps = 0.2, 120
    R = np.diag(rng.uniform(0.5, 2.0, ny)) * 1e-4
    Q = np.diag(np.r_[np.full(ny, 1e-7), np.full(nth, 1e-8)])
    ukf = fimrs.UKF(model, theta0, np.diag((0.3 * np.asarray(theta0)) ** 2), Q=Q, R=R)
    U = np.repeat(rng.standard_normal((steps // 10, model.nu)), 10, axis=0)
    poses, Y = simulate(model, truth, U, dt, 0.01, rng)

    def fx(s, dt, u, pose):
        x = np.empty(model.nx)
        x[pose_idx], x[meas] = pose, s[:ny]
        xn = model.step(x, u, eta_to_theta(nth, s[ny:]), dt, 1, renormalize=False)
        out = s.copy()
        out[:ny] = xn[meas]
        return out

    points = MerweScaledSigmaPoints(n, alpha=1.0, beta=2.0, kappa=0.0)
    kf = UnscentedKalmanFilter(n, ny, dt, hx=lambda s: s[:ny], fx=fx, points=points)
    kf.x, kf.P, kf.R = ukf.x_filter.copy(), ukf.P_filter.copy(), R.copy()
    worst = 0.0
    for k in range(steps):
        Tinv = np.linalg.inv(to_physical(ny, nth, kf.x))
        kf.Q = Tinv @ Q @ Tinv.T
        kf.predict(u=U[k], pose=poses[k])
        ukf.predict(U[k], dt, poses[k])
        kf.sigmas_f = points.sigma_points(kf.x, kf.P)
        if k == steps // 2:  # replace the filter's R
            R = random_spd(rng, ny, 2e-4)
            ukf.R, kf.R = R, R.copy()
        if k % 3 == 0:  # this measurement's own covariance
            Rk = random_spd(rng, ny, rng.uniform(0.2, 5.0) * 1e-4)
            kf.update(Y[k], R=Rk)
            assert ukf.update(Y[k], R=Rk)
        else:
            kf.update(Y[k])
            assert ukf.update(Y[k])
        np.testing.assert_array_equal(ukf.R, R)  # a per-measurement R does not stick
        assert ukf.nis == pytest.approx(kf.y @ kf.SI @ kf.y, rel=1e-9)
        s = np.sqrt(np.diag(kf.P))
        Pp = physical_covariance(ny, nth, kf.x, kf.P)
        sp = np.sqrt(np.diag(Pp))
        worst = max(
            worst,
            np.max(np.abs(ukf.x_filter - kf.x) / np.maximum(np.abs(kf.x), s)),
            np.max(np.abs(ukf.P_filter - kf.P) / np.outer(s, s)),
            np.max(np.abs(ukf.P - Pp) / np.outer(sp, sp)),
        )
    assert worst < 1e-9, worst


def _filter():
    model = fimrs.RigidBody6()
    R = np.diag(np.full(6, 1e-4))
    ukf = fimrs.UKF(model, [10.0, 5.0, 5.0, 7.0], np.diag([4.0, 1.0, 1.0, 1.0]), R=R)
    x = np.zeros(13)
    x[6] = 1.0
    ukf.predict(np.full(6, 0.3), 0.5, x[:7])
    return ukf, R


def _state(ukf):
    return (ukf.x_filter, ukf.P_filter, ukf.R, ukf.n_updates, ukf.nis)


def test_a_smaller_measurement_covariance_weighs_the_measurement_more():
    results = []
    for scale in (1.0, 0.01):
        ukf, R = _filter()
        y = ukf.velocity + 0.003  # inside the gate with both covariances
        assert ukf.update(y, R=scale * R)
        results.append(np.linalg.norm(ukf.velocity - y))
        np.testing.assert_array_equal(ukf.R, R)
    assert results[1] < 0.1 * results[0]
    # a measurement far off the prediction passes the gate with a wide R, not a tight one
    ukf, R = _filter()
    y = ukf.velocity + 0.028  # NIS about 20 with R, 35 with R / 100 (gate: 27.9)
    assert not ukf.update(y, R=0.01 * R) and ukf.update(y, R=R)


@pytest.mark.parametrize(
    ("R", "match"),
    [
        (np.eye(5), r"R: expected shape \(6, 6\)"),
        (-np.eye(6), "R"),
        (np.full((6, 6), np.nan), "R"),
        (np.triu(np.ones((6, 6))), "R"),  # not symmetric
    ],
)
def test_a_bad_covariance_is_a_clear_error_and_changes_nothing(R, match):
    ukf, _ = _filter()
    before = _state(ukf)
    with pytest.raises(fimrs.FimrsError, match=match):
        ukf.update(np.full(6, 0.01), R=R)
    with pytest.raises(fimrs.FimrsError, match=match):
        ukf.R = R
    for a, b in zip(before, _state(ukf), strict=True):
        np.testing.assert_array_equal(a, b)


def test_velocity_is_the_joint_mean_head():
    ukf, _ = _filter()
    ukf.update(np.full(6, 0.02))
    np.testing.assert_array_equal(ukf.velocity, ukf.x[:6])
    np.testing.assert_array_equal(ukf.P_velocity, ukf.P[:6, :6])
    assert ukf.velocity.shape == (6,) and ukf.P_velocity.shape == (6, 6)


def test_per_measurement_covariance_with_a_change_detector():
    # the detector re-filters its stored steps after an alarm, each with its own R
    model = fimrs.Planar3()
    rng = np.random.default_rng(5)
    truth = np.array([9.0, 11.0])
    U = np.repeat(rng.standard_normal((40, 3)), 10, axis=0)
    theta = np.tile(truth, (len(U), 1))
    theta[200:] *= [1.5, 1.4]  # a jump the detector finds
    x = np.zeros(6)
    ukf = fimrs.UKF(
        model, truth, np.diag([0.5, 0.5]), R=np.eye(3) * 0.003**2,
        detector=fimrs.ChangeDetector(),
    )  # fmt: skip
    for k, u in enumerate(U):
        pose = x[:3].copy()
        x = model.step(x, u, theta[k], 0.2)
        Rk = np.diag(rng.uniform(0.5, 2.0, 3)) * 0.003**2
        y = x[3:] + rng.multivariate_normal(np.zeros(3), Rk)
        ukf.predict(u, 0.2, pose)
        ukf.update(y, R=Rk)
    assert len(ukf.events) >= 1
    np.testing.assert_allclose(ukf.theta, theta[-1], rtol=0.1)
