"""CLI smoke tests: every command on tiny runs, and clear errors for bad input."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

import fimrs
from fimrs.cli import _parser, main, parse_overrides
from fimrs.scenario import scenario_path
from fimrs.scenario_schema import render_markdown
from fimrs.sim import SimResult

TINY = ["--set", "t_final=4", "--set", "planner.horizon=8", "--quiet"]


def test_scenarios_lists_shipped(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("paper-6dof", "paper-3dof", "astrobee"):
        assert name in out
        assert str(scenario_path(name)) in out  # where the file is


def test_scenario_show_prints_the_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario", "show", "paper-3dof"]) == 0
    assert capsys.readouterr().out == scenario_path("paper-3dof").read_text(encoding="utf-8")
    assert main(["scenario", "show", "no-such-scenario"]) == 2
    assert "unknown scenario 'no-such-scenario'" in capsys.readouterr().err
    assert main(["scenario", "show", "missing.toml"]) == 2
    assert "cannot read scenario file 'missing.toml'" in capsys.readouterr().err


def test_scenario_reference_prints_the_format(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario", "reference"]) == 0
    assert capsys.readouterr().out == render_markdown()


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"fimrs {fimrs.__version__}"


def test_python_dash_m_fimrs() -> None:
    p = subprocess.run(
        [sys.executable, "-m", "fimrs", "--version"], capture_output=True, text=True, check=True
    )
    assert p.stdout.strip() == f"fimrs {fimrs.__version__}"
    p = subprocess.run(
        [sys.executable, "-m", "fimrs", "scenarios"], capture_output=True, text=True, check=True
    )
    assert "paper-6dof" in p.stdout


def _parsers(parser: argparse.ArgumentParser, name: str = "fimrs"):
    """The parser and every subcommand's parser, by command line."""
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, p in action.choices.items():
                yield from _parsers(p, f"{name} {sub}")


def test_every_option_has_help_and_shows_its_default() -> None:
    parsers = dict(_parsers(_parser()))
    assert {"fimrs run", "fimrs compare", "fimrs montecarlo", "fimrs scenario show"} <= set(parsers)
    for name, parser in parsers.items():
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for choice in action._choices_actions:
                    assert choice.help, (name, choice.dest)
                continue
            assert action.help, (name, action.dest)
        text = parser.format_help()
        assert "%(" not in text, name
    run = parsers["fimrs run"].format_help()
    assert "(default: 0)" in run and "(default: rti)" in run
    mc = parsers["fimrs montecarlo"].format_help()
    assert "(default: 0)" in mc and "1 if not given" in mc  # --seed; --jobs defaults to None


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


def test_compare_writes_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    assert main(["compare", "paper-3dof", "--out", str(out), *TINY]) == 0
    printed = capsys.readouterr().out
    # the terminal gets plain paths, the Markdown report its image links
    assert "![" not in printed and "## Figures" not in printed
    assert f"wrote {out / 'report.md'}" in printed
    for fig in ("t1-parameters.png", "t2-tracking.png", "gamma.png"):
        assert f"figure: {out / fig}" in printed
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


# ---------------------------------------------------------------------------- output directory
MC_TINY = ["--set", "t_final=3", "--set", "planner.horizon=5", "--quiet"]


def _run(out: Path, *extra: str) -> int:
    return main(["run", "paper-3dof", "--no-plots", "--out", str(out), *TINY, *extra])


