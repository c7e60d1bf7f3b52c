"""Scenario events: validation with clear errors, round trips, and what each event does to a
run (grasp, announced grasp, new goal, thruster fault), recorded and saved."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fimrs
from fimrs.faults import ScaledThruster, StuckThruster
from fimrs.scenario import ScenarioError
from fimrs.sim import SimResult, build_estimator, build_planner, run_loop

SHORT = {"t_final": 6.0, "planner": {"horizon": 8}}
ON_AXIS = {"mass": 0.3, "com": [0.0, 0.0, 0.0], "inertia": [0.01, 0.02, 0.025, 0, 0, 0]}


def six(events=(), **changes) -> fimrs.Scenario:
    return fimrs.load_scenario("paper-6dof").updated({**SHORT, **changes, "events": list(events)})


def grasp(t=2.0, **kw):
    return {"t": t, "kind": "grasp", **ON_AXIS, **kw}


class AnnouncedUKF:
    """A stub estimator: fimrs.UKF plus a reset_parameters that records its calls."""

    def __init__(self, ukf) -> None:
        self.ukf, self.calls, self.n_predict = ukf, [], 0

    def __getattr__(self, name):
        return getattr(self.ukf, name)

    def predict(self, u, dt, pose):
        self.n_predict += 1
        return self.ukf.predict(u, dt, pose)

    def reset_parameters(self, theta=None, P_theta=None) -> None:
        self.calls.append({"theta": theta, "P_theta": np.array(P_theta), "n": self.n_predict})


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("events", "message"),
    [
        ({"t": 1.0}, r"\[\[events\]\]: expected an array of tables"),
        (["grasp"], r"\[events\[0\]\]: expected a table, got str"),
        ([{"t": 1.0}], r"\[events\[0\]\]\.kind: missing required key"),
        ([{"t": 1.0, "kind": "explode"}], r"\[events\[0\]\]\.kind: expected one of 'grasp'"),
        ([grasp(mass_kg=1.0)], r"\[events\[0\]\]: unknown key 'mass_kg' \(allowed: t, kind, mass"),
        ([grasp(t="soon")], r"\[events\[0\]\]\.t: expected a number, got 'soon'"),
        ([grasp(t=-1.0)], r"\[events\[0\]\]\.t: expected a non-negative number"),
        ([grasp(t=7.0)], r"\[events\[0\]\]\.t: expected a time in \[0, t_final = 6\] s, got 7"),
        (
            [grasp(t=3.0), grasp(t=2.0)],
            r"\[events\[1\]\]\.t: expected events in time order: 2 s comes after 3 s",
        ),
        ([grasp(mass=0.0)], r"\[events\[0\]\]\.mass: expected a positive number"),
        ([grasp(mass=True)], r"\[events\[0\]\]\.mass: expected a number, got True"),
        ([grasp(com=[0.0, 0.0])], r"\[events\[0\]\]\.com: expected 3 numbers, got 2"),
        ([grasp(inertia=[1.0, 2.0])], r"\[events\[0\]\]\.inertia: expected a symmetric 3x3"),
        ([grasp(inertia="big")], r"\[events\[0\]\]\.inertia: expected a 3x3 matrix or 6 numbers"),
        (
            [grasp(inertia=[0.01, 0.01, 0.03, 0, 0, 0])],
            r"\[events\[0\]\]\.inertia: expected a physical payload",
        ),
        ([grasp(announced="yes")], r"\[events\[0\]\]\.announced: expected true or false"),
        (
            [grasp(theta_std=[1.0] * 4)],
            r"\[events\[0\]\]\.theta_std: only for an announced grasp",
        ),
        (
            [grasp(announced=True, theta_std=[1.0] * 3)],
            r"\[events\[0\]\]\.theta_std: expected 4 numbers, got 3",
        ),
        (
            [grasp(com=[0.1, 0.0, 0.0])],
            r"\[events\[0\]\]\.com: a payload off the origin .* full inertial layout \(10 par",
        ),
        (
            [grasp(inertia=[[0.1, 0.01, 0], [0.01, 0.1, 0], [0, 0, 0.1]])],
            r"\[events\[0\]\]\.inertia: a payload off the origin or with products of inertia",
        ),
        ([{"t": 1.0, "kind": "goal", "positon": [0, 0, 0]}], r"unknown key 'positon'"),
        ([{"t": 1.0, "kind": "goal"}], r"\[events\[0\]\]\.position: missing required key"),
        (
            [{"t": 1.0, "kind": "thruster_fault", "input": 6, "scale": 0.5}],
            r"\[events\[0\]\]\.input: expected an input index in \[0, 6\), got 6",
        ),
        (
            [{"t": 1.0, "kind": "thruster_fault", "input": 1.5, "scale": 0.5}],
            r"\[events\[0\]\]\.input: expected an integer >= 0, got 1.5",
        ),
        (
            [{"t": 1.0, "kind": "thruster_fault", "input": 1}],
            r"\[events\[0\]\]\.scale: expected exactly one of 'scale' and 'stuck'",
        ),
        (
            [{"t": 1.0, "kind": "thruster_fault", "input": 1, "scale": 0.5, "stuck": 0.0}],
            r"expected exactly one of 'scale' and 'stuck'",
        ),
        (
            [{"t": 1.0, "kind": "thruster_fault", "input": 1, "scale": "half"}],
            r"\[events\[0\]\]\.scale: expected a number, got 'half'",
        ),
    ],
)
def test_event_validation(events, message: str) -> None:
    data = fimrs.load_scenario("paper-6dof").updated(SHORT).to_dict()
    data["events"] = events
    with pytest.raises(ScenarioError, match=message):
        fimrs.Scenario.from_dict(data)


def test_plant_validation() -> None:
    with pytest.raises(ScenarioError, match=r"\[plant\]\.kind: expected one of 'model', 'mujoco'"):
        six(plant={"kind": "bullet"})
    with pytest.raises(ScenarioError, match=r"\[plant\]: unknown key 'dt'"):
        six(plant={"kind": "model", "dt": 0.1})
    with pytest.raises(ScenarioError, match=r'\[plant\]\.kind: "mujoco" simulates a rigid body'):
        fimrs.load_scenario("paper-3dof").updated({"plant": {"kind": "mujoco"}})
    assert six().plant.kind == "model"


def test_grasp_on_a_planar_model() -> None:
    sc = fimrs.load_scenario("paper-3dof").updated({**SHORT, "events": [grasp()]})
    assert sc.events[0].payload.mass == 0.3


def test_events_round_trip_and_toml(tmp_path: Path) -> None:
    events = [
        grasp(1.0, announced=True, theta_std=[1.0, 0.5, 0.5, 0.5]),
        {"t": 2.0, "kind": "goal", "position": [0.5, 0.0, 0.0], "angle_deg": 30.0},
        {"t": 3.0, "kind": "thruster_fault", "input": 2, "scale": 0.5},
        {"t": 3.0, "kind": "thruster_fault", "input": 4, "stuck": 0.1},
    ]
    sc = six(events)
    assert [e.kind for e in sc.events] == ["grasp", "goal", "thruster_fault", "thruster_fault"]
    assert fimrs.Scenario.from_dict(sc.to_dict()) == sc
    assert sc.updated({"name": "x"}).events == sc.events
    toml = (fimrs.scenario.scenario_path("paper-6dof")).read_text()
    toml += """
