"""The ``compare`` experiment: the paper's T1 and T2, as ``report.md`` with figures.

Four closed loops (:data:`RUNS`: information or γ = 0, updating or frozen model) on one
scenario and seed; the report holds their metrics table, the paper's claims checked
against those metrics, each run's estimator warnings, and the figures
(:data:`COMPARE_FIGURES`).

A scenario with grasp events (its parameters change during the run) gets the comparison
of :mod:`fimrs.compare_changes` instead: detection with and without information, a
constant-parameter UKF, and announced grasps, with the claims of its ``[claims]`` table.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fimrs import compare_changes as changes
from fimrs._output import _figures_section, _plots, _wall_time_line, _write_text
from fimrs.change_report import change_report
from fimrs.metrics import metrics_table
from fimrs.models import torque_inputs
from fimrs.scenario import Scenario

__all__ = ["compare", "RUNS", "COMPARE_FIGURES", "CAPTIONS", "figure_names", "weak_parameter"]


#: The four runs of ``compare``: label → (information weighting, model updating).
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
    lines = _t1_claims(sc, a, b) + _t2_claims(sc, a, c, m["γ=0, frozen"])
    model = sc.model.describe()
    torques = [model.input_names[i] for i in torque_inputs(model)]
    if model.quaternion is None and len(model.angles) == 1 and len(torques) == 1:
        # a planar robot: its one torque is what the information term excites
        dof = len(model.positions) + 1
        (key,) = torques
        ta, tb = a["max_abs_u"][key], b["max_abs_u"][key]
        lines.append(f"- {dof}DoF: max |{key}| {ta:.3g} N m with information, {tb:.3g} with γ = 0")
    return lines


def weak_parameter(sc: Scenario, gamma0: dict[str, Any]) -> str:
    """The parameter that the goal alone barely excites: ``[claims] weak_parameter``, or
    else the one whose final σ relative to its size is largest in the γ = 0 run.

    Parameters
    ----------
    sc : Scenario
    gamma0 : dict
        The metrics of the run with γ = 0 (updating).

    Returns
    -------
    str
        A parameter name of the scenario's model.
    """
    if sc.claims.weak_parameter is not None:
        return sc.claims.weak_parameter
    names = _param_names(sc)
    size = dict(
        zip(names, np.maximum(np.abs(sc.truth.theta), sc.estimator.theta_std0), strict=True)
    )
    return max(names, key=lambda n: gamma0["theta_std_final"][n] / size[n])


def _t1_claims(sc: Scenario, a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """T1 (``a``: information, ``b``: γ = 0, both updating): the weak parameter (which the
    goal alone barely excites), and the others."""
    names, claims = _param_names(sc), sc.claims
    weak = weak_parameter(sc, b)
    err = abs(a["theta_error_pct"][weak])
    ratio = b["theta_std_final"][weak] / a["theta_std_final"][weak]
    ok = err <= claims.weak_error_pct and ratio >= claims.weak_sigma_ratio
    lines = [
        f"- T1: {weak} with information: error {err:.2f}% (claim ≤ {claims.weak_error_pct:g}%), "
        f"σ {a['theta_std_final'][weak]:.3g} vs {b['theta_std_final'][weak]:.3g} with γ = 0, "
        f"ratio {ratio:.1f}x (claim ≥ {claims.weak_sigma_ratio:g}x): "
        f"**{'holds' if ok else 'fails'}**"
    ]
    others = [n for n in names if n != weak]
    if others:
        worst = {
            k: max(abs(v["theta_error_pct"][n]) for n in others)
            for k, v in (("info", a), ("γ=0", b))
        }
        lines.append(
            f"- T1: {', '.join(others)} learned in both: worst error {worst['info']:.2f}% "
            f"(info), {worst['γ=0']:.2f}% (γ = 0)"
        )
    return lines


def _settled(x: dict[str, Any]) -> str:
    """Whether and when a run settled within the goal region."""
    s = x["settle_time_s"]
    return "never settles" if s is None else f"settled (within the goal region) from {s:.1f} s"


def _errors(x: dict[str, Any], which: str = "final") -> str:
    """A run's final (or last-20% largest) position and attitude errors, in mm and degrees."""
    if which == "final":
        pos, att = x["final_position_error_m"], x["final_attitude_error_deg"]
    else:
        pos, att = x["max_position_error_last20pct_m"], x["max_attitude_error_last20pct_deg"]
    return f"{1e3 * pos:.3g} mm, {att:.3g}°"


