"""The closed loop: the paper's Param-Plan algorithm.

Three rates nest (all fixed by the :class:`~fimrs.scenario.Scenario`):

* the **truth** is a :class:`~fimrs.plant.Plant` stepped with the applied input held over
  each measurement interval: by default the model with the true θ, integrated by RK4 at
  the fine step ``[truth].dt`` (``[plant] kind = "model"``), or MuJoCo at that step
  (``kind = "mujoco"``);
* the **UKF** predicts and updates at the measurement rate ``[estimator].rate_hz`` from the
  applied input, the true pose (the paper assumes it from "independent sensor fusion") and the
  measured velocities ``y = [v, ω] + w_y``, ``w_y ~ N(0, Σ_truth)`` (the sensor's noise,
  :attr:`~fimrs.scenario.Scenario.truth_Sigma`; the UKF's ``R`` and the planner's ``Sigma``
  are the estimator's ``Sigma``, the same unless ``[truth]`` sets its own noise);
* the **NMPC** plans at ``1/[planner].dt`` from the true state with the latest ``θ̂, P_θ``
  (or the frozen initial guess and prior when ``update=False``), and its first input is held
  over the planning interval.

::

    for k = 0, 1, ...:                              # Param-Plan, one planning interval
        u_k  = NmpcStep(x_k, θ̂_k, P_k)               # γ from the schedule (0 if info=False)
        for j in 1..n_meas:                          # measurement intervals
            apply the scenario's events that are due  # grasp, new goal, thruster fault
            x      = plant.step(u_k, dt_meas)
            θ̂, P  = ParamEst(θ̂, P, y = C x + w_y, u_k)  # y not finite: predict only
        stop if x ∈ X_g (and the scenario says so)
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from fimrs.events import EventRunner, GraspEvent
from fimrs.faults import Fault, FaultSet
from fimrs.metrics import (
    detector_warnings,
    estimator_health,
    goal_errors,
    health_warnings,
    in_goal_region,
    result_change_metrics,
    summarize,
    upgrade_metrics,
)
from fimrs.plant import ModelPlant, Plant
from fimrs.scenario import Scenario

__all__ = [
    "SimResult",
    "simulate",
    "run_loop",
    "build_planner",
    "build_estimator",
    "build_plant",
    "Estimator",
]

PLANNERS = ("rti", "sqp", "ipopt")


class Estimator(Protocol):
    """What the loop needs from a parameter estimator (``fimrs.UKF`` satisfies it)."""

    @property
    def theta(self) -> np.ndarray: ...

    @property
    def P_theta(self) -> np.ndarray: ...

    @property
    def theta_std(self) -> np.ndarray: ...

    @property
    def nis(self) -> float: ...

    def predict(self, u: np.ndarray, dt: float, pose: np.ndarray) -> Any: ...

    def update(self, y: np.ndarray) -> Any: ...

    # An announced grasp event also calls
    # ``reset_parameters(theta=None, P_theta=...)`` (keep θ̂, restart P_θ).
    # Read when present (a change detector, fimrs.UKF's): ``detector_state`` (a dict or
    # None), ``events`` (its alarms, each with the index ``update`` of the measurement
    # update that raised it, gated updates included) and ``n_updates``.


def _gamma_schedule(scenario: Scenario, info: bool) -> Any:
    from fimrs import gamma

    g = scenario.planner.gamma
    if not info or g.scale == 0.0:
        return gamma.zero()
    match g.kind:
        case "zero":
            return gamma.zero()
        case "constant":
            return gamma.constant(g.value * g.scale)
        case "covariance":
            return gamma.covariance(g.value * g.scale, scenario.estimator.theta_std0)
        case _:
            return gamma.paper(g.tau, g.scale)


def _info_scale(scale: str | tuple[float, ...]) -> Any:
    """The planner's ``info_scale`` of the scenario's: "nominal", None or an array."""
    if isinstance(scale, tuple):
        return np.asarray(scale, dtype=float)
    return "nominal" if scale == "nominal" else None


def build_planner(scenario: Scenario, *, info: bool = True, planner: str = "rti") -> Any:
    """The scenario's NMPC: ``fimrs.NMPC`` (``"rti"``/``"sqp"``) or the casadi/IPOPT
    reference ``fimrs.reference.CasadiNMPC`` (``"ipopt"``).

    Parameters
    ----------
    scenario : Scenario
        Its ``[planner]`` gives the horizon, weights, bounds, information term, keep-out
        spheres, time limit and excitation; its estimator's noise gives ``Sigma``.
    info : bool
        The scenario's γ schedule (True) or γ = 0.
    planner : {"rti", "sqp", "ipopt"}
        ``fimrs.NMPC``'s mode, or IPOPT (which ignores ``excitation``).

    Returns
    -------
    fimrs.NMPC or fimrs.reference.CasadiNMPC
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner: expected one of {PLANNERS}, got {planner!r}")
    p = scenario.planner
    kwargs: dict[str, Any] = {
        "horizon": p.horizon,
        "dt": p.dt,
        "Q": np.diag(p.Q),
        "R": np.diag(p.R),
        "Q_terminal": None if p.Q_terminal is None else np.diag(p.Q_terminal),
        "u_min": np.asarray(p.u_min),
        "u_max": np.asarray(p.u_max),
        "Sigma": scenario.Sigma,
        "gamma": _gamma_schedule(scenario, info),
        "goal": scenario.x_goal,
        "criterion": p.criterion,
        "accumulate": p.accumulate,
        "substeps": p.substeps,
        "measurements_per_step": float(scenario.measurements_per_step),
        "info_scale": _info_scale(p.info_scale),
        "info_mask": None if p.info_mask is None else np.asarray(p.info_mask, dtype=bool),
        "keep_out": [(np.asarray(k.center), k.radius) for k in p.keep_out],
        "time_limit": p.time_limit,
        "excitation": p.excitation,
    }
    if p.max_iter is not None:
        kwargs["max_iter"] = p.max_iter
    if p.tol is not None:
        kwargs["tol"] = p.tol
    model = scenario.build_model()
    if planner == "ipopt":
        from fimrs.reference import CasadiNMPC

        return CasadiNMPC(model, **kwargs)
    from fimrs import NMPC

    return NMPC(model, mode=planner, **kwargs)


