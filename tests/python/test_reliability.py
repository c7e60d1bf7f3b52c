"""Faults the core must survive: gross outliers, wide priors, overflow, pickling, Ctrl-C.

Each test is the reproduction of a failure that used to corrupt the filter or reach the
user as a misleading error, now passing.
"""

from __future__ import annotations

import pickle
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from scipy.stats import chi2

import fimrs

MODEL = fimrs.RigidBody6()
TRUTH = np.array([9.7, 7.0, 7.0, 10.0])
SIGMA = 0.005
R = SIGMA**2 * np.eye(6)
U = np.array([0.5, -0.2, 0.1, 0.2, 0.1, -0.15])


def excited_filter(steps: int = 5, **kwargs):
    """A filter after `steps` normal measurements of a tumbling body, and the truth state."""
    ukf = fimrs.UKF(MODEL, [12.0, 5.0, 5.0, 7.0], 9.0 * np.eye(4), R=R, **kwargs)
    x = np.r_[np.zeros(6), 1.0, 0.01, 0, 0, 0.02, 0.01, 0]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        pose = x[MODEL.pose_indices]
        x = MODEL.step(x, U, TRUTH, 0.1)
        ukf.predict(U, 0.1, pose)
        ukf.update(x[MODEL.measured] + SIGMA * rng.standard_normal(6))
    return ukf, x


def snapshot(ukf):
    return ukf.x_filter.copy(), ukf.P_filter.copy(), ukf.n_updates, ukf.n_gated


# --- the estimator and gross outliers ------------------------------------------------------


def test_a_gross_outlier_is_rejected_by_default_and_changes_nothing():
    ukf, x = excited_filter()
    before = snapshot(ukf)
    assert ukf.update(np.full(6, 50.0)) is False
    assert ukf.gated and ukf.n_gated == 1
    np.testing.assert_array_equal(ukf.x_filter, before[0])
    np.testing.assert_array_equal(ukf.P_filter, before[1])
    # and the filter goes on as if the glitch had never arrived
    ukf.predict(U, 0.1, x[MODEL.pose_indices])
    assert np.all(ukf.theta > 0) and np.all(ukf.theta_std > 0)


def test_without_a_gate_a_wrecking_update_is_refused_and_the_filter_is_unchanged():
    ukf, x = excited_filter(gate=None)
    before = snapshot(ukf)
    with pytest.raises(fimrs.NumericalError, match="factor of"):
        ukf.update(np.full(6, 50.0))
    after = snapshot(ukf)
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])
    ukf.predict(U, 0.1, x[MODEL.pose_indices])  # still operational


def test_a_nan_measurement_is_a_clear_error_that_leaves_the_filter_unchanged():
    ukf, _ = excited_filter()
    before = snapshot(ukf)
    with pytest.raises(fimrs.FimrsError, match=r"y must be finite, got NaN at index 2"):
        ukf.update(np.array([0.0, 0.0, np.nan, 0.0, 0.0, 0.0]))
    assert snapshot(ukf)[:2][0].tolist() == before[0].tolist()


def test_reacquisition_recovers_from_a_wrong_initial_velocity():
    """A filter started at rest while the body moves at 0.2 m/s: the gate would reject every
    measurement forever; after `reacquire` rejections the filter trusts the sensor."""
    ukf = fimrs.UKF(MODEL, [12.0, 5.0, 5.0, 7.0], 9.0 * np.eye(4), R=R)
    assert ukf.reacquire == 10
    x = np.r_[np.zeros(6), 1.0, 0.2, 0, 0, 0, 0, 0]
    for _ in range(30):
        pose = x[MODEL.pose_indices]
        x = MODEL.step(x, np.zeros(6), TRUTH, 0.1)
        ukf.predict(np.zeros(6), 0.1, pose)
        ukf.update(x[MODEL.measured])
    assert ukf.n_reacquired == 1 and ukf.n_gated == 9
    assert ukf.x[0] == pytest.approx(0.2, abs=1e-3)
    np.testing.assert_allclose(ukf.theta, [12.0, 5.0, 5.0, 7.0], rtol=0.05)
    never = fimrs.UKF(MODEL, [12.0, 5.0, 5.0, 7.0], 9.0 * np.eye(4), R=R, reacquire=None)
    assert never.reacquire is None


