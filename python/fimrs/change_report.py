"""The text of the ``compare`` report of a scenario with grasps: the metrics of parameter
changes per run and the claims of the scenario's ``[claims]`` table."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from fimrs._output import _figures_section, _wall_time_line
from fimrs.compare_changes import CHANGE_RUNS, grasp_times
from fimrs.scenario import Scenario

__all__ = ["change_table", "change_claims", "change_report"]


def _fmt(v: Any, spec: str, missing: str = "never") -> str:
    return missing if v is None else format(v, spec)


def _rows(m: dict[str, Any], names: Sequence[str], detect: bool) -> list[tuple[str, str]]:
    """The rows of one run: detection (n/a without a detector), recovery, consistency,
    tracking, fuel."""
    c = m["changes"]
    delay = _fmt(c["detection_delay_max_s"], ".1f", "missed") if detect else "n/a"
    rows = [
        ("detection delay, worst [s]", delay),
        ("false alarms", str(c["false_alarms"]) if detect else "n/a"),
        ("back within tolerance, worst [s]", _fmt(c["recovery_time_max_s"], ".1f")),
        ("mean NEES / nθ, whole run", _fmt(c["nees_mean_per_parameter"], ".3g")),
        ("mean NEES / nθ, outside changes", _fmt(c["nees_outside_changes_per_parameter"], ".3g")),
    ]
    rows += [
        (f"{n} final |error| / tolerance", f"{c['error_over_tolerance_final'][n]:.2f}")
        for n in names
    ]
    rows += [
        ("settled from [s]", _fmt(m["settle_time_s"], ".1f")),
        ("final position error [mm]", f"{1e3 * m['final_position_error_m']:.3g}"),
        ("final attitude error [deg]", f"{m['final_attitude_error_deg']:.3g}"),
        ("fuel ∫‖F‖₁dt [N s]", f"{m['fuel_force_Ns']:.3g}"),
        ("fuel ∫‖τ‖₁dt [N m s]", f"{m['fuel_torque_Nms']:.3g}"),
    ]
    return rows


def change_table(metrics: dict[str, dict[str, Any]], names: Sequence[str]) -> str:
    """A Markdown table with one column per run (``{label: metrics}``)."""
    labels = list(metrics)
    cols = [_rows(metrics[k], names, _detects(k)) for k in labels]
    lines = ["| metric | " + " | ".join(labels) + " |", "|---|" + "---:|" * len(labels)]
    for i, (row, _) in enumerate(cols[0]):
        lines.append(f"| {row} | " + " | ".join(col[i][1] for col in cols) + " |")
    return "\n".join(lines)


def _detects(label: str) -> bool:
    """The run of this label has a change detector."""
    return label in CHANGE_RUNS and CHANGE_RUNS[label].detect


def _verdict(ok: bool) -> str:
    return f"**{'holds' if ok else 'fails'}**"


def _detection_claims(claims: Any, metrics: dict[str, dict[str, Any]]) -> list[str]:
    """Detection delay and false alarms of the runs with a detector."""
    lines = []
    for label, m in metrics.items():
        if not _detects(label):
            continue
        c = m["changes"]
        if claims.detection_delay is not None:
            d = c["detection_delay_max_s"]
            ok = d is not None and d <= claims.detection_delay
            lines.append(
                f"- {label}: every grasp detected within {claims.detection_delay:g} s: worst "
                f"delay {_fmt(d, '.1f', 'missed')} s: {_verdict(ok)}"
            )
        if claims.false_alarms is not None:
            n = c["false_alarms"]
            lines.append(
                f"- {label}: at most {claims.false_alarms} false alarm(s): {n} "
                f"({', '.join(f'{x:.1f} s' for x in c['false_alarm_times_s']) or 'none'}): "
                f"{_verdict(n <= claims.false_alarms)}"
            )
    return lines


def _learning_claims(claims: Any, metrics: dict[str, dict[str, Any]]) -> list[str]:
    """Recovery time and consistency of the run with detection and information."""
    a = metrics["detection, info"]["changes"]
    lines = []
    if claims.recovery_time is not None:
        r = a["recovery_time_max_s"]
        ok = r is not None and r <= claims.recovery_time
        others = ", ".join(
            f"{k} {_fmt(m['changes']['recovery_time_max_s'], '.1f')}"
            for k, m in metrics.items()
            if k != "detection, info"
        )
        lines.append(
            f"- detection, info: every parameter back within tolerance within "
            f"{claims.recovery_time:g} s of each grasp: worst {_fmt(r, '.1f')} s "
            f"({others}): {_verdict(ok)}"
        )
    if claims.nees is not None:
        n = a["nees_outside_changes_per_parameter"]
        ok = n is not None and n <= claims.nees
        c = metrics["constant θ"]["changes"]["nees_outside_changes_per_parameter"]
        lines.append(
            f"- detection, info: mean NEES per parameter outside the changes' windows "
            f"{_fmt(n, '.3g')} (claim ≤ {claims.nees:g}; the constant-θ UKF: "
            f"{_fmt(c, '.3g')}): {_verdict(ok)}"
        )
    return lines


def change_claims(sc: Scenario, metrics: dict[str, dict[str, Any]]) -> list[str]:
    """The claims of ``sc.claims`` checked against the runs' metrics (none: a note)."""
    lines = _detection_claims(sc.claims, metrics) + _learning_claims(sc.claims, metrics)
    return lines or ["- the scenario has no `[claims]` thresholds"]


def change_report(
    sc: Scenario,
    results: dict[str, Any],
    walls: dict[str, float],
    *,
    seed: int,
    planner: str,
    figs: Sequence[str],
    warnings: list[str],
) -> str:
    """The text of ``report.md`` of a scenario with grasps."""
    from fimrs.compare import _param_names

    metrics = {k: r.metrics for k, r in results.items()}
    tol = sc.metrics
    grasps = ", ".join(f"{t:g} s" for t in grasp_times(results))
    lines = [
        f"# fimrs compare {sc.name}",
        "",
        sc.description,
        "",
        f"Seed {seed}, planner `{planner}`, {sc.t_final:g} s, NMPC at {1 / sc.planner.dt:g} Hz "
        f"(horizon {sc.planner.horizon} x {sc.planner.dt:g} s), UKF at "
        f"{sc.estimator.rate_hz:g} Hz, plant `{sc.plant.kind}`. Grasps at {grasps}.",
        "",
        "- **detection, info**: the UKF's change detector, information weighting on.",
        "- **detection, γ=0**: the same detector, no information weighting.",
        "- **constant θ**: a UKF that assumes constant parameters (no detector).",
        "- **announced**: the estimator is told of each grasp (its parameter covariance "
        "restarts), no detector.",
        "",
        f"Within tolerance: mass within {100 * tol.mass_rel_tol:g}%, centre of mass within "
        f"{1e3 * tol.com_tol:g} mm, inertia entries within {100 * tol.inertia_rel_tol:g}% of "
        f"the largest principal moment, and every error within {tol.sigma_tol:g}σ. A "
        f"detection within {tol.detection_window:g} s of a grasp is the grasp's; any other "
        "is a false alarm.",
        "",
        change_table(metrics, _param_names(sc)),
        "",
        _wall_time_line(walls),
        "",
        "## Claims",
        "",
        "The thresholds of the scenario's `[claims]` table, checked against the table above.",
        "",
        *change_claims(sc, metrics),
        "",
        *warnings,
    ]
    return "\n".join(lines + _figures_section(list(figs)))
