"""Monte Carlo campaigns and sweeps on Dask: the same numbers as local processes, bit for bit.

Every test runs a short paper-3dof (3 s, horizon 5: a tenth of a second a run) on a real
two-worker ``distributed.LocalCluster`` (worker processes), through a ``Client`` and through
the scheduler's address (the CLI's ``--scheduler``), and compares the per-run tables with
those of local processes (every column but the wall-clock timings).
"""

from __future__ import annotations

import csv
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fimrs
from fimrs.campaign import MissingDependency, montecarlo, sweep
from fimrs.campaign_io import WALL_CLOCK, read_runs, runs_table
from fimrs.cli import main, parse_grid
from fimrs.scenario import ScenarioError

distributed = pytest.importorskip("distributed")

SHORT = {"t_final": 3.0, "planner": {"horizon": 5}}
TINY = ["--set", "t_final=3", "--set", "planner.horizon=5", "--quiet"]
RUNS = 4
VARY_BOTH = ("noise", "guess")  # the CLI's --vary-guess


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        yield c


@pytest.fixture
def client(cluster: Any) -> Iterator[Any]:
    with distributed.Client(cluster, set_as_default=False) as c:
        yield c


@pytest.fixture(scope="module")
def local_processes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference: the campaign in two local worker processes (its output directory)."""
    out = tmp_path_factory.mktemp("local-processes")
    montecarlo(short(), RUNS, jobs=2, vary=VARY_BOTH, progress=False, out=out)
    return out


def short() -> fimrs.Scenario:
    return fimrs.load_scenario("paper-3dof").updated(SHORT)


def csv_rows(path: Path) -> list[dict[str, str]]:
    """The table without its wall-clock columns (every other column is reproducible)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows, path
    return [{k: v for k, v in r.items() if not k.startswith(WALL_CLOCK)} for r in rows]


def reproducible(summary: dict[str, Any]) -> str:
    """The summary without its wall-clock metrics, as text (NaN equal to NaN)."""
    kept = {k: v for k, v in summary.items() if not k.startswith(WALL_CLOCK)}
    return json.dumps(kept, sort_keys=True)


# ---------------------------------------------------------------------------- seeds
def test_run_seeds_come_from_a_seed_sequence() -> None:
    children = np.random.SeedSequence(7).spawn(3)
    expected = [int(c.generate_state(1, np.uint64)[0]) >> 1 for c in children]
    assert fimrs.run_seeds(7, 3) == expected
    assert fimrs.run_seeds(7, 5)[:3] == expected  # a longer campaign starts with the same runs
    assert len(set(fimrs.run_seeds(0, 200))) == 200
    assert all(0 <= s < 2**63 for s in fimrs.run_seeds(0, 200))


def test_results_do_not_depend_on_the_number_of_workers(
    tmp_path: Path, local_processes: Path
) -> None:
    montecarlo(short(), RUNS, jobs=1, vary=VARY_BOTH, progress=False, out=tmp_path)
    one, two = csv_rows(tmp_path / "runs.csv"), csv_rows(local_processes / "runs.csv")
    assert one == two
    assert [int(r["seed"]) for r in one] == fimrs.run_seeds(0, RUNS)
    assert len({r["theta_final.m"] for r in one}) == RUNS  # the runs do differ


def test_a_run_is_its_seed() -> None:
    """Run i of a noise-only campaign is ``simulate(seed=run_seeds(seed, runs)[i])``; with
    ``vary="guess"`` its guess is drawn from its seed and its noise is the campaign's seed."""
    from fimrs.campaign import _draw_guess

    seeds = fimrs.run_seeds(3, 2)
    noise: list[dict[str, Any]] = []
    montecarlo(short(), 2, seed=3, progress=False, on_run=noise.append)
    direct = fimrs.simulate(short(), seed=seeds[1]).metrics
    assert noise[1]["metrics"]["theta_final.m"] == direct["theta_final"]["m"]
    guess: list[dict[str, Any]] = []
    montecarlo(short(), 2, seed=3, vary="guess", progress=False, on_run=guess.append)
    direct = fimrs.simulate(_draw_guess(short(), seeds[1]), seed=3).metrics
    assert guess[1]["seed"] == seeds[1]
    assert guess[1]["metrics"]["theta_final.m"] == direct["theta_final"]["m"]


