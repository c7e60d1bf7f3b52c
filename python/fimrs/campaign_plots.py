"""The distribution figure of a Monte Carlo campaign or a sweep (matplotlib, imported lazily).

One panel per main metric (every parameter's error, the final position and attitude
errors, the settling time, the fuel); in each, one box (quartiles, whiskers to the 10th and
90th percentiles) with the runs' values as points per cell, side by side on the panel's
shared axis, each cell named by its grid values (the last part of each key; the full keys
are in the title). A run without a value (e.g. never settled) is counted in the cell's
label.
The figure is built without pyplot, so it works headless.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from fimrs.campaign_io import value_text

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["FIGURE_METRICS", "plot_distributions"]

#: The metrics (names or prefixes) of the figure, in its order.
FIGURE_METRICS = (
    "theta_error_pct.",
    "final_position_error_m",
    "final_attitude_error_deg",
    "settle_time_s",
    "fuel_force_Ns",
    "fuel_torque_Nms",
)

_UNITS = {
    "theta_error_pct.": "[%]",
    "final_position_error_m": "[m]",
    "final_attitude_error_deg": "[°]",
    "settle_time_s": "[s]",
    "fuel_force_Ns": "[N s]",
    "fuel_torque_Nms": "[N m s]",
}


def _metrics(records: Sequence[Mapping[str, Any]]) -> list[str]:
    names = list(dict.fromkeys(k for r in records for k in r["metrics"]))
    return [
        n for p in FIGURE_METRICS for n in names if n == p or (p.endswith(".") and n.startswith(p))
    ]


def _cells(records: Sequence[Mapping[str, Any]]) -> list[tuple[str, list[Mapping[str, Any]]]]:
    """``(label, records)`` per cell, in cell order (one unlabelled cell for a campaign)."""
    by_cell: dict[int, list[Mapping[str, Any]]] = {}
    for r in sorted(records, key=lambda r: (r.get("cell", 0), r["run"])):
        by_cell.setdefault(int(r.get("cell", 0)), []).append(r)
    out = []
    for recs in by_cell.values():
        params = recs[0].get("params", {})
        label = "\n".join(f"{k.rsplit('.', 1)[-1]}={value_text(v)}" for k, v in params.items())
        out.append((label, recs))
    return out


def _keys(records: Sequence[Mapping[str, Any]]) -> list[str]:
    """The grid's keys (none for a campaign)."""
    return list(dict.fromkeys(k for r in records for k in r.get("params", {})))


def _panel(ax: Axes, name: str, cells: list[tuple[str, list[Mapping[str, Any]]]]) -> None:
    """One metric's distributions, one box and its points per cell."""
    data, labels = [], []
    for label, recs in cells:
        vals = np.array([r["metrics"].get(name, math.nan) for r in recs], dtype=float)
        ok = vals[np.isfinite(vals)]
        data.append(ok)
        missing = vals.size - ok.size
        text = label or f"{vals.size} runs"
        labels.append(text + (f"\n({missing} without)" if missing else ""))
    pos = np.arange(1, len(data) + 1)
    shown = [d if d.size else np.array([np.nan]) for d in data]
    ax.boxplot(shown, positions=pos, widths=0.5, whis=(10, 90), showfliers=False)
    jitter = np.random.default_rng(0)
    for p, d in zip(pos, data, strict=True):
        ax.plot(p + jitter.uniform(-0.15, 0.15, d.size), d, ".", alpha=0.5, ms=4, color="C0")
    finite = np.concatenate(data) if data else np.zeros(0)
    if finite.size and finite.min() > 0 and finite.max() > 1e3 * finite.min():
        ax.set_yscale("log")
    if not finite.size:
        ax.text(0.5, 0.5, "no run has a value", ha="center", va="center", transform=ax.transAxes)
        ax.set_yticks([])
    unit = next((u for p, u in _UNITS.items() if name == p or name.startswith(p)), "")
    ax.set_title(f"{name} {unit}".strip(), fontsize=9)
    ax.set_xticks(pos, labels, fontsize=7)
    ax.grid(True, axis="y", alpha=0.3)


def plot_distributions(records: Sequence[Mapping[str, Any]]) -> Figure:
    """The distributions of the main metrics over the runs, per cell.

    Parameters
    ----------
    records : sequence of dict
        The runs' records (``runs.jsonl``'s lines, :func:`fimrs.campaign_io.read_runs`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    names = _metrics(records)
    cells = _cells(records)
    ncols = min(3, max(1, len(names)))
    nrows = max(1, math.ceil(len(names) / ncols))
    width = max(9.0, 1.1 * len(cells) * ncols + 2.0)
    fig = Figure(figsize=(width, 2.8 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, name in zip(axes, names, strict=False):
        _panel(ax, name, cells)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    runs = sum(len(recs) for _, recs in cells)
    keys = _keys(records)
    what = f"{runs} runs" + (f" in {len(cells)} cells over {' x '.join(keys)}" if keys else "")
    fig.suptitle(f"Monte Carlo distributions ({what})", fontsize=10)
    return fig
