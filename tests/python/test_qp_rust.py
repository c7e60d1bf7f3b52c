"""The Rust QP stage (``fimrs._core.QpStage``) against the Python ``HorizonQP`` groups
on real SQP subproblems, its failure reporting, shape errors and in-place updates. Both
sides solve with Clarabel (``qp_solver="clarabel"``: the comparison is of the stage, to
1e-7); the Riccati method is checked against Clarabel in test_qp_riccati.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import fimrs
from fimrs._core import QpStage
from fimrs.sqp import reduced_gradient

SIGMA6 = np.diag(np.full(6, 0.005**2))
SIGMA3 = np.diag(np.full(3, 0.005**2))


def rb6_start() -> np.ndarray:
    x = np.zeros(13)
    x[:3] = [1.0, -0.5, 0.5]
    x[3:7] = Rotation.from_rotvec(np.array([1.0, 1.0, 0.0]) / np.sqrt(2) * np.pi / 3).as_quat()
    return x


def rb6(frame: str, **extra) -> tuple[dict, np.ndarray, np.ndarray]:
    kw = dict(
        horizon=40,
        dt=1.0,
        Q=np.ones(12),
        R=np.full(6, 0.01),
        u_min=-1.0,
        u_max=1.0,
        Sigma=SIGMA6,
        gamma=fimrs.gamma.paper(20.0),
        measurements_per_step=10.0,
        info_scale="nominal",
        **extra,
    )
    return kw, rb6_start(), np.array([12.0, 5.0, 5.0, 13.0])


def planar(**extra) -> tuple[dict, np.ndarray, np.ndarray]:
    kw = dict(
        horizon=30,
        dt=1.0,
        Q=np.ones(6),
        R=np.full(3, 0.01),
        u_min=-1.0,
        u_max=1.0,
        Sigma=SIGMA3,
        gamma=0.5,
        measurements_per_step=10.0,
        info_scale="nominal",
        **extra,
    )
    x0 = np.array([1.5, -0.5, 0.3, 0.0, 0.0, 0.0])
    return kw, x0, np.array([12.0, 13.0])


CASES = {
    "paper-6dof": (lambda: fimrs.RigidBody6("inertial"), lambda: rb6("inertial")),
    "rb6-body-keep-out": (
        lambda: fimrs.RigidBody6("body"),
        lambda: rb6("body", keep_out=[(np.array([0.5, -0.25, 0.25]), 0.2)]),
    ),
    "planar3-keep-out": (
        lambda: fimrs.Planar3(),
        lambda: planar(
            keep_out=[(np.array([0.8, -0.3]), 0.25), (np.array([0.4, 0.4]), 0.2)],
            Q_terminal=np.full(6, 10.0),
        ),
    ),
}


def planners(case: str, **extra) -> tuple[fimrs.NMPC, fimrs.NMPC, np.ndarray, np.ndarray]:
    """NMPCs with the Rust and the Python QP backend, start state and θ̂ of a case."""
    make_model, make_setup = CASES[case]
    model = make_model()
    kw, x0, theta = make_setup()
    rust = fimrs.NMPC(model, **{"qp_solver": "clarabel", **kw, **extra})
    py = fimrs.NMPC(model, qp_backend="python", **kw, **extra)
    return rust, py, x0, theta


def linearization(nmpc: fimrs.NMPC, x0, theta, seed: int):
    """Rollout, inputs and weighted information gradient at a random input guess."""
    p, model = nmpc.problem, nmpc.problem.model
    x, theta, prior = p.check(x0, theta, np.diag(np.full(theta.size, 9.0)))
    rng = np.random.default_rng(seed)
    U = p.clip(0.3 * rng.standard_normal((p.N, model.nu)))
    roll = model.rollout(x, U, theta, p.dt, p.substeps)
    _, g = p.information(x, U, theta, prior, gradient=True)
    return roll, U, 0.1 * g


def qp_data(py: fimrs.NMPC, x0, theta, seed: int, rho: float = 1.0, trust: float = 1.0):
    """The QP arrays assembled in Python at a random input guess: ``(U, data)``."""
    roll, U, g = linearization(py, x0, theta, seed)
    return U, py._qp_data(roll, U, g, rho, trust)[:10]  # the arrays the stage takes


def subproblem(case: str, seed: int = 0):
    """A Rust-backend NMPC of a case and the Python-assembled QP data at one guess."""
    rust, py, x0, theta = planners(case)
    return rust, qp_data(py, x0, theta, seed)[1]


@pytest.mark.parametrize("case", sorted(CASES))
def test_rust_stage_matches_python_groups(case):
    rust, py, x0, theta = planners(case)
    assert [(a.tolist(), b.tolist()) for a, b in rust.groups] == [
        (a.tolist(), b.tolist()) for a, b in py.groups
    ]
    # the first solve creates the solvers, the later ones update them in place
    for seed, (rho, trust) in enumerate([(1.0, 1.0), (0.3, 0.5), (3.0, 0.2)]):
        U, data = qp_data(py, x0, theta, seed, rho, trust)
        dU, value, its, ok, status = rust._stage.solve(*data)
        dU_py, value_py, its_py, ok_py = py._solve_qps(data, U)
        assert ok and ok_py and status == "Solved"
        assert dU.shape == U.shape
        assert np.max(np.abs(dU)) > 1e-3  # a real step, not the zero shortcut
        # Two interior-point solves of the same QP (Clarabel's default 1e-8 gap
        # tolerance): their steps agree to about 1e-7 and move by as much when
        # the data change in the last bit.
        np.testing.assert_allclose(dU, dU_py, rtol=0, atol=1e-6)
        assert value == pytest.approx(value_py, rel=1e-7, abs=1e-9)
        assert its == its_py


NAMES = ("H", "h", "Hu", "g", "At", "Bt", "lo", "hi", "ko_normals", "ko_rhs")


def reference(nmpc: fimrs.NMPC, x0, theta, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A dynamically consistent ``(X_ref (N, nx), U_ref (N, nu))`` of random inputs."""
    p = nmpc.problem
    U = p.clip(0.2 * np.random.default_rng(100 + seed).standard_normal((p.N, p.model.nu)))
    return p.model.propagate(x0, U, theta, p.dt, p.substeps)[1:], U


