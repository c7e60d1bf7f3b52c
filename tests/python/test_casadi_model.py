"""CasadiModel: a model written in casadi runs through every Rust kernel exactly as the
built-in models do.

The built-in models written as CasadiModels reproduce the built-ins' rollout derivatives,
Fisher information, information cost and gradient, UKF and NMPC; a model using every
operation of the tape matches casadi's own AD of the same RK4 step and central differences
of its information cost; bad models are clear errors; the model pickles as itself.
"""

from __future__ import annotations

import copy
import pickle
import re

import casadi as ca
import numpy as np
import pytest

import fimrs
from conftest import inputs, planar_state, rb_state
from fimrs.casadi_model import CasadiModel
from fimrs.casadi_models import casadi_dynamics, casadi_rk4_step
from fimrs.tape import _op_names

THETA6 = np.array([9.7, 7.0, 7.0, 10.0])
THETA3 = np.array([9.7, 10.0])


def twin(builtin) -> CasadiModel:
    """The built-in model written as a CasadiModel (its casadi twin's expression)."""
    f = casadi_dynamics(builtin)
    x = ca.SX.sym("x", builtin.nx)
    u = ca.SX.sym("u", builtin.nu)
    th = ca.SX.sym("theta", builtin.ntheta)
    return CasadiModel(
        x,
        u,
        th,
        f(x, u, th),
        measured=builtin.measured,
        quaternion=builtin.quaternion,
        angles=builtin.angles,
        positions=builtin.positions,
        positive=builtin.positive,
        constraints=builtin.constraints,
        name=f"{builtin.name}Casadi",
        state_names=builtin.state_names,
        input_names=builtin.input_names,
        param_names=builtin.param_names,
    )


BUILTINS = {
    "RigidBody6-inertial": lambda: fimrs.RigidBody6(),
    "RigidBody6-body": lambda: fimrs.RigidBody6(force_frame="body"),
    "Planar3": lambda: fimrs.Planar3(),
}


@pytest.fixture(params=list(BUILTINS), scope="module")
def pair(request):
    builtin = BUILTINS[request.param]()
    if builtin.quaternion is not None:
        x0, theta, sigma = rb_state(3), THETA6, 1e-4 * np.eye(6)
    else:
        x0, theta, sigma = planar_state(3), THETA3, 1e-4 * np.eye(3)
    return builtin, twin(builtin), x0, theta, sigma


def close(a, b, rtol=1e-12):
    """Equal to ``rtol`` relative to the size of the reference array."""
    a, b = np.asarray(a), np.asarray(b)
    scale = max(float(np.max(np.abs(b))), 1e-300)
    np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale)


# ---------------------------------------------------------------------------- (a) twins


def test_a_twin_describes_itself_as_the_built_in(pair):
    builtin, model, *_ = pair
    assert isinstance(model, fimrs._core.TapeModel) and fimrs.models.is_model(model)
    for attr in ("nx", "nu", "ntheta", "quaternion"):
        assert getattr(model, attr) == getattr(builtin, attr), attr
    for attr in ("measured", "pose_indices", "angles", "positions", "positive"):
        assert list(getattr(model, attr)) == list(getattr(builtin, attr)), attr
    for attr in ("state_names", "input_names", "param_names"):
        assert list(getattr(model, attr)) == list(getattr(builtin, attr)), attr
    assert [(n, list(a)) for n, a in model.constraints] == [
        (n, list(a)) for n, a in builtin.constraints
    ]
    assert model.tape.sizes == (builtin.nx, builtin.nu, builtin.ntheta)
    assert isinstance(model.function, ca.Function)


def test_a_twin_integrates_and_differentiates_as_the_built_in(pair):
    builtin, model, x0, theta, _ = pair
    U = inputs(builtin, 25, seed=4)
    u0 = U[0]
    close(model.f(x0, u0, theta), builtin.f(x0, u0, theta))
    close(model.step(x0, u0, theta, 0.3, 3), builtin.step(x0, u0, theta, 0.3, 3))
    close(model.propagate(x0, U, theta, 0.5, 2), builtin.propagate(x0, U, theta, 0.5, 2))
    ours, theirs = model.rollout(x0, U, theta, 0.5, 2), builtin.rollout(x0, U, theta, 0.5, 2)
    for attr in ("x", "A", "B", "theta_jac", "phi"):
        close(getattr(ours, attr), getattr(theirs, attr))


