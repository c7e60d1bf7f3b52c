"""Monte Carlo campaigns and sweeps: seeded closed-loop runs in this process, in local worker
processes, or on a Dask cluster.

:func:`montecarlo` runs a scenario ``runs`` times; :func:`sweep` runs every cell of a grid
of scenario values (the cross product of each key's values) ``runs`` times, every cell with
the same seeds, so that two cells differ by their values only. Run ``i``'s seed is
``run_seeds(seed, runs)[i]``, drawn from ``numpy.random.SeedSequence(seed).spawn(runs)``; a
run depends on its seed alone, not on where or in which order it ran, so this process,
``jobs`` local processes and the workers of a ``dask.distributed`` cluster give the same
numbers bit for bit (wall-clock timings aside).

Each run is appended to a JSON-lines log as it finishes (an interrupted campaign keeps
them); the summary gives every metric's median, 10th/90th percentiles and NaN count. With
``out`` a campaign also writes its per-run table, summary and distribution figure
(:mod:`fimrs.campaign_io`). A failed run is a :class:`RunError` naming the run; an
interrupt is a :class:`CampaignInterrupted` that keeps the finished runs.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import traceback
from collections.abc import Callable, Collection, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fimrs._core import FimrsError, NumericalError
from fimrs._dask import MissingDependency
from fimrs.campaign_io import value_text, write_outputs
from fimrs.errors import as_positive_int, fail
from fimrs.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    nested_overrides,
    nonphysical_theta,
)

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "montecarlo",
    "sweep",
    "run_seeds",
    "VARY",
    "RunError",
    "CampaignInterrupted",
    "MissingDependency",
]

#: What a campaign varies from run to run: the measurement noise (and random faults), the
#: initial guess (drawn from the prior).
VARY = ("noise", "guess")

Record = dict[str, Any]


class RunError(Exception):
    """One Monte Carlo run failed: which run, its seed, and the original error.

    The original exception is carried as its type name and message, so that the error
    reaches the parent process intact from a worker process.

    Parameters
    ----------
    index, seed : int
        The run and its seed.
    kind : str
        The original exception's type name (e.g. ``"NumericalError"``).
    message : str
        The original exception's message.
    bad_input : bool
        The original error was bad input (a ``ValueError`` other than a numerical failure).
    cell : str, optional
        A sweep's cell (its grid values, ``"planner.gamma.scale=0.5"``).
    """

    def __init__(
        self,
        index: int,
        seed: int,
        kind: str,
        message: str,
        bad_input: bool,
        cell: str | None = None,
    ) -> None:
        where = f"seed {seed}" if cell is None else f"seed {seed}, {cell}"
        super().__init__(f"run {index} ({where}) failed: {kind}: {message}")
        self.index, self.seed, self.kind = index, seed, kind
        self.message, self.bad_input, self.cell = message, bad_input, cell

    def __reduce__(self) -> tuple[Any, ...]:
        args = (self.index, self.seed, self.kind, self.message, self.bad_input, self.cell)
        return (type(self), args)


class CampaignInterrupted(KeyboardInterrupt):
    """A Monte Carlo campaign was interrupted; it holds the summary of the finished runs.

    Parameters
    ----------
    finished, total : int
        Runs finished before the interrupt, and runs requested.
    summary : dict or list
        :func:`montecarlo`'s summary (or :func:`sweep`'s cells) of the finished runs.
    log : str or None
        The JSON-lines file that holds the finished runs, if one was written.
    """

    def __init__(
        self,
        finished: int,
        total: int,
        summary: dict[str, dict[str, float]] | list[dict[str, Any]],
        log: str | None,
    ) -> None:
        super().__init__(f"interrupted after {finished} of {total} runs")
        self.finished, self.total, self.summary, self.log = finished, total, summary, log

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.finished, self.total, self.summary, self.log))


# --------------------------------------------------------------------------- one run


@dataclass(frozen=True)
class _Cell:
    """A campaign's scenario: a sweep's cell with its grid values (none for montecarlo)."""

    index: int
    params: dict[str, Any]
    scenario: Scenario

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={value_text(v)}" for k, v in self.params.items())


@dataclass(frozen=True)
class _Job:
    """One run: its cell, index and seed, the seed of its measurement noise, and options."""

    cell: _Cell
    run: int
    seed: int
    noise_seed: int
    guess: bool
    info: bool
    update: bool
    planner: str
    sweep: bool


def _draw_guess(sc: Scenario, seed: int) -> Scenario:
    """A physical initial guess drawn from the scenario's prior (redrawn until physical)."""
    rng = np.random.default_rng([seed, 7919])
    th0, sd = np.asarray(sc.estimator.theta0), np.asarray(sc.estimator.theta_std0)
    model = sc.model.describe()
    positive = list(model.positive)  # the others may take either sign: no 10% floor
    for _ in range(1000):
        th = th0 + sd * rng.standard_normal(th0.size)
        if np.all(th[positive] > 0.1 * th0[positive]) and nonphysical_theta(model, th) is None:
            return sc.updated({"estimator": {"theta0": th.tolist()}})
    raise ScenarioError("could not draw a physical initial guess from the prior")


