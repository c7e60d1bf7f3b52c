"""The UKF of the full-inertia free flyer in log-Cholesky coordinates: filterpy step for step
in the same coordinates, the chart's covariances, physical sigma points from a far guess,
and learning all ten parameters from an exciting motion."""

import numpy as np
import pytest

import fimrs
from fimrs import inertia

#: An Astrobee-scale body with a centre-of-mass offset and products of inertia.
TRUTH = np.array([9.6, 0.03, -0.05, 0.08, 0.20, 0.17, 0.22, 0.01, -0.012, 0.006])
GUESS = np.array([8.0, 0.0, 0.0, 0.0, 0.15, 0.15, 0.15, 0.0, 0.0, 0.0])
STD = np.array([2.0, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05, 0.02, 0.02, 0.02])


def chart_jacobian(eta, h=1e-6):
    """dθ/dη of the log-Cholesky chart by central differences (independent of Rust)."""
    cols = []
    for j in range(10):
        e = np.zeros(10)
        e[j] = h
        cols.append(
            (inertia.from_log_cholesky(eta + e) - inertia.from_log_cholesky(eta - e)) / (2 * h)
        )
    return np.array(cols).T


def exciting_inputs(steps, seed=0, force=0.3, torque=0.02):
    rng = np.random.default_rng(seed)
    t = 0.1 * np.arange(steps)[:, None]
    freq, phase = rng.uniform(0.05, 0.4, 6), rng.uniform(0, 2 * np.pi, 6)
    gain = np.r_[np.full(3, force), np.full(3, torque)]
    return gain * np.sin(2 * np.pi * freq * t + phase)


def truth_run(model, U, dt=0.1, sigma=1e-3, seed=1):
    rng = np.random.default_rng(seed)
    x = np.zeros(13)
    x[6] = 1.0
    poses, Y = [], []
    for u in U:
        poses.append(x[model.pose_indices])
        x = model.step(x, u, TRUTH, dt, 4)
        Y.append(x[model.measured] + sigma * rng.standard_normal(6))
    return np.array(poses), np.array(Y)


@pytest.fixture(params=["inertial", "body"])
def model(request):
    return fimrs.RigidBody6(force_frame=request.param, inertia="full")


def test_a_fresh_filter_reports_its_prior_in_the_user_order(model):
    P0 = np.diag(STD**2)
    ukf = fimrs.UKF(model, GUESS, P0, R=1e-6 * np.eye(6))
    np.testing.assert_allclose(ukf.theta, GUESS, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ukf.P_theta, P0, rtol=1e-9, atol=1e-15)
    # the filter runs on log-Cholesky coordinates
    np.testing.assert_allclose(ukf.x_filter[6:], inertia.to_log_cholesky(GUESS), atol=1e-12)


def test_matches_filterpy_step_for_step_in_log_cholesky_coordinates(model):
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    rng = np.random.default_rng(7)
    ny, n, dt, steps = 6, 16, 0.1, 150
    R = np.diag(rng.uniform(0.5, 2.0, ny)) * 1e-6
    Q = np.diag(np.r_[1e-8 * np.ones(6), (1e-5 * np.maximum(np.abs(GUESS), STD)) ** 2])
    ukf = fimrs.UKF(model, GUESS, np.diag(STD**2), Q=Q, R=R, alpha=0.8, kappa=0.5)
    U = exciting_inputs(steps, seed=3)
    poses, Y = truth_run(model, U)
    meas, pose_idx = list(model.measured), list(model.pose_indices)

    def fx(s, dt, u, pose):
        x = np.empty(13)
        x[pose_idx], x[meas] = pose, s[:ny]
        xn = model.step(x, u, inertia.from_log_cholesky(s[ny:]), dt, 1, renormalize=False)
        out = s.copy()
        out[:ny] = xn[meas]
        return out

    points = MerweScaledSigmaPoints(n, alpha=0.8, beta=2.0, kappa=0.5)
    kf = UnscentedKalmanFilter(n, ny, dt, hx=lambda s: s[:ny], fx=fx, points=points)
    kf.x, kf.P, kf.R = ukf.x_filter.copy(), ukf.P_filter.copy(), R
    worst = 0.0
    for k in range(steps):
        T = np.eye(n)
        T[ny:, ny:] = chart_jacobian(kf.x[ny:])
        Ti = np.linalg.inv(T)
        kf.Q = Ti @ Q @ Ti.T
        kf.predict(u=U[k], pose=poses[k])
        ukf.predict(U[k], dt, poses[k])
        kf.sigmas_f = points.sigma_points(kf.x, kf.P)
        kf.update(Y[k])
        assert ukf.update(Y[k])
        s = np.sqrt(np.diag(kf.P))
        worst = max(
            worst,
            np.max(np.abs(ukf.x_filter - kf.x) / np.maximum(np.abs(kf.x), s)),
            np.max(np.abs(ukf.P_filter - kf.P) / np.outer(s, s)),
        )
    # finite-difference Q mapping in filterpy vs dual Jacobian in fimrs: ~1e-10 apart
    assert worst < 1e-9, worst
    # theta and P_theta reported through the chart's Jacobian
    J = chart_jacobian(kf.x[ny:])
    np.testing.assert_allclose(ukf.theta, inertia.from_log_cholesky(kf.x[ny:]), rtol=1e-9)
    Pt = J @ kf.P[ny:, ny:] @ J.T
    st = np.sqrt(np.diag(Pt))
    assert np.max(np.abs(ukf.P_theta - Pt) / np.outer(st, st)) < 1e-6


def test_every_sigma_point_is_a_physical_body_from_a_far_guess(model):
    from filterpy.kalman import MerweScaledSigmaPoints

    far = np.array([30.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    ukf = fimrs.UKF(
        model,
        far,
        np.diag((np.r_[20.0, 0.5, 0.5, 0.5, 0.8 * np.ones(3), 0.3 * np.ones(3)]) ** 2),
        R=1e-6 * np.eye(6),
    )
    U = exciting_inputs(300, seed=4)
    poses, Y = truth_run(model, U)
    points = MerweScaledSigmaPoints(16, alpha=1.0, beta=2.0, kappa=0.0)
    for k in range(300):
        ukf.predict(U[k], 0.1, poses[k])
        ukf.update(Y[k])
        for s in points.sigma_points(ukf.x_filter, ukf.P_filter):
            assert inertia.is_physical(inertia.from_log_cholesky(s[6:]))
        assert inertia.is_physical(ukf.theta)


def test_learns_all_ten_parameters_from_an_exciting_motion(model):
    ukf = fimrs.UKF(model, GUESS, np.diag(STD**2), R=1e-6 * np.eye(6))
    U = exciting_inputs(3000, seed=5)
    poses, Y = truth_run(model, U)
    ukf.batch_filter(U, poses, Y, 0.1)
    err = ukf.theta - TRUTH
    assert abs(err[0]) / TRUTH[0] < 0.02, ukf.theta
    assert np.all(np.abs(err[1:4]) < 0.01), err
    assert np.all(np.abs(err[4:]) < 0.05 * TRUTH[4:7].max()), err
    assert np.all(np.abs(err) < 3 * ukf.theta_std), (err, ukf.theta_std)