@pytest.mark.parametrize("criterion", ["A", "D", "E"])
@pytest.mark.parametrize("accumulate", ["sum", "terminal"])
def test_a_twin_has_the_built_ins_information_and_its_gradient(pair, criterion, accumulate):
    builtin, model, x0, theta, sigma = pair
    U = inputs(builtin, 20, seed=6)
    prior = np.diag(1.0 / (0.3 * theta) ** 2)
    ours, theirs = model.rollout(x0, U, theta, 0.5), builtin.rollout(x0, U, theta, 0.5)
    close(
        fimrs.fisher_information(ours, sigma, prior, weights=5.0),
        fimrs.fisher_information(theirs, sigma, prior, weights=5.0),
    )
    kw = dict(criterion=criterion, accumulate=accumulate, weights=5.0, scale=theta)
    v1, g1 = fimrs.info_cost(model, x0, U, theta, 0.5, sigma, prior, **kw)
    v2, g2 = fimrs.info_cost(builtin, x0, U, theta, 0.5, sigma, prior, **kw)
    close(v1, v2)
    close(g1, g2)
    gn1 = fimrs.info_gauss_newton(model, x0, U, theta, 0.5, sigma, prior, weights=5.0)
    gn2 = fimrs.info_gauss_newton(builtin, x0, U, theta, 0.5, sigma, prior, weights=5.0)
    for a, b in zip(gn1, gn2, strict=True):
        close(a, b)


def _measurements(model, theta, U, dt, sigma_y, seed):
    rng = np.random.default_rng(seed)
    x = np.zeros(model.nx)
    if model.quaternion is not None:
        x[model.quaternion + 3] = 1.0
    poses, Y = [], []
    for u in U:
        poses.append(x[list(model.pose_indices)])
        x = model.step(x, u, theta, dt)
        Y.append(x[list(model.measured)] + sigma_y * rng.standard_normal(len(model.measured)))
    return np.array(poses), np.array(Y)


def test_a_twin_filters_as_the_built_in(pair):
    builtin, model, _, theta, _ = pair
    U = inputs(builtin, 300, seed=8, scale=0.5)
    poses, Y = _measurements(builtin, theta, U, 0.1, 0.005, seed=9)
    theta0 = 1.25 * theta
    hists = []
    for m in (model, builtin):
        ukf = fimrs.UKF(m, theta0, np.diag((0.4 * theta0) ** 2), R=0.005**2 * np.eye(len(Y[0])))
        hists.append(ukf.batch_filter(U, poses, Y, 0.1))
    ours, theirs = hists
    # 300 nonlinear updates amplify the last-bit differences of f a little
    for attr in ("x", "P", "nis"):
        close(getattr(ours, attr), getattr(theirs, attr), rtol=1e-8)
    assert np.array_equal(ours.accepted, theirs.accepted)
    # and they learned something (the comparison is not between two idle filters)
    assert np.all(ours.theta_std[-1] < 0.5 * ours.theta_std[0])


def test_a_twin_plans_as_the_built_in(pair):
    builtin, model, x0, theta, sigma = pair
    ne = fimrs.models.error_dim(builtin)
    kw = dict(
        horizon=15,
        dt=1.0,
        Q=np.ones(ne),
        R=np.full(builtin.nu, 0.01),
        u_min=-1.0,
        u_max=1.0,
        Sigma=sigma,
        gamma=1.0,
        measurements_per_step=10.0,
        info_scale="nominal",
        mode="sqp",
    )
    P = np.diag((0.3 * theta) ** 2)
    plans = [fimrs.NMPC(m, **kw).solve(x0, theta, P, t=0.0) for m in (model, builtin)]
    ours, theirs = plans
    assert ours.status == theirs.status and ours.iterations == theirs.iterations
    close(ours.u, theirs.u, rtol=1e-7)
    close(ours.x, theirs.x, rtol=1e-7)
    np.testing.assert_allclose(ours.cost, theirs.cost, rtol=1e-9)


# ---------------------------------------------------------------------------- (b) every op


