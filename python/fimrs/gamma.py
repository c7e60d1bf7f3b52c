"""Schedules for the information weight ``γ`` of the NMPC cost.

A schedule is any callable ``(t, e, P_theta) -> float``: ``t`` is the time of the
planning step (s), ``e`` the current error to the goal (see
:mod:`fimrs.error_state`) and ``P_theta`` the estimator's parameter covariance. The
planner evaluates it once per solve and uses that one number over the whole horizon.

The schedules here are small frozen objects, so that they print, compare and pickle.

References
----------
K. Albee, M. Ekal, R. Ventura, R. Linares, "Combining Parameter Identification and
Trajectory Optimization: Real-time Planning for Information Gain", ASTRA 2019, eq. (12).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Schedule",
    "Paper",
    "Constant",
    "Covariance",
    "paper",
    "constant",
    "zero",
    "covariance",
    "as_schedule",
]

#: The signature of a schedule.
Schedule = Callable[[float, np.ndarray, np.ndarray], float]


@dataclass(frozen=True)
class Paper:
    """``γ = scale · (exp(−t/τ) + ‖e‖₂)``, the paper's schedule (eq. 12)."""

    tau: float
    scale: float = 1.0

    def __call__(self, t: float, e: np.ndarray, P_theta: np.ndarray) -> float:
        return self.scale * (math.exp(-t / self.tau) + float(np.linalg.norm(e)))


@dataclass(frozen=True)
class Constant:
    """``γ = value`` at every step."""

    value: float

    def __call__(self, t: float, e: np.ndarray, P_theta: np.ndarray) -> float:
        return self.value


@dataclass(frozen=True)
class Covariance:
    """``γ = gamma0 · (mean_j σ_j / σ0_j)^power`` with ``σ_j = sqrt(P_theta[j, j])``.

    The weight falls as the estimator becomes certain, relative to the standard
    deviations ``sigma0`` it started from (the idea of the authors' later work, where the
    excitation is driven by the remaining parameter uncertainty, not by time).
    """

    gamma0: float
    sigma0: tuple[float, ...]
    power: float = 1.0

    def __call__(self, t: float, e: np.ndarray, P_theta: np.ndarray) -> float:
        sigma = np.sqrt(np.clip(np.diag(np.asarray(P_theta, dtype=float)), 0.0, None))
        if sigma.shape != (len(self.sigma0),):
            raise ValueError(
                f"covariance schedule: expected P_theta of size {len(self.sigma0)}, "
                f"got diagonal of length {sigma.size}"
            )
        ratio = float(np.mean(sigma / np.asarray(self.sigma0)))
        return self.gamma0 * ratio**self.power


def paper(tau: float, scale: float = 1.0) -> Paper:
    """The paper's schedule ``γ = scale · (exp(−t/τ) + ‖e‖₂)``.

    Parameters
    ----------
    tau : float
        Time constant of the decay (s), > 0.
    scale : float, optional
        Multiplier (>= 0).
    """
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"paper: expected a positive finite tau, got {tau}")
    if not (math.isfinite(scale) and scale >= 0):
        raise ValueError(f"paper: expected a non-negative scale, got {scale}")
    return Paper(float(tau), float(scale))


def constant(g: float) -> Constant:
    """A constant weight ``γ = g`` (>= 0)."""
    if not (math.isfinite(g) and g >= 0):
        raise ValueError(f"constant: expected a non-negative finite gamma, got {g}")
    return Constant(float(g))


def zero() -> Constant:
    """No information weighting (``γ = 0``): pure goal tracking."""
    return Constant(0.0)


def covariance(gamma0: float, sigma0, power: float = 1.0) -> Covariance:
    """A weight that shrinks with the estimator's standard deviations.

    ``γ = gamma0 · (mean_j σ_j / σ0_j)^power``, ``σ_j = sqrt(P_theta[j, j])``.

    Parameters
    ----------
    gamma0 : float
        The weight when the uncertainty equals ``sigma0`` (>= 0).
    sigma0 : array_like, shape (ntheta,)
        Reference standard deviations (> 0), typically the estimator's initial ones.
    power : float, optional
        Exponent (> 0); 2 makes ``γ`` proportional to the variances.
    """
    s0 = np.asarray(sigma0, dtype=float).ravel()
    if not (math.isfinite(gamma0) and gamma0 >= 0):
        raise ValueError(f"covariance: expected a non-negative gamma0, got {gamma0}")
    if s0.size == 0 or not np.all(np.isfinite(s0)) or np.any(s0 <= 0):
        raise ValueError(f"covariance: expected positive finite sigma0, got {s0}")
    if not (math.isfinite(power) and power > 0):
        raise ValueError(f"covariance: expected a positive power, got {power}")
    return Covariance(float(gamma0), tuple(float(v) for v in s0), float(power))


def as_schedule(gamma: float | Schedule) -> Schedule:
    """A number becomes :func:`constant`; a callable is used as is."""
    if callable(gamma):
        return gamma
    try:
        g = float(gamma)
    except (TypeError, ValueError):
        raise ValueError(
            f"gamma: expected a number or a callable (t, e, P_theta) -> float, "
            f"got {type(gamma).__name__}"
        ) from None
    return constant(g)
