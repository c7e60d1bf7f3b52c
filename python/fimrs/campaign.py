"""Monte Carlo campaigns: seeded closed-loop runs, in this process or in parallel ones.

:func:`montecarlo` runs a scenario with seeds ``seed, seed + 1, ...`` (optionally drawing
each run's initial guess from the prior), appends each finished run to a JSON-lines log as
it finishes, and summarizes every metric by its median, 10th/90th percentiles and NaN
count. A failed run is a :class:`RunError` naming the run; an interrupt is a
:class:`CampaignInterrupted` that keeps the finished runs.
"""

from __future__ import annotations

import json
import math
import os
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from fimrs._core import NumericalError
from fimrs.scenario import Scenario, ScenarioError, nonphysical_theta

__all__ = ["montecarlo", "RunError", "CampaignInterrupted"]


class RunError(Exception):
    """One Monte Carlo run failed: which run, its seed, and the original error.

    The original exception is carried as its type name and message, so that the error
    reaches the parent process intact from a worker process.

    Parameters
    ----------
    index, seed : int
        The run and its measurement-noise seed.
    kind : str
        The original exception's type name (e.g. ``"NumericalError"``).
    message : str
        The original exception's message.
    bad_input : bool
        The original error was bad input (a ``ValueError`` other than a numerical failure).
    """

    def __init__(self, index: int, seed: int, kind: str, message: str, bad_input: bool) -> None:
        super().__init__(f"run {index} (seed {seed}) failed: {kind}: {message}")
        self.index, self.seed, self.kind = index, seed, kind
        self.message, self.bad_input = message, bad_input

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.index, self.seed, self.kind, self.message, self.bad_input))


class CampaignInterrupted(KeyboardInterrupt):
    """A Monte Carlo campaign was interrupted; it holds the summary of the finished runs.

    Parameters
    ----------
    finished, total : int
        Runs finished before the interrupt, and runs requested.
    summary : dict
        :func:`montecarlo`'s summary of the finished runs (empty if none finished).
    log : str or None
        The JSON-lines file that holds the finished runs, if one was written.
    """

    def __init__(
        self, finished: int, total: int, summary: dict[str, dict[str, float]], log: str | None
    ) -> None:
        super().__init__(f"interrupted after {finished} of {total} runs")
        self.finished, self.total, self.summary, self.log = finished, total, summary, log

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.finished, self.total, self.summary, self.log))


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


def _mc_one(job: tuple[int, Scenario, int, bool, bool, str, bool]) -> dict[str, Any]:
    """One Monte Carlo run: ``{"run", "seed", "metrics"}`` (flattened metrics).

    A bad-input or numerical failure becomes a :class:`RunError` naming the run.
    """
    from fimrs.sim import simulate

    index, sc, seed, info, update, planner, vary = job
    try:
        if vary:
            sc = _draw_guess(sc, seed)
        r = simulate(sc, info=info, update=update, seed=seed, planner=planner)
    except (ValueError, ArithmeticError) as exc:  # FimrsError, NumericalError, ScenarioError
        bad = isinstance(exc, ValueError) and not isinstance(exc, NumericalError)
        raise RunError(index, seed, type(exc).__name__, str(exc), bad) from None
    return {"run": index, "seed": seed, "metrics": _flatten(r.metrics)}


def _mc_worker(job: tuple[int, Scenario, int, bool, bool, str, bool]) -> dict[str, Any]:
    """:func:`_mc_one` in a worker process: an unexpected error (a bug) comes back as a
    ``RuntimeError`` that carries the worker's traceback, whether or not it pickles."""
    try:
        return _mc_one(job)
    except RunError:
        raise
    except Exception:
        raise RuntimeError(
            f"run {job[0]} (seed {job[2]}) crashed in a worker process:\n" + traceback.format_exc()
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


def _summarize(records: Sequence[dict[str, Any]]) -> dict[str, dict[str, float]]:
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


class _RunLog:
    """``runs.jsonl``: one JSON object per finished run, flushed to disk line by line.

    Non-finite metrics are written as ``null`` (JSON has no NaN).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def write(self, record: dict[str, Any]) -> None:
        metrics = {k: (v if math.isfinite(v) else None) for k, v in record["metrics"].items()}
        self._fh.write(json.dumps({**record, "metrics": metrics}) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def _run_parallel(
    jobs_list: Sequence[tuple[Any, ...]], jobs: int, finished: Callable[[dict[str, Any]], None]
) -> None:
    """Run the jobs in ``jobs`` spawned processes, handing each result over as it arrives.

    On any exception (an interrupt, a failed run) the pending runs are cancelled and the
    running ones are stopped.
    """
    ex = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"))
    futures: list[Future[dict[str, Any]]] = [ex.submit(_mc_worker, job) for job in jobs_list]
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


def montecarlo(
    sc: Scenario,
    *,
    runs: int,
    jobs: int = 1,
    seed: int = 0,
    info: bool = True,
    update: bool = True,
    planner: str = "rti",
    vary_guess: bool = False,
    progress: bool = True,
    log: str | Path | None = None,
    on_run: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, dict[str, float]]:
    """Seeded variations (measurement noise, optionally the initial guess), optionally in
    parallel processes.

    Parameters
    ----------
    sc : Scenario
    runs : int
        Number of runs; run ``i`` uses seed ``seed + i``.
    jobs : int
        Worker processes (1: in this process).
    seed : int
        Seed of the first run.
    info, update : bool
        As in :func:`fimrs.simulate`.
    planner : {"rti", "sqp", "ipopt"}
    vary_guess : bool
        Also draw each run's initial guess from the prior.
    progress : bool
        Show a progress bar.
    log : str or Path, optional
        A JSON-lines file to which each finished run is appended (and flushed) as it
        finishes: ``{"run": i, "seed": s, "metrics": {flattened metrics}}``.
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
        cancelled; it holds the summary of the finished runs, which are all in ``log``.
    RunError
        A run failed; it names the run, its seed and the original error's type and message.
    """
    from tqdm.auto import tqdm

    jobs_list = [(i, sc, seed + i, info, update, planner, vary_guess) for i in range(runs)]
    records: list[dict[str, Any]] = []
    sink = None if log is None else _RunLog(log)
    bar = tqdm(total=runs, disable=not progress, desc="runs")

    def finished(record: dict[str, Any]) -> None:
        records.append(record)
        if sink is not None:
            sink.write(record)
        bar.update(1)
        if on_run is not None:
            on_run(record)

    try:
        if jobs <= 1:
            for job in jobs_list:
                finished(_mc_one(job))
        else:
            _run_parallel(jobs_list, jobs, finished)
    except KeyboardInterrupt:
        where = None if sink is None else str(sink.path)
        raise CampaignInterrupted(len(records), runs, _summarize(records), where) from None
    finally:
        bar.close()
        if sink is not None:
            sink.close()
    return _summarize(records)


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