def every_op_model() -> tuple[CasadiModel, ca.Function]:
    """A model whose dynamics use every operation of the tape (smooth near the points)."""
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
        ca.fabs(a - 3) + ca.sign(b) * c + ca.floor(0.01 * a + 2.5) + ca.ceil(0.01 * b + 0.2),
        ca.fmin(a, p[0]) + ca.fmax(b, u[0]) + ca.hypot(c, d),
        ca.atan2(c, d) + ca.atan2(-c, d) + ca.atan2(d, -c),
        ca.power(p[1], 1.7) + ca.power(a, 3) + ca.power(p[2], u[1]) + ca.constpow(d, 2),
        ca.if_else(a > 0.2, b * c, 0.0) + ca.copysign(a, -1.0) * (a < b) + (a <= b) * d,
        ca.logic_and(a > 0, b > 0) * u[0] + ca.logic_or(a < 0, b < 0) + ca.logic_not(a < 0),
        (a == 7.0) * b + (a != 7.0) * c,
        -u[0] * u[1] / (1 + p[1] ** 2) - ca.fabs(c) * p[2],
    ]
    # mix the terms into four bounded derivatives
    w = np.random.default_rng(11).uniform(-0.1, 0.1, size=(4, len(terms)))
    xdot = ca.mtimes(ca.DM(w), ca.vertcat(*terms))
    xdot = ca.vertcat(xdot[0] * p[0], xdot[1] + u[0] * p[2], xdot[2], xdot[3] + u[1] * p[1])
    model = CasadiModel(x, u, p, xdot, measured=[2, 3], positions=[0, 1], name="EveryOp")
    return model, casadi_rk4_step(model, 0.1, 2)


X0 = np.array([0.7, 1.1, 0.4, -0.8])
THETA_E = np.array([1.5, 0.4, 2.2])


def _supported_ops() -> set[str]:
    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p")
    with pytest.raises(fimrs.FimrsError, match="OP_ERF") as exc:
        CasadiModel(x, u, p, ca.erf(x) + u * p, measured=[0])
    listed = re.search(r"supports \((.*?)\)", str(exc.value)).group(1)
    return set(listed.split(", "))


def test_the_every_op_model_uses_every_supported_operation():
    model, _ = every_op_model()
    f = model.function
    names = _op_names(ca)
    used = {names[f.instruction_id(k)] for k in range(f.n_instructions())}
    missing = _supported_ops() - used - {"ASSIGN"}
    assert not missing, missing


def test_every_op_rollout_matches_casadis_ad_of_the_rk4_step():
    model, step = every_op_model()
    x, u, p = (ca.SX.sym(n, k) for n, k in (("x", 4), ("u", 2), ("p", 3)))
    y = step(x, u, p)
    jac = ca.Function("J", [x, u, p], [ca.jacobian(y, x), ca.jacobian(y, u), ca.jacobian(y, p)])
    U = 0.4 * np.random.default_rng(2).standard_normal((12, 2))
    r = model.rollout(X0, U, THETA_E, 0.1, 2)
    for k in range(len(U)):
        xk = r.x[k]
        np.testing.assert_allclose(
            r.x[k + 1], np.ravel(np.array(step(xk, U[k], THETA_E))), atol=1e-13
        )
        A, B, T = (np.array(m) for m in jac(xk, U[k], THETA_E))
        for ours, theirs in ((r.A[k], A), (r.B[k], B), (r.theta_jac[k], T)):
            assert np.max(np.abs(ours - theirs)) < 1e-10


def test_every_op_information_gradient_matches_central_differences():
    model, _ = every_op_model()
    U = 0.4 * np.random.default_rng(3).standard_normal((10, 2))
    sigma, prior = 1e-2 * np.eye(2), np.eye(3)

    def cost(U):
        return fimrs.info_cost(model, X0, U, THETA_E, 0.1, sigma, prior, substeps=2)[0]

    value, grad = fimrs.info_cost(model, X0, U, THETA_E, 0.1, sigma, prior, substeps=2)
    assert np.isfinite(value)
    h = 1e-6
    fd = np.zeros_like(U)
    for idx in np.ndindex(U.shape):
        e = np.zeros_like(U)
        e[idx] = h
        fd[idx] = (cost(U + e) - cost(U - e)) / (2 * h)
    assert np.max(np.abs(grad - fd)) < 1e-5 * max(1.0, np.max(np.abs(fd)))


# ---------------------------------------------------------------------------- (c) errors


def _syms():
    return ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p")


