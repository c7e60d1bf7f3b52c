"""The ``fimrs`` command line: run, compare, montecarlo, scenarios.

::

    fimrs scenarios
    fimrs run paper-6dof [--no-info] [--no-update] [--seed N] [--planner rti|sqp] [--out DIR]
    fimrs compare paper-6dof [--out DIR]          # the paper's T1 and T2, report.md + figures
    fimrs montecarlo paper-6dof --runs 20 [--jobs 2] [--out DIR]

Every command that takes a scenario also takes ``--set KEY=VALUE`` (repeatable) to override a
scenario entry with a TOML value, e.g. ``--set t_final=20 --set planner.horizon=20``.

Results are never mixed: an output directory that already holds files is refused unless
``--force`` is given (then fimrs's previous outputs in it are removed first). The output
directory is checked before anything is simulated, metrics are printed before anything is
written, and ``montecarlo`` appends each finished run to ``runs.jsonl`` as it finishes, so
an interrupted campaign (Ctrl-C, exit status 130) keeps every finished run.

Exit status: 0 on success, 2 for bad input (scenario, overrides, arguments, an occupied
output directory), 1 for other failures (a numerical failure, an unwritable output), 130
when interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from fimrs._core import FimrsError, NumericalError
from fimrs.metrics import metrics_table
from fimrs.scenario import (
    Scenario,
    ScenarioError,
    list_scenarios,
    load_scenario,
    nonphysical_theta,
    tomllib,
)

__all__ = [
    "main",
    "parse_overrides",
    "compare",
    "montecarlo",
    "CliError",
    "RunError",
    "CampaignInterrupted",
]


# --------------------------------------------------------------------------- errors


class CliError(Exception):
    """A failure the command line reports in one line.

    Parameters
    ----------
    message : str
        The text after ``fimrs: error:``.
    code : int
        The exit status (2: bad input, 1: other failures).
    """

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.code))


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


# --------------------------------------------------------------------------- helpers


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["planner.horizon=20", "t_final=10"]`` → nested dict (values parsed as TOML)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(f"--set {item!r}: expected KEY=VALUE")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        node = out
        parts = key.strip().split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return out


def _scenario(args: argparse.Namespace) -> Scenario:
    sc = load_scenario(args.scenario)
    if args.set:
        sc = sc.updated(parse_overrides(args.set))
    return sc


def _plots() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    from fimrs import plots

    return plots


def _param_names(sc: Scenario) -> list[str]:
    return list(sc.build_model().param_names)


#: What fimrs writes into an output directory (``--force`` removes exactly these).
OUTPUT_PATTERNS = (
    "result.npz",
    "result.json",
    "metrics.json",
    "report.md",
    "montecarlo.json",
    "runs.jsonl",
    "parameters.png",
    "tracking.png",
    "gamma.png",
    "trajectory.png",
    "inputs-*.png",
    "t1-*.png",
    "t2-*.png",
    ".*.tmp",
    "runs/*.npz",
    "runs/*.json",
    "runs/.*.tmp",
)


def _remove_outputs(directory: Path) -> int:
    """Remove fimrs's outputs from ``directory`` (and an emptied ``runs/``); returns how many."""
    removed = 0
    for pattern in OUTPUT_PATTERNS:
        for f in directory.glob(pattern):
            if f.is_file() or f.is_symlink():
                f.unlink()
                removed += 1
    runs = directory / "runs"
    if runs.is_dir() and not any(runs.iterdir()):
        runs.rmdir()
    return removed