def test_occupied_out_is_refused_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert _run(out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert _run(out, "--seed", "5") == 2
    captured = capsys.readouterr()
    assert "already holds files" in captured.err and "--force" in captured.err
    assert "planning steps" not in captured.out  # refused before simulating
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_force_replaces_previous_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert _run(out) == 0
    (out / "notes.txt").write_text("mine")
    (out / "parameters.png").write_bytes(b"old figure")  # a stale fimrs output
    capsys.readouterr()
    assert _run(out, "--seed", "5", "--force") == 0
    err = capsys.readouterr().err
    assert f"replacing previous results in {out}" in err
    assert not (out / "parameters.png").exists()  # removed, and not rewritten (--no-plots)
    assert (out / "notes.txt").read_text() == "mine"  # not fimrs's: kept
    assert SimResult.load(out / "result").options["seed"] == 5


def test_empty_or_new_out_is_fine(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    assert _run(tmp_path / "empty") == 0
    assert _run(tmp_path / "new" / "nested") == 0


def test_out_that_is_a_file_fails_before_simulating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert _run(f) == 2
    captured = capsys.readouterr()
    assert f"fimrs: error: cannot write results to {f}: it exists and is not a directory" in (
        captured.err
    )
    assert "planning steps" not in captured.out
    assert _run(f / "sub") == 1
    err = capsys.readouterr().err
    assert err.startswith(f"fimrs: error: cannot write results to {f / 'sub'}: ")
    assert "Traceback" not in err


def test_unwritable_out_prints_metrics_then_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def full(self, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(SimResult, "save", full)
    out = tmp_path / "run"
    assert _run(out) == 1
    captured = capsys.readouterr()
    assert "Izz error [%]" in captured.out and "planning steps" in captured.out
    assert captured.err.strip() == (
        f"fimrs: error: cannot write results to {out}: No space left on device"
    )


def test_compare_refuses_occupied_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "report.md").write_text("old")
    assert main(["compare", "paper-3dof", "--out", str(tmp_path), *TINY]) == 2
    assert "already holds files (report.md)" in capsys.readouterr().err
    assert (tmp_path / "report.md").read_text() == "old"


def test_montecarlo_refuses_occupied_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "montecarlo.json").write_text("{}")
    argv = ["montecarlo", "paper-3dof", "--runs", "1", "--out", str(tmp_path), *MC_TINY]
    assert main(argv) == 2
    assert "already holds files" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0
    assert "replacing previous results" in capsys.readouterr().err
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 1


# ---------------------------------------------------------------------------- montecarlo
def test_montecarlo_streams_runs_to_jsonl(tmp_path: Path) -> None:
    assert main(["montecarlo", "paper-3dof", "--runs", "3", "--out", str(tmp_path), *MC_TINY]) == 0
    lines = [json.loads(ln) for ln in (tmp_path / "runs.jsonl").read_text().splitlines()]
    seeds = fimrs.run_seeds(0, 3)
    assert [(r["run"], r["seed"]) for r in lines] == [(0, seeds[0]), (1, seeds[1]), (2, seeds[2])]
    assert "theta_error_pct.m" in lines[0]["metrics"]
    summary = json.loads((tmp_path / "montecarlo.json").read_text())
    assert summary["theta_error_pct.m"]["missing"] == 0


def test_montecarlo_distribution_figure_format(tmp_path: Path) -> None:
    argv = ["montecarlo", "paper-3dof", "--runs", "2", "--out", str(tmp_path), *MC_TINY]
    assert main([*argv, "--format", "svg", "--dpi", "72"]) == 0
    svg = (tmp_path / "distributions.svg").read_text()
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg
    assert not (tmp_path / "distributions.png").exists()
    assert main([*argv, "--no-plots", "--force"]) == 0
    assert not (tmp_path / "distributions.png").exists()


def _interrupt_after(n: int):
    seen = []

    def on_run(record: dict) -> None:
        seen.append(record)
        if len(seen) == n:
            raise KeyboardInterrupt

    return on_run


@pytest.mark.parametrize("jobs", [1, 2])
def test_montecarlo_function_keeps_finished_runs_on_interrupt(tmp_path: Path, jobs: int) -> None:
    from fimrs.cli import CampaignInterrupted, montecarlo

    sc = fimrs.load_scenario("paper-3dof").updated({"t_final": 3.0, "planner": {"horizon": 5}})
    log = tmp_path / "runs.jsonl"
    with pytest.raises(CampaignInterrupted) as info:
        montecarlo(sc, runs=6, jobs=jobs, progress=False, log=log, on_run=_interrupt_after(2))
    exc = info.value
    assert isinstance(exc, KeyboardInterrupt)
    assert (exc.finished, exc.total, exc.log) == (2, 6, str(log))
    lines = [json.loads(ln) for ln in log.read_text().splitlines()]
    assert len(lines) == 2 and len({r["run"] for r in lines}) == 2
    assert exc.summary["theta_error_pct.m"]["missing"] == 0


def test_montecarlo_cli_interrupt_exits_130(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import fimrs.cli as cli

    real = cli.montecarlo

    def interrupted(*args, **kwargs):
        return real(*args, **kwargs, on_run=_interrupt_after(2))

    monkeypatch.setattr(cli, "montecarlo", interrupted)
    argv = ["montecarlo", "paper-3dof", "--runs", "5", "--out", str(tmp_path), *MC_TINY]
    assert main(argv) == 130
    out = capsys.readouterr().out
    assert "| metric (2 runs) |" in out
    assert f"interrupted after 2 of 5 runs; finished runs are in {tmp_path / 'runs.jsonl'}" in out
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 2
    assert not (tmp_path / "montecarlo.json").exists()


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_montecarlo_failed_run_reports_the_real_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], jobs: str
) -> None:
    # kappa passes the scenario check but the UKF refuses it, inside the worker
    argv = ["montecarlo", "paper-3dof", "--runs", "2", "--jobs", jobs, "--out", str(tmp_path)]
    assert main([*argv, *MC_TINY, "--set", "estimator.kappa=-5.0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fimrs: error: run ")
    assert "failed: FimrsError: kappa: expected" in err
    assert "pickl" not in err.lower() and "Traceback" not in err


def test_run_error_formatting_and_codes() -> None:
    from fimrs.cli import RunError, _exit_code

    e = RunError(3, 13, "NumericalError", "covariance lost positive definiteness", False)
    assert str(e) == "run 3 (seed 13) failed: NumericalError: covariance lost positive definiteness"
    assert _exit_code(e) == 1
    assert _exit_code(RunError(0, 0, "FimrsError", "kappa: bad", True)) == 2
    assert _exit_code(fimrs.NumericalError("x")) == 1
    assert _exit_code(fimrs.FimrsError("x")) == 2
    assert _exit_code(OSError(13, "Permission denied")) == 1
    assert _exit_code(UnicodeDecodeError("utf-8", b"\xe9", 0, 1, "invalid")) == 2
    assert _exit_code(KeyError("bug")) is None


def test_unexpected_errors_keep_their_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    import fimrs.cli as cli

    def bug(args):
        raise KeyError("a bug")

    monkeypatch.setattr(cli, "_cmd_scenarios", bug)
    with pytest.raises(KeyError, match="a bug"):
        main(["scenarios"])


def test_non_utf8_scenario_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = tmp_path / "latin1.toml"
    p.write_bytes("description = 'Planär'\n".encode("latin-1"))
    assert main(["run", str(p)]) == 2
    err = capsys.readouterr().err
    assert "is not UTF-8 text" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "exc",
    [
        "CliError('cannot write results to d: Permission denied', 1)",
        "RunError(2, 7, 'NumericalError', 'lost positive definiteness', False)",
        "CampaignInterrupted(2, 5, {'fuel_force_Ns': {'median': 1.0}}, 'd/runs.jsonl')",
    ],
)
def test_cli_exceptions_pickle(exc: str) -> None:
    import pickle

    import fimrs.cli as cli

    e = eval(exc, vars(cli))  # noqa: S307 - a literal from the list above
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is type(e) and str(back) == str(e) and back.args == e.args
    assert vars(back) == vars(e)
