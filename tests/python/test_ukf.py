"""fimrs.UKF: filterpy cross-check, convergence, consistency, observability, bad inputs."""

import numpy as np
import pytest
from scipy.stats import chi2

import fimrs

TRUTH6 = np.array([9.7, 7.0, 7.0, 10.0])  # the paper's free flyer
TRUTH3 = np.array([9.7, 10.0])


# --- the filter's parametrization, written independently of the Rust code --------------


def eta_to_theta(ntheta, eta):
    """theta = g(eta) = exp(eta): the filter estimates log-parameters."""
    return np.exp(eta)


def dtheta_deta(ntheta, eta):
    return np.diag(np.exp(eta))


def to_physical(ny, ntheta, z):
    """T = diag(I, dtheta/deta): maps covariances of [v, eta] to [v, theta]."""
    T = np.eye(ny + ntheta)
    T[ny:, ny:] = dtheta_deta(ntheta, z[ny:])
    return T


def physical_covariance(ny, ntheta, z, P):
    """The filter's report of a covariance of [v, eta] in [v, theta]: the delta method,
    except the parameter block, the log-normal theta_i theta_j (exp(P_eta,ij) - 1)."""
    T = to_physical(ny, ntheta, z)
    Pp = T @ P @ T.T
    th = eta_to_theta(ntheta, z[ny:])
    Pp[ny:, ny:] = np.outer(th, th) * np.expm1(P[ny:, ny:])
    return Pp


def identity_state(model):
    x = np.zeros(model.nx)
    if model.nx == 13:
        x[6] = 1.0
    return x


def simulate(model, theta, U, dt, sigma_y, rng, x0=None, substeps=1):
    """Truth trajectory: poses at the start of each interval, measured velocities at its end."""
    x = identity_state(model) if x0 is None else np.array(x0, dtype=float)
    meas, pose_idx = list(model.measured), list(model.pose_indices)
    poses, Y = [], []
    for u in U:
        poses.append(x[pose_idx])
        x = model.step(x, u, theta, dt, substeps)
        Y.append(x[meas] + sigma_y * rng.standard_normal(len(meas)))
    return np.array(poses), np.array(Y)


def state_of(ukf):
    return (ukf.x_filter, ukf.P_filter, ukf.x, ukf.P, ukf.nis, ukf.n_gated, ukf.gated)


def assert_same_state(a, b):
    for u, v in zip(a, b, strict=True):
        np.testing.assert_array_equal(u, v)


# --- filterpy, step for step ----------------------------------------------------------------

