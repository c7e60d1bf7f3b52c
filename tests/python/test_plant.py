"""Plants: the model's own RK4, and MuJoCo as an independent truth checked against fimrs's
RK4 (principal inertia) and against an independent numpy Newton-Euler RK4 (full inertia,
grasped payloads).

Agreement measured with MuJoCo 4.1 over 20 s at dt = 0.01 s: about 1e-11 (principal and
full inertia, both force frames); after a grasp about 2e-6 (the weld's softness). MuJoCo 3.x
integrates the free joint's rotation to second order only (error ∝ dt², about 1e-6 here),
so the tolerances depend on the version.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import fimrs
from fimrs import inertia
from fimrs.plant import ModelPlant, Payload, Plant, grasped_theta

THETA4 = np.array([9.7, 7.0, 7.0, 10.0])
#: A full-inertia truth: CoM off the origin, products of inertia.
THETA10 = np.array([9.7, 0.1, -0.05, 0.08, 7.0, 7.5, 10.0, 0.3, -0.2, 0.15])
PAYLOAD = Payload(2.0, (0.4, -0.2, 0.3), (0.05, 0.06, 0.04, 0.01, -0.005, 0.002))
DT = 0.01


def x_start() -> np.ndarray:
    q = Rotation.from_rotvec([0.3, 0.5, -0.2]).as_quat()
    return np.concatenate([[1.0, 2.0, 3.0], q, [0.1, -0.2, 0.05], [0.3, -0.2, 0.4]])


# --------------------------------------------------------------------------- numpy reference


def _x(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b (numpy's cross is slow for single 3-vectors)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of scalar-last quaternions."""
    av, aw, bv, bw = a[:3], a[3], b[:3], b[3]
    return np.concatenate([aw * bv + bw * av + _x(av, bv), [aw * bw - av @ bv]])


def _rot(q: np.ndarray) -> np.ndarray:
    """Body-to-world rotation of a scalar-last unit quaternion."""
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _body(theta: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """``(m, c, I_C, I_O)`` with I_O = I_C − m[c]×² (parallel axis)."""
    m, c = float(theta[0]), np.asarray(theta[1:4], dtype=float)
    xx, yy, zz, xy, xz, yz = theta[4:]
    I_C = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=float)
    cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    return m, c, I_C, I_C - m * cx @ cx


def newton_euler(x: np.ndarray, u: np.ndarray, body: tuple, frame: str) -> np.ndarray:
    """ẋ of a rigid body about its origin O (``body = _body(θ)``), derived independently:

    CoM acceleration a_C = a_O + ω̇×c + ω×(ω×c) (body components), m a_C = F_b, and Euler
    about the CoM, I_C ω̇ + ω×I_C ω = τ − c×F_b, rewritten with I_O = I_C − m[c]×²:
    I_C ω̇ = τ − c×F_b − ω×(I_O ω) + m c×(ω×(ω×c)), a_O = F_b/m − ω×(ω×c) + c×ω̇, v̇ = R a_O.
    """
    m, c, I_C, I_O = body
    q, v, w = x[3:7], x[7:10], x[10:13]
    R = _rot(q)
    F_b = R.T @ u[:3] if frame == "inertial" else u[:3]
    wwc = _x(w, _x(w, c))
    rhs = u[3:] - _x(c, F_b) - _x(w, I_O @ w) + m * _x(c, wwc)
    wd = np.linalg.solve(I_C, rhs)
    a_O = F_b / m - wwc + _x(c, wd)
    return np.concatenate([v, 0.5 * _qmul(q, np.r_[w, 0.0]), R @ a_O, wd])


def rk4(x, u, theta, dt, n, frame):
    """``n`` RK4 steps of :func:`newton_euler` over ``dt`` (quaternion normalized each)."""
    h, body = dt / n, _body(theta)
    for _ in range(n):
        k1 = newton_euler(x, u, body, frame)
        k2 = newton_euler(x + h / 2 * k1, u, body, frame)
        k3 = newton_euler(x + h / 2 * k2, u, body, frame)
        k4 = newton_euler(x + h * k3, u, body, frame)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[3:7] /= np.linalg.norm(x[3:7])
    return x


