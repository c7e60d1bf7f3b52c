"""The Rust tape of a casadi SX function against casadi itself: values, forward Jacobians
(casadi's AD) and the reverse sweep (the tape's own forward Jacobian, transposed)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import fimrs
from fimrs.tape import from_casadi


def every_function():
    """An expression using every operation the tape supports, on a point where each is
    smooth (branches of fmin/fmax/fabs/sign chosen away from their kinks)."""
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    p = ca.SX.sym("p", 3)
    a, b, c, d = x[0], x[1], x[2], x[3]
    terms = [
        ca.sin(a) * ca.cos(b) + ca.tan(0.3 * c),
        ca.exp(0.5 * a) - ca.log(p[0]) + ca.log1p(p[1]) + ca.expm1(0.2 * d),
        ca.sqrt(p[2]) * a**2 + 2 * b + 1 / p[0],
        ca.sinh(0.4 * a) + ca.cosh(0.3 * b) + ca.tanh(u[0]),
        ca.asin(0.5 * ca.tanh(c)) + ca.acos(0.4 * ca.tanh(d)) + ca.atan(u[1]),
        ca.asinh(a) + ca.acosh(2 + b**2) + ca.atanh(0.5 * ca.tanh(c)),
        ca.fabs(a - 3) + ca.sign(b) * c + ca.floor(2.5) + ca.ceil(0.2),
        ca.fmin(a, p[0]) + ca.fmax(b, u[0]) + ca.hypot(c, d),
        ca.atan2(c, d) + ca.atan2(-c, d) + ca.atan2(d, -c),
        ca.power(p[1], 1.7) + ca.power(a, 3) + ca.power(p[2], u[1]) + ca.constpow(d, 2),
        ca.if_else(a > 0.2, b * c, 0.0) + ca.copysign(a, -1.0) * (a < b) + (a <= b) * d,
        ca.logic_and(a > 0, b > 0) * u[0] + ca.logic_or(a < 0, b < 0) + ca.logic_not(a < 0),
        -u[0] * u[1] / (1 + p[1] ** 2) - ca.fabs(c) * p[2],
    ]
    y = ca.vertcat(*terms)
    return ca.Function("f", [x, u, p], [ca.densify(y)]), x, u, p, y


POINTS = [
    (np.array([0.7, 1.1, 0.4, -0.8]), np.array([0.3, -0.6]), np.array([1.5, 0.4, 2.2])),
    (np.array([0.45, 2.0, -0.9, 0.6]), np.array([-1.2, 0.5]), np.array([0.3, 1.7, 0.8])),
]


@pytest.fixture(scope="module")
def setup():
    f, x, u, p, y = every_function()
    jac = ca.Function("J", [x, u, p], [ca.jacobian(y, x), ca.jacobian(y, u), ca.jacobian(y, p)])
    return f, jac, from_casadi(f)


@pytest.mark.parametrize("point", range(len(POINTS)))
def test_values_match_casadi(setup, point):
    f, _, tape = setup
    x, u, p = POINTS[point]
    np.testing.assert_allclose(tape.eval(x, u, p), np.ravel(f(x, u, p)), rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("point", range(len(POINTS)))
def test_forward_jacobians_match_casadis_ad(setup, point):
    _, jac, tape = setup
    x, u, p = POINTS[point]
    for ours, theirs in zip(tape.jacobian(x, u, p), jac(x, u, p), strict=True):
        np.testing.assert_allclose(ours, np.array(theirs), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("point", range(len(POINTS)))
def test_the_reverse_sweep_is_the_transposed_forward_jacobian(setup, point):
    _, _, tape = setup
    x, u, p = POINTS[point]
    lam = np.random.default_rng(point).standard_normal(tape.n_out)
    for g, J in zip(tape.vjp(x, u, p, lam), tape.jacobian(x, u, p), strict=True):
        np.testing.assert_allclose(g, lam @ J, rtol=1e-12, atol=1e-12)


def test_the_tape_reports_its_shape(setup):
    f, _, tape = setup
    assert tape.sizes == (4, 2, 3) and tape.n_out == 13 and len(tape) > 50
    assert "Tape(nx=4" in repr(tape)


def test_unsupported_operations_and_shapes_are_clear_errors():
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p")
    f = ca.Function("f", [x, u, p], [ca.erf(x[0]) + u * p])
    with pytest.raises(fimrs.FimrsError, match=r"OP_ERF"):
        from_casadi(f)
    with pytest.raises(fimrs.FimrsError, match=r"3 inputs \(x, u, theta\)"):
        from_casadi(ca.Function("g", [x, u], [x]))
    with pytest.raises(fimrs.FimrsError, match=r"a dense column vector"):
        from_casadi(ca.Function("h", [ca.SX.sym("X", 2, 2), u, p], [u]))
    with pytest.raises(fimrs.FimrsError, match=r"a casadi SX Function"):
        from_casadi(lambda x: x)
    mx = ca.MX.sym("x", 2)
    with pytest.raises(fimrs.FimrsError, match=r"a casadi SX Function"):
        from_casadi(ca.Function("m", [mx, ca.MX.sym("u"), ca.MX.sym("p")], [mx]))
    tape = from_casadi(ca.Function("k", [x, u, p], [ca.vertcat(x[1], u * p)]))
    with pytest.raises(fimrs.FimrsError, match=r"x: expected shape \(2,\)"):
        tape.eval([1.0], [0.0], [1.0])