class _Output:
    """A command's output directory: checked before the work, claimed before the first write.

    ``check`` refuses a directory that already holds files (unless ``force``) and proves
    that the directory can be created and written; ``claim`` then removes the previous
    outputs (with ``force``) just before the first file is written; ``writing`` turns an
    ``OSError`` into a one-line :class:`CliError`.
    """

    def __init__(self, path: str | Path, force: bool) -> None:
        self.path = Path(path)
        self.force = force
        self._claimed = False

    def _cannot(self, exc: OSError) -> CliError:
        reason = exc.strerror or str(exc)
        if exc.filename and str(exc.filename) not in reason:
            reason = f"{reason}: {exc.filename}"
        return CliError(f"cannot write results to {self.path}: {reason}", 1)

    def check(self) -> None:
        """Refuse an occupied directory (without ``force``); create it and test writing."""
        p = self.path
        if p.exists() and not p.is_dir():
            raise CliError(f"cannot write results to {p}: it exists and is not a directory", 2)
        entries = sorted(e.name for e in p.iterdir()) if p.is_dir() else []
        if entries and not self.force:
            shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
            raise CliError(
                f"{p} already holds files ({shown}); pass --force to replace the previous "
                "results, or choose another --out",
                2,
            )
        try:
            p.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=p):
                pass
        except OSError as exc:
            raise self._cannot(exc) from None

    def claim(self) -> None:
        """Remove the previous outputs (once, with ``force``) and say so."""
        if self._claimed:
            return
        self._claimed = True
        if not self.force or not self.path.is_dir():
            return
        with self.writing():
            removed = _remove_outputs(self.path)
        if removed:
            print(f"fimrs: replacing previous results in {self.path}", file=sys.stderr)
        kept = list(self.path.iterdir())
        if kept:
            print(
                f"fimrs: kept {len(kept)} entr{'y' if len(kept) == 1 else 'ies'} in "
                f"{self.path} that fimrs did not write",
                file=sys.stderr,
            )

    @contextlib.contextmanager
    def writing(self) -> Iterator[Path]:
        """Claim the directory, then report any ``OSError`` as ``cannot write results``."""
        try:
            self.claim()
            yield self.path
        except OSError as exc:
            raise self._cannot(exc) from None


def _output(args: argparse.Namespace, default: str) -> _Output:
    out = _Output(args.out or default, args.force)
    out.check()
    return out


# --------------------------------------------------------------------------- commands


