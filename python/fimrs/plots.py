"""The paper's figures from :class:`~fimrs.sim.SimResult` objects (matplotlib, imported lazily).

Every ``plot_*`` function takes one result or a ``{label: result}`` mapping (to overlay
runs, e.g. with and without information weighting), draws into the Axes given as ``ax``
(one Axes, or a sequence of Axes for a figure of several panels) or into a new figure
built without pyplot (so it works headless), and returns the Figure. Information runs are
blue and γ = 0 runs orange in every figure (frozen-model runs dashed, in a lighter or
darker shade); no figure has a title unless ``title`` is given.

:func:`figures` builds the standard set for one or more runs and :func:`save_all` writes
it as PNG, PDF or SVG (:func:`save_figures` writes any mapping of figures).
:func:`plot_distributions` draws the per-run metrics of a Monte Carlo campaign.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fimrs import models
from fimrs._plotstyle import (
    FORMATS,
    INFO_COLOR,
    TRUTH_STYLE,
    ZERO_COLOR,
    band_handle,
    check_format,
    finish,
    given_axes,
    log_labels,
    new_figure,
    param_unit,
    root_figure,
    run_styles,
    save_figures,
)
from fimrs.errors import fail

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from fimrs.sim import SimResult

__all__ = [
    "FORMATS",
    "plot_parameters",
    "plot_tracking",
    "plot_gamma",
    "plot_information",
    "plot_pose",
    "plot_trajectory",
    "plot_inputs",
    "plot_distributions",
    "figures",
    "save_figures",
    "save_all",
]

#: Colours of the input channels of one run's input figure.
_CHANNELS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#56B4E9", "#E69F00")


# --------------------------------------------------------------------------- helpers


def _as_mapping(results: Any) -> dict[str, SimResult]:
    """``{label: result}`` of one result or a non-empty mapping."""
    if isinstance(results, Mapping):
        if not results:
            raise fail("results", "a SimResult or a non-empty mapping of them", "{}")
        return dict(results)
    if not hasattr(results, "theta_hat"):
        raise fail("results", "a SimResult or a mapping of label to SimResult", type(results))
    return {_label(results): results}


def _label(r: SimResult) -> str:
    info = "info" if r.options.get("info", True) else "γ=0"
    upd = "updating" if r.options.get("update", True) else "frozen"
    return f"{info}, {upd}"


def _first(rs: Mapping[str, SimResult]) -> SimResult:
    return next(iter(rs.values()))


def _canvas(
    ax: Any, counts: Sequence[int], what: str, make: Any
) -> tuple[Figure, list[Axes], bool]:
    """``(figure, flat axes, owned)``: the caller's Axes (checked against ``counts``) or
    the axes of the new figure ``make()`` returns."""
    if ax is None:
        fig, grid = make()
        return fig, list(np.ravel(grid)), True
    axes = given_axes(ax, counts, what)
    return root_figure(axes[0]), axes, False


def _truth(r: Any) -> np.ndarray:
    """The truth's parameters at each sample (the initial truth throughout for a result
    saved without the series)."""
    series = getattr(r, "theta_truth", np.zeros((0, 0)))
    if series.shape == r.theta_hat.shape:
        return series
    return np.tile(np.asarray(r.scenario.truth.theta, dtype=float), (len(r.t), 1))


def _goal_series(r: SimResult) -> np.ndarray:
    """The goal in effect at each sample, ``(T+1, nx)``."""
    g = np.asarray(r.goal, dtype=float)
    return g if g.ndim == 2 else np.tile(g, (len(r.t), 1))


def _held(r: SimResult, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(t, u)`` of a zero-order-hold input for ``step(where="post")``: the last value
    repeated at the final time."""
    if len(u) == 0:
        return r.t[:1], np.zeros((1, u.shape[1] if u.ndim == 2 else 0))
    return r.t[: len(u) + 1], np.vstack([u, u[-1:]])


def _xlabel_bottom(axes: Sequence[Axes], label: str = "t [s]") -> None:
    """``label`` on the lowest visible Axes of each column (the last Axes if they are not
    in a grid)."""
    lowest: dict[int, Axes] = {}
    for a in axes:
        spec = a.get_subplotspec()
        if spec is None or not a.get_visible():
            continue
        col = spec.colspan.start
        if col not in lowest or spec.rowspan.stop > lowest[col].get_subplotspec().rowspan.stop:
            lowest[col] = a
    for a in lowest.values() or axes[-1:]:
        a.set_xlabel(label)


def _nice(x: float) -> float:
    """The smallest of 1, 2, 5 x 10^k that is >= ``x``."""
    if x <= 0:
        return 1.0
    e = 10.0 ** math.floor(math.log10(x))
    return next(m * e for m in (1.0, 2.0, 5.0, 10.0) if m * e >= x * (1 - 1e-12))


def _ylim(values: Sequence[np.ndarray], ref: float, pad: float = 0.15) -> tuple[float, float]:
    """Limits around the finite ``values`` with ``pad`` of their span on each side, the
    span at least 5% of ``|ref|``."""
    v = np.concatenate([np.ravel(a) for a in values])
    v = v[np.isfinite(v)]
    if v.size == 0:
        return -1.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    span = max(hi - lo, 0.05 * abs(ref), 1e-9)
    mid = 0.5 * (lo + hi)
    half = 0.5 * span * (1.0 + 2.0 * pad)
    return mid - half, mid + half