def _ukf_process_noise(scenario: Scenario) -> np.ndarray:
    """The UKF's ``Q``: a fraction of the measurement noise on the velocities, and a random
    walk on each parameter relative to ``theta0`` (to ``theta_std0`` for a parameter that
    may take either sign, whose ``theta0`` may be zero)."""
    e = scenario.estimator
    nm = scenario.model.nmeasured
    size = np.asarray(e.theta_std0, dtype=float).copy()
    positive = list(scenario.model.describe().positive)
    size[positive] = np.asarray(e.theta0)[positive]
    q = np.concatenate(
        [
            e.velocity_process_fraction * np.diag(scenario.Sigma)[:nm],
            np.square(e.param_process_std * size),
        ]
    )
    return np.diag(q)


def build_estimator(scenario: Scenario) -> Estimator:
    """The scenario's ``fimrs.UKF``, started at the initial guess and the (known) start
    velocity with the measurement noise as its uncertainty, with the scenario's
    innovation gate (``gate``, ``reacquire``), consistency window and
    ``fimrs.ChangeDetector`` if it has ``[estimator.detector]``.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    fimrs.UKF
    """
    from fimrs import UKF

    e = scenario.estimator
    model = scenario.build_model()
    kwargs: dict[str, Any] = {
        "velocity0": scenario.x0[list(model.measured)],
        "P_velocity0": scenario.Sigma,
        "Q": _ukf_process_noise(scenario),
        "R": scenario.Sigma,
        "substeps": e.substeps,
        "gate": e.gate,
        "reacquire": e.reacquire,
        "nis_window": e.nis_window,
    }
    for name in ("alpha", "beta", "kappa"):
        if getattr(e, name) is not None:
            kwargs[name] = getattr(e, name)
    if e.detector is not None:
        kwargs["detector"] = e.detector.build()
    return UKF(model, np.asarray(e.theta0), scenario.P_theta0, **kwargs)


def build_plant(scenario: Scenario) -> Plant:
    """The scenario's truth: :class:`~fimrs.plant.ModelPlant` (``[plant] kind = "model"``)
    or :class:`~fimrs.plant.MujocoPlant` (``"mujoco"``, with the grasp events' payloads
    built in), with the true θ at the step ``[truth].dt``."""
    return _PLANTS[scenario.plant.kind](scenario)


