"""Fault injection in the closed loop: each fault's documented outcome (README, "Faults and
what fimrs does") on the shipped paper-6dof scenario with the default settings."""

from __future__ import annotations

import numpy as np
import pytest

import fimrs
from fimrs.faults import (
    Dropouts,
    NaNMeasurement,
    NoiseScale,
    Outlier,
    Outliers,
    StuckThruster,
)

TRUTH = np.array([9.7, 7.0, 7.0, 10.0])


def final(result) -> np.ndarray:
    return result.theta_hat[-1]


@pytest.fixture(scope="module")
def scenario():
    return fimrs.load_scenario("paper-6dof")


@pytest.fixture(scope="module")
def clean(scenario):
    return fimrs.simulate(scenario, seed=0)


def test_the_clean_run_is_consistent_and_warns_of_nothing(clean):
    health = clean.metrics["estimator"]
    assert health["gated"] <= 1 and health["dropped"] == 0
    assert 0.8 * 6 < health["nis_mean_accepted"] < 1.2 * 6
    assert clean.metrics["warnings"] == []
    assert clean.gated.shape == clean.dropped.shape == clean.nis.shape


@pytest.mark.parametrize("t", [0.5, 37.3, 80.0])
@pytest.mark.parametrize(
    "glitch",
    [dict(magnitude=100.0), dict(magnitude=200.0, channels=[0]), dict(magnitude=1e4)],
    ids=["100-sigma-all-channels", "1-m-per-s-on-vx", "50-m-per-s-all-channels"],
)
def test_a_single_gross_outlier_changes_the_final_estimates_by_less_than_1pct(
    scenario, clean, t, glitch
):
    r = fimrs.simulate(scenario, seed=0, faults=[Outlier(t=t, **glitch)])
    assert r.metrics["estimator"]["gated"] >= 1
    np.testing.assert_allclose(final(r), final(clean), rtol=0.01)
    assert r.metrics["final_attitude_error_deg"] < 0.1


def test_one_in_fifty_outliers_of_1000_sigma_leave_every_parameter_within_2pct(scenario):
    r = fimrs.simulate(scenario, seed=0, faults=[Outliers(rate=1 / 50, magnitude=1000.0)])
    health = r.metrics["estimator"]
    assert 0.01 < health["gated_fraction"] < 0.03
    np.testing.assert_allclose(final(r), TRUTH, rtol=0.02)
    assert any("failed the innovation gate" in w for w in r.metrics["warnings"])


def test_a_nan_measurement_is_skipped_and_the_run_goes_on(scenario, clean):
    r = fimrs.simulate(scenario, seed=0, faults=[NaNMeasurement(t=3.0)])
    assert r.metrics["estimator"]["dropped"] == 1 and r.dropped.sum() == 1
    assert r.t[-1] == pytest.approx(clean.t[-1])
    np.testing.assert_allclose(final(r), final(clean), rtol=0.01)
    assert any("not finite" in w for w in r.metrics["warnings"])


def test_ten_percent_dropouts_still_learn_the_parameters(scenario):
    r = fimrs.simulate(scenario, seed=0, faults=[Dropouts(rate=0.1)])
    assert 70 < r.metrics["estimator"]["dropped"] < 130
    np.testing.assert_allclose(final(r), TRUTH, rtol=0.02)
    assert r.metrics["final_attitude_error_deg"] < 0.1


def test_a_noise_five_times_r_is_reported(scenario):
    r = fimrs.simulate(scenario, seed=0, faults=[NoiseScale(5.0)])
    health = r.metrics["estimator"]
    assert health["gated_fraction"] > 0.5
    assert health["nis_mean_accepted"] > 2 * 6
    assert health["inconsistent_fraction"] > 0.5
    text = " ".join(r.metrics["warnings"])
    assert "larger than the filter's R" in text and "failed the innovation gate" in text
    assert np.all(np.isfinite(final(r))) and np.all(final(r) > 0)


def test_a_stuck_torque_biases_izz_but_the_robot_still_reaches_its_goal(scenario):
    """τz stuck at zero while the planner and the estimator believe it is applied: a model
    error the velocity residuals cannot tell from inertia. The documented outcome: Izz absorbs
    it (biased by tens of percent, not flagged), mass stays right, the goal is reached. Yaw
    has no torque once the rates have died out, so the final attitude error is what the
    transient leaves (0.006° or 0.18° depending on how the real-time steps start)."""
    r = fimrs.simulate(scenario, seed=0, faults=[StuckThruster(input=5, value=0.0)])
    np.testing.assert_array_equal(r.u_applied[:, 5], 0.0)
    assert np.any(r.u[:, 5] != 0.0)
    err = np.abs(final(r) / TRUTH - 1)
    assert err[0] < 0.02 and err[3] > 0.1
    assert r.metrics["final_attitude_error_deg"] < 0.5
    assert r.metrics["final_position_error_m"] < 0.01


def test_fault_arguments_are_checked(scenario):
    with pytest.raises(fimrs.FimrsError, match=r"StuckThruster.input: expected an input index"):
        fimrs.simulate(scenario, faults=[StuckThruster(input=6)])
    with pytest.raises(fimrs.FimrsError, match=r"Outliers.rate: expected a probability"):
        Outliers(rate=2.0)
    with pytest.raises(fimrs.FimrsError, match=r"faults: expected fimrs.faults.Fault"):
        fimrs.simulate(scenario, faults=["outlier"])


def test_health_warnings_name_what_went_wrong():
    from fimrs.metrics import estimator_health, health_warnings

    n = 1000
    ok = estimator_health(
        nis=np.full(n, 6.0),
        gated=np.zeros(n, bool),
        dropped=np.zeros(n, bool),
        consistent=np.ones(100, bool),
        ny=6,
    )
    assert health_warnings(ok) == []
    gated = np.zeros(n, bool)
    gated[::10] = True
    bad = estimator_health(
        nis=np.full(n, 0.2),
        gated=gated,
        dropped=np.arange(n) == 3,
        consistent=np.arange(100) > 50,
        ny=6,
    )
    assert bad["gated"] == 100 and bad["dropped"] == 1
    assert bad["inconsistent_fraction"] == pytest.approx(0.51)
    text = "\n".join(health_warnings(bad))
    assert "10.0% of the measurements failed the innovation gate" in text
    assert "smaller than the filter's R" in text
    assert "failed before 51% of the plans" in text
    assert "1 measurement(s) were not finite" in text


def test_compare_reports_carry_the_runs_warnings():
    from fimrs.cli import _warnings_section

    assert _warnings_section({"a": {"warnings": []}}) == []
    lines = _warnings_section({"a": {"warnings": ["estimator: x"]}, "b": {}})
    assert lines[0] == "## Warnings" and "- a: estimator: x" in lines
