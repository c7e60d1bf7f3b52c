"""The model description: one set of attributes that every part of fimrs reads.

Nothing outside the model definitions branches on which model it is; the generic error
map, goal errors and scenario states read the description and reproduce the former
model-specific formulas exactly.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import fimrs
from fimrs import error_state as es
from fimrs import models
from fimrs.metrics import goal_errors
from fimrs.scenario import Scenario, ScenarioError, load_scenario, nonphysical_theta

PACKAGE = Path(fimrs.__file__).parent
#: The model definitions: the only modules allowed to name the built-in models.
DEFINITIONS = {"models.py", "casadi_models.py"}
BRANCHES = [
    re.compile(r"isinstance\(.*\b(RigidBody6|Planar3)\b"),
    re.compile(r"[=!]=\s*[\"'](RigidBody6|Planar3)[\"']"),
    re.compile(r"[\"'](RigidBody6|Planar3)[\"']\s*[=!]="),
    re.compile(r"\bkind\s*[=!]="),
]


def test_nothing_outside_the_model_definitions_branches_on_the_model() -> None:
    hits = []
    for path in sorted(PACKAGE.glob("*.py")):
        if path.name in DEFINITIONS:
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if any(rx.search(line) for rx in BRANCHES):
                hits.append(f"{path.name}:{n}: {line.strip()}")
    assert not hits, "\n".join(hits)


# ---------------------------------------------------------------------------- the description


def test_rigid_body6_description() -> None:
    m = fimrs.RigidBody6()
    assert (m.nx, m.nu, m.ntheta, m.name) == (13, 6, 4, "RigidBody6")
    assert m.quaternion == 3 and list(m.angles) == [] and list(m.positions) == [0, 1, 2]
    assert list(m.measured) == list(range(7, 13)) and list(m.pose_indices) == list(range(7))
    assert list(m.positive) == [0, 1, 2, 3]
    names = [n for n, _ in m.constraints]
    assert names == ["Ixx + Iyy >= Izz", "Ixx + Izz >= Iyy", "Iyy + Izz >= Ixx"]
    assert [list(a) for _, a in m.constraints] == [[0, 1, 1, -1], [0, 1, -1, 1], [0, -1, 1, 1]]
    assert models.error_dim(m) == 12 and models.is_model(m)
    assert isinstance(m, models.ModelDescription)
    assert list(models.linear_velocities(m)) == [7, 8, 9]
    assert list(models.angular_velocities(m)) == [10, 11, 12]
    assert list(models.force_inputs(m)) == [0, 1, 2]
    assert list(models.torque_inputs(m)) == [3, 4, 5]


def test_planar3_description() -> None:
    m = fimrs.Planar3()
    assert (m.nx, m.nu, m.ntheta, m.name) == (6, 3, 2, "Planar3")
    assert m.quaternion is None and list(m.angles) == [2] and list(m.positions) == [0, 1]
    assert list(m.measured) == [3, 4, 5] and list(m.positive) == [0, 1]
    assert list(m.constraints) == []
    assert models.error_dim(m) == 6 and models.is_model(m)
    assert list(models.linear_velocities(m)) == [3, 4]
    assert list(models.angular_velocities(m)) == [5]
    assert list(models.force_inputs(m)) == [0, 1] and list(models.torque_inputs(m)) == [2]


def test_the_registry_builds_the_built_ins() -> None:
    assert models.MODEL_KINDS == ("RigidBody6", "Planar3")
    body = models.build_model("RigidBody6", force_frame="body")
    assert body.name == "RigidBody6" and body.force_frame == "body"
    assert models.build_model("Planar3", force_frame="body").name == "Planar3"
    assert models.describe("Planar3") is models.describe("Planar3", force_frame="body")
    assert not models.is_model(object())


def test_physical_parameters_are_read_from_positive_and_constraints() -> None:
    rb, pl = fimrs.RigidBody6(), fimrs.Planar3()
    assert nonphysical_theta(rb, [9.7, 5.0, 5.0, 10.0]) is None  # a thin plate
    assert nonphysical_theta(rb, [9.7, 2.0, 7.0, 10.0]) == (
        "principal inertias of a rigid body (Ixx + Iyy >= Izz: 2 + 7 < 10)"
    )
    assert "Iyy + Izz >= Ixx: 5 + 7 < 20" in nonphysical_theta(rb, [1.0, 20.0, 5.0, 7.0])
    assert nonphysical_theta(rb, [0.0, 5.0, 5.0, 7.0]) == "positive numbers"
    assert nonphysical_theta(pl, [1.0, 100.0]) is None
    assert nonphysical_theta(pl, [1.0, -1.0]) == "positive numbers"


# ---------------------------------------------------------------------------- the former formulas


def _old_error(kind, X, goal, attitude):
    X = np.atleast_2d(X)
    if kind == "RigidBody6":
        qe = es._error_quaternion(X, goal)
        eq = qe[:, :3]
        if attitude == "rotvec":
            eq = es._log_scale(qe)[0][:, None] * eq
        d = X - goal
        return np.concatenate([d[:, 0:3], eq, d[:, 7:13]], axis=1)
    e = X - goal
    e[:, 2] = np.arctan2(np.sin(e[:, 2]), np.cos(e[:, 2]))
    return e


def _old_error_jacobian(kind, X, goal, attitude):
    X = np.atleast_2d(X)
    ne = 12 if kind == "RigidBody6" else 6
    E = np.broadcast_to(np.eye(ne), (X.shape[0], ne, ne)).copy()
    if kind == "RigidBody6":
        if attitude == "rotvec":
            qe = es._error_quaternion(X, goal)
            k, theta = es._log_scale(qe)
            E[:, 3:6, 3:6] = es._inverse_right_jacobian(k[:, None] * qe[:, :3], theta)
        else:
            lg = es.quat_left(es._conj(goal[..., 3:7]))
            qe = es._apply_left(es._conj(goal[..., 3:7]), X[:, 3:7])
            s = np.where(qe[:, 3] >= 0.0, 1.0, -1.0)
            E[:, 3:6, 3:6] = 0.5 * s[:, None, None] * (lg @ es.quat_left(X[:, 3:7]))[:, :3, :3]
    return E


def _old_tangent_dynamics(kind, X, A, B):
    if kind != "RigidBody6":
        return A, B
    T, F = np.r_[0:3, 6:12], np.r_[0:3, 7:13]
    L = es.quat_left(X[:, 3:7])
    G = 0.5 * L[:, :, :3]
    Gp = 2.0 * np.swapaxes(L, 1, 2)[:, :3, :] / np.sum(X[:, 3:7] ** 2, axis=1)[:, None, None]
    n = A.shape[0]
    AT = np.empty((n, 13, 12))
    AT[:, :, T] = A[:, :, F]
    AT[:, :, 3:6] = A[:, :, 3:7] @ G[:-1]
    At = np.empty((n, 12, 12))
    At[:, T, :] = AT[:, F, :]
    At[:, 3:6, :] = Gp[1:] @ AT[:, 3:7, :]
    Bt = np.empty((n, 12, B.shape[2]))
    Bt[:, T, :] = B[:, F, :]
    Bt[:, 3:6, :] = Gp[1:] @ B[:, 3:7, :]
    return At, Bt


def _old_tangent_difference(kind, X, Xref):
    X, Xref = np.atleast_2d(X), np.atleast_2d(Xref)
    if kind == "RigidBody6":
        qr = Xref[:, 3:7] * np.array([-1.0, -1.0, -1.0, 1.0])
        qd = np.einsum("kij,kj->ki", es.quat_left(qr), X[:, 3:7])
        s = np.where(qd[:, 3:4] >= 0.0, 1.0, -1.0)
        dth = 2.0 * s * qd[:, :3] / np.sum(Xref[:, 3:7] ** 2, axis=1)[:, None]
        d = X - Xref
        return np.concatenate([d[:, 0:3], dth, d[:, 7:13]], axis=1)
    d = X - Xref
    d[:, 2] = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
    return d


def _old_goal_errors(kind, x, x_goal):
    from fimrs.metrics import _quat_conj_mul

    x = np.atleast_2d(np.asarray(x, dtype=float))
    if kind == "RigidBody6":
        dq = _quat_conj_mul(np.asarray(x_goal[3:7]), x[:, 3:7])
        dq *= np.where(dq[:, 3:4] < 0.0, -1.0, 1.0)
        dr, dv, dw = x[:, 0:3] - x_goal[0:3], x[:, 7:10] - x_goal[7:10], x[:, 10:13] - x_goal[10:13]
        e = np.column_stack([dr, dq[:, :3], dv, dw])
        att = np.degrees(2.0 * np.arctan2(np.linalg.norm(dq[:, :3], axis=1), dq[:, 3]))
    else:
        dpsi = np.angle(np.exp(1j * (x[:, 2] - x_goal[2])))
        dr, dv, dw = x[:, 0:2] - x_goal[0:2], x[:, 3:5] - x_goal[3:5], x[:, 5:6] - x_goal[5:6]
        e = np.column_stack([dr, dpsi, dv, dw])
        att = np.degrees(np.abs(dpsi))
    return {
        "e": e,
        "norm": np.linalg.norm(e, axis=1),
        "position": np.linalg.norm(dr, axis=1),
        "attitude_deg": att,
        "velocity": np.linalg.norm(dv, axis=1),
        "angular_velocity": np.linalg.norm(dw, axis=1),
    }


def _states(model, n, rng):
    X = 3.0 * rng.normal(size=(n, model.nx))
    q = model.quaternion
    if q is not None:
        X[:, q : q + 4] /= np.linalg.norm(X[:, q : q + 4], axis=1)[:, None]
    return X


MODELS = [fimrs.RigidBody6(), fimrs.RigidBody6(force_frame="body"), fimrs.Planar3()]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: f"{m.name}")
@pytest.mark.parametrize("attitude", es.ATTITUDE_ERRORS)
def test_the_generic_error_map_reproduces_the_former_one(model, attitude) -> None:
    rng = np.random.default_rng(3)
    X, G = _states(model, 9, rng), _states(model, 9, rng)
    for goal in (G, G[0]):
        assert np.array_equal(
            es.error(model, X, goal, attitude), _old_error(model.name, X, goal, attitude)
        )
        assert np.array_equal(
            es.error_jacobian(model, X, goal, attitude),
            _old_error_jacobian(model.name, X, goal, attitude),
        )
    A = rng.normal(size=(8, model.nx, model.nx))
    B = rng.normal(size=(8, model.nx, model.nu))
    for new, old in zip(
        es.tangent_dynamics(model, X, A, B), _old_tangent_dynamics(model.name, X, A, B), strict=True
    ):
        assert np.array_equal(new, old)
    assert np.array_equal(
        es.tangent_difference(model, X, G), _old_tangent_difference(model.name, X, G)
    )
    assert es.error_dim(model) == (12 if model.quaternion is not None else 6)
    assert np.array_equal(es.position_indices(model), np.asarray(model.positions))


@pytest.mark.parametrize("model", MODELS, ids=lambda m: f"{m.name}")
def test_goal_errors_read_the_description_and_match_the_former_ones(model) -> None:
    rng = np.random.default_rng(5)
    X, g = _states(model, 11, rng), _states(model, 1, rng)[0]
    new, old = goal_errors(model, X, g), _old_goal_errors(model.name, X, g)
    assert new.keys() == old.keys()
    for k in new:
        assert np.array_equal(new[k], old[k]), k


def test_tangent_index_refuses_the_quaternion() -> None:
    rb = fimrs.RigidBody6()
    assert list(es.tangent_index(rb, [0, 2, 7, 12])) == [0, 2, 6, 11]
    with pytest.raises(ValueError, match=r"quaternion x\[3:7\]"):
        es.tangent_index(rb, [4])
    assert list(es.tangent_index(fimrs.Planar3(), [0, 5])) == [0, 5]


# ---------------------------------------------------------------------------- scenario states


@pytest.mark.parametrize("name", ["paper-6dof", "paper-3dof"])
def test_a_plain_state_vector_is_the_same_scenario(name: str) -> None:
    sc = load_scenario(name)
    d = sc.to_dict()
    d["start"], d["goal"] = {"state": sc.x0.tolist()}, {"state": sc.x_goal.tolist()}
    plain = Scenario.from_dict(d)
    assert np.array_equal(plain.x0, sc.x0) and np.array_equal(plain.x_goal, sc.x_goal)
    assert np.array_equal(plain.Sigma, sc.Sigma)
    again = Scenario.from_dict(plain.to_dict())
    assert again == plain and again.to_dict()["start"] == {"state": sc.x0.tolist()}


def test_plain_state_vectors_are_validated() -> None:
    d = load_scenario("paper-6dof").to_dict()
    bad = dict(d, start={"state": [0.0] * 12})
    with pytest.raises(ScenarioError, match=r"\[start\]\.state: expected 13 numbers, got 12"):
        Scenario.from_dict(bad)
    x = [0.0] * 13
    x[6] = 2.0
    with pytest.raises(ScenarioError, match=r"\[goal\]\.state: expected a unit quaternion"):
        Scenario.from_dict(dict(d, goal={"state": x}))
    mixed = dict(d, start={"state": [0.0] * 6 + [1.0] + [0.0] * 6, "position": [0.0] * 3})
    with pytest.raises(ScenarioError, match=r"\[start\]\.position: expected either 'state'"):
        Scenario.from_dict(mixed)
    d3 = load_scenario("paper-3dof").to_dict()
    with pytest.raises(ScenarioError, match=r"\[start\]\.state: expected 6 numbers"):
        Scenario.from_dict(dict(d3, start={"state": [0.0] * 13}))