def _model_plant(scenario: Scenario) -> Plant:
    theta = np.asarray(scenario.truth.theta)
    return ModelPlant(scenario.build_model(), theta, scenario.truth.dt)


def _mujoco_plant(scenario: Scenario) -> Plant:
    from fimrs.plant import MujocoPlant

    payloads = [e.payload for e in scenario.events if isinstance(e, GraspEvent)]
    theta = np.asarray(scenario.truth.theta)
    return MujocoPlant(scenario.build_model(), theta, scenario.truth.dt, payloads=payloads)


#: The plant of each ``[plant] kind``.
_PLANTS = {"model": _model_plant, "mujoco": _mujoco_plant}


#: The detector's statistics recorded per measurement (``UKF.detector_state`` keys).
_DETECTOR_KEYS = ("glr", "glr_threshold", "nis_sum", "nis_threshold")
#: The optional arrays of parameter changes: the estimator's covariance, the detector's.
_CHANGE_ARRAYS = ("theta_cov", *_DETECTOR_KEYS)
#: The optional planning-rate arrays: the unweighted information criterion of each plan and
#: (with ``keep_horizons``) the planned inputs and states of each plan.
_HORIZON_ARRAYS = ("horizon_u", "horizon_x")
_PLAN_OPTIONAL = ("information", *_HORIZON_ARRAYS)

#: The planning-rate arrays of a result (one row per plan).
_PLAN_ARRAYS = (
    "t_plan",
    "u_plan",
    "gamma",
    "cost",
    "tracking_cost",
    "info_cost",
    "solve_time",
    "iterations",
    "theta_planner",
)