# ---------------------------------------------------------------------------- Dask
def test_dask_client_gives_the_numbers_of_local_processes(
    tmp_path: Path, client: Any, local_processes: Path
) -> None:
    dask = montecarlo(short(), RUNS, client=client, vary=VARY_BOTH, progress=False, out=tmp_path)
    assert csv_rows(tmp_path / "runs.csv") == csv_rows(local_processes / "runs.csv")
    local = json.loads((local_processes / "montecarlo.json").read_text())
    assert reproducible(dask) == reproducible(local)
    pq = pytest.importorskip("pyarrow.parquet")
    a, b = (pq.read_table(d / "runs.parquet") for d in (local_processes, tmp_path))
    assert a.column_names == b.column_names
    for name in (c for c in a.column_names if not c.startswith(WALL_CLOCK)):  # bit for bit
        assert a[name].to_numpy().tobytes() == b[name].to_numpy().tobytes(), name
    names = {p.name for p in tmp_path.iterdir()}
    assert {"runs.jsonl", "runs.csv", "montecarlo.json", "distributions.png"} <= names


def test_cli_scheduler_address_gives_the_numbers_of_local_processes(
    tmp_path: Path, cluster: Any, local_processes: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    address = cluster.scheduler_address
    argv = ["montecarlo", "paper-3dof", "--runs", str(RUNS), "--vary-guess", *TINY]
    assert main([*argv, "--scheduler", address, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert f"{RUNS} runs on the Dask scheduler at {address}" in out
    assert csv_rows(tmp_path / "runs.csv") == csv_rows(local_processes / "runs.csv")
    a, b = (json.loads((d / "montecarlo.json").read_text()) for d in (local_processes, tmp_path))
    assert reproducible(a) == reproducible(b)


def test_dask_streams_runs_and_keeps_them_on_interrupt(tmp_path: Path, client: Any) -> None:
    seen: list[dict[str, Any]] = []

    def interrupt_after_two(record: dict[str, Any]) -> None:
        seen.append(record)
        if len(seen) == 2:
            raise KeyboardInterrupt

    log = tmp_path / "runs.jsonl"
    with pytest.raises(fimrs.CampaignInterrupted) as info:
        montecarlo(short(), 6, client=client, log=log, progress=False, on_run=interrupt_after_two)
    assert (info.value.finished, info.value.total, info.value.log) == (2, 6, str(log))
    logged = read_runs(log)
    assert [r["run"] for r in logged] == [r["run"] for r in seen]
    summary = info.value.summary
    assert isinstance(summary, dict) and summary["theta_error_pct.m"]["missing"] == 0


def test_a_failed_run_on_dask_names_the_run(client: Any) -> None:
    bad = short().updated({"estimator": {"kappa": -5.0}})  # passes the scenario, not the UKF
    with pytest.raises(fimrs.RunError, match=r"^run \d \(seed \d+\) failed: FimrsError: kappa"):
        montecarlo(bad, 2, client=client, progress=False)


# ---------------------------------------------------------------------------- sweeps
def test_sweep_on_dask_gives_the_numbers_of_a_local_sweep(tmp_path: Path, client: Any) -> None:
    grid = {"planner.gamma.scale": [0, 1]}
    local = sweep(short(), grid, 2, progress=False, out=tmp_path / "local")
    dask = sweep(short(), grid, 2, client=client, progress=False, out=tmp_path / "dask")
    rows = csv_rows(tmp_path / "local" / "runs.csv")
    assert csv_rows(tmp_path / "dask" / "runs.csv") == rows
    assert [(r["cell"], r["planner.gamma.scale"], r["run"]) for r in rows] == [
        ("0", "0", "0"),
        ("0", "0", "1"),
        ("1", "1", "0"),
        ("1", "1", "1"),
    ]
    assert [r["seed"] for r in rows[:2]] == [r["seed"] for r in rows[2:]]  # same seeds per cell
    assert [c["label"] for c in dask] == ["planner.gamma.scale=0", "planner.gamma.scale=1"]
    assert [reproducible(c["summary"]) for c in dask] == [reproducible(c["summary"]) for c in local]
    # γ = 0 never excites Izz, γ > 0 does: the cells really differ by their value
    assert local[0]["summary"]["fuel_torque_Nms"]["median"] == 0.0
    assert local[1]["summary"]["fuel_torque_Nms"]["median"] > 0.0
    saved = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert [c["params"] for c in saved] == [{"planner.gamma.scale": 0}, {"planner.gamma.scale": 1}]


def test_an_interrupted_sweep_keeps_runs_of_every_cell(tmp_path: Path) -> None:
    seen: list[dict[str, Any]] = []

    def interrupt_after_two(record: dict[str, Any]) -> None:
        seen.append(record)
        if len(seen) == 2:
            raise KeyboardInterrupt

    grid = {"planner.gamma.scale": [0, 1]}
    with pytest.raises(fimrs.CampaignInterrupted) as info:
        sweep(short(), grid, 3, progress=False, out=tmp_path, on_run=interrupt_after_two)
    cells = info.value.summary
    assert isinstance(cells, list) and [c["runs"] for c in cells] == [1, 1]  # run-major order
    assert [(r["cell"], r["run"]) for r in read_runs(tmp_path / "runs.jsonl")] == [(0, 0), (1, 0)]


def test_a_failed_run_of_a_sweep_names_its_cell() -> None:
    grid = {"estimator.kappa": [-5.0]}  # passes the scenario, not the UKF
    match = r"^run 0 \(seed \d+, estimator.kappa=-5.0\) failed: FimrsError: kappa"
    with pytest.raises(fimrs.RunError, match=match):
        sweep(short(), grid, 1, progress=False)


def test_cli_grid_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["montecarlo", "paper-3dof", "--runs", "1", "--out", str(tmp_path), *TINY]
    grid = ["--grid", "planner.gamma.scale=0,1", "--grid", "planner.gamma.kind=paper,constant"]
    assert main([*argv, *grid]) == 0
    out = capsys.readouterr().out
    assert "planner.gamma.scale=1, planner.gamma.kind=constant" in out
    assert "4 cells x 1 runs with 1 job(s)" in out
    rows = csv_rows(tmp_path / "runs.csv")
    assert [(r["planner.gamma.scale"], r["planner.gamma.kind"]) for r in rows] == [
        ("0", "paper"),
        ("0", "constant"),
        ("1", "paper"),
        ("1", "constant"),
    ]
    assert len(json.loads((tmp_path / "sweep.json").read_text())) == 4
    assert (tmp_path / "distributions.png").stat().st_size > 0


def test_parse_grid() -> None:
    assert parse_grid(["planner.gamma.scale=0,0.5,1", "planner.gamma.kind=paper,zero"]) == {
        "planner.gamma.scale": [0, 0.5, 1],
        "planner.gamma.kind": ["paper", "zero"],
    }
    assert parse_grid(["estimator.theta0=[1, 2],[3, 4]"]) == {"estimator.theta0": [[1, 2], [3, 4]]}


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        (["planner.gamma.scale"], "--grid: expected KEY=VALUE,VALUE,... (e.g. planner.gamma"),
        (["planner.gamma.scale="], "got 'planner.gamma.scale='"),
        (["planner.gamma.scale=0,,1"], "without empty values, got 'planner.gamma.scale=0,,1'"),
        (["t_final=1", "--grid", "t_final=2"], "--grid: t_final given twice"),
        (["planner.horizon=0,5"], "grid cell planner.horizon=0: [planner].horizon: expected"),
        (["planner.horizn=1,2"], "unknown key 'horizn'"),
        (["t_final=1,2", "--set", "t_final=2"], "--grid t_final: also given with --set"),
    ],
)
def test_bad_grids_are_clear(
    grid: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["montecarlo", "paper-3dof", "--runs", "1", "--out", str(tmp_path / "o"), "--quiet"]
    assert main([*argv, "--grid", *grid]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"runs": 0}, "runs: expected a positive integer, got 0"),
        ({"runs": 2, "seed": -1}, "seed: expected a non-negative integer, got -1"),
        ({"runs": 2, "vary": "gess"}, "vary: expected one or more of noise, guess"),
        ({"runs": 2, "jobs": 0}, "jobs: expected a positive integer, got 0"),
        ({"runs": 2, "client": "tcp://127.0.0.1:1", "jobs": 2}, "jobs: expected none with a Dask"),
    ],
)
def test_bad_campaign_options_are_clear(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(fimrs.FimrsError, match=message.replace("(", r"\(")):
        montecarlo(short(), progress=False, **kwargs)


def test_bad_sweep_grid_in_python_is_clear() -> None:
    with pytest.raises(fimrs.FimrsError, match="grid: expected a mapping"):
        sweep(short(), {}, 1, progress=False)
    with pytest.raises(fimrs.FimrsError, match=r"grid\['t_final'\]: expected a list of values"):
        sweep(short(), {"t_final": 2.0}, 1, progress=False)  # type: ignore[dict-item]
    with pytest.raises(ScenarioError, match="grid cell t_final=-1: t_final: expected a positive"):
        sweep(short(), {"t_final": [2.0, -1]}, 1, progress=False)


def test_cli_jobs_and_scheduler_together_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["montecarlo", "paper-3dof", "--runs", "1", "--jobs", "2"]
    assert main([*argv, "--scheduler", "tcp://127.0.0.1:1", *TINY]) == 2
    assert "--jobs sets local worker processes; with --scheduler" in capsys.readouterr().err


# ---------------------------------------------------------------------------- without dask
def test_missing_dask_is_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    with pytest.raises(MissingDependency, match=r'pip install "fimrs\[dask\]"'):
        montecarlo(short(), 2, client="tcp://127.0.0.1:8786", progress=False)
    out = tmp_path / "out"
    argv = ["montecarlo", "paper-3dof", "--runs", "2", "--out", str(out), *TINY]
    assert main([*argv, "--scheduler", "tcp://127.0.0.1:8786"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("fimrs: error: running on a Dask scheduler needs dask.distributed")
    assert 'pip install "fimrs[dask]"' in err and "Traceback" not in err
    assert not out.exists()  # refused before anything was written
    # local processes do not need dask
    assert montecarlo(short(), 1, progress=False)["theta_error_pct.m"]["missing"] == 0


def test_unreachable_scheduler_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("fimrs._dask.CONNECT_TIMEOUT", 0.5)
    with pytest.raises(OSError, match="cannot connect to the Dask scheduler at tcp://127.0.0.1:9"):
        montecarlo(short(), 1, client="tcp://127.0.0.1:9", progress=False)


# ---------------------------------------------------------------------------- tables
def test_the_table_holds_the_logged_numbers_exactly(tmp_path: Path) -> None:
    montecarlo(short(), 2, progress=False, out=tmp_path)
    records = read_runs(tmp_path / "runs.jsonl")
    table = runs_table(records)
    with open(tmp_path / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(table)
    for i, row in enumerate(rows):
        for key, text in row.items():
            value = table[key][i]
            if isinstance(value, float) and np.isnan(value):
                assert text == ""
            else:
                assert type(value)(text) == value