CASES = {
    "rigid-body6-inertial": (lambda: fimrs.RigidBody6(), TRUTH6, [6.0, 5.0, 5.0, 7.0]),
    "rigid-body6-body-force": (
        lambda: fimrs.RigidBody6(force_frame="body"),
        TRUTH6,
        [6.0, 5.0, 5.0, 7.0],
    ),
    "planar3": (lambda: fimrs.Planar3(), TRUTH3, [6.0, 7.0]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_matches_filterpy_step_for_step(case):
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    make, truth, theta0 = CASES[case]
    model = make()
    rng = np.random.default_rng(42)
    ny, nth = len(model.measured), model.ntheta
    n = ny + nth
    meas, pose_idx = list(model.measured), list(model.pose_indices)
    dt, substeps, steps = 0.2, 2, 200
    alpha, beta, kappa = 0.8, 2.0, 0.5  # not the defaults: W0 < 0 is exercised
    R = np.diag(rng.uniform(0.5, 2.0, ny)) * 1e-4
    A = rng.standard_normal((n, n)) * 1e-3
    Q = A @ A.T  # full, with velocity-parameter cross terms
    P_theta0 = np.diag((0.3 * np.asarray(theta0)) ** 2)
    ukf = fimrs.UKF(
        model,
        theta0,
        P_theta0,
        velocity0=np.full(ny, 0.01),
        Q=Q,
        R=R,
        alpha=alpha,
        beta=beta,
        kappa=kappa,
        substeps=substeps,
    )
    U = np.repeat(rng.standard_normal((steps // 10, model.nu)), 10, axis=0)
    poses, Y = simulate(model, truth, U, dt, 0.01, rng)

    def fx(s, dt, u, pose):
        x = np.empty(model.nx)
        x[pose_idx], x[meas] = pose, s[:ny]
        xn = model.step(x, u, eta_to_theta(nth, s[ny:]), dt, substeps, renormalize=False)
        out = s.copy()
        out[:ny] = xn[meas]
        return out

    points = MerweScaledSigmaPoints(n, alpha=alpha, beta=beta, kappa=kappa)
    kf = UnscentedKalmanFilter(n, ny, dt, hx=lambda s: s[:ny], fx=fx, points=points)
    kf.x, kf.P, kf.R = ukf.x_filter.copy(), ukf.P_filter.copy(), R

    worst = 0.0

    def compare():
        nonlocal worst
        s = np.sqrt(np.diag(kf.P))
        ex = np.max(np.abs(ukf.x_filter - kf.x) / np.maximum(np.abs(kf.x), s))
        eP = np.max(np.abs(ukf.P_filter - kf.P) / np.outer(s, s))
        Pp = physical_covariance(ny, nth, kf.x, kf.P)
        sp = np.sqrt(np.diag(Pp))
        eth = np.max(
            np.abs(ukf.theta - eta_to_theta(nth, kf.x[ny:])) / eta_to_theta(nth, kf.x[ny:])
        )
        ePp = np.max(np.abs(ukf.P - Pp) / np.outer(sp, sp))
        worst = max(worst, ex, eP, eth, ePp)

    for k in range(steps):
        # Q is given for [v, theta]; the filter adds it in its coordinates at the current mean.
        Tinv = np.linalg.inv(to_physical(ny, nth, kf.x))
        kf.Q = Tinv @ Q @ Tinv.T
        kf.predict(u=U[k], pose=poses[k])
        ukf.predict(U[k], dt, poses[k])
        compare()
        # filterpy >= 2 redraws the sigma points after predict itself; 1.4.x does not.
        kf.sigmas_f = points.sigma_points(kf.x, kf.P)
        kf.update(Y[k])
        assert ukf.update(Y[k])
        compare()
        assert ukf.nis == pytest.approx(kf.y @ kf.SI @ kf.y, rel=1e-9)
        assert ukf.log_likelihood == pytest.approx(kf.log_likelihood, rel=1e-9)
    assert worst < 1e-9, worst
    # Not vacuous: the estimate moved and the uncertainty shrank.
    assert np.all(ukf.theta_std < 0.5 * np.sqrt(np.diag(P_theta0)))


# --- sigma-point weights ---------------------------------------------------------------------


def test_default_weights_are_well_conditioned_and_tiny_alpha_is_not():
    model = fimrs.RigidBody6()
    ukf = fimrs.UKF(model, TRUTH6, np.eye(4), R=np.eye(6) * 1e-4)
    assert ukf.alpha == 1.0 and ukf.beta == 2.0 and ukf.kappa == 0.0
    assert ukf.Wm.shape == (21,)
    assert np.all(ukf.Wm >= 0) and np.all(np.abs(ukf.Wc) <= 2.0)
    assert ukf.Wm.sum() == pytest.approx(1.0, abs=1e-15)
    tiny = fimrs.UKF(model, TRUTH6, np.eye(4), R=np.eye(6) * 1e-4, alpha=1e-3)
    assert tiny.Wm[0] == pytest.approx(1.0 - 1e6, rel=1e-9)  # 1 - 1/alpha^2 for kappa = 0
    assert tiny.Wc[0] < -9.9e5


# --- convergence and honesty on the paper's setup -------------------------------------------


def paper_run(torque=1.0, torque_axes=(0, 1, 2), steps=600, sv=0.002, seed=3):
    """The paper's 6DoF truth, a poor guess, piecewise-constant random inputs held 1 s."""
    model = fimrs.RigidBody6()
    rng = np.random.default_rng(seed)
    dt = 0.1
    U = np.zeros((steps, 6))
    held = np.repeat(rng.standard_normal((steps // 10, 6)), 10, axis=0)
    U[:, :3] = held[:, :3]
    for a in torque_axes:
        U[:, 3 + a] = torque * held[:, 3 + a]
    poses, Y = simulate(model, TRUTH6, U, dt, sv, rng, substeps=4)
    theta0 = np.array([6.0, 5.0, 5.0, 7.0])
    P_theta0 = np.diag((0.4 * theta0) ** 2)
    ukf = fimrs.UKF(model, theta0, P_theta0, R=np.eye(6) * sv**2)
    hist = ukf.batch_filter(U, poses, Y, dt)
    return ukf, hist, np.sqrt(np.diag(P_theta0))


def test_converges_on_the_paper_6dof_truth_with_honest_sigma():
    ukf, hist, std0 = paper_run()
    err = np.abs(hist.theta - TRUTH6)
    assert np.all(err[-1] / TRUTH6 < 0.02), err[-1] / TRUTH6
    # sigma shrinks, and by a lot
    checkpoints = [20, 100, 300, 599]
    sd = hist.theta_std[checkpoints]
    assert np.all(np.diff(sd, axis=0) < 0), sd
    assert np.all(sd[-1] < 0.05 * std0)
    # honest: the error is within 3 sigma at every checkpoint, and errors are not all
    # far inside (an inflated sigma would pass the first check)
    z = err[checkpoints] / sd
    assert np.all(z < 3.0), z
    assert np.mean(z) > 0.2
    np.testing.assert_allclose(ukf.theta, hist.theta[-1])


# Rates of about 0.1 rad/s over 100 s at the scenario's noise (5 mm/s, 0.005 rad/s).
PAPER_LIKE = dict(torque=0.1, steps=1000, sv=0.005)


def test_no_torque_about_z_leaves_izz_at_its_prior():
    _, hist, std0 = paper_run(torque_axes=(0, 1), **PAPER_LIKE)
    ratio = hist.theta_std[-1] / std0
    assert ratio[3] > 0.9, ratio  # Izz: no information invented
    assert np.all(ratio[:3] < 0.1), ratio  # m, Ixx, Iyy: learned
    assert abs(hist.theta[-1, 3] - TRUTH6[3]) < 3 * hist.theta_std[-1, 3]
    # control: with torque about z the same run does learn Izz
    _, hist_z, _ = paper_run(**PAPER_LIKE)
    assert hist_z.theta_std[-1][3] / std0[3] < 0.1


@pytest.mark.xfail(
    strict=True,
    reason="known limitation of Gaussian filters here: at rates near 1 rad/s the bilinear "
    "gyroscopic coupling (Izz - Iyy) wy wz, linearized at the noisy estimate of wz = 0, gives "
    "spurious information on Izz (sigma(Izz) about 0.5 of its prior; an exact-moment Gaussian "
    "filter does the same, so it is not the sigma points); the truth carries none",
)
def test_no_torque_about_z_at_high_rates_leaves_izz_at_its_prior():
    _, hist, std0 = paper_run(torque=0.5, torque_axes=(0, 1), steps=1000, sv=0.005)
    assert hist.theta_std[-1, 3] / std0[3] > 0.9


# --- Monte Carlo consistency -----------------------------------------------------------------


def test_monte_carlo_nees_and_nis_inside_95_percent_bounds():
    model = fimrs.RigidBody6()
    rng = np.random.default_rng(2024)
    runs, steps, dt, sv, qv = 50, 80, 0.1, 0.01, 0.002
    n, ny = 10, 6
    theta0 = np.array([9.0, 7.5, 6.5, 10.5])
    P_theta0 = np.diag([0.8, 0.6, 0.6, 0.8]) ** 2
    Q = np.zeros((n, n))
    Q[:ny, :ny] = np.eye(ny) * qv**2  # the truth's velocity process noise; theta constant
    R = np.eye(ny) * sv**2
    nees, nis = np.zeros(steps), np.zeros(steps)
    for _ in range(runs):
        ukf = fimrs.UKF(model, theta0, P_theta0, P_velocity0=R, Q=Q, R=R)
        # the truth is a draw from the filter's own prior (in its coordinates)
        while True:  # a draw from the filter's prior (its coordinates), physical part only
            zt = ukf.x_filter + np.linalg.cholesky(ukf.P_filter) @ rng.standard_normal(n)
            theta = eta_to_theta(4, zt[ny:])
            if (
                theta[1] + theta[2] >= theta[3]
                and theta[1] + theta[3] >= theta[2]
                and theta[2] + theta[3] >= theta[1]
            ):
                break
        x = identity_state(model)
        x[7:] = zt[:ny]
        for k in range(steps):
            u = 2.0 * rng.standard_normal(6)
            ukf.predict(u, dt, x[:7])
            x = model.step(x, u, theta, dt)
            x[7:] += qv * rng.standard_normal(ny)
            ukf.update(x[7:] + sv * rng.standard_normal(ny))
            nis[k] += ukf.nis / runs
            nees[k] += ukf.nees(np.concatenate([x[7:], theta])) / runs
    for avg, dof in ((nees, n), (nis, ny)):
        lo, hi = chi2.ppf([0.025, 0.975], runs * dof) / runs
        assert lo <= avg.mean() <= hi, (avg.mean(), lo, hi)
        inside = np.mean((avg >= lo) & (avg <= hi))
        assert inside >= 0.85, inside


# --- physical consistency -------------------------------------------------------------------


def test_flat_plate_from_a_far_guess_stays_physical():
    # Izz = Ixx + Iyy is on the boundary: unprojected estimates would cross it.
    model = fimrs.RigidBody6()
    truth = np.array([5.0, 2.0, 3.0, 5.0])
    rng = np.random.default_rng(9)
    U = 0.05 * rng.standard_normal((1500, 6))
    poses, Y = simulate(model, truth, U, 0.2, 0.02, rng)
    ukf = fimrs.UKF(model, [2.5, 4.0, 1.5, 3.0], np.diag([4.0, 4, 1, 4]), R=np.eye(6) * 0.02**2)
    hist = ukf.batch_filter(U, poses, Y, 0.2)
    th = hist.theta
    assert np.all(th > 0)
    for i, j, k in ((1, 2, 3), (1, 3, 2), (2, 3, 1)):
        assert np.all(th[:, i] + th[:, j] >= th[:, k])
    assert ukf.n_projected > 0  # the projection was needed (and used)
    assert np.all(np.linalg.eigvalsh(hist.P_theta) > 0)


# --- gate ----------------------------------------------------------------------------------


def test_gate_rejects_outliers_and_reports_it():
    model = fimrs.RigidBody6()
    ukf = fimrs.UKF(model, [6.0, 5.0, 5.0, 7.0], np.eye(4), R=np.eye(6) * 1e-4, gate=0.999)
    assert ukf.gate == 0.999
    assert ukf.gate_threshold == pytest.approx(chi2.ppf(0.999, 6), rel=1e-12)
    pose = identity_state(model)[:7]
    ukf.predict(np.zeros(6), 0.1, pose)
    assert ukf.update(np.full(6, 0.005)) is True
    assert not ukf.gated
    before = state_of(ukf)
    assert ukf.update(np.array([0.5, 0, 0, 0, 0, 0])) is False
    assert ukf.gated and ukf.n_gated == 1
    assert ukf.nis > ukf.gate_threshold
    np.testing.assert_array_equal(ukf.x_filter, before[0])
    np.testing.assert_array_equal(ukf.P_filter, before[1])
    ungated = fimrs.UKF(model, [6.0, 5.0, 5.0, 7.0], np.eye(4), R=np.eye(6) * 1e-4, gate=None)
    assert ungated.gate is None and ungated.gate_threshold is None
    default = fimrs.UKF(model, [6.0, 5.0, 5.0, 7.0], np.eye(4), R=np.eye(6) * 1e-4)
    assert default.gate == 0.9999
    assert default.gate_threshold == pytest.approx(chi2.ppf(0.9999, 6), rel=1e-12)


# --- batch --------------------------------------------------------------------------------------


def test_batch_filter_equals_the_loop_and_is_all_or_nothing():
    model = fimrs.Planar3()
    rng = np.random.default_rng(5)
    U = rng.standard_normal((100, 3))
    poses, Y = simulate(model, TRUTH3, U, 0.1, 0.01, rng)
    dts = np.full(100, 0.1)
    make = lambda: fimrs.UKF(model, [6.0, 7.0], np.diag([4.0, 4.0]), R=np.eye(3) * 1e-4)  # noqa: E731
    a, b = make(), make()
    hist = a.batch_filter(U, poses, Y, dts)
    assert len(hist) == 100 and hist.x.shape == (100, 5) and hist.P.shape == (100, 5, 5)
    assert hist.P_theta.shape == (100, 2, 2) and hist.accepted.dtype == bool
    for k in range(100):
        b.predict(U[k], 0.1, poses[k])
        b.update(Y[k])
        np.testing.assert_array_equal(hist.x[k], b.x)
        np.testing.assert_array_equal(hist.P[k], b.P)
        assert hist.nis[k] == b.nis and hist.log_likelihood[k] == b.log_likelihood
    np.testing.assert_array_equal(a.P_filter, b.P_filter)
    np.testing.assert_array_equal(hist.theta_std[-1], b.theta_std)
    c = make()
    before = state_of(c)
    Ybad = Y.copy()
    Ybad[40, 1] = np.nan
    with pytest.raises(fimrs.FimrsError, match=r"Y must be finite, got NaN at index 121"):
        c.batch_filter(U, poses, Ybad, 0.1)
    dbad = dts.copy()
    dbad[70] = -0.1
    with pytest.raises(fimrs.FimrsError, match=r"step 70: dt: expected a finite positive"):
        c.batch_filter(U, poses, Y, dbad)
    with pytest.raises(fimrs.FimrsError, match=r"U: expected shape \(100, 3\), got \[99, 3\]"):
        c.batch_filter(U[1:], poses, Y, 0.1)
    assert_same_state(state_of(c), before)


def test_copy_is_independent():
    model = fimrs.Planar3()
    a = fimrs.UKF(model, [6.0, 7.0], np.eye(2), R=np.eye(3) * 1e-4)
    b = a.copy()
    a.predict([1.0, 0.0, 0.0], 0.1, [0.0, 0.0, 0.0])
    assert not np.array_equal(a.x, b.x)
    assert b.model == model


# --- bad inputs --------------------------------------------------------------------------------


def _ready_filter():
    model = fimrs.RigidBody6()
    ukf = fimrs.UKF(model, [6.0, 5.0, 5.0, 7.0], np.eye(4), R=np.eye(6) * 1e-4, gate=0.99)
    pose = identity_state(model)[:7]
    ukf.predict(np.ones(6), 0.1, pose)
    ukf.update(np.full(6, 0.01))
    return ukf, pose


BAD_CALLS = {
    "y wrong length": (lambda f, p: f.update(np.zeros(5)), r"y: expected shape \(6,\), got \[5\]"),
    "y 2-D": (lambda f, p: f.update(np.zeros((6, 1))), r"y: expected shape \(6,\), got \[6, 1\]"),
    "y NaN": (
        lambda f, p: f.update([0, 0, np.nan, 0, 0, 0]),
        r"y must be finite, got NaN at index 2",
    ),
    "y inf": (
        lambda f, p: f.update([0, 0, 0, 0, np.inf, 0]),
        r"y must be finite, got inf at index 4",
    ),
    "y not numbers": (lambda f, p: f.update("abc"), r"y: expected an array of floats, got str"),
    "u wrong length": (lambda f, p: f.predict(np.zeros(3), 0.1, p), r"u: expected shape \(6,\)"),
    "u NaN": (lambda f, p: f.predict([np.nan] * 6, 0.1, p), r"u must be finite"),
    "dt zero": (
        lambda f, p: f.predict(np.zeros(6), 0.0, p),
        r"dt: expected a finite positive time step, got 0",
    ),
    "dt NaN": (lambda f, p: f.predict(np.zeros(6), np.nan, p), r"dt: expected a finite positive"),
    "pose wrong length": (
        lambda f, p: f.predict(np.zeros(6), 0.1, p[:6]),
        r"pose: expected shape \(7,\)",
    ),
    "pose quaternion": (
        lambda f, p: f.predict(np.zeros(6), 0.1, [0, 0, 0, 0, 0, 0, 1.2]),
        r"pose: quaternion pose\[3\.\.7\]: expected unit norm .* got norm 1\.2",
    ),
    "nees wrong length": (lambda f, p: f.nees(np.ones(4)), r"x_true: expected shape \(10,\)"),
    "nees non-physical": (
        lambda f, p: f.nees([0] * 6 + [9.7, 1.0, 1.0, 3.0]),
        r"Ixx \+ Iyy >= Izz",
    ),
}


@pytest.mark.parametrize("case", list(BAD_CALLS))
def test_bad_call_raises_and_changes_nothing(case):
    call, message = BAD_CALLS[case]
    ukf, pose = _ready_filter()
    before = state_of(ukf)
    with pytest.raises(fimrs.FimrsError, match=message) as info:
        call(ukf, pose)
    assert isinstance(info.value, ValueError)
    assert not isinstance(info.value, fimrs.NumericalError)
    assert_same_state(state_of(ukf), before)


R6 = np.eye(6) * 1e-4
BAD_CONSTRUCTORS = {
    "model": (
        dict(model="RigidBody6"),
        r"model: expected a fimrs model \(fimrs.RigidBody6, fimrs.Planar3, fimrs.CasadiModel .*\), got str",
    ),
    "theta0 length": (dict(theta0=[1.0, 2.0]), r"theta0: expected shape \(4,\), got \[2\]"),
    "theta0 negative": (
        dict(theta0=[-1.0, 5, 5, 7]),
        r"theta0\[0\] \(m\): expected a strictly positive",
    ),
    "theta0 triangle": (
        dict(theta0=[6.0, 2, 2, 7]),
        r"theta0: expected principal inertias with Ixx \+ Iyy >= Izz \(triangle inequality\), "
        r"got Ixx \+ Iyy >= Izz violated by 3",
    ),
    "P_theta0 indefinite": (
        dict(P_theta0=np.diag([1.0, 1, -1, 1])),
        r"P_theta0: expected a symmetric positive definite matrix, got smallest eigenvalue",
    ),
    "P_theta0 asymmetric": (
        dict(P_theta0=np.eye(4) + np.triu(np.ones((4, 4)), 1)),
        r"P_theta0: expected a symmetric matrix, got entry",
    ),
    "P_theta0 shape": (dict(P_theta0=np.eye(3)), r"P_theta0: expected shape \(4, 4\)"),
    "R indefinite": (dict(R=-R6), r"R: expected a symmetric positive definite matrix"),
    "R shape": (dict(R=np.eye(3)), r"R: expected shape \(6, 6\)"),
    "Q indefinite": (
        dict(Q=-np.eye(10)),
        r"Q: expected a symmetric positive semi-definite matrix, got smallest eigenvalue",
    ),
    "velocity0": (dict(velocity0=[np.nan] * 6), r"velocity0 must be finite"),
    "alpha zero": (dict(alpha=0.0), r"alpha: expected a finite value in \(0, 1\], got 0"),
    "alpha large": (dict(alpha=1.5), r"alpha: expected a finite value in \(0, 1\], got 1.5"),
    "beta": (dict(beta=-1.0), r"beta: expected a finite value >= 0, got -1"),
    "kappa": (
        dict(kappa=-10.0),
        r"kappa: expected a finite value with n \+ kappa > 0 \(n = 10\), got -10",
    ),
    "substeps": (dict(substeps=0), r"substeps: expected an integer >= 1, got 0"),
    "gate": (dict(gate=1.5), r"gate: expected a chi-square probability in \(0, 1\)"),
}


@pytest.mark.parametrize("case", list(BAD_CONSTRUCTORS))
def test_bad_constructor_argument_is_a_clear_value_error(case):
    override, message = BAD_CONSTRUCTORS[case]
    kw = dict(model=fimrs.RigidBody6(), theta0=[6.0, 5.0, 5.0, 7.0], P_theta0=np.eye(4), R=R6)
    kw.update(override)
    with pytest.raises(ValueError, match=message):
        fimrs.UKF(kw.pop("model"), kw.pop("theta0"), kw.pop("P_theta0"), **kw)


def test_lost_positive_definiteness_is_a_numerical_error_and_changes_nothing():
    # beta < alpha^2 with kappa < 0 allows an indefinite unscented covariance; a curved
    # process (v+ = v + dt F / m with a wide mass prior) produces one.
    model = fimrs.RigidBody6()
    ukf = fimrs.UKF(
        model, [6.0, 5.0, 5.0, 7.0], np.diag([15.0**2, 2, 2, 4]), R=R6, beta=0.0, kappa=-9.9
    )
    before = state_of(ukf)
    with pytest.raises(fimrs.NumericalError, match=r"lost positive definiteness.*unchanged"):
        ukf.predict([5.0, 5, 5, 2, 2, 2], 1.0, identity_state(model)[:7])
    assert_same_state(state_of(ukf), before)


def test_prior_round_trips_and_estimates_are_physical_numpy_arrays():
    model = fimrs.RigidBody6()
    P0 = np.array(
        [[4.0, 0.5, 0.1, 0.0], [0.5, 2.0, 0.3, 0.2], [0.1, 0.3, 2.0, 0.4], [0, 0.2, 0.4, 4]]
    )
    ukf = fimrs.UKF(model, [6.0, 5.0, 5.0, 7.0], P0, velocity0=np.arange(6) * 0.1, R=R6)
    np.testing.assert_allclose(ukf.theta, [6.0, 5.0, 5.0, 7.0], rtol=1e-14)
    np.testing.assert_allclose(ukf.P_theta, P0, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ukf.theta_std, np.sqrt(np.diag(P0)), rtol=1e-13)
    np.testing.assert_allclose(ukf.x[:6], np.arange(6) * 0.1)
    np.testing.assert_allclose(ukf.P[:6, :6], R6)
    assert ukf.dim_x == 10 and ukf.dim_y == 6
    assert np.isnan(ukf.nis) and np.isnan(ukf.log_likelihood) and not ukf.gated
    np.testing.assert_allclose(ukf.Q[:6, :6], 1e-2 * R6)
    np.testing.assert_allclose(np.diag(ukf.Q)[6:], (1e-5 * np.array([6.0, 5.0, 5.0, 7.0])) ** 2)
    assert "UKF(model=RigidBody6" in repr(ukf)


def test_batch_filter_releases_the_gil():
    import threading
    import time

    model = fimrs.Planar3()
    rng = np.random.default_rng(1)
    steps = 20_000
    U = rng.standard_normal((steps, 3))
    Y = 0.01 * rng.standard_normal((steps, 3))
    poses = np.zeros((steps, 3))
    ukf = fimrs.UKF(model, [9.7, 10.0], np.eye(2), R=np.eye(3) * 1e-4)
    window = []

    def work():
        t0 = time.perf_counter()
        ukf.batch_filter(U, poses, Y, 0.01)
        window.extend([t0, time.perf_counter()])

    worker = threading.Thread(target=work)
    ticks = []
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
    worker.join()
    t0, t1 = window
    # The main thread ran Python while the batch was inside Rust: only possible without the GIL.
    inside = sum(t0 < t < t1 for t in ticks)
    assert t1 - t0 > 0.01 and inside > 100, (t1 - t0, inside)
