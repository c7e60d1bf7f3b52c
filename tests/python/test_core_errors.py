"""Bad input gets a clear error naming what was expected and what was received."""

from __future__ import annotations

import numpy as np
import pytest

import fimrs
from conftest import THETA6, rb_state

M = fimrs.RigidBody6()
X0 = rb_state()
U = np.zeros((5, 6))
S = 1e-2 * np.eye(6)
P = np.eye(4)


def test_errors_are_value_errors():
    assert issubclass(fimrs.FimrsError, ValueError)
    assert issubclass(fimrs.NumericalError, fimrs.FimrsError)


@pytest.mark.parametrize(
    "call, pattern",
    [
        (lambda: M.rollout(X0[:12], U, THETA6, 1.0), r"x0: expected shape \(13,\), got \[12\]"),
        (lambda: M.rollout(X0, U[:, :5], THETA6, 1.0), r"U: expected shape \(N, 6\), got \[5, 5\]"),
        (lambda: M.rollout(X0, U[0], THETA6, 1.0), r"U: expected shape \(N, 6\), got \[6\]"),
        (lambda: M.rollout(X0, np.zeros((0, 6)), THETA6, 1.0), r"N >= 1"),
        (lambda: M.rollout(X0, U, THETA6[:3], 1.0), r"theta: expected shape \(4,\), got \[3\]"),
        (lambda: M.rollout(X0, U, THETA6, 0.0), r"dt: expected a finite positive time step, got 0"),
        (lambda: M.rollout(X0, U, THETA6, np.nan), r"dt: expected a finite positive"),
        (
            lambda: M.rollout(X0, U, THETA6, 1.0, substeps=0),
            r"substeps: expected an integer >= 1, got 0",
        ),
        (
            lambda: M.step(X0, np.full(6, np.nan), THETA6, 1.0),
            r"u must be finite, got NaN at index 0",
        ),
        (
            lambda: M.step(np.where(np.arange(13) == 2, np.inf, X0), U[0], THETA6, 1.0),
            r"x must be finite, got inf at index 2",
        ),
        (
            lambda: M.f(X0, U[0], [0.0, 7, 7, 10]),
            r"theta\[0\] \(m\): expected a strictly positive value, got 0",
        ),
        (
            lambda: M.f(X0, U[0], [9.7, 7, -7, 10]),
            r"theta\[2\] \(Iyy\): expected a strictly positive value, got -7",
        ),
        (
            lambda: M.step(np.concatenate([X0[:3], [0, 0, 0, 1.01], X0[7:]]), U[0], THETA6, 1.0),
            r"quaternion x\[3..7\]: expected unit norm \(within 1e-3\), got norm 1.01",
        ),
        (lambda: M.rollout(X0, "abc", THETA6, 1.0), r"U: expected an array of floats, got str"),
        (
            lambda: fimrs.RigidBody6(force_frame="world"),
            r"force_frame: expected 'inertial' or 'body', got \"world\"",
        ),
        (
            lambda: fimrs.info_cost(object(), X0, U, THETA6, 1.0, S, P),
            r"model: expected a fimrs model \(fimrs.RigidBody6, fimrs.Planar3, fimrs.CasadiModel .*\), got object",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, -S, P),
            r"Sigma: expected a symmetric positive definite matrix, got smallest eigenvalue -1.000e-2",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S + np.triu(np.ones((6, 6)), 1), P),
            r"Sigma: expected a symmetric matrix, got entry \(1,0\) = 0 but \(0,1\) = 1",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S[:3, :3], P),
            r"Sigma: expected shape \(6, 6\), got \[3, 3\]",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S, -P),
            r"prior_information: expected a symmetric positive semi-definite matrix, got smallest eigenvalue -1.000e0",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S, np.triu(P + 1)),
            r"prior_information: expected a symmetric matrix, got entry",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S, P, criterion="Z"),
            r"criterion: expected one of 'A', 'D', 'E', got \"Z\"",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S, P, accumulate="max"),
            r"accumulate: expected 'sum' or 'terminal', got \"max\"",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S, P, weights=np.ones(4)),
            r"weights: expected shape \(5,\), got \[4\]",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S, P, weights=-1.0),
            r"weights\[0\]: expected a non-negative weight, got -1",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S, P, scale=[1, 1, 0, 1]),
            r"scale\[2\]: expected a positive value, got 0",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S, P, mask=[False] * 4),
            r"mask: expected at least one selected parameter",
        ),
        (
            lambda: fimrs.info_cost(M, X0, U, THETA6, 1.0, S, P, mask=[True] * 3),
            r"mask: expected length 4, got 3",
        ),
    ],
)
def test_bad_input_message(call, pattern):
    with pytest.raises(fimrs.FimrsError, match=pattern):
        call()


def test_singular_information_is_a_numerical_error():
    # no prior and no excitation: F is singular, the criterion is undefined
    x0 = np.zeros(13)
    x0[6] = 1.0
    with pytest.raises(fimrs.NumericalError, match="not positive definite"):
        fimrs.info_cost(M, x0, U, THETA6, 1.0, S, None)


@pytest.mark.parametrize("call", ["step", "propagate", "rollout"])
def test_overflow_is_a_numerical_error_not_silent_inf(call):
    U = np.full((3, 6), 1e300)
    args = {
        "step": (X0, U[0], THETA6, 1.0),
        "propagate": (X0, U, THETA6, 1.0),
        "rollout": (X0, U, THETA6, 1.0),
    }[call]
    with pytest.raises(fimrs.NumericalError, match="state became non-finite"):
        getattr(M, call)(*args)


def test_quaternion_within_tolerance_is_normalized_by_step():
    x = rb_state()
    x[3:7] *= 1 + 5e-4
    y = M.step(x, np.zeros(6), THETA6, 0.1)
    assert abs(np.linalg.norm(y[3:7]) - 1) < 1e-15


def test_lists_are_accepted():
    x = rb_state().tolist()
    assert M.f(x, [0.0] * 6, THETA6.tolist()).shape == (13,)
    assert M.rollout(x, [[0.0] * 6] * 2, [9.7, 7, 7, 10], 1.0).x.shape == (3, 13)
