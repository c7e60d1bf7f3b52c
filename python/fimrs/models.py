"""The model description every part of fimrs reads, and the registry of built-in models.

A model object (:class:`fimrs.RigidBody6`, :class:`fimrs.Planar3`, and later user-defined
models) describes itself with the attributes of :class:`ModelDescription`: its
dimensions and names, which states are measured, where a unit quaternion sits in the
state, which states are angles and which are positions, and which parameter vectors are
physical. The planner, the error state, the scenarios, the metrics and the plots read
only these attributes; this module is the one place that names the built-in models.

Conventions derived from the description (see :func:`linear_velocities`,
:func:`force_inputs`): the measured states are the velocities, one linear velocity per
position axis first, then the angular velocities; likewise the inputs are one force per
position axis first, then the torques.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from fimrs._core import Planar3, RigidBody6

__all__ = [
    "ModelDescription",
    "BUILTIN_MODELS",
    "MODEL_KINDS",
    "build_model",
    "describe",
    "model_options",
    "is_model",
    "error_dim",
    "linear_velocities",
    "angular_velocities",
    "force_inputs",
    "torque_inputs",
    "nonphysical",
]


@runtime_checkable
class ModelDescription(Protocol):
    """What fimrs reads of a model (the Rust models and user-defined models alike)."""

    nx: int
    nu: int
    ntheta: int
    state_names: list[str]
    input_names: list[str]
    param_names: list[str]
    name: str
    measured: list[int]
    pose_indices: list[int]
    quaternion: int | None
    angles: list[int]
    positions: list[int]
    positive: list[int]
    constraints: list[tuple[str, list[float]]]


#: The built-in models: kind name -> (constructor, names of its keyword options).
BUILTIN_MODELS: dict[str, tuple[Callable[..., Any], tuple[str, ...]]] = {
    "RigidBody6": (RigidBody6, ("force_frame", "inertia")),
    "Planar3": (Planar3, ()),
}
#: Names of the built-in models (the ``[model] kind`` of a scenario).
MODEL_KINDS = tuple(BUILTIN_MODELS)
#: How a violated constraint of a built-in model is described in error messages.
_CONSTRAINT_TEXT = {"RigidBody6": "principal inertias of a rigid body"}
_ATTRIBUTES = (
    "nx",
    "nu",
    "ntheta",
    "state_names",
    "input_names",
    "param_names",
    "measured",
    "quaternion",
    "angles",
    "positions",
    "positive",
    "constraints",
)


def model_options(kind: str) -> tuple[str, ...]:
    """Names of the keyword options the built-in model ``kind`` accepts."""
    return BUILTIN_MODELS[kind][1]


def build_model(kind: str, **options: Any) -> Any:
    """A fresh built-in model ``kind`` with the options it accepts (others are ignored)."""
    ctor, names = BUILTIN_MODELS[kind]
    return ctor(**{k: v for k, v in options.items() if k in names})


@functools.cache
def _described(kind: str, options: tuple[tuple[str, Any], ...]) -> Any:
    return build_model(kind, **dict(options))


def describe(kind: str, **options: Any) -> Any:
    """A shared (cached) instance of a built-in model, for reading its description."""
    names = model_options(kind)
    return _described(kind, tuple(sorted((k, v) for k, v in options.items() if k in names)))


def is_model(obj: Any) -> bool:
    """Whether ``obj`` carries the attributes of :class:`ModelDescription`."""
    return all(hasattr(obj, a) for a in _ATTRIBUTES)


def error_dim(model: ModelDescription) -> int:
    """Dimension of the goal error and of the error state: ``nx`` less one for a quaternion
    (its three tangent components replace the four)."""
    return model.nx - (0 if model.quaternion is None else 1)


def linear_velocities(model: ModelDescription) -> np.ndarray:
    """State indices of the linear velocities: the first ``len(positions)`` measured ones."""
    return np.asarray(model.measured[: len(model.positions)], dtype=int)


def angular_velocities(model: ModelDescription) -> np.ndarray:
    """State indices of the angular velocities: the measured states after the linear ones."""
    return np.asarray(model.measured[len(model.positions) :], dtype=int)


def force_inputs(model: ModelDescription) -> np.ndarray:
    """Input indices of the forces: the first ``len(positions)`` inputs."""
    return np.arange(min(len(model.positions), model.nu))


def torque_inputs(model: ModelDescription) -> np.ndarray:
    """Input indices of the torques: the inputs after the forces."""
    return np.arange(min(len(model.positions), model.nu), model.nu)


def _fmt_side(terms: Sequence[tuple[float, float]]) -> str:
    parts = [f"{v:g}" if c == 1.0 else f"{c:g}·{v:g}" for c, v in terms]
    return " + ".join(parts) if parts else "0"


def nonphysical(model: ModelDescription, theta: Sequence[float]) -> str | None:
    """Why ``theta`` is not a physical parameter vector of ``model``, or None if it is.

    Every entry must be finite, the entries in ``model.positive`` positive, and every
    constraint ``(name, a)`` of ``model.constraints`` must hold: ``a @ theta >= 0``
    (compared as the sum of the positive terms against the sum of the negative ones).
    A model with a ``physical_violation`` method (the fimrs models) is asked last, for
    what its description cannot state (``RigidBody6(inertia="full")``: an inertia
    tensor that is positive definite with eigenvalues satisfying the triangle
    inequalities).
    """
    th = [float(v) for v in theta]
    if not all(math.isfinite(v) for v in th) or any(th[i] <= 0 for i in model.positive):
        return "positive numbers"
    for name, a in model.constraints:
        pos = [(c, th[i]) for i, c in enumerate(a) if c > 0]
        neg = [(-c, th[i]) for i, c in enumerate(a) if c < 0]
        lhs, rhs = sum(c * v for c, v in pos), sum(c * v for c, v in neg)
        if lhs < rhs:
            what = _CONSTRAINT_TEXT.get(model.name, "physical parameters")
            return f"{what} ({name}: {_fmt_side(pos)} < {_fmt_side(neg)})"
    check = getattr(model, "physical_violation", None)
    return check(th) if callable(check) else None
