"""Scenarios of your own robot: ``[model] kind = "python"`` loads a factory from a Python
file; everything that re-creates the model from a scenario (the loop, result files, worker
processes, the CLI) works with it; and the example robot (``examples/planar_com``) is
physically right and learns its parameters, better with information than without."""

from __future__ import annotations

import pickle
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import fimrs
from fimrs.scenario import Scenario, ScenarioError, load_scenario

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "planar_com"
SCENARIO = EXAMPLE / "planar-com.toml"
TRUTH = np.array([9.6, 0.15, 0.03, -0.02])


def _robot():
    sys.path.insert(0, str(EXAMPLE))
    try:
        import robot
    finally:
        sys.path.remove(str(EXAMPLE))
    return robot


def _write(tmp_path: Path, model_table: str, robot: str | None = None) -> Path:
    """The example scenario with another ``[model]`` table (and a robot file)."""
    text = SCENARIO.read_text(encoding="utf-8")
    head, rest = text.split("[model]", 1)
    rest = rest.split("[truth]", 1)[1]
    if robot is not None:
        (tmp_path / "robot.py").write_text(textwrap.dedent(robot), encoding="utf-8")
    p = tmp_path / "sc.toml"
    p.write_text(f"{head}[model]\n{textwrap.dedent(model_table)}\n[truth]{rest}", encoding="utf-8")
    return p


EXAMPLE_ROBOT = f"""
import sys
sys.path.insert(0, {str(EXAMPLE)!r})
from robot import make_model as _make

def make_model(name="PlanarCoM"):
    return _make(name)

def not_a_model():
    return 42

def broken(**kw):
    raise RuntimeError("no thrusters today")

VALUE = 3
"""


# ---------------------------------------------------------------------------- loading


def test_the_example_scenario_loads_its_robot():
    sc = load_scenario(SCENARIO)
    model = sc.build_model()
    assert isinstance(model, fimrs.CasadiModel) and model.name == "PlanarCoM"
    assert sc.model.kind == "python" and sc.model.path == str(EXAMPLE / "robot.py")
    assert model.param_names == ["m", "Izz", "cx", "cy"] and list(model.positive) == [0, 1]
    # the factory ran once: every access shares that model, across updated copies too
    assert sc.model.describe() is model and sc.updated({"t_final": 10.0}).build_model() is model
    assert np.array_equal(sc.x0, [1.0, 0, 0, 0, 0, 0]) and np.array_equal(sc.x_goal, np.zeros(6))
    assert sc.Sigma.shape == (3, 3) and sc.model.nerror == 6


def test_a_relative_path_is_relative_to_the_scenario_file(tmp_path, monkeypatch):
    p = _write(tmp_path, 'kind = "python"\npath = "robot.py"', EXAMPLE_ROBOT)
    monkeypatch.chdir("/")
    sc = load_scenario(p)
    assert sc.model.path == str((tmp_path / "robot.py").resolve())
    assert sc.model.factory == "make_model" and sc.model.options == {}
    d = sc.to_dict()
    assert d["model"] == {
        "kind": "python",
        "path": sc.model.path,
        "factory": "make_model",
        "options": {},
    }
    assert Scenario.from_dict(d) == sc


def test_options_are_the_factorys_keyword_arguments(tmp_path):
    p = _write(
        tmp_path, 'kind = "python"\npath = "robot.py"\noptions = { name = "Other" }', EXAMPLE_ROBOT
    )
    sc = load_scenario(p)
    assert sc.build_model().name == "Other" and sc.to_dict()["model"]["options"] == {
        "name": "Other"
    }
    assert sc.build_model() is not load_scenario(SCENARIO).build_model()


