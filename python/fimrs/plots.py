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
        ax.axhline(first.scenario.truth.theta[j], color="k", ls="--", lw=1, label="truth")
        lo = min(min(r.scenario.truth.theta[j], r.theta_hat[:, j].min()) for r in rs.values())
        hi = max(max(r.scenario.truth.theta[j], r.theta_hat[:, j].max()) for r in rs.values())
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


def plot_trajectory(results: Any, *, markers: int = 12) -> Figure:
    """The path: 3D with body x-axis markers (RigidBody6) or 2D with heading arrows (Planar3,
    where the information-weighted "wiggle" shows)."""
    rs = _as_mapping(results)
    first = next(iter(rs.values()))
    from matplotlib.figure import Figure

    three_d = first.scenario.model.kind == "RigidBody6"
    if three_d:
        fig = Figure(figsize=(6.5, 5.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
    else:
        # the heading over time next to the path: the excitation is a few degrees of yaw
        fig = Figure(figsize=(11.0, 4.5), layout="constrained")
        ax, ax_psi = fig.subplots(1, 2, width_ratios=[1.2, 1.0])
        for i, (label, r) in enumerate(rs.items()):
            ax_psi.plot(r.t, np.degrees(r.x[:, 2]), color=f"C{i}", lw=1.3, label=label)
        ax_psi.set_xlabel("t [s]")
        ax_psi.set_ylabel("heading ψ [deg]")
        ax_psi.grid(alpha=0.3)
        ax_psi.set_title("heading")
    span = max(float(np.ptp(r.x[:, : 3 if three_d else 2], axis=0).max()) for r in rs.values())
    arrow = (0.07 if three_d else 0.12) * max(span, 1e-3)
    for i, (label, r) in enumerate(rs.items()):
        c = f"C{i}"
        idx = _arc_indices(r.x[:, : 3 if three_d else 2], markers if not three_d else 8)
        if three_d:
            p = r.x[:, :3]
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=c, lw=1.4, label=label)
            d = np.einsum("kij,j->ki", _body_axes(r.x[idx, 3:7]), [1.0, 0.0, 0.0])
            ax.quiver(*p[idx].T, *(arrow * d).T, color=c, lw=0.8)
        else:
            p = r.x[:, :2]
            ax.plot(p[:, 0], p[:, 1], color=c, lw=1.4, label=label)
            psi = r.x[idx, 2]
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
        ax.scatter(*g[:3], color="g", s=40, label="goal")
        ax.scatter(*s[:3], color="k", s=20, label="start")
        ax.set_zlabel("z [m]")
    else:
        ax.scatter(*g[:2], color="g", s=40, label="goal", zorder=3)
        ax.scatter(*s[:2], color="k", s=20, label="start", zorder=3)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    ax.set_title(f"{first.scenario.name}: trajectory (arrows: body x axis)")
    return fig


def plot_inputs(result: SimResult) -> Figure:
    """Applied forces and torques (zero-order hold) with their bounds."""
    names = list(result.scenario.build_model().input_names)
    nf = 3 if result.scenario.model.kind == "RigidBody6" else 2
    fig, axes = _figure(2, 1, height=2.3)
    p = result.scenario.planner
    tt = result.t
    u = np.vstack([result.u, result.u[-1:]]) if len(result.u) else np.zeros((1, len(names)))
    for j, name in enumerate(names):
        ax = axes[0 if j < nf else 1, 0]
        ax.step(tt[: len(u)], u[:, j], where="post", lw=1.2, label=name)
    axes[0, 0].axhline(max(p.u_max[:nf]), color="k", ls=":", lw=0.8)
    axes[0, 0].axhline(min(p.u_min[:nf]), color="k", ls=":", lw=0.8)
    axes[1, 0].axhline(max(p.u_max[nf:]), color="k", ls=":", lw=0.8)
    axes[1, 0].axhline(min(p.u_min[nf:]), color="k", ls=":", lw=0.8)
    axes[0, 0].set_ylabel("force [N]")
    axes[1, 0].set_ylabel("torque [N m]")
    for ax in axes[:, 0]:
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
