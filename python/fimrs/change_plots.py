"""Figures of parameter changes: estimates around a change, the detector's statistics.

Like :mod:`fimrs.plots`, every function takes a ``{label: SimResult}`` mapping, draws into
the Axes given as ``ax`` or a new figure built without pyplot, and returns the Figure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from fimrs._plotstyle import (
    TRUTH_STYLE,
    band_handle,
    finish,
    given_axes,
    log_labels,
    new_figure,
    param_unit,
    root_figure,
    run_styles,
)
from fimrs.plots import _truth, _xlabel_bottom

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plot_parameters_window", "plot_detector", "mark_times"]


def mark_times(axes: Any, times: Sequence[float], label: str = "change") -> None:
    """Vertical dotted lines at ``times`` on every axis of ``axes`` (labelled once)."""
    for ax in np.ravel(axes):
        for i, tc in enumerate(times):
            ax.axvline(tc, color="0.35", ls="-.", lw=1, label=label if i == 0 else None)


def _window_panel(
    ax: Axes, results: Mapping[str, Any], styles: dict, j: int, t0: float, t1: float
) -> None:
    """Parameter ``j``'s estimates ±2σ of every run and the truth over ``[t0, t1]``."""
    first = next(iter(results.values()))
    for label, r in results.items():
        keep = (r.t >= t0) & (r.t <= t1)
        th, sd = r.theta_hat[keep, j], r.theta_std[keep, j]
        st = styles[label]
        band = {"color": st["color"], "zorder": st["zorder"] - 1.0}
        ax.fill_between(r.t[keep], th - 2 * sd, th + 2 * sd, alpha=0.15, lw=0, **band)
        ax.plot(r.t[keep], th, label=label, **st)
    keep = (first.t >= t0) & (first.t <= t1)
    truth = _truth(first)[keep, j]
    ax.step(first.t[keep], truth, where="post", label="truth", **TRUTH_STYLE)
    span = float(np.ptp(truth)) + 0.3 * float(np.max(np.abs(truth))) + 1e-3
    ax.set_ylim(truth.min() - span, truth.max() + span)
    ax.grid(alpha=0.3)


def plot_parameters_window(
    results: Mapping[str, Any],
    t0: float,
    t1: float,
    changes: Sequence[float] = (),
    *,
    ax: Any = None,
    title: str | None = None,
) -> Figure:
    """Parameter estimates ±2σ against the truth over ``[t0, t1]`` (s), one panel per
    parameter, with the ``changes`` marked.

    Parameters
    ----------
    results : mapping of str to SimResult
    t0, t1 : float
        The time window (s).
    changes : sequence of float
        Times to mark (e.g. the grasps).
    ax : sequence of Axes, optional
        One per parameter.
    title : str, optional

    Returns
    -------
    Figure
    """
    first = next(iter(results.values()))
    names = list(first.scenario.model.describe().param_names)
    n = len(names)
    if ax is None:
        ncols = 2 if n > 5 else 1
        nrows = -(-n // ncols)
        fig, grid = new_figure(nrows, ncols, width=10.0 if ncols == 2 else 7.0, height=1.6)
        cells = [grid[j % nrows, j // nrows] for j in range(nrows * ncols)]
        for a in cells[n:]:
            a.set_visible(False)
        axes, owned = cells[:n], True
    else:
        axes, owned = given_axes(ax, (n,), "one per parameter"), False
        fig = root_figure(axes[0])
    styles = run_styles(results)
    for j, name in enumerate(names):
        _window_panel(axes[j], results, styles, j, t0, t1)
        axes[j].set_ylabel(f"{name} [{param_unit(name)}]")
    mark_times(axes, changes)
    _xlabel_bottom(axes)
    return finish(fig, axes, owned=owned, title=title, extra=[(band_handle(), "±2σ")])


def _detector_panel(ax: Axes, results: Mapping[str, Any], styles: dict, stat: str, thr: str):
    """One statistic of every run over its threshold, with the run's alarms (crosses)."""
    for label, r in results.items():
        s, h = getattr(r, stat), getattr(r, thr)
        if s.size == 0 or not np.any(np.isfinite(s)):
            continue
        st = styles[label]
        ax.semilogy(r.t[1:], np.maximum(s / h, 1e-4), label=label, **st)
        hits = [d for d in r.detections if d.get("test") == stat.split("_")[0]]
        ax.semilogy(
            [d["t"] for d in hits],
            [max(d["statistic"] / d["threshold"], 1e-4) for d in hits],
            "x",
            color=st["color"],
            ms=8,
            mew=2,
        )
    ax.axhline(1.0, color="#D55E00", lw=1, label="threshold")
    ax.grid(alpha=0.3, which="major")
    log_labels(ax)


def plot_detector(
    results: Mapping[str, Any],
    changes: Sequence[float] = (),
    *,
    ax: Any = None,
    title: str | None = None,
) -> Figure:
    """The detector's GLR statistic and windowed NIS sum, each over its threshold
    (an alarm above 1), with the detections (crosses) and the ``changes`` marked.

    Parameters
    ----------
    results : mapping of str to SimResult
    changes : sequence of float
        Times to mark (e.g. the grasps).
    ax : sequence of 2 Axes, optional
    title : str, optional

    Returns
    -------
    Figure
    """
    if ax is None:
        fig, grid = new_figure(2, 1, height=2.2, sharex=True)
        axes, owned = list(grid[:, 0]), True
    else:
        axes, owned = given_axes(ax, (2,), "GLR, NIS"), False
        fig = root_figure(axes[0])
    styles = run_styles(results)
    rows = (("glr", "glr_threshold", "GLR / threshold"), ("nis_sum", "nis_threshold", "NIS"))
    for a, (stat, thr, ylabel) in zip(axes, rows, strict=True):
        _detector_panel(a, results, styles, stat, thr)
        a.set_ylabel(ylabel if stat == "glr" else f"{ylabel} / threshold")
    mark_times(axes, changes)
    _xlabel_bottom(axes)
    return finish(fig, axes, owned=owned, title=title)
