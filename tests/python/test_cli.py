"""CLI smoke tests: every command on tiny runs, and clear errors for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fimrs.cli import main, parse_overrides
from fimrs.sim import SimResult

TINY = ["--set", "t_final=4", "--set", "planner.horizon=8", "--quiet"]


def test_scenarios_lists_shipped(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("paper-6dof", "paper-3dof", "astrobee"):
        assert name in out


def test_parse_overrides() -> None:
    assert parse_overrides(
        ["t_final=4", "planner.horizon=8", "planner.gamma.kind=zero", "estimator.theta0=[1, 2]"]
    ) == {
        "t_final": 4,
        "planner": {"horizon": 8, "gamma": {"kind": "zero"}},
        "estimator": {"theta0": [1, 2]},
    }


def test_run_writes_result_metrics_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["run", "paper-3dof", "--no-info", "--seed", "2", "--out", str(out), *TINY]) == 0
    r = SimResult.load(out / "result")
    assert r.options["info"] is False and r.options["seed"] == 2
    assert len(r.t_plan) == 4
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics == r.metrics
    assert (out / "parameters.png").exists() and (out / "trajectory.png").exists()
    printed = capsys.readouterr().out
    assert "Izz error [%]" in printed and "planning steps" in printed


def test_compare_writes_report(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    assert main(["compare", "paper-3dof", "--out", str(out), *TINY]) == 0
    text = (out / "report.md").read_text()
    assert "| metric | info, updating | γ=0, updating | info, frozen | γ=0, frozen |" in text
    assert "## Claims" in text and "T1:" in text and "T2:" in text
    assert "T2 mechanism: frozen model with γ = 0:" in text
    for fig in ("t1-parameters.png", "t2-tracking.png", "gamma.png"):
        assert (out / fig).exists() and f"({fig})" in text
    assert len(list((out / "runs").glob("*.npz"))) == 4


def test_montecarlo_parallel(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(
            [
                "montecarlo",
                "paper-3dof",
                "--runs",
                "2",
                "--jobs",
                "2",
                "--vary-guess",
                "--out",
                str(tmp_path),
                "--set",
                "t_final=3",
                "--set",
                "planner.horizon=5",
                "--quiet",
            ]
        )
        == 0
    )
    summary = json.loads((tmp_path / "montecarlo.json").read_text())
    s = summary["theta_error_pct.m"]
    assert s["missing"] == 0 and s["p10"] <= s["median"] <= s["p90"]
    assert "2 runs with 2 job(s)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
        (["run", "paper-3dof", "--set", "planner.horizn=3"], "unknown key 'horizn'"),
        (["run", "paper-3dof", "--set", "t_final=-1"], "t_final: expected a positive"),
        (["run", "paper-3dof", "--set", "novalue"], "expected KEY=VALUE"),
        (["montecarlo", "paper-3dof", "--runs", "0"], "--runs and --jobs must be >= 1"),
    ],
)
def test_errors_are_clear(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_module_entry_point() -> None:
    p = subprocess.run(
        [sys.executable, "-m", "fimrs.cli", "scenarios"], capture_output=True, text=True, check=True
    )
    assert "paper-6dof" in p.stdout