def test_newton_euler_equals_the_direct_euler_equation() -> None:
    """The O-form of Euler's equation equals I_C ω̇ + ω×I_C ω = τ − c×F_b."""
    rng = np.random.default_rng(3)
    x, u = x_start(), rng.normal(size=6)
    xd = newton_euler(x, u, _body(THETA10), "body")
    c, wd, w = THETA10[1:4], xd[10:13], x[10:13]
    I_C = inertia.inertia_tensor(THETA10)
    np.testing.assert_allclose(
        I_C @ wd + np.cross(w, I_C @ w), u[3:] - np.cross(c, u[:3]), atol=1e-13
    )
    # Newton for the CoM: m (a_O + ω̇×c + ω×(ω×c)) = F_b
    a_O = _rot(x[3:7]).T @ xd[7:10]
    np.testing.assert_allclose(
        THETA10[0] * (a_O + np.cross(wd, c) + np.cross(w, np.cross(w, c))), u[:3], atol=1e-13
    )


@pytest.mark.parametrize("frame", ["inertial", "body"])
def test_reference_matches_fimrs_principal(frame: str) -> None:
    """The numpy reference and fimrs's RK4 agree for a principal body (checks the reference)."""
    model = fimrs.RigidBody6(force_frame=frame)
    x, rng = x_start(), np.random.default_rng(1)
    ref = x.copy()
    for _ in range(50):
        u = rng.normal(size=6)
        x = np.asarray(model.step(x, u, THETA4, 0.1, substeps=10))
        ref = rk4(ref, u, inertia.full_from_principal(THETA4), 0.1, 10, frame)
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-10)


def test_reference_matches_fimrs_full_when_available() -> None:
    try:
        model = fimrs.RigidBody6(inertia="full")
    except TypeError:
        pytest.skip("this build's RigidBody6 has the principal layout only")
    x, rng = x_start(), np.random.default_rng(1)
    ref = x.copy()
    for _ in range(50):
        u = rng.normal(size=6)
        x = np.asarray(model.step(x, u, THETA10, 0.1, substeps=10))
        ref = rk4(ref, u, THETA10, 0.1, 10, model.force_frame)
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-10)


# --------------------------------------------------------------------------- ModelPlant


def test_model_plant_is_the_model_step() -> None:
    model = fimrs.RigidBody6()
    plant = ModelPlant(model, THETA4, DT)
    x = plant.reset(x_start())
    assert isinstance(plant, Plant)
    u = np.full(6, 0.3)
    np.testing.assert_array_equal(
        plant.step(u, 0.1), np.asarray(model.step(x, u, THETA4, 0.1, substeps=10))
    )
    np.testing.assert_array_equal(plant.theta, THETA4)
    with pytest.raises(
        fimrs.FimrsError, match=r"dt: expected a whole multiple of the plant's step 0.01 s"
    ):
        plant.step(u, 0.015)
    with pytest.raises(fimrs.FimrsError, match=r"reset\(x0\)"):
        _ = ModelPlant(model, THETA4, DT).x


def test_model_plant_grasp_principal_and_reset() -> None:
    plant = ModelPlant(fimrs.RigidBody6(), THETA4, DT)
    plant.reset(x_start())
    plant.grasp(Payload(0.3, (0.0, 0.0, 0.0), np.diag([0.01, 0.02, 0.025])))
    np.testing.assert_allclose(plant.theta, [10.0, 7.01, 7.02, 10.025], atol=1e-14)
    plant.reset(x_start())
    np.testing.assert_array_equal(plant.theta, THETA4)


