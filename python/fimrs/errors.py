"""Validation helpers for the Python layer: clear ``ValueError``s for bad setup.

Every helper raises :class:`fimrs.FimrsError` (a ``ValueError``) with a message that
names the argument, what was expected and what was received, in the style of the
Rust core's errors.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fimrs._core import FimrsError

__all__ = [
    "as_vector",
    "as_square",
    "as_psd",
    "as_spd",
    "as_bounds",
    "as_positive_int",
    "as_real",
    "fail",
]


def fail(what: str, expected: str, got: Any) -> FimrsError:
    """Build the error ``"{what}: expected {expected}, got {got}"``."""
    return FimrsError(f"{what}: expected {expected}, got {got}")


def as_vector(value: Any, what: str, n: int, *, allow_scalar: bool = False) -> np.ndarray:
    """A finite float vector of length ``n`` (a scalar is broadcast when allowed)."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise fail(what, f"an array of {n} floats", type(value).__name__) from None
    if a.ndim == 0 and allow_scalar:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise fail(what, f"shape ({n},)", f"shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise fail(what, "finite values", a)
    return a


def as_square(value: Any, what: str, n: int, *, allow_diagonal: bool = True) -> np.ndarray:
    """A finite symmetric ``n x n`` matrix; a length-``n`` vector is its diagonal."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise fail(what, f"an {n}x{n} matrix", type(value).__name__) from None
    if allow_diagonal and a.ndim == 1 and a.shape == (n,):
        a = np.diag(a)
    elif allow_diagonal and a.ndim == 0:
        a = float(a) * np.eye(n)
    if a.shape != (n, n):
        raise fail(
            what,
            f"shape ({n}, {n})" + (f" or ({n},)" if allow_diagonal else ""),
            f"shape {a.shape}",
        )
    if not np.all(np.isfinite(a)):
        raise fail(what, "finite values", "non-finite entries")
    scale = max(float(np.max(np.abs(a))), np.finfo(float).tiny)
    if np.max(np.abs(a - a.T)) > 1e-9 * scale:
        raise fail(what, "a symmetric matrix", "an asymmetric one")
    return 0.5 * (a + a.T)


def as_psd(value: Any, what: str, n: int) -> np.ndarray:
    """A symmetric positive semi-definite ``n x n`` matrix (vector: diagonal)."""
    a = as_square(value, what, n)
    lam = float(np.linalg.eigvalsh(a)[0]) if n else 0.0
    if lam < -1e-12 * max(1.0, float(np.max(np.abs(a)))):
        raise fail(what, "a positive semi-definite matrix", f"smallest eigenvalue {lam:.3e}")
    return a


def as_spd(value: Any, what: str, n: int) -> np.ndarray:
    """A symmetric positive definite ``n x n`` matrix (vector: diagonal)."""
    a = as_square(value, what, n)
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        lam = float(np.linalg.eigvalsh(a)[0])
        raise fail(what, "a positive definite matrix", f"smallest eigenvalue {lam:.3e}") from None
    return a


def as_bounds(u_min: Any, u_max: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Finite input bounds with ``u_min <= u_max`` (scalars are broadcast)."""
    lo = as_vector(u_min, "u_min", n, allow_scalar=True)
    hi = as_vector(u_max, "u_max", n, allow_scalar=True)
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise fail(f"u_min[{i}] <= u_max[{i}]", "ordered bounds", f"{lo[i]} > {hi[i]}")
    return lo, hi


def as_positive_int(value: Any, what: str) -> int:
    """A positive integer (``bool`` is rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise fail(what, "a positive integer", value)
    return int(value)


def as_real(value: Any, what: str, *, minimum: float = -math.inf, strict: bool = False) -> float:
    """A finite real number ``>= minimum`` (``> minimum`` when ``strict``); a string, a bool
    or anything else that is not a real number is rejected with its type named."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        got = f"{value!r} ({type(value).__name__})"
        raise fail(what, "a real number", got)
    v = float(value)
    low_ok = v > minimum if strict else v >= minimum
    if not (math.isfinite(v) and low_ok):
        bound = "" if minimum == -math.inf else f" {'>' if strict else '>='} {minimum:g}"
        raise fail(what, f"a finite number{bound}", value)
    return v
