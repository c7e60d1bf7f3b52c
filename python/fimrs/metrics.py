"""Goal errors and summary metrics of a closed-loop run.

The tracking-error norm uses the quaternion form of the goal error, read from the model's
description (:mod:`fimrs.models`): a quaternion gives ``vec(q_g^* ⊗ q)`` (scalar part
≥ 0), angles a wrapped difference, every other state a plain difference; for RigidBody6
``e = [r − r_g, vec(q_g^* ⊗ q), v − v_g, ω − ω_g]``, for Planar3
``e = [px, py, wrap(ψ), vx, vy, ωz] − goal``. Besides ``‖e‖₂`` (the paper's tracking-error
norm) the metrics use physical errors: position in m, attitude angle in degrees.

The metrics of parameter changes (detection delay, false alarms, recovery within
tolerance, NEES) live in :mod:`fimrs.change_metrics` and are re-exported here.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from fimrs.change_metrics import change_metrics, result_change_metrics
from fimrs.models import (
    ModelDescription,
    angular_velocities,
    force_inputs,
    linear_velocities,
    torque_inputs,
)

__all__ = [
    "goal_errors",
    "in_goal_region",
    "settle_time",
    "first_time",
    "summarize",
    "table_rows",
    "metrics_table",
    "estimator_health",
    "health_warnings",
    "detector_warnings",
    "METRIC_UNITS",
    "RENAMED_METRICS",
    "upgrade_metrics",
    "change_metrics",
    "result_change_metrics",
]


def _quat_conj_mul(qg: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``qg^* ⊗ q`` for scalar-last Hamilton quaternions, rows of ``q`` (``qg`` one
    quaternion or one per row)."""
    if qg.ndim == 2:
        gv, gw = -qg[:, :3], qg[:, 3:4]
        v, w = q[:, :3], q[:, 3:4]
        out_w = gw[:, 0] * w[:, 0] - np.einsum("ij,ij->i", v, gv)
        return np.column_stack([gw * v + w * gv + np.cross(gv, v), out_w])
    gv, gw = -qg[:3], qg[3]
    v, w = q[:, :3], q[:, 3]
    out_w = gw * w - v @ gv
    out_v = gw * v + w[:, None] * gv + np.cross(np.broadcast_to(gv, v.shape), v)
    return np.column_stack([out_v, out_w])


def _state_error(model: ModelDescription, x: np.ndarray, x_goal: np.ndarray) -> np.ndarray:
    """Plain differences ``x − x_goal``, the angles wrapped to ``[−π, π]``."""
    d = x - x_goal
    ang = list(model.angles)
    if ang:
        d[:, ang] = np.angle(np.exp(1j * d[:, ang]))
    return d


def goal_errors(
    model: ModelDescription, x: np.ndarray, x_goal: np.ndarray
) -> dict[str, np.ndarray]:
    """Error series of states ``x (T, nx)`` with respect to ``x_goal``.

    Read from the model's description (:mod:`fimrs.models`): the position error is the
    norm over ``positions``; the attitude angle comes from the quaternion if the model
    has one, else from the norm of the wrapped ``angles`` errors (zero without either);
    the velocity errors split the measured states into the linear velocities (one per
    position axis, first) and the angular ones (:func:`fimrs.models.linear_velocities`).

    Parameters
    ----------
    model : ModelDescription
        The model (:class:`fimrs.RigidBody6`, :class:`fimrs.Planar3`, ...).
    x : array
        States ``(T, nx)`` (or one state).
    x_goal : array
        The goal ``(nx,)``, or the goal in effect at each state ``(T, nx)``.

    Returns
    -------
    dict
        ``e (T, ne)`` the planner's error vector (quaternion form of the attitude error),
        ``norm`` its 2-norm, ``position`` (m), ``attitude_deg``, ``velocity`` (m/s) and
        ``angular_velocity`` (rad/s) norms.
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    x_goal = np.asarray(x_goal, dtype=float)
    d = _state_error(model, x, x_goal)
    q = model.quaternion
    if q is None:
        e = d
        ang = list(model.angles)
        att = np.degrees(np.linalg.norm(d[:, ang], axis=1))
    else:
        dq = _quat_conj_mul(x_goal[..., q : q + 4], x[:, q : q + 4])
        dq *= np.where(dq[:, 3:4] < 0.0, -1.0, 1.0)
        e = np.column_stack([d[:, :q], dq[:, :3], d[:, q + 4 :]])
        att = np.degrees(2.0 * np.arctan2(np.linalg.norm(dq[:, :3], axis=1), dq[:, 3]))
    pos = list(model.positions)
    return {
        "e": e,
        "norm": np.linalg.norm(e, axis=1),
        "position": np.linalg.norm(d[:, pos], axis=1),
        "attitude_deg": att,
        "velocity": np.linalg.norm(d[:, linear_velocities(model)], axis=1),
        "angular_velocity": np.linalg.norm(d[:, angular_velocities(model)], axis=1),
    }


def in_goal_region(errors: dict[str, np.ndarray], region: Any) -> np.ndarray:
    """Boolean series: inside the scenario's ``GoalRegion``."""
    inside = (errors["position"] < region.position_tol) & (
        errors["attitude_deg"] < region.attitude_tol_deg
    )
    if region.velocity_tol is not None:
        inside &= errors["velocity"] < region.velocity_tol
    if region.angular_velocity_tol is not None:
        inside &= errors["angular_velocity"] < region.angular_velocity_tol
    return inside