def _t2_claims(sc: Scenario, a: dict[str, Any], c: dict[str, Any], d: dict[str, Any]) -> list[str]:
    """T2 (``a``: updating, ``c``: frozen, both with information) and its mechanism
    (``d``: frozen with γ = 0)."""
    reg = sc.goal_region
    lines = [
        f"- T2: updating: {_settled(a)}; final errors {_errors(a)} (region: "
        f"{1e3 * reg.position_tol:g} mm, {reg.attitude_tol_deg:g}°)",
        f"- T2: frozen: {_settled(c)}; final errors {_errors(c)}; max over the last 20%: "
        f"{_errors(c, 'tail')} (updating: {_errors(a, 'tail')})",
    ]
    lines.append(
        f"- T2 mechanism: frozen model with γ = 0: {_settled(d)}; so "
        + (
            "the wrong model alone does not prevent settling: the information term, whose "
            "pull never fades when the prior is not updated, does"
            if d["settle_time_s"] is not None and c["settle_time_s"] is None
            else "the frozen model's tracking is limited by the model error itself"
        )
    )
    return lines


def _param_names(sc: Scenario) -> list[str]:
    """The scenario model's parameter names (the metrics table's columns)."""
    return list(sc.build_model().param_names)


def _input_names(sc: Scenario) -> list[str]:
    """The scenario model's input names."""
    return list(sc.build_model().input_names)


#: The figures of ``compare`` (as PNG, the default format), in the order the report lists
#: them.
COMPARE_FIGURES = (
    "t1-parameters.png",
    "t1-information.png",
    "t1-inputs.png",
    "t1-pose.png",
    "t1-trajectory.png",
    "t2-tracking.png",
    "t2-parameters.png",
    "gamma.png",
)

#: What each figure of the report shows, by file stem.
CAPTIONS = {
    "t1-parameters": "T1: parameter estimates with ±2σ bands against the truth, the learning "
    "transient zoomed in on the left",
    "t1-information": "T1: the unweighted information criterion of each plan and the σ of "
    "each parameter over time",
    "t1-inputs": "T1: the applied inputs of both runs; the highlighted torque is the one only "
    "information weighting commands",
    "t1-pose": "T1: position and attitude over time, per axis",
    "t1-trajectory": "T1: the path (equal axes) with arrows along the body x axis, and a "
    "planar robot's heading over time",
    "t2-tracking": "T2: goal errors with the updating and the frozen model",
    "t2-parameters": "T2: parameter estimates with the updating and the frozen model",
    "gamma": "the information weight γ of every plan, all four runs",
}


def figure_names(sc: Scenario, fmt: str = "png") -> tuple[str, ...]:
    """The figure files that ``compare`` writes for ``sc`` in the format ``fmt``
    (``"png"``, ``"pdf"`` or ``"svg"``)."""
    from fimrs._plotstyle import check_format

    fmt = check_format(fmt)
    names = changes.CHANGE_FIGURES if changes.has_grasps(sc) else COMPARE_FIGURES
    return tuple(f"{Path(n).stem}.{fmt}" for n in names)


def _slug(label: str) -> str:
    """A run label as a file name: ``"γ=0, frozen"`` → ``"gamma0-frozen"``,
    ``"constant θ"`` → ``"constant-theta"``."""
    slug = label.replace("γ=0", "gamma0").replace(", ", "-")
    return slug.replace("θ", "theta").replace(" ", "-")


def _compare_runs(
    sc: Scenario, *, seed: int, planner: str, progress: bool
) -> tuple[dict[str, Any], dict[str, float]]:
    """The four runs of :data:`RUNS` (of :data:`fimrs.compare_changes.CHANGE_RUNS` for a
    scenario with grasps) and their wall times."""
    from fimrs.sim import simulate

    if changes.has_grasps(sc):
        return changes.change_runs(sc, seed=seed, planner=planner, progress=progress)
    results, walls = {}, {}
    for label, (info, update) in RUNS.items():
        t0 = time.perf_counter()
        results[label] = simulate(
            sc, info=info, update=update, seed=seed, planner=planner, progress=progress
        )
        walls[label] = time.perf_counter() - t0
    return results, walls


