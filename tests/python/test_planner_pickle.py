"""A planner survives pickling (a node restart): the restored NMPC continues the plan."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import fimrs


def setup(**extra):
    kw = dict(
        horizon=20, dt=1.0, Q=np.ones(12), R=np.full(6, 0.01), u_min=-1.0, u_max=1.0,
        Sigma=np.diag(np.full(6, 0.005**2)), gamma=fimrs.gamma.paper(20.0),
        measurements_per_step=10.0, info_scale="nominal", **extra,
    )  # fmt: skip
    x = np.zeros(13)
    x[:3] = [1.0, -0.5, 0.5]
    x[3:7] = Rotation.from_rotvec([0.5, 0.5, 0.0]).as_quat()
    return kw, x


@pytest.mark.parametrize(
    ("mode", "extra"),
    [("rti", {}), ("sqp", {}), ("rti", {"du_max": 0.2}), ("rti", {"qp_backend": "python"})],
)
def test_a_restored_planner_continues_as_the_original(mode, extra):
    model = fimrs.RigidBody6()
    kw, x = setup(**extra)
    theta, P = np.array([12.0, 5.0, 5.0, 7.0]), np.diag(np.full(4, 4.0))
    nmpc = fimrs.NMPC(model, mode=mode, **kw)
    truth = np.array([9.7, 4.0, 4.2, 7.1])
    for t in range(3):
        plan = nmpc.solve(x, theta, P, t=float(t))
        x = model.step(x, plan.u0, truth, 1.0, substeps=10)
    restored = pickle.loads(pickle.dumps(nmpc))
    assert restored.groups and [g[1].tolist() for g in restored.groups] == [
        g[1].tolist() for g in nmpc.groups
    ]
    np.testing.assert_array_equal(restored.initial_guess(3.0), nmpc.initial_guess(3.0))
    a, b = nmpc.solve(x, theta, P, t=3.0), restored.solve(x, theta, P, t=3.0)
    assert a.status == b.status
    # fresh Clarabel solvers equilibrate on the new data: the same plan to the QP
    # tolerance. An RTI step is one QP whose objective falls from about 10 to 0.3 here:
    # its 1e-6 relative gap is about 1e-5 absolute, 3e-5 of the cost after the step, and
    # the inputs in the QP's flat directions agree to about the square root of that
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-3)
    assert b.cost == pytest.approx(a.cost, rel=3e-5)


def test_a_cold_planner_pickles_and_plans():
    kw, x = setup()
    nmpc = pickle.loads(pickle.dumps(fimrs.NMPC(fimrs.RigidBody6(), **kw)))
    plan = nmpc.solve(x, [12.0, 5.0, 5.0, 7.0], np.diag(np.full(4, 4.0)), t=0.0)
    assert plan.status in ("converged", "max_iter", "rti") and np.isfinite(plan.cost)