@dataclass
class SimResult:
    """Every time series of one closed-loop run, its summary metrics, and how it was made.

    Measurement-rate series (``T`` measurement intervals): ``t (T+1,)``, ``x (T+1, nx)``
    (truth), ``u (T, nu)`` (applied over ``[t_i, t_{i+1})``), ``y (T, nm)`` (measurements at
    ``t_{i+1}``), ``theta_hat, theta_std (T+1, nθ)`` (estimator; row 0 is the prior), ``nis (T,)``.

    Planning-rate series (``K`` planning steps): ``t_plan``, ``u_plan (K, nu)``, ``gamma``,
    ``cost``, ``tracking_cost``, ``info_cost`` (``γ Σ crit``), ``solve_time`` (s),
    ``iterations``, ``status`` (strings), ``theta_planner (K, nθ)`` (the θ the planner used),
    ``information (K,)`` (the unweighted criterion ``Σ crit`` of each plan's inputs with the
    planner's θ and prior, the plan's ``information``: informative also when ``γ = 0``).
    With ``keep_horizons``: ``horizon_u (K, N, nu)`` and ``horizon_x (K, N+1, nx)``, the
    planned inputs and predicted states of every plan (empty otherwise).

    Estimator health: ``gated (T,)`` (the measurement failed the estimator's innovation
    gate), ``dropped (T,)`` (the measurement was not finite and was skipped),
    ``consistent (K,)`` (the estimator's windowed consistency test passed before each plan;
    all True for an estimator without one). ``u`` is the commanded input; with an actuator
    fault the truth received ``u_applied``.

    The truth over time: ``theta_truth (T+1, nθ)`` (the plant's parameters at each sample;
    they change at a grasp) and ``x_goal (T+1, nx)`` (the goal in effect); ``events`` lists
    what the scenario's events did and when (dicts with ``t``, ``t_event``, ``kind`` and
    the details). :attr:`theta_true` is the initial truth ``[truth].theta``.

    Parameter changes: ``theta_cov (T+1, nθ, nθ)`` (the estimator's ``P_θ``); the change
    detector's statistics after each measurement ``glr, glr_threshold, nis_sum,
    nis_threshold (T,)`` (``UKF.detector_state``; NaN without a detector, and ``nis_sum``
    until its window is full); ``detections`` lists its alarms (the dicts of
    ``UKF.events`` with ``t``, the time of the measurement that raised it, and ``sample``,
    its index in ``t``).

    Results saved before any of these existed load with them empty (and :attr:`errors`
    uses the scenario's goal).
    """

    scenario: Scenario
    options: dict[str, Any]
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    theta_hat: np.ndarray
    theta_std: np.ndarray
    nis: np.ndarray
    t_plan: np.ndarray
    u_plan: np.ndarray
    gamma: np.ndarray
    cost: np.ndarray
    tracking_cost: np.ndarray
    info_cost: np.ndarray
    solve_time: np.ndarray
    iterations: np.ndarray
    status: list[str]
    theta_planner: np.ndarray
    metrics: dict[str, Any] = field(default_factory=dict)
    gated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    dropped: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    consistent: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    u_applied: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    theta_truth: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    x_goal: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    events: list[dict[str, Any]] = field(default_factory=list)
    theta_cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    glr: np.ndarray = field(default_factory=lambda: np.zeros(0))
    glr_threshold: np.ndarray = field(default_factory=lambda: np.zeros(0))
    nis_sum: np.ndarray = field(default_factory=lambda: np.zeros(0))
    nis_threshold: np.ndarray = field(default_factory=lambda: np.zeros(0))
    detections: list[dict[str, Any]] = field(default_factory=list)
    information: np.ndarray = field(default_factory=lambda: np.zeros(0))
    horizon_u: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    horizon_x: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))

    _ARRAYS = (
        "t",
        "x",
        "u",
        "y",
        "theta_hat",
        "theta_std",
        "nis",
        *_PLAN_ARRAYS,
    )
    #: Arrays saved when present; results written before they existed load without them.
    _OPTIONAL_ARRAYS = (
        "gated",
        "dropped",
        "consistent",
        "u_applied",
        "theta_truth",
        "x_goal",
        *_CHANGE_ARRAYS,
        *_PLAN_OPTIONAL,
    )

    @property
    def theta_true(self) -> np.ndarray:
        """The initial truth ``[truth].theta`` (see ``theta_truth`` for its series)."""
        return np.asarray(self.scenario.truth.theta, dtype=float)

    @property
    def goal(self) -> np.ndarray:
        """The goal: ``(nx,)`` if it never changed (or was not recorded), else the goal in
        effect at each sample ``(T+1, nx)``."""
        if self.x_goal.shape != self.x.shape or np.all(self.x_goal == self.x_goal[:1]):
            return np.asarray(self.scenario.x_goal)
        return self.x_goal

    @property
    def errors(self) -> dict[str, np.ndarray]:
        """Goal-error series at the measurement rate (see :func:`fimrs.metrics.goal_errors`),
        against the goal in effect at each sample."""
        return goal_errors(self.scenario.model.describe(), self.x, self.goal)

    @property
    def in_goal(self) -> np.ndarray:
        """Boolean series: the truth state is inside the goal region."""
        return in_goal_region(self.errors, self.scenario.goal_region)

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<path>.npz`` (arrays) and ``<path>.json`` (scenario, options, statuses,
        metrics) atomically.

        Parameters
        ----------
        path : str or Path
            The common name of the two files. Only a literal trailing ``.npz`` or ``.json``
            is removed; any other dot is part of the name (``"d/seed.1"`` writes
            ``d/seed.1.npz`` and ``d/seed.1.json``). Missing directories are created.

        Returns
        -------
        tuple of Path
            ``(npz, json)``.

        Notes
        -----
        Both files are first written in full to temporary files in the same directory,
        then renamed over the old pair, so an interrupted save leaves the previous pair
        (if any) in place. The JSON records a format version, a random ``result_id``
        (stored in the npz too) and the npz's SHA-256, which :meth:`load` checks.
        """
        from fimrs import _resultio

        npz, js = _resultio.result_paths(path)
        meta = {
            "scenario": self.scenario.to_dict(),
            "options": self.options,
            "status": self.status,
            "metrics": self.metrics,
            "events": self.events,
            "detections": self.detections,
        }
        names = self._ARRAYS + self._OPTIONAL_ARRAYS
        arrays = {k: np.asarray(getattr(self, k)) for k in names}
        _resultio.write_pair(npz, js, arrays, meta)
        return npz, js

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The common name or either file (same naming rule as :meth:`save`).

        Returns
        -------
        SimResult

        Raises
        ------
        fimrs.FimrsError
            A file of the pair is missing or unreadable, an array is missing or has an
            inconsistent shape, or the npz does not belong to the JSON (different result
            ids or content hash: a mixed or half-written pair).

        Warns
        -----
        UserWarning
            The pair was saved by an older fimrs, without result id and hash: it is loaded
            if it is complete, but its pairing cannot be checked.
        """
        from fimrs import _resultio

        meta, arrays = _resultio.read_pair(path, cls._ARRAYS, optional=cls._OPTIONAL_ARRAYS)
        scenario = Scenario.from_dict(meta["scenario"])
        model = scenario.build_model()
        dims = {
            "nx": model.nx,
            "nu": model.nu,
            "nm": len(model.measured),
            "ntheta": model.ntheta,
        }
        where = str(_resultio.result_paths(path)[0].with_suffix(""))
        _resultio.check_shapes(arrays, len(meta["status"]), dims, where)
        return cls(
            scenario=scenario,
            options=meta["options"],
            status=list(meta["status"]),
            metrics=upgrade_metrics(meta["metrics"]),  # results saved with the old keys
            events=list(meta.get("events", [])),
            detections=list(meta.get("detections", [])),
            **arrays,
        )


