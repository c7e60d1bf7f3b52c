"""MuJoCo as an independent truth: a free-flying rigid body generated from the true θ.

The MJCF model (:func:`mjcf`) has one free body, the robot, whose frame is the body
origin ``O`` of fimrs's state, with ``<inertial pos=c mass=m fullinertia=...>`` (the tensor
about the centre of mass ``c``); no gravity, no contacts, RK4 at the plant's step. The
inputs act through site actuators at a site ``O`` at the body origin, so that MuJoCo
applies exactly fimrs's wrench: a force at ``O`` (in the world frame through the reference
site ``W`` at the world origin, or in the body frame without one) and a body-frame torque
about ``O``, both held over the step like the RK4 of :class:`fimrs.plant.ModelPlant`.

Each payload is a second free body with its own inertial values, parked away from the
robot, and a weld equality constraint that is inactive until :meth:`MujocoPlant.grasp`
places the payload at its attachment pose with the robot's rigid-body velocity there (no
impulse) and activates the weld.

The weld is a soft constraint in MuJoCo: ``solref = (timeconst, dampratio)`` sets how fast
a violation decays. The default is the stiffest critically damped value that MuJoCo's
``refsafe`` rule allows, ``timeconst = 2 dt``, with ``solimp = (0.99, 0.999, 0.001)``
(impedance near 1: the constraint force is nearly the exact one). The welded pair then
moves like one rigid body to about ``1e-6`` relative (see the tests).

State conversion (:func:`to_mujoco`, :func:`from_mujoco`): the free joint's ``qpos[0:3]`` is
the position of ``O``, ``qpos[3:7]`` the quaternion scalar first ``(w, x, y, z)`` (fimrs:
scalar last), ``qvel[0:3]`` the world-frame velocity of ``O`` and ``qvel[3:6]`` the body
rate: fimrs's ``v`` and ``ω``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fimrs import inertia
from fimrs.errors import fail
from fimrs.plant import Payload, grasped_theta, is_rigid_body, substeps, to_full

__all__ = ["MujocoPlant", "mjcf", "to_mujoco", "from_mujoco", "WELD_SOLIMP"]

#: The weld's ``solimp``: impedance 0.99 growing to 0.999 within 1 mm.
WELD_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
#: Where the payloads wait before they are grasped (m): far from anything, at rest.
_PARK = np.array([0.0, 0.0, -1000.0])


def _import_mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:
        raise ImportError(
            'MujocoPlant needs the mujoco package: pip install "fimrs[mujoco]"'
        ) from exc
    return mujoco


def to_mujoco(x: Any) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's free-joint ``(qpos (7,), qvel (6,))`` of a fimrs rigid-body state.

    Parameters
    ----------
    x : array_like
        ``[r(3), q(4: x, y, z, w), v(3), ω(3)]``.

    Returns
    -------
    tuple of numpy.ndarray
        ``qpos = [r, w, x, y, z]`` and ``qvel = [v, ω]``.
    """
    x = np.asarray(x, dtype=float)
    if x.shape != (13,):
        raise fail("x", "a rigid-body state of shape (13,)", f"shape {x.shape}")
    return np.concatenate([x[:3], x[6:7], x[3:6]]), x[7:13].copy()


def from_mujoco(qpos: Any, qvel: Any) -> np.ndarray:
    """The fimrs state of MuJoCo's free-joint ``qpos (7,)`` and ``qvel (6,)`` (inverse of
    :func:`to_mujoco`)."""
    qpos, qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
    return np.concatenate([qpos[:3], qpos[4:7], qpos[3:4], qvel[:6]])


def _rotation(q: np.ndarray) -> np.ndarray:
    """Body-to-world rotation of a scalar-last unit quaternion."""
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _numbers(v: Sequence[float]) -> str:
    return " ".join(repr(float(a)) for a in v)


def _actuators(force_frame: str) -> list[str]:
    ref = ' refsite="W"' if force_frame == "inertial" else ""
    rows = []
    for i in range(6):
        gear = _numbers(np.eye(6)[i])
        rows.append(f'    <general site="O"{ref if i < 3 else ""} gear="{gear}"/>')
    return rows


