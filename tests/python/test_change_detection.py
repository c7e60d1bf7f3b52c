"""Parameter changes: announced resets and inflation, and the change detector on the
innovations (detection delay after a jump, false alarms over an hour, outliers, errors)."""

import numpy as np
import pytest
from scipy.stats import chi2

import fimrs

TRUTH = np.array([9.7, 7.0, 7.0, 10.0])
SIGMA = 0.002  # m/s and rad/s
DT = 0.1


def excitation(steps, seed=0, force=1.0, torque=1.0):
    """Smooth, persistently exciting inputs (random phases on every channel)."""
    rng = np.random.default_rng(seed)
    t = DT * np.arange(steps)[:, None]
    freq = rng.uniform(0.05, 0.3, 6)
    phase = rng.uniform(0, 2 * np.pi, 6)
    gain = np.r_[np.full(3, force), np.full(3, torque)]
    return gain * np.sin(2 * np.pi * freq * t + phase)


def truth_run(U, thetas, seed=1):
    """Truth with a parameter vector per step (a jump is a change of row)."""
    model = fimrs.RigidBody6()
    rng = np.random.default_rng(seed)
    x = np.zeros(13)
    x[6] = 1.0
    poses, Y = [], []
    for u, th in zip(U, thetas, strict=True):
        poses.append(x[model.pose_indices])
        x = model.step(x, u, th, DT)
        Y.append(x[model.measured] + SIGMA * rng.standard_normal(6))
    return np.array(poses), np.array(Y)


def make_ukf(theta0=TRUTH, std=None, detector=None, **kw):
    std = 0.3 * np.asarray(theta0) if std is None else np.asarray(std)
    return fimrs.UKF(
        fimrs.RigidBody6(),
        theta0,
        np.diag(std**2),
        R=SIGMA**2 * np.eye(6),
        detector=detector,
        **kw,
    )


def run(ukf, U, poses, Y):
    """Step the filter; return the update index of each event and σ after each step."""
    std = []
    for u, p, y in zip(U, poses, Y, strict=True):
        ukf.predict(u, DT, p)
        ukf.update(y)
        std.append(ukf.theta_std)
    return np.array(std)


# --- the detector's settings ----------------------------------------------------------------


def test_detector_settings_and_their_thresholds():
    d = fimrs.ChangeDetector(false_alarm_interval=1000.0, window=40, channels=8)
    assert (d.false_alarm_interval, d.window, d.channels, d.holdoff) == (1000.0, 40, 8, 40)
    assert "ChangeDetector(" in repr(d)
    ukf = make_ukf(detector=d)
    assert ukf.detector.window == 40 and ukf.events == []
    state = ukf.detector_state
    level = 1.0 / (1000.0 * 9)
    assert state["glr_threshold"] == pytest.approx(chi2.isf(level, 4), rel=1e-9)
    assert state["nis_threshold"] == pytest.approx(chi2.isf(level, 40 * 6), rel=1e-9)
    assert make_ukf().detector is None and make_ukf().detector_state is None
    import pickle

    assert repr(pickle.loads(pickle.dumps(d))) == repr(d)