def machine() -> str:
    """A one-line description of this machine (CPU model, cores, OS) for reports."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            cpu = next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


@dataclass
class _Series:
    """The measurement-rate series of a run while it is being recorded."""

    t: list[float]
    x: list[np.ndarray]
    u: list[np.ndarray] = field(default_factory=list)
    u_applied: list[np.ndarray] = field(default_factory=list)
    y: list[np.ndarray] = field(default_factory=list)
    truth: list[np.ndarray] = field(default_factory=list)
    goal: list[np.ndarray] = field(default_factory=list)
    theta: list[np.ndarray] = field(default_factory=list)
    std: list[np.ndarray] = field(default_factory=list)
    nis: list[float] = field(default_factory=list)
    gated: list[bool] = field(default_factory=list)
    dropped: list[bool] = field(default_factory=list)
    cov: list[np.ndarray] = field(default_factory=list)
    detector: list[tuple[float, ...]] = field(default_factory=list)
    #: The sample (index in ``t``) of each estimator update, gated ones included.
    update_sample: list[int] = field(default_factory=list)


def _estimate(estimator: Estimator, u: np.ndarray, dt: float, pose: np.ndarray, y: np.ndarray):
    """One estimator step, following the documented pattern for faulty sensors: a
    measurement that is not finite is skipped (predict only). Returns ``(gated, dropped)``."""
    estimator.predict(u, dt, pose)
    if not np.all(np.isfinite(y)):
        return False, True
    return estimator.update(y) is False, False


def _detector_state(estimator: Estimator) -> tuple[float, ...]:
    """The detector's statistics (:data:`_DETECTOR_KEYS`), NaN without a detector."""
    state = getattr(estimator, "detector_state", None)
    if not state:
        return (math.nan,) * len(_DETECTOR_KEYS)
    return tuple(float(state[k]) for k in _DETECTOR_KEYS)


def _detections(estimator: Estimator, ser: _Series, n_before: int) -> list[dict[str, Any]]:
    """The detector's alarms of this run with the time and sample of the measurement
    update that raised each (updates before the run, ``n_before`` of them, excluded)."""
    out = []
    for event in getattr(estimator, "events", []):
        k = int(event["update"]) - n_before
        if 0 <= k < len(ser.update_sample):
            i = ser.update_sample[k]
            out.append({**_jsonable(event), "t": float(ser.t[i]), "sample": i})
    return out


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    """A dict of numbers, strings and lists of numbers, as plain Python values."""
    return {k: (np.asarray(v).tolist() if not isinstance(v, str) else v) for k, v in d.items()}


def _consistent(estimator: Estimator) -> bool:
    """The estimator's windowed consistency verdict (True if it has no monitor)."""
    check = getattr(estimator, "consistency", None)
    return bool(check()["consistent"]) if callable(check) else True