# --------------------------------------------------------------------------- parameters


def _settling_time(rs: Mapping[str, SimResult]) -> float:
    """The last time any estimate is farther from its final value than 3 final σ (or 1%)."""
    t_learn = 0.0
    for r in rs.values():
        final, sd = r.theta_hat[-1], r.theta_std[-1]
        tol = np.maximum(3.0 * sd, 0.01 * np.abs(final))
        moving = np.nonzero((np.abs(r.theta_hat - final) > tol).any(axis=1))[0]
        if moving.size:
            t_learn = max(t_learn, float(r.t[moving[-1]]))
    return t_learn


def _zoom_time(rs: Mapping[str, SimResult], zoom: Any, forced: bool) -> float | None:
    """The end of the zoomed panel: ``zoom`` (s), or for ``"auto"`` three times the time
    the estimates take to settle (rounded up, at least ten planning steps), None when that
    is more than a third of the run (unless ``forced``: then a quarter of the run)."""
    t_end = max(float(r.t[-1]) for r in rs.values())
    if zoom is None and not forced:
        return None
    if zoom not in (None, "auto"):
        ok = isinstance(zoom, (int, float)) and not isinstance(zoom, bool)
        if not ok or not 0 < zoom:
            raise fail("zoom", '"auto", None or a positive time in seconds', repr(zoom))
        return float(zoom)
    dt = float(_first(rs).scenario.planner.dt)
    z = _nice(max(3.0 * _settling_time(rs), 10.0 * dt))
    if z <= t_end / 3.0:
        return z
    return t_end / 4.0 if forced else None


def _param_panel(
    ax: Axes,
    rs: Mapping[str, SimResult],
    styles: dict,
    j: int,
    xlim: tuple[float, float],
    window: tuple[float, float],
) -> None:
    """Estimate ±2σ of parameter ``j`` of every run and the truth over ``xlim``, the
    y limits fit to the estimates and truth inside ``window``."""
    first = _first(rs)
    shown = []
    for label, r in rs.items():
        st = styles[label]
        th, sd = r.theta_hat[:, j], r.theta_std[:, j]
        band = {"color": st["color"], "zorder": st["zorder"] - 1.0}
        ax.fill_between(r.t, th - 2 * sd, th + 2 * sd, alpha=0.15, lw=0, **band)
        ax.plot(r.t, th, label=label, **st)
        inside = (r.t >= window[0]) & (r.t <= window[1])
        shown += [th[inside], _truth(r)[inside, j]]
    truth = _truth(first)[:, j]
    ax.step(first.t, truth, where="post", label="truth", **TRUTH_STYLE)
    ax.set_xlim(*xlim)
    ax.set_ylim(*_ylim(shown, float(np.max(np.abs(truth)))))
    ax.grid(alpha=0.3)


def plot_parameters(
    results: Any, *, ax: Any = None, zoom: Any = "auto", title: str | None = None
) -> Figure:
    """Parameter estimates with ±2σ bands against the truth, one row per parameter: the
    learning transient zoomed in on the left, the whole run on the right.

    Parameters
    ----------
    results : SimResult or mapping of str to SimResult
    ax : Axes or sequence of Axes, optional
        One Axes per parameter (whole run only) or two per parameter (row by row: the
        zoomed panel, then the whole run).
    zoom : "auto", float or None
        The end (s) of the zoomed panel; ``"auto"``: twice the time the estimates take to
        settle, or no zoomed panel when they take most of the run; None: no zoomed panel.
    title : str, optional

    Returns
    -------
    Figure
    """
    rs = _as_mapping(results)
    names = list(_first(rs).scenario.build_model().param_names)
    n = len(names)
    forced = ax is not None and len(np.ravel(np.asarray(ax, dtype=object))) == 2 * n
    t_zoom = _zoom_time(rs, zoom if ax is None or forced else None, forced)
    cols = 2 if t_zoom is not None else 1

    def make() -> Any:
        ratios = [1.0, 2.0] if cols == 2 else None
        return new_figure(n, cols, height=1.5, sharex="col", width_ratios=ratios)

    fig, axes, owned = _canvas(ax, (n, 2 * n), "one or two per parameter", make)
    grid = np.asarray(axes, dtype=object).reshape(n, cols)
    t_end = max(float(r.t[-1]) for r in rs.values())
    # (x limits, the window the y limits fit): the zoom, then the whole run fit to the
    # estimates after the zoom (the transient is in the zoomed panel)
    panels = [((0.0, t_zoom),) * 2, ((0.0, t_end), (t_zoom, t_end))]
    panels = panels if cols == 2 else [((0.0, t_end),) * 2]
    styles = run_styles(rs)
    for j, name in enumerate(names):
        for c, (xlim, window) in enumerate(panels):
            _param_panel(grid[j, c], rs, styles, j, xlim, window)
        grid[j, 0].set_ylabel(f"{name} [{param_unit(name)}]")
    if cols == 2:
        grid[0, 0].set_title(f"first {t_zoom:g} s", fontsize="medium")
        grid[0, 1].set_title("whole run", fontsize="medium")
    _xlabel_bottom(axes)
    return finish(fig, axes, owned=owned, title=title, extra=[(band_handle(), "±2σ")])


