"""The Riccati interior-point method of the QP stage against Clarabel on the same QPs:
the planner's group subproblems (stage level) and whole plans (NMPC level), and the
fallback to Clarabel for groups with keep-out rows."""

from __future__ import annotations

import numpy as np
import pytest
from test_qp_rust import CASES, planners, qp_data

import fimrs


def riccati(case: str, **extra) -> fimrs.NMPC:
    make_model, make_setup = CASES[case]
    kw, _, _ = make_setup()
    return fimrs.NMPC(make_model(), qp_solver="riccati", **kw, **extra)


@pytest.mark.parametrize("case", sorted(CASES))
def test_riccati_groups_match_clarabel(case):
    """Tight tolerances make both the optimum of each group's QP: the same objective to
    1e-8, the same steps to 1e-5 (with ρ = 1e-6 and a tight trust region most bounds are
    active and the free inputs lie in nearly flat directions)."""
    rust, py, x0, theta = planners(case, qp_tol=1e-10)
    ric = riccati(case, qp_tol=1e-10)
    for seed, (rho, trust) in enumerate([(1.0, 1.0), (0.3, 0.5), (1e-6, 0.05), (3.0, 0.2)]):
        _, data = qp_data(py, x0, theta, seed, rho, trust)
        dU, value, _, ok, status = rust._stage.solve(*data)
        dU_r, value_r, its_r, ok_r, status_r = ric._stage.solve(*data)
        assert ok and ok_r and status_r == "Solved"
        np.testing.assert_allclose(dU_r, dU, rtol=0, atol=1e-5)
        assert value_r == pytest.approx(value, rel=1e-8, abs=1e-10)
        assert 0 < its_r <= 40 * len(ric.groups)


def test_bounds_are_respected_and_active_where_clarabel_has_them():
    rust, py, x0, theta = planners("paper-6dof", qp_tol=1e-10)
    ric = riccati("paper-6dof", qp_tol=1e-10)
    _, data = qp_data(py, x0, theta, seed=4, rho=1e-6, trust=0.02)  # a tight trust region
    lo, hi = data[6], data[7]
    dU = rust._stage.solve(*data)[0]
    dU_r = ric._stage.solve(*data)[0]
    assert np.all(dU_r >= lo - 1e-9) and np.all(dU_r <= hi + 1e-9)
    active = (np.abs(dU - lo) < 1e-7) | (np.abs(dU - hi) < 1e-7)
    assert active.sum() > 10  # the case tests the bounds
    np.testing.assert_allclose(dU_r[active], dU[active], rtol=0, atol=1e-7)


def test_plans_with_riccati_equal_plans_with_clarabel():
    """Converged plans at the states of a closed loop: the same optimum. (Statuses may
    differ: two QP solvers at tolerance 1e-6 reach the SQP's tolerance an iteration apart;
    RTI plans are single QP steps from each planner's own warm start, so only their cold,
    globalized first solve is compared.)"""
    model = fimrs.RigidBody6("inertial")
    kw, x0, theta = CASES["paper-6dof"][1]()
    P = np.diag(np.full(4, 9.0))
    a_nmpc = fimrs.NMPC(model, mode="sqp", qp_solver="clarabel", **kw)
    b_nmpc = fimrs.NMPC(model, mode="sqp", qp_solver="riccati", **kw)
    truth = np.array([9.7, 7.0, 7.0, 10.0])
    x = x0
    for t in range(4):
        a = a_nmpc.solve(x, theta, P, t=float(t))
        b = b_nmpc.solve(x, theta, P, t=float(t))
        assert b.cost == pytest.approx(a.cost, rel=1e-5)
        np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-2)
        x = model.step(x, a.u0, truth, 1.0, substeps=10)
    rti = [
        fimrs.NMPC(model, mode="rti", qp_solver=s, **kw).solve(x0, theta, P, t=0.0)
        for s in ("clarabel", "riccati")
    ]
    assert rti[1].cost == pytest.approx(rti[0].cost, rel=1e-5)


def test_groups_with_keep_out_rows_use_clarabel():
    """Keep-out rows are not bounds: those groups fall back to Clarabel (same answer)."""
    rust, py, x0, theta = planners("planar3-keep-out", qp_tol=1e-10)
    ric = riccati("planar3-keep-out", qp_tol=1e-10)
    _, data = qp_data(py, x0, theta, seed=0)
    a, b = rust._stage.solve(*data), ric._stage.solve(*data)
    np.testing.assert_allclose(b[0], a[0], rtol=0, atol=1e-6)


def test_riccati_is_the_default_of_the_rust_backend():
    make_model, make_setup = CASES["paper-6dof"]
    kw, _, _ = make_setup()
    assert fimrs.NMPC(make_model(), **kw).qp_solver == "riccati"
    assert fimrs.NMPC(make_model(), qp_backend="python", **kw).qp_solver == "clarabel"


def test_bad_qp_solver_is_a_clear_error():
    make_model, make_setup = CASES["paper-6dof"]
    kw, _, _ = make_setup()
    with pytest.raises(fimrs.FimrsError, match="qp_solver: expected 'clarabel' or 'riccati'"):
        fimrs.NMPC(make_model(), qp_solver="hpipm", **kw)
    with pytest.raises(fimrs.FimrsError, match="qp_backend='python'"):
        fimrs.NMPC(make_model(), qp_solver="riccati", qp_backend="python", **kw)
