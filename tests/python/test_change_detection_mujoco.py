"""The change detector against an independent truth: an hour of the payload-grasp flyer in
MuJoCo with no change raises at most one false alarm (the detector's design rate), and the
ten-parameter estimate stays consistent with the truth."""

import numpy as np
import pytest

from fimrs.scenario import load_scenario
from fimrs.sim import build_estimator


def test_an_hour_in_mujoco_without_change_raises_at_most_one_false_alarm():
    pytest.importorskip("mujoco")
    from fimrs.plant import MujocoPlant

    sc = load_scenario("payload-grasp")  # its detector: one false alarm per hour
    assert sc.estimator.detector is not None
    model = sc.build_model()
    dt = 1.0 / sc.estimator.rate_hz
    steps = round(3600.0 / dt)
    rng = np.random.default_rng(11)
    # smooth, persistently exciting body-frame thrust and torque at Astrobee's scale
    t = dt * np.arange(steps)[:, None]
    freq, phase = rng.uniform(0.02, 0.2, 6), rng.uniform(0, 2 * np.pi, 6)
    U = np.r_[np.full(3, 0.2), np.full(3, 0.02)] * np.sin(2 * np.pi * freq * t + phase)
    plant = MujocoPlant(model, np.asarray(sc.truth.theta), sc.truth.dt)
    x = plant.reset(sc.x0)
    L = np.linalg.cholesky(sc.Sigma)
    poses, Y = np.empty((steps, len(model.pose_indices))), np.empty((steps, len(model.measured)))
    for k, u in enumerate(U):
        poses[k] = x[model.pose_indices]
        x = plant.step(u, dt)
        Y[k] = x[model.measured] + L @ rng.standard_normal(len(model.measured))
    ukf = build_estimator(sc)
    ukf.batch_filter(U, poses, Y, dt)
    # the first minute is the filter's own learning transient from its CAD-level guess
    late = [e for e in ukf.events if e["update"] > 600]
    assert len(late) <= 1, ukf.events
    z = np.abs(ukf.theta - np.asarray(sc.truth.theta)) / ukf.theta_std
    assert z.max() < 3.0, z