[plant]
kind = "model"

[[events]]
t = 10.0
kind = "grasp"
mass = 1.5
com = [0.0, 0.0, 0.0]
inertia = [[0.02, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.03]]
announced = true

[[events]]
t = 50.0
kind = "goal"
position = [0.5, 0.5, 0.0]
"""
    path = tmp_path / "grasp.toml"
    path.write_text(toml)
    loaded = fimrs.load_scenario(path)
    assert loaded.events[0].inertia == (0.02, 0.02, 0.03, 0.0, 0.0, 0.0)
    assert loaded.events[0].announced and loaded.events[0].theta_std is None
    np.testing.assert_array_equal(
        loaded.events[1].goal.vector(loaded.model.describe())[:3], [0.5, 0.5, 0.0]
    )


# --------------------------------------------------------------------------- in the loop


@pytest.fixture(scope="module")
def plain() -> SimResult:
    return fimrs.simulate(six(), seed=1)


@pytest.fixture(scope="module")
def grasped() -> SimResult:
    return fimrs.simulate(six([grasp(2.0)]), seed=1)


def test_unannounced_grasp_changes_the_truth(plain: SimResult, grasped: SimResult) -> None:
    r, before = grasped, grasped.t <= 2.0 + 1e-9
    theta_after = [10.0, 7.01, 7.02, 10.025]
    np.testing.assert_array_equal(
        r.theta_truth[before], np.tile([9.7, 7.0, 7.0, 10.0], (before.sum(), 1))
    )
    np.testing.assert_allclose(
        r.theta_truth[~before], np.tile(theta_after, ((~before).sum(), 1)), atol=1e-14
    )
    # identical until the grasp, different after
    np.testing.assert_array_equal(r.x[before], plain.x[before])
    assert np.abs(r.x[-1] - plain.x[-1]).max() > 1e-6
    [event] = r.events
    assert event["kind"] == "grasp" and event["t"] == pytest.approx(2.0) and not event["announced"]
    np.testing.assert_allclose(event["theta_true"], theta_after, atol=1e-14)
    # metrics compare the estimate with the final truth; theta_true is still the initial one
    m = r.metrics["theta_error_pct"]["m"]
    assert m == pytest.approx(100 * (r.theta_hat[-1, 0] - 10.0) / 10.0)
    np.testing.assert_array_equal(r.theta_true, [9.7, 7.0, 7.0, 10.0])


def test_save_load_keeps_the_truth_series_and_events(grasped: SimResult, tmp_path: Path) -> None:
    grasped.save(tmp_path / "g")
    back = SimResult.load(tmp_path / "g")
    np.testing.assert_array_equal(back.theta_truth, grasped.theta_truth)
    np.testing.assert_array_equal(back.x_goal, grasped.x_goal)
    assert back.events == grasped.events
    assert back.scenario == grasped.scenario


def test_announced_grasp_resets_the_parameter_covariance() -> None:
    std = [1.0, 0.5, 0.5, 0.5]
    sc = six([grasp(2.0, announced=True, theta_std=std), grasp(4.0, announced=True)])
    est = AnnouncedUKF(build_estimator(sc))
    r = run_loop(sc, build_planner(sc), est, seed=1)
    assert len(est.calls) == 2
    first, second = est.calls
    assert first["theta"] is None and second["theta"] is None
    np.testing.assert_array_equal(first["P_theta"], np.diag(np.square(std)))
    np.testing.assert_array_equal(second["P_theta"], sc.P_theta0)  # default: theta_std0
    assert first["n"] == 20 and second["n"] == 40  # before the 21st and 41st measurement
    assert [e["announced"] for e in r.events] == [True, True]
    np.testing.assert_allclose(r.theta_truth[-1], [10.3, 7.02, 7.04, 10.05], atol=1e-13)


def test_announced_grasp_needs_reset_parameters() -> None:
    sc = six([grasp(2.0, announced=True)])

    class Plain:
        theta = np.zeros(4)

    with pytest.raises(
        fimrs.FimrsError,
        match=r"announced grasp event: expected an estimator with reset_parameters",
    ):
        run_loop(sc, build_planner(sc), Plain(), seed=1)


def test_goal_event_moves_the_goal() -> None:
    new = [0.3, 0.0, 0.0]
    sc = six([{"t": 3.0, "kind": "goal", "position": new}])
    r = fimrs.simulate(sc, seed=1)
    after = r.t > 3.0 + 1e-9
    np.testing.assert_array_equal(r.x_goal[~after], np.tile(sc.x_goal, ((~after).sum(), 1)))
    np.testing.assert_array_equal(r.x_goal[after][:, :3], np.tile(new, (after.sum(), 1)))
    np.testing.assert_array_equal(r.goal, r.x_goal)
    # errors follow the goal in effect
    np.testing.assert_allclose(r.errors["position"][-1], np.linalg.norm(r.x[-1, :3] - new))
    assert r.events[0]["kind"] == "goal" and r.events[0]["x_goal"][:3] == new
    # the plans after the event head for the new goal: the force pushes +x, not toward 0
    plain = fimrs.simulate(six(), seed=1)
    assert r.u_plan[4, 0] > plain.u_plan[4, 0]


def test_goal_event_needs_set_goal() -> None:
    sc = six([{"t": 3.0, "kind": "goal", "position": [0.3, 0.0, 0.0]}])

    class Planner:
        pass

    with pytest.raises(fimrs.FimrsError, match=r"goal event: expected a planner with set_goal"):
        run_loop(sc, Planner(), build_estimator(sc), seed=1)


def test_stop_waits_for_pending_goal_events() -> None:
    """A scenario that stops in the goal region does not stop before a goal still to come."""
    from fimrs.events import EventRunner, GoalEvent
    from fimrs.sim import _stop

    sc = six(goal_region={"stop": True})
    model = sc.build_model()
    at_goal = sc.x_goal
    runner = EventRunner(
        [],
        plant=None,
        planner=None,
        estimator=None,
        model=model,
        theta_std0=[1] * 4,
        x_goal=sc.x_goal,
    )
    assert _stop(sc, model, at_goal, runner)
    runner.pending = [GoalEvent(t=5.0, goal=sc.goal)]
    assert not _stop(sc, model, at_goal, runner)


@pytest.mark.parametrize(
    ("event", "fault"),
    [
        ({"input": 0, "scale": 0.0}, ScaledThruster(input=0, scale=0.0, t=2.0)),
        ({"input": 3, "scale": -0.5}, ScaledThruster(input=3, scale=-0.5, t=2.0)),
        ({"input": 1, "stuck": 0.2}, StuckThruster(input=1, value=0.2, t=2.0)),
    ],
)
def test_thruster_fault_event_is_the_fault(event, fault) -> None:
    with_event = fimrs.simulate(six([{"t": 2.0, "kind": "thruster_fault", **event}]), seed=1)
    with_fault = fimrs.simulate(six(), seed=1, faults=[fault])
    np.testing.assert_array_equal(with_event.x, with_fault.x)
    np.testing.assert_array_equal(with_event.u_applied, with_fault.u_applied)
    i, after = event["input"], with_event.t[:-1] >= 2.0 - 1e-9
    np.testing.assert_array_equal(with_event.u_applied[~after], with_event.u[~after])
    expected = event.get("stuck", None)
    if expected is None:
        expected = event["scale"] * with_event.u[after, i]
    np.testing.assert_array_equal(with_event.u_applied[after, i], expected)
    assert with_event.events[0]["kind"] == "thruster_fault" and with_event.events[0]["input"] == i


def test_scaled_thruster_fault_validation() -> None:
    with pytest.raises(fimrs.FimrsError, match=r"ScaledThruster.scale: expected a finite factor"):
        ScaledThruster(input=0, scale=float("nan"))
    with pytest.raises(fimrs.FimrsError, match=r"ScaledThruster.input: expected an input index"):
        fimrs.simulate(six(), faults=[ScaledThruster(input=9)])


def test_mujoco_plant_in_the_loop() -> None:
    """The same short run with MuJoCo as the truth: the loop closes and the truths agree to
    integration accuracy before and after a grasp (the weld's softness after it)."""
    mujoco = pytest.importorskip("mujoco")
    # MuJoCo 4.1: ≈ 3e-14 before the grasp, ≈ 4e-8 after; 3.x: its second-order rotation
    tight = int(mujoco.__version__.split(".")[0]) >= 4
    sc = six([grasp(2.0)])
    model_run = fimrs.simulate(sc, seed=1)
    mj = fimrs.simulate(sc.updated({"plant": {"kind": "mujoco"}}), seed=1)
    assert mj.options["plant"] == "MujocoPlant"
    np.testing.assert_allclose(mj.theta_truth, model_run.theta_truth, atol=1e-14)
    before = mj.t <= 2.0 + 1e-9
    assert np.abs(mj.x[before] - model_run.x[before]).max() < (1e-10 if tight else 1e-5)
    assert np.abs(mj.x - model_run.x).max() < (1e-6 if tight else 1e-3)