def _run_job(job: _Job) -> Record:
    """One run: ``{"run", "seed", "metrics"}`` (flattened metrics), with ``"cell"`` and
    ``"params"`` in a sweep.

    A bad-input or numerical failure becomes a :class:`RunError` naming the run.
    """
    from fimrs.sim import simulate

    sc = job.cell.scenario
    try:
        if job.guess:
            sc = _draw_guess(sc, job.seed)
        r = simulate(sc, info=job.info, update=job.update, seed=job.noise_seed, planner=job.planner)
    except (ValueError, ArithmeticError) as exc:  # FimrsError, NumericalError, ScenarioError
        bad = isinstance(exc, ValueError) and not isinstance(exc, NumericalError)
        where = job.cell.label if job.sweep else None
        raise RunError(job.run, job.seed, type(exc).__name__, str(exc), bad, where) from None
    record: Record = {"run": job.run, "seed": job.seed, "metrics": _flatten(r.metrics)}
    if job.sweep:
        record = {"cell": job.cell.index, "params": dict(job.cell.params), **record}
    return record


def _run_in_worker(job: _Job) -> Record:
    """:func:`_run_job` in a worker process: an unexpected error (a bug) comes back as a
    ``RuntimeError`` that carries the worker's traceback, whether or not it pickles."""
    try:
        return _run_job(job)
    except RunError:
        raise
    except Exception:
        raise RuntimeError(
            f"run {job.run} (seed {job.seed}) crashed in a worker process:\n"
            + traceback.format_exc()
        ) from None


def _flatten(m: dict[str, Any], prefix: str = "") -> dict[str, float]:
    """Nested metrics as ``{"a.b": float}`` (``None`` → NaN; flags and statuses dropped)."""
    out: dict[str, float] = {}
    for k, v in m.items():
        if isinstance(v, dict):
            if k in ("planner_status",):
                continue
            out.update(_flatten(v, f"{prefix}{k}."))
        elif isinstance(v, bool):
            continue
        elif isinstance(v, int | float):
            out[f"{prefix}{k}"] = float(v)
        elif v is None:
            out[f"{prefix}{k}"] = math.nan
    return out


def _summarize(records: Sequence[Record]) -> dict[str, dict[str, float]]:
    """Median, 10th/90th percentiles and NaN count of every flattened metric."""
    flat = [r["metrics"] for r in sorted(records, key=lambda r: r["run"])]
    keys = list(dict.fromkeys(k for f in flat for k in f))
    summary: dict[str, dict[str, float]] = {}
    for key in keys:
        vals = np.array([f.get(key, math.nan) for f in flat])
        ok = vals[np.isfinite(vals)]
        summary[key] = {
            "median": float(np.median(ok)) if ok.size else math.nan,
            "p10": float(np.percentile(ok, 10)) if ok.size else math.nan,
            "p90": float(np.percentile(ok, 90)) if ok.size else math.nan,
            "missing": int(vals.size - ok.size),
        }
    return summary


def _cell_summaries(cells: Sequence[_Cell], records: Sequence[Record]) -> list[dict[str, Any]]:
    """A sweep's result: per cell its index, label, grid values, finished runs and summary."""
    out = []
    for c in cells:
        mine = [r for r in records if r.get("cell") == c.index]
        out.append(
            {
                "cell": c.index,
                "label": c.label,
                "params": dict(c.params),
                "runs": len(mine),
                "summary": _summarize(mine),
            }
        )
    return out


# --------------------------------------------------------------------------- backends