def _compare_figures(results: dict[str, Any]) -> dict[str, Any]:
    """The figures of :func:`figure_names`, by file stem, in that order."""
    if changes.has_grasps(next(iter(results.values())).scenario):
        return changes.change_figures(results)
    p = _plots()
    t1 = {k: results[k] for k in ("info, updating", "γ=0, updating")}
    t2 = {k: results[k] for k in ("info, updating", "info, frozen")}
    # the torque the information term excites: about z, the last input of both models
    weak = _input_names(next(iter(results.values())).scenario)[-1:]
    figs = {
        "t1-parameters": p.plot_parameters(t1),
        "t1-information": p.plot_information(t1),
        "t1-inputs": p.plot_inputs(t1, highlight=weak),
        "t1-pose": p.plot_pose(t1),
        "t1-trajectory": p.plot_trajectory(t1),
        "t2-tracking": p.plot_tracking(t2),
        "t2-parameters": p.plot_parameters(t2),
        "gamma": p.plot_gamma(results),
    }
    return {Path(name).stem: figs[Path(name).stem] for name in COMPARE_FIGURES}


def _compare_report(
    sc: Scenario,
    results: dict[str, Any],
    walls: dict[str, float],
    *,
    seed: int,
    planner: str,
    figs: Sequence[str],
) -> str:
    """The text of ``report.md``: setup, metrics table, claims, warnings, figures."""
    metrics = {k: r.metrics for k, r in results.items()}
    if changes.has_grasps(sc):
        warnings = _warnings_section(metrics)
        return change_report(
            sc, results, walls, seed=seed, planner=planner, figs=figs, warnings=warnings
        )
    weak = weak_parameter(sc, metrics["γ=0, updating"])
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
        _wall_time_line(walls),
        "",
        "## Claims",
        "",
        "The paper's claims (made for `paper-6dof` and `paper-3dof`), checked against the "
        f"table above; the weakly excited parameter is {weak}"
        + (" (the scenario's `[claims]`)." if sc.claims.weak_parameter else "."),
        "",
        *_claims(sc, metrics),
        "",
        *_warnings_section(metrics),
    ]
    return "\n".join(lines + _figures_section(list(figs), CAPTIONS))


def _warnings_section(metrics: dict[str, dict[str, Any]]) -> list[str]:
    """A "Warnings" section listing each run's estimator warnings (none: no section)."""
    items = [f"- {label}: {w}" for label, m in metrics.items() for w in m.get("warnings", [])]
    return ["## Warnings", "", *items, ""] if items else []


def _write_compare(
    out: Path,
    results: dict[str, Any],
    text: str,
    plots: bool,
    *,
    fmt: str = "png",
    dpi: float | None = 150,
) -> None:
    """Write the runs, the figures (as ``fmt`` at ``dpi``), ``report.md`` and
    ``metrics.json`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    for label, r in results.items():
        r.save(out / "runs" / _slug(label))
    if plots:
        _plots().save_figures(_compare_figures(results), out, fmt=fmt, dpi=dpi)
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
    fmt: str = "png",
    dpi: float | None = 150,
) -> str:
    """Run the paper's T1 (information vs γ = 0, both updating) and T2 (updating vs frozen
    model, both with information) and write ``out/report.md``; returns the report text.

    A scenario with grasp events runs :data:`fimrs.compare_changes.CHANGE_RUNS` instead
    (change detection with and without information, a constant-parameter UKF, announced
    grasps) and checks the claims of its ``[claims]`` table.

    The four runs are saved under ``out/runs/``, with ``metrics.json`` and (if ``plots``)
    the figures; nothing is written before all runs have finished.

    Parameters
    ----------
    sc : Scenario
    out : Path
        The directory to write into (created if missing).
    seed : int
        Measurement-noise seed of all four runs.
    planner : {"rti", "sqp", "ipopt"}
    progress : bool
        Show a progress bar per run.
    plots : bool
        Also write the figures.
    fmt : {"png", "pdf", "svg"}
        The figures' file format (the report links these files).
    dpi : float, optional
        Resolution of raster output.

    Returns
    -------
    str
        The text of ``report.md``.
    """
    from fimrs._plotstyle import check_dpi

    figs = figure_names(sc, fmt) if plots else ()  # bad format or dpi: before the runs
    check_dpi(dpi)
    results, walls = _compare_runs(sc, seed=seed, planner=planner, progress=progress)
    text = _compare_report(sc, results, walls, seed=seed, planner=planner, figs=figs)
    _write_compare(Path(out), results, text, plots, fmt=fmt, dpi=dpi)
    return text