def test_grasp_off_axis_needs_the_full_layout() -> None:
    plant = ModelPlant(fimrs.RigidBody6(), THETA4, DT)
    plant.reset(x_start())
    with pytest.raises(
        fimrs.FimrsError,
        match=r"grasp: expected a model with the full inertial layout .* principal \[m, Ixx, Iyy, Izz\].*got com=\[0.4",
    ):
        plant.grasp(PAYLOAD)
    np.testing.assert_array_equal(plant.theta, THETA4)  # unchanged
    full = grasped_theta(THETA10, PAYLOAD)
    np.testing.assert_array_equal(full, inertia.combine(THETA10, 2.0, PAYLOAD.com, PAYLOAD.tensor))
    # planar: [m, Izz]
    np.testing.assert_allclose(
        grasped_theta([9.7, 10.0], Payload(0.3, (0, 0, 0), (1, 1, 0.5, 0, 0, 0))), [10.0, 10.5]
    )
    with pytest.raises(
        fimrs.FimrsError, match=r"theta: expected a rigid body's inertial parameters"
    ):
        grasped_theta([1.0, 2.0, 3.0], PAYLOAD)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mass": -1.0}, r"Payload.mass: expected a positive mass"),
        ({"mass": "x"}, r"Payload.mass: expected a positive mass"),
        ({"com": (0.0, 1.0)}, r"Payload.com: expected shape \(3,\)"),
        ({"com": (0.0, np.nan, 0.0)}, r"Payload.com: expected finite values"),
        (
            {"inertia": (1.0, 1.0, 3.0, 0, 0, 0)},
            r"Payload \(mass, inertia\): expected the parameters of a physical",
        ),
        ({"inertia": np.eye(2)}, r"Payload.inertia: expected shape \(3, 3\)"),
    ],
)
def test_payload_validation(kwargs, message) -> None:
    args = {"mass": 1.0, "com": (0.0, 0.0, 0.0), "inertia": np.eye(3), **kwargs}
    with pytest.raises(fimrs.FimrsError, match=message):
        Payload(**args)


def test_payload_normalizes() -> None:
    p = Payload(1, [0, 0, 0.1], np.diag([1.0, 2.0, 2.5]))
    assert p.inertia == (1.0, 2.0, 2.5, 0.0, 0.0, 0.0) and p.com == (0.0, 0.0, 0.1)
    assert not p.on_axis and Payload(1, (0, 0, 0), np.eye(3)).on_axis
    np.testing.assert_array_equal(p.tensor, np.diag([1.0, 2.0, 2.5]))


# --------------------------------------------------------------------------- MujocoPlant


def test_mujoco_plant_without_mujoco(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)
    from fimrs.plant import MujocoPlant

    with pytest.raises(ImportError, match=r'pip install "fimrs\[mujoco\]"'):
        MujocoPlant(fimrs.RigidBody6(), THETA4, DT)


def _mujoco():
    mujoco = pytest.importorskip("mujoco")
    major = int(mujoco.__version__.split(".")[0])
    # MuJoCo 3.x: the free joint's rotation to second order (≈ 1e-6 here); 4.x: RK4 (≈ 1e-11)
    return mujoco, (1e-9 if major >= 4 else 2e-5)


def _weld_tolerance() -> float:
    """The welded pair against one rigid body: ≈ 2e-6 with MuJoCo 4.1, ≈ 2e-5 with 3.x."""
    mujoco, _ = _mujoco()
    return 5e-6 if int(mujoco.__version__.split(".")[0]) >= 4 else 1e-4


def _run(plant, x0, seconds=20.0, seed=1, dt=0.1):
    rng = np.random.default_rng(seed)
    plant.reset(x0)
    xs, us = [plant.x], rng.normal(size=(int(round(seconds / dt)), 6))
    for u in us:
        xs.append(plant.step(u, dt))
    return np.array(xs), us


