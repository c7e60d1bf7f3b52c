"""A rigid body's inertial parameters: layouts, conversions, physical consistency, unions.

The *full* layout of the ten inertial parameters of a rigid body about a body-fixed origin
``O`` is

``theta = [m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``

with ``m`` the mass, ``c`` the centre of mass relative to ``O`` in body axes, and the
inertia tensor about the centre of mass in body axes::

    I_C = [[Ixx, Ixy, Ixz],
           [Ixy, Iyy, Iyz],
           [Ixz, Iyz, Izz]]

(``Ixy`` is the tensor entry, ``-∫ x y dm``, as in MuJoCo's ``fullinertia``). The
*principal* layout ``[m, Ixx, Iyy, Izz]`` is the special case ``c = 0`` with zero
products (:func:`full_from_principal`).

The *linear* parameters ``pi = [m, m cx, m cy, m cz, I_O (xx, yy, zz, xy, xz, yz)]``, with
the tensor about ``O`` by the parallel-axis theorem ``I_O = I_C - m [c]x^2``, enter the
Newton-Euler equations linearly; the *pseudo-inertia* ``J = [[Σ, h], [hᵀ, m]]`` with
``Σ = ½ tr(I_O) 1 - I_O = ∫ r rᵀ dm`` and ``h = m c`` is positive definite exactly when
the parameters belong to a physical body with a non-degenerate mass distribution
(:func:`is_physical`). Parameters of a union of bodies about the same origin add in the
linear layout (:func:`combine`).

Examples
--------
>>> import numpy as np
>>> from fimrs import inertia
>>> body = inertia.full_from_principal([9.7, 7.0, 7.0, 10.0])
>>> grasped = inertia.combine(body, 2.0, [0.3, 0.0, 0.0], np.diag([0.01, 0.02, 0.02]))
>>> bool(inertia.is_physical(grasped))
True
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fimrs.errors import fail

__all__ = [
    "NFULL",
    "NPRINCIPAL",
    "to_linear",
    "from_linear",
    "pseudo_inertia",
    "from_pseudo_inertia",
    "is_physical",
    "check_physical",
    "full_from_principal",
    "inertia_tensor",
    "tensor_entries",
    "combine",
    "to_log_cholesky",
    "from_log_cholesky",
    "check_mass",
    "as_finite",
]

#: Length of the full layout ``[m, c(3), Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``.
NFULL = 10
#: Length of the principal layout ``[m, Ixx, Iyy, Izz]``.
NPRINCIPAL = 4
#: Order of the six independent tensor entries: (row, column) of xx, yy, zz, xy, xz, yz.
_ENTRIES = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def as_finite(value: Any, what: str, shape: tuple[int, ...]) -> np.ndarray:
    """A finite float array of the given shape, or a clear error."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise fail(what, f"an array of shape {shape}", type(value).__name__) from None
    if a.shape != shape:
        raise fail(what, f"shape {shape}", f"shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise fail(what, "finite values", a.tolist())
    return a


def check_mass(m: Any, what: str = "mass") -> float:
    """A positive finite mass as a float, or a clear error naming ``what``."""
    if isinstance(m, bool) or np.shape(m) != ():
        raise fail(what, "a positive mass (one number)", m)
    try:
        v = float(m)
    except (TypeError, ValueError):
        raise fail(what, "a positive mass (one number)", repr(m)) from None
    if not (np.isfinite(v) and v > 0.0):
        raise fail(what, "a positive mass", m)
    return v


def _full(theta: Any, what: str = "theta") -> np.ndarray:
    """A finite full-layout vector with a positive mass."""
    th = as_finite(theta, what, (NFULL,))
    check_mass(th[0], f"{what}[0] (mass)")
    return th


def _cross(c: np.ndarray) -> np.ndarray:
    """The matrix ``[c]x`` with ``[c]x v = c × v``."""
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def tensor_entries(tensor: Any, what: str = "inertia") -> np.ndarray:
    """The six entries ``(xx, yy, zz, xy, xz, yz)`` of a symmetric 3x3 tensor.

    Parameters
    ----------
    tensor : array_like
        A symmetric 3x3 matrix, or already its six entries.
    what : str
        The argument's name in error messages.

    Returns
    -------
    numpy.ndarray
        Shape ``(6,)``.
    """
    try:
        shape = np.shape(tensor)
    except ValueError:  # ragged
        shape = None
    if shape == (6,):
        return as_finite(tensor, what, (6,))
    a = as_finite(tensor, what, (3, 3))
    if np.max(np.abs(a - a.T)) > 1e-12 * max(1.0, float(np.max(np.abs(a)))):
        raise fail(what, "a symmetric 3x3 tensor", a.tolist())
    return np.array([a[i, j] for i, j in _ENTRIES])


def _tensor(entries: np.ndarray) -> np.ndarray:
    """The symmetric 3x3 tensor of six entries ``(xx, yy, zz, xy, xz, yz)``."""
    t = np.empty((3, 3))
    for (i, j), v in zip(_ENTRIES, entries, strict=True):
        t[i, j] = t[j, i] = v
    return t


def inertia_tensor(theta: Any) -> np.ndarray:
    """The inertia tensor about the centre of mass, in body axes.

    Parameters
    ----------
    theta : array_like
        Full layout ``[m, c(3), Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``.

    Returns
    -------
    numpy.ndarray
        The symmetric 3x3 tensor ``I_C``.
    """
    return _tensor(_full(theta)[4:])


def full_from_principal(theta4: Any) -> np.ndarray:
    """The full layout of principal parameters ``[m, Ixx, Iyy, Izz]``.

    Parameters
    ----------
    theta4 : array_like
        ``[m, Ixx, Iyy, Izz]``: the centre of mass at the origin, principal axes along the
        body axes.

    Returns
    -------
    numpy.ndarray
        ``[m, 0, 0, 0, Ixx, Iyy, Izz, 0, 0, 0]``.
    """
    th = as_finite(theta4, "theta (principal)", (NPRINCIPAL,))
    check_mass(th[0], "theta[0] (mass)")
    return np.concatenate([th[:1], np.zeros(3), th[1:], np.zeros(3)])


def to_linear(theta: Any) -> np.ndarray:
    """The linear parameters ``[m, m c, I_O entries]`` of the full layout.

    Parameters
    ----------
    theta : array_like
        Full layout ``[m, c(3), Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` (tensor about the CoM).

    Returns
    -------
    numpy.ndarray
        ``pi = [m, m cx, m cy, m cz, I_O (xx, yy, zz, xy, xz, yz)]`` with the tensor about
        the origin ``I_O = I_C - m [c]x²`` (parallel-axis theorem).
    """
    th = _full(theta)
    m, c = th[0], th[1:4]
    cx = _cross(c)
    I_O = _tensor(th[4:]) - m * cx @ cx
    return np.concatenate([[m], m * c, tensor_entries(I_O)])


def from_linear(pi: Any) -> np.ndarray:
    """The full layout of linear parameters (inverse of :func:`to_linear`).

    Parameters
    ----------
    pi : array_like
        ``[m, m cx, m cy, m cz, I_O (xx, yy, zz, xy, xz, yz)]`` with ``m > 0``.

    Returns
    -------
    numpy.ndarray
        ``[m, c(3), Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` (tensor about the CoM).
    """
    p = as_finite(pi, "pi", (NFULL,))
    m = check_mass(p[0], "pi[0] (mass)")
    c = p[1:4] / m
    cx = _cross(c)
    I_C = _tensor(p[4:]) + m * cx @ cx
    return np.concatenate([[m], c, tensor_entries(I_C)])


def pseudo_inertia(theta: Any) -> np.ndarray:
    """The 4x4 pseudo-inertia matrix ``J = [[Σ, h], [hᵀ, m]]``.

    Parameters
    ----------
    theta : array_like
        Full layout.

    Returns
    -------
    numpy.ndarray
        ``J`` with ``Σ = ½ tr(I_O) 1 - I_O`` (the second moment ``∫ r rᵀ dm`` about the
        origin) and ``h = m c``.
    """
    p = to_linear(theta)
    I_O = _tensor(p[4:])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(I_O) * np.eye(3) - I_O
    J[:3, 3] = J[3, :3] = p[1:4]
    J[3, 3] = p[0]
    return J


def from_pseudo_inertia(J: Any) -> np.ndarray:
    """The full layout of a pseudo-inertia matrix (inverse of :func:`pseudo_inertia`).

    Parameters
    ----------
    J : array_like
        Symmetric 4x4 ``[[Σ, h], [hᵀ, m]]`` with ``m > 0``.

    Returns
    -------
    numpy.ndarray
        Full layout; ``I_O = tr(Σ) 1 - Σ``.
    """
    a = as_finite(J, "J", (4, 4))
    if np.max(np.abs(a - a.T)) > 1e-12 * max(1.0, float(np.max(np.abs(a)))):
        raise fail("J", "a symmetric 4x4 pseudo-inertia matrix", a.tolist())
    S = a[:3, :3]
    I_O = np.trace(S) * np.eye(3) - S
    return from_linear(np.concatenate([[a[3, 3]], a[:3, 3], tensor_entries(I_O)]))


def is_physical(theta: Any) -> bool:
    """Whether the full-layout parameters belong to a physical rigid body.

    Parameters
    ----------
    theta : array_like
        Full layout (finite, positive mass; anything else raises).

    Returns
    -------
    bool
        The pseudo-inertia is positive definite (a Cholesky factorization succeeds):
        a positive mass whose distribution is not confined to a plane. This implies the
        triangle inequalities of the principal moments about the CoM.
    """
    try:
        np.linalg.cholesky(pseudo_inertia(theta))
    except np.linalg.LinAlgError:
        return False
    return True


def check_physical(theta: Any, what: str = "theta") -> np.ndarray:
    """The full-layout parameters as an array if physical, else a clear error.

    Parameters
    ----------
    theta : array_like
        Full layout.
    what : str
        The argument's name in the message.

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    fimrs.FimrsError
        A ``ValueError``: wrong shape, non-finite entries, a non-positive mass, or a
        pseudo-inertia that is not positive definite (its smallest eigenvalue is given).
    """
    th = _full(theta, what)
    if not is_physical(th):
        lam = float(np.linalg.eigvalsh(pseudo_inertia(th))[0])
        raise fail(
            what,
            "the parameters of a physical rigid body (a positive definite pseudo-inertia "
            "[[½tr(I_O)1 - I_O, m c], [m cᵀ, m]])",
            f"{th.tolist()} (smallest pseudo-inertia eigenvalue {lam:.3e})",
        )
    return th


def from_log_cholesky(eta: Any) -> np.ndarray:
    """The full layout of log-Cholesky coordinates (Rucker and Wensing, 2022).

    ``J = U Uᵀ`` with the upper-triangular
    ``U = e^α [[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]]``.
    Every real vector is a physical body: ``m = e^{2α}``, ``c = t`` and the second moment
    about the centre of mass ``m Ū Ūᵀ`` (``Ū`` the upper-left 3x3 block of ``U / e^α``)
    positive definite.

    Parameters
    ----------
    eta : array_like, shape (10,)
        ``[α, d1, d2, d3, s12, s23, s13, t1, t2, t3]`` (the order of Pinocchio's
        ``LogCholeskyParameters``).

    Returns
    -------
    numpy.ndarray
        Full layout ``[m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``.
    """
    e = as_finite(eta, "eta", (NFULL,))
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = e
    m = np.exp(2.0 * alpha)
    U = np.array([[np.exp(d1), s12, s13], [0.0, np.exp(d2), s23], [0.0, 0.0, np.exp(d3)]])
    S_C = m * U @ U.T
    I_C = np.trace(S_C) * np.eye(3) - S_C
    return np.concatenate([[m, t1, t2, t3], tensor_entries(I_C)])


def to_log_cholesky(theta: Any) -> np.ndarray:
    """Log-Cholesky coordinates of a physical body (inverse of :func:`from_log_cholesky`).

    The second moment about the centre of mass ``Σ_C = ½ tr(I_C) 1 − I_C`` is factored
    as ``m Ū Ūᵀ`` with ``Ū`` upper triangular (a Cholesky factorization in reverse order).

    Parameters
    ----------
    theta : array_like, shape (10,)
        Full layout of a physical body.

    Returns
    -------
    numpy.ndarray
        ``[α, d1, d2, d3, s12, s23, s13, t1, t2, t3]``.

    Raises
    ------
    fimrs.FimrsError
        ``theta`` is not physical.
    """
    th = check_physical(theta)
    m, c = th[0], th[1:4]
    I_C = inertia_tensor(th)
    S_C = 0.5 * np.trace(I_C) * np.eye(3) - I_C
    rev = np.eye(3)[::-1]
    U = rev @ np.linalg.cholesky(rev @ (S_C / m) @ rev) @ rev
    return np.array(
        [
            0.5 * np.log(m),
            np.log(U[0, 0]),
            np.log(U[1, 1]),
            np.log(U[2, 2]),
            U[0, 1],
            U[1, 2],
            U[0, 2],
            *c,
        ]
    )


def combine(
    theta_body: Any, payload_mass: float, payload_com: Any, payload_inertia: Any
) -> np.ndarray:
    """The full-layout parameters of a body rigidly joined with a payload.

    Parameters
    ----------
    theta_body : array_like
        The body's full layout about its origin ``O``.
    payload_mass : float
        The payload's mass (kg, positive).
    payload_com : array_like
        The payload's centre of mass relative to ``O`` in the body's axes (m, shape (3,)).
    payload_inertia : array_like
        The payload's inertia tensor about its own centre of mass in the body's axes: a
        symmetric 3x3 matrix or its six entries ``(xx, yy, zz, xy, xz, yz)`` (kg m²).

    Returns
    -------
    numpy.ndarray
        The union's full layout about the same origin: the linear parameters add (the
        parallel-axis theorem moves each tensor to ``O`` and the sum back to the union's
        centre of mass).
    """
    mp = check_mass(payload_mass, "payload_mass")
    d = as_finite(payload_com, "payload_com", (3,))
    Ip = tensor_entries(payload_inertia, "payload_inertia")
    payload = np.concatenate([[mp], d, Ip])
    return from_linear(to_linear(theta_body) + to_linear(payload))
