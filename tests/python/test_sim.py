"""The closed loop: short versions of the paper's T1, T2 and 3DoF tests, reproducibility,
goal-region stop, save/load.

The runs are shortened (fewer seconds, shorter horizons) so that the whole file stays fast; the
full-length numbers come from ``fimrs compare`` (see ``docs/compare``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fimrs
from fimrs.sim import SimResult, build_planner, simulate

PLANNING_ARRAYS = (
    "t_plan",
    "u_plan",
    "gamma",
    "cost",
    "tracking_cost",
    "info_cost",
    "iterations",
    "theta_planner",
)
LOOP_ARRAYS = ("t", "x", "u", "y", "theta_hat", "theta_std", "nis")


@pytest.fixture(scope="module")
def six() -> fimrs.Scenario:
    # 40 s with a 20 s horizon: long enough for the attitude manoeuvre and the excitation.
    return fimrs.load_scenario("paper-6dof").updated({"t_final": 40.0, "planner": {"horizon": 20}})


@pytest.fixture(scope="module")
def t1(six: fimrs.Scenario) -> dict[str, SimResult]:
    return {"info": simulate(six, info=True), "zero": simulate(six, info=False)}


def test_series_shapes_and_options(t1: dict[str, SimResult], six: fimrs.Scenario) -> None:
    r = t1["info"]
    K, T = 40, 400
    assert r.t.shape == (T + 1,) and r.x.shape == (T + 1, 13)
    assert r.u.shape == (T, 6) and r.y.shape == (T, 6)
    assert r.theta_hat.shape == (T + 1, 4) and r.theta_std.shape == (T + 1, 4)
    assert r.nis.shape == (T,)
    for k in PLANNING_ARRAYS:
        assert len(getattr(r, k)) == K, k
    assert len(r.status) == K and len(r.solve_time) == K
    np.testing.assert_allclose(r.t[-1], 40.0)
    np.testing.assert_allclose(r.theta_hat[0], six.estimator.theta0)
    np.testing.assert_allclose(r.theta_std[0], six.estimator.theta_std0)
    # the input is held over each planning interval: 10 measurement steps per plan
    np.testing.assert_array_equal(r.u[::10], r.u_plan)
    # inputs within bounds
    assert np.all(r.u >= np.asarray(six.planner.u_min) - 1e-9)
    assert np.all(r.u <= np.asarray(six.planner.u_max) + 1e-9)
    assert r.options["info"] is True and r.options["update"] is True
    assert np.all(r.gamma > 0) and np.all(t1["zero"].gamma == 0.0)


def test_t1_information_learns_izz(t1: dict[str, SimResult]) -> None:
    """T1 (short): with information weighting Izz is learned; with γ = 0 it is not, while m,
    Ixx, Iyy are learned in both."""
    a, b = t1["info"].metrics, t1["zero"].metrics
    assert abs(a["theta_error_pct"]["Izz"]) < 2.0
    assert b["theta_std_final"]["Izz"] > 5.0 * a["theta_std_final"]["Izz"]
    for m in (a, b):
        for n in ("m", "Ixx", "Iyy"):
            assert abs(m["theta_error_pct"][n]) < 5.0, (n, m["theta_error_pct"])
    # the γ = 0 motion gives Izz (almost) nothing: σ stays near its prior of 3 kg m²
    assert b["theta_std_final"]["Izz"] > 1.5


def test_t2_frozen_model_tracks_worse(six: fimrs.Scenario, t1: dict[str, SimResult]) -> None:
    """T2 (short): updating settles in the goal region; the frozen initial model does not."""
    upd = t1["info"].metrics
    frozen_run = simulate(six, info=True, update=False)
    frozen = frozen_run.metrics
    assert upd["settle_time_s"] is not None and upd["settle_time_s"] < 40.0
    assert upd["final_position_error_m"] < 1e-3 and upd["final_attitude_error_deg"] < 0.1
    assert frozen["settle_time_s"] is None
    assert frozen["max_position_error_last20pct_m"] > 10 * upd["max_position_error_last20pct_m"]
    # the frozen planner always used the initial guess
    np.testing.assert_array_equal(
        frozen_run.theta_planner, np.tile(six.estimator.theta0, (len(frozen_run.t_plan), 1))
    )
    # ... while the updating one used the estimates
    assert not np.allclose(t1["info"].theta_planner[-1], six.estimator.theta0)


def test_3dof_torque_only_with_information() -> None:
    sc = fimrs.load_scenario("paper-3dof").updated({"t_final": 20.0, "planner": {"horizon": 20}})
    a, b = simulate(sc, info=True), simulate(sc, info=False)
    bound = sc.planner.u_max[2]
    assert np.max(np.abs(b.u[:, 2])) < 1e-8
    assert np.max(np.abs(a.u[:, 2])) >= 0.1 * bound
    prior = sc.estimator.theta_std0[1]
    assert b.metrics["theta_std_final"]["Izz"] > 0.95 * prior
    assert a.metrics["theta_std_final"]["Izz"] < 0.2 * prior
    assert abs(a.metrics["theta_error_pct"]["Izz"]) < 10.0


@pytest.fixture(scope="module")
def short3() -> fimrs.Scenario:
    return fimrs.load_scenario("paper-3dof").updated({"t_final": 8.0, "planner": {"horizon": 10}})


def _same(a: SimResult, b: SimResult) -> None:
    for k in LOOP_ARRAYS + PLANNING_ARRAYS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.status == b.status


def test_same_seed_same_result(short3: fimrs.Scenario) -> None:
    a, b = simulate(short3, seed=3), simulate(short3, seed=3)
    _same(a, b)  # everything but wall-clock solve times
    c = simulate(short3, seed=4)
    assert not np.array_equal(a.y, c.y)


def test_save_load_round_trip(short3: fimrs.Scenario, tmp_path: Path) -> None:
    r = simulate(short3, seed=1, info=False)
    npz, js = r.save(tmp_path / "run")
    assert npz.exists() and js.exists()
    back = SimResult.load(js)
    _same(r, back)
    np.testing.assert_array_equal(r.solve_time, back.solve_time)
    assert back.scenario == r.scenario
    assert back.metrics == r.metrics
    assert back.options == r.options


def test_stops_in_goal_region(short3: fimrs.Scenario) -> None:
    # a generous region, reached quickly: the loop must end there, at a planning step
    sc = short3.updated(
        {
            "t_final": 30.0,
            "goal_region": {
                "stop": True,
                "position_tol": 0.05,
                "attitude_tol_deg": 5.0,
                "velocity_tol": 0.05,
                "angular_velocity_tol": 0.05,
            },
        }
    )
    r = simulate(sc, info=False)
    assert r.t[-1] < 30.0
    assert r.in_goal[-1] and not r.in_goal[:-1][:: sc.measurements_per_step].any()
    np.testing.assert_allclose(r.t[-1] % sc.planner.dt, 0.0, atol=1e-9)
    assert r.metrics["time_to_goal_s"] <= r.t[-1]


def test_sqp_planner_and_bad_planner(short3: fimrs.Scenario) -> None:
    r = simulate(short3.updated({"t_final": 3.0}), planner="sqp")
    assert r.options["planner"] == "sqp" and len(r.t_plan) == 3
    with pytest.raises(ValueError, match="planner"):
        build_planner(short3, planner="acado")


def test_plots_write_pngs(short3: fimrs.Scenario, tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    runs = {"info": simulate(short3), "gamma0": simulate(short3, info=False)}
    paths = fimrs.plots.save_all(runs, tmp_path)
    assert {p.name for p in paths} >= {
        "parameters.png",
        "tracking.png",
        "gamma.png",
        "trajectory.png",
        "inputs-info.png",
    }
    assert all(p.stat().st_size > 1000 for p in paths)
    fig = fimrs.plots.plot_trajectory(
        simulate(
            fimrs.load_scenario("paper-6dof").updated({"t_final": 2.0, "planner": {"horizon": 5}})
        )
    )
    assert fig.axes[0].name == "3d"


def test_astrobee_body_frame_loop_converges() -> None:
    """The Astrobee-scale scenario (body-frame thrust, 0.15 kg m², 2 Hz planning) runs and
    approaches the goal within its small thrust limits."""
    sc = fimrs.load_scenario("astrobee").updated({"t_final": 20.0, "planner": {"horizon": 20}})
    r = simulate(sc)
    err = r.errors
    assert err["position"][-1] < 0.1 * err["position"][0]
    assert err["attitude_deg"][-1] < 0.1 * err["attitude_deg"][0]
    assert np.all(np.abs(r.u) <= np.asarray(sc.planner.u_max) + 1e-9)
    assert abs(r.metrics["theta_error_pct"]["m"]) < 5.0
