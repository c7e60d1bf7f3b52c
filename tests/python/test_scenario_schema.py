"""The scenario reference is the validator's schema: every key the validator accepts is
documented (and every documented key accepted), the documented defaults are the parsed
ones, and the committed ``docs/scenarios.md`` is the generated text."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest

import fimrs
from fimrs import scenario as scenario_module
from fimrs.scenario import Scenario, load_scenario, tomllib
from fimrs.scenario_schema import REQUIRED, SCHEMA, UNSET, render_markdown

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parent / "data"


def test_committed_reference_is_the_generated_text() -> None:
    committed = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    assert committed == render_markdown(), (
        "docs/scenarios.md is stale: regenerate it with "
        "`fimrs scenario reference > docs/scenarios.md`"
    )


def test_every_key_has_a_meaning_and_a_default() -> None:
    for section in SCHEMA.values():
        assert section.doc and section.keys, section.name
        for key in section.keys:
            assert key.doc.strip(), (section.name, key.name)
            assert key.default, (section.name, key.name)
            assert key.allowed, (section.name, key.name)
        assert len(set(section.names)) == len(section.names), section.name
    md = render_markdown()
    for section in SCHEMA.values():
        for key in section.keys:
            assert f"| `{key.name}` |" in md


def _synthetic() -> dict[str, Any]:
    """A planar scenario that uses every optional table and key kind: events of each
    kind, keep-out discs, a detector, claims."""
    d = load_scenario("paper-3dof").to_dict()
    d["planner"]["keep_out"] = [{"center": [0.5, 0.5], "radius": 0.1}]
    d["estimator"]["detector"] = {"false_alarm_per_hour": 2.0, "window": 20}
    d["events"] = [
        {"t": 1.0, "kind": "goal", "position": [0.2, 0.0], "heading_deg": 5.0},
        {"t": 2.0, "kind": "goal", "state": [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]},
        {"t": 3.0, "kind": "thruster_fault", "input": 0, "scale": 0.5},
        {"t": 4.0, "kind": "grasp", "mass": 1.0, "com": [0, 0, 0], "inertia": [1, 1, 1, 0, 0, 0]},
    ]
    d["claims"] = {"weak_parameter": "Izz", "nees": 3.0}
    return d


def _record_allowed(monkeypatch: pytest.MonkeyPatch) -> dict[str, set[str]]:
    """Record the keys the validator allows in each table while scenarios load."""
    seen: dict[str, set[str]] = {}
    original = scenario_module._allowed

    def recording(table: str, only: Any) -> tuple[str, ...]:
        allowed = original(table, only)
        seen.setdefault(table, set()).update(allowed)
        return allowed

    monkeypatch.setattr(scenario_module, "_allowed", recording)
    return seen


def test_accepted_keys_are_the_documented_keys(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = _record_allowed(monkeypatch)
    for name in fimrs.scenario.list_scenarios():
        load_scenario(name)
    load_scenario(ROOT / "examples" / "planar_com" / "planar-com.toml")  # kind = "python"
    load_scenario(DATA / "payload-grasp-principal.toml")
    Scenario.from_dict(_synthetic())
    for table, section in SCHEMA.items():
        assert seen.get(table) == set(section.names), table


def test_a_key_the_schema_does_not_document_is_a_bug() -> None:
    with pytest.raises(RuntimeError, match="undocumented"):
        scenario_module._allowed("planner", ("dt", "no_such_key"))


def _minimal() -> dict[str, Any]:
    """paper-3dof with its required keys only (every other key at its default)."""
    full = load_scenario("paper-3dof").to_dict()
    keep = {
        "t_final": None,
        "model": ("kind",),
        "truth": ("theta",),
        "start": ("position",),
        "estimator": (
            "rate_hz",
            "theta0",
            "theta_std0",
            "velocity_noise_std",
            "angular_velocity_noise_std",
        ),
        "planner": ("dt", "horizon", "Q", "R", "u_min", "u_max"),
    }
    out: dict[str, Any] = {}
    for table, keys in keep.items():
        if keys is None:
            out[table] = full[table]
        else:
            out[table] = {k: copy.deepcopy(full[table][k]) for k in keys}
    out["estimator"]["detector"] = {}
    return out


def _plain(v: Any) -> Any:
    return [_plain(x) for x in v] if isinstance(v, tuple | list) else v


def test_documented_defaults_are_the_parsed_defaults() -> None:
    sc = Scenario.from_dict(_minimal())
    objects = {
        "model": sc.model,
        "plant": sc.plant,
        "truth": sc.truth,
        "goal_region": sc.goal_region,
        "estimator": sc.estimator,
        "estimator.detector": sc.estimator.detector,
        "planner": sc.planner,
        "planner.gamma": sc.planner.gamma,
        "metrics": sc.metrics,
        "claims": sc.claims,
    }
    checked = 0
    for table, obj in objects.items():
        for key in SCHEMA[table].keys:
            if key.default == REQUIRED or not hasattr(obj, key.name):
                continue
            if key.name == "detector":
                continue  # the minimal scenario has one, to check its defaults
            if key.default == UNSET:
                expected = None
            else:
                try:
                    expected = tomllib.loads(f"v = {key.default}")["v"]
                except tomllib.TOMLDecodeError:
                    continue  # a derived default, described in words
            assert _plain(getattr(obj, key.name)) == expected, (table, key.name)
            checked += 1
    assert checked >= 40
