"""The planner's and the filter's scenario keys: each is validated with a clear error and
reaches the planner or the filter that :mod:`fimrs.sim` builds."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import fimrs
from fimrs.scenario import Scenario, ScenarioError, load_scenario
from fimrs.sim import build_estimator, build_planner


def _planar(changes: dict[str, Any]) -> Scenario:
    return load_scenario("paper-3dof").updated(changes)


# ---------------------------------------------------------------------------- keep_out
def test_keep_out_reaches_the_planner() -> None:
    sc = _planar({"planner": {"keep_out": [{"center": [0.5, -0.1], "radius": 0.15}]}})
    (ko,) = build_planner(sc).problem.keep_out
    assert np.allclose(ko.center, [0.5, -0.1]) and ko.radius == 0.15
    assert build_planner(sc, planner="ipopt").problem.keep_out[0].radius == 0.15
    assert Scenario.from_dict(sc.to_dict()) == sc  # round trip


def test_keep_out_plan_stays_outside() -> None:
    sc = _planar(
        {"planner": {"horizon": 10, "keep_out": [{"center": [0.5, -0.25], "radius": 0.1}]}}
    )
    plan = build_planner(sc, planner="sqp").solve(sc.x0, np.array([9.7, 10.0]), np.eye(2), t=0.0)
    d = np.linalg.norm(plan.x[1:, :2] - [0.5, -0.25], axis=1)
    assert plan.violation < 1e-6 and d.min() >= 0.1 - 1e-6


@pytest.mark.parametrize(
    ("keep_out", "match"),
    [
        ({"center": [0.5, 0.5]}, r"\[planner.keep_out\[0\]\].radius: missing required key"),
        ({"center": [0.5], "radius": 0.1}, r"keep_out\[0\]\].center: expected 2 numbers, got 1"),
        ({"center": [0.5, 0.5], "radius": -1}, r"radius: expected a positive number, got -1"),
        ({"center": [0.5, 0.5], "radius": 1, "r": 2}, r"\].r: unknown key"),
        ({"center": [1.0, -0.5], "radius": 0.1}, r"does not contain the start"),
        ({"center": [0.0, 0.0], "radius": 0.1}, r"does not contain the goal"),
        (3, r"expected a table"),
    ],
)
def test_keep_out_is_validated(keep_out: Any, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        _planar({"planner": {"keep_out": [keep_out]}})


def test_keep_out_must_not_contain_a_goal_event() -> None:
    with pytest.raises(ScenarioError, match="the goal of the event at 5 s"):
        _planar(
            {
                "planner": {"keep_out": [{"center": [0.5, 0.5], "radius": 0.1}]},
                "events": [{"t": 5.0, "kind": "goal", "position": [0.5, 0.55]}],
            }
        )


def test_keep_out_must_be_an_array() -> None:
    with pytest.raises(ScenarioError, match=r"\[planner\].keep_out: expected an array"):
        _planar({"planner": {"keep_out": {"center": [0.5, 0.5], "radius": 0.1}}})


# ---------------------------------------------------------------------------- time, excitation
def test_time_limit_and_excitation_reach_the_planner() -> None:
    nmpc = build_planner(_planar({"planner": {"time_limit": 0.25, "excitation": 0.05}}))
    assert nmpc.time_limit == 0.25 and nmpc.excitation == 0.05
    default = build_planner(load_scenario("paper-3dof"))
    assert default.time_limit is None and default.excitation == 0.1


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("time_limit", 0, r"\[planner\].time_limit: expected a positive number, got 0"),
        ("time_limit", "1s", r"time_limit: expected a number, got '1s'"),
        ("excitation", -0.1, r"\[planner\].excitation: expected a non-negative number"),
    ],
)
def test_time_limit_and_excitation_are_validated(key: str, value: Any, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        _planar({"planner": {key: value}})


def test_excitation_zero_disables_the_probe() -> None:
    """With the probe off the planner never torques a channel the goal does not drive."""
    sc = _planar({"planner": {"horizon": 10, "excitation": 0.0}})
    plan = build_planner(sc, planner="sqp").solve(sc.x0, np.array([12.0, 13.0]), np.eye(2), t=0.0)
    assert np.all(plan.u[:, 2] == 0.0)
    sc = _planar({"planner": {"horizon": 10}})
    plan = build_planner(sc, planner="sqp").solve(sc.x0, np.array([12.0, 13.0]), np.eye(2), t=0.0)
    assert np.any(plan.u[:, 2] != 0.0)


# ---------------------------------------------------------------------------- info_scale
def test_vector_info_scale_reaches_the_planner() -> None:
    nmpc = build_planner(_planar({"planner": {"info_scale": [10.0, 5.0]}}))
    assert np.array_equal(nmpc.problem.info_scale, [10.0, 5.0])
    assert build_planner(_planar({"planner": {"info_scale": "none"}})).problem.info_scale is None
    with pytest.raises(ScenarioError, match=r"info_scale: expected 2 numbers, got 3"):
        _planar({"planner": {"info_scale": [1.0, 2.0, 3.0]}})
    with pytest.raises(ScenarioError, match=r"info_scale: expected positive numbers"):
        _planar({"planner": {"info_scale": [1.0, 0.0]}})


# ---------------------------------------------------------------------------- innovation gate
def test_gate_reacquire_and_window_reach_the_filter() -> None:
    ukf = build_estimator(_planar({"estimator": {"gate": 0.99, "reacquire": 3, "nis_window": 20}}))
    assert ukf.gate == 0.99 and ukf.reacquire == 3 and ukf.nis_window == 20
    default = build_estimator(load_scenario("paper-3dof"))
    assert default.gate == 0.9999 and default.reacquire == 10 and default.nis_window == 100


def test_gate_false_turns_the_gate_off_and_round_trips() -> None:
    sc = _planar({"estimator": {"gate": False, "reacquire": False}})
    assert sc.estimator.gate is None and sc.estimator.reacquire is None
    ukf = build_estimator(sc)
    assert ukf.gate is None and ukf.reacquire is None
    assert Scenario.from_dict(sc.to_dict()) == sc
    # a gross outlier is used by a filter without a gate
    ukf.predict(np.zeros(3), 0.1, sc.x0[list(ukf.model.pose_indices)])
    assert ukf.update(np.full(3, 100.0)) is True


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("gate", 1.0, r"\[estimator\].gate: expected a probability in \(0, 1\), or false, got 1.0"),
        ("gate", True, r"gate: expected a probability in \(0, 1\), or false, got True"),
        ("reacquire", 0, r"\[estimator\].reacquire: expected an integer >= 1, or false, got 0"),
        ("nis_window", 0, r"\[estimator\].nis_window: expected an integer >= 1, got 0"),
    ],
)
def test_gate_keys_are_validated(key: str, value: Any, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        _planar({"estimator": {key: value}})


# ---------------------------------------------------------------------------- truth noise
def test_truth_noise_is_the_sensors_and_the_filter_keeps_its_own() -> None:
    sc = _planar(
        {
            "t_final": 10.0,
            "planner": {"horizon": 5},
            "truth": {"velocity_noise_std": 0.02, "angular_velocity_noise_std": 0.01},
        }
    )
    assert np.allclose(np.sqrt(np.diag(sc.truth_Sigma)), [0.02, 0.02, 0.01])
    assert np.allclose(np.sqrt(np.diag(sc.Sigma)), [0.005] * 3)
    assert np.allclose(build_estimator(sc).R, sc.Sigma)
    assert np.allclose(build_planner(sc).problem.Sigma, sc.Sigma)
    r = fimrs.simulate(sc, seed=0)
    noise = r.y - r.x[1:, list(r.scenario.model.describe().measured)]
    assert np.allclose(noise.std(axis=0), [0.02, 0.02, 0.01], rtol=0.25)  # 100 samples
    # the filter sees noise 4x its R: its mean NIS says so
    assert r.metrics["estimator"]["nis_mean_accepted"] > 2 * 3


def test_truth_noise_defaults_to_the_estimators() -> None:
    sc = load_scenario("paper-3dof")
    assert sc.truth.velocity_noise_std is None
    assert np.array_equal(sc.truth_Sigma, sc.Sigma)


def test_truth_noise_is_validated() -> None:
    with pytest.raises(ScenarioError, match=r"\[truth\].velocity_noise_std: expected a standard"):
        _planar({"truth": {"velocity_noise_std": 1e9}})
    with pytest.raises(ScenarioError, match=r"\[truth\].angular_velocity_noise_std: expected a"):
        _planar({"truth": {"angular_velocity_noise_std": -1.0}})


# ---------------------------------------------------------------------------- claims
def test_weak_parameter_is_validated() -> None:
    assert _planar({"claims": {"weak_parameter": "m"}}).claims.weak_parameter == "m"
    with pytest.raises(ScenarioError, match=r"\[claims\].weak_parameter: expected one of m, Izz"):
        _planar({"claims": {"weak_parameter": "Ixx"}})
