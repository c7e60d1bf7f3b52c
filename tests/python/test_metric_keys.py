"""Metric keys carry their units; force and torque fuel are kept apart; results saved with
the old keys load under the new ones; the comparison's claims name the weakly excited
parameter instead of assuming it is the last one."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import fimrs
from fimrs.compare import _t1_claims, weak_parameter
from fimrs.metrics import METRIC_UNITS, RENAMED_METRICS, upgrade_metrics
from fimrs.scenario import load_scenario
from fimrs.sim import SimResult

#: Unit suffixes of metric keys and the unit each one names.
SUFFIXES = {"_s": "s", "_m": "m", "_deg": "deg", "_mps": "m/s", "_radps": "rad/s",
            "_Ns": "N s", "_Nms": "N m s"}  # fmt: skip


@pytest.fixture(scope="module")
def tiny() -> SimResult:
    sc = load_scenario("paper-3dof").updated({"t_final": 3.0, "planner": {"horizon": 5}})
    return fimrs.simulate(sc)


def test_every_scalar_metric_names_its_unit(tiny: SimResult) -> None:
    m = tiny.metrics
    scalars = {k for k, v in m.items() if not isinstance(v, dict | list)}
    assert scalars == set(METRIC_UNITS)
    for key, unit in METRIC_UNITS.items():
        suffix = next((s for s in SUFFIXES if key.endswith(s)), None)
        assert (SUFFIXES[suffix] if suffix else "") == unit, key
    assert "fuel" not in m  # N s of force and N m s of torque are not added
    assert m["fuel_force_Ns"] > 0 and m["fuel_torque_Nms"] >= 0


def test_old_keys_are_gone(tiny: SimResult) -> None:
    assert not set(RENAMED_METRICS) & set(tiny.metrics)


def test_results_saved_with_the_old_keys_load_with_the_new(tiny: SimResult, tmp_path: Path) -> None:
    npz, js = tiny.save(tmp_path / "old")
    meta = json.loads(js.read_text(encoding="utf-8"))
    inverse = {new: old for old, new in RENAMED_METRICS.items() if new}
    meta["metrics"] = {inverse.get(k, k): v for k, v in meta["metrics"].items()}
    meta["metrics"]["fuel"] = meta["metrics"]["fuel_force"] + meta["metrics"]["fuel_torque"]
    assert "settle_time" in meta["metrics"] and "settle_time_s" not in meta["metrics"]
    js.write_text(json.dumps(meta), encoding="utf-8")
    loaded = SimResult.load(tmp_path / "old")
    assert loaded.metrics == tiny.metrics


def test_upgrade_keeps_current_keys() -> None:
    current = {"settle_time_s": 1.0, "theta_error_pct": {"m": 0.1}}
    assert upgrade_metrics(current) == current
    assert upgrade_metrics({"settle_time": 2.0, "fuel": 3.0}) == {"settle_time_s": 2.0}


def _run(std: dict[str, float], err: dict[str, float]) -> dict[str, Any]:
    return {"theta_std_final": std, "theta_error_pct": err}


def test_weak_parameter_comes_from_the_claims_or_the_data() -> None:
    sc = load_scenario("paper-3dof")
    assert sc.claims.weak_parameter == "Izz"  # shipped scenarios name it
    auto = sc.updated({"claims": {"weak_parameter": "m"}}).to_dict()
    auto["claims"].pop("weak_parameter")
    sc_auto = fimrs.Scenario.from_dict(auto)
    assert sc_auto.claims.weak_parameter is None
    # the goal alone left m (the first parameter) uncertain: m is the weak one
    gamma0 = _run({"m": 3.0, "Izz": 0.01}, {"m": 20.0, "Izz": 0.1})
    info = _run({"m": 0.1, "Izz": 0.01}, {"m": 0.5, "Izz": 0.1})
    assert weak_parameter(sc_auto, gamma0) == "m"
    lines = _t1_claims(sc_auto, info, gamma0)
    assert lines[0].startswith("- T1: m with information: error 0.50% (claim ≤ 2%)")
    assert "ratio 30.0x (claim ≥ 5x): **holds**" in lines[0]
    assert lines[1].startswith("- T1: Izz learned in both")
    # the scenario's claims name it and set its thresholds
    named = sc_auto.updated({"claims": {"weak_parameter": "Izz", "weak_sigma_ratio": 1.5}})
    assert weak_parameter(named, gamma0) == "Izz"
    assert "(claim ≥ 1.5x): **fails**" in _t1_claims(named, info, gamma0)[0]
