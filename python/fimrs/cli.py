"""The ``fimrs`` command line: run, compare, montecarlo, scenarios, scenario.

::

    fimrs --version
    fimrs scenarios                               # the shipped scenarios and their files
    fimrs scenario show paper-6dof                # print a scenario file
    fimrs scenario reference                      # the scenario format, as Markdown
    fimrs run paper-6dof [--no-info] [--no-update] [--seed N] [--planner rti|sqp] [--out DIR]
    fimrs compare paper-6dof [--out DIR]          # the paper's T1 and T2, report.md + figures
    fimrs compare paper-6dof --format pdf         # figures as PDF (or svg; --dpi N for png)
    fimrs compare payload-grasp [--out DIR]       # grasps: detection, information, announced
    fimrs montecarlo paper-6dof --runs 20 [--jobs 2 | --scheduler tcp://HOST:8786] [--out DIR]
    fimrs montecarlo paper-6dof --runs 20 --grid planner.gamma.scale=0,0.5,1,2 [--out DIR]

Every command that takes a scenario also takes ``--set KEY=VALUE`` (repeatable) to override a
scenario entry with a TOML value, e.g. ``--set t_final=20 --set planner.horizon=20``.

Results are never mixed: an output directory that already holds files is refused unless
``--force`` is given (then fimrs's previous outputs in it are removed first). The output
directory is checked before anything is simulated, metrics are printed before anything is
written, and ``montecarlo`` appends each finished run to ``runs.jsonl`` as it finishes, so
an interrupted campaign (Ctrl-C, exit status 130) keeps every finished run; at the end it
writes the per-run table (``runs.csv``, ``runs.parquet`` with pyarrow), the summary
(``montecarlo.json``, or ``sweep.json`` per grid cell) and ``distributions.png``.

Exit status: 0 on success, 2 for bad input (scenario, overrides, arguments, an occupied
output directory), 1 for other failures (a numerical failure, an unwritable output), 130
when interrupted.

The work itself lives elsewhere: :mod:`fimrs._output` (the output directory),
:mod:`fimrs.compare` (the ``compare`` experiment), :mod:`fimrs.campaign` (Monte Carlo
campaigns and sweeps) and :mod:`fimrs.campaign_io` (their files); this module parses the
arguments, runs a command and maps its failure to an exit status.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from fimrs._core import FimrsError, NumericalError, __version__
from fimrs._dask import MissingDependency, import_distributed
from fimrs._output import (  # re-exported: OUTPUT_PATTERNS, as before the split
    OUTPUT_PATTERNS,  # noqa: F401
    CliError,
    _Output,
    _plots,
    _write_text,
)
from fimrs._plotstyle import FORMATS
from fimrs.campaign import (
    CampaignInterrupted,
    RunError,
    _print_summary,
    _print_sweep,
    montecarlo,
    sweep,
)
from fimrs.campaign_io import read_runs, write_outputs
from fimrs.compare import (  # re-exported: RUNS and _warnings_section, as before the split
    COMPARE_FIGURES,  # noqa: F401
    RUNS,  # noqa: F401
    _compare_report,
    _compare_runs,
    _param_names,
    _warnings_section,  # noqa: F401
    _write_compare,
    compare,
    figure_names,
)
from fimrs.metrics import metrics_table
from fimrs.scenario import (
    Scenario,
    ScenarioError,
    list_scenarios,
    load_scenario,
    nested_overrides,
    scenario_file,
    scenario_path,
    tomllib,
)

__all__ = [
    "main",
    "parse_overrides",
    "parse_grid",
    "compare",
    "montecarlo",
    "sweep",
    "CliError",
    "RunError",
    "CampaignInterrupted",
]


# --------------------------------------------------------------------------- helpers


def _toml_value(raw: str) -> Any:
    """A TOML value (``20``, ``0.5``, ``[1, 2]``, ``"rti"``), or the text itself."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["planner.horizon=20", "t_final=10"]`` → nested dict (values parsed as TOML)."""
    pairs = []
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(f"--set {item!r}: expected KEY=VALUE")
        pairs.append((key.strip(), _toml_value(raw)))
    return nested_overrides(pairs)