def check_assembly(rust: fimrs.NMPC, py: fimrs.NMPC, x0, theta, cases) -> None:
    """The Rust assembly, its reduced gradient and tracking cost equal numpy's."""
    p = rust.problem
    assert rust._sync_objective()
    for seed, (rho, trust) in enumerate(cases):
        roll, U, g = linearization(py, x0, theta, seed)
        data = py._qp_data(roll, U, g, rho, trust)[:10]
        rust._stage.assemble(roll.x, roll.A, roll.B, U, g, rho, trust)
        for name, got, want in zip(NAMES, rust._stage.assembled, data, strict=True):
            if want is None:
                assert got is None, name
            else:
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(
            rust._stage.reduced_gradient, reduced_gradient(data), rtol=1e-12, atol=1e-12
        )
        assert rust._stage.tracking(roll.x, U) == pytest.approx(p.tracking(roll.x, U), rel=1e-12)
        dU, value, its, ok, _ = rust._stage.solve_assembled()
        dU_py, value_py, its_py, ok_py = py._solve_qps(data, U)
        assert ok and ok_py and its == its_py
        # Two interior-point solves of the same QP (Clarabel's default 1e-8 gap
        # tolerance): their steps agree to about 1e-7 and move by as much when
        # the data change in the last bit.
        np.testing.assert_allclose(dU, dU_py, rtol=0, atol=1e-6)
        assert value == pytest.approx(value_py, rel=1e-7, abs=1e-9)


ASSEMBLY_CASES = [(1.0, 1.0), (0.3, 0.5), (3.0, 0.2)]


