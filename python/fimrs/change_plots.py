"""Figures of parameter changes: estimates around a change, the detector's statistics.

Like :mod:`fimrs.plots`, every function takes a ``{label: SimResult}`` mapping and returns
a ``matplotlib.figure.Figure`` built without pyplot.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from fimrs.plots import _figure, _truth

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plot_parameters_window", "plot_detector", "mark_times"]

#: Units of the parameters by name (anything else: kg m²).
_UNITS = {"m": "kg", "cx": "m", "cy": "m", "cz": "m"}


def mark_times(axes: Any, times: Sequence[float], label: str = "change") -> None:
    """Vertical dotted lines at ``times`` on every axis of ``axes`` (labelled once)."""
    for ax in np.ravel(axes):
        for i, tc in enumerate(times):
            ax.axvline(tc, color="k", ls=":", lw=1, label=label if i == 0 else None)


def plot_parameters_window(
    results: Mapping[str, Any], t0: float, t1: float, changes: Sequence[float] = ()
) -> Figure:
    """Parameter estimates ±2σ against the truth over ``[t0, t1]`` (s), one panel per
    parameter, with the ``changes`` marked."""
    first = next(iter(results.values()))
    names = list(first.scenario.model.describe().param_names)
    ncols = 2 if len(names) > 5 else 1
    nrows = -(-len(names) // ncols)
    fig, axes = _figure(nrows, ncols, width=11.0 if ncols == 2 else 9.0, height=1.9)
    for j, name in enumerate(names):
        ax = axes[j % nrows, j // nrows]
        for i, (label, r) in enumerate(results.items()):
            keep = (r.t >= t0) & (r.t <= t1)
            th, sd = r.theta_hat[keep, j], r.theta_std[keep, j]
            ax.plot(r.t[keep], th, color=f"C{i}", lw=1.3, label=label)
            ax.fill_between(r.t[keep], th - 2 * sd, th + 2 * sd, color=f"C{i}", alpha=0.15, lw=0)
        keep = (first.t >= t0) & (first.t <= t1)
        truth = _truth(first)[keep, j]
        ax.step(first.t[keep], truth, where="post", color="k", ls="--", lw=1, label="truth")
        span = float(np.ptp(truth)) + 0.3 * float(np.max(np.abs(truth))) + 1e-3
        ax.set_ylim(truth.min() - span, truth.max() + span)
        ax.set_ylabel(f"{name} [{_UNITS.get(name, 'kg m²')}]")
        ax.grid(alpha=0.3)
    for j in range(len(names), nrows * ncols):
        axes[j % nrows, j // nrows].set_visible(False)
    mark_times(axes[:, :], changes)
    axes[0, 0].legend(loc="upper left", fontsize=7, ncols=3)
    for ax in axes[-1, :]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{first.scenario.name}: parameter estimates ±2σ around the change")
    return fig


def plot_detector(results: Mapping[str, Any], changes: Sequence[float] = ()) -> Figure:
    """The detector's GLR statistic and windowed NIS sum, each over its threshold
    (an alarm above 1), with the detections (crosses) and the ``changes`` marked."""
    fig, axes = _figure(2, 1, height=2.4)
    rows = (("glr", "glr_threshold", "GLR / threshold"), ("nis_sum", "nis_threshold", "NIS"))
    for row, (stat, thr, title) in enumerate(rows):
        ax = axes[row, 0]
        for i, (label, r) in enumerate(results.items()):
            s, h = getattr(r, stat), getattr(r, thr)
            if s.size == 0 or not np.any(np.isfinite(s)):
                continue
            ratio = np.maximum(s / h, 1e-4)
            ax.semilogy(r.t[1:], ratio, color=f"C{i}", lw=1.1, label=label)
            hits = [d for d in r.detections if d.get("test") == stat.split("_")[0]]
            ax.semilogy(
                [d["t"] for d in hits],
                [max(d["statistic"] / d["threshold"], 1e-4) for d in hits],
                "x",
                color=f"C{i}",
                ms=8,
                mew=2,
            )
        ax.axhline(1.0, color="r", lw=1, label="threshold")
        ax.set_ylabel(f"{title} / threshold" if row else title)
        ax.grid(alpha=0.3, which="both")
    mark_times(axes, changes)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("change detector: statistics over their thresholds (x: alarms)")
    return fig