def test_quaternion_convention_round_trips() -> None:
    pytest.importorskip("mujoco")
    from fimrs.mujoco_plant import from_mujoco, to_mujoco

    x = x_start()
    qpos, qvel = to_mujoco(x)
    np.testing.assert_array_equal(qpos[3:7], [x[6], *x[3:6]])  # scalar first
    np.testing.assert_array_equal(from_mujoco(qpos, qvel), x)
    from fimrs.plant import MujocoPlant

    plant = MujocoPlant(fimrs.RigidBody6(), THETA4, DT)
    np.testing.assert_array_equal(plant.reset(x), x)
    # MuJoCo's body orientation is the same rotation (body to world) as fimrs's quaternion
    np.testing.assert_allclose(plant.mjdata.xmat[1].reshape(3, 3), _rot(x[3:7]), atol=1e-15)
    with pytest.raises(fimrs.FimrsError, match=r"x: expected a rigid-body state of shape \(13,\)"):
        to_mujoco(np.zeros(6))


@pytest.mark.parametrize("frame", ["inertial", "body"])
def test_mujoco_matches_model_plant_principal(frame: str) -> None:
    _, tol = _mujoco()
    from fimrs.plant import MujocoPlant

    model = fimrs.RigidBody6(force_frame=frame)
    a, _ = _run(ModelPlant(model, THETA4, DT), x_start())
    b, _ = _run(MujocoPlant(model, THETA4, DT), x_start())
    assert np.abs(b - a).max() < tol, np.abs(b - a).max()
    assert np.abs(a[-1, 7:] - a[0, 7:]).max() > 0.1  # the inputs did move it


@pytest.mark.parametrize("frame", ["inertial", "body"])
def test_mujoco_full_inertia_matches_newton_euler(frame: str) -> None:
    _, tol = _mujoco()
    from fimrs.plant import MujocoPlant

    plant = MujocoPlant(fimrs.RigidBody6(force_frame=frame), THETA10, DT)
    xs, us = _run(plant, x_start())
    ref = [x_start()]
    for u in us:
        ref.append(rk4(ref[-1], u, THETA10, 0.1, 10, frame))
    err = np.abs(xs - np.array(ref)).max()
    assert err < tol, err
    np.testing.assert_array_equal(plant.theta, THETA10)


@pytest.mark.parametrize("declared", [True, False])
def test_grasp_welds_one_rigid_body(declared: bool) -> None:
    """After the grasp the robot moves like one rigid body with the combined θ, to the
    weld's softness (max state error ≈ 2e-6 over 20 s with MuJoCo 4.1)."""
    tol = _weld_tolerance()
    from fimrs.plant import MujocoPlant

    plant = MujocoPlant(fimrs.RigidBody6(), THETA10, DT, payloads=[PAYLOAD] if declared else [])
    _run(plant, x_start(), seconds=2.0)
    x_before, v_payload_parked = plant.x, plant.mjdata.qvel[6:12].copy() if declared else None
    plant.grasp(PAYLOAD)
    if declared:
        np.testing.assert_array_equal(v_payload_parked, 0.0)
    np.testing.assert_array_equal(plant.x, x_before)  # no impulse, no jump
    combined = inertia.combine(THETA10, PAYLOAD.mass, PAYLOAD.com, PAYLOAD.tensor)
    np.testing.assert_allclose(plant.theta, combined, rtol=0, atol=0)
    rng = np.random.default_rng(5)
    x, ref, worst, weld = x_before, x_before.copy(), 0.0, 0.0
    for _ in range(200):
        u = rng.normal(size=6)
        x = plant.step(u, 0.1)
        ref = rk4(ref, u, combined, 0.1, 10, "inertial")
        worst = max(worst, np.abs(x - ref).max())
        d = plant.mjdata
        weld = max(weld, np.abs(d.xpos[2] - (x[:3] + _rot(x[3:7]) @ PAYLOAD.com)).max())
    assert worst < tol, worst
    assert weld < tol, weld  # the payload stays at its attachment point