def mjcf(
    theta: Any,
    dt: float,
    force_frame: str = "inertial",
    payloads: Sequence[Payload] = (),
    weld_solref: Sequence[float] | None = None,
    weld_solimp: Sequence[float] = WELD_SOLIMP,
) -> str:
    """The MJCF text of the robot (and its payloads).

    Parameters
    ----------
    theta : array_like
        Full layout ``[m, c(3), Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` (physical).
    dt : float
        MuJoCo's time step (s).
    force_frame : {"inertial", "body"}
        Frame of the commanded force.
    payloads : sequence of Payload
        One parked free body and one inactive weld each.
    weld_solref, weld_solimp : sequence of float
        The welds' ``solref`` (default ``(2 dt, 1)``) and ``solimp``.

    Returns
    -------
    str
    """
    th = inertia.check_physical(theta, "theta")
    solref = (2.0 * dt, 1.0) if weld_solref is None else tuple(weld_solref)
    lines = [
        '<mujoco model="fimrs-plant">',
        f'  <option timestep="{float(dt)!r}" integrator="RK4" gravity="0 0 0">',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <worldbody>",
        '    <site name="W"/>',
        '    <body name="robot">',
        '      <freejoint name="robot"/>',
        f'      <inertial pos="{_numbers(th[1:4])}" mass="{_numbers(th[:1])}" '
        f'fullinertia="{_numbers(th[4:])}"/>',
        '      <site name="O"/>',
        "    </body>",
    ]
    for i, p in enumerate(payloads):
        lines += [
            f'    <body name="payload{i}" pos="{_numbers(_PARK - [0.0, 0.0, 10.0 * i])}">',
            "      <freejoint/>",
            f'      <inertial pos="0 0 0" mass="{_numbers([p.mass])}" '
            f'fullinertia="{_numbers(p.inertia)}"/>',
            "    </body>",
        ]
    lines.append("  </worldbody>")
    if payloads:
        lines.append("  <equality>")
        for i, p in enumerate(payloads):
            lines.append(
                f'    <weld name="grasp{i}" body1="robot" body2="payload{i}" active="false" '
                f'relpose="{_numbers(p.com)} 1 0 0 0" solref="{_numbers(solref)}" '
                f'solimp="{_numbers(weld_solimp)}"/>'
            )
        lines.append("  </equality>")
    lines += ["  <actuator>", *_actuators(force_frame), "  </actuator>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def _check_model(model: Any) -> str:
    """The force frame of a RigidBody6-like model (a clear error for any other model)."""
    if not is_rigid_body(model):
        raise fail(
            "MujocoPlant model",
            "a rigid body with the state [r, q, v, ω] and the input [F, τ] (RigidBody6)",
            f"{getattr(model, 'name', type(model).__name__)} (nx={model.nx}, nu={model.nu})",
        )
    frame = str(getattr(model, "force_frame", "inertial"))
    if frame not in ("inertial", "body"):
        raise fail("MujocoPlant model.force_frame", "'inertial' or 'body'", frame)
    return frame


class MujocoPlant:
    """The truth simulated by MuJoCo (see the module's notes).

    Parameters
    ----------
    model : fimrs.RigidBody6
        Gives the force frame and the layout of ``theta``.
    theta : array_like
        True parameters: full (10) or principal (4) layout.
    dt : float
        MuJoCo's RK4 step (s); :meth:`step` takes ``round(dt_step / dt)`` of them.
    payloads : sequence of Payload, optional
        Payloads to build in from the start; :meth:`grasp` of any other payload rebuilds
        the MuJoCo model with it (keeping the state).
    weld_solref, weld_solimp : sequence of float, optional
        The welds' softness (default ``(2 dt, 1)`` and :data:`WELD_SOLIMP`).

    Raises
    ------
    ImportError
        mujoco is not installed (``pip install "fimrs[mujoco]"``).
    fimrs.FimrsError
        Not a rigid-body model, or θ not physical.
    """

    def __init__(
        self,
        model: Any,
        theta: Any,
        dt: float,
        payloads: Sequence[Payload] = (),
        *,
        weld_solref: Sequence[float] | None = None,
        weld_solimp: Sequence[float] = WELD_SOLIMP,
    ) -> None:
        self._mj = _import_mujoco()
        self.force_frame = _check_model(model)
        self.theta0 = np.asarray(theta, dtype=float).copy()
        if self.theta0.size not in (inertia.NFULL, inertia.NPRINCIPAL):
            raise fail("MujocoPlant theta", "10 (full) or 4 (principal) entries", self.theta0)
        self._full0 = inertia.check_physical(to_full(self.theta0), "MujocoPlant theta")
        self.dt = float(dt)
        self.payloads = list(payloads)
        self._solref, self._solimp = weld_solref, tuple(weld_solimp)
        self._theta = self.theta0.copy()
        self._build()
        self.reset(np.concatenate([np.zeros(3), [0.0, 0.0, 0.0, 1.0], np.zeros(6)]))

    # ---------------------------------------------------------------- MuJoCo model

    def _build(self) -> None:
        mj = self._mj
        xml = mjcf(
            self._full0, self.dt, self.force_frame, self.payloads, self._solref, self._solimp
        )
        self.xml = xml
        self.mjmodel = mj.MjModel.from_xml_string(xml)
        bit = getattr(mj.mjtDisableBit, "mjDSBL_AUTORESET", None)
        if bit is not None:  # a diverging run shows as NaN, not as a silent reset
            self.mjmodel.opt.disableflags |= int(bit)
        self.mjdata = mj.MjData(self.mjmodel)

    def _rebuild_with(self, payload: Payload) -> None:
        """Add ``payload`` to the MuJoCo model, keeping the state of every body."""
        d = self.mjdata
        qpos, qvel, active = d.qpos.copy(), d.qvel.copy(), np.array(d.eq_active).copy()
        self.payloads.append(payload)
        self._build()
        d = self.mjdata
        d.qpos[: qpos.size], d.qvel[: qvel.size] = qpos, qvel
        d.eq_active[: active.size] = active
        self._mj.mj_forward(self.mjmodel, d)

    # ---------------------------------------------------------------- Plant

    @property
    def x(self) -> np.ndarray:
        """The robot's state in fimrs's layout."""
        return from_mujoco(self.mjdata.qpos[:7], self.mjdata.qvel[:6])

    @property
    def theta(self) -> np.ndarray:
        """The truth's parameters (the union's after a grasp), in the layout of ``theta``."""
        return self._theta.copy()

    def reset(self, x0: Any) -> np.ndarray:
        """Start from ``x0``: payloads parked, welds inactive, the initial θ."""
        mj, d = self._mj, self.mjdata
        mj.mj_resetData(self.mjmodel, d)
        d.qpos[:7], d.qvel[:6] = to_mujoco(x0)
        d.eq_active[:] = 0
        self._grasped = [False] * len(self.payloads)
        self._theta = self.theta0.copy()
        mj.mj_forward(self.mjmodel, d)
        return self.x

    def step(self, u: Any, dt: float) -> np.ndarray:
        """``round(dt / self.dt)`` MuJoCo RK4 steps with ``ctrl = u`` held."""
        n = substeps(dt, self.dt)
        d = self.mjdata
        d.ctrl[:] = np.asarray(u, dtype=float)
        for _ in range(n):
            self._mj.mj_step(self.mjmodel, d)
        x = self.x
        if not np.all(np.isfinite(x)):
            raise fail("MujocoPlant.step", "a finite state", x)
        return x

    def grasp(self, payload: Payload) -> None:
        """Place ``payload`` at its attachment pose, moving with the robot, and weld it.

        ``theta`` becomes the union's (:func:`fimrs.plant.grasped_theta`; a principal
        layout needs a payload on the origin with a diagonal tensor).
        """
        theta = grasped_theta(self._theta, payload)
        i = self._slot(payload)
        x = self.x
        R = _rotation(x[3:7])
        arm = np.asarray(payload.com)
        d = self.mjdata
        d.qpos[7 * (i + 1) : 7 * (i + 2)] = np.concatenate([x[:3] + R @ arm, x[6:7], x[3:6]])
        v = x[7:10] + R @ np.cross(x[10:13], arm)
        d.qvel[6 * (i + 1) : 6 * (i + 2)] = np.concatenate([v, x[10:13]])
        d.eq_active[i] = 1
        self._grasped[i] = True
        self._mj.mj_forward(self.mjmodel, d)
        self._theta = theta

    def _slot(self, payload: Payload) -> int:
        """The index of a built-in, not yet grasped body for ``payload`` (added if none)."""
        for i, p in enumerate(self.payloads):
            if p == payload and not self._grasped[i]:
                return i
        self._rebuild_with(payload)
        self._grasped.append(False)
        return len(self.payloads) - 1
