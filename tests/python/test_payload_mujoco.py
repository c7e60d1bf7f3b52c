"""The shipped payload-grasp scenario end to end (ten parameters, MuJoCo truth, an unannounced
grasp at 30 s): identified before and after the grasp with information weighting, the grasp
detected and re-learned in time, the covariance-driven information weight rising at the
alarm, and without information the inertia tensor markedly less certain before the grasp. ``benches/payload_seeds.py`` runs the same over more seeds."""

from __future__ import annotations

import numpy as np
import pytest

import fimrs
from fimrs.change_metrics import parameter_tolerances, result_change_metrics
from fimrs.compare_changes import CHANGE_RUNS, change_variant
from fimrs.sim import SimResult, simulate

SEEDS = (0, 1)


def _run(label: str, seed: int) -> SimResult:
    pytest.importorskip("mujoco")
    sc = fimrs.load_scenario("payload-grasp")
    spec = CHANGE_RUNS[label]
    return simulate(change_variant(sc, spec), info=spec.info, seed=seed, progress=False)


@pytest.fixture(scope="module", params=SEEDS)
def runs(request: pytest.FixtureRequest) -> tuple[SimResult, SimResult]:
    """The runs with and without information weighting at one seed."""
    return _run("detection, info", request.param), _run("detection, γ=0", request.param)


def _before_grasp(r: SimResult) -> int:
    grasp = min(e["t"] for e in r.events if e["kind"] == "grasp")
    return int(np.searchsorted(r.t, grasp)) - 1


def _identified(r: SimResult, i: int) -> None:
    """Every parameter within its tolerance and within 3σ of the truth at sample ``i``."""
    names = list(r.scenario.model.describe().param_names)
    tol = parameter_tolerances(r.theta_truth, names, r.scenario.metrics)[i]
    err = np.abs(r.theta_hat[i] - r.theta_truth[i])
    assert np.all(err < tol), dict(zip(names, err / tol, strict=True))
    assert np.all(err < 3.0 * r.theta_std[i]), dict(zip(names, err / r.theta_std[i], strict=True))


def test_with_information_all_ten_parameters_are_identified_before_and_after(runs) -> None:
    info, _ = runs
    assert info.theta_hat.shape[1] == 10
    _identified(info, _before_grasp(info))
    _identified(info, -1)


def test_the_grasp_is_detected_within_2_s_and_relearned_within_30_s(runs) -> None:
    m = result_change_metrics(runs[0])
    assert m["detection_delay_max_s"] is not None and m["detection_delay_max_s"] <= 2.0
    assert m["false_alarms"] == 0
    assert m["recovery_time_max_s"] is not None and m["recovery_time_max_s"] <= 30.0


def test_without_information_the_inertia_tensor_is_markedly_less_certain(runs) -> None:
    info, flat = runs
    i = _before_grasp(info)
    names = list(info.scenario.model.describe().param_names)
    ratio = dict(zip(names, flat.theta_std[i] / info.theta_std[i], strict=True))
    # measured over seeds 0-3: sigma(Ixx) 4.0-7.5x, sigma(Ixy) 3.2-3.9x, sigma(Ixz) 2.3-3.7x
    assert ratio["Ixx"] > 3.0 and ratio["Ixy"] > 2.5 and ratio["Ixz"] > 2.0, ratio
    # and nothing is better identified without it (mass and centre of mass about equal)
    assert min(ratio.values()) > 0.8, ratio


def test_the_covariance_driven_weight_rises_at_the_detection_and_decays(runs) -> None:
    info, flat = runs
    grasp = min(e["t"] for e in info.events if e["kind"] == "grasp")
    detected = min(d["t"] for d in info.detections)
    g, t = info.gamma, info.t_plan
    before = g[np.searchsorted(t, grasp) - 1]
    after = g[np.searchsorted(t, detected)]  # the first plan after the alarm
    # measured: 0.029 before, 0.50-0.74 at the first plan after the alarm
    assert after > 10.0 * before, (before, after)
    assert g[-1] < 0.1 * after  # re-learned, the weight has decayed again
    assert np.all(flat.gamma == 0.0)


def test_a_chain_of_prompt_alarms_is_a_warning() -> None:
    from fimrs.metrics import detector_warnings

    (w,) = detector_warnings([31.1, 36.1, 41.1, 46.1], 5.0)
    assert "alarmed 4 times in a row" in w and "t = 31.1 to 46.1 s" in w and "alpha" in w
    assert detector_warnings([31.1, 36.1], 5.0) == []  # a re-alarm alone is no chain
    assert detector_warnings([10.0, 40.0, 70.0], 5.0) == []  # separate changes
    (w,) = detector_warnings([31.1, 36.1, 60.0, 65.0, 70.0, 75.0], 5.0)
    assert "4 times" in w and "t = 60.0 to 75.0 s" in w  # the longest chain


def test_a_prior_too_wide_for_the_sigma_points_is_warned_about() -> None:
    pytest.importorskip("mujoco")
    sc = fimrs.load_scenario("payload-grasp")
    d = sc.to_dict()
    d["estimator"]["theta_std0"] = [2.0 * v for v in d["estimator"]["theta_std0"]]
    wide = fimrs.Scenario.from_dict(d, name=sc.name)
    spec = CHANGE_RUNS["detection, info"]
    # seed 7: 5 alarms 5 s apart with the wide prior (2 with the shipped one)
    r = simulate(change_variant(wide, spec), info=True, seed=7, progress=False)
    assert any("alarmed 5 times in a row" in w for w in r.metrics["warnings"])
    r = simulate(change_variant(sc, spec), info=True, seed=7, progress=False)
    assert not any("in a row" in w for w in r.metrics["warnings"])
