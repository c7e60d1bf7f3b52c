"""NMPC: the SQP against IPOPT on the same NLP, the paper's 3DoF excitation
figure, input bounds, keep-out spheres, failure statuses and bad-input errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import fimrs
from fimrs.nmpc import Status
from fimrs.reference import CasadiNMPC

THETA0_6 = np.array([12.0, 5.0, 5.0, 13.0])  # the paper-6dof scenario's poor initial guess
THETA0_3 = np.array([12.0, 13.0])
SIGMA6 = np.diag(np.full(6, 0.005**2))
SIGMA3 = np.diag(np.full(3, 0.005**2))


def rb6_setup(gamma, horizon: int = 40, **extra) -> dict:
    """The paper's 6DoF planner settings (``scenarios/paper-6dof.toml``)."""
    return dict(
        horizon=horizon,
        dt=1.0,
        Q=np.ones(12),
        R=np.full(6, 0.01),
        u_min=-1.0,
        u_max=1.0,
        Sigma=SIGMA6,
        gamma=gamma,
        measurements_per_step=10.0,
        info_scale="nominal",
        **extra,
    )


def planar_setup(gamma, horizon: int = 40, **extra) -> dict:
    return dict(
        horizon=horizon,
        dt=1.0,
        Q=np.ones(6),
        R=np.full(3, 0.01),
        u_min=-1.0,
        u_max=1.0,
        Sigma=SIGMA3,
        gamma=gamma,
        measurements_per_step=10.0,
        info_scale="nominal",
        **extra,
    )


def rb6_start() -> np.ndarray:
    """The paper-6dof start: r = (1, -0.5, 0.5) m, 60 deg about (1, 1, 0), at rest."""
    x = np.zeros(13)
    x[:3] = [1.0, -0.5, 0.5]
    x[3:7] = Rotation.from_rotvec(np.array([1.0, 1.0, 0.0]) / np.sqrt(2) * np.pi / 3).as_quat()
    return x


PLANAR_START = np.array([1.0, -0.5, 0.0, 0.0, 0.0, 0.0])  # translation only, no heading error


def excitation_guess(n: int, nu: int, channel: int, amplitude: float) -> np.ndarray:
    k = np.arange(n)
    U = np.zeros((n, nu))
    U[:, channel] = amplitude * np.sin(4 * np.pi * (k + 0.5) / n)
    return U


def final_trace(model, x, U, theta, P, w: float = 10.0, sigma=SIGMA3) -> float:
    r = model.rollout(x, U, theta, 1.0)
    F = fimrs.fisher_information(r, sigma, np.linalg.inv(P), weights=w)
    return float(np.trace(np.linalg.inv(F[-1])))


def assert_bounds(plan, nmpc) -> None:
    p = nmpc.problem
    assert np.all(plan.u >= p.u_min) and np.all(plan.u <= p.u_max)


# ---------------------------------------------------------------------------- vs IPOPT
SHARED = {
    # name: (model, settings, x0, theta, P_theta, initial guess)
    "rb6-gamma0": (
        fimrs.RigidBody6(),
        rb6_setup(0.0),
        rb6_start(),
        THETA0_6,
        9.0 * np.eye(4),
        None,
    ),
    "rb6-paper-gamma": (
        fimrs.RigidBody6(),
        rb6_setup(fimrs.gamma.paper(20.0)),
        rb6_start(),
        THETA0_6,
        9.0 * np.eye(4),
        None,
    ),
    "planar-paper-gamma": (
        fimrs.Planar3(),
        planar_setup(fimrs.gamma.paper(20.0)),
        PLANAR_START,
        THETA0_3,
        9.0 * np.eye(2),
        excitation_guess(40, 3, 2, 0.1),
    ),
}


@pytest.fixture(scope="module", params=sorted(SHARED))
def shared(request):
    model, kw, x0, theta, P, guess = SHARED[request.param]
    sqp = fimrs.NMPC(model, mode="sqp", max_iter=100, tol=1e-7, **kw)
    ref = CasadiNMPC(model, **kw)
    plan = sqp.solve(x0, theta, P, u_guess=guess, t=0.0)
    ref_plan = ref.solve(x0, theta, P, u_guess=guess, t=0.0)
    return request.param, sqp, ref, plan, ref_plan, (x0, theta, P)


def test_sqp_reaches_ipopt_cost(shared):
    name, sqp, ref, plan, ref_plan, _ = shared
    assert ref_plan.status == Status.CONVERGED, name
    assert plan.status == Status.CONVERGED, (name, plan.status)
    assert plan.cost <= ref_plan.cost * 1.01, (name, plan.cost, ref_plan.cost)
    assert_bounds(plan, sqp)


def test_plan_cost_is_the_reference_cost(shared):
    name, sqp, ref, plan, _, (x0, theta, P) = shared
    J, track, info = ref.evaluate(x0, theta, P, plan.u, t=0.0)
    assert plan.cost == pytest.approx(J, rel=1e-8, abs=0)
    assert plan.tracking_cost == pytest.approx(track, rel=1e-8, abs=0)
    assert plan.info_cost == pytest.approx(plan.gamma * info, rel=1e-8, abs=1e-300)
    assert plan.cost == pytest.approx(plan.tracking_cost + plan.info_cost, rel=1e-12)


def test_plan_states_are_the_rollout(shared):
    _, sqp, _, plan, _, (x0, theta, _) = shared
    X = sqp.problem.model.propagate(x0, plan.u, theta, 1.0)
    np.testing.assert_allclose(plan.x, X, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(plan.u0, plan.u[0])


# ---------------------------------------------------------------------------- 3DoF figure
@pytest.fixture(scope="module")
def planar_pair():
    model = fimrs.Planar3()
    P = 9.0 * np.eye(2)
    plans = {}
    for name, g in (("zero", fimrs.gamma.zero()), ("paper", fimrs.gamma.paper(20.0))):
        nmpc = fimrs.NMPC(model, **planar_setup(g))
        plans[name] = (nmpc, nmpc.solve(PLANAR_START, THETA0_3, P, t=0.0))
    return model, P, plans


def test_no_information_weight_means_no_torque(planar_pair):
    model, P, plans = planar_pair
    nmpc, plan = plans["zero"]
    assert plan.gamma == 0.0
    assert np.max(np.abs(plan.u[:, 2])) < 1e-8
    assert np.max(np.abs(plan.u[:, :2])) > 0.05  # it does translate
    assert_bounds(plan, nmpc)


def test_information_weight_excites_yaw_and_lowers_the_bound(planar_pair):
    model, P, plans = planar_pair
    nmpc, plan = plans["paper"]
    assert plan.gamma > 0
    assert np.max(np.abs(plan.u[:, 2])) >= 0.1 * nmpc.problem.u_max[2]
    tr_info = final_trace(model, PLANAR_START, plan.u, THETA0_3, P)
    tr_zero = final_trace(model, PLANAR_START, plans["zero"][1].u, THETA0_3, P)
    assert tr_info < tr_zero
    assert_bounds(plan, nmpc)


def test_probe_is_needed_for_the_excitation():
    """Without the excitation probe, the zero-input stationary point is kept (the pitfall)."""
    nmpc = fimrs.NMPC(fimrs.Planar3(), excitation=0.0, **planar_setup(1.0, horizon=20))
    plan = nmpc.solve(PLANAR_START, THETA0_3, 9.0 * np.eye(2), t=0.0)
    assert np.max(np.abs(plan.u[:, 2])) == 0.0


# ---------------------------------------------------------------------------- bounds
@pytest.mark.parametrize("mode", ["sqp", "rti"])
def test_bounds_hold_on_every_plan_of_a_closed_loop(mode):
    model = fimrs.RigidBody6("body")
    kw = rb6_setup(fimrs.gamma.paper(20.0), horizon=15)
    kw.update(u_min=[-0.3, -0.2, -0.1, -0.05, -0.1, -0.02], u_max=[0.1, 0.2, 0.3, 0.05, 0.02, 0.1])
    nmpc = fimrs.NMPC(model, mode=mode, max_iter=15, **kw)
    x = rb6_start()
    truth = np.array([9.7, 7.0, 7.0, 10.0])
    for k in range(6):
        plan = nmpc.solve(x, THETA0_6, 9.0 * np.eye(4), t=float(k))
        assert_bounds(plan, nmpc)
        assert plan.status in (Status.CONVERGED, Status.MAX_ITER, Status.RTI)
        x = model.step(x, plan.u0, truth, 1.0)


def test_decoupled_and_coupled_qps_give_the_same_step():
    model = fimrs.RigidBody6("inertial")
    kw = rb6_setup(0.5, horizon=15)
    dec = fimrs.NMPC(model, mode="rti", **kw)
    cpl = fimrs.NMPC(model, mode="rti", decouple=False, **kw)
    assert len(dec.groups) == 4 and len(cpl.groups) == 1  # x, y, z translation; rotation
    a = dec.solve(rb6_start(), THETA0_6, 9.0 * np.eye(4), t=0.0)
    b = cpl.solve(rb6_start(), THETA0_6, 9.0 * np.eye(4), t=0.0)
    # the same QPs solved as four groups or one, to the SQP's tolerance: the same cost to
    # 1e-6, the inputs to 1e-4 (their flat directions are set only to about √tol)
    assert b.cost == pytest.approx(a.cost, rel=1e-6)
    np.testing.assert_allclose(a.u, b.u, atol=1e-4)


def test_warm_start_is_the_shifted_plan():
    model = fimrs.Planar3()
    nmpc = fimrs.NMPC(model, mode="rti", **planar_setup(0.0, horizon=10))
    plan = nmpc.solve(PLANAR_START, THETA0_3, np.eye(2), t=0.0)
    guess = nmpc.initial_guess(1.0)
    np.testing.assert_array_equal(guess[:-1], plan.u[1:])
    np.testing.assert_array_equal(guess[-1], 0.0)
    # from the predicted next state, the shifted plan's cost can only improve
    shifted_cost = nmpc.evaluate(plan.x[1], THETA0_3, np.eye(2), guess, t=1.0)[0]
    nxt = nmpc.solve(plan.x[1], THETA0_3, np.eye(2), t=1.0)
    assert nxt.cost <= shifted_cost
    nmpc.reset()
    np.testing.assert_array_equal(nmpc.initial_guess(2.0), 0.0)


# ---------------------------------------------------------------------------- keep-out
def test_keep_out_sphere_on_the_straight_path_is_avoided():
    model = fimrs.RigidBody6()
    x0 = np.zeros(13)
    x0[0], x0[6] = 2.0, 1.0  # at (2, 0, 0), identity attitude, at rest; goal: the origin
    center, radius = np.array([1.0, 0.05, 0.0]), 0.3
    kw = rb6_setup(0.0, horizon=30)
    free = fimrs.NMPC(model, **kw).solve(x0, THETA0_6, np.eye(4), t=0.0)
    d_free = np.linalg.norm(free.x[1:, :3] - center, axis=1)
    assert d_free.min() < radius  # the unconstrained plan goes straight through it
    nmpc = fimrs.NMPC(model, keep_out=[(center, radius)], max_iter=60, **kw)
    plan = nmpc.solve(x0, THETA0_6, np.eye(4), t=0.0)
    d = np.linalg.norm(plan.x[1:, :3] - center, axis=1)
    assert d.min() >= radius
    assert plan.violation == 0.0
    assert np.linalg.norm(plan.x[-1, :3]) < 0.2  # and still gets to the goal
    assert plan.status in (Status.CONVERGED, Status.MAX_ITER)
    # the reference keeps the same constraint and lands on a comparable cost
    ref = CasadiNMPC(model, keep_out=[(center, radius)], **kw)
    ref_plan = ref.solve(x0, THETA0_6, np.eye(4), t=0.0)
    assert ref_plan.violation <= 1e-6
    assert plan.cost <= ref_plan.cost * 1.01


# ---------------------------------------------------------------------------- failures
def test_infeasible_qp_is_a_status_and_returns_the_guess():
    model = fimrs.Planar3()
    x0 = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    kw = planar_setup(0.0, horizon=10)
    kw.update(u_min=-1e-3, u_max=1e-3)
    # the robot starts inside the disc and cannot leave it in one interval
    nmpc = fimrs.NMPC(model, keep_out=[(np.array([1.05, 0.0]), 0.5)], **kw)
    plan = nmpc.solve(x0, THETA0_3, np.eye(2), t=0.0)
    assert plan.status == Status.QP_FAILED
    np.testing.assert_array_equal(plan.u, 0.0)
    assert plan.violation > 0
    assert np.isfinite(plan.cost)


def test_failed_line_search_returns_the_best_plan(monkeypatch):
    model = fimrs.Planar3()
    nmpc = fimrs.NMPC(model, max_iter=4, **planar_setup(0.0, horizon=10))
    guess = np.full((10, 3), 0.01)
    real = nmpc._tracking

    def tracking(X, U):  # any change of the inputs looks worse than the guess
        return real(X, U) + (0.0 if np.array_equal(U, guess) else 1e6)

    monkeypatch.setattr(nmpc, "_tracking", tracking)
    plan = nmpc.solve(PLANAR_START, THETA0_3, np.eye(2), u_guess=guess, t=0.0)
    assert plan.status == Status.LINE_SEARCH_FAILED
    np.testing.assert_array_equal(plan.u, guess)
    assert plan.iterations == 4


def test_budgets_are_statuses():
    model = fimrs.RigidBody6()
    kw = rb6_setup(fimrs.gamma.paper(20.0), horizon=20)
    one = fimrs.NMPC(model, max_iter=1, globalize=False, **kw)
    plan = one.solve(rb6_start(), THETA0_6, 9 * np.eye(4), t=0.0)
    assert plan.status == Status.MAX_ITER and plan.iterations == 1
    # globalized: each candidate run (direct; γ = 0 and its continuation from the guess
    # and from the feedback guess) has the budget
    plan = fimrs.NMPC(model, max_iter=1, **kw).solve(rb6_start(), THETA0_6, 9 * np.eye(4), t=0.0)
    assert plan.status == Status.MAX_ITER and plan.iterations == 5
    plan = fimrs.NMPC(model, time_limit=1e-9, **kw).solve(
        rb6_start(), THETA0_6, 9 * np.eye(4), t=0.0
    )
    assert plan.status == Status.TIME_LIMIT and plan.iterations == 0
    np.testing.assert_array_equal(plan.u, 0.0)
    rti = fimrs.NMPC(model, mode="rti", **kw)
    first = rti.solve(rb6_start(), THETA0_6, 9 * np.eye(4), t=0.0)
    assert first.iterations > 1  # the cold start is a full (globalized) solve
    plan = rti.solve(first.x[1], THETA0_6, 9 * np.eye(4), t=1.0)
    assert plan.status == Status.RTI and plan.iterations == 1
    assert set(plan.timing) == {"rollout", "qp_assembly", "qp_solve", "line_search"}
    assert plan.solve_time >= sum(plan.timing.values())


def test_numerical_failure_of_the_information_is_a_status(monkeypatch):
    nmpc = fimrs.NMPC(fimrs.Planar3(), **planar_setup(1.0, horizon=10))

    def broken(*args, **kwargs):
        raise fimrs.NumericalError("F is not positive definite")

    monkeypatch.setattr(nmpc.problem, "information", broken)
    plan = nmpc.solve(PLANAR_START, THETA0_3, np.eye(2), t=0.0)
    assert plan.status == Status.NUMERICAL_ERROR
    np.testing.assert_array_equal(plan.u, 0.0)


# ---------------------------------------------------------------------------- bad input
def _planar(**over):
    kw = planar_setup(0.0, horizon=5)
    kw.update(over)
    return fimrs.NMPC(fimrs.Planar3(), **kw)


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"Q": np.ones(5)}, "Q"),
        ({"Q": -np.ones(6)}, "Q: expected a positive semi-definite"),
        ({"R": np.array([[1.0, 2.0, 0], [0, 1, 0], [0, 0, 1]])}, "R: expected a symmetric"),
        ({"Sigma": np.diag([1.0, 0.0, 1.0])}, "Sigma: expected a positive definite"),
        ({"u_min": 1.0, "u_max": -1.0}, "u_min"),
        ({"u_max": np.inf}, "u_max: expected finite"),
        ({"horizon": 0}, "horizon"),
        ({"dt": -1.0}, "dt"),
        ({"mode": "fast"}, "mode"),
        ({"criterion": "B"}, "criterion"),
        ({"accumulate": "max"}, "accumulate"),
        ({"keep_out": [(np.zeros(2), 0.5)]}, "does not contain the goal"),
        ({"keep_out": [(np.zeros(3), 0.5)]}, "center"),
        ({"goal": np.zeros(4)}, "goal"),
        ({"measurements_per_step": -1.0}, "measurements_per_step"),
        ({"info_mask": [False, False]}, "info_mask"),
        ({"gamma": "lots"}, "gamma"),
    ],
)
def test_bad_setup_raises_value_error(over, match):
    with pytest.raises(ValueError, match=match):
        _planar(**over)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.full(6, np.nan), THETA0_3, np.eye(2)), "x: expected finite"),
        ((np.zeros(5), THETA0_3, np.eye(2)), "x: expected shape"),
        ((PLANAR_START, np.array([1.0, -1.0]), np.eye(2)), "theta"),
        ((PLANAR_START, THETA0_3, np.diag([1.0, -1.0])), "P_theta: expected a positive definite"),
        ((PLANAR_START, THETA0_3, np.eye(3)), "P_theta"),
    ],
)
def test_bad_solve_input_raises_value_error(args, match):
    with pytest.raises(ValueError, match=match):
        _planar().solve(*args, t=0.0)


def test_bad_guess_and_schedule_raise_value_error():
    with pytest.raises(ValueError, match="u_guess"):
        _planar().solve(PLANAR_START, THETA0_3, np.eye(2), 0.0, u_guess=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="gamma schedule"):
        _planar(gamma=lambda t, e, P: -1.0).solve(PLANAR_START, THETA0_3, np.eye(2), t=0.0)
    x = rb6_start()
    x[3:7] *= 1.1
    with pytest.raises(ValueError, match="quaternion"):
        fimrs.NMPC(fimrs.RigidBody6(), **rb6_setup(0.0, horizon=5)).solve(
            x, THETA0_6, np.eye(4), t=0.0
        )


def test_gamma_comes_from_the_schedule_at_t_and_e():
    seen = []

    def schedule(t, e, P):
        seen.append((t, e.copy(), P.copy()))
        return 0.25

    nmpc = _planar(gamma=schedule)
    plan = nmpc.solve(PLANAR_START, THETA0_3, 2 * np.eye(2), t=3.0)
    assert plan.gamma == 0.25
    t, e, P = seen[0]
    assert t == 3.0
    np.testing.assert_array_equal(e, PLANAR_START)  # the goal is the origin
    np.testing.assert_array_equal(P, 2 * np.eye(2))
    paper = _planar(gamma=fimrs.gamma.paper(20.0)).solve(PLANAR_START, THETA0_3, np.eye(2), t=10.0)
    assert paper.gamma == pytest.approx(np.exp(-0.5) + np.linalg.norm(PLANAR_START))