_GRID_FORM = "KEY=VALUE,VALUE,... (e.g. planner.gamma.scale=0,0.5,1,2)"


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``["planner.gamma.scale=0,0.5,1"]`` → ``{"planner.gamma.scale": [0, 0.5, 1]}``.

    The values are a TOML array's items (``0,0.5``, ``"a","b"``, ``[1,2],[3,4]``); failing
    that, the comma-separated texts, each parsed as an ``--set`` value (``paper,zero``).

    Parameters
    ----------
    items : sequence of str
        One ``KEY=VALUE,VALUE,...`` per key (the ``--grid`` arguments).

    Returns
    -------
    dict of str to list
        The grid of :func:`fimrs.sweep`, keys in the given order.

    Raises
    ------
    ScenarioError
        A malformed item, a value missing, or a key given twice.
    """
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, raw = (part.strip() for part in item.partition("="))
        if not sep or not key or not raw:
            raise ScenarioError(f"--grid: expected {_GRID_FORM}, got {item!r}")
        if key in grid:
            raise ScenarioError(f"--grid: {key} given twice; list all its values in one --grid")
        try:
            values = tomllib.loads(f"v = [{raw}]")["v"]
        except tomllib.TOMLDecodeError:
            values = [_toml_value(v.strip()) for v in raw.split(",")]
        if not values or any(v == "" for v in values):
            raise ScenarioError(f"--grid: expected {_GRID_FORM} without empty values, got {item!r}")
        grid[key] = values
    return grid


def _scenario(args: argparse.Namespace) -> Scenario:
    sc = load_scenario(args.scenario)
    if args.set:
        sc = sc.updated(parse_overrides(args.set))
    return sc


def _output(args: argparse.Namespace, default: str) -> _Output:
    out = _Output(args.out or default, args.force)
    out.check()
    return out


# --------------------------------------------------------------------------- commands


def _cmd_scenarios(args: argparse.Namespace) -> int:
    """List the shipped scenarios: name, description, and the file's path."""
    shipped = list_scenarios()
    width = max(map(len, shipped), default=0)
    for name, desc in shipped.items():
        print(f"{name:{width}s}  {desc}")
        print(f"{'':{width}s}  {scenario_path(name)}")
    return 0


def _cmd_scenario_show(args: argparse.Namespace) -> int:
    """Print a scenario file (a shipped one by name, or a path)."""
    path = scenario_file(args.name)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read scenario file {str(path)!r}: {exc}") from None
    sys.stdout.write(text)
    return 0


def _cmd_scenario_reference(args: argparse.Namespace) -> int:
    """Print the scenario format's reference (Markdown, generated from the validator)."""
    from fimrs.scenario_schema import render_markdown

    sys.stdout.write(render_markdown())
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
            _plots().save_all(r, d, fmt=args.format, dpi=args.dpi)
    print(f"wrote {d}/")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    sc = _scenario(args)
    out = _output(args, f"fimrs-out/{sc.name}-compare")
    results, walls = _compare_runs(
        sc, seed=args.seed, planner=args.planner, progress=not args.quiet
    )
    figs = () if args.no_plots else figure_names(sc, args.format)
    report = _compare_report(sc, results, walls, seed=args.seed, planner=args.planner, figs=figs)
    # the terminal gets the report without its Markdown image links: the figures' paths
    # are printed once they are written
    text = _compare_report(sc, results, walls, seed=args.seed, planner=args.planner, figs=())
    print(text, flush=True)
    with out.writing() as d:
        _write_compare(d, results, report, not args.no_plots, fmt=args.format, dpi=args.dpi)
    print(f"\nwrote {d / 'report.md'}")
    for name in figs:
        print(f"figure: {d / name}")
    return 0


def _check_campaign_args(args: argparse.Namespace) -> dict[str, list[Any]] | None:
    """The ``--grid`` (None without one), checked with the other campaign arguments before
    anything runs."""
    if args.scheduler is not None:
        import_distributed()
    if args.scheduler is not None and args.jobs is not None:
        raise CliError(
            "--jobs sets local worker processes; with --scheduler the Dask cluster's workers "
            "run the runs (drop --jobs)",
            2,
        )
    if not args.grid:
        return None
    grid = parse_grid(args.grid)
    fixed = {item.partition("=")[0].strip() for item in args.set}
    both = [k for k in grid if k in fixed]
    if both:
        raise CliError(f"--grid {both[0]}: also given with --set; give it in one place", 2)
    return grid