@pytest.mark.parametrize("attitude", ["rotvec", "quaternion"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_rust_assembly_matches_python(case, attitude):
    rust, py, x0, theta = planners(case, attitude_error=attitude)
    check_assembly(rust, py, x0, theta, ASSEMBLY_CASES)


@pytest.mark.parametrize("case", sorted(CASES))
def test_rust_assembly_tracks_a_reference(case):
    rust, py, x0, theta = planners(case)
    X_ref, U_ref = reference(rust, x0, theta, 0)
    for nmpc in (rust, py):
        nmpc.set_reference(X_ref, U_ref)
    check_assembly(rust, py, x0, theta, ASSEMBLY_CASES[:2])
    # the stage follows the problem: back to the constant goal
    for nmpc in (rust, py):
        nmpc.set_reference(None, None)
    check_assembly(rust, py, x0, theta, ASSEMBLY_CASES[:1])


def offset_quaternion_model() -> fimrs.CasadiModel:
    """A body whose quaternion sits at ``x[1:5]``: ``x = [p, q, ω, v]``, ``u = [F, τ]``."""
    import casadi as ca

    x, u, th = ca.SX.sym("x", 9), ca.SX.sym("u", 4), ca.SX.sym("theta", 2)
    q, w = x[1:5], x[5:8]
    qdot = 0.5 * ca.vertcat(
        q[3] * w[0] + q[1] * w[2] - q[2] * w[1],
        q[3] * w[1] + q[2] * w[0] - q[0] * w[2],
        q[3] * w[2] + q[0] * w[1] - q[1] * w[0],
        -(q[0] * w[0] + q[1] * w[1] + q[2] * w[2]),
    )
    xdot = ca.vertcat(x[8], qdot, u[1:4] / th[1], u[0] / th[0])
    return fimrs.CasadiModel(
        x, u, th, xdot, measured=[5, 6, 7, 8], quaternion=1, positions=(0,), name="offset-q"
    )


@pytest.mark.parametrize("attitude", ["rotvec", "quaternion"])
def test_rust_assembly_of_a_quaternion_inside_the_state(attitude):
    model = offset_quaternion_model()
    kw = dict(
        horizon=12, dt=0.5, Q=np.ones(8), R=np.full(4, 0.01), u_min=-1.0, u_max=1.0,
        Sigma=np.diag(np.full(4, 0.01**2)), gamma=0.5, info_scale="nominal",
        Q_terminal=np.full(8, 5.0), attitude_error=attitude,
    )  # fmt: skip
    rust = fimrs.NMPC(model, qp_solver="clarabel", **kw)
    py = fimrs.NMPC(model, qp_backend="python", **kw)
    x0 = np.zeros(9)
    x0[0], x0[1:5] = 0.7, Rotation.from_rotvec([0.4, -1.9, 0.8]).as_quat()
    theta = np.array([3.0, 0.5])
    check_assembly(rust, py, x0, theta, ASSEMBLY_CASES)
    X_ref, U_ref = reference(rust, x0, theta, 1)
    for nmpc in (rust, py):
        nmpc.set_reference(X_ref, U_ref)
    check_assembly(rust, py, x0, theta, ASSEMBLY_CASES[:1])


@pytest.mark.parametrize("case", sorted(CASES))
def test_parallel_and_serial_group_solves_are_identical(case):
    rust, py, x0, theta = planners(case)
    serial = planners(case)[0]
    serial._stage.parallel = False
    assert rust._stage.parallel and "parallel=True" in repr(rust._stage)
    assert not serial._stage.parallel
    for seed in range(2):  # created, then updated
        _, data = qp_data(py, x0, theta, seed)
        a, b = rust._stage.solve(*data), serial._stage.solve(*data)
        assert a[1:] == b[1:]
        np.testing.assert_array_equal(a[0], b[0])


def test_non_finite_assembled_data_is_reported():
    rust, py, x0, theta = planners("paper-6dof")
    assert rust._sync_objective()
    roll, U, g = linearization(py, x0, theta, 0)
    g = g.copy()
    g[3, 1] = np.inf
    dU, value, its, ok, status, grad = rust._stage.solve_at(roll.x, roll.A, roll.B, U, g, 1.0, 1.0)
    assert (ok, status, its) == (False, "NonFiniteData", 0) and np.all(dU == 0.0)
    assert math.isnan(value) and grad.shape == U.shape


def test_plans_use_the_rust_assembly_and_match_numpy():
    # the Rust backend assembles in Rust (no numpy assembly time); the plans equal the
    # Python backend's, which assembles in numpy
    model = fimrs.RigidBody6("inertial")
    kw, x0, theta = rb6("inertial")
    P = np.diag(np.full(4, 9.0))
    rust = fimrs.NMPC(model, mode="rti", qp_solver="clarabel", **kw)
    py = fimrs.NMPC(model, mode="rti", qp_backend="python", **kw)
    X_ref, U_ref = reference(rust, x0, theta, 2)
    for t in range(3):
        if t == 2:  # a reference between solves
            for nmpc in (rust, py):
                nmpc.set_reference(X_ref, U_ref)
        a, b = rust.solve(x0, theta, P, t=float(t)), py.solve(x0, theta, P, t=float(t))
        assert a.timing["qp_assembly"] == 0.0 < b.timing["qp_assembly"]
        assert a.status == b.status and a.qp_iterations == b.qp_iterations
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-7)
        assert a.cost == pytest.approx(b.cost, rel=1e-9)


@pytest.mark.parametrize("case", sorted(CASES))
def test_updated_solves_equal_fresh_solves(case):
    # an updated solver keeps the equilibration of its first data, so updated and fresh
    # solves agree to the solver tolerance: a tight one makes both the unique optimum
    # (to 1e-5 of the input range here: the keep-out case is the worst conditioned)
    rust, py, x0, theta = planners(case, qp_tol=1e-10)
    fresh, _, _, _ = planners(case, qp_tol=1e-10)
    _, data0 = qp_data(py, x0, theta, seed=1)
    _, data1 = qp_data(py, x0, theta, seed=2, rho=0.3, trust=0.5)
    rust._stage.solve(*data0)
    dU, value, _, ok, _ = rust._stage.solve(*data1)
    dU_f, value_f, _, ok_f, _ = fresh._stage.solve(*data1)
    assert ok and ok_f
    np.testing.assert_allclose(dU, dU_f, rtol=0, atol=1e-5)
    assert value == pytest.approx(value_f, rel=1e-8)
    # solving the same data twice gives the same answer
    again = rust._stage.solve(*data1)
    np.testing.assert_allclose(again[0], dU, rtol=0, atol=1e-10)


def test_nmpc_plans_agree_between_backends():
    model = fimrs.RigidBody6("inertial")
    kw, x0, theta = rb6("inertial")
    P = np.diag(np.full(4, 9.0))
    plans = {}
    for backend in ("rust", "python"):
        nmpc = fimrs.NMPC(model, mode="rti", qp_backend=backend, qp_solver="clarabel", **kw)
        plans[backend] = [nmpc.solve(x0, theta, P, t=float(t)) for t in range(3)]
    for a, b in zip(plans["rust"], plans["python"], strict=True):
        assert a.status == b.status
        assert a.qp_iterations == b.qp_iterations
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-7)
        assert set(a.timing) == set(b.timing) >= {"qp_assembly", "qp_solve"}


