"""Faults injected into a closed-loop run: what a robot's sensors and actuators do wrong.

Pass any number of them to :func:`fimrs.simulate` or :func:`fimrs.sim.run_loop`
(``faults=[...]``). Measurement faults act on the simulated sensor's output before the
estimator sees it; actuator faults act on the input the truth receives (the planner and the
estimator still believe the commanded one); a noise fault scales the truth's measurement
noise away from the estimator's ``R``. Random faults draw from their own generator, seeded
from the run's seed and the fault's position in the list, so a run with faults sees exactly
the measurement noise of the same run without them.

Examples
--------
>>> import fimrs
>>> from fimrs.faults import Outlier, StuckThruster
>>> faults = [Outlier(t=0.5, magnitude=100.0), StuckThruster(input=3, value=0.0, t=20.0)]
>>> result = fimrs.simulate("paper-6dof", faults=faults)  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fimrs.errors import fail

__all__ = [
    "Fault",
    "Outlier",
    "Outliers",
    "Dropouts",
    "NaNMeasurement",
    "StuckThruster",
    "ScaledThruster",
    "NoiseScale",
    "FaultSet",
]


class Fault:
    """Base class: a fault changes nothing unless it overrides a hook."""

    #: Factor on the truth's measurement-noise standard deviation.
    noise_factor: float = 1.0

    def measurement(
        self, t0: float, t: float, y: np.ndarray, sigma: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """The measurement the estimator receives at time ``t``; ``t0`` is the time of the
        previous one (``y`` is the sensor's output, ``sigma`` its noise σ)."""
        return y

    def actuator(self, t: float, u: np.ndarray) -> np.ndarray:
        """The input the robot applies over ``[t, t + dt)`` when ``u`` is commanded."""
        return u


def _nonnegative(value: float, what: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and v >= 0.0):
        raise fail(what, "a finite value >= 0", value)
    return v


@dataclass(frozen=True)
class Outlier(Fault):
    """One gross outlier: the first measurement after time ``t`` (s) gets ``magnitude``
    standard deviations added on each channel in ``channels`` (all when None)."""

    t: float
    magnitude: float = 1000.0
    channels: Sequence[int] | None = None

    def __post_init__(self) -> None:
        _nonnegative(self.t, "Outlier.t")

    def measurement(self, t0, t, y, sigma, rng):  # noqa: D102
        if not t0 <= self.t < t:
            return y
        idx = np.arange(y.size) if self.channels is None else np.asarray(self.channels)
        out = y.copy()
        out[idx] += self.magnitude * sigma[idx]
        return out


@dataclass(frozen=True)
class Outliers(Fault):
    """Random gross outliers: each measurement, with probability ``rate``, gets
    ``±magnitude`` standard deviations on one random channel."""

    rate: float = 1.0 / 50.0
    magnitude: float = 1000.0

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.rate) <= 1.0:
            raise fail("Outliers.rate", "a probability in [0, 1]", self.rate)

    def measurement(self, t0, t, y, sigma, rng):  # noqa: D102
        if rng.random() >= self.rate:
            return y
        i = int(rng.integers(y.size))
        out = y.copy()
        out[i] += rng.choice([-1.0, 1.0]) * self.magnitude * sigma[i]
        return out


@dataclass(frozen=True)
class Dropouts(Fault):
    """Lost measurements: each one, with probability ``rate``, arrives as NaN on every
    channel (a sensor that reports "no data")."""

    rate: float = 0.1

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.rate) <= 1.0:
            raise fail("Dropouts.rate", "a probability in [0, 1]", self.rate)

    def measurement(self, t0, t, y, sigma, rng):  # noqa: D102
        return np.full_like(y, np.nan) if rng.random() < self.rate else y


@dataclass(frozen=True)
class NaNMeasurement(Fault):
    """The measurements after time ``t`` up to the first one after ``t + duration`` are NaN
    on ``channels`` (all when None); ``duration = 0`` is a single NaN measurement."""

    t: float
    duration: float = 0.0
    channels: Sequence[int] | None = None

    def measurement(self, t0, t, y, sigma, rng):  # noqa: D102
        if not (self.t < t and t0 <= self.t + self.duration):
            return y
        out = y.copy()
        out[slice(None) if self.channels is None else list(self.channels)] = np.nan
        return out


@dataclass(frozen=True)
class StuckThruster(Fault):
    """From time ``t`` on, input component ``input`` is stuck at ``value`` whatever is
    commanded (a failed valve or a jammed reaction wheel)."""

    input: int
    value: float = 0.0
    t: float = 0.0

    def actuator(self, t, u):  # noqa: D102
        if t + 1e-12 < self.t:
            return u
        out = u.copy()
        out[self.input] = self.value
        return out


@dataclass(frozen=True)
class ScaledThruster(Fault):
    """From time ``t`` on, input component ``input`` delivers ``scale`` times what is
    commanded (a weak or partly clogged thruster; ``scale = 0`` is a dead one)."""

    input: int
    scale: float = 0.5
    t: float = 0.0

    def __post_init__(self) -> None:
        if not np.isfinite(float(self.scale)):
            raise fail("ScaledThruster.scale", "a finite factor", self.scale)

    def actuator(self, t, u):  # noqa: D102
        if t + 1e-12 < self.t:
            return u
        out = u.copy()
        out[self.input] = self.scale * out[self.input]
        return out


@dataclass(frozen=True)
class NoiseScale(Fault):
    """The truth's measurement noise is ``factor`` times the noise the estimator assumes."""

    factor: float = 5.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.factor) and self.factor > 0):
            raise fail("NoiseScale.factor", "a finite positive factor", self.factor)

    @property
    def noise_factor(self) -> float:  # type: ignore[override]
        return float(self.factor)


class FaultSet:
    """The faults of one run, applied in order, each with its own random stream.

    Parameters
    ----------
    faults : sequence of Fault
    seed : int
        The run's seed; fault ``i`` draws from ``default_rng([seed, 104729, i])``.
    nu : int
        Input dimension (checks the actuator faults' indices).
    """

    def __init__(self, faults: Sequence[Fault], seed: int, nu: int) -> None:
        self.faults = list(faults)
        for f in self.faults:
            if not isinstance(f, Fault):
                raise fail("faults", "fimrs.faults.Fault objects", type(f).__name__)
            if isinstance(f, StuckThruster | ScaledThruster) and not 0 <= f.input < nu:
                name = type(f).__name__
                raise fail(f"{name}.input", f"an input index in [0, {nu})", f.input)
        self.rngs = [np.random.default_rng([seed, 104729, i]) for i in range(len(self.faults))]
        self.noise_factor = float(np.prod([f.noise_factor for f in self.faults]))

    def measurement(self, t0: float, t: float, y: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """Apply every measurement fault to the measurement at ``t`` (the previous at ``t0``)."""
        for f, rng in zip(self.faults, self.rngs, strict=True):
            y = f.measurement(t0, t, y, sigma, rng)
        return y

    def actuator(self, t: float, u: np.ndarray) -> np.ndarray:
        """Apply every actuator fault."""
        for f in self.faults:
            u = f.actuator(t, u)
        return u
