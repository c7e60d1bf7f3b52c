"""The user-facing surface: top-level exports, a short ``repr`` of a plan, the solve
clock's documentation."""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import pytest

import fimrs
from fimrs.nmpc import Plan
from fimrs.scenario import load_scenario
from fimrs.sim import build_planner


def test_every_export_resolves() -> None:
    for name in fimrs.__all__:
        assert getattr(fimrs, name) is not None, name


def test_status_is_exported_at_the_top_level() -> None:
    assert "Status" in fimrs.__all__
    assert fimrs.Status is fimrs.nmpc.Status
    assert fimrs.Status.CONVERGED == "converged"


@pytest.fixture(scope="module")
def plan() -> Plan:
    sc = load_scenario("paper-3dof").updated({"planner": {"horizon": 8}})
    return build_planner(sc).solve(sc.x0, np.array([12.0, 13.0]), np.eye(2), t=0.0)


def test_a_plan_prints_in_one_short_line(plan: Plan) -> None:
    text = repr(plan)
    assert "\n" not in text and len(text) < 300
    assert text.startswith(f"Plan(status={str(plan.status)!r}, iterations={plan.iterations}, ")
    for part in ("cost=", "tracking_cost=", "info_cost=", "gamma=", "solve_time="):
        assert part in text
    assert "u.shape=(8, 3)" in text and "x.shape=(9, 6)" in text
    assert str(plan) == text
    # the fields are all still there
    assert plan.u.shape == (8, 3) and plan.x.shape == (9, 6)
    assert plan.cost == pytest.approx(plan.tracking_cost + plan.info_cost)


def test_a_plan_with_a_message_shows_it(plan: Plan) -> None:
    failed = Plan(**{**vars(plan), "status": fimrs.Status.NUMERICAL_ERROR, "message": "overflow"})
    assert repr(failed).endswith("message='overflow')")


def test_solve_documents_its_clock() -> None:
    doc = inspect.getdoc(fimrs.NMPC.solve) or ""
    assert "seconds since the manoeuvre started" in doc
    assert "does not advance" in doc and "warning" in doc


def test_a_clock_that_does_not_advance_warns() -> None:
    sc = load_scenario("paper-3dof").updated({"planner": {"horizon": 5}})
    nmpc = build_planner(sc)
    theta, P = np.array([12.0, 13.0]), np.eye(2)
    nmpc.solve(sc.x0, theta, P, t=3.0)
    with pytest.warns(RuntimeWarning, match=r"t = 2 s does not advance past .* t = 3 s"):
        nmpc.solve(sc.x0, theta, P, t=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        nmpc.solve(sc.x0, theta, P, t=4.0)