def test_consistency_monitor_flags_a_noise_five_times_larger_than_R():
    rng = np.random.default_rng(3)

    def run(noise):
        ukf = fimrs.UKF(MODEL, TRUTH, 0.01 * np.eye(4), R=R, nis_window=100)
        x = np.r_[np.zeros(6), 1.0, np.zeros(6)]
        for _ in range(300):
            pose = x[MODEL.pose_indices]
            x = MODEL.step(x, 0.05 * U, TRUTH, 0.1)
            ukf.predict(0.05 * U, 0.1, pose)
            ukf.update(x[MODEL.measured] + noise * rng.standard_normal(6))
        return ukf.consistency()

    good = run(SIGMA)
    assert good["consistent"], good
    assert good["count"] == 100 and good["nis_expected"] == 6.0
    assert 4.5 < good["nis_mean"] < 7.5
    assert good["gated_expected"] == pytest.approx(1e-4)
    bad = run(5 * SIGMA)
    assert not bad["consistent"], bad
    assert bad["gated_fraction"] > 0.5 and bad["gated_p_value"] < 1e-10


def test_the_gate_threshold_is_the_chi_square_quantile():
    ukf = fimrs.UKF(MODEL, TRUTH, np.eye(4), R=R)
    assert ukf.gate == 0.9999
    assert ukf.gate_threshold == pytest.approx(chi2.ppf(0.9999, 6), rel=1e-10)


@pytest.mark.parametrize("sd", [30.0, 100.0])
def test_wide_priors_start_and_learn(sd):
    """theta_std0 = 30 or 100 used to lose positive definiteness at the first predict."""
    theta0 = np.array([12.0, 5.0, 5.0, 7.0])
    ukf = fimrs.UKF(MODEL, theta0, sd**2 * np.eye(4), R=R, velocity0=np.zeros(6))
    np.testing.assert_allclose(ukf.theta, theta0, rtol=1e-13)
    np.testing.assert_allclose(ukf.P_theta, sd**2 * np.eye(4), rtol=1e-10, atol=1e-9 * sd**2)
    x = np.r_[np.zeros(6), 1.0, np.zeros(6)]
    u = np.array([0.5, 0.0, 0.0, 0.2, 0.1, 0.3])
    rng = np.random.default_rng(1)
    for k in range(600):
        uk = u * np.sign(np.sin(0.05 * k + np.arange(6)))
        pose = x[MODEL.pose_indices]
        x = MODEL.step(x, uk, TRUTH, 0.1)
        ukf.predict(uk, 0.1, pose)
        ukf.update(x[MODEL.measured] + SIGMA * rng.standard_normal(6))
    np.testing.assert_allclose(ukf.theta, TRUTH, rtol=0.03)
    assert np.all(ukf.theta_std < 0.05 * TRUTH)


# --- clear errors ------------------------------------------------------------------------------


X0 = np.r_[np.zeros(6), 1.0, np.zeros(6)]


def test_f_with_overflowing_rates_raises_like_step():
    x = X0.copy()
    x[10:12] = 1e200
    with pytest.raises(fimrs.NumericalError, match=r"xdot\[12\] \(wz\) is NaN"):
        MODEL.f(x, np.zeros(6), TRUTH)
    with pytest.raises(fimrs.NumericalError, match="non-finite"):
        MODEL.step(x, np.zeros(6), TRUTH, 0.1)


def test_info_cost_of_an_overflowed_propagation_says_so():
    U = np.full((10, 6), 1e150)
    with pytest.raises(fimrs.NumericalError, match="sensitivities became non-finite at node"):
        fimrs.info_cost(MODEL, X0, U, TRUTH, 1.0, R, np.eye(4))


def test_info_cost_with_a_tiny_prior_and_no_excitation_raises_instead_of_a_nan_gradient():
    with pytest.raises(fimrs.NumericalError, match=r"dJ/dU\[0, 0\] is NaN"):
        fimrs.info_cost(MODEL, X0, np.zeros((10, 6)), TRUTH, 1.0, R, 1e-300 * np.eye(4))


