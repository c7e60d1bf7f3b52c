"""What every figure of :mod:`fimrs.plots` shares: run colours, axes handling, legends,
units and writing figures to files.

The colours are fixed by what a run is, not by its position in a mapping, so that the
same kind of run has the same colour in every figure: information-weighted runs are blue,
γ = 0 runs orange; a frozen-model run is the lighter or darker shade of its family, drawn
dashed. Runs that would share a style (e.g. several information runs of a change
comparison) take the next colours of a colour-blind-safe palette.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fimrs.errors import fail

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "FORMATS",
    "INFO_COLOR",
    "ZERO_COLOR",
    "TRUTH_STYLE",
    "check_format",
    "check_dpi",
    "run_styles",
    "new_figure",
    "given_axes",
    "root_figure",
    "finish",
    "log_labels",
    "band_handle",
    "param_unit",
    "save_figures",
]

#: The file formats figures can be written in.
FORMATS = ("png", "pdf", "svg")

#: Information-weighted runs (Okabe-Ito blue) and γ = 0 runs (Okabe-Ito orange).
INFO_COLOR = "#0072B2"
ZERO_COLOR = "#E69F00"
#: The frozen-model shades of the two families.
_FROZEN = {True: "#56B4E9", False: "#D55E00"}
#: Colours for runs that would otherwise share a style.
_EXTRA = ("#009E73", "#CC79A7", "#000000", "#F0E442", "#999999")
#: The truth (parameters, goal) in every figure.
TRUTH_STYLE = {"color": "k", "ls": "--", "lw": 1.0}

#: Units of the parameters by name (anything else: kg m², an inertia).
_UNITS = {"m": "kg", "cx": "m", "cy": "m", "cz": "m"}


def check_format(fmt: str) -> str:
    """``fmt`` in lower case if it is one of :data:`FORMATS`.

    Raises
    ------
    fimrs.FimrsError
        Another format (the message names the allowed ones).
    """
    if not isinstance(fmt, str) or fmt.lower().lstrip(".") not in FORMATS:
        raise fail("figure format", f"one of {', '.join(FORMATS)}", repr(fmt))
    return fmt.lower().lstrip(".")


def check_dpi(dpi: float | None) -> float | None:
    """``dpi`` if it is a positive number (or None: matplotlib's default).

    Raises
    ------
    fimrs.FimrsError
        Zero, negative, not finite or not a number.
    """
    if dpi is None:
        return None
    ok = isinstance(dpi, (int, float, np.integer, np.floating)) and not isinstance(dpi, bool)
    if not ok or not np.isfinite(dpi) or dpi <= 0:
        raise fail("dpi", "a positive number of dots per inch", repr(dpi))
    return float(dpi)


def _preferred(r: Any) -> dict[str, Any]:
    info = bool(r.options.get("info", True))
    if bool(r.options.get("update", True)):
        return {"color": INFO_COLOR if info else ZERO_COLOR, "ls": "-"}
    return {"color": _FROZEN[info], "ls": "--"}


def run_styles(rs: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Line colour, style, width and drawing order of each run (see the module
    docstring), by label; the first run is drawn on top."""
    styles: dict[str, dict[str, Any]] = {}
    used: set[tuple[str, str]] = set()
    extra = iter(_EXTRA * 4)
    for i, (label, r) in enumerate(rs.items()):
        style = _preferred(r)
        while (style["color"], style["ls"]) in used:
            style = {"color": next(extra), "ls": style["ls"]}
        used.add((style["color"], style["ls"]))
        # later runs a little wider, so that a run hidden under an identical first one
        # still shows as its outline
        styles[label] = {**style, "lw": min(1.4 + 0.5 * i, 2.4), "zorder": 2.5 - 0.01 * i}
    return styles


def new_figure(
    nrows: int,
    ncols: int = 1,
    *,
    width: float = 7.0,
    height: float = 1.8,
    **subplots: Any,
) -> tuple[Figure, np.ndarray]:
    """A constrained-layout figure of ``nrows x ncols`` axes (``height`` inches per row),
    built without pyplot; the axes as a 2D array."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * nrows + 0.6), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **subplots)
    return fig, axes


def given_axes(ax: Any, counts: Iterable[int], what: str) -> list[Axes]:
    """The Axes of ``ax`` (one Axes or a sequence or array of them), checked to be one of
    the allowed ``counts``.

    Raises
    ------
    fimrs.FimrsError
        Another number of Axes, or something that is not an Axes.
    """
    from matplotlib.axes import Axes

    axes = list(np.ravel(np.asarray(ax, dtype=object)))
    counts = tuple(counts)
    if not all(isinstance(a, Axes) for a in axes):
        bad = next(type(a).__name__ for a in axes if not isinstance(a, Axes))
        raise fail("ax", "matplotlib Axes", f"a {bad}")
    if len(axes) not in counts:
        allowed = " or ".join(str(c) for c in counts)
        raise fail("ax", f"{allowed} Axes ({what})", f"{len(axes)}")
    return axes


def root_figure(ax: Axes) -> Figure:
    """The top-level Figure holding ``ax`` (also when ``ax`` is in a SubFigure)."""
    return ax.get_figure(root=True)


def _handles(axes: Sequence[Axes]) -> tuple[list[Any], list[str]]:
    """Legend entries of all ``axes``, each label once, in order of appearance."""
    seen: dict[str, Any] = {}
    for a in axes:
        for h, lab in zip(*a.get_legend_handles_labels(), strict=True):
            if lab and not lab.startswith("_") and lab not in seen:
                seen[lab] = h
    return list(seen.values()), list(seen)


def finish(
    fig: Figure,
    axes: Sequence[Axes],
    *,
    owned: bool,
    title: str | None,
    extra: Sequence[tuple[Any, str]] = (),
    ncols: int | None = None,
    legend: bool = True,
) -> Figure:
    """Legend and title of a figure: on a figure of our own, one legend for all panels
    above them (outside the data) and ``title`` as its suptitle; on axes the caller gave,
    the legend on the first of them (placed where it covers least) and ``title`` as its
    title. ``extra``: further ``(handle, label)`` entries (e.g. the ±2σ band);
    ``legend=False``: none (the panels have their own)."""
    handles, labels = _handles(axes) if legend else ([], [])
    for h, lab in extra:
        if lab not in labels:
            handles.append(h)
            labels.append(lab)
    if owned:
        if handles:
            n = ncols or _legend_columns(fig, labels)
            fig.legend(handles, labels, loc="outside upper center", ncols=n, frameon=False)
        if title:
            fig.suptitle(title)
    else:
        if handles:
            axes[0].legend(handles, labels, loc="best", fontsize="small", framealpha=0.8)
        if title:
            axes[0].set_title(title)
    return fig


def _legend_columns(fig: Figure, labels: Sequence[str]) -> int:
    """As many legend columns as fit the figure's width (about 0.065 in per character at
    the default font, plus the handle)."""
    per_entry = 0.6 + 0.065 * max(len(lab) for lab in labels)
    return max(1, min(len(labels), int(fig.get_figwidth() // per_entry)))


def log_labels(ax: Axes) -> None:
    """Readable tick labels on a log-scaled y axis, chosen when drawn: over three decades
    or more the decades (``10^k``); over fewer, plain numbers, with the 2 and 5 multiples
    too below two decades and every minor tick below one (never a crowd of ``a×10^b``)."""
    from matplotlib.ticker import FuncFormatter, LogFormatterSciNotation

    if ax.get_yscale() != "log":
        return
    sci = LogFormatterSciNotation()
    sci.set_axis(ax.yaxis)

    def decades() -> float:
        lo, hi = ax.get_ylim()
        return math.log10(hi / lo) if 0 < lo < hi else math.inf

    def major(value: float, pos: int | None) -> str:
        return f"{value:g}" if decades() < 3 else sci(value, pos)

    def minor(value: float, _pos: int | None) -> str:
        span, lead = decades(), round(value / 10 ** math.floor(math.log10(value) + 1e-9))
        return f"{value:g}" if span < 1 or (span < 2 and lead in (2, 5)) else ""

    ax.yaxis.set_major_formatter(FuncFormatter(major))
    ax.yaxis.set_minor_formatter(FuncFormatter(minor))


def band_handle(color: str = "0.5", alpha: float = 0.25) -> Any:
    """A legend patch for a ±2σ band."""
    from matplotlib.patches import Patch

    return Patch(facecolor=color, alpha=alpha, edgecolor="none")


def param_unit(name: str) -> str:
    """The unit of the parameter ``name``: kg for the mass, m for a centre-of-mass offset,
    kg m² for anything else (an inertia)."""
    return _UNITS.get(name, "kg m²")


def save_figures(
    figs: Mapping[str, Figure],
    out: str | Path,
    *,
    fmt: str = "png",
    dpi: float | None = 150,
    prefix: str = "",
) -> list[Path]:
    """Write each figure as ``out/<prefix><name>.<fmt>``.

    Parameters
    ----------
    figs : mapping of str to Figure
        File stem (without extension) → figure.
    out : str or Path
        The directory (created if missing).
    fmt : {"png", "pdf", "svg"}
    dpi : float, optional
        Resolution of raster output (PNG; the raster parts of PDF and SVG).
    prefix : str
        Prepended to every file name.

    Returns
    -------
    list of Path
        The files written, in the order of ``figs``.
    """
    fmt = check_format(fmt)
    dpi = check_dpi(dpi)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figs.items():
        path = out / f"{prefix}{name}.{fmt}"
        fig.savefig(path, format=fmt, dpi=dpi if dpi is not None else "figure")
        paths.append(path)
    return paths