def test_grasp_principal_mujoco_and_layout_rule() -> None:
    _mujoco()
    from fimrs.plant import MujocoPlant

    plant = MujocoPlant(fimrs.RigidBody6(), THETA4, DT)
    plant.reset(x_start())
    with pytest.raises(fimrs.FimrsError, match=r"grasp: expected a model with the full inertial"):
        plant.grasp(PAYLOAD)
    on_axis = Payload(0.3, (0.0, 0.0, 0.0), np.diag([0.01, 0.02, 0.025]))
    plant.grasp(on_axis)
    np.testing.assert_allclose(plant.theta, [10.0, 7.01, 7.02, 10.025], atol=1e-14)
    plant.reset(x_start())
    np.testing.assert_array_equal(plant.theta, THETA4)
    assert not plant.mjdata.eq_active.any()


def test_mujoco_plant_rejects_other_models() -> None:
    _mujoco()
    from fimrs.plant import MujocoPlant

    with pytest.raises(fimrs.FimrsError, match=r"MujocoPlant model: expected a rigid body"):
        MujocoPlant(fimrs.Planar3(), [9.7, 10.0], DT)
    with pytest.raises(
        fimrs.FimrsError, match=r"MujocoPlant theta: expected the parameters of a physical"
    ):
        MujocoPlant(fimrs.RigidBody6(), [1.0, 1.0, 1.0, 3.0], DT)


# --------------------------------------------------------------------------- closed loop

REFERENCE = Path(__file__).parent / "data" / "loop_reference.npz"
#: Short runs of the shipped scenarios (the same as data/capture_loop_reference.py).
SHORT = {"t_final": 6.0, "planner": {"horizon": 8}}


@pytest.mark.parametrize("name", ["paper-3dof", "paper-6dof"])
def test_loop_with_model_plant_integrates_the_truth_as_the_loop_before_plants(name: str) -> None:
    """The loop before plants integrated the truth itself, ``x_{j+1} = model.step(x_j,
    u_applied_j, θ, dt_meas, substeps=dt_meas / truth.dt)``; the loop stepping a ModelPlant
    does exactly that (bit for bit), with or without an explicit plant, and it poses the
    same first planning problem (the first plan's cost of ``data/loop_reference.npz``,
    recorded by the loop before plants, to the planner's tolerance)."""
    from fimrs.faults import StuckThruster
    from fimrs.sim import build_estimator, build_planner, run_loop

    ref = np.load(REFERENCE)
    sc = fimrs.load_scenario(name).updated(SHORT)
    faults = [StuckThruster(input=1, value=0.2, t=2.0)] if name == "paper-6dof" else []
    key = name.replace("-", "_")
    model = sc.build_model()
    plant = ModelPlant(model, sc.truth.theta, sc.truth.dt)
    runs = (
        fimrs.simulate(sc, seed=3, faults=faults),
        run_loop(sc, build_planner(sc), build_estimator(sc), seed=3, faults=faults, plant=plant),
    )
    arrays = ("x", "u", "u_applied", "y", "theta_hat", "theta_std", "nis", "u_plan", "cost")
    n = round(sc.dt_meas / sc.truth.dt)
    for r in runs:
        for a in arrays:
            np.testing.assert_array_equal(getattr(r, a), getattr(runs[0], a), err_msg=a)
        x = r.x[0]
        for j, u in enumerate(r.u_applied):
            x = model.step(x, u, np.asarray(sc.truth.theta), sc.dt_meas, substeps=n)
            np.testing.assert_array_equal(x, r.x[j + 1], err_msg=f"truth step {j}")
        assert r.cost[0] == pytest.approx(ref[f"{key}_cost"][0], rel=1e-5)
        np.testing.assert_array_equal(r.theta_truth, np.tile(sc.truth.theta, (len(r.t), 1)))
        assert r.options["plant"] == "ModelPlant" and r.events == []