class _RunLog:
    """``runs.jsonl``: one JSON object per finished run, flushed to disk line by line.

    Non-finite metrics are written as ``null`` (JSON has no NaN). ``fresh`` starts the
    file anew; otherwise records are appended.
    """

    def __init__(self, path: str | Path, fresh: bool = False) -> None:
        self.path = Path(path)
        mode = "w" if fresh else "a"
        self._fh = open(self.path, mode, encoding="utf-8")  # noqa: SIM115 - closed in close()

    def write(self, record: Record) -> None:
        metrics = {k: (v if math.isfinite(v) else None) for k, v in record["metrics"].items()}
        self._fh.write(json.dumps({**record, "metrics": metrics}) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def _run_parallel(jobs_list: Sequence[_Job], jobs: int, finished: Callable[[Record], None]) -> None:
    """Run the jobs in ``jobs`` spawned processes, handing each result over as it arrives.

    On any exception (an interrupt, a failed run) the pending runs are cancelled and the
    running ones are stopped.
    """
    ex = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"))
    futures: list[Future[Record]] = [ex.submit(_run_in_worker, job) for job in jobs_list]
    try:
        for fut in as_completed(futures):
            finished(fut.result())
    except BaseException:
        _stop(ex)
        raise
    ex.shutdown()


def _stop(ex: ProcessPoolExecutor) -> None:
    """Cancel pending futures and terminate the workers still running a simulation."""
    # the executor has no public way to stop a running task; its process table is the
    # only handle on the workers (without it they finish their current run first)
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)


def _execute(
    jobs_list: Sequence[_Job],
    client: Client | str | None,
    jobs: int,
    finished: Callable[[Record], None],
) -> None:
    """Run the jobs on the Dask cluster, in ``jobs`` local processes, or here (``jobs=1``)."""
    if client is not None:
        from fimrs import _dask

        with _dask.connected(client) as c:
            _dask.run(jobs_list, c, _run_in_worker, finished)
    elif jobs <= 1:
        for job in jobs_list:
            finished(_run_job(job))
    else:
        _run_parallel(jobs_list, jobs, finished)


def _record_label(record: Record) -> str:
    """``"run 3"``, or ``"planner.gamma.scale=0.5 run 3"`` in a sweep."""
    params = record.get("params") or {}
    cell = ", ".join(f"{k}={value_text(v)}" for k, v in params.items())
    return f"{cell} run {record['run']}".strip()


@dataclass(frozen=True)
class _Campaign:
    """What to run and how: the jobs, the backend, the log and the callbacks."""

    jobs: list[_Job]
    title: str
    client: Client | str | None
    local_jobs: int
    progress: bool
    log: Path | None
    fresh_log: bool
    on_run: Callable[[Record], None] | None
    summarize: Callable[[Sequence[Record]], Any]


def _run_campaign(c: _Campaign) -> list[Record]:
    """Run the campaign's jobs; each finished run is logged, counted and handed to
    ``on_run`` as it arrives. An interrupt becomes :class:`CampaignInterrupted`."""
    from tqdm.auto import tqdm

    records: list[Record] = []
    sink = None if c.log is None else _RunLog(c.log, c.fresh_log)
    bar = tqdm(total=len(c.jobs), disable=not c.progress, desc=c.title, unit="run")

    def finished(record: Record) -> None:
        records.append(record)
        if sink is not None:
            sink.write(record)
        bar.set_postfix_str(f"done: {_record_label(record)}", refresh=False)
        bar.update(1)
        if c.on_run is not None:
            c.on_run(record)

    try:
        _execute(c.jobs, c.client, c.local_jobs, finished)
    except KeyboardInterrupt:
        where = None if sink is None else str(sink.path)
        raise CampaignInterrupted(len(records), len(c.jobs), c.summarize(records), where) from None
    finally:
        bar.close()
        if sink is not None:
            sink.close()
    return records


# --------------------------------------------------------------------------- set-up