def run_loop(
    scenario: Scenario,
    planner: Any,
    estimator: Estimator,
    *,
    update: bool = True,
    seed: int = 0,
    progress: bool = False,
    options: dict[str, Any] | None = None,
    faults: Sequence[Fault] = (),
    plant: Plant | None = None,
    keep_horizons: bool = False,
) -> SimResult:
    """Run Param-Plan with the given planner and estimator objects.

    :func:`simulate` builds fimrs's own; benchmarks pass reference implementations with the
    same ``solve(x, theta, P_theta, t)`` and ``predict(u, dt, pose)``/``update(y)`` interfaces.

    Parameters
    ----------
    scenario : Scenario
    planner : object
        ``planner.solve(x, theta, P_theta, t=t)`` returning a plan (see ``fimrs.NMPC``);
        ``planner.set_goal(x_goal)`` for a scenario with goal events.
    estimator : Estimator
        With ``reset_parameters(theta=None, P_theta=...)`` for a scenario with an
        announced grasp.
    update : bool
        Feed the estimator's latest ``θ̂, P_θ`` to the planner; otherwise the initial guess and
        prior are used throughout (the estimator still runs and is recorded).
    seed : int
        Seed of the measurement noise; everything else is deterministic.
    progress : bool
        Show a tqdm progress bar over planning steps.
    options : dict, optional
        Recorded in the result.
    faults : sequence of fimrs.faults.Fault, optional
        Sensor, actuator and noise faults to inject (see :mod:`fimrs.faults`). A measurement
        that is not finite (a dropout) is skipped: the estimator predicts without updating.
        The scenario's thruster-fault events are added after these.
    plant : Plant, optional
        The truth (default :func:`build_plant` of the scenario); it is reset to the
        scenario's start.
    keep_horizons : bool
        Also record every plan's inputs and predicted states (``SimResult.horizon_u``,
        ``horizon_x``; the plan's ``u`` and ``x``).
    """
    sc = scenario
    model = sc.build_model()
    plant = build_plant(sc) if plant is None else plant
    events = EventRunner(
        sc.events,
        plant=plant,
        planner=planner,
        estimator=estimator,
        model=model,
        theta_std0=sc.estimator.theta_std0,
        x_goal=sc.x_goal,
    )
    injected = FaultSet([*faults, *events.faults()], seed, model.nu)
    sigma_y = np.sqrt(np.diag(sc.truth_Sigma))  # the sensor's noise (the UKF assumes sc.Sigma)
    noise = injected.noise_factor * sigma_y
    rng = np.random.default_rng(seed)
    x = plant.reset(sc.x0.copy())
    ser = _Series(t=[0.0], x=[x.copy()])
    _record_truth(ser, plant, events)
    ser.theta.append(np.array(estimator.theta))
    ser.std.append(np.array(estimator.theta_std))
    ser.cov.append(np.array(estimator.P_theta, dtype=float))
    n_before = int(getattr(estimator, "n_updates", 0))
    rec: dict[str, list[Any]] = {k: [] for k in _PLAN_SERIES}
    if not keep_horizons:
        for k in _HORIZON_ARRAYS:
            del rec[k]
    n_plan = int(round(sc.t_final / sc.planner.dt))

    from tqdm.auto import tqdm

    bar = tqdm(total=n_plan, disable=not progress, desc=sc.name, unit="plan", leave=False)
    try:
        for k in range(n_plan):
            t = k * sc.planner.dt
            if update:
                theta_p, P_p = np.array(estimator.theta), np.array(estimator.P_theta)
            else:
                theta_p, P_p = np.asarray(sc.estimator.theta0), sc.P_theta0
            rec["consistent"].append(_consistent(estimator))
            u = _plan(planner, x, theta_p, P_p, t, rec)
            for j in range(sc.measurements_per_step):
                tj = t + j * sc.dt_meas
                events.fire(tj)
                pose = x[np.asarray(model.pose_indices)].copy()
                u_true = injected.actuator(tj, u)
                x = plant.step(u_true, sc.dt_meas)
                y = x[np.asarray(model.measured)] + noise * rng.standard_normal(noise.size)
                y = injected.measurement(ser.t[-1], tj + sc.dt_meas, y, sigma_y)
                gated, dropped = _estimate(estimator, u, sc.dt_meas, pose, y)
                _record(ser, estimator, tj + sc.dt_meas, x, u, u_true, y, gated, dropped)
                _record_truth(ser, plant, events)
            bar.update(1)
            if _stop(sc, model, x, events):
                break
    finally:
        bar.close()
    options = {**(options or {}), "update": update, "seed": seed, "plant": type(plant).__name__}
    detections = _detections(estimator, ser, n_before)
    return _result(sc, model, ser, rec, options=options, events=events.log, detections=detections)