def test_zero_data_gives_exact_zero_step():
    rust, data = subproblem("paper-6dof")
    H, h, Hu, g, At, Bt, lo, hi, _, _ = data
    dU, value, its, ok, status = rust._stage.solve(
        H, np.zeros_like(h), Hu, np.zeros_like(g), At, Bt, lo, hi
    )
    assert ok and status == "Solved" and its == 0 and value == 0.0
    assert np.all(dU == 0.0)


@pytest.mark.parametrize("case", ["paper-6dof", "planar3-keep-out"])
def test_infeasible_qp_is_reported_not_raised(case):
    rust, data = subproblem(case)
    H, h, Hu, g, At, Bt, lo, hi, ko_n, ko_d = data
    lo, hi = lo.copy(), hi.copy()
    lo[5, 0], hi[5, 0] = 0.5, -0.5  # empty box
    dU, value, its, ok, status = rust._stage.solve(H, h, Hu, g, At, Bt, lo, hi, ko_n, ko_d)
    assert not ok and status not in ("Solved", "AlmostSolved")
    assert np.isnan(value) and np.all(dU == 0.0)
    # the stage recovers on the next, feasible data
    _, _, _, ok, status = rust._stage.solve(*data)
    assert ok and status == "Solved"


def test_bad_shapes_and_values_raise_value_errors():
    rust, data = subproblem("paper-6dof")
    H, h, Hu, g, At, Bt, lo, hi, _, _ = data
    with pytest.raises(ValueError, match=r"H: expected shape \(40, 12, 12\), got \(40, 12\)"):
        rust._stage.solve(H[:, 0], h, Hu, g, At, Bt, lo, hi)
    with pytest.raises(ValueError, match=r"Bt: expected shape \(40, 12, 6\), got \(40, 6, 12\)"):
        rust._stage.solve(H, h, Hu, g, At, np.swapaxes(Bt, 1, 2), lo, hi)
    with pytest.raises(ValueError, match="lo: expected an array of floats"):
        rust._stage.solve(H, h, Hu, g, At, Bt, "low", hi)
    bad = hi.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        rust._stage.solve(H, h, Hu, g, At, Bt, lo, bad)
    ko, data_ko = subproblem("planar3-keep-out")
    with pytest.raises(ValueError, match="ko_normals, ko_rhs: required"):
        ko._stage.solve(*data_ko[:8])
    with pytest.raises(ValueError, match=r"ko_rhs: expected shape \(2, 30\), got \(30,\)"):
        ko._stage.solve(*data_ko[:9], data_ko[9][0])


