"""Parameter changes in scenarios and the loop: ``[estimator.detector]``, ``[metrics]`` and
``[claims]``; detections and the detector's statistics recorded and saved; the metrics of a
change on synthetic results; the payload-grasp scenario and its comparison.

Until this build has the full inertial model (``RigidBody6(inertia="full")``) the loop
tests run the principal-layout twin of payload-grasp (``data/payload-grasp-principal.toml``:
a payload on the body origin with a diagonal inertia tensor)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import fimrs
from fimrs.change_metrics import change_metrics, change_samples, parameter_tolerances
from fimrs.cli import main
from fimrs.compare_changes import CHANGE_FIGURES, CHANGE_RUNS, change_variant
from fimrs.scenario import (
    ClaimsSpec,
    DetectorSpec,
    ScenarioError,
    ToleranceSpec,
    list_scenarios,
    scenario_path,
    tomllib,
)
from fimrs.sim import SimResult, simulate

TWIN = Path(__file__).parent / "data" / "payload-grasp-principal.toml"
#: The twin shortened: the grasp (and the new goal) at 10 s, 15 s after it.
SHORT = {"t_final": 25.0, "planner": {"horizon": 20}}


def _has_full_model() -> bool:
    try:
        fimrs.RigidBody6(inertia="full")
    except TypeError:
        return False
    return True


def twin(**changes) -> fimrs.Scenario:
    sc = fimrs.load_scenario(TWIN)
    events = sc.to_dict()["events"]
    for e in events:
        e["t"] = 10.0
    return sc.updated({**SHORT, "events": events, **changes})


@pytest.fixture(scope="module")
def detected() -> SimResult:
    return simulate(twin(), seed=2)


# --------------------------------------------------------------------------- scenario keys


def _with(section: str, table: dict) -> fimrs.Scenario:
    """The short twin with the table replaced (not merged into the twin's own)."""
    d = twin().to_dict()
    if section == "detector":
        d["estimator"]["detector"] = table
    else:
        d[section] = table
    return fimrs.Scenario.from_dict(d)


@pytest.mark.parametrize(
    ("section", "table", "message"),
    [
        ("detector", {"rate": 1.0}, r"\[estimator\.detector\]: unknown key 'rate'"),
        (
            "detector",
            {"false_alarm_interval": 100.0, "false_alarm_per_hour": 1.0},
            r"\[estimator\.detector\]\.false_alarm_per_hour: expected at most one of",
        ),
        (
            "detector",
            {"false_alarm_interval": 0.5},
            r"\[estimator\.detector\]\.false_alarm_interval: expected at most one false alarm",
        ),
        (
            "detector",
            {"false_alarm_per_hour": 0.0},
            r"\.false_alarm_per_hour: expected a positive number, got 0",
        ),
        (
            "detector",
            {"false_alarm_per_hour": 72000.0},
            r"\.false_alarm_per_hour: expected at most one false alarm per measurement",
        ),
        ("detector", {"window": 1}, r"\[estimator\.detector\]\.window: expected an integer >= 2"),
        (
            "detector",
            {"window": 20, "channels": 30},
            r"\.channels: expected at most window = 20 channels, got 30",
        ),
        ("detector", {"holdoff": -1}, r"\.holdoff: expected an integer >= 0, got -1"),
        ("detector", {"holdoff": 2.5}, r"\.holdoff: expected an integer >= 0, got 2\.5"),
        ("metrics", {"mass_tol": 0.1}, r"\[metrics\]: unknown key 'mass_tol' \(allowed: mass_rel"),
        ("metrics", {"com_tol": -0.01}, r"\[metrics\]\.com_tol: expected a positive number"),
        ("metrics", {"sigma_tol": "3"}, r"\[metrics\]\.sigma_tol: expected a number, got '3'"),
        ("claims", {"delay": 2.0}, r"\[claims\]: unknown key 'delay'"),
        ("claims", {"false_alarms": -1}, r"\[claims\]\.false_alarms: expected an integer >= 0"),
        ("claims", {"nees": 0.0}, r"\[claims\]\.nees: expected a positive number"),
    ],
)
def test_bad_change_keys_are_clear_errors(section: str, table: dict, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        _with(section, table)


def test_detector_rate_per_hour_or_in_measurements_and_round_trip() -> None:
    sc = _with("detector", {"false_alarm_per_hour": 2.0, "holdoff": 0})
    assert sc.estimator.detector == DetectorSpec(18000.0, 50, 10, 0)  # 3600 * 10 Hz / 2
    assert fimrs.Scenario.from_dict(sc.to_dict()) == sc
    d = sc.to_dict()["estimator"]["detector"]
    assert d == {"false_alarm_interval": 18000.0, "window": 50, "channels": 10, "holdoff": 0}
    plain = fimrs.load_scenario("astrobee")
    assert plain.estimator.detector is None and "detector" not in plain.to_dict()["estimator"]
    assert plain.metrics == ToleranceSpec() and plain.claims == ClaimsSpec()
    det = sc.estimator.detector.build()
    assert (det.false_alarm_interval, det.window, det.channels, det.holdoff) == (
        18000.0,
        50,
        10,
        0,
    )


def test_the_twin_shares_every_value_with_the_shipped_scenario() -> None:
    full = tomllib.loads(scenario_path("payload-grasp").read_text(encoding="utf-8"))
    pr = tomllib.loads(TWIN.read_text(encoding="utf-8"))
    principal = [0, 4, 5, 6]  # m, Ixx, Iyy, Izz of the full layout
    assert full["model"].pop("inertia") == "full"
    for key in ("t_final", "model", "plant", "start", "goal", "goal_region", "metrics", "claims"):
        assert pr[key] == full[key], key
    assert pr["truth"]["theta"] == [full["truth"]["theta"][i] for i in principal]
    for key in ("theta0", "theta_std0"):
        assert pr["estimator"][key] == [full["estimator"][key][i] for i in principal], key
        del pr["estimator"][key], full["estimator"][key]
    assert pr["estimator"] == full["estimator"]
    scale = full["planner"].pop("info_scale")
    assert pr["planner"].pop("info_scale") == [scale[i] for i in principal]
    assert pr["planner"] == full["planner"]
    (g_pr, goal_pr), (g_full, goal_full) = pr["events"], full["events"]
    assert goal_pr == goal_full
    assert g_pr["mass"] == g_full["mass"] and g_pr["announced"] is g_full["announced"] is False
    assert g_pr["inertia"][:3] == [g_full["inertia"][i][i] for i in range(3)]
    assert np.linalg.norm(g_full["com"]) == pytest.approx(0.21, abs=0.01)


@pytest.mark.skipif(not _has_full_model(), reason="this build has the principal layout only")
def test_the_shipped_payload_scenario_loads() -> None:
    sc = fimrs.load_scenario("payload-grasp")
    assert sc.build_model().ntheta == 10 and sc.plant.kind == "mujoco"
    assert sc.estimator.detector == DetectorSpec(36000.0, 50, 10, 50)
    assert fimrs.Scenario.from_dict(sc.to_dict()) == sc


def test_the_shipped_payload_scenario_is_listed() -> None:
    assert "payload-grasp" in list_scenarios()


# --------------------------------------------------------------------------- the loop


def test_the_loop_records_detections_and_statistics(detected: SimResult) -> None:
    r = detected
    T = len(r.t) - 1
    assert r.glr.shape == r.glr_threshold.shape == r.nis_sum.shape == (T,)
    assert np.all(np.isfinite(r.glr)) and np.all(r.glr_threshold > 0)
    assert r.theta_cov.shape == (T + 1, 4, 4)
    np.testing.assert_allclose(np.sqrt(np.diagonal(r.theta_cov, axis1=1, axis2=2)), r.theta_std)
    assert r.detections, "the grasp is detected"
    first = r.detections[0]
    assert first["t"] == pytest.approx(r.t[first["sample"]])
    assert 10.0 < first["t"] <= 12.0
    assert first["statistic"] > first["threshold"]
    # the detection's update index counts the updates, gated ones included
    assert first["update"] == first["sample"] - 1
    c = r.metrics["changes"]
    assert c["changes"][0]["t"] == pytest.approx(10.0)
    assert c["detection_delay_max_s"] == pytest.approx(first["t"] - 10.0)
    assert c["false_alarms"] == 0 and c["recovery_time_max_s"] is not None


def test_without_detector_the_statistics_are_nan() -> None:
    r = simulate(change_variant(twin(), CHANGE_RUNS["constant θ"]), seed=2)
    assert np.all(np.isnan(r.glr)) and np.all(np.isnan(r.glr_threshold))
    assert r.detections == []
    c = r.metrics["changes"]
    assert c["detection_delay_max_s"] is None and c["recovery_time_max_s"] is None
    assert c["nees_outside_changes_per_parameter"] > 100  # overconfident after the grasp


def test_a_run_with_detections_round_trips(detected: SimResult, tmp_path: Path) -> None:
    detected.save(tmp_path / "run")
    back = SimResult.load(tmp_path / "run")
    for k in ("glr", "glr_threshold", "nis_sum", "nis_threshold", "theta_cov", "theta_truth"):
        np.testing.assert_array_equal(getattr(back, k), getattr(detected, k), err_msg=k)
    assert back.detections == detected.detections
    assert back.metrics == json.loads(json.dumps(detected.metrics))
    assert back.scenario == detected.scenario


def test_a_result_saved_before_detection_loads(detected: SimResult, tmp_path: Path) -> None:
    base = tmp_path / "old"
    np.savez_compressed(
        base.with_suffix(".npz"), **{k: getattr(detected, k) for k in SimResult._ARRAYS}
    )
    meta = {k: getattr(detected, k) for k in ("options", "status", "metrics")}
    base.with_suffix(".json").write_text(
        json.dumps({"scenario": detected.scenario.to_dict(), **meta})
    )
    with pytest.warns(UserWarning, match="older fimrs"):
        back = SimResult.load(base)
    assert back.detections == [] and back.glr.size == 0 and back.theta_cov.size == 0


# --------------------------------------------------------------------------- metrics


TOL = ToleranceSpec()


def _synthetic(
    theta_hat: np.ndarray, truth: np.ndarray, std: float = 1.0, **kw
) -> dict[str, object]:
    t = 0.1 * np.arange(len(truth))
    return change_metrics(
        t=t,
        theta_hat=theta_hat,
        theta_std=np.full_like(theta_hat, std),
        theta_truth=truth,
        names=["m", "Ixx", "Iyy", "Izz"],
        tol=TOL,
        **kw,
    )


def _jump_truth(n: int = 201, at: int = 51) -> np.ndarray:
    """10 kg, 0.2 kg m² until sample ``at`` (5.0 s), then 15 kg, 0.3 kg m²."""
    truth = np.tile([10.0, 0.2, 0.2, 0.2], (n, 1))
    truth[at:] = [15.0, 0.3, 0.3, 0.3]
    return truth


def test_change_samples_and_tolerances() -> None:
    truth = _jump_truth()
    assert change_samples(truth).tolist() == [51]
    tol = parameter_tolerances(truth[[0, -1]], ["m", "Ixx", "Iyy", "Izz"], TOL)
    np.testing.assert_allclose(tol, [[0.2, 0.01, 0.01, 0.01], [0.3, 0.015, 0.015, 0.015]])
    full = np.array([[9.0, 0.1, 0.0, 0.0, 0.2, 0.3, 0.4, 0.05, 0.0, 0.0]])
    names = ["m", "cx", "cy", "cz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz"]
    got = parameter_tolerances(full, names, TOL)[0]
    np.testing.assert_allclose(got[1:4], 0.01)
    np.testing.assert_allclose(got[4:], 0.05 * 0.4)  # the largest principal moment is Izz
    full[0, 7] = 0.3  # a large product couples Ixx and Iyy: the largest moment is theirs
    lam = np.linalg.eigvalsh([[0.2, 0.3, 0.0], [0.3, 0.3, 0.0], [0.0, 0.0, 0.4]])[-1]
    np.testing.assert_allclose(parameter_tolerances(full, names, TOL)[0, 4:], 0.05 * lam)


def test_change_metrics_known_answers() -> None:
    truth = _jump_truth()
    hat = truth.copy()
    hat[51:81] = truth[0]  # the estimate follows 3 s after the change at 5.0 s
    out = _synthetic(hat, truth, detection_times=[1.0, 6.2, 6.5, 40.0])
    (change,) = out["changes"]
    assert change["t"] == pytest.approx(5.0) and change["detected"]
    assert change["detection_delay_s"] == pytest.approx(1.2)
    assert change["recovery_time_s"] == pytest.approx(3.1)  # from sample 81, t = 8.1 s
    assert out["detection_delay_max_s"] == pytest.approx(1.2)
    assert out["recovery_time_max_s"] == pytest.approx(3.1)
    assert out["detections"] == 4 and out["false_alarms"] == 2
    assert out["false_alarm_times_s"] == [1.0, 40.0]
    assert out["within_tolerance_final"]
    # NEES with σ = 1: the squared errors over the 30 lagging samples, averaged
    nees = 30 * (25.0 + 3 * 0.01) / len(truth)
    assert out["nees_mean"] == pytest.approx(nees)
    assert out["nees_mean_per_parameter"] == pytest.approx(nees / 4)
    assert out["nees_outside_changes_per_parameter"] == pytest.approx(0.0)


def test_change_metrics_misses_and_overconfidence() -> None:
    truth = _jump_truth()
    out = _synthetic(np.tile(truth[0], (len(truth), 1)), truth, detection_times=[16.0])
    assert out["changes"][0]["detection_delay_s"] is None  # 11 s later: outside the window
    assert out["detection_delay_max_s"] is None and out["recovery_time_max_s"] is None
    assert out["false_alarms"] == 1 and not out["within_tolerance_final"]
    # right on the truth but claiming far too small a σ is not "within tolerance"
    hat = truth + np.array([0.01, 0.0, 0.0, 0.0])
    tight = _synthetic(hat, truth, std=1e-3)
    assert tight["recovery_time_max_s"] is None
    assert tight["error_over_tolerance_final"]["m"] == pytest.approx(0.01 / 0.3)
    cov = np.tile(np.diag([4.0, 1.0, 1.0, 1.0]), (len(truth), 1, 1))
    with_cov = _synthetic(hat, truth, theta_cov=cov)
    assert with_cov["nees_mean"] == pytest.approx(0.01**2 / 4.0)


def test_no_change_no_detection() -> None:
    truth = np.tile([10.0, 0.2, 0.2, 0.2], (11, 1))
    out = _synthetic(truth.copy(), truth)
    assert out["changes"] == [] and out["detection_delay_max_s"] is None
    assert out["false_alarms"] == 0 and out["nees_mean"] == 0.0


# --------------------------------------------------------------------------- compare


def test_variants_of_the_comparison() -> None:
    sc = twin()
    for label, spec in CHANGE_RUNS.items():
        v = change_variant(sc, spec)
        grasps = [e for e in v.events if e.kind == "grasp"]
        assert all(e.announced is spec.announced for e in grasps), label
        assert (v.estimator.detector is not None) is spec.detect, label
        if spec.detect:
            assert v.estimator.detector == sc.estimator.detector
    no_detector = change_variant(twin(), CHANGE_RUNS["constant θ"])
    assert change_variant(no_detector, CHANGE_RUNS["detection, info"]).estimator.detector == (
        DetectorSpec()
    )


def test_compare_cli_on_the_short_twin(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the twin with the grasp at 10 s, written out for the command line
    text = TWIN.read_text(encoding="utf-8").replace("t = 30.0", "t = 10.0")
    path = tmp_path / "short.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    args = ["compare", str(path), "--out", str(out), "--quiet"]
    assert main([*args, "--set", "t_final=25", "--set", "planner.horizon=20"]) == 0
    report = (out / "report.md").read_text(encoding="utf-8")
    for label in CHANGE_RUNS:
        assert f"| {label} " in report or f" {label} |" in report
    assert "detection delay, worst [s]" in report and "back within tolerance" in report
    assert "every grasp detected within 2 s" in report and "**fails**" not in report
    for fig in CHANGE_FIGURES:
        assert (out / fig).stat().st_size > 0 and f"({fig})" in report
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert "constant-theta.json" in runs and "detection-gamma0.npz" in runs
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == set(CHANGE_RUNS)
    assert metrics["announced"]["changes"]["recovery_time_max_s"] is not None
    assert metrics["constant θ"]["changes"]["recovery_time_max_s"] is None
    assert "wrote" in capsys.readouterr().out
