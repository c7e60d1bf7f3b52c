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

from fimrs.errors import as_real, fail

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
    tau = as_real(tau, "paper: tau", minimum=0.0, strict=True)
    return Paper(tau, as_real(scale, "paper: scale", minimum=0.0))


def constant(g: float) -> Constant:
    """A constant weight ``γ = g`` (>= 0)."""
    return Constant(as_real(g, "constant: gamma", minimum=0.0))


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
    gamma0 = as_real(gamma0, "covariance: gamma0", minimum=0.0)
    power = as_real(power, "covariance: power", minimum=0.0, strict=True)
    try:
        s0 = np.asarray(sigma0, dtype=float).ravel()
    except (TypeError, ValueError):
        raise fail("covariance: sigma0", "an array of positive floats", repr(sigma0)) from None
    if s0.size == 0 or not np.all(np.isfinite(s0)) or np.any(s0 <= 0):
        raise fail("covariance: sigma0", "positive finite standard deviations", s0)
    return Covariance(gamma0, tuple(float(v) for v in s0), power)


def as_schedule(gamma: float | Schedule) -> Schedule:
    """A number becomes :func:`constant`; a callable is used as is."""
    if callable(gamma):
        return gamma
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.integer, np.floating)):
        raise fail("gamma", "a number or a callable (t, e, P_theta) -> float", type(gamma).__name__)
    return constant(float(gamma))