@pytest.mark.parametrize(
    ("table", "match"),
    [
        (
            'kind = "python"\npath = "nowhere.py"',
            r"\[model\]\.path: no such Python file '.*nowhere\.py'",
        ),
        ('kind = "python"', r"\[model\]\.path: missing required key"),
        (
            'kind = "python"\npath = "."',
            r"\[model\]\.path: expected a Python file, got the directory",
        ),
        (
            'kind = "python"\npath = "robot.py"\nfactory = "make_robot"',
            r"\[model\]\.factory: '.*robot\.py' has no function 'make_robot'",
        ),
        (
            'kind = "python"\npath = "robot.py"\nfactory = "VALUE"',
            r"has no function 'VALUE' \(it is of type int\)",
        ),
        (
            'kind = "python"\npath = "robot.py"\nfactory = "not a name"',
            r"\[model\]\.factory: expected a Python function name",
        ),
        (
            'kind = "python"\npath = "robot.py"\nfactory = "not_a_model"',
            r"\[model\]\.factory: not_a_model\(\) in '.*robot\.py' returned int, expected a fimrs model .*missing: nx, nu",
        ),
        (
            'kind = "python"\npath = "robot.py"\nfactory = "broken"',
            r"\[model\]\.factory: broken\(\) in '.*robot\.py' raised RuntimeError: no thrusters today",
        ),
        (
            'kind = "python"\npath = "robot.py"\noptions = { colour = "red" }',
            r"make_model\(\) in .* raised TypeError: .*colour",
        ),
        (
            'kind = "python"\npath = "robot.py"\noptions = 3',
            r"\[model\]\.options: expected a table",
        ),
        (
            'kind = "python"\npath = "robot.py"\nforce_frame = "body"',
            r"\[model\]\.force_frame: a model of kind = \"python\" sets it",
        ),
        ('kind = "python"\npath = "robot.py"\nmodule = "x"', r"\[model\]: unknown key 'module'"),
        (
            'kind = "Planar3"\npath = "robot.py"',
            r"\[model\]\.path: only for kind = \"python\", not Planar3",
        ),
        ('kind = "Robot"', r"\[model\]\.kind: expected one of 'RigidBody6', 'Planar3', 'python'"),
    ],
)
def test_loading_errors_name_the_key_the_file_and_the_factory(tmp_path, table, match):
    p = _write(tmp_path, table, EXAMPLE_ROBOT)
    with pytest.raises(ScenarioError, match=match):
        load_scenario(p)


def test_an_import_error_in_the_robot_file_names_it(tmp_path):
    p = _write(tmp_path, 'kind = "python"\npath = "robot.py"', "import no_such_module_here\n")
    with pytest.raises(
        ScenarioError, match=r"\[model\]\.path: importing '.*robot\.py' raised ModuleNotFoundError"
    ):
        load_scenario(p)


def test_the_rest_of_the_scenario_is_validated_against_the_robot(tmp_path):
    text = SCENARIO.read_text(encoding="utf-8")
    bad = text.replace("theta = [9.6, 0.15, 0.03, -0.02]", "theta = [9.6, -0.15, 0.03, -0.02]")
    (tmp_path / "robot.py").write_text((EXAMPLE / "robot.py").read_text())
    p = tmp_path / "bad.toml"
    p.write_text(bad)
    with pytest.raises(ScenarioError, match=r"\[truth\]\.theta: expected positive numbers"):
        load_scenario(p)
    # a negative offset is physical: only m and Izz must be positive
    assert load_scenario(SCENARIO).truth.theta[3] < 0
    p.write_text(text.replace("Q = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]", "Q = [1.0, 1.0]"))
    with pytest.raises(ScenarioError, match=r"\[planner\]\.Q: expected 6 numbers, got 2"):
        load_scenario(p)
    p.write_text(
        text.replace("info_scale = [9.6, 0.15, 0.03, 0.03]", "info_scale = [1.0, 0.0, 1.0, 1.0]")
    )
    with pytest.raises(ScenarioError, match=r"\[planner\]\.info_scale: expected positive numbers"):
        load_scenario(p)


def test_a_plain_state_vector_is_the_same_scenario():
    sc = load_scenario(SCENARIO)
    d = sc.to_dict()
    d["start"], d["goal"] = {"state": sc.x0.tolist()}, {"state": sc.x_goal.tolist()}
    plain = Scenario.from_dict(d)
    assert np.array_equal(plain.x0, sc.x0) and np.array_equal(plain.x_goal, sc.x_goal)
    assert Scenario.from_dict(plain.to_dict()) == plain
    with pytest.raises(ScenarioError, match=r"\[start\]\.state: expected 6 numbers, got 5"):
        Scenario.from_dict(dict(d, start={"state": [0.0] * 5}))