def first_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    """First time at which ``mask`` holds, or None."""
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def settle_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    """Time after which ``mask`` holds until the end of the series, or None."""
    if mask.size == 0 or not mask[-1]:
        return None
    outside = np.flatnonzero(~mask)
    return float(t[0]) if outside.size == 0 else float(t[outside[-1] + 1])


#: The unit of each top-level metric of :func:`summarize` whose value is one number (the
#: key's suffix says it too; "" for a count, a ratio or a mixed norm).
METRIC_UNITS: dict[str, str] = {
    "t_end_s": "s",
    "final_position_error_m": "m",
    "final_attitude_error_deg": "deg",
    "final_velocity_error_mps": "m/s",
    "final_angular_velocity_error_radps": "rad/s",
    "final_tracking_error_norm": "",
    "mean_tracking_error_norm": "",
    "max_position_error_last20pct_m": "m",
    "max_attitude_error_last20pct_deg": "deg",
    "time_to_goal_s": "s",
    "settle_time_s": "s",
    "fuel_force_Ns": "N s",
    "fuel_torque_Nms": "N m s",
    "planner_solve_time_median_s": "s",
    "planner_solve_time_mean_s": "s",
    "planner_solve_time_max_s": "s",
    "planner_iterations_mean": "",
    "nis_mean": "",
}

#: The metric keys of results saved by fimrs 0.1 before the keys carried their units:
#: old key → new key (None: dropped; ``fuel`` added N s of force to N m s of torque).
RENAMED_METRICS: dict[str, str | None] = {
    "t_end": "t_end_s",
    "position_error_final": "final_position_error_m",
    "attitude_error_final_deg": "final_attitude_error_deg",
    "velocity_error_final": "final_velocity_error_mps",
    "angular_velocity_error_final": "final_angular_velocity_error_radps",
    "tracking_error_final": "final_tracking_error_norm",
    "tracking_error_mean": "mean_tracking_error_norm",
    "position_error_max_last20pct": "max_position_error_last20pct_m",
    "attitude_error_max_last20pct_deg": "max_attitude_error_last20pct_deg",
    "time_to_goal": "time_to_goal_s",
    "settle_time": "settle_time_s",
    "fuel": None,
    "fuel_force": "fuel_force_Ns",
    "fuel_torque": "fuel_torque_Nms",
    "planner_solve_time_median": "planner_solve_time_median_s",
    "planner_solve_time_mean": "planner_solve_time_mean_s",
    "planner_solve_time_max": "planner_solve_time_max_s",
}


