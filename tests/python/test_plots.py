"""Figures: every plot function with and without ``ax=``, the file formats, the recorded
information and planned horizons, and the campaign distributions.

The runs are a few seconds long with short horizons, so that the whole file stays fast.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import fimrs  # noqa: E402
from fimrs import _resultio, change_plots, plots  # noqa: E402
from fimrs._output import _figures_section  # noqa: E402
from fimrs._plotstyle import INFO_COLOR, ZERO_COLOR  # noqa: E402
from fimrs.cli import main  # noqa: E402
from fimrs.compare import figure_names  # noqa: E402
from fimrs.sim import SimResult, simulate  # noqa: E402

MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF-", "svg": b"<?xml"}
TINY = ["--set", "t_final=4", "--set", "planner.horizon=8", "--quiet"]


@pytest.fixture(scope="module")
def three() -> dict[str, SimResult]:
    sc = fimrs.load_scenario("paper-3dof").updated({"t_final": 4.0, "planner": {"horizon": 8}})
    return {
        "info, updating": simulate(sc, keep_horizons=True),
        "γ=0, updating": simulate(sc, info=False),
    }


@pytest.fixture(scope="module")
def six() -> dict[str, SimResult]:
    sc = fimrs.load_scenario("paper-6dof").updated({"t_final": 3.0, "planner": {"horizon": 5}})
    return {"info, updating": simulate(sc), "γ=0, updating": simulate(sc, info=False)}


def _axes(n: int, **kw: Any) -> tuple[Figure, list[Any]]:
    fig = Figure()
    return fig, [fig.add_subplot(n, 1, i + 1, **kw) for i in range(n)]


def _line_colors(fig: Figure, label: str) -> set[str]:
    return {
        matplotlib.colors.to_hex(line.get_color())
        for ax in fig.axes
        for line in ax.get_lines()
        if line.get_label() == label
    }


# --------------------------------------------------------------------------- ax= and defaults

#: plot function, the results it takes, and how many Axes it draws into
CASES = {
    "parameters": (plots.plot_parameters, 2),
    "tracking": (plots.plot_tracking, 3),
    "gamma": (plots.plot_gamma, 1),
    "information": (plots.plot_information, 3),
    "pose": (plots.plot_pose, 3),
    "inputs": (plots.plot_inputs, 3),
}


@pytest.mark.parametrize("name", list(CASES))
def test_plot_functions_with_and_without_ax(name: str, three: dict[str, SimResult]) -> None:
    func, n = CASES[name]
    fig = func(three)
    assert isinstance(fig, Figure) and len(fig.axes) >= n
    assert fig._suptitle is None  # no forced title
    given, axes = _axes(n)
    assert func(three, ax=axes if n > 1 else axes[0]) is given
    assert all(ax.has_data() for ax in axes)
    titled = func(three, title="my title")
    assert titled._suptitle.get_text() == "my title"


@pytest.mark.parametrize("name", list(CASES))
def test_wrong_number_of_axes_is_a_clear_error(name: str, three: dict[str, SimResult]) -> None:
    func, n = CASES[name]
    _, axes = _axes(n + 3)
    with pytest.raises(fimrs.FimrsError, match=r"ax: expected .*Axes.*got"):
        func(three, ax=axes)


def test_parameters_zoom_panel_and_legend(six: dict[str, SimResult]) -> None:
    fig = plots.plot_parameters(six, zoom=1.0)
    assert len(fig.axes) == 8  # zoomed and whole run, for m, Ixx, Iyy, Izz
    assert fig.axes[0].get_xlim() == (0.0, 1.0)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["info, updating", "γ=0, updating", "truth", "±2σ"]
    assert len(plots.plot_parameters(six, zoom=None).axes) == 4
    _, axes = _axes(8)
    plots.plot_parameters(six, ax=axes)  # two per parameter: the zoom is chosen
    assert axes[0].get_xlim()[1] < axes[1].get_xlim()[1]
    with pytest.raises(fimrs.FimrsError, match="zoom"):
        plots.plot_parameters(six, zoom=-1.0)


def test_run_colours_are_the_same_in_every_figure(three: dict[str, SimResult]) -> None:
    for func in (plots.plot_parameters, plots.plot_tracking, plots.plot_inputs, plots.plot_pose):
        fig = func(three)
        assert _line_colors(fig, "info, updating") == {INFO_COLOR.lower()}, func.__name__
        assert _line_colors(fig, "γ=0, updating") == {ZERO_COLOR.lower()}, func.__name__
    # the colour follows the kind of run, not its position
    swapped = {"b": three["γ=0, updating"], "a": three["info, updating"]}
    assert _line_colors(plots.plot_gamma(swapped), "a") == {INFO_COLOR.lower()}


def test_inputs_overlay_highlights_the_torque(three: dict[str, SimResult]) -> None:
    fig = plots.plot_inputs(three, highlight=["tz"])
    tz = fig.axes[2]
    assert tz.get_ylabel() == "tz [N m]" and "max |tz|" in tz.get_title(loc="left")
    assert tz.get_facecolor() != fig.axes[0].get_facecolor()
    with pytest.raises(fimrs.FimrsError, match="highlight"):
        plots.plot_inputs(three, highlight=["nope"])
    one = plots.plot_inputs(three["info, updating"])  # one run: forces and torques
    assert [a.get_ylabel() for a in one.axes] == ["force [N]", "torque [N m]"]


def test_6dof_pose_and_equal_3d_trajectory(six: dict[str, SimResult]) -> None:
    pose = plots.plot_pose(six)
    labels = {a.get_ylabel() for a in pose.axes if a.get_visible()}
    assert labels == {"rx [m]", "ry [m]", "rz [m]", "φx [deg]", "φy [deg]", "φz [deg]"}
    traj = plots.plot_trajectory(six)
    ax = traj.axes[0]
    assert ax.name == "3d"
    spans = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0])
    fig = Figure()
    ax3 = fig.add_subplot(projection="3d")
    assert plots.plot_trajectory(six, ax=ax3) is fig
    with pytest.raises(fimrs.FimrsError, match="3D Axes"):
        plots.plot_trajectory(six, ax=Figure().add_subplot())


def test_planar_trajectory_with_ax(three: dict[str, SimResult]) -> None:
    fig, axes = _axes(2)
    assert plots.plot_trajectory(three, ax=axes) is fig
    fig, axes = _axes(1)
    assert plots.plot_trajectory(three, ax=axes[0]) is fig


def test_change_plots_with_and_without_ax(three: dict[str, SimResult]) -> None:
    fig = change_plots.plot_parameters_window(three, 0.0, 3.0, [1.0])
    assert fig._suptitle is None and len(fig.axes) == 2
    given, axes = _axes(2)
    assert change_plots.plot_parameters_window(three, 0.0, 3.0, ax=axes) is given
    given, axes = _axes(2)
    assert change_plots.plot_detector(three, [1.0], ax=axes) is given
    assert isinstance(change_plots.plot_detector(three), Figure)


def test_bad_results_are_a_clear_error() -> None:
    with pytest.raises(fimrs.FimrsError, match="results"):
        plots.plot_gamma({})
    with pytest.raises(fimrs.FimrsError, match="results"):
        plots.plot_gamma(42)


# --------------------------------------------------------------------------- formats


def test_save_all_writes_every_figure(three: dict[str, SimResult], tmp_path: Path) -> None:
    paths = plots.save_all(three, tmp_path, fmt="svg", dpi=50)
    stems = ["parameters", "information", "tracking", "pose", "trajectory", "gamma", "inputs"]
    stems += ["inputs-info-updating", "inputs-gamma0-updating"]
    assert [p.name for p in paths] == [f"{s}.svg" for s in stems]
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(MAGIC["svg"]) and b"<svg" in data, p


@pytest.mark.parametrize("fmt", ["png", "pdf", "svg"])
def test_save_figures_writes_each_format(fmt: str, three: dict[str, SimResult], tmp_path: Path):
    fig = plots.plot_gamma(three)
    (path,) = plots.save_figures({"gamma": fig}, tmp_path, fmt=fmt, dpi=50, prefix="x-")
    assert path == tmp_path / f"x-gamma.{fmt}"
    assert path.stat().st_size > 0 and path.read_bytes().startswith(MAGIC[fmt])


def _cheap_figures(monkeypatch: pytest.MonkeyPatch) -> None:
    """Stand-ins for the standard figures (the plot functions are tested above): the
    command-line tests check which files are written and linked, quickly."""
    from fimrs import compare

    def stub(results: Any) -> dict[str, Figure]:
        return {Path(n).stem: Figure(figsize=(1, 1)) for n in compare.COMPARE_FIGURES}

    monkeypatch.setattr(compare, "_compare_figures", stub)
    monkeypatch.setattr(plots, "figures", lambda results: {"parameters": Figure((1, 1))})


def test_run_labels_as_file_names() -> None:
    assert plots._slug("γ = 0, frozen") == "gamma0-frozen"
    assert plots._slug("γ=0, updating") == "gamma0-updating"
    assert plots._slug("constant θ") == "constant-theta" and plots._slug("γ") == "gamma"
    assert plots._slug("!!") == "run"


def test_bad_format_and_dpi_name_what_is_allowed(three: dict[str, SimResult], tmp_path: Path):
    with pytest.raises(fimrs.FimrsError, match="png, pdf, svg"):
        plots.save_all(three, tmp_path, fmt="jpg")
    with pytest.raises(fimrs.FimrsError, match="dpi"):
        plots.save_figures({"x": Figure()}, tmp_path, dpi=0)
    with pytest.raises(fimrs.FimrsError, match="png, pdf, svg"):
        figure_names(fimrs.load_scenario("paper-3dof"), "gif")
    assert figure_names(fimrs.load_scenario("paper-3dof"), "SVG")[0] == "t1-parameters.svg"


def test_report_links_pdf_and_embeds_images() -> None:
    text = "\n".join(_figures_section(["a.pdf", "b.svg"], {"a": "the first"}))
    assert "The first:" in text and "[a](a.pdf)" in text and "![a]" not in text
    assert "![b](b.svg)" in text


def test_compare_cli_writes_the_chosen_format(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _cheap_figures(monkeypatch)
    out = tmp_path / "cmp"
    assert main(["compare", "paper-3dof", "--out", str(out), "--format", "pdf", *TINY]) == 0
    text = (out / "report.md").read_text(encoding="utf-8")
    for name in figure_names(fimrs.load_scenario("paper-3dof"), "pdf"):
        assert (out / name).read_bytes().startswith(MAGIC["pdf"]) and f"]({name})" in text
    assert not list(out.glob("*.png"))
    # --force removes the previous figures of any format
    assert main(["compare", "paper-3dof", "--out", str(out), "--force", "--no-plots", *TINY]) == 0
    assert not list(out.glob("*.pdf"))


def test_run_cli_format_and_dpi(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _cheap_figures(monkeypatch)
    out = tmp_path / "run"
    args = ["run", "paper-3dof", "--out", str(out), "--format", "svg", "--dpi", "72", *TINY]
    assert main(args) == 0
    assert (out / "parameters.svg").read_bytes().startswith(MAGIC["svg"])
    assert not list(out.glob("*.png"))


@pytest.mark.parametrize("bad", [["--format", "jpg"], ["--dpi", "0"], ["--dpi", "many"]])
def test_run_cli_rejects_bad_format_or_dpi(bad: list[str], capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as exc:
        main(["run", "paper-3dof", *bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "'png', 'pdf', 'svg'" in err or "positive number" in err


# --------------------------------------------------------------------------- recorded series


def test_information_is_recorded_also_for_gamma_zero(three: dict[str, SimResult]) -> None:
    info, zero = three["info, updating"], three["γ=0, updating"]
    K = len(info.t_plan)
    for r in (info, zero):
        assert r.information.shape == (K,) and np.all(np.isfinite(r.information))
        assert np.all(r.information > 0)
    assert np.all(zero.info_cost == 0.0)  # the weighted term is zero with γ = 0 ...
    # ... the criterion is not; with γ > 0 the weighted term is γ times it
    np.testing.assert_allclose(info.info_cost, info.gamma * info.information, rtol=1e-12)


def test_keep_horizons_shapes(three: dict[str, SimResult]) -> None:
    r = three["info, updating"]
    K, N = len(r.t_plan), r.scenario.planner.horizon
    assert r.horizon_u.shape == (K, N, 3) and r.horizon_x.shape == (K, N + 1, 6)
    np.testing.assert_array_equal(r.horizon_u[:, 0], r.u_plan)
    np.testing.assert_allclose(r.horizon_x[:, 0], r.x[:: r.scenario.measurements_per_step][:K])
    assert three["γ=0, updating"].horizon_u.shape == (0, 0, 0)


def test_new_fields_round_trip(three: dict[str, SimResult], tmp_path: Path) -> None:
    for label, r in three.items():
        r.save(tmp_path / label.replace(", ", "-"))
        back = SimResult.load(tmp_path / label.replace(", ", "-"))
        for k in ("information", "horizon_u", "horizon_x"):
            np.testing.assert_array_equal(getattr(back, k), getattr(r, k), err_msg=k)


def test_a_file_without_the_new_fields_loads(three: dict[str, SimResult], tmp_path: Path):
    r = three["info, updating"]
    npz, js = r.save(tmp_path / "new")
    meta = json.loads(js.read_text(encoding="utf-8"))
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files if k not in ("information", "horizon_u", "horizon_x")}
    arrays.pop(_resultio.ID_KEY)
    base = tmp_path / "old"
    keep = {k: meta[k] for k in ("scenario", "options", "status", "metrics")}
    _resultio.write_pair(base.with_suffix(".npz"), base.with_suffix(".json"), arrays, keep)
    old = SimResult.load(base)
    assert old.information.shape == (0,) and old.horizon_u.shape == (0, 0, 0)
    np.testing.assert_array_equal(old.u, r.u)
    # the information figure falls back to info_cost / γ for such a result
    fig = plots.plot_information(old)
    np.testing.assert_allclose(fig.axes[0].get_lines()[0].get_ydata(), r.information)


def test_inconsistent_horizons_are_refused(three: dict[str, SimResult], tmp_path: Path) -> None:
    r = three["info, updating"]
    npz, _ = r.save(tmp_path / "r")
    meta = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files if k != _resultio.ID_KEY}
    arrays["horizon_x"] = arrays["horizon_x"][:, :-1]
    keep = {k: meta[k] for k in ("scenario", "options", "status", "metrics")}
    _resultio.write_pair(tmp_path / "bad.npz", tmp_path / "bad.json", arrays, keep)
    with pytest.raises(fimrs.FimrsError, match="horizon_x"):
        SimResult.load(tmp_path / "bad")


# --------------------------------------------------------------------------- distributions


def _campaign(n: int = 12) -> list[dict[str, Any]]:
    rng = np.random.default_rng(3)
    rows = []
    for i in range(n):
        info = i % 2 == 0
        metrics = {
            "theta_error_pct": {"m": rng.normal(), "Izz": rng.normal(0.0 if info else -27.0)},
            "final_position_error_m": 10 ** rng.normal(-6, 1),
            "settle_time_s": None if i == 1 else rng.uniform(9, 14),
            "planner_status": {"converged": 3},
        }
        rows.append({"run": i, "seed": i, "cell": "info" if info else "γ=0", "metrics": metrics})
    return rows


def test_distributions_of_campaign_records() -> None:
    fig = plots.plot_distributions(_campaign(), by="cell")
    labels = [a.get_ylabel() for a in fig.axes if a.get_visible()]
    assert labels == ["m error [%]", "Izz error [%]", "final position error [m]", "settle time [s]"]
    ticks = [t.get_text() for t in fig.axes[3].get_xticklabels()]
    assert ticks == ["info\nn=6", "γ=0\nn=5, 1 NaN"]
    assert fig.axes[2].get_yscale() == "log"


def test_distributions_of_columns_with_ax() -> None:
    table = {"a": [1.0, 2.0, 3.0], "b": [2.0, None, 4.0], "group": ["x", "y", "x"]}
    fig, axes = _axes(2)
    assert plots.plot_distributions(table, ["a", "b"], by="group", ax=axes) is fig
    assert isinstance(plots.plot_distributions(table), Figure)  # every numeric column


@pytest.mark.parametrize(
    ("table", "kwargs", "match"),
    [
        ([], {}, "at least one run"),
        ([{"a": 1.0}], {"metrics": ["b"]}, "metrics"),
        ([{"a": 1.0}], {"by": "cell"}, "by"),
        ([{"a": "x"}], {"metrics": ["a"]}, "numbers"),
        ({"a": [1.0], "b": [1.0, 2.0]}, {}, "equal length"),
        ("runs", {}, "list of dicts"),
    ],
)
def test_distributions_bad_input(table: Any, kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(fimrs.FimrsError, match=match):
        plots.plot_distributions(table, **kwargs)