def _cmd_scenarios(args: argparse.Namespace) -> int:
    for name, desc in list_scenarios().items():
        print(f"{name:12s}  {desc}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from fimrs.sim import simulate

    sc = _scenario(args)
    out = _output(args, f"fimrs-out/{sc.name}")
    t0 = time.perf_counter()
    r = simulate(
        sc,
        info=not args.no_info,
        update=not args.no_update,
        seed=args.seed,
        planner=args.planner,
        progress=not args.quiet,
    )
    wall = time.perf_counter() - t0
    label = ("info" if not args.no_info else "γ=0") + (", frozen" if args.no_update else "")
    print(metrics_table({label: r.metrics}, _param_names(sc)))
    print(f"\n{sc.name}: {len(r.t_plan)} planning steps in {wall:.2f} s", flush=True)
    for w in r.metrics.get("warnings", []):
        print(f"warning: {w}", flush=True)
    with out.writing() as d:
        r.save(d / "result")
        _write_text(d / "metrics.json", json.dumps(r.metrics, indent=2) + "\n")
        if not args.no_plots:
            _plots().save_all(r, d)
    print(f"wrote {d}/")
    return 0


def _write_text(path: Path, text: str) -> None:
    from fimrs._resultio import write_text_atomic

    write_text_atomic(path, text)


RUNS = {
    # label: (info, update)
    "info, updating": (True, True),
    "γ=0, updating": (False, True),
    "info, frozen": (True, False),
    # T2's mechanism: is it the wrong model or the information term that keeps a frozen
    # robot from settling?
    "γ=0, frozen": (False, False),
}


def _claims(sc: Scenario, m: dict[str, dict[str, Any]]) -> list[str]:
    """Check the paper's claims against measured metrics."""
    a, b, c = m["info, updating"], m["γ=0, updating"], m["info, frozen"]
    names = _param_names(sc)
    weak = names[-1]  # Izz: the axis a goal-only motion barely excites
    lines = []
    err = abs(a["theta_error_pct"][weak])
    ratio = b["theta_std_final"][weak] / a["theta_std_final"][weak]
    lines.append(
        f"- T1: {weak} with information: error {err:.2f}% (claim ≤ 2%), σ "
        f"{a['theta_std_final'][weak]:.3g} vs {b['theta_std_final'][weak]:.3g} with γ = 0, "
        f"ratio {ratio:.1f}x (claim ≥ 5x): **{'holds' if err <= 2 and ratio >= 5 else 'fails'}**"
    )
    others = [n for n in names if n != weak]
    worst = {
        k: max(abs(v["theta_error_pct"][n]) for n in others) for k, v in (("info", a), ("γ=0", b))
    }
    lines.append(
        f"- T1: {', '.join(others)} learned in both: worst error {worst['info']:.2f}% (info), "
        f"{worst['γ=0']:.2f}% (γ = 0)"
    )
    reg = sc.goal_region

    def settled(x: dict[str, Any]) -> str:
        s = x["settle_time"]
        return "never settles" if s is None else f"settled (within the goal region) from {s:.1f} s"

    lines.append(
        f"- T2: updating: {settled(a)}; final errors {1e3 * a['position_error_final']:.3g} mm, "
        f"{a['attitude_error_final_deg']:.3g}° (region: {1e3 * reg.position_tol:g} mm, "
        f"{reg.attitude_tol_deg:g}°)"
    )
    lines.append(
        f"- T2: frozen: {settled(c)}; final errors {1e3 * c['position_error_final']:.3g} mm, "
        f"{c['attitude_error_final_deg']:.3g}°; max over the last 20%: "
        f"{1e3 * c['position_error_max_last20pct']:.3g} mm, "
        f"{c['attitude_error_max_last20pct_deg']:.3g}° (updating: "
        f"{1e3 * a['position_error_max_last20pct']:.3g} mm, "
        f"{a['attitude_error_max_last20pct_deg']:.3g}°)"
    )
    d = m["γ=0, frozen"]
    lines.append(
        f"- T2 mechanism: frozen model with γ = 0: {settled(d)}; so "
        + (
            "the wrong model alone does not prevent settling: the information term, whose "
            "pull never fades when the prior is not updated, does"
            if d["settle_time"] is not None and c["settle_time"] is None
            else "the frozen model's tracking is limited by the model error itself"
        )
    )
    if sc.model.kind == "Planar3":
        key = _input_names(sc)[-1]
        ta, tb = a["max_abs_u"][key], b["max_abs_u"][key]
        lines.append(f"- 3DoF: max |{key}| {ta:.3g} N m with information, {tb:.3g} with γ = 0")
    return lines


def _input_names(sc: Scenario) -> list[str]:
    return list(sc.build_model().input_names)


#: The figures of ``compare``, in the order the report lists them.
COMPARE_FIGURES = (
    "t1-parameters.png",
    "t1-trajectory.png",
    "t2-tracking.png",
    "t2-parameters.png",
    "gamma.png",
    "inputs-info.png",
    "inputs-gamma0.png",
)


def _slug(label: str) -> str:
    return label.replace("γ=0", "gamma0").replace(", ", "-")


def _compare_runs(
    sc: Scenario, *, seed: int, planner: str, progress: bool
) -> tuple[dict[str, Any], dict[str, float]]:
    """The four runs of :data:`RUNS` and their wall times."""
    from fimrs.sim import simulate

    results, walls = {}, {}
    for label, (info, update) in RUNS.items():
        t0 = time.perf_counter()
        results[label] = simulate(
            sc, info=info, update=update, seed=seed, planner=planner, progress=progress
        )
        walls[label] = time.perf_counter() - t0
    return results, walls


def _compare_figures(results: dict[str, Any]) -> dict[str, Any]:
    p = _plots()
    t1 = {k: results[k] for k in ("info, updating", "γ=0, updating")}
    t2 = {k: results[k] for k in ("info, updating", "info, frozen")}
    figs = {
        "t1-parameters.png": p.plot_parameters(t1),
        "t1-trajectory.png": p.plot_trajectory(t1),
        "t2-tracking.png": p.plot_tracking(t2),
        "t2-parameters.png": p.plot_parameters(t2),
        "gamma.png": p.plot_gamma(results),
        "inputs-info.png": p.plot_inputs(results["info, updating"]),
        "inputs-gamma0.png": p.plot_inputs(results["γ=0, updating"]),
    }
    return {name: figs[name] for name in COMPARE_FIGURES}


def _compare_report(
    sc: Scenario,
    results: dict[str, Any],
    walls: dict[str, float],
    *,
    seed: int,
    planner: str,
    figs: Sequence[str],
) -> str:
    metrics = {k: r.metrics for k, r in results.items()}
    lines = [
        f"# fimrs compare {sc.name}",
        "",
        sc.description,
        "",
        f"Seed {seed}, planner `{planner}`, {sc.t_final:g} s, NMPC at {1 / sc.planner.dt:g} Hz "
        f"(horizon {sc.planner.horizon} x {sc.planner.dt:g} s), UKF at "
        f"{sc.estimator.rate_hz:g} Hz. Truth θ = {list(sc.truth.theta)}, initial guess "
        f"{list(sc.estimator.theta0)}.",
        "",
        "- **T1**: information weighting vs γ = 0, both updating the model.",
        "- **T2**: updating vs frozen initial model, both with information weighting; the "
        "fourth run (frozen, γ = 0) separates the model error from the information term.",
        "",
        metrics_table(metrics, _param_names(sc)),
        "",
        "Wall time per run: " + ", ".join(f"{k} {v:.1f} s" for k, v in walls.items()) + ".",
        "",
        "## Claims",
        "",
        "The paper's claims (made for `paper-6dof` and `paper-3dof`), checked against the "
        "table above; the weakly excited parameter is the last one (Izz).",
        "",
        *_claims(sc, metrics),
        "",
        *_warnings_section(metrics),
    ]
    if figs:
        lines += ["## Figures", ""] + [f"![{f[:-4]}]({f})" for f in figs] + [""]
    return "\n".join(lines)


def _warnings_section(metrics: dict[str, dict[str, Any]]) -> list[str]:
    """A "Warnings" section listing each run's estimator warnings (none: no section)."""
    items = [f"- {label}: {w}" for label, m in metrics.items() for w in m.get("warnings", [])]
    return ["## Warnings", "", *items, ""] if items else []


def _write_compare(out: Path, results: dict[str, Any], text: str, plots: bool) -> None:
    """Write the runs, the figures, ``report.md`` and ``metrics.json`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    for label, r in results.items():
        r.save(out / "runs" / _slug(label))
    if plots:
        for name, fig in _compare_figures(results).items():
            fig.savefig(out / name, dpi=72)
    metrics = {k: r.metrics for k, r in results.items()}
    _write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    _write_text(out / "report.md", text)


def compare(
    sc: Scenario,
    out: Path,
    *,
    seed: int = 0,
    planner: str = "rti",
    progress: bool = True,
    plots: bool = True,
) -> str:
    """Run the paper's T1 (information vs γ = 0, both updating) and T2 (updating vs frozen
    model, both with information) and write ``out/report.md``; returns the report text.

    The four runs are saved under ``out/runs/``, with ``metrics.json`` and (if ``plots``)
    the figures; nothing is written before all runs have finished.
    """
    results, walls = _compare_runs(sc, seed=seed, planner=planner, progress=progress)
    figs = COMPARE_FIGURES if plots else ()
    text = _compare_report(sc, results, walls, seed=seed, planner=planner, figs=figs)
    _write_compare(Path(out), results, text, plots)
    return text


def _cmd_compare(args: argparse.Namespace) -> int:
    sc = _scenario(args)
    out = _output(args, f"fimrs-out/{sc.name}-compare")
    results, walls = _compare_runs(
        sc, seed=args.seed, planner=args.planner, progress=not args.quiet
    )
    figs = () if args.no_plots else COMPARE_FIGURES
    text = _compare_report(sc, results, walls, seed=args.seed, planner=args.planner, figs=figs)
    print(text, flush=True)
    with out.writing() as d:
        _write_compare(d, results, text, not args.no_plots)
    print(f"\nwrote {d}/report.md")
    return 0


def _draw_guess(sc: Scenario, seed: int) -> Scenario:
    """A physical initial guess drawn from the scenario's prior (redrawn until physical)."""
    rng = np.random.default_rng([seed, 7919])
    th0, sd = np.asarray(sc.estimator.theta0), np.asarray(sc.estimator.theta_std0)
    for _ in range(1000):
        th = th0 + sd * rng.standard_normal(th0.size)
        if np.all(th > 0.1 * th0) and nonphysical_theta(sc.model.kind, th) is None:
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


