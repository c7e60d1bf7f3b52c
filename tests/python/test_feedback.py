"""The feedback guess of the planner's globalization (:mod:`fimrs.feedback`).

From a tumbling start the zero-input rollout keeps turning for the whole horizon and the
tracking solve from it settles in plans that turn the body through full revolutions; the
goal's LQR flown closed loop brakes first. Oracles: scipy's discrete algebraic Riccati
equation for the gains, the model's own rollout for the guess, IPOPT for the optimum.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

import fimrs
from fimrs.feedback import (
    StateDifference,
    feedback_guess,
    fly_closed_loop,
    goal_feedback_inputs,
    lqr_gains,
)

THETA0_6 = np.array([12.0, 5.0, 5.0, 13.0])
P0_6 = 9.0 * np.eye(4)


def rb6_kwargs(horizon: int = 40, **extra) -> dict:
    return dict(
        horizon=horizon, dt=1.0, Q=np.ones(12), R=np.full(6, 0.01), u_min=-1.0, u_max=1.0,
        Sigma=np.diag(np.full(6, 0.005**2)), gamma=fimrs.gamma.paper(20.0),
        measurements_per_step=10.0, info_scale="nominal", **extra,
    )  # fmt: skip


def tumbling_start() -> np.ndarray:
    """Drifting at ~0.2 m/s and turning at ~0.4 rad/s, 37° from the goal attitude."""
    x = np.zeros(13)
    x[:3] = [0.79, -0.30, 0.30]
    x[3:7] = [0.231, 0.218, 0.011, 0.948]
    x[3:7] /= np.linalg.norm(x[3:7])
    x[7:10] = [-0.206, 0.19, -0.19]
    x[10:13] = [-0.285, -0.277, -0.047]
    return x


def attitude_error_deg(X: np.ndarray) -> np.ndarray:
    return np.degrees(Rotation.from_quat(X[:, 3:7]).magnitude())


def test_lqr_gains_reach_the_infinite_horizon_gain():
    rng = np.random.default_rng(3)
    n, m, N = 4, 2, 200
    A = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    H, Hu = np.diag([1.0, 2.0, 0.5, 1.0]), np.diag([0.3, 0.7])
    K = lqr_gains(np.repeat(H[None], N, 0), Hu, np.repeat(A[None], N, 0), np.repeat(B[None], N, 0))
    S = scipy.linalg.solve_discrete_are(A, B, H, Hu)
    K_inf = -np.linalg.solve(Hu + B.T @ S @ B, B.T @ S @ A)
    np.testing.assert_allclose(K[0], K_inf, rtol=1e-7)  # scipy's DARE to ~1e-9


def riccati_reference(H, Hu, A, B):
    """The finite-horizon Riccati recursion written out in numpy (the oracle)."""
    N = len(A)
    S, K = H[-1], np.empty((N, B.shape[2], A.shape[1]))
    for k in range(N - 1, -1, -1):
        K[k] = -np.linalg.solve(Hu + B[k].T @ S @ B[k], B[k].T @ S @ A[k])
        if k:
            S = H[k - 1] + A[k].T @ S @ A[k] + (B[k].T @ S @ A[k]).T @ K[k]
    return K


def test_lqr_gains_of_a_time_varying_problem_match_the_recursion():
    rng = np.random.default_rng(8)
    N, n, m = 7, 5, 3
    A = np.eye(n) + 0.3 * rng.normal(size=(N, n, n))
    B = rng.normal(size=(N, n, m))
    L = rng.normal(size=(N, n, n))
    H = L @ np.swapaxes(L, 1, 2)
    Hu = np.diag([0.2, 1.0, 3.0])
    np.testing.assert_allclose(lqr_gains(H, Hu, A, B), riccati_reference(H, Hu, A, B),
                               rtol=1e-10, atol=1e-12)  # fmt: skip


def test_lqr_gains_errors():
    A, B = np.ones((2, 1, 1)), np.ones((2, 1, 1))
    with pytest.raises(fimrs.NumericalError, match="singular at interval 1"):
        lqr_gains(np.zeros((2, 1, 1)), np.zeros((1, 1)), A, B)
    with pytest.raises(fimrs.FimrsError, match=r"H: expected shape \(2, 1, 1\)"):
        lqr_gains(np.zeros((3, 1, 1)), np.ones((1, 1)), A, B)
    with pytest.raises(fimrs.FimrsError, match="Hu must be finite"):
        lqr_gains(np.zeros((2, 1, 1)), np.full((1, 1), np.nan), A, B)


def closed_loop_reference(problem, x, theta, U, K, Xref):
    """The closed loop written out in Python with :class:`StateDifference` (the oracle)."""
    m, diff = problem.model, StateDifference(problem.model)
    out, xj = np.array(U, dtype=float), np.asarray(x, dtype=float)
    for j in range(len(out)):
        out[j] = np.clip(out[j] + K[j] @ diff(xj, Xref[j]), problem.u_min, problem.u_max)
        xj = np.asarray(m.step(xj, out[j], theta, problem.dt, problem.substeps))
    return out


@pytest.mark.parametrize("kind", ["rigid", "planar"])
def test_fly_closed_loop_matches_the_python_loop(kind):
    rng = np.random.default_rng(5)
    if kind == "rigid":
        model, theta, x = fimrs.RigidBody6("body"), THETA0_6, tumbling_start()
        planner = fimrs.NMPC(model, **rb6_kwargs(horizon=12))
    else:
        model, theta = fimrs.Planar3(), np.array([2.0, 0.5])
        x = np.array([0.5, -0.2, 3.0, 0.1, 0.0, 0.3])  # heading near π: the error wraps
        planner = fimrs.NMPC(
            model, horizon=12, dt=0.5, Q=np.ones(6), R=np.full(3, 0.1), u_min=-0.5,
            u_max=0.5, Sigma=np.eye(3) * 1e-4, gamma=0.0, substeps=2,
        )  # fmt: skip
    p = planner.problem
    N, nu, ne = p.N, model.nu, p.ne
    U = 0.3 * rng.normal(size=(N, nu))
    K = 0.5 * rng.normal(size=(N, nu, ne))
    Xref = model.propagate(x, 0.5 * U, theta, p.dt, p.substeps)[1:]
    if kind == "planar":
        Xref[:, 2] = -3.0  # 0.28 rad from the state's heading the short way
    got = fly_closed_loop(p, x, theta, U, K, Xref)
    np.testing.assert_allclose(got, closed_loop_reference(p, x, theta, U, K, Xref),
                               rtol=1e-12, atol=1e-13)  # fmt: skip
    assert np.any(np.abs(got) == p.u_max) and np.all(np.abs(got) <= p.u_max)


def test_fly_closed_loop_errors():
    model = fimrs.RigidBody6()
    x, U = tumbling_start(), np.zeros((3, 6))
    K, Xref = np.zeros((3, 6, 12)), np.tile(x, (3, 1))
    lo, hi = -np.ones(6), np.ones(6)
    with pytest.raises(fimrs.FimrsError, match=r"K: expected shape \(3, 6, 12\)"):
        fimrs._core.fly_closed_loop(model, x, U, K[:, :, :11], Xref, THETA0_6, 1.0, lo, hi)
    with pytest.raises(fimrs.FimrsError, match="u_min <= u_max"):
        fimrs._core.fly_closed_loop(model, x, U, K, Xref, THETA0_6, 1.0, hi, lo)
    with pytest.raises(fimrs.NumericalError, match="feedback input"):
        fimrs._core.fly_closed_loop(model, x, U, K + 1.0, 0 * Xref, THETA0_6, 1.0, lo, hi)


def test_feedback_guess_brakes_a_tumbling_body():
    model = fimrs.RigidBody6("inertial")
    planner = fimrs.NMPC(model, **rb6_kwargs())
    x = tumbling_start()
    U = goal_feedback_inputs(planner.problem, x, THETA0_6)
    assert U.shape == (40, 6) and np.all(np.abs(U) <= 1.0)
    X = model.propagate(x, U, THETA0_6, 1.0)
    assert np.linalg.norm(X[-1, 10:13]) < 1e-2 and np.linalg.norm(X[-1, 7:10]) < 1e-2
    assert np.linalg.norm(X[-1, :3]) < 0.05 and attitude_error_deg(X[-1:])[0] < 2.0
    # without input the body turns through more than a revolution over the horizon
    X0 = model.propagate(x, np.zeros_like(U), THETA0_6, 1.0)
    R = Rotation.from_quat(X0[:, 3:7])
    turned = np.degrees(np.linalg.norm((R[1:] * R[:-1].inv()).as_rotvec(), axis=1)).sum()
    assert turned > 360.0


def test_feedback_guess_respects_rate_limits():
    model = fimrs.RigidBody6("inertial")
    planner = fimrs.NMPC(model, **rb6_kwargs(du_max=0.2))
    u_prev = np.full(6, 0.5)
    U = feedback_guess(planner.problem, tumbling_start(), THETA0_6, u_prev)
    d = np.diff(np.vstack([u_prev, U]), axis=0)
    assert np.all(np.abs(d) <= 0.2 + 1e-12)


def test_feedback_guess_of_a_planar_model_with_wrapped_heading():
    model = fimrs.Planar3()
    kw = dict(
        horizon=30, dt=1.0, Q=np.ones(6), R=np.full(3, 0.01), u_min=-1.0, u_max=1.0,
        Sigma=np.diag(np.full(3, 0.005**2)), gamma=0.0,
    )  # fmt: skip
    planner = fimrs.NMPC(model, **kw)
    x = np.array([0.5, -0.4, 3.0, 0.1, 0.0, 0.6])  # heading near π, spinning
    theta = np.array([12.0, 13.0])
    U = goal_feedback_inputs(planner.problem, x, theta)
    X = model.propagate(x, U, theta, 1.0)
    assert np.all(np.abs(X[-1, 3:]) < 1e-2)
    heading = np.angle(np.exp(1j * X[-1, 2]))
    assert abs(heading) < 1e-2 and np.linalg.norm(X[-1, :2]) < 0.02


def test_cold_solve_from_a_tumbling_start_brakes_instead_of_turning_round():
    model = fimrs.RigidBody6("inertial")
    x = tumbling_start()
    plan = fimrs.NMPC(model, **rb6_kwargs()).solve(x, THETA0_6, P0_6, t=2.0)
    # the homotopy from zero input alone: the plan turns through two revolutions
    zero = fimrs.NMPC(model, **rb6_kwargs())
    zero_only = zero._continuation(
        x, THETA0_6, np.linalg.inv(P0_6), plan.gamma, np.zeros((40, 6)), None
    )
    assert zero_only.it.J > 20.0 * plan.cost
    assert attitude_error_deg(plan.x).max() <= attitude_error_deg(x[None])[0] + 1.0
    assert np.all(plan.x[:, 6] > 0.0)  # never through the quaternion's sign


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_cold_solve_from_a_tumbling_start_matches_ipopt():
    """IPOPT with the same initialization strategy reaches the same plan."""
    model = fimrs.RigidBody6("inertial")
    x = tumbling_start()
    kw = rb6_kwargs(horizon=30)
    a = fimrs.NMPC(model, **kw).solve(x, THETA0_6, P0_6, t=2.0)
    b = fimrs.reference.CasadiNMPC(model, **kw).solve(x, THETA0_6, P0_6, t=2.0)
    assert a.cost <= 1.01 * b.cost
    assert b.cost <= 1.01 * a.cost  # IPOPT finds the same basin, not a lower one


def test_a_time_limited_solve_starts_from_the_feedback_guess_when_it_is_better():
    """A budget too short for the globalization's candidates still avoids the far basin."""
    model = fimrs.RigidBody6("inertial")
    x = tumbling_start()
    planner = fimrs.NMPC(model, time_limit=0.05, **rb6_kwargs())
    zero = planner.evaluate(x, THETA0_6, P0_6, np.zeros((40, 6)), 2.0)[0]
    guess = feedback_guess(planner.problem, x, THETA0_6)
    fb = planner.evaluate(x, THETA0_6, P0_6, guess, 2.0)[0]
    assert fb < 0.5 * zero
    plan = planner.solve(x, THETA0_6, P0_6, t=2.0)
    assert plan.cost <= fb + 1e-12  # the SQP descends from the better start
    assert np.all(plan.x[:, 6] > 0.0)  # no turn through the quaternion's sign


def test_a_time_limited_planner_in_a_loop_is_not_left_in_a_far_basin():
    """Driven by an unlimited planner's inputs, a 20 ms planner used to keep a plan with a
    full turn (J about 50 where the unlimited planner's plans cost 0.01-2.5)."""
    model = fimrs.RigidBody6("inertial")
    truth = np.array([9.7, 7.0, 7.0, 10.0])
    x = np.zeros(13)
    x[:3] = [1.0, -0.5, 0.5]
    x[3:7] = Rotation.from_rotvec(np.array([1.0, 1.0, 0.0]) / np.sqrt(2) * np.pi / 3).as_quat()
    free = fimrs.NMPC(model, **rb6_kwargs())
    timed = fimrs.NMPC(model, time_limit=0.2, **rb6_kwargs())
    for k in range(5):
        a = free.solve(x, THETA0_6, P0_6, t=float(k))
        b = timed.solve(x, THETA0_6, P0_6, t=float(k))
        x = model.step(x, a.u0, truth, 1.0, substeps=10)
    assert b.cost <= 1.5 * a.cost
    assert np.all(b.x[:, 6] > 0.0)