@pytest.mark.parametrize("bad", [-1, 0, 2.5, "3", True])
def test_a_bad_substep_count_names_the_argument(bad):
    with pytest.raises(fimrs.FimrsError, match="substeps: expected an integer >= 1"):
        MODEL.step(X0, np.zeros(6), TRUTH, 0.1, substeps=bad)
    with pytest.raises(fimrs.FimrsError, match="substeps: expected an integer >= 1"):
        fimrs.UKF(MODEL, TRUTH, np.eye(4), R=R, substeps=bad)


def test_bad_filter_options_name_the_argument():
    with pytest.raises(fimrs.FimrsError, match="reacquire: expected an integer >= 1, got 0"):
        fimrs.UKF(MODEL, TRUTH, np.eye(4), R=R, reacquire=0)
    with pytest.raises(fimrs.FimrsError, match="nis_window: expected an integer >= 1, got 0"):
        fimrs.UKF(MODEL, TRUTH, np.eye(4), R=R, nis_window=0)


# --- exceptions cross process boundaries ----------------------------------------------------


@pytest.mark.parametrize("cls", [fimrs.FimrsError, fimrs.NumericalError])
def test_core_exceptions_pickle(cls):
    err = pickle.loads(pickle.dumps(cls("what: expected this, got that")))
    assert type(err) is cls and str(err) == "what: expected this, got that"


def test_a_raised_core_error_pickles_with_its_message():
    try:
        MODEL.step(X0, np.zeros(6), -TRUTH, 0.1)
    except fimrs.FimrsError as e:
        err = pickle.loads(pickle.dumps(e))
    assert type(err) is fimrs.FimrsError and "strictly positive" in str(err)


# --- Ctrl-C stops long Rust calls --------------------------------------------------------------

LONG_CALLS = {
    "step": "m.step(x0, np.zeros(6), th, 1.0, substeps=2**33)",
    "propagate": "m.propagate(x0, np.zeros((3_000_000, 6)), th, 0.01, substeps=40)",
    "batch_filter": (
        "k = 300_000; ukf = fimrs.UKF(m, th, np.eye(4), R=np.eye(6), substeps=200); "
        "ukf.batch_filter(np.zeros((k, 6)), np.tile(x0[:7], (k, 1)), np.zeros((k, 6)), 0.1)"
    ),
}


@pytest.mark.parametrize("name", sorted(LONG_CALLS))
def test_ctrl_c_stops_a_long_rust_call(name):
    code = textwrap.dedent(
        f"""
        import sys, numpy as np, fimrs
        m = fimrs.RigidBody6(); th = np.array([9.7, 7.0, 7.0, 10.0])
        x0 = np.r_[np.zeros(6), 1.0, np.zeros(6)]
        print("ready", flush=True)
        try:
            {LONG_CALLS[name]}
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            sys.exit(3)
        print("finished", flush=True)
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(1.5)  # well inside the call (each takes minutes)
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"{name} ignored Ctrl-C")
    assert proc.returncode == 3, (out, err)
    assert "interrupted" in out


def test_python_level_numbers_name_the_argument_and_its_type():
    kw = dict(
        horizon=5,
        Q=np.ones(12),
        R=0.1 * np.ones(6),
        u_min=-1,
        u_max=1,
        Sigma=R,
        gamma=0.0,
    )
    with pytest.raises(fimrs.FimrsError, match=r"dt: expected a real number, got '1.0' \(str\)"):
        fimrs.NMPC(MODEL, dt="1.0", **kw)
    with pytest.raises(fimrs.FimrsError, match=r"measurements_per_step: expected a real"):
        fimrs.NMPC(MODEL, dt=1.0, measurements_per_step="x", **kw)
    with pytest.raises(fimrs.FimrsError, match=r"gamma: expected a number or a callable"):
        fimrs.NMPC(MODEL, dt=1.0, **{**kw, "gamma": "0.5"})


@pytest.mark.parametrize("sd", [30.0, 100.0])
def test_a_scenario_with_a_wide_prior_runs(sd):
    sc = fimrs.load_scenario("paper-6dof").updated(
        {"t_final": 20.0, "estimator": {"theta_std0": [sd] * 4}}
    )
    r = fimrs.simulate(sc, seed=0)
    assert np.all(np.isfinite(r.theta_hat)) and np.all(r.theta_hat > 0)
    np.testing.assert_allclose(r.theta_std[0], sd, rtol=1e-9)
    assert r.theta_std[-1][0] < 0.1 * sd
