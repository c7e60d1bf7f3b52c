"""A planar free flyer whose centre of mass is not where its sensors are.

The robot's geometric centre O carries the sensors (they measure the velocity of O and the
rate) and is the point the thrusters' net force acts at; its centre of mass C sits at the
unknown offset ``c = (cx, cy)`` from O in body axes. The model learns ``m``, ``Izz`` (about
C) and ``c`` together.

State ``x = [px, py, psi, vx, vy, wz]``: the position and (inertial) velocity of O, the
heading and the rate. Input ``u = [Fx, Fy, tau]``: the force at O in body axes and the
torque. Parameters ``theta = [m, Izz, cx, cy]``.

Derivation. With ``R = R(psi)`` the rotation from body to inertial axes,
``perp(a) = (-a_y, a_x)`` the rotation of a plane vector by +90° and
``a × b = a_x b_y - a_y b_x`` the planar cross product:

* position of C: ``r_C = r_O + R c``; since ``d/dt (R a) = wz R perp(a)`` for a constant
  body vector ``a`` and ``perp(perp(a)) = -a``, its acceleration is
  ``a_C = a_O + wdot R perp(c) - wz² R c``;
* Newton for the centre of mass: ``m a_C = R F``;
* Euler about the centre of mass: ``Izz wdot = tau + (r_O - r_C) × (R F)``
  ``= tau - (R c) × (R F) = tau - c × F = tau - (cx Fy - cy Fx)``
  (a rotation leaves the planar cross product unchanged);
* hence the acceleration of O, the measured point:
  ``a_O = R F / m - wdot R perp(c) + wz² R c``.

With ``c = 0`` this is :class:`fimrs.Planar3` with the force ``R F`` (body-fixed
thrusters). The offset shows in two ways: a force at O also turns the robot
(``-(cx Fy - cy Fx) / Izz``), and a turning robot's O accelerates relative to C
(``- wdot R perp(c) + wz² R c``). A plan that only translates with little force learns
``c`` slowly; one that turns and pushes sideways learns it fast.

Used by ``planar-com.toml`` (``[model] kind = "python"``): ``fimrs run
examples/planar_com/planar-com.toml``.
"""

from __future__ import annotations

import casadi as ca

import fimrs


def dynamics(x, u, theta):
    """``xdot = f(x, u, theta)`` of the robot, for casadi ``SX`` (or numpy) entries.

    Parameters
    ----------
    x, u, theta : indexable
        ``[px, py, psi, vx, vy, wz]``, ``[Fx, Fy, tau]`` (body axes, at O),
        ``[m, Izz, cx, cy]``.

    Returns
    -------
    list
        ``[vx, vy, wz, ax_O, ay_O, wdot]``.
    """
    psi, vx, vy, wz = x[2], x[3], x[4], x[5]
    fx, fy, tau = u[0], u[1], u[2]
    m, izz, cx, cy = theta[0], theta[1], theta[2], theta[3]
    cos, sin = ca.cos(psi), ca.sin(psi)

    def rot(a, b):  # R(psi) (a, b): body axes to inertial axes
        return cos * a - sin * b, sin * a + cos * b

    wdot = (tau - (cx * fy - cy * fx)) / izz
    f_x, f_y = rot(fx, fy)  # the force, inertial
    c_x, c_y = rot(cx, cy)  # R c
    p_x, p_y = rot(-cy, cx)  # R perp(c)
    ax = f_x / m - wdot * p_x + wz**2 * c_x
    ay = f_y / m - wdot * p_y + wz**2 * c_y
    return [vx, vy, wz, ax, ay, wdot]


def make_model(name: str = "PlanarCoM") -> fimrs.CasadiModel:
    """The robot as a :class:`fimrs.CasadiModel`.

    Parameters
    ----------
    name : str
        The model's name.

    Returns
    -------
    fimrs.CasadiModel

    Examples
    --------
    >>> model = make_model()
    >>> model.param_names
    ['m', 'Izz', 'cx', 'cy']
    """
    x = ca.vertcat(*(ca.SX.sym(n) for n in ("px", "py", "psi", "vx", "vy", "wz")))
    u = ca.vertcat(*(ca.SX.sym(n) for n in ("Fx", "Fy", "tau")))
    theta = ca.vertcat(*(ca.SX.sym(n) for n in ("m", "Izz", "cx", "cy")))
    return fimrs.CasadiModel(
        x,
        u,
        theta,
        ca.vertcat(*dynamics(x, u, theta)),
        measured=[3, 4, 5],  # the velocity of O and the rate
        angles=[2],
        positions=[0, 1],
        positive=[0, 1],  # m and Izz; the offset may have either sign
        name=name,
    )