def test_an_unsupported_operation_is_named():
    x, u, p = _syms()
    with pytest.raises(fimrs.FimrsError, match=r"got OP_ERF"):
        CasadiModel(x, u, p, ca.vertcat(x[1], ca.erf(x[0]) + u * p), measured=[1])


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda x, u, p: (ca.SX.sym("X", 2, 2), u, p, x), r"x: expected a column vector"),
        (lambda x, u, p: (x.T, u, p, x), r"x: expected a column vector of shape \(n, 1\)"),
        (lambda x, u, p: (ca.MX.sym("x", 2), u, p, x), r"x: expected a casadi SX column"),
        (lambda x, u, p: ([1.0, 2.0], u, p, x), r"x: expected a casadi SX .*got list"),
        (lambda x, u, p: (2 * x, u, p, x), r"x: expected purely symbolic entries"),
        (lambda x, u, p: (x, u + 1, p, x), r"u: expected purely symbolic entries"),
        (lambda x, u, p: (x, u, ca.vertcat(p, p), x), r"theta\[1\] \(p\): .*once.*theta\[0\]"),
        (lambda x, u, p: (x, x[0], p, x), r"u\[0\] \(x_0\): .*the symbol of x\[0\]"),
        (lambda x, u, p: (x, u, p, x[0]), r"xdot: expected shape \(2, 1\)"),
        (lambda x, u, p: (x, u, p, ca.vertcat(x, u)), r"xdot: expected shape \(2, 1\)"),
        (lambda x, u, p: (x, u, p, "x"), r"xdot: expected a casadi SX expression"),
        (
            lambda x, u, p: (x, u, p, ca.vertcat(x[1], ca.SX.sym("k") * ca.SX.sym("c"))),
            r"xdot: expected an expression of x, u and theta only, got the free symbols k, c",
        ),
        (
            lambda x, u, p: (ca.SX.sym("x", 33), u, p, ca.SX.zeros(33)),
            r"x: expected at most 32 elements, got 33",
        ),
        (
            lambda x, u, p: (x, u, ca.SX.sym("p", 17), x),
            r"theta: expected at most 16 elements, got 17",
        ),
    ],
)
def test_bad_symbols_and_expressions_are_clear_errors(build, match):
    x, u, p, xdot = build(*_syms())
    with pytest.raises(fimrs.FimrsError, match=match):
        CasadiModel(x, u, p, xdot, measured=[1])


def test_too_many_derivative_directions_is_a_clear_error():
    x, u, p = ca.SX.sym("x", 32), ca.SX.sym("u", 20), ca.SX.sym("p", 16)
    xdot = ca.vertcat(x[1:], ca.sum1(x) + ca.sum1(u) * ca.sum1(p))
    with pytest.raises(fimrs.FimrsError, match=r"at most 64 derivative directions.*32 \+ 20 \+ 16"):
        CasadiModel(x, u, p, xdot, measured=[31])
    # the states xdot does not depend on do not count: 7 + 20 + 16
    xdot = ca.vertcat(x[1:8], ca.SX.zeros(24), ca.sum1(u) * ca.sum1(p))
    model = CasadiModel(x, u, p, xdot, measured=[31])
    assert model.nx == 32


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(measured=[2]), r"measured\[0\]: expected an index in \[0, 2\)"),
        (dict(measured=[1, 1]), r"measured: expected distinct indices, got 1 more than once"),
        (dict(measured=[]), r"measured: expected at least one measured state"),
        (dict(measured=[1.0]), r"measured\[0\]: expected an index"),
        (dict(measured=[1], angles=[1]), r"angles: expected states that are not also measured"),
        (
            dict(measured=[1], positions=[0], angles=[0]),
            r"angles: .*not also positions|positions: .*not also angles",
        ),
        (dict(measured=[1], positions=[-1]), r"positions\[0\]: expected an index in \[0, 2\)"),
        (dict(measured=[1], quaternion=0), r"quaternion: expected an index in \[0, -1\)"),
        (dict(measured=[1], positive=[1]), r"positive\[0\]: expected an index in \[0, 1\)"),
        (dict(measured=[1], positive=[0, 0]), r"positive: expected distinct indices"),
        (
            dict(measured=[1], constraints=[("c", [1.0, 2.0])]),
            r"constraints\[0\] \(c\): expected 1 coefficients, got 2",
        ),
        (dict(measured=[1], constraints=[[1.0]]), r"constraints\[0\]: expected a pair"),
        (dict(measured=[1], state_names=["a"]), r"state_names: expected 2 strings"),
        (dict(measured=[1], name=""), r"name: expected a non-empty string"),
    ],
)
def test_bad_index_lists_are_clear_errors(kw, match):
    x, u, p = _syms()
    with pytest.raises(fimrs.FimrsError, match=match):
        CasadiModel(x, u, p, ca.vertcat(x[1], u * p), **kw)