def _stop(sc: Scenario, model: Any, x: np.ndarray, events: EventRunner) -> bool:
    """The scenario stops at the goal, the state is in the goal region in effect, and no
    goal event is still to come."""
    if not sc.goal_region.stop or events.goal_pending:
        return False
    err = goal_errors(model, x[None, :], events.x_goal)
    return bool(in_goal_region(err, sc.goal_region)[0])


def _record_truth(ser: _Series, plant: Plant, events: EventRunner) -> None:
    """Append the truth's parameters and the goal in effect at the newest sample."""
    ser.truth.append(np.array(plant.theta, dtype=float))
    ser.goal.append(events.x_goal.copy())


#: Every series recorded per plan: the saved arrays, the statuses, the consistency verdicts.
_PLAN_SERIES = (*_PLAN_ARRAYS, *_PLAN_OPTIONAL, "status", "consistent")


def _plan(
    planner: Any, x: np.ndarray, theta: np.ndarray, P: np.ndarray, t: float, rec: dict
) -> np.ndarray:
    """Solve one plan, record it, and return the input to apply."""
    t0 = time.perf_counter()
    plan = planner.solve(x, theta, P, t=t)
    wall = time.perf_counter() - t0
    u = np.asarray(plan.u0, dtype=float).copy()
    rec["t_plan"].append(t)
    rec["u_plan"].append(u)
    rec["gamma"].append(float(plan.gamma))
    rec["cost"].append(float(plan.cost))
    rec["tracking_cost"].append(float(plan.tracking_cost))
    rec["info_cost"].append(float(plan.info_cost))
    rec["solve_time"].append(float(getattr(plan, "solve_time", wall)))
    rec["iterations"].append(int(plan.iterations))
    rec["status"].append(str(plan.status))
    rec["theta_planner"].append(np.array(theta, dtype=float))
    rec["information"].append(_plan_information(planner, plan, x, theta, P, t))
    if "horizon_u" in rec:
        rec["horizon_u"].append(np.array(plan.u, dtype=float))
        rec["horizon_x"].append(np.array(plan.x, dtype=float))
    return u


def _plan_information(
    planner: Any, plan: Any, x: np.ndarray, theta: np.ndarray, P: np.ndarray, t: float
) -> float:
    """The unweighted criterion ``Σ crit`` of the plan's inputs: the plan's ``information``
    (``fimrs.NMPC`` and the casadi reference compute it also when ``γ = 0``), else the
    planner's ``evaluate`` of its inputs, else NaN."""
    value = getattr(plan, "information", None)
    if value is None and callable(getattr(planner, "evaluate", None)):
        value = planner.evaluate(x, theta, P, plan.u, t)[2]
    return math.nan if value is None else float(value)


def _record(
    ser: _Series,
    estimator: Estimator,
    t: float,
    x: np.ndarray,
    u: np.ndarray,
    u_true: np.ndarray,
    y: np.ndarray,
    gated: bool,
    dropped: bool,
) -> None:
    """Append one measurement step to the series."""
    ser.t.append(t)
    ser.x.append(x.copy())
    ser.u.append(u)
    ser.u_applied.append(np.asarray(u_true, dtype=float))
    ser.y.append(y)
    ser.theta.append(np.array(estimator.theta))
    ser.std.append(np.array(estimator.theta_std))
    ser.cov.append(np.array(estimator.P_theta, dtype=float))
    ser.nis.append(float(estimator.nis))
    ser.gated.append(gated)
    ser.dropped.append(dropped)
    ser.detector.append(_detector_state(estimator))
    if not dropped:
        ser.update_sample.append(len(ser.t) - 1)