def test_non_contiguous_and_integer_inputs_are_accepted():
    rust, data = subproblem("paper-6dof")
    ref = rust._stage.solve(*data)
    H, h, Hu, g, At, Bt, lo, hi, _, _ = data
    Ht = np.ascontiguousarray(np.swapaxes(H, 1, 2)).swapaxes(1, 2)  # same values, F-ordered
    assert not Ht.flags.c_contiguous
    out = rust._stage.solve(Ht, h, Hu, g, At, Bt, lo, hi)
    np.testing.assert_allclose(out[0], ref[0], rtol=0, atol=1e-10)
    _, _, _, ok, _ = rust._stage.solve(H, h, Hu, g, At, Bt, np.full_like(lo, -1).astype(int), hi)
    assert ok


def test_construction_errors():
    ne, nu = 4, 2
    pats = (np.eye(ne, dtype=bool), np.eye(nu, dtype=bool), np.eye(ne, dtype=bool))
    B = np.ones((ne, nu), dtype=bool)
    stage = QpStage(5, [([0, 1, 2, 3], [0, 1])], *pats, B, [0, 1])
    assert stage.sizes == [(5 * 6, 5 * 4 + 2 * 5 * 2)]
    assert (stage.horizon, stage.ne, stage.nu, stage.n_keep_out) == (5, 4, 2, 0)
    with pytest.raises(ValueError, match="B_pat: expected shape"):
        QpStage(5, [([0], [0])], *pats, np.ones((nu, ne)), [0])
    with pytest.raises(ValueError, match="su"):
        QpStage(5, [([0], [2])], *pats, B, [0])
    with pytest.raises(ValueError, match="at most one group"):
        QpStage(5, [([0], [0]), ([1], [0])], *pats, B, [0])
    with pytest.raises(ValueError, match="pair"):
        QpStage(5, [[0]], *pats, B, [0])
    with pytest.raises(ValueError, match="set_objective"):
        stage.solve_assembled()
    with pytest.raises(ValueError, match="set_objective"):
        stage.assemble(
            np.zeros((6, 4)),
            np.zeros((5, 4, 4)),
            np.zeros((5, 4, 2)),
            np.zeros((5, 2)),
            np.zeros((5, 2)),
            1.0,
            1.0,
        )


# ------------------------------------------------------------------ optional QP blocks
X_MAX = {
    "paper-6dof": np.r_[np.full(7, np.inf), np.full(6, 0.05)],
    "rb6-body-keep-out": np.r_[np.full(7, np.inf), np.full(6, 0.05)],
    "planar3-keep-out": np.r_[np.inf, np.inf, np.inf, 0.05, 0.05, 0.05],
}
BLOCKS = {
    "lift": dict(hessian="gauss-newton"),
    "rate": dict(du_max=0.1),
    "soft": dict(x_max=None),  # filled per case
    "all": dict(hessian="gauss-newton", du_max=0.1, x_max=None),
}