# --------------------------------------------------------------------------- tracking, γ


def plot_tracking(results: Any, *, ax: Any = None, title: str | None = None) -> Figure:
    """The goal error over time (log scale): the norm of the planner's error vector, the
    position error and the attitude error, with the goal region.

    Parameters
    ----------
    results : SimResult or mapping of str to SimResult
    ax : sequence of 3 Axes, optional
    title : str, optional

    Returns
    -------
    Figure
    """
    rs = _as_mapping(results)
    fig, axes, owned = _canvas(ax, (3,), "norm, position, attitude", lambda: _stack(3))
    styles = run_styles(rs)
    keys = ("norm", "position", "attitude_deg")
    for label, r in rs.items():
        err = r.errors
        for a, k in zip(axes, keys, strict=True):
            a.semilogy(r.t, np.maximum(err[k], 1e-12), label=label, **styles[label])
    region = _first(rs).scenario.goal_region
    axes[1].axhline(region.position_tol, color="k", ls=":", lw=1, label="goal region")
    axes[2].axhline(region.attitude_tol_deg, color="k", ls=":", lw=1)
    for a, lab in zip(axes, ("error norm ‖e‖₂", "position [m]", "attitude [deg]"), strict=True):
        a.set_ylabel(lab)
        a.grid(alpha=0.3, which="major")
        log_labels(a)
    _xlabel_bottom(axes)
    return finish(fig, axes, owned=owned, title=title)


def _stack(n: int, height: float = 1.8, width: float = 7.0) -> Any:
    """A new figure of ``n`` panels in one column sharing the time axis."""
    return new_figure(n, 1, height=height, width=width, sharex=True)


def plot_gamma(results: Any, *, ax: Any = None, title: str | None = None) -> Figure:
    """The information weight γ used by each planning step.

    Parameters
    ----------
    results : SimResult or mapping of str to SimResult
    ax : Axes, optional
    title : str, optional

    Returns
    -------
    Figure
    """
    rs = _as_mapping(results)
    fig, axes, owned = _canvas(ax, (1,), "one", lambda: _stack(1, height=2.4))
    styles = run_styles(rs)
    for label, r in rs.items():
        axes[0].step(r.t_plan, r.gamma, where="post", label=label, **styles[label])
    _xlabel_bottom(axes)
    axes[0].set_ylabel("information weight γ")
    axes[0].grid(alpha=0.3)
    return finish(fig, axes, owned=owned, title=title)


# --------------------------------------------------------------------------- information


def _criterion_label(sc: Any) -> str:
    """The planner's criterion as an axis label, e.g. ``Σᵢ tr(Fᵢ⁻¹)``."""
    p = sc.planner
    crit = {"A": "tr({F}⁻¹)", "D": "log det {F}⁻¹", "E": "λmax({F}⁻¹)"}[p.criterion.upper()]
    if p.accumulate == "sum":
        text = "Σᵢ " + crit.format(F="Fᵢ")
    else:
        text = crit.format(F="F_N")
    return text + (" (scaled)" if p.info_scale is not None else "")


def _information(r: SimResult) -> np.ndarray:
    """The unweighted criterion per plan; from ``info_cost / γ`` for a result saved before
    it was recorded (NaN where γ = 0); NaN where it is not finite."""
    if len(r.information) == len(r.t_plan):
        crit = np.asarray(r.information, dtype=float)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            crit = np.where(r.gamma > 0, r.info_cost / r.gamma, np.nan)
    return np.where(np.isfinite(crit), crit, np.nan)  # a failed plan's inf: a gap


