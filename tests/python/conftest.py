"""Shared fixtures: the paper's models, states and input sequences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import fimrs

THETA6 = np.array([9.7, 7.0, 7.0, 10.0])  # the paper's truth
THETA3 = np.array([9.7, 10.0])


def rb_state(seed: int = 0) -> np.ndarray:
    """A generic 6DoF state: off-origin, rotated, moving and tumbling."""
    rng = np.random.default_rng(seed)
    q = Rotation.from_rotvec(rng.normal(size=3) * 0.7).as_quat()
    return np.concatenate(
        [rng.normal(size=3), q, 0.1 * rng.normal(size=3), 0.2 * rng.normal(size=3)]
    )


def planar_state(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(size=3), 0.1 * rng.normal(size=3)])


@pytest.fixture(params=["inertial", "body"])
def rb6(request: pytest.FixtureRequest) -> fimrs.RigidBody6:
    return fimrs.RigidBody6(force_frame=request.param)


@pytest.fixture
def planar3() -> fimrs.Planar3:
    return fimrs.Planar3()


def inputs(model, n: int, seed: int = 1, scale: float = 0.3) -> np.ndarray:
    """A zero-mean, exciting input sequence of shape (n, nu)."""
    return scale * np.random.default_rng(seed).normal(size=(n, model.nu))


def case(model):
    """(x0, theta) for a model."""
    if isinstance(model, fimrs.RigidBody6):
        return rb_state(), THETA6
    return planar_state(), THETA3
