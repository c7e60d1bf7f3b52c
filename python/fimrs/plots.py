"""The paper's figures from :class:`~fimrs.sim.SimResult` objects (matplotlib, imported lazily).

Every function takes one result or a ``{label: result}`` mapping (to overlay runs, e.g. with
and without information weighting) and returns a ``matplotlib.figure.Figure`` built without
pyplot, so it works headless; :func:`save_all` writes the standard set as PNGs.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fimrs import models

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from fimrs.sim import SimResult

__all__ = [
    "plot_parameters",
    "plot_tracking",
    "plot_gamma",
    "plot_trajectory",
    "plot_inputs",
    "save_all",
]


def _as_mapping(results: Any) -> dict[str, SimResult]:
    if isinstance(results, Mapping):
        return dict(results)
    return {_label(results): results}


def _label(r: SimResult) -> str:
    info = "info" if r.options.get("info", True) else "γ=0"
    upd = "updating" if r.options.get("update", True) else "frozen"
    return f"{info}, {upd}"


def _figure(nrows: int, ncols: int, *, width: float = 9.0, height: float = 2.4) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    return fig, axes


def _truth(r: Any) -> np.ndarray:
    """The truth's parameters at each sample (the initial truth throughout for a result
    saved without the series)."""
    series = getattr(r, "theta_truth", np.zeros((0, 0)))
    if series.shape == r.theta_hat.shape:
        return series
    return np.tile(np.asarray(r.scenario.truth.theta, dtype=float), (len(r.t), 1))


def plot_parameters(results: Any) -> Figure:
    """Parameter estimates with ±2σ bands against the truth, one panel per parameter."""
    rs = _as_mapping(results)
    first = next(iter(rs.values()))
    names = list(first.scenario.build_model().param_names)
    units = {"m": "kg"}
    fig, axes = _figure(len(names), 1, height=1.9)
    for j, name in enumerate(names):
        ax = axes[j, 0]
        for i, (label, r) in enumerate(rs.items()):
            c = f"C{i}"
            th, sd = r.theta_hat[:, j], r.theta_std[:, j]
            ax.plot(r.t, th, color=c, lw=1.4, label=label)
            ax.fill_between(r.t, th - 2 * sd, th + 2 * sd, color=c, alpha=0.18, lw=0)
        truth = _truth(first)
        ax.step(first.t, truth[:, j], where="post", color="k", ls="--", lw=1, label="truth")
        lo = min(min(_truth(r)[:, j].min(), r.theta_hat[:, j].min()) for r in rs.values())
        hi = max(max(_truth(r)[:, j].max(), r.theta_hat[:, j].max()) for r in rs.values())
        pad = 0.25 * (hi - lo) + 1e-9
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"{name} [{units.get(name, 'kg m²')}]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncols=len(rs) + 1)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{first.scenario.name}: parameter estimates ±2σ")
    return fig


def plot_tracking(results: Any) -> Figure:
    """Tracking-error norm ‖e‖₂, position error and attitude error over time (log scale)."""
    rs = _as_mapping(results)
    fig, axes = _figure(3, 1, height=2.0)
    for i, (label, r) in enumerate(rs.items()):
        err = r.errors
        kw = {"color": f"C{i}", "lw": 1.3, "label": label}
        axes[0, 0].semilogy(r.t, np.maximum(err["norm"], 1e-12), **kw)
        axes[1, 0].semilogy(r.t, np.maximum(err["position"], 1e-12), **kw)
        axes[2, 0].semilogy(r.t, np.maximum(err["attitude_deg"], 1e-12), **kw)
    region = next(iter(rs.values())).scenario.goal_region
    axes[1, 0].axhline(region.position_tol, color="k", ls=":", lw=1, label="goal region")
    axes[2, 0].axhline(region.attitude_tol_deg, color="k", ls=":", lw=1)
    axes[0, 0].set_ylabel("‖e‖₂")
    axes[1, 0].set_ylabel("position [m]")
    axes[2, 0].set_ylabel("attitude [deg]")
    for ax in axes[:, 0]:
        ax.grid(alpha=0.3, which="both")
    axes[1, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("tracking error")
    return fig


def plot_gamma(results: Any) -> Figure:
    """The information weight γ(t) used by each planning step."""
    rs = _as_mapping(results)
    fig, axes = _figure(1, 1, height=2.6)
    ax = axes[0, 0]
    for i, (label, r) in enumerate(rs.items()):
        ax.step(r.t_plan, r.gamma, where="post", color=f"C{i}", label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("γ")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("information weight γ(t)")
    return fig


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


def _angle_panel(ax: Any, rs: dict[str, SimResult], angles: list[int], names: list[str]) -> None:
    """The angle states over time (the excitation is a few degrees of yaw)."""
    for i, (label, r) in enumerate(rs.items()):
        for a in angles:
            ax.plot(r.t, np.degrees(r.x[:, a]), color=f"C{i}", lw=1.3, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"heading {', '.join(names[a] for a in angles)} [deg]")
    ax.grid(alpha=0.3)
    ax.set_title("heading")


def plot_trajectory(results: Any, *, markers: int = 12) -> Figure:
    """The path over the position states: 3D with body x-axis markers (a model with three
    positions and a quaternion, RigidBody6) or 2D with heading arrows next to the heading
    over time (a planar model with an angle state, Planar3, where the information-weighted
    "wiggle" shows). Axes are labelled with the model's state names."""
    rs = _as_mapping(results)
    first = next(iter(rs.values()))
    from matplotlib.figure import Figure

    model = first.scenario.model.describe()
    names = list(model.state_names)
    q, angles = model.quaternion, list(model.angles)
    three_d = len(model.positions) >= 3
    pos = list(model.positions)[: 3 if three_d else 2]
    if three_d:
        fig = Figure(figsize=(6.5, 5.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
    elif angles:
        fig = Figure(figsize=(11.0, 4.5), layout="constrained")
        ax, ax_psi = fig.subplots(1, 2, width_ratios=[1.2, 1.0])
        _angle_panel(ax_psi, rs, angles, names)
    else:
        fig = Figure(figsize=(6.5, 4.5), layout="constrained")
        ax = fig.add_subplot()
    span = max(float(np.ptp(r.x[:, pos], axis=0).max()) for r in rs.values())
    arrow = (0.07 if three_d else 0.12) * max(span, 1e-3)
    for i, (label, r) in enumerate(rs.items()):
        c = f"C{i}"
        p = r.x[:, pos]
        idx = _arc_indices(p, markers if not three_d else 8)
        ax.plot(*p.T, color=c, lw=1.4, label=label)
        if three_d and q is not None:
            d = np.einsum("kij,j->ki", _body_axes(r.x[idx, q : q + 4]), [1.0, 0.0, 0.0])
            ax.quiver(*p[idx].T, *(arrow * d).T, color=c, lw=0.8)
        elif not three_d and angles:
            psi = r.x[idx, angles[0]]
            ax.quiver(
                p[idx, 0],
                p[idx, 1],
                np.cos(psi),
                np.sin(psi),
                color=c,
                angles="xy",
                scale_units="xy",
                scale=1.0 / arrow,
                width=0.004,
            )
    g = first.scenario.x_goal
    s = first.scenario.x0
    if three_d:
        ax.scatter(*g[pos], color="g", s=40, label="goal")
        ax.scatter(*s[pos], color="k", s=20, label="start")
        ax.set_zlabel(f"{names[pos[2]]} [m]")
    else:
        ax.scatter(*g[pos], color="g", s=40, label="goal", zorder=3)
        ax.scatter(*s[pos], color="k", s=20, label="start", zorder=3)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    ax.set_xlabel(f"{names[pos[0]]} [m]")
    ax.set_ylabel(f"{names[pos[1]]} [m]")
    ax.legend(fontsize=8)
    ax.set_title(f"{first.scenario.name}: trajectory (arrows: body x axis)")
    return fig


def plot_inputs(result: SimResult) -> Figure:
    """Applied forces and torques (zero-order hold) with their bounds, labelled with the
    model's input names (forces and torques as :func:`fimrs.models.force_inputs` splits
    them)."""
    model = result.scenario.model.describe()
    names = list(model.input_names)
    groups = [
        (idx, unit)
        for idx, unit in (
            (models.force_inputs(model), "force [N]"),
            (models.torque_inputs(model), "torque [N m]"),
        )
        if idx.size
    ]
    fig, axes = _figure(len(groups), 1, height=2.3)
    p = result.scenario.planner
    lo, hi = np.asarray(p.u_min), np.asarray(p.u_max)
    tt = result.t
    u = np.vstack([result.u, result.u[-1:]]) if len(result.u) else np.zeros((1, len(names)))
    for row, (idx, unit) in enumerate(groups):
        ax = axes[row, 0]
        for j in idx:
            ax.step(tt[: len(u)], u[:, j], where="post", lw=1.2, label=names[j])
        ax.axhline(hi[idx].max(), color="k", ls=":", lw=0.8)
        ax.axhline(lo[idx].min(), color="k", ls=":", lw=0.8)
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncols=3, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"inputs ({_label(result)})")
    return fig


def save_all(results: Any, out: str | Path, *, prefix: str = "", dpi: int = 80) -> list[Path]:
    """Write parameters, tracking, γ, trajectory and per-run input figures as PNGs.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rs = _as_mapping(results)
    figs: dict[str, Figure] = {
        "parameters": plot_parameters(rs),
        "tracking": plot_tracking(rs),
        "gamma": plot_gamma(rs),
        "trajectory": plot_trajectory(rs),
    }
    for label, r in rs.items():
        slug = re.sub(r"[^A-Za-z0-9]+", "-", label).strip("-")
        figs[f"inputs-{slug}"] = plot_inputs(r)
    paths = []
    for name, fig in figs.items():
        path = out / f"{prefix}{name}.png"
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths
