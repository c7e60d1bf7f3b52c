"""The planner's error map, globalization and the interface a robot stack drives.

Oracles: finite differences for the attitude-error Jacobian, IPOPT on the same NLP for
the globalized first solves, and the constructor's own validation for every setter.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_nmpc import PLANAR_START as PLANAR
from test_nmpc import (
    SIGMA3,
    SIGMA6,
    THETA0_3,
    THETA0_6,
    planar_setup,
    rb6_setup,
    rb6_start,
)

import fimrs
from fimrs import error_state as es
from fimrs.nmpc import Status
from fimrs.reference import CasadiNMPC


# ---------------------------------------------------------------------------- error map
@pytest.mark.parametrize("angle", [0.0, 1e-7, 0.4, 2.0, 3.0, 3.1])
def test_rotation_vector_error_and_its_jacobian(angle):
    rng = np.random.default_rng(3)
    model = fimrs.RigidBody6()
    goal = np.zeros(13)
    goal[3:7] = Rotation.random(random_state=4).as_quat()
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    x = rng.normal(size=13)
    q = Rotation.from_quat(goal[3:7]) * Rotation.from_rotvec(axis * angle)
    x[3:7] = -1.002 * q.as_quat()  # either sign, and not exactly unit (as inside a horizon)
    e = es.error(model, x[None], goal)[0]
    np.testing.assert_allclose(e[3:6], axis * angle, atol=1e-12)  # geodesic: |e_q| = angle
    E = es.error_jacobian(model, x[None], goal)[0][3:6, 3:6]
    # central differences of a right perturbation q ⊗ exp(δϑ/2)
    h, fd = 1e-6, np.zeros((3, 3))
    for j in range(3):
        xs = []
        for sgn in (1.0, -1.0):
            d = np.zeros(3)
            d[j] = sgn * h
            xp = x.copy()
            rot = Rotation.from_quat(x[3:7]) * Rotation.from_rotvec(d)
            xp[3:7] = rot.as_quat() * np.linalg.norm(x[3:7]) * np.sign(x[6] * rot.as_quat()[3])
            xs.append(es.error(model, xp[None], goal)[0][3:6])
        fd[:, j] = (xs[0] - xs[1]) / (2 * h)
    np.testing.assert_allclose(E, fd, atol=1e-7)


def test_rotation_vector_error_matches_the_casadi_reference():
    model = fimrs.RigidBody6()
    kw = rb6_setup(0.0, horizon=6)
    ref = CasadiNMPC(model, **kw)
    nmpc = fimrs.NMPC(model, **kw)
    x = rb6_start()
    x[3:7] = Rotation.from_rotvec([2.5, -1.0, 0.4]).as_quat()
    U = 0.3 * np.random.default_rng(0).normal(size=(6, 6))
    a = nmpc.evaluate(x, THETA0_6, 9 * np.eye(4), U, t=0.0)
    b = ref.evaluate(x, THETA0_6, 9 * np.eye(4), U, t=0.0)
    np.testing.assert_allclose(a, b, rtol=1e-10)


def test_bad_attitude_error_name():
    with pytest.raises(ValueError, match="attitude_error: expected one of"):
        fimrs.NMPC(fimrs.RigidBody6(), attitude_error="euler", **rb6_setup(0.0, horizon=4))


# ---------------------------------------------------------------------------- globalization
def test_paper_6dof_first_solve_reaches_ipopt():
    """The shipped scenario's first solve (θ̂ = [12, 5, 5, 7], P = 9 I, paper γ at t = 0)."""
    sc = fimrs.load_scenario("paper-6dof")
    from fimrs.sim import build_planner

    sqp, ipopt = build_planner(sc, planner="sqp"), build_planner(sc, planner="ipopt")
    theta = np.asarray(sc.estimator.theta0)
    a = sqp.solve(sc.x0, theta, sc.P_theta0, t=0.0)
    b = ipopt.solve(sc.x0, theta, sc.P_theta0, t=0.0)
    assert a.cost <= 1.01 * b.cost
    # and the plan does not rotate the long way: the attitude error never exceeds the start's
    ang = 2 * np.degrees(
        np.arccos(np.clip(np.abs(a.x[:, 6]) / np.linalg.norm(a.x[:, 3:7], axis=1), 0, 1))
    )
    assert ang.max() <= ang[0] + 1.0


def test_homotopy_candidate_is_kept_when_better():
    """Globalized cold solve is never worse than the plain solve from the same guess."""
    model = fimrs.RigidBody6(force_frame="inertial")
    kw = rb6_setup(fimrs.gamma.paper(20.0))
    x = rb6_start()
    x[3:7] = Rotation.from_rotvec([0.0, 2.6, 0.5]).as_quat()
    plain = fimrs.NMPC(model, globalize=False, **kw).solve(x, THETA0_6, 9 * np.eye(4), t=0.0)
    glob = fimrs.NMPC(model, **kw).solve(x, THETA0_6, 9 * np.eye(4), t=0.0)
    assert glob.cost <= plain.cost * (1 + 1e-9)
    assert glob.iterations > plain.iterations  # it did run the second candidate


def test_converged_plan_is_stationary():
    """``converged`` means the projected gradient is small, whatever ρ was."""
    model = fimrs.Planar3()
    nmpc = fimrs.NMPC(model, mode="sqp", **planar_setup(fimrs.gamma.constant(1.0)))
    x = np.array([1.0, -0.5, 0.3, 0.0, 0.0, 0.0])
    plan = nmpc.solve(x, np.array([12.0, 13.0]), np.eye(2), t=0.0)
    assert plan.status == Status.CONVERGED
    # IPOPT from fimrs's plan does not find a meaningfully lower cost
    ref = CasadiNMPC(model, **planar_setup(fimrs.gamma.constant(1.0)))
    polished = ref.solve(x, np.array([12.0, 13.0]), np.eye(2), t=0.0, u_guess=plan.u)
    assert plan.cost <= polished.cost * 1.01


def test_rho_is_lowered_only_when_it_blocks_the_step():
    """A small predicted decrease is a stall only if ``ρ‖δU‖²`` carries a real share of it
    (in a direction of curvature ``h`` the share is ``2ρ/(h + 4ρ)``)."""
    from fimrs.sqp import RHO_MIN, SQP, Iterate, Proposal, SQPState

    model = fimrs.Planar3()
    nmpc = fimrs.NMPC(model, mode="sqp", **planar_setup(fimrs.gamma.constant(1.0)))
    sqp = SQP(nmpc, PLANAR, np.array([12.0, 13.0]), np.eye(2), 1.0)
    U = np.zeros((nmpc.problem.N, 3))
    it = Iterate(U, None, 1.0, 0.0, 1.0, 0.0)
    g, h = 1e-3, 2.0  # a 1-D model: gradient g, curvature h, one input entry moves

    def proposal(rho: float) -> Proposal:
        dU = np.zeros_like(U)
        dU[0, 0] = -g / (h + 2 * rho)
        return Proposal(dU, g * g * (h + 4 * rho) / (2 * (h + 2 * rho) ** 2), 0.5)

    for rho, blocks in [(1.0, True), (h / 10, True), (h / 40, False), (1e-4, False)]:
        s = SQPState(it=it, rho=rho, trust=1.0, status="max_iter")
        assert sqp.stalled(s, proposal(rho)) is blocks, rho
    s = SQPState(it=it, rho=RHO_MIN, trust=1.0, status="max_iter")
    assert not sqp.stalled(s, proposal(RHO_MIN))  # nothing left to lower
    big = Proposal(proposal(1.0).dU, 1.0, 0.5)  # a large predicted decrease is no stall
    assert not sqp.stalled(SQPState(it=it, rho=1.0, trust=1.0, status="max_iter"), big)


# ---------------------------------------------------------------------------- robot-stack API
def _rb6(**extra):
    return fimrs.NMPC(fimrs.RigidBody6(), **rb6_setup(0.0, horizon=20, **extra))


def test_t_is_required_and_a_stalled_clock_warns():
    nmpc = _rb6()
    with pytest.raises(TypeError):
        nmpc.solve(rb6_start(), THETA0_6, np.eye(4))  # type: ignore[call-arg]
    nmpc.solve(rb6_start(), THETA0_6, np.eye(4), t=0.0)
    with pytest.warns(RuntimeWarning, match="does not advance"):
        nmpc.solve(rb6_start(), THETA0_6, np.eye(4), t=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        nmpc.solve(rb6_start(), THETA0_6, np.eye(4), t=1.0)
        nmpc.reset()
        nmpc.solve(rb6_start(), THETA0_6, np.eye(4), t=0.0)  # after reset, no warning
    with pytest.raises(ValueError, match="t: expected a finite time"):
        nmpc.solve(rb6_start(), THETA0_6, np.eye(4), t=float("nan"))


def test_warm_start_shift_rounds_half_up():
    p = _rb6().problem
    assert p.elapsed_intervals(2.5, 0.0) == 3  # round() would give 2 (half to even)
    assert p.elapsed_intervals(0.5, 0.0) == 1
    assert p.elapsed_intervals(1.49, 0.0) == 1


def test_set_goal_moves_the_plan_and_is_validated():
    nmpc = _rb6()
    x = rb6_start()
    goal = np.zeros(13)
    goal[6] = 1.0
    goal[:3] = [0.5, 0.5, 0.0]
    nmpc.set_goal(goal)
    plan = nmpc.solve(x, THETA0_6, np.eye(4), t=0.0)
    assert np.linalg.norm(plan.x[-1, :3] - goal[:3]) < 0.05
    bad = goal.copy()
    bad[3:7] = [0, 0, 0, 2.0]
    with pytest.raises(ValueError, match=r"goal\[3:7\]: expected a unit quaternion"):
        nmpc.set_goal(bad)
    with pytest.raises(ValueError, match="goal: expected"):
        nmpc.set_goal(np.zeros(5))
    np.testing.assert_array_equal(nmpc.problem.goal, goal)  # a rejected goal changes nothing


def test_set_reference_tracks_a_moving_target():
    nmpc = _rb6()
    N = nmpc.problem.N
    X_ref = np.zeros((N, 13))
    X_ref[:, 6] = 1.0
    X_ref[:, 0] = np.linspace(0.05, 1.0, N)  # a ramp along x
    x = np.zeros(13)
    x[6] = 1.0
    nmpc.set_reference(X_ref)
    plan = nmpc.solve(x, THETA0_6, np.eye(4), t=0.0)
    assert np.abs(plan.x[1:, 0] - X_ref[:, 0]).max() < 0.35
    assert plan.x[-1, 0] > 0.8
    with pytest.raises(ValueError, match=r"X_ref: expected shape \(20, 13\)"):
        nmpc.set_reference(np.zeros((3, 13)))
    with pytest.raises(ValueError, match=r"U_ref: expected shape \(20, 6\)"):
        nmpc.set_reference(X_ref, np.zeros((20, 5)))
    nmpc.set_reference(None)
    assert nmpc.problem.X_ref is None


def test_setters_validate_like_the_constructor():
    nmpc = _rb6()
    with pytest.raises(ValueError, match="Q"):
        nmpc.set_weights(Q=-np.ones(12))
    with pytest.raises(ValueError, match="u_min"):
        nmpc.set_bounds(1.0, -1.0)
    with pytest.raises(ValueError, match="Sigma"):
        nmpc.set_sigma(-SIGMA6)
    nmpc.set_bounds(-0.2, 0.2)
    first = nmpc.solve(rb6_start(), THETA0_6, np.eye(4), t=0.0)
    assert np.abs(first.u).max() <= 0.2 + 1e-9
    nmpc.set_weights(Q=np.r_[np.zeros(3), np.ones(9)])  # position no longer weighted
    plan = nmpc.solve(rb6_start(), THETA0_6, np.eye(4), t=1.0)
    assert np.abs(plan.u[:, :3]).max() < 0.05 * np.abs(first.u[:, :3]).max()  # at rest: no force


def test_state_guess_warm_start():
    nmpc = _rb6()
    x = rb6_start()
    ref = nmpc.solve(x, THETA0_6, np.eye(4), t=0.0)
    fresh = _rb6()
    plan = fresh.solve(x, THETA0_6, np.eye(4), t=0.0, x_guess=ref.x)
    assert plan.cost <= ref.cost * 1.001
    with pytest.raises(ValueError, match="x_guess: expected shape"):
        fresh.solve(x, THETA0_6, np.eye(4), t=1.0, x_guess=np.zeros((3, 13)))


def test_first_rti_step_is_a_real_step():
    """With information on, the first RTI plan moves (the probe does not eat the step)."""
    model = fimrs.Planar3()
    nmpc = fimrs.NMPC(model, mode="rti", **planar_setup(fimrs.gamma.paper(20.0)))
    x = np.array([1.0, -0.5, 0.0, 0.0, 0.0, 0.0])
    plan = nmpc.solve(x, np.array([12.0, 13.0]), 9 * np.eye(2), t=0.0)
    assert np.abs(plan.u[0, :2]).max() > 0.1  # it translates towards the goal now
    assert np.abs(plan.u[:, 2]).max() > 1e-3  # and excites the rotation


def test_no_full_turn_in_the_tail_from_a_large_attitude_error():
    """From 147° with a thin body, the plain tracking SQP leaves a full turn in the tail of
    the horizon (a local minimum); the guarded homotopy finds IPOPT's direct rotation."""
    model = fimrs.RigidBody6(force_frame="inertial")
    kw = rb6_setup(fimrs.gamma.paper(20.0))
    # a random cold problem (benches/planner_quality.py, seed 7, problem 10)
    x = np.array([0.32238292, 0.26390945, 0.64777098, -0.6117245, -0.40690664, -0.61775216])
    x = np.r_[x, 0.28036118, 0.01571791, -0.01353951, -0.01893191, 0.0060323, -0.01141295]
    x = np.r_[x, 0.00254839]
    x[3:7] /= np.linalg.norm(x[3:7])
    theta = np.array([10.70877145, 7.93463065, 10.54417087, 3.31428658])
    P = np.diag([1.39200807, 7.62892724, 19.96372157, 0.52964186])
    plan = fimrs.NMPC(model, **kw).solve(x, theta, P, t=0.0)
    q = plan.x[:, 3:7] / np.linalg.norm(plan.x[:, 3:7], axis=1)[:, None]
    ang = 2 * np.degrees(np.arccos(np.clip(np.abs(q[:, 3]), 0, 1)))
    assert ang[10:].max() < 20.0  # settled, no turn in the tail
    ref = CasadiNMPC(model, **kw).solve(x, theta, P, t=0.0)
    assert plan.cost <= 1.01 * ref.cost


def test_crossing_the_attitude_cut_is_detected():
    model = fimrs.RigidBody6()
    nmpc = fimrs.NMPC(model, **rb6_setup(0.0, horizon=2))
    from fimrs.sqp import SQP

    sqp = SQP(nmpc, rb6_start(), THETA0_6, np.eye(4), 0.0)
    X = np.zeros((3, 13))
    X[:, 3:7] = Rotation.from_rotvec([0.0, 0.0, np.deg2rad(179.0)]).as_quat()
    Xt = X.copy()
    assert not sqp.crosses_cut(X, Xt)
    Xt[2, 3:7] = Rotation.from_rotvec([0.0, 0.0, np.deg2rad(181.0)]).as_quat()
    if Xt[2, 6] * X[2, 6] > 0:  # the same rotation as the other sign of the quaternion
        Xt[2, 3:7] *= -1.0
    Xt[2, 3:7] *= np.sign(Xt[2, 5] * X[2, 5])  # continuous path: keep q_z's sign
    assert sqp.crosses_cut(X, Xt)


# ---------------------------------------------------------------------------- constraints
SOFT_RB6 = np.r_[np.full(7, np.inf), np.full(6, 0.05)]  # |v_i|, |ω_i| <= 0.05


@pytest.mark.parametrize(
    "extra", [{"du_max": 0.1}, {"x_max": SOFT_RB6}], ids=["rate-limits", "soft-bounds"]
)
def test_rate_limits_and_soft_bounds_reach_ipopt(extra):
    model = fimrs.RigidBody6()
    kw = rb6_setup(fimrs.gamma.paper(20.0), horizon=25, **extra)
    plan = fimrs.NMPC(model, **kw).solve(rb6_start(), THETA0_6, 9 * np.eye(4), t=0.0)
    ref_planner = CasadiNMPC(model, **kw)
    ref = ref_planner.solve(rb6_start(), THETA0_6, 9 * np.eye(4), t=0.0)
    assert plan.cost <= 1.01 * ref.cost
    # casadi's evaluation of fimrs's plan (slacks, penalty) agrees with fimrs's cost
    J = ref_planner.evaluate(rb6_start(), THETA0_6, 9 * np.eye(4), plan.u, t=0.0)[0]
    assert J == pytest.approx(plan.cost, rel=1e-9)
    if "du_max" in extra:
        assert np.abs(np.diff(plan.u, axis=0)).max() <= 0.1 + 1e-6
    else:  # the bounds hold exactly here (the penalty is exact)
        assert np.abs(plan.x[1:, 7:]).max() <= 0.05 + 1e-6


def test_rate_limit_applies_from_the_previous_input():
    model = fimrs.RigidBody6()
    nmpc = fimrs.NMPC(model, **rb6_setup(0.0, horizon=15, du_max=0.05))
    first = nmpc.solve(rb6_start(), THETA0_6, np.eye(4), t=0.0)
    x1 = model.step(rb6_start(), first.u0, THETA0_6, 1.0)
    nxt = nmpc.solve(x1, THETA0_6, np.eye(4), t=1.0)  # u_prev defaults to first.u0
    assert np.abs(nxt.u[0] - first.u0).max() <= 0.05 + 1e-6  # to the QP tolerance
    other = nmpc.solve(x1, THETA0_6, np.eye(4), t=2.0, u_prev=np.zeros(6))
    assert np.abs(other.u[0]).max() <= 0.05 + 1e-6
    with pytest.raises(ValueError, match="du_max"):
        fimrs.NMPC(model, **rb6_setup(0.0, horizon=5, du_max=-1.0))
    with pytest.raises(ValueError, match="x_max"):
        fimrs.NMPC(model, **rb6_setup(0.0, horizon=5, x_max=np.ones(5)))
    with pytest.raises(ValueError, match="quaternion"):
        fimrs.NMPC(model, **rb6_setup(0.0, horizon=5, x_max=np.r_[np.inf, 1, 1, 1, np.ones(9)]))


def test_gauss_newton_curvature_reaches_the_same_optimum():
    model = fimrs.Planar3()
    kw = planar_setup(fimrs.gamma.constant(1.0), horizon=20)
    x = np.array([1.0, -0.5, 0.3, 0.0, 0.0, 0.0])
    a = fimrs.NMPC(model, **kw).solve(x, np.array([12.0, 13.0]), np.eye(2), t=0.0)
    b = fimrs.NMPC(model, hessian="gauss-newton", **kw).solve(
        x, np.array([12.0, 13.0]), np.eye(2), t=0.0
    )
    assert b.status == Status.CONVERGED
    assert b.cost == pytest.approx(a.cost, rel=1e-2)
    with pytest.raises(ValueError, match="hessian"):
        fimrs.NMPC(model, hessian="gauss-newton", **planar_setup(1.0, criterion="D"))


def test_rti_with_a_wrong_model_stays_at_the_goal():
    """Frozen wrong model, γ = 0: the shifted open-loop plan drifts through 180° of attitude
    error; RTI must not keep (and later fly) that turn. The robot settles and stays."""
    sc = fimrs.load_scenario("paper-6dof").updated({"t_final": 60.0})
    r = fimrs.simulate(sc, info=False, update=False, seed=0)
    att = r.errors["attitude_deg"]
    assert att[r.t >= 20.0].max() < 1.0


def test_rti_with_a_wrong_model_starts_from_the_feedback_shift():
    """Frozen wrong estimate, γ on, the paper's problem: the shifted open-loop plan, flown
    from the state the robot reached, costs many times its prediction. The real-time step
    then starts from the cheaper of it and its feedback shift; from the shifted plan alone
    its plans cost about 80 times a converged solve's at the same states."""
    model = fimrs.RigidBody6()
    kw = rb6_setup(fimrs.gamma.paper(20.0))
    rti = fimrs.NMPC(model, mode="rti", **kw)
    ref = fimrs.NMPC(model, mode="sqp", tol=1e-7, max_iter=100, **kw)
    truth, P = np.array([9.7, 7.0, 7.0, 10.0]), np.diag(np.full(4, 9.0))
    x, excess = rb6_start(), []
    for k in range(10):
        plan = rti.solve(x, THETA0_6, P, t=float(k))
        best = ref.solve(x, THETA0_6, P, t=float(k))
        excess.append(plan.cost / best.cost - 1.0)
        x = model.step(x, plan.u0, truth, 1.0, substeps=10)
    assert np.median(excess[1:]) < 5.0, excess


def test_sqp_with_a_wrong_model_starts_from_the_feedback_shift():
    """The same frozen wrong estimate in ``"sqp"`` mode, three iterations per solve: the warm
    start is the cheaper of the shifted plan and its feedback shift. Against a planner whose
    shifted plan never competes (``poor_start`` huge), the plans at the same states cost
    about half as much (geometric mean), and up to 25 times less on single steps."""
    model = fimrs.RigidBody6()
    kw = rb6_setup(fimrs.gamma.paper(20.0), max_iter=3)
    both = fimrs.NMPC(model, **kw)
    shifted_only = fimrs.NMPC(model, poor_start=1e9, **kw)
    truth, P = np.array([9.7, 7.0, 7.0, 10.0]), np.diag(np.full(4, 9.0))
    x, log_ratio = rb6_start(), []
    for k in range(10):
        plan = both.solve(x, THETA0_6, P, t=float(k))
        other = shifted_only.solve(x, THETA0_6, P, t=float(k))
        log_ratio.append(np.log(other.cost / plan.cost))
        x = model.step(x, plan.u0, truth, 1.0, substeps=10)
    assert log_ratio[0] == 0.0  # the same globalized cold solve
    assert np.exp(np.mean(log_ratio[1:])) > 1.3, np.exp(log_ratio)
    assert np.exp(max(log_ratio)) > 5.0, np.exp(log_ratio)


# ---------------------------------------------------------------------------- hopeless inputs
def _hopeless_cases(nth: int):
    return {
        "huge P_theta": (np.full(nth, 10.0), 1e300 * np.eye(nth)),
        "tiny theta": (np.full(nth, 1e-6), np.eye(nth)),
    }


@pytest.mark.parametrize("backend", ["rust", "python"])
@pytest.mark.parametrize("mode", ["sqp", "rti"])
@pytest.mark.parametrize("kind", ["RigidBody6", "Planar3"])
def test_numerically_hopeless_estimates_give_a_status_not_an_exception(kind, mode, backend):
    """A huge P_theta made the QP data NaN and the solve raised; now it is a status."""
    model = getattr(fimrs, kind)()
    setup, x = (rb6_setup, rb6_start()) if kind == "RigidBody6" else (planar_setup, PLANAR)
    for case, (theta, P) in _hopeless_cases(model.ntheta).items():
        nmpc = fimrs.NMPC(model, **setup(1.0, horizon=6), mode=mode, qp_backend=backend)
        plan = nmpc.solve(x, theta, P, t=0.0)
        assert plan.status in set(Status), case
        assert plan.u.shape == (6, model.nu), case
        assert np.all(np.isfinite(plan.u)), case
        assert np.all(plan.u >= -1.0) and np.all(plan.u <= 1.0), case


@pytest.mark.parametrize("kind", ["RigidBody6", "Planar3"])
def test_non_finite_qp_data_is_a_numerical_error_with_a_message(kind):
    model = getattr(fimrs, kind)()
    setup, x = (rb6_setup, rb6_start()) if kind == "RigidBody6" else (planar_setup, PLANAR)
    nmpc = fimrs.NMPC(model, **setup(1.0, horizon=6), globalize=False)
    plan = nmpc.solve(x, np.full(model.ntheta, 10.0), 1e300 * np.eye(model.ntheta), t=0.0)
    assert plan.status == Status.NUMERICAL_ERROR
    # the core's information gradient (or, failing that, the QP data) says what overflowed
    assert "not finite" in plan.message or "is NaN" in plan.message, plan.message
    assert np.all(np.isfinite(plan.u))
    # the next, sensible solve works from there
    plan = nmpc.solve(x, np.full(model.ntheta, 10.0), np.eye(model.ntheta), t=1.0)
    assert plan.status != Status.NUMERICAL_ERROR and plan.message == ""


@pytest.mark.parametrize("t", [float("inf"), float("nan"), "0.0", None, True, np.inf])
def test_bad_time_is_a_clear_error(t):
    nmpc = fimrs.NMPC(fimrs.Planar3(), **planar_setup(1.0, horizon=4))
    with pytest.raises(fimrs.FimrsError, match=r"^t: expected a finite time in seconds, got"):
        nmpc.solve(PLANAR, THETA0_3, np.eye(2), t=t)
    with pytest.raises(fimrs.FimrsError, match=r"^t: expected a finite time"):
        nmpc.evaluate(PLANAR, THETA0_3, np.eye(2), np.zeros((4, 3)), t=t)


def test_invalid_arguments_still_raise():
    nmpc = fimrs.NMPC(fimrs.Planar3(), **planar_setup(1.0, horizon=4))
    bad_x = PLANAR.copy()
    bad_x[0] = np.nan
    with pytest.raises(fimrs.FimrsError):
        nmpc.solve(bad_x, THETA0_3, np.eye(2), t=0.0)
    with pytest.raises(fimrs.FimrsError):
        nmpc.solve(PLANAR, THETA0_3, -np.eye(2), t=0.0)
    with pytest.raises(fimrs.FimrsError):
        nmpc.solve(PLANAR, THETA0_3[:1], np.eye(2), t=0.0)


# ---------------------------------------------------------------------------- criterion names
@pytest.mark.parametrize("name", ["A", "a", "D", "d", "E", "e"])
def test_criterion_spelling_matches_info_cost(name):
    model = fimrs.Planar3()
    nmpc = fimrs.NMPC(model, **planar_setup(1.0, horizon=4), criterion=name)
    assert nmpc.problem.criterion == name.upper()
    U = 0.3 * np.random.default_rng(0).normal(size=(4, 3))
    P = np.eye(2)
    want = fimrs.info_cost(model, PLANAR, U, THETA0_3, 1.0, SIGMA3, np.linalg.inv(P), name)
    same = fimrs.info_cost(model, PLANAR, U, THETA0_3, 1.0, SIGMA3, np.linalg.inv(P), name.upper())
    assert np.allclose(want[0], same[0])


@pytest.mark.parametrize("name", ["trace", " A", "", "F"])
def test_unknown_criterion_is_rejected_by_both(name):
    model = fimrs.Planar3()
    with pytest.raises(fimrs.FimrsError, match="criterion: expected one of 'A', 'D', 'E'"):
        fimrs.NMPC(model, **planar_setup(1.0, horizon=4), criterion=name)
    U = np.zeros((4, 3))
    with pytest.raises(fimrs.FimrsError, match="criterion: expected one of 'A', 'D', 'E'"):
        fimrs.info_cost(model, PLANAR, U, THETA0_3, 1.0, SIGMA3, np.eye(2), name)


def test_the_casadi_reference_refuses_models_beyond_its_size_up_front():
    """Ten parameters would exhaust memory while building the NLP: a clear error instead."""
    model = fimrs.RigidBody6("body", inertia="full")
    kw = rb6_setup(1.0, horizon=5)
    with pytest.raises(fimrs.FimrsError, match="at most 4 parameters.*got 10"):
        CasadiNMPC(model, **kw)