def run_seeds(seed: int, runs: int) -> list[int]:
    """The seeds of a campaign's runs: run ``i``'s is ``SeedSequence(seed).spawn(runs)[i]``'s
    first 64-bit word, shifted to 63 bits (a non-negative ``int64``).

    A run's seed does not depend on ``runs`` (the first 20 seeds of a 200-run campaign are
    those of a 20-run campaign) nor on where the run is executed. ``fimrs run SCENARIO
    --seed S`` with run ``i``'s seed ``S`` repeats run ``i`` of a campaign that varies the
    noise only.

    Parameters
    ----------
    seed : int
        The campaign's seed (non-negative).
    runs : int
        Number of runs (positive).

    Returns
    -------
    list of int
    """
    seed, runs = _check_seed(seed), as_positive_int(runs, "runs")
    children = np.random.SeedSequence(seed).spawn(runs)
    return [int(c.generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in children]


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise fail("seed", "a non-negative integer", repr(seed))
    return int(seed)


def _check_vary(vary: str | Collection[str], vary_guess: bool) -> frozenset[str]:
    """The sources of variation, checked (``vary_guess`` adds ``"guess"``)."""
    chosen = [vary] if isinstance(vary, str) else list(vary)
    unknown = [v for v in chosen if v not in VARY]
    if unknown or not chosen:
        raise fail("vary", f"one or more of {', '.join(VARY)}", repr(vary))
    return frozenset(chosen) | ({"guess"} if vary_guess else frozenset())


def _check_jobs(client: Client | str | None, jobs: int | None) -> int:
    """Local worker processes (1 by default); none may be asked for with a Dask client,
    which needs dask.distributed (checked here, before anything runs or is written)."""
    if client is not None:
        from fimrs._dask import import_distributed

        import_distributed()
    if jobs is None:
        return 1
    jobs = as_positive_int(jobs, "jobs")
    if client is not None:
        raise FimrsError(
            f"jobs: expected none with a Dask client (its cluster's workers run the runs), "
            f"got {jobs}"
        )
    return jobs


def _log_path(log: str | Path | None, out: str | Path | None) -> tuple[Path | None, bool]:
    """The run log and whether it starts afresh: ``out/runs.jsonl`` with ``out``."""
    if out is None:
        return (None if log is None else Path(log)), False
    if log is not None:
        raise FimrsError("log: expected none with out (the runs are logged in out/runs.jsonl)")
    Path(out).mkdir(parents=True, exist_ok=True)
    return Path(out) / "runs.jsonl", True


@dataclass(frozen=True)
class _Settings:
    """A campaign's checked options, shared by :func:`montecarlo` and :func:`sweep`."""

    seeds: list[int]
    noise: bool
    guess: bool
    info: bool
    update: bool
    planner: str

    def jobs(self, cells: Sequence[_Cell], *, sweep: bool, seed: int) -> list[_Job]:
        """Every cell's runs, run-major (an interrupted sweep has runs of every cell)."""
        return [
            _Job(
                cell=cell,
                run=i,
                seed=s,
                noise_seed=s if self.noise else seed,
                guess=self.guess,
                info=self.info,
                update=self.update,
                planner=self.planner,
                sweep=sweep,
            )
            for i, s in enumerate(self.seeds)
            for cell in cells
        ]


def _settings(
    runs: int, seed: int, vary: str | Collection[str], vary_guess: bool, opts: Mapping[str, Any]
) -> _Settings:
    chosen = _check_vary(vary, vary_guess)
    return _Settings(run_seeds(seed, runs), "noise" in chosen, "guess" in chosen, **opts)


def _scenario(sc: Scenario | str | Path) -> Scenario:
    return sc if isinstance(sc, Scenario) else load_scenario(sc)


# --------------------------------------------------------------------------- public


def montecarlo(
    sc: Scenario | str | Path,
    runs: int,
    *,
    seed: int = 0,
    vary: str | Collection[str] = "noise",
    client: Client | str | None = None,
    jobs: int | None = None,
    info: bool = True,
    update: bool = True,
    planner: str = "rti",
    vary_guess: bool = False,
    progress: bool = True,
    log: str | Path | None = None,
    out: str | Path | None = None,
    on_run: Callable[[Record], None] | None = None,
) -> dict[str, dict[str, float]]:
    """Seeded runs of a scenario (measurement noise, optionally the initial guess), in this
    process, in local worker processes or on a Dask cluster.

    Parameters
    ----------
    sc : Scenario, str or Path
        A scenario, or a name/path for :func:`fimrs.load_scenario`.
    runs : int
        Number of runs; run ``i``'s seed is ``run_seeds(seed, runs)[i]``.
    seed : int
        The campaign's seed (non-negative).
    vary : {"noise", "guess"} or a collection of them
        What differs from run to run: ``"noise"`` the measurement noise (and random
        faults), ``"guess"`` the initial guess, drawn from the prior. Without ``"noise"``
        every run's noise has the campaign's ``seed`` (as ``fimrs run --seed``).
    client : distributed.Client or str, optional
        Run on this Dask cluster (a client, or a scheduler address such as
        ``"tcp://10.0.0.5:8786"``, connected to and closed here). Needs the optional
        dependency (``pip install "fimrs[dask]"``) and fimrs on the workers.
    jobs : int, optional
        Local worker processes (default 1: in this process); not with ``client``.
    info, update : bool
        As in :func:`fimrs.simulate`.
    planner : {"rti", "sqp", "ipopt"}
    vary_guess : bool
        Also vary the initial guess (the same as adding ``"guess"`` to ``vary``).
    progress : bool
        Show a progress bar (over the finished runs, the last one named).
    log : str or Path, optional
        A JSON-lines file to which each finished run is appended (and flushed) as it
        finishes: ``{"run": i, "seed": s, "metrics": {flattened metrics}}``.
    out : str or Path, optional
        A directory for ``runs.jsonl`` (started afresh, streamed as with ``log``) and, at
        the end, ``runs.csv``, ``runs.parquet`` (with pyarrow), ``montecarlo.json`` and
        ``distributions.png`` (:mod:`fimrs.campaign_io`). Not with ``log``.
    on_run : callable, optional
        Called with that record after each finished run (in this process).

    Returns
    -------
    dict
        Median, 10th/90th percentiles and NaN count (``missing``) of every metric.

    Raises
    ------
    CampaignInterrupted
        On ``KeyboardInterrupt`` (a ``KeyboardInterrupt`` itself): pending runs are
        cancelled; it holds the summary of the finished runs, which are all in the log.
    RunError
        A run failed; it names the run, its seed and the original error's type and message.
    fimrs.FimrsError
        Bad options (``runs < 1``, a negative seed, an unknown ``vary``, ``jobs`` with
        ``client``).
    MissingDependency
        ``client`` without dask.distributed installed (an ``ImportError``).
    """
    sc = _scenario(sc)
    opts = {"info": info, "update": update, "planner": planner}
    settings = _settings(runs, seed, vary, vary_guess, opts)
    local_jobs = _check_jobs(client, jobs)
    path, fresh = _log_path(log, out)
    campaign = _Campaign(
        jobs=settings.jobs([_Cell(0, {}, sc)], sweep=False, seed=seed),
        title=f"{sc.name} montecarlo",
        client=client,
        local_jobs=local_jobs,
        progress=progress,
        log=path,
        fresh_log=fresh,
        on_run=on_run,
        summarize=_summarize,
    )
    records = _run_campaign(campaign)
    summary = _summarize(records)
    if out is not None:
        write_outputs(out, records, summary=summary)
    return summary


def _grid_cells(sc: Scenario, grid: Mapping[str, Sequence[Any]]) -> list[_Cell]:
    """The cross product of the grid's values (the first key varies slowest), each cell's
    scenario checked before anything runs."""
    if not isinstance(grid, Mapping) or not grid:
        raise fail("grid", "a mapping of scenario keys to lists of values", repr(grid))
    values = {}
    for key, vals in grid.items():
        if isinstance(vals, str | bytes | Mapping) or not isinstance(vals, Collection):
            raise fail(f"grid[{key!r}]", "a list of values", repr(vals))
        values[str(key)] = [v.item() if isinstance(v, np.generic) else v for v in vals]
        if not values[str(key)]:
            raise fail(f"grid[{key!r}]", "at least one value", "an empty list")
    cells = []
    for index, combo in enumerate(itertools.product(*values.values())):
        params = dict(zip(values, combo, strict=True))
        try:
            cells.append(_Cell(index, params, sc.updated(nested_overrides(params))))
        except ScenarioError as exc:
            raise ScenarioError(f"grid cell {_Cell(index, params, sc).label}: {exc}") from None
    return cells


def sweep(
    sc: Scenario | str | Path,
    grid: Mapping[str, Sequence[Any]],
    runs: int,
    *,
    seed: int = 0,
    vary: str | Collection[str] = "noise",
    client: Client | str | None = None,
    jobs: int | None = None,
    info: bool = True,
    update: bool = True,
    planner: str = "rti",
    progress: bool = True,
    log: str | Path | None = None,
    out: str | Path | None = None,
    on_run: Callable[[Record], None] | None = None,
) -> list[dict[str, Any]]:
    """A Monte Carlo campaign for every cell of a grid of scenario values.

    The cells are the cross product of the grid's values (the first key varies slowest);
    each cell's scenario is the scenario with the cell's values set, as ``--set KEY=VALUE``
    would (every cell is checked before anything runs). Every cell runs the same seeds
    (``run_seeds(seed, runs)``), so that cells differ by their values, not their noise.

    Parameters
    ----------
    sc : Scenario, str or Path
    grid : mapping of str to sequence
        Dotted scenario keys and their values, e.g. ``{"planner.gamma.scale": [0, 0.5, 1,
        2]}`` (from the command line: ``fimrs.cli.parse_grid``).
    runs : int
        Runs per cell.
    seed, vary, client, jobs, info, update, planner, progress, on_run
        As in :func:`montecarlo`.
    log : str or Path, optional
        As in :func:`montecarlo`; each record also has ``"cell": c`` and
        ``"params": {key: value}``.
    out : str or Path, optional
        As in :func:`montecarlo`, with ``sweep.json`` (this function's result) instead of
        ``montecarlo.json``; the table has a ``cell`` column and one per grid key.

    Returns
    -------
    list of dict
        Per cell: ``cell`` (its index), ``label`` (``"planner.gamma.scale=0.5"``),
        ``params`` (its grid values), ``runs`` (finished) and ``summary`` (as
        :func:`montecarlo` returns it).

    Raises
    ------
    ScenarioError
        A cell's values make a bad scenario (the message names the cell and the key).
    CampaignInterrupted, RunError, fimrs.FimrsError, MissingDependency
        As in :func:`montecarlo` (a :class:`RunError` also names the cell).
    """
    sc = _scenario(sc)
    cells = _grid_cells(sc, grid)
    opts = {"info": info, "update": update, "planner": planner}
    settings = _settings(runs, seed, vary, False, opts)
    local_jobs = _check_jobs(client, jobs)
    path, fresh = _log_path(log, out)
    campaign = _Campaign(
        jobs=settings.jobs(cells, sweep=True, seed=seed),
        title=f"{sc.name} sweep ({len(cells)} cells)",
        client=client,
        local_jobs=local_jobs,
        progress=progress,
        log=path,
        fresh_log=fresh,
        on_run=on_run,
        summarize=lambda records: _cell_summaries(cells, records),
    )
    records = _run_campaign(campaign)
    result = _cell_summaries(cells, records)
    if out is not None:
        write_outputs(out, records, cells=result)
    return result


# --------------------------------------------------------------------------- printing

#: The metrics (prefixes) that :func:`_print_summary` shows.
_MC_KEYS = (
    "theta_error_pct.",
    "theta_std_final.",
    "final_position_error_m",
    "final_attitude_error_deg",
    "time_to_goal_s",
    "settle_time_s",
    "fuel_force_Ns",
    "fuel_torque_Nms",
    "planner_solve_time_median_s",
)


def _print_summary(summary: dict[str, dict[str, float]], runs: int) -> None:
    """Print the summary's main metrics as a markdown table."""
    print(f"| metric ({runs} runs) | median | p10 | p90 | missing |")
    print("|---|---:|---:|---:|---:|")
    for k, s in summary.items():
        if k.startswith(_MC_KEYS):
            print(f"| {k} | {s['median']:.4g} | {s['p10']:.4g} | {s['p90']:.4g} | {s['missing']} |")


def _print_sweep(cells: Sequence[Mapping[str, Any]]) -> None:
    """Print the cells' main metrics as a markdown table: ``median [p10, p90]`` per cell."""
    runs = max((int(c["runs"]) for c in cells), default=0)
    print(f"| metric ({runs} runs per cell) | " + " | ".join(c["label"] for c in cells) + " |")
    print("|---|" + "---:|" * len(cells))
    keys = dict.fromkeys(k for c in cells for k in c["summary"] if k.startswith(_MC_KEYS))
    for k in keys:
        row = []
        for c in cells:
            s = c["summary"].get(k)
            row.append("" if s is None else f"{s['median']:.4g} [{s['p10']:.4g}, {s['p90']:.4g}]")
        print(f"| {k} | " + " | ".join(row) + " |")
