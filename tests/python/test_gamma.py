"""The γ schedules of fimrs.gamma."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import fimrs
from fimrs import gamma

E = np.array([3.0, 4.0])  # ‖e‖ = 5
P = np.diag([4.0, 1.0])


def test_paper_schedule_is_decay_plus_error_norm():
    g = gamma.paper(10.0)
    assert g(0.0, E, P) == pytest.approx(1.0 + 5.0)
    assert g(10.0, E, P) == pytest.approx(math.exp(-1.0) + 5.0)
    assert gamma.paper(10.0, scale=2.0)(10.0, E, P) == pytest.approx(2 * (math.exp(-1.0) + 5))
    assert g(1e6, np.zeros(2), P) == pytest.approx(0.0, abs=1e-12)


def test_constant_and_zero():
    assert gamma.constant(0.7)(5.0, E, P) == 0.7
    assert gamma.zero()(0.0, E, P) == 0.0


def test_covariance_schedule_shrinks_with_sigma():
    g = gamma.covariance(2.0, sigma0=[2.0, 1.0])
    assert g(0.0, E, P) == pytest.approx(2.0)  # σ = σ0
    assert g(0.0, E, P / 4) == pytest.approx(1.0)  # σ halved
    assert gamma.covariance(2.0, [2.0, 1.0], power=2)(0.0, E, P / 4) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="P_theta of size 2"):
        g(0.0, E, np.eye(3))


def test_schedules_print_compare_and_pickle():
    g = gamma.paper(20.0)
    assert g == gamma.paper(20.0) and g != gamma.paper(10.0)
    assert pickle.loads(pickle.dumps(g)) == g
    assert "tau=20.0" in repr(g)


def test_as_schedule_accepts_numbers_and_callables():
    assert gamma.as_schedule(1.5)(0.0, E, P) == 1.5

    def f(t, e, P_theta):
        return t

    assert gamma.as_schedule(f) is f


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: gamma.paper(0.0), "tau"),
        (lambda: gamma.paper(1.0, scale=-1.0), "scale"),
        (lambda: gamma.constant(-1.0), r"gamma: expected a finite number >= 0, got -1.0"),
        (lambda: gamma.constant(math.nan), r"gamma: expected a finite number >= 0, got nan"),
        (lambda: gamma.paper("10"), r"tau: expected a real number, got '10' \(str\)"),
        (lambda: gamma.paper(math.inf), r"tau: expected a finite number > 0"),
        (lambda: gamma.covariance(1.0, [0.0, 1.0]), "sigma0"),
        (lambda: gamma.covariance(1.0, [1.0], power=0.0), "power"),
        (lambda: gamma.as_schedule("x"), "callable"),
    ],
)
def test_bad_schedules_raise_value_error(make, match):
    with pytest.raises(fimrs.FimrsError, match=match):
        make()
