"""A pickled UKF continues bit for bit where the original stopped, for every model, with
its settings, counters, consistency monitor, change detector, events and replay log."""

import pickle

import numpy as np
import pytest

import fimrs
from fimrs._core import _restore_ukf

DT = 0.1


def planar_casadi_model():
    ca = pytest.importorskip("casadi")
    x, u, th = ca.SX.sym("x", 6), ca.SX.sym("u", 3), ca.SX.sym("th", 2)
    c, s = ca.cos(x[2]), ca.sin(x[2])
    xdot = ca.vertcat(
        x[3], x[4], x[5],
        (c * u[0] - s * u[1]) / th[0], (s * u[0] + c * u[1]) / th[0], u[2] / th[1],
    )  # fmt: skip
    return fimrs.CasadiModel(x, u, th, xdot, measured=[3, 4, 5], angles=[2], name="bodythrust")


MODELS = {
    "rigid-body": (lambda: fimrs.RigidBody6(), [9.7, 7.0, 7.0, 10.0]),
    "rigid-body-full": (
        lambda: fimrs.RigidBody6(inertia="full"),
        [9.7, 0.01, -0.02, 0.0, 7.0, 7.0, 10.0, 0.1, 0.0, -0.1],
    ),
    "planar": (lambda: fimrs.Planar3(), [9.7, 10.0]),
    "casadi": (planar_casadi_model, [9.7, 10.0]),
}


def data(model, theta, steps, seed):
    """Poses, inputs and noisy velocity measurements of a truth run."""
    rng = np.random.default_rng(seed)
    x = np.zeros(model.nx)
    if model.quaternion is not None:
        x[model.quaternion + 3] = 1.0
    U = 0.5 * np.sin(0.3 * np.arange(steps)[:, None] + rng.uniform(0, 6, model.nu))
    poses, Y = [], []
    for u in U:
        poses.append(x[model.pose_indices])
        x = model.step(x, u, theta, DT)
        Y.append(x[model.measured] + 2e-3 * rng.standard_normal(len(model.measured)))
    return U, np.array(poses), np.array(Y)


def run(ukf, U, poses, Y):
    out = []
    for u, p, y in zip(U, poses, Y, strict=True):
        ukf.predict(u, DT, p)
        out.append(ukf.update(y))
    return out


def state(ukf):
    """Everything a user can read of a filter."""
    return dict(
        x=ukf.x, P=ukf.P, x_filter=ukf.x_filter, P_filter=ukf.P_filter, Q=ukf.Q, R=ukf.R,
        nis=ukf.nis, log_likelihood=ukf.log_likelihood, gated=ukf.gated, n_gated=ukf.n_gated,
        n_projected=ukf.n_projected, n_updates=ukf.n_updates, n_reacquired=ukf.n_reacquired,
        gate=ukf.gate, reacquire=ukf.reacquire, nis_window=ukf.nis_window,
        consistency=ukf.consistency(), events=ukf.events, detector_state=ukf.detector_state,
        substeps=ukf.substeps, alpha=ukf.alpha,
    )  # fmt: skip


def assert_same(a, b):
    sa, sb = state(a), state(b)
    assert sa.keys() == sb.keys()
    for k in sa:
        np.testing.assert_equal(sa[k], sb[k], err_msg=k)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_an_unpickled_filter_continues_identically(name):
    make, theta = MODELS[name]
    model = make()
    U, poses, Y = data(model, np.asarray(theta), 60, seed=3)
    ntheta = len(theta)
    ukf = fimrs.UKF(
        model, 1.2 * np.asarray(theta) + 0.01, np.diag(np.full(ntheta, 0.5)),
        R=4e-6 * np.eye(len(model.measured)), gate=0.999, reacquire=5, nis_window=20,
        detector=fimrs.ChangeDetector(window=10, channels=2),
    )  # fmt: skip
    run(ukf, U[:30], poses[:30], Y[:30])
    ukf.R = 5e-6 * np.eye(len(model.measured))
    clone = pickle.loads(pickle.dumps(ukf))
    assert clone is not ukf and repr(clone.model) == repr(model)
    assert_same(ukf, clone)
    # the same future gives the same filter, bit for bit (the replay log and the
    # detector's channels came along)
    assert run(ukf, U[30:], poses[30:], Y[30:]) == run(clone, U[30:], poses[30:], Y[30:])
    assert_same(ukf, clone)
    # and the two are independent
    clone.inflate_parameters(4.0)
    assert not np.array_equal(clone.P_theta, ukf.P_theta)


def test_events_and_a_pending_holdoff_survive_pickling():
    """A filter that detected a mass jump keeps its events and detector state."""
    model = fimrs.RigidBody6()
    steps, jump = 500, 250
    U = 0.8 * np.sin(0.2 * np.arange(steps)[:, None] + np.arange(6))
    truth = np.array([9.7, 7.0, 7.0, 10.0])
    rng = np.random.default_rng(0)
    x = np.zeros(13)
    x[6] = 1.0
    poses, Y = [], []
    for k, u in enumerate(U):
        poses.append(x[model.pose_indices])
        th = truth if k < jump else truth * [1.5, 1.0, 1.0, 1.3]
        x = model.step(x, u, th, DT)
        Y.append(x[model.measured] + 2e-3 * rng.standard_normal(6))
    ukf = fimrs.UKF(
        model, truth, np.diag((0.1 * truth) ** 2), R=4e-6 * np.eye(6),
        detector=fimrs.ChangeDetector(),
    )  # fmt: skip
    run(ukf, U[:300], poses[:300], Y[:300])
    assert ukf.events, "the jump should have been detected"
    clone = pickle.loads(pickle.dumps(ukf))
    assert clone.events == ukf.events
    run(ukf, U[300:], poses[300:], Y[300:])
    run(clone, U[300:], poses[300:], Y[300:])
    assert_same(ukf, clone)


def test_bytes_that_are_not_a_filter_state_are_a_clear_error():
    model = fimrs.RigidBody6()
    with pytest.raises(fimrs.FimrsError, match="UKF state.*undecodable"):
        _restore_ukf(model, b"not a filter")


def test_a_state_restored_into_another_model_is_a_clear_error():
    ukf = fimrs.UKF(fimrs.RigidBody6(), [9.7, 7.0, 7.0, 10.0], np.eye(4), R=1e-4 * np.eye(6))
    _, (_, state_bytes) = ukf.__reduce__()
    with pytest.raises(fimrs.FimrsError, match="ny = 3, ntheta = 2"):
        _restore_ukf(fimrs.Planar3(), state_bytes)