def test_the_scenario_pickles_as_data_and_reloads_its_robot():
    sc = load_scenario(SCENARIO).updated({"t_final": 2.0})
    again = pickle.loads(pickle.dumps(sc))
    assert again == sc and again.build_model() is sc.build_model()


# ---------------------------------------------------------------------------- the robot


def test_the_robot_conserves_momentum_about_its_centre_of_mass():
    """Integrate the dynamics finely under varying inputs and check Newton and Euler on the
    trajectory: d(m v_C)/dt = R F and, about a fixed point P, dL_P/dt = (r_O − P) × R F + τ,
    with C = O + R c (second-order central differences)."""
    model = _robot().make_model()
    m, izz, cx, cy = TRUTH

    def U(t):
        return np.array([0.4 * np.sin(0.7 * t), 0.3 * np.cos(1.3 * t), 0.03 * np.sin(0.5 * t + 1)])

    h, n = 1e-3, 8000
    X = [np.array([0.3, -0.2, 0.5, 0.01, -0.02, 0.1])]
    for k in range(n):
        X.append(model.step(X[-1], U(k * h + 0.5 * h), TRUTH, h))  # midpoint input
    X, T = np.array(X), h * np.arange(n + 1)

    def rot(p, a):
        c, s = np.cos(p), np.sin(p)
        return np.stack([c * a[0] - s * a[1], s * a[0] + c * a[1]], axis=-1)

    r_c = X[:, :2] + rot(X[:, 2], (cx, cy))
    v_c = X[:, 3:5] + X[:, 5:6] * rot(X[:, 2], (-cy, cx))
    np.testing.assert_allclose((r_c[2:] - r_c[:-2]) / (2 * h), v_c[1:-1], atol=1e-6)
    Uk = np.array([U(t) for t in T[1:-1]])
    force = rot(X[1:-1, 2], Uk[:, :2].T)
    np.testing.assert_allclose(m * (v_c[2:] - v_c[:-2]) / (2 * h), force, atol=1e-5)

    def cross(a, b):
        return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]

    P = np.array([0.5, 0.7])
    L = m * cross(r_c - P, v_c) + izz * X[:, 5]
    torque = cross(X[1:-1, :2] - P, force) + Uk[:, 2]
    np.testing.assert_allclose((L[2:] - L[:-2]) / (2 * h), torque, atol=1e-5)


def test_without_an_offset_the_robot_is_planar3_with_body_fixed_thrusters():
    model, p3 = _robot().make_model(), fimrs.Planar3()
    rng = np.random.default_rng(0)
    for _ in range(10):
        x, u = rng.normal(size=6), rng.normal(size=3)
        c, s = np.cos(x[2]), np.sin(x[2])
        u_inertial = np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]])
        np.testing.assert_allclose(
            model.f(x, u, [9.6, 0.15, 0.0, 0.0]), p3.f(x, u_inertial, [9.6, 0.15]), atol=1e-15
        )


# ---------------------------------------------------------------------------- the loop


def short(t_final: float = 2.0) -> Scenario:
    return load_scenario(SCENARIO).updated({"t_final": t_final})


def test_results_of_a_python_model_save_and_load(tmp_path):
    r = fimrs.simulate(short(), seed=1)
    npz, _ = r.save(tmp_path / "run")
    again = fimrs.SimResult.load(tmp_path / "run")
    assert again.scenario == r.scenario and np.array_equal(again.theta_hat, r.theta_hat)
    assert npz.exists() and again.x.shape == (21, 6)


def test_worker_processes_reload_the_robot():
    from fimrs.campaign import montecarlo

    summary = montecarlo(short(1.0), runs=2, jobs=2, progress=False)
    assert summary["theta_final.m"]["missing"] == 0


def test_the_cli_runs_the_example(tmp_path, capsys):
    from fimrs.cli import main

    out = tmp_path / "out"
    code = main(
        ["run", str(SCENARIO), "--set", "t_final=2.0", "--no-plots", "--quiet", "--out", str(out)]
    )
    text = capsys.readouterr().out
    assert code == 0, text
    assert "cx error [%]" in text and "planar-com: 4 planning steps" in text
    assert (out / "result.json").exists() and (out / "metrics.json").exists()
    assert main(["scenarios"]) == 0