_MC_KEYS = (
    "theta_error_pct.",
    "theta_std_final.",
    "position_error_final",
    "attitude_error_final_deg",
    "time_to_goal",
    "settle_time",
    "fuel",
    "planner_solve_time_median",
)


def _print_summary(summary: dict[str, dict[str, float]], runs: int) -> None:
    print(f"| metric ({runs} runs) | median | p10 | p90 | missing |")
    print("|---|---:|---:|---:|---:|")
    for k, s in summary.items():
        if k.startswith(_MC_KEYS):
            print(f"| {k} | {s['median']:.4g} | {s['p10']:.4g} | {s['p90']:.4g} | {s['missing']} |")


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    sc = _scenario(args)
    out = _output(args, args.out) if args.out else None
    log = None
    if out is not None:
        out.claim()
        log = out.path / "runs.jsonl"
    t0 = time.perf_counter()
    try:
        with out.writing() if out is not None else contextlib.nullcontext():
            summary = montecarlo(
                sc,
                runs=args.runs,
                jobs=args.jobs,
                seed=args.seed,
                info=not args.no_info,
                update=not args.no_update,
                planner=args.planner,
                vary_guess=args.vary_guess,
                progress=not args.quiet,
                log=log,
            )
    except CampaignInterrupted as exc:
        _print_summary(exc.summary, exc.finished)
        where = f"finished runs are in {exc.log}" if exc.log else "pass --out to keep them"
        print(f"\ninterrupted after {exc.finished} of {exc.total} runs; {where}")
        return 130
    except RunError as exc:
        if log is not None:
            exc.args = (f"{exc.args[0]}; the runs finished before it are in {log}",)
        raise
    wall = time.perf_counter() - t0
    _print_summary(summary, args.runs)
    print(f"\n{args.runs} runs with {args.jobs} job(s) in {wall:.1f} s", flush=True)
    if out is not None:
        with out.writing() as d:
            _write_text(d / "montecarlo.json", json.dumps(summary, indent=2) + "\n")
    return 0