@pytest.mark.parametrize(
    "kw",
    [
        {"false_alarm_interval": 0.5},
        {"false_alarm_interval": float("nan")},
        {"window": 1},
        {"channels": 0},
        {"channels": 60, "window": 50},
        {"window": -3},
    ],
)
def test_bad_detector_settings_are_clear_errors(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        fimrs.ChangeDetector(**kw)


# --- announced changes ----------------------------------------------------------------------


def test_reset_parameters_sets_the_prior_and_decorrelates_the_velocities():
    U = excitation(100)
    poses, Y = truth_run(U, [TRUTH] * 100)
    ukf = make_ukf(theta0=[12.0, 5.0, 5.0, 7.0])
    run(ukf, U, poses, Y)
    v_before = ukf.x[:6].copy()
    P_new = np.diag([4.0, 1.0, 1.0, 2.0])
    ukf.reset_parameters([14.0, 8.0, 8.0, 11.0], P_theta=P_new)
    np.testing.assert_allclose(ukf.theta, [14.0, 8.0, 8.0, 11.0], rtol=1e-12)
    np.testing.assert_allclose(ukf.P_theta, P_new, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(ukf.x[:6], v_before)
    np.testing.assert_array_equal(ukf.P_filter[:6, 6:], 0.0)
    # theta=None keeps the estimate
    ukf.reset_parameters(P_theta=0.5 * P_new)
    np.testing.assert_allclose(ukf.theta, [14.0, 8.0, 8.0, 11.0], rtol=1e-12)
    np.testing.assert_allclose(ukf.P_theta, 0.5 * P_new, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(
    ("theta", "P", "match"),
    [
        ([1.0, 2.0, 3.0], np.eye(4), "theta"),
        ([-1.0, 7.0, 7.0, 10.0], np.eye(4), "positive"),
        ([9.7, 1.0, 1.0, 10.0], np.eye(4), "triangle"),
        (None, -np.eye(4), "P_theta"),
        (None, np.eye(3), "P_theta"),
        (None, np.full((4, 4), np.nan), "P_theta"),
    ],
)
def test_bad_reset_is_a_clear_error_and_changes_nothing(theta, P, match):
    ukf = make_ukf()
    before = (ukf.x_filter.copy(), ukf.P_filter.copy())
    with pytest.raises(ValueError, match=match):
        ukf.reset_parameters(theta, P_theta=P)
    np.testing.assert_array_equal(ukf.x_filter, before[0])
    np.testing.assert_array_equal(ukf.P_filter, before[1])


def test_inflation_scales_the_parameter_spread_and_keeps_correlations():
    U = excitation(200)
    poses, Y = truth_run(U, [TRUTH] * 200)
    ukf = make_ukf(theta0=[12.0, 5.0, 5.0, 7.0])
    run(ukf, U, poses, Y)
    P = ukf.P_filter.copy()
    ukf.inflate_parameters(9.0)
    Q = ukf.P_filter
    np.testing.assert_allclose(Q[6:, 6:], 9.0 * P[6:, 6:], rtol=1e-12)
    np.testing.assert_allclose(Q[:6, 6:], 3.0 * P[:6, 6:], rtol=1e-12)
    np.testing.assert_array_equal(Q[:6, :6], P[:6, :6])
    for bad in (0.5, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="factor"):
            ukf.inflate_parameters(bad)
    np.testing.assert_array_equal(ukf.P_filter, Q)


# --- unannounced changes --------------------------------------------------------------------


def jump_run(jump_step=600, steps=1500, detector=None, seed=1):
    new = np.array([14.0, 7.0, 7.0, 14.0])
    thetas = [TRUTH if k < jump_step else new for k in range(steps)]
    U = excitation(steps, seed=seed)
    poses, Y = truth_run(U, thetas, seed=seed)
    ukf = make_ukf(theta0=[12.0, 5.0, 5.0, 7.0], detector=detector)
    std = run(ukf, U, poses, Y)
    return ukf, std, new


def test_a_mass_and_inertia_jump_is_detected_quickly_and_relearned():
    ukf, std, new = jump_run(detector=fimrs.ChangeDetector())
    events = ukf.events
    after = [e for e in events if e["update"] >= 600]
    assert after, events
    first = after[0]
    delay = (first["update"] - 599) * DT
    assert delay <= 2.0, first
    assert first["test"] in ("glr", "nis") and first["statistic"] > first["threshold"]
    if first["test"] == "glr":
        # The jump estimate of the strongly excited mass is about right (log coordinates).
        assert first["jump"][0] == pytest.approx(np.log(14.0 / 9.7), rel=0.3), first
    # No alarm before the jump once the prior is learnt (the first 60 s).
    assert all(e["update"] < 100 or e["update"] >= 600 for e in events), events
    # The covariance re-opened, and the filter learnt the new parameters with honest σ.
    k = first["update"]
    assert std[k, 0] > 3 * std[k - 1, 0]
    err = ukf.theta - new
    assert np.all(np.abs(err) / new < 0.02), ukf.theta
    assert np.all(np.abs(err) < 3 * ukf.theta_std + 1e-12), (err, ukf.theta_std)


def test_without_detection_the_same_jump_leaves_an_overconfident_estimate():
    ukf, _, new = jump_run(detector=None)
    z = np.abs(ukf.theta - new) / ukf.theta_std
    assert z.max() > 10, z


def test_no_false_alarm_in_an_hour_without_change():
    steps = 36_000
    U = excitation(steps, seed=5)
    poses, Y = truth_run(U, [TRUTH] * steps, seed=5)
    ukf = make_ukf(detector=fimrs.ChangeDetector())
    ukf.batch_filter(U, poses, Y, DT)
    # Mean at most one per 36000 measurements: one hour at 10 Hz. Allow the first few
    # seconds (the filter's own learning transient from its prior).
    late = [e for e in ukf.events if e["update"] > 100]
    assert len(late) <= 1, ukf.events


def test_an_outlier_is_gated_and_raises_no_alarm():
    steps = 400
    U = excitation(steps, seed=2)
    poses, Y = truth_run(U, [TRUTH] * steps, seed=2)
    Y[300, 2] += 100 * SIGMA
    ukf = make_ukf(detector=fimrs.ChangeDetector())
    ukf.batch_filter(U, poses, Y, DT)
    assert ukf.n_gated >= 1
    assert [e for e in ukf.events if e["update"] > 100] == []


def test_the_detector_state_follows_the_statistics():
    ukf, _, _ = jump_run(steps=700, detector=fimrs.ChangeDetector())
    s = ukf.detector_state
    assert s["glr"] >= 0 and np.isfinite(s["glr_threshold"])
    assert set(s) == {"glr", "glr_threshold", "nis_sum", "nis_threshold", "holdoff"}


def test_a_change_the_gate_rejects_is_detected_from_the_run_of_rejections():
    """A jump so large that the gate rejects the measurements after it: the rejections
    enter the NIS window (capped at the gate's threshold) and raise it before the filter
    would re-acquire; the filter then re-filters the rejected measurements."""
    steps, jump = 900, 600
    new = np.array([20.0, 7.0, 7.0, 10.0])
    thetas = [TRUTH if k < jump else new for k in range(steps)]
    U = excitation(steps, seed=3, force=3.0)
    poses, Y = truth_run(U, thetas, seed=3)
    ukf = make_ukf(detector=fimrs.ChangeDetector())
    std = run(ukf, U, poses, Y)
    after = [e for e in ukf.events if e["update"] >= jump]
    assert after and (after[0]["update"] - jump + 1) * DT <= 1.0, ukf.events
    assert ukf.n_gated >= 3 and ukf.n_updates == steps
    k = after[0]["update"]
    assert std[k, 0] > 3 * std[k - 1, 0]
    assert abs(ukf.theta[0] - new[0]) / new[0] < 0.02, ukf.theta


def test_the_replay_uses_the_measurements_since_the_onset():
    """Re-filtering from the onset: shortly after the alarm the estimate has already used
    the measurements between the jump and its detection."""
    ukf, _, new = jump_run(steps=650, detector=fimrs.ChangeDetector())
    assert ukf.n_updates == 650
    assert abs(ukf.theta[0] - new[0]) / new[0] < 0.05, ukf.theta