def block_options(case: str, block: str) -> dict:
    extra = dict(BLOCKS[block])
    if "x_max" in extra:
        extra["x_max"] = X_MAX[case]
    return extra


def block_data(py: fimrs.NMPC, x0, theta, seed: int, rho: float, trust: float):
    """The 16 QP arrays at a random guess, with a random lift when the NMPC lifts."""
    roll, U, g = linearization(py, x0, theta, seed)
    lift = None
    if py.lift_rank:
        rng = np.random.default_rng(100 + seed)
        lift = 0.3 * rng.standard_normal((*U.shape, py.lift_rank))
    return U, py._qp_data(roll, U, g, rho, trust, lift)


@pytest.mark.parametrize("block", sorted(BLOCKS))
@pytest.mark.parametrize("case", sorted(CASES))
def test_rust_stage_matches_python_groups_with_blocks(case, block):
    rust, py, x0, theta = planners(case, **block_options(case, block))
    assert rust.qp_backend == "rust" and py.qp_backend == "python"
    assert [(a.tolist(), b.tolist()) for a, b in rust.groups] == [
        (a.tolist(), b.tolist()) for a, b in py.groups
    ]
    assert rust._stage.sizes == [(g.qp.n, g.qp.n_eq + g.qp.n_in) for g in py._groups]
    for seed, (rho, trust) in enumerate([(1.0, 1.0), (0.3, 0.5), (3.0, 0.5)]):
        U, data = block_data(py, x0, theta, seed, rho, trust)
        assert len(data) == 16
        if block in ("rate", "all"):
            assert data[11] is not None
        if block in ("soft", "all"):
            assert data[13] is not None
        dU, value, its, ok, status = rust._stage.solve(*data)
        dU_py, value_py, its_py, ok_py = py._solve_qps(data, U)
        assert ok and ok_py and status == "Solved"
        assert np.max(np.abs(dU)) > 1e-3
        # Two interior-point solves of the same QP (Clarabel's default 1e-8 gap
        # tolerance): their steps agree to about 1e-7 and move by as much when
        # the data change in the last bit.
        np.testing.assert_allclose(dU, dU_py, rtol=0, atol=1e-6)
        assert value == pytest.approx(value_py, rel=1e-7, abs=1e-9)
        assert its == its_py


def test_blocks_are_active():
    # the rate and soft rows bind at these guesses: the blocks change the step
    base, _, x0, theta = planners("paper-6dof")
    rust, py, _, _ = planners("paper-6dof", **block_options("paper-6dof", "all"))
    U, data = block_data(py, x0, theta, 0, 1.0, 1.0)
    dU = rust._stage.solve(*data)[0]
    dU_base = base._stage.solve(*data[:10])[0]
    assert np.max(np.abs(dU - dU_base)) > 1e-2
    # the rate limits hold for the rates after the step (u_0 is free without u_prev)
    rate = np.diff(U + dU, axis=0)
    assert np.all(np.abs(rate) <= 0.1 + 1e-6)


@pytest.mark.parametrize("case", ["paper-6dof", "planar3-keep-out"])
def test_nmpc_plans_with_blocks_agree_between_backends(case):
    make_model, make_setup = CASES[case]
    model = make_model()
    kw, x0, theta = make_setup()
    P = np.diag(np.full(theta.size, 9.0))
    plans = {}
    for backend in ("rust", "python"):
        nmpc = fimrs.NMPC(
            model, mode="rti", qp_backend=backend, du_max=0.1, x_max=X_MAX[case], **kw
        )
        assert nmpc.qp_backend == backend
        plans[backend] = [nmpc.solve(x0, theta, P, t=float(t)) for t in range(3)]
    for a, b in zip(plans["rust"], plans["python"], strict=True):
        assert a.status == b.status
        assert a.qp_iterations == b.qp_iterations
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-7)


