"""The simulated robot of a closed loop: a :class:`Plant` the loop steps with held inputs.

* :class:`ModelPlant` integrates the scenario's own model with the true θ by RK4 (the
  truth of every run so far);
* :class:`MujocoPlant` simulates the same rigid body in MuJoCo, an independent physics
  engine: a check that the planner and the estimator do not only work against their own
  equations. It needs the optional ``mujoco`` package (``pip install "fimrs[mujoco]"``).

Both take the truth's parameters in the scenario model's layout: 10 entries are the full
layout ``[m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` of :mod:`fimrs.inertia`, 4 the
principal ``[m, Ixx, Iyy, Izz]`` (centre of mass at the origin, principal axes along the
body axes) and 2 the planar ``[m, Izz]``. A :class:`Payload` grasped during the run joins
the robot rigidly (:meth:`Plant.grasp`), and the plant's :attr:`Plant.theta` is then the
union's parameters (:func:`fimrs.inertia.combine`) in the same layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from fimrs import inertia
from fimrs.errors import fail

if TYPE_CHECKING:
    from fimrs.mujoco_plant import MujocoPlant

__all__ = [
    "Plant",
    "Payload",
    "ModelPlant",
    "MujocoPlant",
    "grasped_theta",
    "is_rigid_body",
    "substeps",
]

#: Indices of each supported parameter layout in the full layout, by its length.
_LAYOUTS: dict[int, tuple[int, ...]] = {
    inertia.NFULL: tuple(range(inertia.NFULL)),
    inertia.NPRINCIPAL: (0, 4, 5, 6),
    2: (0, 6),
}
_LAYOUT_NAMES = {10: "full", 4: "principal [m, Ixx, Iyy, Izz]", 2: "planar [m, Izz]"}


@runtime_checkable
class Plant(Protocol):
    """What the closed loop needs from the simulated robot.

    The state is in the scenario model's layout; for a rigid body ``[r, q (x, y, z, w), v,
    ω]`` with ``v`` the world-frame velocity of the body origin ``O`` and ``ω`` the body
    rate.
    """

    @property
    def x(self) -> np.ndarray:
        """The current state."""
        ...

    @property
    def theta(self) -> np.ndarray:
        """The truth's current parameters, in the scenario model's layout."""
        ...

    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Start over from ``x0`` with the initial parameters; returns the state."""
        ...

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Advance the truth by ``dt`` with ``u`` held; returns the new state."""
        ...

    def grasp(self, payload: Payload) -> None:
        """Join ``payload`` rigidly to the robot from now on."""
        ...


@dataclass(frozen=True)
class Payload:
    """A rigid payload the robot grasps.

    Attributes
    ----------
    mass : float
        kg, positive.
    com : tuple of float
        The payload's centre of mass in the robot's body frame, relative to the body origin
        ``O`` (m): where it sits once grasped.
    inertia : tuple of float
        Its inertia tensor about its own centre of mass in the robot's body axes, as the six
        entries ``(xx, yy, zz, xy, xz, yz)`` (kg m²); a 3x3 matrix is accepted on input.
    name : str
        A label (the MuJoCo body's name).
    """

    mass: float
    com: tuple[float, ...]
    inertia: tuple[float, ...]
    name: str = "payload"

    def __post_init__(self) -> None:
        m = inertia.check_mass(self.mass, "Payload.mass")
        com = inertia.as_finite(self.com, "Payload.com", (3,))
        entries = inertia.tensor_entries(self.inertia, "Payload.inertia")
        inertia.check_physical([m, 0.0, 0.0, 0.0, *entries], "Payload (mass, inertia)")
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "com", tuple(float(v) for v in com))
        object.__setattr__(self, "inertia", tuple(float(v) for v in entries))

    @property
    def tensor(self) -> np.ndarray:
        """The 3x3 inertia tensor about the payload's centre of mass."""
        return inertia.inertia_tensor([self.mass, 0.0, 0.0, 0.0, *self.inertia])

    @property
    def on_axis(self) -> bool:
        """Centre of mass at the origin and a diagonal tensor (no products of inertia)."""
        return not any(self.com) and not any(self.inertia[3:])


def _layout(n: int) -> tuple[int, ...]:
    if n not in _LAYOUTS:
        raise fail(
            "theta",
            "a rigid body's inertial parameters: 10 (full), 4 (principal) or 2 (planar) entries",
            f"{n} entries",
        )
    return _LAYOUTS[n]


def to_full(theta: Any) -> np.ndarray:
    """The full layout of parameters in any supported layout (missing entries zero)."""
    th = np.asarray(theta, dtype=float)
    out = np.zeros(inertia.NFULL)
    out[list(_layout(th.size))] = th
    return out


def from_full(full: np.ndarray, n: int) -> np.ndarray:
    """The entries of the full layout that the ``n``-entry layout keeps."""
    return np.asarray(full, dtype=float)[list(_layout(n))].copy()


def grasped_theta(theta: Any, payload: Payload) -> np.ndarray:
    """The parameters, in ``theta``'s layout, of the robot after grasping ``payload``.

    Parameters
    ----------
    theta : array_like
        The robot's parameters (full, principal or planar layout).
    payload : Payload

    Returns
    -------
    numpy.ndarray
        :func:`fimrs.inertia.combine` of the two, in the layout of ``theta``.

    Raises
    ------
    fimrs.FimrsError
        The layout cannot describe the union: a principal or planar layout needs a payload
        whose centre of mass is at the origin and whose tensor is diagonal.
    """
    th = np.asarray(theta, dtype=float)
    _layout(th.size)
    if th.size != inertia.NFULL and not payload.on_axis:
        raise fail(
            "grasp",
            "a model with the full inertial layout (10 parameters, RigidBody6(inertia="
            f'"full")) for a payload off the origin or with products of inertia; this '
            f"model's layout is {_LAYOUT_NAMES[th.size]}, which holds only a payload with "
            "com = 0 and a diagonal inertia",
            f"com={list(payload.com)}, inertia={list(payload.inertia)}",
        )
    union = inertia.combine(to_full(th), payload.mass, payload.com, payload.inertia)
    return from_full(union, th.size)


def is_rigid_body(model: Any) -> bool:
    """Whether ``model`` has a rigid body's state ``[r, q, v, ω]`` and input ``[F, τ]``
    (what :class:`MujocoPlant` simulates), read from its description."""
    return (model.nx, model.nu, model.quaternion) == (13, 6, 3)


def substeps(dt: float, dt_fine: float) -> int:
    """The whole number of fine steps ``dt_fine`` in ``dt`` (a clear error otherwise)."""
    n = int(round(dt / dt_fine))
    if n < 1 or abs(dt / dt_fine - n) > 1e-6 * n:
        raise fail("dt", f"a whole multiple of the plant's step {dt_fine:g} s", dt)
    return n


class ModelPlant:
    """The truth as the scenario's model with the true θ, integrated by RK4.

    Parameters
    ----------
    model : fimrs model
        Any model with ``step(x, u, theta, dt, substeps=n)``.
    theta : array_like
        True parameters in the model's layout.
    dt : float
        The fine RK4 step (s): :meth:`step` by ``dt_step`` takes ``round(dt_step / dt)``
        RK4 steps.
    """

    def __init__(self, model: Any, theta: Any, dt: float) -> None:
        self.model = model
        self.theta0 = np.asarray(theta, dtype=float).copy()
        self.dt = float(dt)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise fail("ModelPlant.dt", "a positive step", dt)
        self._theta = self.theta0.copy()
        self._x: np.ndarray | None = None

    @property
    def x(self) -> np.ndarray:
        """The current state (a copy)."""
        if self._x is None:
            raise fail("ModelPlant.x", "a state set by reset(x0)", "none yet")
        return self._x.copy()

    @property
    def theta(self) -> np.ndarray:
        """The truth's current parameters (a copy)."""
        return self._theta.copy()

    def reset(self, x0: Any) -> np.ndarray:
        """Start from ``x0`` with the initial parameters; returns the state."""
        self._x = np.array(x0, dtype=float)
        self._theta = self.theta0.copy()
        return self.x

    def step(self, u: Any, dt: float) -> np.ndarray:
        """``model.step`` over ``dt`` with ``u`` held, by RK4 at the plant's step."""
        n = substeps(dt, self.dt)
        self._x = np.asarray(self.model.step(self.x, u, self._theta, dt, substeps=n))
        return self.x

    def grasp(self, payload: Payload) -> None:
        """Replace θ by the union's (:func:`grasped_theta`)."""
        self._theta = grasped_theta(self._theta, payload)


def __getattr__(name: str) -> Any:
    # MujocoPlant lives in its own module so that importing fimrs never imports mujoco.
    if name == "MujocoPlant":
        from fimrs.mujoco_plant import MujocoPlant

        return MujocoPlant
    raise AttributeError(f"module 'fimrs.plant' has no attribute {name!r}")