def _run_campaign(
    args: argparse.Namespace, sc: Scenario, grid: dict[str, list[Any]] | None, log: Any
) -> Any:
    """:func:`montecarlo`, or :func:`sweep` with a grid, with the command's options."""
    common = {
        "seed": args.seed,
        "client": args.scheduler,
        "jobs": args.jobs,
        "info": not args.no_info,
        "update": not args.no_update,
        "planner": args.planner,
        "progress": not args.quiet,
        "log": log,
    }
    if grid is None:
        return montecarlo(sc, runs=args.runs, vary_guess=args.vary_guess, **common)
    vary = ("noise", "guess") if args.vary_guess else "noise"
    return sweep(sc, grid, runs=args.runs, vary=vary, **common)


def _interrupted(exc: CampaignInterrupted) -> int:
    if isinstance(exc.summary, list):
        _print_sweep(exc.summary)
    else:
        _print_summary(exc.summary, exc.finished)
    where = f"finished runs are in {exc.log}" if exc.log else "pass --out to keep them"
    print(f"\ninterrupted after {exc.finished} of {exc.total} runs; {where}")
    return 130


def _where(args: argparse.Namespace) -> str:
    if args.scheduler is not None:
        return f"on the Dask scheduler at {args.scheduler}"
    return f"with {args.jobs or 1} job(s)"


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    sc = _scenario(args)
    grid = _check_campaign_args(args)
    out = _output(args, args.out) if args.out else None
    log = None
    if out is not None:
        out.claim()
        log = out.path / "runs.jsonl"
    t0 = time.perf_counter()
    try:
        with out.writing() if out is not None else contextlib.nullcontext():
            result = _run_campaign(args, sc, grid, log)
    except CampaignInterrupted as exc:
        return _interrupted(exc)
    except RunError as exc:
        if log is not None:
            exc.args = (f"{exc.args[0]}; the runs finished before it are in {log}",)
        raise
    wall = time.perf_counter() - t0
    if grid is None:
        _print_summary(result, args.runs)
        runs = f"{args.runs} runs"
    else:
        _print_sweep(result)
        runs = f"{len(result)} cells x {args.runs} runs"
    print(f"\n{runs} {_where(args)} in {wall:.1f} s", flush=True)
    if out is not None:
        with out.writing() as d:
            results = {"summary": result} if grid is None else {"cells": result}
            records = read_runs(d / "runs.jsonl")
            write_outputs(
                d, records, figure=not args.no_plots, fmt=args.format, dpi=args.dpi, **results
            )
        print(f"wrote {d}/")
    return 0


# --------------------------------------------------------------------------- parser


class _FORMATTER(argparse.ArgumentDefaultsHelpFormatter):
    """Help that shows each option's default, unless it has none (None, a flag's False, an
    empty list)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False or action.default == []:
            return action.help
        return super()._get_help_string(action)


def _common_args(
    p: argparse.ArgumentParser, *, flags: bool, out: str, seed: str = "measurement-noise seed"
) -> None:
    """The arguments of every command that takes a scenario (``flags``: ``--no-info``,
    ``--no-update``; ``out``: what happens without ``--out``; ``seed``: the help of
    ``--seed``)."""
    p.add_argument("scenario", help="shipped scenario name or path to a TOML file")
    p.add_argument("--seed", type=int, default=0, help=seed)
    p.add_argument(
        "--planner",
        choices=("rti", "sqp", "ipopt"),
        default="rti",
        help="real-time iteration, SQP to convergence, or the casadi/IPOPT reference",
    )
    p.add_argument(
        "--out",
        help=f"output directory, refused if it already holds files (default: {out})",
    )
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
        help="override a scenario entry (TOML value), e.g. planner.horizon=20; repeatable",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    if flags:
        p.add_argument("--no-info", action="store_true", help="γ = 0 (no information)")
        p.add_argument(
            "--no-update", action="store_true", help="plan with the frozen initial guess"
        )


def _positive_dpi(text: str) -> float:
    """``--dpi``: a positive number."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _figure_args(p: argparse.ArgumentParser, what: str = "the figures") -> None:
    """``--no-plots``, ``--format`` and ``--dpi`` of a command that writes figures."""
    p.add_argument("--no-plots", action="store_true", help=f"do not write {what}")
    p.add_argument(
        "--format",
        choices=FORMATS,
        default="png",
        help=f"file format of {what}",
    )
    p.add_argument(
        "--dpi",
        type=_positive_dpi,
        default=150.0,
        help=f"resolution of {what} (raster parts) in dots per inch",
    )