# --------------------------------------------------------------------------- parser


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="fimrs", description="Information-aware planning: the closed loop of NMPC and UKF."
    )
    sub = ap.add_subparsers(dest="command", required=True)

    def common(p: argparse.ArgumentParser, *, flags: bool) -> None:
        p.add_argument("scenario", help="shipped scenario name or path to a TOML file")
        p.add_argument("--seed", type=int, default=0, help="measurement-noise seed")
        p.add_argument("--planner", choices=("rti", "sqp", "ipopt"), default="rti")
        p.add_argument("--out", help="output directory (refused if it already holds files)")
        p.add_argument(
            "--force",
            action="store_true",
            help="replace the previous fimrs results in --out",
        )
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="override a scenario entry (TOML value), e.g. planner.horizon=20",
        )
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        if flags:
            p.add_argument("--no-info", action="store_true", help="γ = 0 (no information)")
            p.add_argument(
                "--no-update", action="store_true", help="plan with the frozen initial guess"
            )

    sub.add_parser("scenarios", help="list the shipped scenarios").set_defaults(func=_cmd_scenarios)
    p = sub.add_parser("run", help="simulate one closed loop; write result, metrics, plots")
    common(p, flags=True)
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("compare", help="the paper's T1 and T2; writes report.md")
    common(p, flags=False)
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(func=_cmd_compare)
    p = sub.add_parser("montecarlo", help="seeded runs in parallel; median and spread")
    common(p, flags=True)
    p.add_argument("--runs", type=int, required=True)
    p.add_argument("--jobs", type=int, default=1, help="parallel processes")
    p.add_argument(
        "--vary-guess",
        action="store_true",
        help="also draw each run's initial guess from the prior",
    )
    p.set_defaults(func=_cmd_montecarlo)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fimrs`` command."""
    args = _parser().parse_args(argv)
    if getattr(args, "runs", 1) < 1 or getattr(args, "jobs", 1) < 1:
        print("fimrs: error: --runs and --jobs must be >= 1", file=sys.stderr)
        return 2
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("fimrs: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        code = _exit_code(exc)
        if code is None:
            raise  # a bug: keep the traceback
        print(f"fimrs: error: {exc}", file=sys.stderr)
        return code


def _exit_code(exc: Exception) -> int | None:
    """The exit status of an expected failure, or None for an unexpected exception."""
    if isinstance(exc, CliError):
        return exc.code
    if isinstance(exc, RunError):
        return 2 if exc.bad_input else 1
    if isinstance(exc, NumericalError):
        return 1
    if isinstance(exc, (FimrsError, ScenarioError, ValueError)):  # includes UnicodeDecodeError
        return 2
    if isinstance(exc, OSError):
        return 1
    return None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
