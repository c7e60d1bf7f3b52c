"""The ``fimrs`` command line: run, compare, montecarlo, scenarios.

::

    fimrs scenarios
    fimrs run paper-6dof [--no-info] [--no-update] [--seed N] [--planner rti|sqp] [--out DIR]
    fimrs compare paper-6dof [--out DIR]          # the paper's T1 and T2, report.md + figures
    fimrs montecarlo paper-6dof --runs 20 [--jobs 2]

Every command that takes a scenario also takes ``--set KEY=VALUE`` (repeatable) to override a
scenario entry with a TOML value, e.g. ``--set t_final=20 --set planner.horizon=20``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from fimrs.metrics import metrics_table
from fimrs.scenario import (
    Scenario,
    ScenarioError,
    list_scenarios,
    load_scenario,
    nonphysical_theta,
    tomllib,
)

__all__ = ["main", "parse_overrides", "compare", "montecarlo"]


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


# --------------------------------------------------------------------------- commands


def _cmd_scenarios(args: argparse.Namespace) -> int:
    for name, desc in list_scenarios().items():
        print(f"{name:12s}  {desc}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from fimrs.sim import simulate

    sc = _scenario(args)
    out = Path(args.out or f"fimrs-out/{sc.name}")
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
    r.save(out / "result")
    (out / "metrics.json").write_text(json.dumps(r.metrics, indent=2) + "\n", encoding="utf-8")
    if not args.no_plots:
        _plots().save_all(r, out)
    label = ("info" if not args.no_info else "γ=0") + (", frozen" if args.no_update else "")
    print(metrics_table({label: r.metrics}, _param_names(sc)))
    print(f"\n{sc.name}: {len(r.t_plan)} planning steps in {wall:.2f} s; wrote {out}/")
    return 0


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
    model, both with information) and write ``out/report.md``; returns the report text."""
    from fimrs.sim import simulate

    out.mkdir(parents=True, exist_ok=True)
    results = {}
    walls = {}
    for label, (info, update) in RUNS.items():
        t0 = time.perf_counter()
        results[label] = simulate(
            sc, info=info, update=update, seed=seed, planner=planner, progress=progress
        )
        walls[label] = time.perf_counter() - t0
        slug = label.replace("γ=0", "gamma0").replace(", ", "-")
        results[label].save(out / "runs" / slug)
    metrics = {k: r.metrics for k, r in results.items()}
    figs: list[str] = []
    if plots:
        p = _plots()
        t1 = {k: results[k] for k in ("info, updating", "γ=0, updating")}
        t2 = {k: results[k] for k in ("info, updating", "info, frozen")}
        named = {
            "t1-parameters.png": p.plot_parameters(t1),
            "t1-trajectory.png": p.plot_trajectory(t1),
            "t2-tracking.png": p.plot_tracking(t2),
            "t2-parameters.png": p.plot_parameters(t2),
            "gamma.png": p.plot_gamma(results),
            "inputs-info.png": p.plot_inputs(results["info, updating"]),
            "inputs-gamma0.png": p.plot_inputs(results["γ=0, updating"]),
        }
        for name, fig in named.items():
            fig.savefig(out / name, dpi=72)
            figs.append(name)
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
    ]
    if figs:
        lines += ["## Figures", ""] + [f"![{f[:-4]}]({f})" for f in figs] + [""]
    text = "\n".join(lines)
    (out / "report.md").write_text(text, encoding="utf-8")
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n", encoding="utf-8")
    return text


def _cmd_compare(args: argparse.Namespace) -> int:
    sc = _scenario(args)
    out = Path(args.out or f"fimrs-out/{sc.name}-compare")
    text = compare(
        sc,
        out,
        seed=args.seed,
        planner=args.planner,
        progress=not args.quiet,
        plots=not args.no_plots,
    )
    print(text)
    print(f"\nwrote {out}/report.md")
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


def _mc_one(job: tuple[Scenario, int, bool, bool, str, bool]) -> dict[str, Any]:
    from fimrs.sim import simulate

    sc, seed, info, update, planner, vary = job
    if vary:
        sc = _draw_guess(sc, seed)
    r = simulate(sc, info=info, update=update, seed=seed, planner=planner)
    return r.metrics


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
) -> dict[str, dict[str, float]]:
    """Seeded variations (measurement noise, optionally the initial guess) in parallel
    processes; returns median, 10th/90th percentiles and NaN count of every metric."""
    from tqdm.auto import tqdm

    jobs_list = [(sc, seed + i, info, update, planner, vary_guess) for i in range(runs)]
    if jobs <= 1:
        results = [_mc_one(j) for j in tqdm(jobs_list, disable=not progress, desc="runs")]
    else:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as ex:
            results = list(
                tqdm(ex.map(_mc_one, jobs_list), total=runs, disable=not progress, desc="runs")
            )
    flat = [_flatten(m) for m in results]
    summary: dict[str, dict[str, float]] = {}
    for key in flat[0]:
        vals = np.array([f.get(key, math.nan) for f in flat])
        ok = vals[np.isfinite(vals)]
        summary[key] = {
            "median": float(np.median(ok)) if ok.size else math.nan,
            "p10": float(np.percentile(ok, 10)) if ok.size else math.nan,
            "p90": float(np.percentile(ok, 90)) if ok.size else math.nan,
            "missing": int(vals.size - ok.size),
        }
    return summary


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


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    sc = _scenario(args)
    t0 = time.perf_counter()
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
    )
    wall = time.perf_counter() - t0
    print(f"| metric ({args.runs} runs) | median | p10 | p90 | missing |")
    print("|---|---:|---:|---:|---:|")
    for k, s in summary.items():
        if k.startswith(_MC_KEYS):
            print(f"| {k} | {s['median']:.4g} | {s['p10']:.4g} | {s['p90']:.4g} | {s['missing']} |")
    print(f"\n{args.runs} runs with {args.jobs} job(s) in {wall:.1f} s")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "montecarlo.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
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
        p.add_argument("--out", help="output directory")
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
    except ScenarioError as exc:
        print(f"fimrs: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