def _scenario_parser(sub: Any) -> None:
    """``fimrs scenario show NAME`` and ``fimrs scenario reference``."""
    p = sub.add_parser(
        "scenario", help="print a scenario file or the scenario format", formatter_class=_FORMATTER
    )
    actions = p.add_subparsers(dest="action", required=True)
    show = actions.add_parser("show", help="print a scenario file", formatter_class=_FORMATTER)
    show.add_argument("name", help="shipped scenario name or path to a TOML file")
    show.set_defaults(func=_cmd_scenario_show)
    ref = actions.add_parser(
        "reference",
        help="print the reference of every scenario key (Markdown)",
        formatter_class=_FORMATTER,
    )
    ref.set_defaults(func=_cmd_scenario_reference)


def _parser() -> argparse.ArgumentParser:
    """The ``fimrs`` argument parser: one subcommand per ``_cmd_*`` function."""
    ap = argparse.ArgumentParser(
        prog="fimrs",
        description="Information-aware planning: the closed loop of NMPC and UKF.",
        formatter_class=_FORMATTER,
    )
    ap.add_argument("--version", action="version", version=f"fimrs {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser(
        "scenarios", help="list the shipped scenarios and their files", formatter_class=_FORMATTER
    ).set_defaults(func=_cmd_scenarios)
    _scenario_parser(sub)
    p = sub.add_parser(
        "run",
        help="simulate one closed loop; write result, metrics, plots",
        formatter_class=_FORMATTER,
    )
    _common_args(p, flags=True, out="fimrs-out/NAME, NAME the scenario's name")
    _figure_args(p)
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser(
        "compare",
        help="the paper's T1 and T2 (with grasp events: change detection vs announced); "
        "writes report.md",
        formatter_class=_FORMATTER,
    )
    _common_args(p, flags=False, out="fimrs-out/NAME-compare")
    _figure_args(p)
    p.set_defaults(func=_cmd_compare)
    p = sub.add_parser(
        "montecarlo",
        help="seeded runs (local processes or a Dask cluster), optionally over a grid of "
        "scenario values; median and spread, per-run table, distributions",
        formatter_class=_FORMATTER,
    )
    _common_args(
        p,
        flags=True,
        out="none, nothing is written",
        seed="the campaign's seed (the runs' seeds are spawned from it)",
    )
    _campaign_args(p)
    _figure_args(p, what="the distribution figure")
    p.set_defaults(func=_cmd_montecarlo)
    return ap


def _campaign_args(p: argparse.ArgumentParser) -> None:
    """The arguments of ``montecarlo`` beyond the common ones."""
    p.add_argument("--runs", type=int, required=True, help="runs (per grid cell)")
    p.add_argument("--jobs", type=int, default=None, help="local worker processes (1 if not given)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster of this scheduler, e.g. tcp://10.0.0.5:8786 (needs pip "
        'install "fimrs[dask]")',
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="sweep a scenario entry over these TOML values, e.g. planner.gamma.scale=0,0.5,1,2 "
        "(repeatable: the cross product), each cell with the same seeds",
    )
    p.add_argument(
        "--vary-guess",
        action="store_true",
        help="also draw each run's initial guess from the prior",
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fimrs`` command."""
    args = _parser().parse_args(argv)
    jobs = getattr(args, "jobs", None)
    if getattr(args, "runs", 1) < 1 or (jobs is not None and jobs < 1):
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
    if isinstance(exc, MissingDependency):
        return 1
    if isinstance(exc, NumericalError):
        return 1
    if isinstance(exc, (FimrsError, ScenarioError, ValueError)):  # includes UnicodeDecodeError
        return 2
    if isinstance(exc, OSError):
        return 1
    return None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
