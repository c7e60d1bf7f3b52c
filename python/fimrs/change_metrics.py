"""Metrics of parameter changes: detection delay, false alarms, recovery, NEES.

A change is a step of the truth's parameters (``SimResult.theta_truth``, e.g. at a grasp):
when sample ``i`` is the first with the new truth, the change happened at ``t[i-1]``, the
start of the measurement interval over which the plant first moved with it. An estimate
counts as *within tolerance* when every parameter is within its tolerance
(:class:`fimrs.scenario.ToleranceSpec`: the mass relative to the truth, the centre of
mass in metres, an inertia entry relative to the truth's largest principal moment) and
within ``sigma_tol`` of its own σ.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "parameter_kinds",
    "parameter_tolerances",
    "change_samples",
    "within_tolerance",
    "nees",
    "change_metrics",
    "result_change_metrics",
]

#: The parameters of a rigid body's inertia tensor, by name: their (row, column).
_TENSOR = {
    "Ixx": (0, 0),
    "Iyy": (1, 1),
    "Izz": (2, 2),
    "Ixy": (0, 1),
    "Ixz": (0, 2),
    "Iyz": (1, 2),
}


def parameter_kinds(names: Sequence[str]) -> list[str]:
    """``"mass"`` (``m``), ``"com"`` (``cx, cy, cz``), ``"inertia"`` (``I..``) or
    ``"other"`` for each parameter name."""
    out = []
    for n in names:
        if n == "m":
            out.append("mass")
        elif n in ("cx", "cy", "cz"):
            out.append("com")
        elif n.startswith("I"):
            out.append("inertia")
        else:
            out.append("other")
    return out


def _largest_moment(theta: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """The largest principal moment of the inertia entries of each row of ``theta``
    (the products of inertia as far as the layout has them)."""
    J = np.zeros((theta.shape[0], 3, 3))
    for j, n in enumerate(names):
        if n in _TENSOR:
            r, c = _TENSOR[n]
            J[:, r, c] = J[:, c, r] = theta[:, j]
    return np.linalg.eigvalsh(J)[:, -1]


def parameter_tolerances(theta_truth: np.ndarray, names: Sequence[str], tol: Any) -> np.ndarray:
    """The absolute tolerance of each parameter at each sample, ``(T+1, nθ)``.

    Parameters
    ----------
    theta_truth : array
        The truth's parameters at each sample ``(T+1, nθ)``.
    names : sequence of str
        The parameter names (:func:`parameter_kinds`).
    tol : ToleranceSpec
        ``mass_rel_tol`` (also used, relative to the truth, for a parameter of another
        kind), ``com_tol`` (m) and ``inertia_rel_tol`` (of the largest principal moment).
    """
    truth = np.atleast_2d(np.asarray(theta_truth, dtype=float))
    out = np.empty_like(truth)
    moment = _largest_moment(truth, names)
    for j, kind in enumerate(parameter_kinds(names)):
        out[:, j] = _TOLERANCES[kind](truth[:, j], moment, tol)
    return out


#: The absolute tolerance of a parameter of each kind: (its truth, the largest principal
#: moment, the tolerances) -> bound.
_TOLERANCES = {
    "mass": lambda value, moment, tol: tol.mass_rel_tol * np.abs(value),
    "com": lambda value, moment, tol: np.full_like(value, tol.com_tol),
    "inertia": lambda value, moment, tol: tol.inertia_rel_tol * moment,
    "other": lambda value, moment, tol: tol.mass_rel_tol * np.abs(value),
}


def change_samples(theta_truth: np.ndarray) -> np.ndarray:
    """The samples ``i`` whose truth differs from that of sample ``i − 1``."""
    truth = np.asarray(theta_truth, dtype=float)
    if truth.shape[0] < 2:
        return np.zeros(0, dtype=int)
    return 1 + np.flatnonzero(np.any(truth[1:] != truth[:-1], axis=1))


def within_tolerance(
    theta_hat: np.ndarray,
    theta_std: np.ndarray,
    theta_truth: np.ndarray,
    names: Sequence[str],
    tol: Any,
) -> np.ndarray:
    """Boolean series: every parameter within its tolerance and within ``sigma_tol`` σ."""
    err = np.abs(np.asarray(theta_hat, dtype=float) - theta_truth)
    bound = parameter_tolerances(theta_truth, names, tol)
    return np.all(err < bound, axis=1) & np.all(err < tol.sigma_tol * theta_std, axis=1)


def nees(
    theta_hat: np.ndarray,
    theta_truth: np.ndarray,
    theta_cov: np.ndarray | None = None,
    theta_std: np.ndarray | None = None,
) -> np.ndarray:
    """The normalized estimation error squared ``eᵀ P⁻¹ e`` of each sample (expected
    ``nθ`` for a consistent estimator); from the diagonal ``theta_std`` when the
    covariances ``theta_cov (T+1, nθ, nθ)`` are not given."""
    e = np.asarray(theta_hat, dtype=float) - theta_truth
    if theta_cov is not None and np.shape(theta_cov)[:2] == e.shape:
        sol = np.linalg.solve(theta_cov, e[..., None])[..., 0]
        return np.einsum("ij,ij->i", e, sol)
    if theta_std is None:
        raise ValueError("nees: expected theta_cov or theta_std")
    return np.sum(np.square(e / theta_std), axis=1)


def _opt(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _settled_from(t: np.ndarray, mask: np.ndarray) -> float:
    """The time from which ``mask`` holds to the end of the series (NaN if not at the end)."""
    if mask.size == 0 or not mask[-1]:
        return math.nan
    outside = np.flatnonzero(~mask)
    return float(t[0]) if outside.size == 0 else float(t[outside[-1] + 1])


def _one_change(
    t: np.ndarray, ok: np.ndarray, i0: int, i1: int, detections: np.ndarray, window: float
) -> dict[str, Any]:
    """The metrics of the change first seen at sample ``i0`` (the next one at ``i1``)."""
    tc = float(t[i0 - 1])
    t_next = float(t[i1 - 1]) if i1 < len(t) else math.inf
    hits = detections[(detections >= tc) & (detections <= min(tc + window, t_next))]
    recovered = _settled_from(t[i0:i1], ok[i0:i1]) - tc
    return {
        "t": tc,
        "detected": bool(hits.size),
        "detection_delay_s": _opt(float(hits[0] - tc)) if hits.size else None,
        "recovery_time_s": _opt(recovered),
    }


def _worst(values: list[float | None]) -> float | None:
    """The largest value, None if there is none or any is None (a miss)."""
    if not values or any(v is None for v in values):
        return None
    return float(max(v for v in values if v is not None))


def change_metrics(
    *,
    t: np.ndarray,
    theta_hat: np.ndarray,
    theta_std: np.ndarray,
    theta_truth: np.ndarray,
    names: Sequence[str],
    tol: Any,
    detection_times: Sequence[float] = (),
    theta_cov: np.ndarray | None = None,
) -> dict[str, Any]:
    """How an estimator coped with the changes of the truth's parameters.

    Parameters
    ----------
    t : array
        Sample times ``(T+1,)`` (s).
    theta_hat, theta_std, theta_truth : arrays
        Estimate, its σ and the truth at each sample ``(T+1, nθ)``.
    names : sequence of str
        The parameter names (``m``, ``cx``.., ``Ixx``..; see :func:`parameter_kinds`).
    tol : ToleranceSpec
        The tolerances and the detection window.
    detection_times : sequence of float
        The times of the detector's alarms (s).
    theta_cov : array, optional
        The estimator's covariances ``(T+1, nθ, nθ)`` for the NEES (else from σ).

    Returns
    -------
    dict
        ``changes``: per change its time ``t``, ``detected``, ``detection_delay_s`` (the
        first detection within ``detection_window`` after it; None if missed) and
        ``recovery_time_s`` (from the change until every parameter stays within its
        tolerance up to the next change or the end; None if it never does);
        ``detection_delay_max_s`` and ``recovery_time_max_s`` over the changes (None if
        any missed); ``detections``, ``false_alarms`` (detections outside every change's
        window) and their times ``false_alarm_times_s``; ``nees_mean`` (mean NEES over
        the run, expected nθ), ``nees_mean_per_parameter`` (expected 1) and
        ``nees_outside_changes_per_parameter`` (the same without the samples within
        ``detection_window`` after a change, where no estimator can be consistent yet);
        ``within_tolerance_final``, and ``error_over_tolerance_final`` per parameter.
    """
    t = np.asarray(t, dtype=float)
    truth = np.asarray(theta_truth, dtype=float)
    hat, std = np.asarray(theta_hat, dtype=float), np.asarray(theta_std, dtype=float)
    ok = within_tolerance(hat, std, truth, names, tol)
    det = np.sort(np.asarray(detection_times, dtype=float))
    starts = [int(i) for i in change_samples(truth)]
    ends = [*starts[1:], len(t)] if starts else []
    spans = zip(starts, ends, strict=True)
    changes = [_one_change(t, ok, a, b, det, tol.detection_window) for a, b in spans]
    windows = [(c["t"], c["t"] + tol.detection_window) for c in changes]
    false = [float(d) for d in det if not any(lo <= d <= hi for lo, hi in windows)]
    n = nees(hat, truth, theta_cov, std)
    calm = np.ones(len(t), dtype=bool)
    for lo, hi in windows:
        calm &= (t < lo) | (t > hi)
    bound = parameter_tolerances(truth[-1:], names, tol)[0]
    return {
        "changes": changes,
        "detection_delay_max_s": _worst([c["detection_delay_s"] for c in changes]),
        "recovery_time_max_s": _worst([c["recovery_time_s"] for c in changes]),
        "detections": int(det.size),
        "false_alarms": len(false),
        "false_alarm_times_s": false,
        "nees_mean": _opt(float(np.mean(n))),
        "nees_mean_per_parameter": _opt(float(np.mean(n)) / truth.shape[1]),
        "nees_outside_changes_per_parameter": (
            _opt(float(np.mean(n[calm])) / truth.shape[1]) if calm.any() else None
        ),
        "within_tolerance_final": bool(ok[-1]),
        "error_over_tolerance_final": dict(
            zip(names, map(float, np.abs(hat[-1] - truth[-1]) / bound), strict=True)
        ),
    }


def result_change_metrics(result: Any) -> dict[str, Any]:
    """:func:`change_metrics` of a :class:`fimrs.SimResult` with its scenario's
    ``[metrics]`` tolerances and its recorded detections."""
    names = list(result.scenario.model.describe().param_names)
    truth = result.theta_truth
    if truth.shape != result.theta_hat.shape:
        truth = np.tile(result.theta_true, (len(result.t), 1))
    cov = result.theta_cov if result.theta_cov.shape[:2] == result.theta_hat.shape else None
    return change_metrics(
        t=result.t,
        theta_hat=result.theta_hat,
        theta_std=result.theta_std,
        theta_truth=truth,
        names=names,
        tol=result.scenario.metrics,
        detection_times=[d["t"] for d in result.detections],
        theta_cov=cov,
    )