def _result(
    sc: Scenario,
    model: Any,
    ser: _Series,
    rec: dict[str, list[Any]],
    options: dict[str, Any],
    events: list[dict[str, Any]],
    detections: list[dict[str, Any]],
) -> SimResult:
    """Assemble the SimResult and its metrics."""
    nu, nm, nth = model.nu, len(model.measured), model.ntheta
    arrays = {k: np.asarray(v) for k, v in rec.items() if k != "status"}
    for k in _HORIZON_ARRAYS:
        if k in arrays and arrays[k].ndim != 3:  # no plan at all
            arrays[k] = np.zeros((0, 0, 0))
    stats = np.asarray(ser.detector, dtype=float).reshape(-1, len(_DETECTOR_KEYS))
    arrays.update({k: stats[:, j].copy() for j, k in enumerate(_DETECTOR_KEYS)})
    result = SimResult(
        scenario=sc,
        options={**options, "machine": machine()},
        t=np.asarray(ser.t),
        x=np.asarray(ser.x),
        u=np.asarray(ser.u).reshape(-1, nu),
        u_applied=np.asarray(ser.u_applied).reshape(-1, nu),
        y=np.asarray(ser.y).reshape(-1, nm),
        theta_hat=np.asarray(ser.theta),
        theta_std=np.asarray(ser.std),
        nis=np.asarray(ser.nis),
        gated=np.asarray(ser.gated, dtype=bool),
        dropped=np.asarray(ser.dropped, dtype=bool),
        theta_truth=np.asarray(ser.truth).reshape(len(ser.t), -1),
        x_goal=np.asarray(ser.goal).reshape(len(ser.t), -1),
        theta_cov=np.asarray(ser.cov, dtype=float).reshape(len(ser.t), nth, nth),
        status=rec["status"],
        events=events,
        detections=detections,
        **arrays,
    )
    result.metrics = summarize(
        model=model,
        t=result.t,
        x=result.x,
        u=result.u_applied,
        x_goal=result.goal,
        region=sc.goal_region,
        theta_true=result.theta_truth,
        theta_hat=result.theta_hat,
        theta_std=result.theta_std,
        param_names=list(model.param_names),
        input_names=list(model.input_names),
        nis=result.nis,
        solve_time=result.solve_time,
        iterations=result.iterations,
        status=result.status,
    )
    result.metrics["estimator"] = estimator_health(
        nis=result.nis,
        gated=result.gated,
        dropped=result.dropped,
        consistent=result.consistent,
        ny=nm,
    )
    result.metrics["warnings"] = health_warnings(result.metrics["estimator"])
    detector = sc.estimator.detector
    if detector is not None:
        holdoff = detector.holdoff if detector.holdoff is not None else detector.window
        result.metrics["warnings"] += detector_warnings(
            [d["t"] for d in result.detections], holdoff / sc.estimator.rate_hz
        )
    if _tracks_changes(sc):
        result.metrics["changes"] = result_change_metrics(result)
    return result


def _tracks_changes(sc: Scenario) -> bool:
    """The scenario's parameters change (a grasp) or its estimator watches for changes."""
    return sc.estimator.detector is not None or any(isinstance(e, GraspEvent) for e in sc.events)


def simulate(
    scenario: Scenario | str | Path,
    *,
    info: bool = True,
    update: bool = True,
    seed: int = 0,
    planner: str = "rti",
    progress: bool = False,
    faults: Sequence[Fault] = (),
    keep_horizons: bool = False,
) -> SimResult:
    """Simulate the scenario's closed loop (the paper's Param-Plan).

    Parameters
    ----------
    scenario : Scenario, str or Path
        A scenario, or a name/path for :func:`fimrs.load_scenario`.
    info : bool
        Information weighting on (the scenario's γ schedule) or off (γ = 0).
    update : bool
        Plan with the UKF's latest ``θ̂, P_θ`` (True) or the frozen initial guess (False).
    seed : int
        Measurement-noise seed; the same seed gives the same result (except wall-clock
        solve times).
    planner : {"rti", "sqp", "ipopt"}
        ``fimrs.NMPC`` mode, or the casadi/IPOPT reference planner.
    progress : bool
        Show a progress bar.
    faults : sequence of fimrs.faults.Fault, optional
        Sensor, actuator and noise faults to inject (see :mod:`fimrs.faults`).
    keep_horizons : bool
        Also record every plan's planned inputs and predicted states
        (``SimResult.horizon_u (K, N, nu)``, ``horizon_x (K, N+1, nx)``).

    Returns
    -------
    SimResult

    Raises
    ------
    fimrs.FimrsError
        Bad scenario or settings (a ``ValueError``).
    fimrs.NumericalError
        The estimator's covariance lost positive definiteness; planner failures are not
        raised but recorded in ``SimResult.status``.
    """
    from fimrs.scenario import load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    nmpc = build_planner(sc, info=info, planner=planner)
    ukf = build_estimator(sc)
    return run_loop(
        sc,
        nmpc,
        ukf,
        update=update,
        seed=seed,
        progress=progress,
        options={"info": info, "planner": planner, "faults": [repr(f) for f in faults]},
        faults=faults,
        keep_horizons=keep_horizons,
    )