def _information_layout(n: int) -> Any:
    """The criterion across the top, the parameters' σ two by two below it."""
    from matplotlib.figure import Figure

    rows = -(-n // 2)
    fig = Figure(figsize=(7.0, 2.2 + 1.7 * rows), layout="constrained")
    mosaic = [["crit", "crit"]] + [
        [f"p{2 * i}", f"p{2 * i + 1}" if 2 * i + 1 < n else "."] for i in range(rows)
    ]
    named = fig.subplot_mosaic(mosaic, sharex=True, height_ratios=[1.3] + [1.0] * rows)
    return fig, [named["crit"]] + [named[f"p{j}"] for j in range(n)]


def plot_information(results: Any, *, ax: Any = None, title: str | None = None) -> Figure:
    """Information over time: the unweighted criterion of each plan (the planner's, e.g.
    ``Σᵢ tr(Fᵢ⁻¹)``, with its θ̂ and prior, so also for γ = 0 runs) and the estimator's σ
    of each parameter, runs overlaid.

    Parameters
    ----------
    results : SimResult or mapping of str to SimResult
    ax : sequence of Axes, optional
        One for the criterion, then one per parameter.
    title : str, optional

    Returns
    -------
    Figure
    """
    rs = _as_mapping(results)
    first = _first(rs)
    names = list(first.scenario.build_model().param_names)
    n = len(names)
    fig, axes, owned = _canvas(
        ax, (n + 1,), "the criterion, then one per parameter", lambda: _information_layout(n)
    )
    styles = run_styles(rs)
    positive = True
    for label, r in rs.items():
        crit = _information(r)
        positive &= bool(np.all(crit[np.isfinite(crit)] > 0))
        axes[0].step(r.t_plan, crit, where="post", label=label, **styles[label])
        for j in range(n):
            axes[j + 1].semilogy(r.t, r.theta_std[:, j], **styles[label])
    if positive:
        axes[0].set_yscale("log")
    for a in axes:
        log_labels(a)
    axes[0].set_ylabel(_criterion_label(first.scenario))
    for j, name in enumerate(names):
        axes[j + 1].set_ylabel(f"σ {name} [{param_unit(name)}]")
    for a in axes:
        a.grid(alpha=0.3)
    _xlabel_bottom(axes)
    return finish(fig, axes, owned=owned, title=title)


# --------------------------------------------------------------------------- pose


def _rotvec_deg(q: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(q).as_rotvec(degrees=True)


def _pose_components(model: Any, r: SimResult) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(axis label, values (T+1,), goal (T+1,))`` of each position and attitude
    component: the positions (m), the rotation vector of a quaternion (deg), the angles
    (deg, unwrapped)."""
    names = list(model.state_names)
    goal = _goal_series(r)
    out = [(f"{names[p]} [m]", r.x[:, p], goal[:, p]) for p in model.positions]
    q = model.quaternion
    if q is not None:
        rv, rg = _rotvec_deg(r.x[:, q : q + 4]), _rotvec_deg(goal[:, q : q + 4])
        out += [(f"φ{a} [deg]", rv[:, i], rg[:, i]) for i, a in enumerate("xyz")]
    for a in model.angles:
        out.append((f"{names[a]} [deg]", np.degrees(np.unwrap(r.x[:, a])), np.degrees(goal[:, a])))
    return out


def _pose_layout(n_pos: int, n_att: int, quaternion: bool) -> Any:
    """Positions left and attitude right (a quaternion model), else one column."""
    if not quaternion:
        return new_figure(n_pos + n_att, 1, height=1.5, sharex=True)
    rows = max(n_pos, n_att)
    fig, grid = new_figure(rows, 2, height=1.5, sharex=True)
    for i in range(n_pos, rows):
        grid[i, 0].set_visible(False)
    for i in range(n_att, rows):
        grid[i, 1].set_visible(False)
    cells = [grid[i, 0] for i in range(n_pos)] + [grid[i, 1] for i in range(n_att)]
    return fig, cells


def plot_pose(results: Any, *, ax: Any = None, title: str | None = None) -> Figure:
    """Position and attitude over time, one panel per axis: the position states (m) and
    the attitude as rotation-vector components (deg; a quaternion model) or the angle
    states (deg), with the goal dotted.

    Parameters
    ----------
    results : SimResult or mapping of str to SimResult
    ax : sequence of Axes, optional
        One per component (positions first).
    title : str, optional

    Returns
    -------
    Figure
    """
    rs = _as_mapping(results)
    model = _first(rs).scenario.model.describe()
    n_pos = len(model.positions)
    n_att = (3 if model.quaternion is not None else 0) + len(model.angles)
    if n_pos + n_att == 0:
        raise fail("plot_pose", "a model with position or attitude states", "neither")
    fig, axes, owned = _canvas(
        ax,
        (n_pos + n_att,),
        "one per position and attitude component",
        lambda: _pose_layout(n_pos, n_att, model.quaternion is not None),
    )
    styles = run_styles(rs)
    for label, r in rs.items():
        for a, (ylab, v, _) in zip(axes, _pose_components(model, r), strict=True):
            a.plot(r.t, v, label=label, **styles[label])
            a.set_ylabel(ylab)
    first = _first(rs)
    for a, (_, _, g) in zip(axes, _pose_components(model, first), strict=True):
        a.plot(first.t, g, color="k", ls=":", lw=1.0, label="goal", zorder=1.5)
    for a in axes:
        a.grid(alpha=0.3)
    _xlabel_bottom(axes)
    return finish(fig, axes, owned=owned, title=title)


# --------------------------------------------------------------------------- trajectory


def _body_axes(q: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(q).as_matrix()


def _arc_indices(p: np.ndarray, n: int) -> np.ndarray:
    """Indices of ``n`` points spaced evenly along the path (not in time: the robot spends
    most of the run at rest near the goal)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    if s[-1] <= 0.0:
        return np.array([0])
    return np.unique(np.searchsorted(s, np.linspace(0.0, s[-1], n)).clip(0, len(s) - 1))


def _angle_panel(ax: Axes, rs: dict[str, SimResult], angles: list[int], names: list[str]) -> None:
    """The angle states over time (the excitation is a few degrees of yaw)."""
    styles = run_styles(rs)
    for label, r in rs.items():
        for a in angles:
            ax.plot(r.t, np.degrees(np.unwrap(r.x[:, a])), label=label, **styles[label])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{', '.join(names[a] for a in angles)} [deg]")
    ax.grid(alpha=0.3)


def _equal_3d(ax: Axes, points: np.ndarray) -> None:
    """Equal scales on the three axes of a 3D Axes, around ``points (n, 3)``."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.55 * max(float(np.max(hi - lo)), 1e-3)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))


def _trajectory_canvas(ax: Any, three_d: bool, angles: bool) -> tuple[Figure, list[Axes], bool]:
    """The path's Axes (3D for a 3D model) and, for a planar model with an angle, the
    angle-over-time Axes."""
    from matplotlib.figure import Figure

    if ax is not None:
        axes = given_axes(ax, (1, 2) if angles and not three_d else (1,), "path[, angle]")
        if three_d and axes[0].name != "3d":
            raise fail("ax", "a 3D Axes (projection='3d') for a 3D path", "a 2D Axes")
        return root_figure(axes[0]), axes, False
    if three_d:
        fig = Figure(figsize=(6.0, 5.6), layout="constrained")
        return fig, [fig.add_subplot(projection="3d")], True
    if angles:
        fig = Figure(figsize=(9.0, 4.2), layout="constrained")
        return fig, list(fig.subplots(1, 2, width_ratios=[1.2, 1.0])), True
    fig = Figure(figsize=(6.0, 4.5), layout="constrained")
    return fig, [fig.add_subplot()], True


def _heading_arrows(ax: Axes, p: np.ndarray, psi: np.ndarray, arrow: float, color: str) -> None:
    """Heading arrows of length ``arrow`` at the points ``p``, their tips inside the view."""
    tips = p + arrow * np.column_stack([np.cos(psi), np.sin(psi)])
    ax.update_datalim(tips)
    ax.quiver(
        p[:, 0],
        p[:, 1],
        np.cos(psi),
        np.sin(psi),
        color=color,
        angles="xy",
        scale_units="xy",
        scale=1.0 / arrow,
        width=0.004,
    )


def plot_trajectory(
    results: Any, *, ax: Any = None, markers: int = 12, title: str | None = None
) -> Figure:
    """The path over the position states: 3D with equal axes and body x-axis arrows (a
    model with three positions and a quaternion, RigidBody6), or 2D with heading arrows
    next to the angle over time (a planar model with an angle state, Planar3, where the
    information-weighted "wiggle" shows). For time series per axis see :func:`plot_pose`.

    Parameters
    ----------
    results : SimResult or mapping of str to SimResult
    ax : Axes or sequence of Axes, optional
        A 3D Axes for a 3D path; for a planar path one Axes, or two (path, angle).
    markers : int
        Heading arrows per run, spaced evenly along the path (8 in 3D).
    title : str, optional

    Returns
    -------
    Figure
    """
    rs = _as_mapping(results)
    first = _first(rs)
    model = first.scenario.model.describe()
    names, q, angles = list(model.state_names), model.quaternion, list(model.angles)
    three_d = len(model.positions) >= 3
    pos = list(model.positions)[: 3 if three_d else 2]
    fig, axes, owned = _trajectory_canvas(ax, three_d, bool(angles))
    path = axes[0]
    if len(axes) > 1:
        _angle_panel(axes[1], rs, angles, names)
    styles = run_styles(rs)
    span = max(float(np.ptp(r.x[:, pos], axis=0).max()) for r in rs.values())
    arrow = (0.07 if three_d else 0.12) * max(span, 1e-3)
    for label, r in rs.items():
        st, p = styles[label], r.x[:, pos]
        idx = _arc_indices(p, markers if not three_d else 8)
        path.plot(*p.T, label=label, **st)
        if three_d and q is not None:
            d = np.einsum("kij,j->ki", _body_axes(r.x[idx, q : q + 4]), [1.0, 0.0, 0.0])
            path.quiver(*p[idx].T, *(arrow * d).T, color=st["color"], lw=0.8)
        elif not three_d and angles:
            _heading_arrows(path, p[idx], r.x[idx, angles[0]], arrow, st["color"])
    _trajectory_ends(path, first, pos, three_d)
    if three_d:
        _equal_3d(path, np.vstack([r.x[:, pos] for r in rs.values()]))
        path.set_zlabel(f"{names[pos[2]]} [m]")
    else:
        path.set_aspect("equal", adjustable="datalim")
        path.grid(alpha=0.3)
    path.set_xlabel(f"{names[pos[0]]} [m]")
    path.set_ylabel(f"{names[pos[1]]} [m]")
    return finish(fig, axes, owned=owned, title=title)


def _trajectory_ends(ax: Axes, r: SimResult, pos: list[int], three_d: bool) -> None:
    """The start and goal markers."""
    kw = {} if three_d else {"zorder": 3}
    ax.scatter(*r.scenario.x0[pos], color="k", s=22, label="start", **kw)
    ax.scatter(*r.scenario.x_goal[pos], marker="*", color="#009E73", s=90, label="goal", **kw)


# --------------------------------------------------------------------------- inputs


def _input_units(model: Any) -> list[str]:
    """The unit of each input: N for a force, N m for a torque."""
    units = ["N m"] * model.nu
    for i in models.force_inputs(model):
        units[int(i)] = "N"
    return units


def _bounds(ax: Axes, lo: float, hi: float) -> None:
    ax.axhline(hi, color="k", ls=":", lw=0.8)
    ax.axhline(lo, color="k", ls=":", lw=0.8)


def _inputs_one(r: SimResult, axes: list[Axes], groups: list[tuple[np.ndarray, str]]) -> None:
    """One run's inputs: forces and torques, one panel each, coloured by channel."""
    names = list(r.scenario.model.describe().input_names)
    p = r.scenario.planner
    lo, hi = np.asarray(p.u_min), np.asarray(p.u_max)
    tt, u = _held(r, r.u)
    for a, (idx, unit) in zip(axes, groups, strict=True):
        for c, j in enumerate(idx):
            a.step(tt, u[:, j], where="post", lw=1.3, color=_CHANNELS[c % 6], label=names[j])
        _bounds(a, lo[idx].min(), hi[idx].max())
        a.set_ylabel(unit)
        a.grid(alpha=0.3)
        a.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize="small", frameon=False)


def _inputs_layout(model: Any) -> Any:
    """One panel per input; forces left and torques right when there are more than 3."""
    nu = model.nu
    if nu <= 3:
        return new_figure(nu, 1, height=1.5, sharex=True)
    force, torque = models.force_inputs(model), models.torque_inputs(model)
    rows = max(len(force), len(torque))
    fig, grid = new_figure(rows, 2, height=1.5, sharex=True)
    for i in range(len(force), rows):
        grid[i, 0].set_visible(False)
    for i in range(len(torque), rows):
        grid[i, 1].set_visible(False)
    return fig, [grid[i, 0] for i in range(len(force))] + [grid[i, 1] for i in range(len(torque))]


def _inputs_overlay(rs: Mapping[str, SimResult], axes: list[Axes], highlight: set[str]) -> None:
    """Every run's inputs, one panel per channel; the ``highlight`` channels tinted, with
    each run's largest magnitude above them."""
    model = _first(rs).scenario.model.describe()
    names, units = list(model.input_names), _input_units(model)
    p = _first(rs).scenario.planner
    styles = run_styles(rs)
    for label, r in rs.items():
        tt, u = _held(r, r.u)
        for j, a in enumerate(axes):
            a.step(tt, u[:, j], where="post", label=label, **styles[label])
    for j, a in enumerate(axes):
        _bounds(a, float(p.u_min[j]), float(p.u_max[j]))
        a.set_ylabel(f"{names[j]} [{units[j]}]")
        a.grid(alpha=0.3)
        if names[j] in highlight:
            a.set_facecolor("#FFF4D6")
            a.yaxis.label.set_fontweight("bold")
            _peaks(a, rs, j, names[j], units[j])


def _peaks(ax: Axes, rs: Mapping[str, SimResult], j: int, name: str, unit: str) -> None:
    """Each run's largest ``|u_j|`` above the panel (wrapped to the panel's width)."""
    import textwrap

    peaks = "; ".join(
        f"{lab} {np.max(np.abs(r.u[:, j]), initial=0.0):.3g}" for lab, r in rs.items()
    )
    width = max(30, int(11 * ax.get_position().width * root_figure(ax).get_figwidth()))
    text = textwrap.fill(f"max |{name}| [{unit}]: {peaks}", width)
    ax.set_title(text, loc="left", fontsize="small")


def plot_inputs(
    results: Any,
    *,
    ax: Any = None,
    highlight: Sequence[str] = (),
    title: str | None = None,
) -> Figure:
    """Applied inputs (zero-order hold) with their bounds.

    One run (a result, or a mapping with one entry): the forces and the torques, one panel
    each, coloured by channel. Several runs: one panel per input channel with the runs
    overlaid (e.g. the torque about z that only the information run applies).

    Parameters
    ----------
    results : SimResult or mapping of str to SimResult
    ax : sequence of Axes, optional
        One run: one per group (forces, torques); several runs: one per input.
    highlight : sequence of str
        Input names whose panels are tinted and annotated with each run's largest
        magnitude (several runs only).
    title : str, optional

    Returns
    -------
    Figure
    """
    rs = _as_mapping(results)
    model = _first(rs).scenario.model.describe()
    names = list(model.input_names)
    unknown = [h for h in highlight if h not in names]
    if unknown:
        raise fail("highlight", f"input names among {names}", unknown)
    if len(rs) == 1:
        groups = [
            (idx, unit)
            for idx, unit in (
                (models.force_inputs(model), "force [N]"),
                (models.torque_inputs(model), "torque [N m]"),
            )
            if idx.size
        ]
        fig, axes, owned = _canvas(
            ax, (len(groups),), "forces, torques", lambda: _stack(len(groups), height=1.9)
        )
        _inputs_one(_first(rs), axes, groups)
    else:
        fig, axes, owned = _canvas(ax, (model.nu,), "one per input", lambda: _inputs_layout(model))
        _inputs_overlay(rs, axes, set(highlight))
    _xlabel_bottom(axes)
    return finish(fig, axes, owned=owned, title=title, legend=len(rs) > 1)


# --------------------------------------------------------------------------- distributions

#: Tracking metrics drawn by default, when the table has them.
_TRACKING_METRICS = (
    "final_position_error_m",
    "final_attitude_error_deg",
    "mean_tracking_error_norm",
    "settle_time_s",
)


def _flat_record(rec: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A record as ``{"a.b": value}``; a nested ``"metrics"`` dict is merged unprefixed."""
    out: dict[str, Any] = {}
    for k, v in rec.items():
        if isinstance(v, Mapping):
            out.update(_flat_record(v, "" if (k == "metrics" and not prefix) else f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _columns(table: Any) -> dict[str, list[Any]]:
    """``{column: values}`` of a list of dicts (flattened) or a mapping of columns."""
    if isinstance(table, Mapping):
        cols = {str(k): list(np.ravel(np.asarray(v, dtype=object))) for k, v in table.items()}
        lengths = {len(v) for v in cols.values()}
        if len(lengths) > 1:
            raise fail("table", "columns of equal length", f"lengths {sorted(lengths)}")
        return cols
    if isinstance(table, Sequence) and not isinstance(table, str):
        rows = [_flat_record(r) for r in table if isinstance(r, Mapping)]
        if len(rows) != len(table):
            raise fail("table", "a list of dicts (one per run)", "other entries")
        keys = list(dict.fromkeys(k for r in rows for k in r))
        return {k: [r.get(k, math.nan) for r in rows] for k in keys}
    raise fail("table", "a list of dicts or a mapping of columns", type(table).__name__)


def _numeric(values: Sequence[Any]) -> np.ndarray | None:
    """The values as floats (None → NaN), or None if any is not a number."""
    out = []
    for v in values:
        if v is None:
            out.append(math.nan)
        elif isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
            out.append(float(v))
        else:
            return None
    return np.asarray(out, dtype=float)


def _default_metrics(cols: Mapping[str, list[Any]], by: str | None) -> list[str]:
    """The estimate errors (``theta_error_pct.*``) and the tracking metrics in ``cols``;
    failing those, every numeric column other than run, seed and ``by``."""
    errors = [k for k in cols if k.startswith("theta_error_pct.")]
    chosen = errors + [k for k in _TRACKING_METRICS if k in cols]
    if chosen:
        return chosen
    skip = {"run", "seed", by}
    return [k for k in cols if k not in skip and _numeric(cols[k]) is not None]


def _metric_label(key: str) -> str:
    """An axis label with a unit for a flattened metric name."""
    head, _, tail = key.rpartition(".")
    if head == "theta_error_pct":
        return f"{tail} error [%]"
    if head == "theta_std_final":
        return f"{tail} σ final [{param_unit(tail)}]"
    units = (("_deg", "deg"), ("_Nms", "N m s"), ("_Ns", "N s"), ("_mps", "m/s"),
             ("_radps", "rad/s"), ("_m", "m"), ("_s", "s"), ("pct", "%"))  # fmt: skip
    suffix, unit = next(((s, u) for s, u in units if key.endswith(s) or s == "pct" and s in key),
                        ("", None))  # fmt: skip
    text = (key[: -len(suffix)] if suffix and key.endswith(suffix) else key).replace("_", " ")
    return f"{text} [{unit}]" if unit else text


def _group_colors(groups: list[Any]) -> list[str]:
    """The run colours for groups that name information or γ = 0 runs, else a palette."""
    out = []
    for i, g in enumerate(groups):
        text = str(g)
        if g is False or "γ=0" in text or "gamma0" in text or "γ = 0" in text:
            out.append(ZERO_COLOR)
        elif g is True or text.startswith("info"):
            out.append(INFO_COLOR)
        else:
            out.append(_CHANNELS[i % len(_CHANNELS)])
    return out


def _groups(cols: Mapping[str, list[Any]], by: str | None) -> list[tuple[Any, np.ndarray]]:
    """``(group value, row mask)`` in order of first appearance (one group without ``by``)."""
    n = len(next(iter(cols.values()), []))
    if by is None:
        return [("all", np.ones(n, dtype=bool))]
    if by not in cols:
        raise fail("by", f"a column among {sorted(cols)}", repr(by))
    keys = [str(v) if isinstance(v, (list, dict)) else v for v in cols[by]]
    values = list(dict.fromkeys(keys))
    return [(g, np.array([k == g for k in keys])) for g in values]


def _distribution_panel(ax: Axes, data: np.ndarray, groups: list[tuple[Any, np.ndarray]]) -> None:
    """Box plots per group with every run as a jittered point (log scale for positive
    values spanning more than two decades); NaNs counted in the ticks."""
    rng = np.random.default_rng(0)
    colors = _group_colors([g for g, _ in groups])
    series, ticks = [], []
    for (g, mask), c in zip(groups, colors, strict=True):
        v = data[mask]
        ok = v[np.isfinite(v)]
        series.append(ok)
        nan = int(np.sum(~np.isfinite(v)))
        ticks.append(f"{g}\nn={ok.size}" + (f", {nan} NaN" if nan else ""))
        x = len(series) + 0.08 * rng.standard_normal(ok.size)
        ax.plot(x, ok, "o", ms=3.5, color=c, alpha=0.75, mec="none", zorder=3)
    box = ax.boxplot(series, widths=0.5, showfliers=False, patch_artist=True)
    finite = np.concatenate(series)
    if finite.size and finite.min() > 0 and finite.max() > 100 * finite.min():
        ax.set_yscale("log")  # positive values over orders of magnitude (final errors)
        log_labels(ax)
    for patch, c in zip(box["boxes"], colors, strict=True):
        patch.set(facecolor=c, alpha=0.25, edgecolor=c)
    for med in box["medians"]:
        med.set(color="k", lw=1.2)
    ax.set_xticks(range(1, len(series) + 1), ticks, fontsize="small")
    ax.grid(alpha=0.3, axis="y")


def plot_distributions(
    table: Any,
    metrics: Sequence[str] | None = None,
    *,
    by: str | None = None,
    ax: Any = None,
    title: str | None = None,
) -> Figure:
    """Distributions of per-run metrics (a Monte Carlo campaign): one panel per metric
    with, per group, a box (median and quartiles, whiskers to the farthest run within
    1.5 IQR) and every run as a point.

    Parameters
    ----------
    table : list of dict or mapping of str to sequence
        One dict per run (nested dicts are flattened to ``"a.b"`` keys; a ``"metrics"``
        dict, as a campaign's log holds, is merged without prefix), or columns.
    metrics : sequence of str, optional
        The columns to draw; default: the estimate errors (``theta_error_pct.*``) and
        tracking metrics present, else every numeric column.
    by : str, optional
        A column to group the runs by (e.g. a sweep cell, or ``"info"``).
    ax : Axes or sequence of Axes, optional
        One per metric.
    title : str, optional

    Returns
    -------
    Figure

    Raises
    ------
    fimrs.FimrsError
        An empty table, a metric or ``by`` column that is not there, or a metric that is
        not numeric.
    """
    cols = _columns(table)
    if not cols or not len(next(iter(cols.values()))):
        raise fail("table", "at least one run", "none")
    names = list(metrics) if metrics is not None else _default_metrics(cols, by)
    missing = [m for m in names if m not in cols]
    if missing or not names:
        raise fail("metrics", f"columns among {sorted(cols)}", missing or "none")
    groups = _groups(cols, by)
    ncols = min(len(names), 3)
    rows = -(-len(names) // ncols)

    def make() -> Any:
        fig, grid = new_figure(rows, ncols, height=2.3, width=2.5 * ncols + 0.5)
        for a in np.ravel(grid)[len(names) :]:
            a.set_visible(False)
        return fig, np.ravel(grid)[: len(names)]

    fig, axes, owned = _canvas(ax, (len(names),), "one per metric", make)
    for a, name in zip(axes, names, strict=True):
        data = _numeric(cols[name])
        if data is None:
            raise fail(f"metric {name!r}", "numbers (or None)", "other values")
        _distribution_panel(a, data, groups)
        a.set_ylabel(_metric_label(name))
    if by is not None and owned:
        fig.supxlabel(by, fontsize="medium")
    return finish(fig, axes, owned=owned, title=title)


# --------------------------------------------------------------------------- sets of figures


def _slug(label: str) -> str:
    """A run label as part of a file name: ``"γ = 0, frozen"`` → ``"gamma0-frozen"``."""
    text = re.sub(r"γ\s*=\s*0", "gamma0", label).replace("γ", "gamma").replace("θ", "theta")
    return re.sub(r"[^A-Za-z0-9]+", "-", text).strip("-") or "run"


def figures(results: Any) -> dict[str, Figure]:
    """The standard figures of one or more runs.

    Parameters
    ----------
    results : SimResult or mapping of str to SimResult

    Returns
    -------
    dict of str to Figure
        By file stem: ``parameters``, ``information``, ``tracking``, ``pose``,
        ``trajectory``, ``gamma``, ``inputs`` (several runs overlaid) and ``inputs-<run>``
        for each run.
    """
    rs = _as_mapping(results)
    figs: dict[str, Figure] = {
        "parameters": plot_parameters(rs),
        "information": plot_information(rs),
        "tracking": plot_tracking(rs),
        "pose": plot_pose(rs),
        "trajectory": plot_trajectory(rs),
        "gamma": plot_gamma(rs),
    }
    if len(rs) > 1:
        figs["inputs"] = plot_inputs(rs)
    for label, r in rs.items():
        figs[f"inputs-{_slug(label)}"] = plot_inputs(r)
    return figs


def save_all(
    results: Any,
    out: str | Path,
    *,
    prefix: str = "",
    fmt: str = "png",
    dpi: float | None = 150,
) -> list[Path]:
    """Write the figures of :func:`figures` into ``out``.

    Parameters
    ----------
    results : SimResult or mapping of str to SimResult
    out : str or Path
        The directory (created if missing).
    prefix : str
        Prepended to every file name.
    fmt : {"png", "pdf", "svg"}
    dpi : float, optional
        Resolution of raster output.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    fimrs.FimrsError
        An unknown format (the message names the allowed ones) or a bad ``dpi``.
    """
    check_format(fmt)
    return save_figures(figures(results), out, fmt=fmt, dpi=dpi, prefix=prefix)
