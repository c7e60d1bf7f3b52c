"""Scenarios: the shipped files load, round-trip, and bad input names the offending key."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import fimrs
from fimrs.scenario import ScenarioError, list_scenarios, load_scenario, scenario_path

SHIPPED = ("paper-6dof", "paper-3dof", "astrobee")


def test_shipped_scenarios_listed() -> None:
    names = list_scenarios()
    assert set(SHIPPED) <= set(names)
    assert all(names[n] for n in SHIPPED), "every shipped scenario has a description"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load_and_round_trip(name: str) -> None:
    sc = fimrs.load_scenario(name)
    assert isinstance(sc, fimrs.Scenario)
    assert sc.name == name
    assert fimrs.Scenario.from_dict(sc.to_dict()) == sc
    model = sc.build_model()
    assert sc.x0.shape == (model.nx,) and sc.x_goal.shape == (model.nx,)
    assert sc.Sigma.shape == (len(model.measured),) * 2
    assert sc.P_theta0.shape == (model.ntheta,) * 2


def test_paper_6dof_constants() -> None:
    sc = load_scenario("paper-6dof")
    assert sc.truth.theta == (9.7, 7.0, 7.0, 10.0)
    assert sc.planner.dt == 1.0 and sc.planner.horizon == 40
    assert sc.measurements_per_step == 10
    # start: r = (1, -0.5, 0.5), 60 deg about (1, 1, 0)/sqrt(2), at rest
    x0 = sc.x0
    np.testing.assert_allclose(x0[:3], [1.0, -0.5, 0.5])
    s = math.sin(math.radians(30.0)) / math.sqrt(2.0)
    np.testing.assert_allclose(x0[3:7], [s, s, 0.0, math.cos(math.radians(30.0))])
    np.testing.assert_array_equal(x0[7:], 0.0)
    np.testing.assert_allclose(sc.x_goal, [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0])


def test_astrobee_scale() -> None:
    sc = load_scenario("astrobee")
    assert sc.model.force_frame == "body"
    assert 9.0 < sc.truth.theta[0] < 10.0
    assert all(0.1 < i < 0.2 for i in sc.truth.theta[1:])


def test_load_by_path_equals_by_name(tmp_path: Path) -> None:
    text = scenario_path("paper-3dof").read_text()
    p = tmp_path / "mine.toml"
    p.write_text(text.replace('name = "paper-3dof"', 'name = "mine"'))
    a, b = load_scenario(p), load_scenario("paper-3dof")
    assert a.name == "mine"
    assert a.updated({"name": "paper-3dof"}) == b


def test_updated_revalidates() -> None:
    sc = load_scenario("paper-6dof")
    short = sc.updated({"t_final": 10.0, "planner": {"horizon": 10}})
    assert short.t_final == 10.0 and short.planner.horizon == 10
    assert short.planner.Q == sc.planner.Q
    with pytest.raises(ScenarioError, match=r"\[planner\]\.horizon"):
        sc.updated({"planner": {"horizon": 0}})


def _with(tmp_path: Path, old: str, new: str, name: str = "paper-6dof") -> Path:
    text = scenario_path(name).read_text()
    assert old in text, old
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("horizon = 40", "horizn = 40", r"\[planner\]: unknown key 'horizn'"),
        ("horizon = 40", "horizon = -3", r"\[planner\]\.horizon: expected an integer >= 1"),
        ("horizon = 40", "horizon = 4.5", r"\[planner\]\.horizon"),
        ("rate_hz = 10.0", "rate_hz = 0.0", r"\[estimator\]\.rate_hz: expected a positive"),
        ("rate_hz = 10.0", "rate_hz = 0.4", r"\[estimator\]\.rate_hz: .*whole multiple"),
        ("rate_hz = 10.0", "rate_hz = 3.0", r"\[truth\]\.dt: .*whole multiple"),
        (
            "theta = [9.7, 7.0, 7.0, 10.0]",
            "theta = [9.7, 7.0, 10.0]",
            r"\[truth\]\.theta: expected 4 numbers, got 3",
        ),
        (
            "theta = [9.7, 7.0, 7.0, 10.0]",
            "theta = [9.7, -7.0, 7.0, 10.0]",
            r"\[truth\]\.theta: expected positive",
        ),
        ('kind = "RigidBody6"', 'kind = "Quadrotor"', r"\[model\]\.kind: expected one of"),
        ('force_frame = "inertial"', 'force_frame = "world"', r"\[model\]\.force_frame"),
        ('kind = "paper"', 'kind = "fancy"', r"\[planner\.gamma\]\.kind"),
        ("tau = 20.0", 'tau = "slow"', r"\[planner\.gamma\]\.tau: expected a number"),
        (
            "Q = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,",
            "Q = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0,",
            r"\[planner\]\.Q: expected 12 numbers, got 11",
        ),
        (
            "u_min = [-1.0, -1.0, -1.0, -1.0, -1.0, -1.0]",
            "u_min = [-1.0, -1.0, 2.0, -1.0, -1.0, -1.0]",
            r"\[planner\]\.u_min: .*exceeds u_max",
        ),
        ("stop = false", "stop = 0", r"\[goal_region\]\.stop: expected true or false"),
        ("[goal]", "[goals]", r"\[scenario\]: unknown key 'goals'"),
        ("t_final = 100.0", "t_final = 100.5", r"t_final: .*whole multiple"),
        (
            "axis = [1.0, 1.0, 0.0]",
            "axis = [0.0, 0.0, 0.0]",
            r"\[start\]\.axis: expected a non-zero",
        ),
        ("angle_deg = 60.0", "heading_deg = 60.0", r"\[start\]: unknown key 'heading_deg'"),
    ],
)
def test_validation_errors_name_the_key(tmp_path: Path, old: str, new: str, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        load_scenario(_with(tmp_path, old, new))


def test_scenario_error_is_a_value_error() -> None:
    assert issubclass(ScenarioError, ValueError)
    assert issubclass(ScenarioError, fimrs.FimrsError)


def test_unknown_name_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'.*paper-6dof"):
        load_scenario("nope")
    p = tmp_path / "broken.toml"
    p.write_text("t_final = = 3\n")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load_scenario(p)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")


def test_missing_required_key(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"\[estimator\]\.theta0: missing required key"):
        load_scenario(_with(tmp_path, "theta0 = [12.0, 5.0, 5.0, 7.0]", ""))


def test_planar_state_layout(tmp_path: Path) -> None:
    sc = load_scenario(_with(tmp_path, "heading_deg = 0.0", "heading_deg = 90.0", "paper-3dof"))
    np.testing.assert_allclose(sc.x0, [1.0, -0.5, math.pi / 2, 0.0, 0.0, 0.0])
    with pytest.raises(ScenarioError, match=r"\[start\]\.position: expected 2 numbers"):
        load_scenario(
            _with(tmp_path, "position = [1.0, -0.5]", "position = [1.0, -0.5, 0.0]", "paper-3dof")
        )


@pytest.mark.parametrize(
    ("name", "old", "new", "match"),
    [
        (
            "paper-6dof",
            "theta = [9.7, 7.0, 7.0, 10.0]",
            "theta = [9.7, 2.0, 7.0, 10.0]",
            r"\[truth\]\.theta: expected principal inertias of a rigid body "
            r"\(Ixx \+ Iyy >= Izz: 2 \+ 7 < 10\), got \[9\.7, 2\.0, 7\.0, 10\.0\]",
        ),
        (
            "paper-6dof",
            "theta0 = [12.0, 5.0, 5.0, 7.0]",
            "theta0 = [12.0, 20.0, 5.0, 7.0]",
            r"\[estimator\]\.theta0: expected principal inertias .*Iyy \+ Izz >= Ixx",
        ),
        (
            "paper-6dof",
            "theta0 = [12.0, 5.0, 5.0, 7.0]",
            "theta0 = [0.0, 5.0, 5.0, 7.0]",
            r"\[estimator\]\.theta0: expected positive numbers, got \[0\.0",
        ),
        (
            "paper-3dof",
            "theta0 = [12.0, 13.0]",
            "theta0 = [12.0, -1.0]",
            r"\[estimator\]\.theta0: expected positive numbers",
        ),
        (
            "paper-6dof",
            "velocity_noise_std = 0.005",
            "velocity_noise_std = 1e-300",
            r"\[estimator\]\.velocity_noise_std: expected a standard deviation in "
            r"\[1e-12, 1e\+06\], got 1e-300",
        ),
        (
            "paper-3dof",
            "angular_velocity_noise_std = 0.005",
            "angular_velocity_noise_std = 1e7",
            r"\[estimator\]\.angular_velocity_noise_std: expected a standard deviation",
        ),
        (
            "paper-6dof",
            "theta_std0 = [3.0, 3.0, 3.0, 3.0]",
            "theta_std0 = [3.0, 1e-300, 3.0, 3.0]",
            r"\[estimator\]\.theta_std0: expected standard deviations whose squares are finite",
        ),
        (
            "paper-6dof",
            "theta_std0 = [3.0, 3.0, 3.0, 3.0]",
            "theta_std0 = [3.0, 0.0, 3.0, 3.0]",
            r"\[estimator\]\.theta_std0: expected positive numbers",
        ),
        (
            "paper-6dof",
            'criterion = "A"',
            'criterion = "trace"',
            r"\[planner\]\.criterion: expected one of 'A', 'D', 'E' \(either case\), got 'trace'",
        ),
        (
            "paper-6dof",
            'criterion = "A"',
            'criterion = "A"\ninfo_mask = [false, false, false, false]',
            r"\[planner\]\.info_mask: expected at least one true entry",
        ),
        (
            "paper-6dof",
            'criterion = "A"',
            'criterion = "A"\ninfo_mask = [true, false]',
            r"\[planner\]\.info_mask: expected 4 booleans, got \[True, False\]",
        ),
    ],
)
def test_non_physical_or_hopeless_values_are_rejected_at_load(
    tmp_path: Path, name: str, old: str, new: str, match: str
) -> None:
    with pytest.raises(ScenarioError, match=match):
        load_scenario(_with(tmp_path, old, new, name))


def test_triangle_equality_and_wide_priors_are_allowed(tmp_path: Path) -> None:
    # a thin plate (Ixx + Iyy = Izz) is a rigid body; wide priors are the user's choice
    sc = load_scenario(
        _with(tmp_path, "theta = [9.7, 7.0, 7.0, 10.0]", "theta = [9.7, 5.0, 5.0, 10.0]")
    )
    assert sc.truth.theta == (9.7, 5.0, 5.0, 10.0)
    for std in (30.0, 100.0):
        wide = sc.updated({"estimator": {"theta_std0": [std] * 4}})
        assert wide.estimator.theta_std0 == (std,) * 4


def test_criterion_is_case_insensitive(tmp_path: Path) -> None:
    sc = load_scenario(_with(tmp_path, 'criterion = "A"', 'criterion = "d"'))
    assert sc.planner.criterion == "D"
    assert fimrs.Scenario.from_dict(sc.to_dict()) == sc


def test_not_utf8_is_a_scenario_error(tmp_path: Path) -> None:
    text = scenario_path("paper-3dof").read_text()
    p = tmp_path / "latin1.toml"
    p.write_bytes(text.replace("Planar", "Planär").encode("latin-1"))
    with pytest.raises(ScenarioError, match=r"latin1\.toml: expected UTF-8 text, got a file"):
        load_scenario(p)


def test_toml_syntax_error_names_the_file(tmp_path: Path) -> None:
    p = tmp_path / "broken.toml"
    p.write_text("t_final = = 3\n")
    with pytest.raises(ScenarioError, match=r"broken\.toml: invalid TOML: .*line 1"):
        load_scenario(p)


@pytest.mark.parametrize(
    "exc",
    [ScenarioError("[planner].horizon: expected an integer >= 1, got -3"), ScenarioError()],
)
def test_scenario_error_pickles(exc: ScenarioError) -> None:
    import pickle

    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is ScenarioError and back.args == exc.args and str(back) == str(exc)


def test_scenario_error_crosses_a_process_boundary() -> None:
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as ex:
        fut = ex.submit(load_scenario, "no-such-scenario")
        with pytest.raises(ScenarioError, match="unknown scenario 'no-such-scenario'"):
            fut.result()