def test_gauss_newton_plans_agree_between_backends():
    model = fimrs.RigidBody6("inertial")
    kw, x0, theta = rb6("inertial")
    P = np.diag(np.full(4, 9.0))
    plans = {}
    for backend in ("rust", "python"):
        nmpc = fimrs.NMPC(model, mode="rti", qp_backend=backend, hessian="gauss-newton", **kw)
        assert nmpc.qp_backend == backend and not nmpc.decouple
        plans[backend] = [nmpc.solve(x0, theta, P, t=float(t)) for t in range(2)]
    for a, b in zip(plans["rust"], plans["python"], strict=True):
        assert a.status == b.status
        assert a.qp_iterations == b.qp_iterations
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-7)


def test_block_shape_errors():
    rust, py, x0, theta = planners("paper-6dof", **block_options("paper-6dof", "all"))
    _, data = block_data(py, x0, theta, 0, 1.0, 1.0)
    base, lift, rate_lo, rate_hi, soft_lo, soft_hi, soft_w = data[:10], *data[10:]
    stage = rust._stage
    assert (stage.lift_rank, stage.rate_limits) == (rust.lift_rank, True)
    assert stage.soft.tolist() == list(range(6, 12))
    with pytest.raises(ValueError, match=r"lift: expected shape \(40, 6, 10\), got \(40, 6, 3\)"):
        stage.solve(*base, lift[..., :3], rate_lo, rate_hi, soft_lo, soft_hi, soft_w)
    with pytest.raises(ValueError, match="rate_lo: required with rate_limits"):
        stage.solve(*base, lift, None, rate_hi, soft_lo, soft_hi, soft_w)
    with pytest.raises(ValueError, match=r"rate_hi: expected shape \(40, 6\), got \(39, 6\)"):
        stage.solve(*base, lift, rate_lo, rate_hi[1:], soft_lo, soft_hi, soft_w)
    with pytest.raises(ValueError, match="soft_weight: required with soft indices"):
        stage.solve(*base, lift, rate_lo, rate_hi, soft_lo, soft_hi)
    with pytest.raises(ValueError, match=r"soft_lo: expected shape \(40, 12\), got \(40, 6\)"):
        stage.solve(*base, lift, rate_lo, rate_hi, soft_lo[:, 6:], soft_hi, soft_w)
    with pytest.raises(ValueError, match=r"soft_weight: expected shape \(12,\), got \(6,\)"):
        stage.solve(*base, lift, rate_lo, rate_hi, soft_lo, soft_hi, soft_w[6:])
    # keywords work as positionals; the lift may be left out (then L = 0)
    ref = stage.solve(*data)
    kw = stage.solve(
        *base,
        lift=lift,
        rate_lo=rate_lo,
        rate_hi=rate_hi,
        soft_lo=soft_lo,
        soft_hi=soft_hi,
        soft_weight=soft_w,
    )
    # (an updated solve of the same data agrees to rounding, not bit for bit)
    np.testing.assert_allclose(kw[0], ref[0], rtol=0, atol=1e-8)
    assert stage.solve(*base, None, *data[11:])[3]
    # the data of blocks a stage does not have is ignored
    plain, _, _, _ = planners("paper-6dof")
    np.testing.assert_allclose(
        plain._stage.solve(*base, lift, rate_lo, rate_hi, soft_lo, soft_hi, soft_w)[0],
        plain._stage.solve(*base)[0],
        rtol=0,
        atol=1e-8,
    )
    with pytest.raises(ValueError, match="soft"):
        QpStage(5, [([0], [0])], *np.eye(1, dtype=bool)[None].repeat(3, 0), [[True]], [0], soft=[3])


def test_stage_with_blocks_does_not_assemble():
    rust, _, _, _ = planners("paper-6dof", du_max=0.1)
    p = rust.problem
    with pytest.raises(ValueError, match="no lift, rate or soft blocks"):
        rust._stage.set_objective(p.model, p.goal, p.Q, p.R, p.u_min, p.u_max)
    with pytest.raises(ValueError, match="no lift, rate or soft blocks"):
        rust._stage.solve_assembled()