def test_the_ipopt_reference_plans_for_the_robot():
    # (horizon 20: with 30 intervals IPOPT stalls at 500 iterations from this exactly
    # symmetric start, for reasons of its own; fimrs's SQP does not)
    sc = short().updated({"planner": {"horizon": 20}})
    from fimrs.sim import build_planner

    # (γ = 0: from a start at rest IPOPT has no way out of the zero-input point of the
    # information term, which fimrs's SQP probes; the tracking NLP is what is compared)
    ref = build_planner(sc, info=False, planner="ipopt")
    ours = build_planner(sc, info=False, planner="sqp")
    theta, P = np.asarray(sc.estimator.theta0), sc.P_theta0
    a, b = ref.solve(sc.x0, theta, P, t=0.0), ours.solve(sc.x0, theta, P, t=0.0)
    assert np.isfinite(a.cost) and abs(a.cost - b.cost) <= 1e-4 * b.cost, (a.cost, b.cost)


LEARN_T_FINAL = 60.0


@pytest.fixture(scope="module")
def runs():
    sc = load_scenario(SCENARIO).updated({"t_final": LEARN_T_FINAL})
    return fimrs.simulate(sc, info=True, seed=0), fimrs.simulate(sc, info=False, seed=0)


def test_the_example_robot_learns_its_parameters(runs):
    info, _ = runs
    th, sd = info.theta_hat[-1], info.theta_std[-1]
    err = th - TRUTH
    rel = _relative_errors(info)  # the offset relative to |c|
    assert np.all(rel < 0.02), rel
    assert np.all(np.abs(err) < 3 * sd), err / sd  # honest σ
    assert info.metrics["final_position_error_m"] < 0.01


def _relative_errors(result):
    err = np.abs(result.theta_hat[-1] - TRUTH)
    offset = np.linalg.norm(TRUTH[2:])
    return err / np.r_[TRUTH[:2], offset, offset]


def test_information_beats_the_goal_alone(runs):
    info, off = runs
    sd_on, sd_off = info.theta_std[-1], off.theta_std[-1]

    # the goal alone (a push along the body x axis) excites less: the planner's criterion,
    # the sum of relative variances, is more than 10x larger without information (about
    # 100x over seeds 0-5), and so are the σ of Izz and cx (a sideways push, a turn); the
    # push along x alone already informs m and cy about as well
    def a_criterion(sd):
        return np.sum((sd / np.abs(TRUTH)) ** 2)

    assert a_criterion(sd_off) > 10 * a_criterion(sd_on), (sd_on, sd_off)
    assert sd_off[1] > 10 * sd_on[1] and sd_off[2] > 10 * sd_on[2], (sd_on, sd_off)
    assert sd_off[0] > sd_on[0] and sd_off[3] > 0.5 * sd_on[3], (sd_on, sd_off)
    # and the estimates are worse: Izz more than 2% off without information
    rel_on, rel_off = _relative_errors(info), _relative_errors(off)
    assert rel_off[1] > 0.02 and rel_off.max() > 5 * rel_on.max(), (rel_on, rel_off)
    # the information-aware plan turns: it uses the full torque, the goal alone a third
    assert info.metrics["max_abs_u"]["tau"] > 2 * off.metrics["max_abs_u"]["tau"]


def test_the_readme_shows_the_example_as_it_is():
    import re

    readme = (EXAMPLE.parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Your own robot", 1)[1].split("\n## ", 1)[0]
    code = re.findall(r"```python\n(.*?)```", section, re.S)[0]
    toml = re.findall(r"```toml\n(.*?)```", section, re.S)[0]
    assert toml.strip() == SCENARIO.read_text(encoding="utf-8").strip()
    env: dict = {}
    exec(compile(code, "README.md", "exec"), env)  # noqa: S102
    ours, theirs = env["make_model"](), _robot().make_model()
    rng = np.random.default_rng(4)
    for _ in range(5):
        x, u = rng.normal(size=6), rng.normal(size=3)
        assert np.array_equal(ours.f(x, u, TRUTH), theirs.f(x, u, TRUTH))