def upgrade_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    """The metrics of a result saved with the old keys, under the current keys.

    Parameters
    ----------
    metrics : dict
        :func:`summarize`'s dictionary as saved (old or current keys).

    Returns
    -------
    dict
        A new dictionary with every key of :data:`RENAMED_METRICS` renamed (``fuel``
        dropped) and every other entry as it was; current keys are left alone.
    """
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if key not in RENAMED_METRICS:
            out[key] = value
        elif RENAMED_METRICS[key] is not None and RENAMED_METRICS[key] not in metrics:
            out[str(RENAMED_METRICS[key])] = value
    return out


def _none_if_nan(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def summarize(
    *,
    model: ModelDescription,
    t: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    x_goal: np.ndarray,
    region: Any,
    theta_true: Sequence[float],
    theta_hat: np.ndarray,
    theta_std: np.ndarray,
    param_names: Sequence[str],
    input_names: Sequence[str],
    nis: np.ndarray,
    solve_time: np.ndarray,
    iterations: np.ndarray,
    status: Sequence[str],
) -> dict[str, Any]:
    """All summary metrics of one run as a JSON-friendly dictionary.

    Parameters
    ----------
    model : ModelDescription
        The model (its description splits the errors and the inputs, see
        :func:`goal_errors`; the fuel splits the forces from the torques with
        :func:`fimrs.models.force_inputs`).
    t, x : arrays
        Measurement-rate time ``(T+1,)`` and truth state ``(T+1, nx)``.
    u : array
        Applied input ``(T, nu)``, held over ``[t_i, t_{i+1})``.
    x_goal : array
        The goal ``(nx,)`` or the goal in effect at each sample ``(T+1, nx)``.
    theta_true : array
        The truth's parameters ``(nθ,)``, or their series ``(T+1, nθ)`` (the estimate's
        final error is taken against the final truth).
    theta_hat, theta_std : arrays
        Estimator history ``(T+1, nθ)``.
    solve_time, iterations, status : planner history, one entry per planning step.

    Returns
    -------
    dict
        Each key names its unit (:data:`METRIC_UNITS`): the final parameter estimates
        (``theta_final``, in each parameter's unit), their relative errors
        (``theta_error_pct``) and σ (``theta_std_final``); the final errors
        (``final_position_error_m``, ``final_attitude_error_deg``,
        ``final_velocity_error_mps``, ``final_angular_velocity_error_radps``) and the
        planner's error norm ``‖e‖₂`` (``final_tracking_error_norm``, its time average
        ``mean_tracking_error_norm``; it mixes m, rad and m/s, so it has no unit); the
        largest errors over the last 20% of the run; ``time_to_goal_s`` (first entry into
        the goal region) and ``settle_time_s`` (stays inside until the end; None if never);
        the fuel ``∫‖u‖₁ dt`` of the forces (``fuel_force_Ns``, N s) and of the torques
        (``fuel_torque_Nms``, N m s), kept apart because they are different quantities; the
        largest ``|u|`` per input (``max_abs_u``, in each input's unit: N or N m); the
        planner's solve times (``planner_solve_time_median_s``, ``..._mean_s``,
        ``..._max_s``), mean iterations and status counts; the mean NIS.
    """
    err = goal_errors(model, x, x_goal)
    inside = in_goal_region(err, region)
    dt = np.diff(t)
    theta_true = np.asarray(theta_true, dtype=float)
    if theta_true.ndim == 2:
        theta_true = theta_true[-1]
    rel = 100.0 * (theta_hat[-1] - theta_true) / theta_true
    force, torque = force_inputs(model), torque_inputs(model)
    absu = np.abs(u)
    tail = t >= t[0] + 0.8 * (t[-1] - t[0])
    solve_time = np.asarray(solve_time, dtype=float)
    out: dict[str, Any] = {
        "t_end_s": float(t[-1]),
        "theta_final": dict(zip(param_names, map(float, theta_hat[-1]), strict=True)),
        "theta_error_pct": dict(zip(param_names, map(float, rel), strict=True)),
        "theta_std_final": dict(zip(param_names, map(float, theta_std[-1]), strict=True)),
        "final_position_error_m": float(err["position"][-1]),
        "final_attitude_error_deg": float(err["attitude_deg"][-1]),
        "final_velocity_error_mps": float(err["velocity"][-1]),
        "final_angular_velocity_error_radps": float(err["angular_velocity"][-1]),
        "final_tracking_error_norm": float(err["norm"][-1]),
        "mean_tracking_error_norm": float(
            np.sum(err["norm"][:-1] * dt) / max(t[-1] - t[0], 1e-300)
        ),
        "max_position_error_last20pct_m": float(err["position"][tail].max()),
        "max_attitude_error_last20pct_deg": float(err["attitude_deg"][tail].max()),
        "time_to_goal_s": first_time(t, inside),
        "settle_time_s": settle_time(t, inside),
        "fuel_force_Ns": float(np.sum(absu[:, force].sum(axis=1) * dt)),
        "fuel_torque_Nms": float(np.sum(absu[:, torque].sum(axis=1) * dt)),
        "max_abs_u": dict(zip(input_names, map(float, absu.max(axis=0)), strict=True)),
        "planner_solve_time_median_s": float(np.median(solve_time)),
        "planner_solve_time_mean_s": float(np.mean(solve_time)),
        "planner_solve_time_max_s": float(np.max(solve_time)),
        "planner_iterations_mean": float(np.mean(iterations)),
        "planner_status": dict(Counter(status)),
        "nis_mean": _none_if_nan(float(np.nanmean(nis))) if np.any(np.isfinite(nis)) else None,
    }
    return out


def estimator_health(
    *,
    nis: np.ndarray,
    gated: np.ndarray,
    dropped: np.ndarray,
    consistent: np.ndarray,
    ny: int,
) -> dict[str, Any]:
    """How the estimator coped with its measurements over a run.

    Returns
    -------
    dict
        ``measurements`` (count), ``dropped`` (not finite, skipped), ``gated`` (failed the
        innovation gate), ``gated_fraction`` (of the measurements that arrived),
        ``nis_mean_accepted`` (mean NIS of the measurements that passed the gate; ``ny``
        for a consistent filter) with ``nis_expected = ny``, and
        ``inconsistent_fraction`` (share of the plans before which the estimator's windowed
        consistency test failed).
    """
    nis, gated = np.asarray(nis, dtype=float), np.asarray(gated, dtype=bool)
    dropped, consistent = np.asarray(dropped, dtype=bool), np.asarray(consistent, dtype=bool)
    arrived = ~dropped
    passed = arrived & ~gated & np.isfinite(nis)
    n_arrived = int(arrived.sum())
    return {
        "measurements": int(nis.size),
        "dropped": int(dropped.sum()),
        "gated": int((gated & arrived).sum()),
        "gated_fraction": float((gated & arrived).sum() / n_arrived) if n_arrived else 0.0,
        "nis_mean_accepted": float(nis[passed].mean()) if passed.any() else None,
        "nis_expected": float(ny),
        "inconsistent_fraction": float(1.0 - consistent.mean()) if consistent.size else 0.0,
    }


def health_warnings(health: dict[str, Any]) -> list[str]:
    """Plain-language warnings about an estimator's run (empty when all is well).

    The thresholds: more than 1% of the measurements gated (a consistent filter gates 0.01%
    at the default gate), a mean NIS of the accepted measurements outside ``[0.5, 2]`` times
    its expected value, the consistency test failing before more than 20% of the plans, or
    any dropped measurement.
    """
    out: list[str] = []
    ny = health["nis_expected"]
    if health["gated_fraction"] > 0.01:
        out.append(
            f"estimator: {100 * health['gated_fraction']:.1f}% of the measurements failed the "
            "innovation gate and were not used: outliers, a measurement noise larger than the "
            "filter's R, or a model or parameter change"
        )
    nis = health["nis_mean_accepted"]
    if nis is not None and not 0.5 * ny <= nis <= 2.0 * ny:
        side = "larger" if nis > ny else "smaller"
        out.append(
            f"estimator: mean NIS {nis:.3g} against {ny:.0f} for a consistent filter: the "
            f"measurement noise looks {side} than the filter's R (scale about {nis / ny:.2g})"
        )
    if health["inconsistent_fraction"] > 0.2:
        out.append(
            "estimator: its windowed consistency test failed before "
            f"{100 * health['inconsistent_fraction']:.0f}% of the plans"
        )
    if health["dropped"]:
        out.append(
            f"estimator: {health['dropped']} measurement(s) were not finite and were skipped"
        )
    return out


def detector_warnings(
    detection_times: Sequence[float], holdoff_s: float, *, chain: int = 3
) -> list[str]:
    """A warning when the change detector alarmed ``chain`` or more times in a row, each as
    soon as the holdoff after the previous alarm let it (within half a holdoff more).

    Such a chain means the filter stayed inconsistent while it re-learned after a change: its
    parameter covariance restarts with the prior's, and a prior much wider than the change
    spreads the sigma points over bodies far from the truth. It needs no truth to see.
    """
    t = np.sort(np.asarray(detection_times, dtype=float))
    if t.size < chain or not holdoff_s > 0.0:
        return []
    prompt = np.diff(t) <= 1.5 * holdoff_s
    runs, run = [], 1
    for p in prompt:
        run = run + 1 if p else 1
        runs.append(run)
    longest = max(runs)
    if longest < chain:
        return []
    end = int(np.argmax(np.asarray(runs) == longest)) + 1
    start = end - longest + 1
    return [
        f"estimator: the change detector alarmed {longest} times in a row, each as soon as its "
        f"holdoff ({holdoff_s:.3g} s) ended (t = {t[start]:.1f} to {t[end]:.1f} s): the filter "
        "stayed inconsistent while it re-learned. The parameter covariance it restarts with "
        "(the prior's) may be too wide for its sigma points: try a narrower prior sigma or a "
        "smaller sigma-point spread (alpha)"
    ]


def _fmt(v: Any, spec: str) -> str:
    if v is None:
        return "never"
    return format(v, spec)


def table_rows(metrics: dict[str, Any], param_names: Sequence[str]) -> list[tuple[str, str]]:
    """The headline metrics of one run as ``(row label, formatted value)`` pairs."""
    rows: list[tuple[str, str]] = []
    for n in param_names:
        rows.append((f"{n} error [%]", _fmt(metrics["theta_error_pct"][n], "+.2f")))
        rows.append((f"{n} σ final", _fmt(metrics["theta_std_final"][n], ".3g")))
    rows += [
        ("final position error [mm]", _fmt(1e3 * metrics["final_position_error_m"], ".3g")),
        ("final attitude error [deg]", _fmt(metrics["final_attitude_error_deg"], ".3g")),
        (
            "max position error, last 20% [mm]",
            _fmt(1e3 * metrics["max_position_error_last20pct_m"], ".3g"),
        ),
        (
            "max attitude error, last 20% [deg]",
            _fmt(metrics["max_attitude_error_last20pct_deg"], ".3g"),
        ),
        ("mean ‖e‖₂", _fmt(metrics["mean_tracking_error_norm"], ".3g")),
        ("time to goal region [s]", _fmt(metrics["time_to_goal_s"], ".1f")),
        ("settled from [s]", _fmt(metrics["settle_time_s"], ".1f")),
        ("fuel ∫‖F‖₁dt [N s]", _fmt(metrics["fuel_force_Ns"], ".3g")),
        ("fuel ∫‖τ‖₁dt [N m s]", _fmt(metrics["fuel_torque_Nms"], ".3g")),
        (
            "planner median / max [ms]",
            f"{1e3 * metrics['planner_solve_time_median_s']:.2f} / "
            f"{1e3 * metrics['planner_solve_time_max_s']:.1f}",
        ),
        ("mean NIS", _fmt(metrics["nis_mean"], ".2f")),
    ]
    return rows


def metrics_table(columns: dict[str, dict[str, Any]], param_names: Sequence[str]) -> str:
    """A Markdown table with one column per run (``{label: metrics}``)."""
    labels = list(columns)
    body = [table_rows(columns[k], param_names) for k in labels]
    lines = ["| metric | " + " | ".join(labels) + " |", "|---|" + "---:|" * len(labels)]
    for i, (name, _) in enumerate(body[0]):
        lines.append(f"| {name} | " + " | ".join(col[i][1] for col in body) + " |")
    return "\n".join(lines)