def test_a_quaternion_block_is_checked():
    x, u, p = ca.SX.sym("x", 7), ca.SX.sym("u"), ca.SX.sym("p")
    xdot = ca.vertcat(x[1:], u * p)
    with pytest.raises(fimrs.FimrsError, match=r"quaternion: expected an index in \[0, 4\)"):
        CasadiModel(x, u, p, xdot, measured=[0], quaternion=4)
    with pytest.raises(
        fimrs.FimrsError, match=r"quaternion: expected states that are not also measured"
    ):
        CasadiModel(x, u, p, xdot, measured=[0], quaternion=0)
    assert CasadiModel(x, u, p, xdot, measured=[0], quaternion=3).quaternion == 3


def test_a_nan_producing_expression_is_an_error_not_nan():
    x, u, p = _syms()
    model = CasadiModel(x, u, p, ca.vertcat(x[1], ca.sqrt(-1 - x[0] ** 2) + u * p), measured=[1])
    with pytest.raises(fimrs.FimrsError):
        model.f([0.0, 0.0], [1.0], [1.0])
    with pytest.raises(fimrs.FimrsError):
        model.step([0.0, 0.0], [1.0], [1.0], 0.1)
    with pytest.raises(fimrs.FimrsError):
        model.rollout([0.0, 0.0], [[1.0]] * 3, [1.0], 0.1)


def test_names_default_to_the_casadi_symbols_and_can_be_given():
    x = ca.vertcat(ca.SX.sym("pos"), ca.SX.sym("vel"))
    u, p = ca.SX.sym("force"), ca.SX.sym("theta", 1)
    model = CasadiModel(x, u, p, ca.vertcat(x[1], u / p), measured=[1], positions=[0])
    assert model.state_names == ["pos", "vel"] and model.input_names == ["force"]
    assert model.param_names == ["theta"] and list(model.positive) == [0]
    named = CasadiModel(
        x, u, p, ca.vertcat(x[1], u / p), measured=[1], param_names=["m"], name="Cart"
    )
    assert named.param_names == ["m"] and named.name == "Cart"
    assert repr(named) == "CasadiModel(name='Cart', nx=2, nu=1, ntheta=1, measured=[1])"
    # a constant derivative of a state is fine (a dense output)
    still = CasadiModel(x, u, p, ca.vertcat(0.0, u / p), measured=[1])
    assert np.array_equal(still.f([1.0, 2.0], [3.0], [1.5]), [0.0, 2.0])


def test_the_function_is_read_only_and_feeds_the_ipopt_reference():
    model = twin(fimrs.Planar3())
    with pytest.raises(AttributeError):
        model.function = None
    assert casadi_dynamics(model) is model.function
    f = model.function
    assert f.name_in() == ["x", "u", "theta"] and f.name_out() == ["xdot"]


# ---------------------------------------------------------------------------- (d) pickling


class Tagged(CasadiModel):
    """A subclass with its own attribute (pickles as itself, attribute included)."""


def _planar_com():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "planar_com" / "robot.py"
    spec = importlib.util.spec_from_file_location("_planar_com_robot", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.make_model()


@pytest.mark.parametrize("make", [lambda: twin(fimrs.RigidBody6(force_frame="body")), _planar_com])
def test_a_casadi_model_pickles_as_itself(make):
    model = make()
    for again in (pickle.loads(pickle.dumps(model)), copy.deepcopy(model), copy.copy(model)):
        assert type(again) is CasadiModel
        assert isinstance(again.function, ca.Function)
        for attr in (
            "nx",
            "nu",
            "ntheta",
            "name",
            "state_names",
            "input_names",
            "param_names",
            "measured",
            "pose_indices",
            "quaternion",
            "angles",
            "positions",
            "positive",
        ):
            assert getattr(again, attr) == getattr(model, attr), attr
        assert [(n, list(a)) for n, a in again.constraints] == [
            (n, list(a)) for n, a in model.constraints
        ]
        rng = np.random.default_rng(0)
        x = rb_state(1) if model.quaternion is not None else rng.normal(size=model.nx)
        u, th = rng.normal(size=model.nu), np.abs(rng.normal(size=model.ntheta)) + 1
        assert np.array_equal(again.f(x, u, th), model.f(x, u, th))
        assert np.array_equal(
            np.array(again.function(x, u, th)), np.array(model.function(x, u, th))
        )


def test_a_subclass_pickles_as_itself_with_its_attributes():
    x, u, p = _syms()
    model = Tagged(x, u, p, ca.vertcat(x[1], u * p), measured=[1], name="Tagged")
    model.note = "hello"
    again = pickle.loads(pickle.dumps(model))
    assert type(again) is Tagged and again.note == "hello" and again.name == "Tagged"
    assert np.array_equal(again.f([1.0, 2.0], [3.0], [4.0]), [2.0, 12.0])
