"""Scenarios as data: typed, validated descriptions of one closed-loop experiment.

A scenario is a TOML file (the shipped ones live in ``fimrs/scenarios/``) with the
sections ``[model]``, ``[truth]``, ``[start]``, ``[goal]``, ``[goal_region]``,
``[estimator]``, ``[planner]`` and ``[planner.gamma]``, the optional ``[plant]``,
``[[events]]`` (see :mod:`fimrs.events`), ``[estimator.detector]`` (a detector of
unannounced parameter changes, :class:`DetectorSpec`), ``[metrics]`` (when an estimate
counts as recovered after a change, :class:`ToleranceSpec`) and ``[claims]`` (thresholds
that ``fimrs compare`` checks, :class:`ClaimsSpec`), plus the top-level keys ``name``,
``description`` and ``t_final``. :func:`load_scenario` turns it into a frozen
:class:`Scenario`; every unknown key and every bad value raises a :class:`ScenarioError`
that names the key (``[planner].horizon: expected an integer >= 1, got -3``). The keys each
table accepts, with their meaning, unit, default and allowed values, are those of
:mod:`fimrs.scenario_schema` (rendered as the scenario reference, ``fimrs scenario
reference``).

States are written the way people describe them, read through the model's description
(:mod:`fimrs.models`): a position, an attitude as an axis and an angle in degrees (a model
with a quaternion, RigidBody6) or a heading in degrees (a model with one angle state,
Planar3), and the linear and angular velocities, so that the files read like the paper's
text, not like quaternions. Any model also accepts the plain state vector
(``state = [...]``, ``nx`` numbers, a unit quaternion where the model has one).

``[model]`` names a built-in model (``kind = "RigidBody6"``) or a model of your own:
``kind = "python"``, ``path = "robot.py"`` (relative to the scenario file),
``factory = "make_model"`` and an optional ``options = {...}`` table of keyword arguments;
the factory returns a model object (e.g. a :class:`fimrs.CasadiModel`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from fimrs import inertia, models
from fimrs._core import FimrsError
from fimrs.events import EVENT_KINDS, Event, GoalEvent, GraspEvent, ThrusterFaultEvent
from fimrs.models import MODEL_KINDS, ModelDescription
from fimrs.plant import is_rigid_body
from fimrs.scenario_schema import section_keys

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

__all__ = [
    "ScenarioError",
    "ModelSpec",
    "TruthSpec",
    "StateSpec",
    "GoalRegion",
    "EstimatorSpec",
    "GammaSpec",
    "PlannerSpec",
    "KeepOutSpec",
    "PlantSpec",
    "PLANT_KINDS",
    "DetectorSpec",
    "ToleranceSpec",
    "ClaimsSpec",
    "Scenario",
    "load_scenario",
    "list_scenarios",
    "scenario_path",
    "scenario_file",
    "nonphysical_theta",
    "nested_overrides",
    "NOISE_STD_BOUNDS",
]

GAMMA_KINDS = ("paper", "constant", "zero", "covariance")
#: The ``[plant] kind`` (the model's own RK4, or MuJoCo; fimrs.plant), and whether it
#: simulates rigid bodies only.
_PLANT_RIGID_ONLY = {"model": False, "mujoco": True}
PLANT_KINDS = tuple(_PLANT_RIGID_ONLY)


class ScenarioError(FimrsError):
    """A scenario file or dictionary is malformed; the message names the offending key.

    It pickles as itself (type and message), so it crosses process boundaries intact.
    """

    def __reduce__(self) -> tuple[Any, ...]:
        # explicit, so that it does not depend on how the base class pickles
        return (type(self), self.args, self.__dict__ or None)


Model = ModelDescription


# --------------------------------------------------------------------------- helpers


def _err(where: str, key: str, msg: str) -> ScenarioError:
    return ScenarioError(f"[{where}].{key}: {msg}" if where else f"{key}: {msg}")


def _take(
    section: Mapping[str, Any], where: str, table: str, only: Sequence[str] | None = None
) -> dict[str, Any]:
    """The table ``section`` (``where`` in messages) as a dict, checked for unknown keys.

    The keys allowed are those that :data:`fimrs.scenario_schema.SCHEMA` documents for
    ``table``, or the subset ``only`` of them (the keys that apply to this model or event).
    """
    allowed = _allowed(table, only)
    if not isinstance(section, Mapping):
        raise ScenarioError(f"[{where}]: expected a table, got {type(section).__name__}")
    unknown = [k for k in section if k not in allowed]
    if unknown:
        raise ScenarioError(
            f"[{where}]: unknown key {unknown[0]!r} (allowed: {', '.join(allowed)})"
        )
    return dict(section)


def _allowed(table: str, only: Sequence[str] | None) -> tuple[str, ...]:
    """The documented keys of ``table`` (the subset ``only`` of them, if given)."""
    documented = section_keys(table)
    if only is None:
        return documented
    undocumented = [k for k in only if k not in documented]
    if undocumented:  # a validator that accepts a key the reference does not describe
        raise RuntimeError(f"[{table}] accepts undocumented keys {undocumented}")
    return tuple(only)


def _number(
    d: Mapping[str, Any],
    where: str,
    key: str,
    default: float | None = None,
    *,
    positive: bool = False,
    nonnegative: bool = False,
) -> float:
    if key not in d:
        if default is None:
            raise _err(where, key, "missing required key")
        return float(default)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _err(where, key, f"expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise _err(where, key, f"expected a finite number, got {v!r}")
    if positive and v <= 0:
        raise _err(where, key, f"expected a positive number, got {v!r}")
    if nonnegative and v < 0:
        raise _err(where, key, f"expected a non-negative number, got {v!r}")
    return v


def _optional_number(
    d: Mapping[str, Any], where: str, key: str, *, positive: bool = False
) -> float | None:
    if key not in d:
        return None
    return _number(d, where, key, positive=positive)


def _integer(
    d: Mapping[str, Any], where: str, key: str, default: int | None = None, *, minimum: int = 1
) -> int:
    if key not in d:
        if default is None:
            raise _err(where, key, "missing required key")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise _err(where, key, f"expected an integer >= {minimum}, got {v!r}")
    return int(v)


def _string(
    d: Mapping[str, Any], where: str, key: str, default: str | None, choices: Sequence[str] = ()
) -> str:
    if key not in d:
        if default is None:
            raise _err(where, key, "missing required key")
        return default
    v = d[key]
    if not isinstance(v, str):
        raise _err(where, key, f"expected a string, got {v!r}")
    if choices and v not in choices:
        raise _err(where, key, f"expected one of {', '.join(map(repr, choices))}, got {v!r}")
    return v


def _bool(d: Mapping[str, Any], where: str, key: str, default: bool) -> bool:
    if key not in d:
        return default
    v = d[key]
    if not isinstance(v, bool):
        raise _err(where, key, f"expected true or false, got {v!r}")
    return v


def _vector(
    d: Mapping[str, Any],
    where: str,
    key: str,
    n: int | None,
    default: Sequence[float] | None = None,
    *,
    positive: bool = False,
    nonnegative: bool = False,
) -> tuple[float, ...]:
    if key not in d:
        if default is None:
            raise _err(where, key, "missing required key")
        return tuple(float(x) for x in default)
    v = d[key]
    if isinstance(v, int | float) and not isinstance(v, bool) and n == 1:
        v = [v]
    if not isinstance(v, list | tuple) or not all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in v
    ):
        raise _err(where, key, f"expected a list of numbers, got {v!r}")
    if n is not None and len(v) != n:
        raise _err(where, key, f"expected {n} numbers, got {len(v)}")
    out = tuple(float(x) for x in v)
    if not all(math.isfinite(x) for x in out):
        raise _err(where, key, f"expected finite numbers, got {list(out)}")
    if positive and any(x <= 0 for x in out):
        raise _err(where, key, f"expected positive numbers, got {list(out)}")
    if nonnegative and any(x < 0 for x in out):
        raise _err(where, key, f"expected non-negative numbers, got {list(out)}")
    return out


#: Bounds of a measurement noise standard deviation (m/s or rad/s): below 1e-12 the
#: information ``1/σ²`` of one measurement exceeds 1e24 and the planner's and filter's
#: matrices lose all precision; above 1e6 the sensor measures nothing.
NOISE_STD_BOUNDS = (1e-12, 1e6)
#: The planner's information criteria (``fimrs.info_cost`` accepts either case).
CRITERIA = ("A", "D", "E")
#: The UKF's default innovation gate (``fimrs.UKF(gate=...)``).
DEFAULT_GATE = 0.9999


def nonphysical_theta(model: ModelDescription, theta: Sequence[float]) -> str | None:
    """Why ``theta`` is not a physical parameter vector of ``model``, or None if it is.

    The check reads the model's description: the entries in ``model.positive`` must be
    positive and every constraint ``a @ theta >= 0`` of ``model.constraints`` must hold
    (for RigidBody6 the triangle inequalities ``Ixx + Iyy >= Izz`` and its cyclic
    permutations of the principal inertias, which every rigid body satisfies). See
    :func:`fimrs.models.nonphysical`.
    """
    return models.nonphysical(model, theta)


def _theta(
    d: Mapping[str, Any], where: str, key: str, model: ModelDescription
) -> tuple[float, ...]:
    v = _vector(d, where, key, model.ntheta)
    why = nonphysical_theta(model, v)
    if why is not None:
        raise _err(where, key, f"expected {why}, got {list(v)}")
    return v


def _noise_std(d: Mapping[str, Any], where: str, key: str) -> float:
    v = _number(d, where, key, positive=True)
    lo, hi = NOISE_STD_BOUNDS
    if not lo <= v <= hi:
        raise _err(where, key, f"expected a standard deviation in [{lo:g}, {hi:g}], got {v!r}")
    return v


def _std_vector(d: Mapping[str, Any], where: str, key: str, n: int) -> tuple[float, ...]:
    v = _vector(d, where, key, n, positive=True)
    if not all(math.isfinite(x * x) and x * x >= sys.float_info.min for x in v):
        raise _err(
            where, key, f"expected standard deviations whose squares are finite, got {list(v)}"
        )
    return v


def _criterion(d: Mapping[str, Any], where: str, key: str) -> str:
    v = _string(d, where, key, "A")
    if v.upper() not in CRITERIA:
        raise _err(where, key, f"expected one of 'A', 'D', 'E' (either case), got {v!r}")
    return v.upper()


def _info_scale(d: Mapping[str, Any], where: str, key: str, n: int) -> str | tuple[float, ...]:
    if isinstance(d.get(key), list):
        return _vector(d, where, key, n, positive=True)
    return _string(d, where, key, "nominal", ("nominal", "none"))


def _info_mask(d: Mapping[str, Any], where: str, key: str, n: int) -> tuple[bool, ...] | None:
    mask = d.get(key)
    if mask is None:
        return None
    if not isinstance(mask, list) or len(mask) != n or not all(isinstance(b, bool) for b in mask):
        raise _err(where, key, f"expected {n} booleans, got {mask!r}")
    if not any(mask):
        raise _err(
            where, key, f"expected at least one true entry (a parameter to learn), got {mask!r}"
        )
    return tuple(mask)


def _listify(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _listify(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, tuple | list):
        return [_listify(v) for v in obj]
    return obj


def _merge(base: dict[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in changes.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def nested_overrides(items: Mapping[str, Any] | Sequence[tuple[str, Any]]) -> dict[str, Any]:
    """Dotted keys as the nested changes :meth:`Scenario.updated` takes.

    Parameters
    ----------
    items : mapping or sequence of (key, value) pairs
        ``{"planner.horizon": 20, "t_final": 10.0}``; of two pairs with the same key the
        later one wins.

    Returns
    -------
    dict
        ``{"planner": {"horizon": 20}, "t_final": 10.0}``.

    Raises
    ------
    ScenarioError
        An empty key or key part, or a key that is both a value and a table
        (``planner=1`` with ``planner.horizon=20``).
    """
    pairs = items.items() if isinstance(items, Mapping) else items
    out: dict[str, Any] = {}
    for key, value in pairs:
        parts = str(key).strip().split(".")
        if not all(p.strip() for p in parts):
            raise ScenarioError(f"override key {key!r}: expected dotted names like planner.horizon")
        node = out
        for i, p in enumerate(parts[:-1]):
            node = node.setdefault(p.strip(), {})
            if not isinstance(node, dict):
                raise ScenarioError(
                    f"override key {key!r}: {'.'.join(parts[: i + 1])} is set to a value, "
                    "not a table"
                )
        node[parts[-1].strip()] = value
    return out


# --------------------------------------------------------------------------- sections


#: The ``[model] kind`` of a model defined by a Python file (``path``, ``factory``).
PYTHON_KIND = "python"
#: The ``[model]`` keys of a model defined by a Python file.
_PYTHON_KEYS = ("path", "factory", "options")
#: The ``[model]`` options of the built-in models: key -> (default, choices, what it is).
_BUILTIN_OPTIONS: dict[str, tuple[str, tuple[str, ...], str]] = {
    "force_frame": ("inertial", ("inertial", "body"), "force frame"),
    "inertia": ("principal", ("principal", "full"), "inertia option"),
}


@dataclass(frozen=True)
class ModelSpec:
    """Which dynamics model the truth, estimator and planner share.

    Attributes
    ----------
    kind : str
        The name of a built-in model (:data:`fimrs.models.MODEL_KINDS`: RigidBody6,
        Planar3), or ``"python"`` for a model made by a function in a Python file.
    force_frame : {"inertial", "body"}
        Frame in which the commanded force acts, for the models with that option.
    inertia : {"principal", "full"}
        For RigidBody6: principal inertias (``theta = [m, Ixx, Iyy, Izz]``) or the full
        inertial parameters (``theta = [m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``).
    path : str or None
        For ``kind = "python"``: the Python file, absolute (in the file, relative to the
        scenario file's directory).
    factory : str
        For ``kind = "python"``: the function of that file that returns the model
        (default ``make_model``).
    options : dict
        For ``kind = "python"``: keyword arguments of the factory (a TOML table).

    Notes
    -----
    A Python file's module is loaded once per process and the factory is called once per
    ``(path, factory, options)`` (again only when the file changes): :meth:`build` and
    :meth:`describe` return that one model object. A worker process loads the file again
    from ``path``, so a scenario pickles as its data.
    """

    kind: str
    force_frame: str = "inertial"
    inertia: str = "principal"
    path: str | None = None
    factory: str = "make_model"
    options: dict[str, Any] = field(default_factory=dict, hash=False)

    def build(self) -> Model:
        """Construct a fresh fimrs model object (the factory's model, for a Python file)."""
        if self.path is not None:
            return _python_model(self.path, self.factory, self.options)
        return models.build_model(self.kind, **self._options())

    def describe(self) -> Model:
        """A shared model object of this kind, for reading its description."""
        if self.path is not None:
            return _python_model(self.path, self.factory, self.options)
        return models.describe(self.kind, **self._options())

    def _options(self) -> dict[str, str]:
        return {"force_frame": self.force_frame, "inertia": self.inertia}

    def keys(self) -> tuple[str, ...]:
        """The ``[model]`` keys this model takes besides ``kind``."""
        if self.path is not None:
            return _PYTHON_KEYS
        return models.model_options(self.kind)

    @property
    def ntheta(self) -> int:
        """Number of uncertain parameters."""
        return self.describe().ntheta

    @property
    def nu(self) -> int:
        """Input dimension."""
        return self.describe().nu

    @property
    def nerror(self) -> int:
        """Dimension of the planner's goal error ``e`` (the size of ``Q``)."""
        return models.error_dim(self.describe())

    @property
    def nmeasured(self) -> int:
        """Number of measured (velocity) states."""
        return len(self.describe().measured)


# A Python file's module, by (path, modification time, size); its factory's models, by
# (path, modification time, size, factory, options as JSON).
_MODULES: dict[tuple[str, int, int], Any] = {}
_PY_MODELS: dict[tuple[Any, ...], Any] = {}


def _load_module(path: str) -> tuple[Any, tuple[str, int, int]]:
    """The module of the Python file ``path`` (loaded once per version of the file)."""
    import hashlib
    import importlib.util

    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        raise _err("model", "path", f"no such Python file {str(p)!r}") from None
    if not p.is_file():
        raise _err("model", "path", f"expected a Python file, got the directory {str(p)!r}")
    key = (str(p), st.st_mtime_ns, st.st_size)
    if key in _MODULES:
        return _MODULES[key], key
    digest = hashlib.sha1(str(p).encode("utf-8")).hexdigest()[:12]
    modname = f"_fimrs_model_{p.stem}_{digest}"
    spec = importlib.util.spec_from_file_location(modname, p)
    if spec is None or spec.loader is None:
        raise _err("model", "path", f"cannot load {str(p)!r} as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        sys.modules.pop(modname, None)
        raise _err(
            "model", "path", f"importing {str(p)!r} raised {type(exc).__name__}: {exc}"
        ) from exc
    _MODULES[key] = module
    return module, key


def _python_model(path: str, factory: str, options: Mapping[str, Any]) -> Model:
    """The model that ``factory(**options)`` of the Python file ``path`` returns (cached)."""
    import json

    module, mkey = _load_module(path)
    key = (*mkey, factory, json.dumps(options, sort_keys=True, default=repr))
    if key in _PY_MODELS:
        return _PY_MODELS[key]
    fn = getattr(module, factory, None)
    where = f"{factory}() in {path!r}"
    if not callable(fn):
        raise _err(
            "model",
            "factory",
            f"{str(path)!r} has no function {factory!r}"
            + ("" if fn is None else f" (it is of type {type(fn).__name__})"),
        )
    try:
        model = fn(**copy.deepcopy(dict(options)))
    except Exception as exc:
        raise _err("model", "factory", f"{where} raised {type(exc).__name__}: {exc}") from exc
    if not models.is_model(model):
        missing = [a for a in models._ATTRIBUTES if not hasattr(model, a)]
        raise _err(
            "model",
            "factory",
            f"{where} returned {type(model).__name__}, expected a fimrs model (the "
            f"attributes of fimrs.models.ModelDescription; missing: {', '.join(missing)})",
        )
    _PY_MODELS[key] = model
    return model


@dataclass(frozen=True)
class TruthSpec:
    """The simulated robot.

    Attributes
    ----------
    theta : tuple of float
        True parameters in the model's order (``[m, Ixx, Iyy, Izz]`` or ``[m, Izz]``;
        ``[m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` for RigidBody6 with
        ``inertia = "full"``): physical as the model describes it (``positive`` and
        ``constraints``: for RigidBody6 principal inertias of a rigid body, ``Ixx + Iyy >=
        Izz`` and its cyclic permutations; with full inertia, an inertia tensor that is
        positive definite with eigenvalues satisfying them).
    dt : float
        Fine RK4 step of the truth simulation (s); must divide the measurement interval.
    velocity_noise_std, angular_velocity_noise_std : float or None
        The noise σ of the simulated sensor's linear (m/s) and angular (rad/s) velocities;
        None: the estimator's (``[estimator].velocity_noise_std``, ...), so that the
        filter's noise model is right.
    """

    theta: tuple[float, ...]
    dt: float = 0.01
    velocity_noise_std: float | None = None
    angular_velocity_noise_std: float | None = None


@dataclass(frozen=True)
class StateSpec:
    """A state written the way people describe it, or as a plain vector.

    Attributes
    ----------
    position : tuple of float
        The position states ``model.positions`` (3 for RigidBody6, 2 for Planar3; m).
    axis, angle_deg : tuple of float, float
        The attitude as a rotation of ``angle_deg`` about ``axis`` (normalized on load), for
        a model with a quaternion (RigidBody6).
    heading_deg : float
        The angle state, for a model with one (Planar3's heading ψ).
    velocity, angular_velocity : tuple of float
        Linear (inertial) and angular (body) velocity: the measured states, one linear
        velocity per position axis first (:func:`fimrs.models.linear_velocities`).
    state : tuple of float or None
        The whole state vector (``nx`` numbers); when given, the other fields are unused.
    """

    position: tuple[float, ...] = ()
    velocity: tuple[float, ...] = ()
    angular_velocity: tuple[float, ...] = ()
    axis: tuple[float, ...] = (0.0, 0.0, 1.0)
    angle_deg: float = 0.0
    heading_deg: float = 0.0
    state: tuple[float, ...] | None = None

    def vector(self, model: ModelDescription) -> np.ndarray:
        """The state in the model's layout (``[r, q, v, ω]`` or ``[px, py, ψ, vx, vy, ωz]``).

        States the description does not name (neither position, quaternion, angle nor
        measured) are zero; give ``state`` for those.
        """
        if self.state is not None:
            return np.array(self.state, dtype=float)
        x = np.zeros(model.nx)
        x[list(model.positions)] = self.position
        q = model.quaternion
        if q is not None:
            axis = np.asarray(self.axis) / np.linalg.norm(self.axis)
            half = 0.5 * math.radians(self.angle_deg)
            x[q : q + 4] = np.concatenate([axis * math.sin(half), [math.cos(half)]])
        if len(model.angles) == 1:
            x[model.angles[0]] = math.radians(self.heading_deg)
        x[models.linear_velocities(model)] = self.velocity
        x[models.angular_velocities(model)] = self.angular_velocity
        return x

    def to_dict(self, model: ModelDescription) -> dict[str, Any]:
        """The keys that describe this state for ``model`` (what :func:`load_scenario`
        reads back)."""
        if self.state is not None:
            return {"state": list(self.state)}
        keys = _state_keys(model)
        return {k: _listify(v) for k, v in dataclasses.asdict(self).items() if k in keys}


@dataclass(frozen=True)
class GoalRegion:
    """The goal region X_g: the loop stops once the state is inside it (if ``stop``).

    Attributes
    ----------
    position_tol : float
        Position error bound (m).
    attitude_tol_deg : float
        Attitude (or heading) error bound (deg).
    velocity_tol, angular_velocity_tol : float or None
        Optional bounds on ‖v − v_g‖ (m/s) and ‖ω − ω_g‖ (rad/s); None means unchecked.
    stop : bool
        End the simulation when the region is reached (the paper's ``while x ∉ X_g``).
    """

    position_tol: float = 1e-3
    attitude_tol_deg: float = 0.1
    velocity_tol: float | None = None
    angular_velocity_tol: float | None = None
    stop: bool = True


@dataclass(frozen=True)
class EstimatorSpec:
    """The UKF and the velocity sensor it reads.

    Attributes
    ----------
    rate_hz : float
        Measurement (and UKF) rate.
    theta0, theta_std0 : tuple of float
        Initial guess (physical, like ``[truth].theta``) and its prior standard deviation
        (positive; wide priors are allowed). A parameter the model does not list as
        ``positive`` may have either sign, zero included.
    velocity_noise_std, angular_velocity_noise_std : float
        Measurement noise σ of v (m/s) and ω (rad/s), within ``[1e-12, 1e6]``
        (:data:`NOISE_STD_BOUNDS`); the truth draws from it, the UKF's ``R`` and the
        planner's ``Sigma`` use it.
    velocity_process_fraction : float
        UKF process noise on the velocity states per measurement step, as a fraction of the
        measurement noise covariance (``Q_vv = fraction · R``).
    param_process_std : float
        UKF random-walk σ on each parameter per measurement step, relative to theta0 (to
        theta_std0 for a parameter the model does not list as ``positive``).
    alpha, beta, kappa : float or None
        Sigma-point parameters; None keeps ``fimrs.UKF``'s defaults.
    substeps : int
        RK4 substeps of the UKF process model.
    detector : DetectorSpec or None
        The change detector (``[estimator.detector]``), or None for a UKF that assumes
        constant parameters.
    gate : float or None
        The UKF's innovation gate, a probability (None: every measurement is used).
    reacquire : int or None
        Consecutive gated measurements after which the UKF re-acquires (None: never).
    nis_window : int
        Window of the UKF's consistency monitor (measurements).
    """

    rate_hz: float
    theta0: tuple[float, ...]
    theta_std0: tuple[float, ...]
    velocity_noise_std: float
    angular_velocity_noise_std: float
    velocity_process_fraction: float = 1e-2
    param_process_std: float = 1e-5
    alpha: float | None = None
    beta: float | None = None
    kappa: float | None = None
    substeps: int = 1
    detector: DetectorSpec | None = None
    gate: float | None = DEFAULT_GATE
    reacquire: int | None = 10
    nis_window: int = 100


@dataclass(frozen=True)
class DetectorSpec:
    """The UKF's detector of unannounced parameter changes (``fimrs.ChangeDetector``).

    In the file, the table ``[estimator.detector]`` gives the false-alarm rate as exactly
    one of ``false_alarm_interval`` (mean number of measurements between false alarms, the
    detector's own unit) or ``false_alarm_per_hour`` (mean false alarms per hour, converted
    with ``[estimator].rate_hz``: ``interval = 3600 rate_hz / per_hour``); the scenario
    stores the interval.

    Attributes
    ----------
    false_alarm_interval : float
        Mean number of measurements between false alarms (at least 1; default 36000, one
        an hour at 10 Hz).
    window : int
        Window of the NIS test and the longest onset the GLR looks back (measurements).
    channels : int
        Staggered GLR onsets within the window (at most ``window``).
    holdoff : int or None
        Measurements without alarms after an alarm or an announced change (None: ``window``).
    """

    false_alarm_interval: float = 36000.0
    window: int = 50
    channels: int = 10
    holdoff: int | None = None

    def build(self) -> Any:
        """The ``fimrs.ChangeDetector`` of these settings."""
        from fimrs import ChangeDetector

        return ChangeDetector(
            false_alarm_interval=self.false_alarm_interval,
            window=self.window,
            channels=self.channels,
            holdoff=self.holdoff,
        )


@dataclass(frozen=True)
class ToleranceSpec:
    """When an estimate counts as recovered after a parameter change (``[metrics]``).

    Every parameter must be within its tolerance and within ``sigma_tol`` of its own σ
    (``|θ̂ − θ| < sigma_tol σ``) for the estimate to count as back
    (:func:`fimrs.metrics.change_metrics`).

    Attributes
    ----------
    mass_rel_tol : float
        The mass ``m``: relative error (fraction; default 0.02, 2%).
    com_tol : float
        The centre of mass ``cx, cy, cz``: absolute error (m; default 0.01).
    inertia_rel_tol : float
        Every inertia entry (``I..``): absolute error as a fraction of the truth's largest
        principal moment (default 0.05).
    sigma_tol : float
        Error in σ of the estimator (default 3).
    detection_window : float
        A detection within this time after a change is the change's (s; default 10); any
        other detection is a false alarm.
    """

    mass_rel_tol: float = 0.02
    com_tol: float = 0.01
    inertia_rel_tol: float = 0.05
    sigma_tol: float = 3.0
    detection_window: float = 10.0


@dataclass(frozen=True)
class ClaimsSpec:
    """Thresholds of the claims that ``fimrs compare`` checks on a scenario with grasps
    (``[claims]``; a claim without its threshold is not checked).

    Attributes
    ----------
    detection_delay : float or None
        Every grasp detected within this time (s) in the runs with a detector.
    recovery_time : float or None
        With detection and information weighting, every parameter back within its
        tolerance (``[metrics]``) within this time (s) after each grasp.
    false_alarms : int or None
        At most this many false alarms in each run with a detector.
    nees : float or None
        With detection and information weighting, the parameters' mean NEES per parameter
        outside the changes' windows at most this (1 for a consistent estimator).
    weak_parameter : str or None
        The comparison without grasps: the parameter that the goal alone barely excites
        (None: the one with the largest relative σ at the end of the γ = 0 run).
    weak_error_pct : float
        With information weighting, that parameter's final error at most this (%).
    weak_sigma_ratio : float
        Its final σ with γ = 0 at least this many times its σ with information.
    """

    weak_parameter: str | None = None
    weak_error_pct: float = 2.0
    weak_sigma_ratio: float = 5.0
    detection_delay: float | None = None
    recovery_time: float | None = None
    false_alarms: int | None = None
    nees: float | None = None


@dataclass(frozen=True)
class GammaSpec:
    """The information weight schedule γ(t, e, P_θ).

    Attributes
    ----------
    kind : {"paper", "constant", "zero", "covariance"}
        ``paper`` is ``scale·(exp(−t/τ) + ‖e‖)``, ``constant`` is ``scale·value``,
        ``covariance`` is ``scale·value·mean_j(σ_j/σ0_j)`` with ``σ0 = theta_std0``
        (``fimrs.gamma.covariance``).
    tau : float
        Time constant of the paper's schedule (s).
    value : float
        The constant's value.
    scale : float
        Multiplier applied to the schedule.
    """

    kind: str = "paper"
    tau: float = 20.0
    value: float = 1.0
    scale: float = 1.0


@dataclass(frozen=True)
class KeepOutSpec:
    """A keep-out sphere of the planner (a disc for a planar model).

    Attributes
    ----------
    center : tuple of float
        Its centre, one number per position state (m).
    radius : float
        Its radius (m).
    """

    center: tuple[float, ...]
    radius: float


@dataclass(frozen=True)
class PlannerSpec:
    """The NMPC (see ``fimrs.NMPC``).

    Attributes
    ----------
    dt : float
        Planning interval (s); the planner runs at ``1/dt`` Hz.
    horizon : int
        Number of intervals N.
    Q, R, Q_terminal : tuple of float
        Diagonals of the error, input and optional terminal weights.
    u_min, u_max : tuple of float
        Input bounds.
    gamma : GammaSpec
    criterion : {"A", "D", "E"}
        Either case in the file; stored in upper case.
    accumulate : {"sum", "terminal"}
    info_scale : {"nominal", "none"} or tuple of float
        ``nominal`` scales the FIM by ``diag(θ̂)``, the planner's current estimate (relative
        uncertainty); ``none`` uses it unscaled; a list of ``ntheta`` positive numbers
        scales it by those (a parameter's typical size, for one that may be near zero).
    info_mask : tuple of bool or None
        Only these parameters enter the information term (at least one).
    keep_out : tuple of KeepOutSpec
        Spheres on the position states that the planned nodes stay outside.
    max_iter : int or None
        SQP iteration cap (None: the planner's default).
    tol : float or None
        SQP tolerance (None: the planner's default).
    time_limit : float or None
        Wall-time budget of one solve (s; None: none).
    excitation : float
        Amplitude of the planner's excitation probe, as a fraction of the half input range
        (0: off).
    substeps : int
        RK4 substeps per planning interval.
    """

    dt: float
    horizon: int
    Q: tuple[float, ...]
    R: tuple[float, ...]
    u_min: tuple[float, ...]
    u_max: tuple[float, ...]
    gamma: GammaSpec = field(default_factory=GammaSpec)
    Q_terminal: tuple[float, ...] | None = None
    criterion: str = "A"
    accumulate: str = "sum"
    info_scale: str | tuple[float, ...] = "nominal"
    info_mask: tuple[bool, ...] | None = None
    keep_out: tuple[KeepOutSpec, ...] = ()
    max_iter: int | None = None
    tol: float | None = None
    time_limit: float | None = None
    excitation: float = 0.1
    substeps: int = 1


@dataclass(frozen=True)
class PlantSpec:
    """Which simulator plays the truth (:mod:`fimrs.plant`).

    Attributes
    ----------
    kind : {"model", "mujoco"}
        ``model``: the scenario's model with the true θ, RK4 at ``[truth].dt``
        (:class:`fimrs.plant.ModelPlant`); ``mujoco``: MuJoCo at the same step
        (:class:`fimrs.plant.MujocoPlant`, a rigid-body model only; needs
        ``pip install "fimrs[mujoco]"``).
    """

    kind: str = "model"


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment, validated.

    Build with :func:`load_scenario` or :meth:`Scenario.from_dict`; derive variations with
    :meth:`updated` (which re-validates).
    """

    name: str
    description: str
    t_final: float
    model: ModelSpec
    truth: TruthSpec
    start: StateSpec
    goal: StateSpec
    goal_region: GoalRegion
    estimator: EstimatorSpec
    planner: PlannerSpec
    plant: PlantSpec = field(default_factory=PlantSpec)
    events: tuple[Event, ...] = ()
    metrics: ToleranceSpec = field(default_factory=ToleranceSpec)
    claims: ClaimsSpec = field(default_factory=ClaimsSpec)

    # ---------------------------------------------------------------- derived quantities

    @property
    def x0(self) -> np.ndarray:
        """Start state in the model's layout."""
        return self.start.vector(self.model.describe())

    @property
    def x_goal(self) -> np.ndarray:
        """Goal state in the model's layout."""
        return self.goal.vector(self.model.describe())

    @property
    def dt_meas(self) -> float:
        """Measurement interval (s)."""
        return 1.0 / self.estimator.rate_hz

    @property
    def measurements_per_step(self) -> int:
        """Measurements per planning interval (the FIM rate weight ``w_k``)."""
        return int(round(self.planner.dt * self.estimator.rate_hz))

    @property
    def Sigma(self) -> np.ndarray:
        """Measurement noise covariance of the measured velocities."""
        m = self.model.describe()
        nl, na = len(models.linear_velocities(m)), len(models.angular_velocities(m))
        s = [self.estimator.velocity_noise_std] * nl + [
            self.estimator.angular_velocity_noise_std
        ] * na
        return np.diag(np.square(s))

    @property
    def truth_Sigma(self) -> np.ndarray:
        """Noise covariance of the simulated sensor (``[truth]``'s noise σ where given,
        else the estimator's: then equal to :attr:`Sigma`)."""
        tr, e = self.truth, self.estimator
        lin = e.velocity_noise_std if tr.velocity_noise_std is None else tr.velocity_noise_std
        ang = tr.angular_velocity_noise_std
        ang = e.angular_velocity_noise_std if ang is None else ang
        m = self.model.describe()
        nl, na = len(models.linear_velocities(m)), len(models.angular_velocities(m))
        return np.diag(np.square([lin] * nl + [ang] * na))

    @property
    def P_theta0(self) -> np.ndarray:
        """Prior covariance of the initial guess."""
        return np.diag(np.square(self.estimator.theta_std0))

    def build_model(self) -> Model:
        """A fresh model object for this scenario."""
        return self.model.build()

    # ---------------------------------------------------------------- (de)serialization

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dictionary (TOML/JSON friendly); ``from_dict`` inverts it."""
        d = _listify(dataclasses.asdict(self))
        m = self.model.describe()
        d["start"], d["goal"] = self.start.to_dict(m), self.goal.to_dict(m)
        d["events"] = [_listify(e.to_dict(m)) for e in self.events]
        keys = self.model.keys()
        for k in [k for k in d["model"] if k != "kind"]:
            if k not in keys:
                d["model"].pop(k)
        for k in ("gate", "reacquire"):  # None (off) is written as false
            if getattr(self.estimator, k) is None:
                d["estimator"][k] = False
        return d

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, name: str | None = None, base: str | Path | None = None
    ) -> Scenario:
        """Validate a nested dictionary (as read from TOML) into a Scenario.

        ``base`` is the directory that a relative ``[model].path`` is relative to (the
        scenario file's directory; default: the current directory).

        Raises
        ------
        ScenarioError
            On an unknown key, a missing required key, or a bad value; the message names it.
        """
        return _parse(data, name, None if base is None else Path(base))

    def updated(self, changes: Mapping[str, Any]) -> Scenario:
        """A re-validated copy with nested ``changes`` merged in.

        Examples
        --------
        >>> short = sc.updated({"t_final": 10.0, "planner": {"horizon": 10}})  # doctest: +SKIP
        """
        return Scenario.from_dict(_merge(self.to_dict(), changes))


# --------------------------------------------------------------------------- parsing


def _state_keys(model: ModelDescription) -> tuple[str, ...]:
    """The keys of a ``[start]``/``[goal]`` table for ``model``, besides ``state``."""
    keys = ["position"]
    if model.quaternion is not None:
        keys += ["axis", "angle_deg"]
    if len(model.angles) == 1:
        keys.append("heading_deg")
    return (*keys, "velocity", "angular_velocity")


def _parse_plain_state(d: Mapping[str, Any], where: str, model: ModelDescription) -> StateSpec:
    others = [k for k in d if k != "state"]
    if others:
        raise _err(where, others[0], "expected either 'state' or the named parts, not both")
    v = _vector(d, where, "state", model.nx)
    q = model.quaternion
    if q is not None:
        nq = float(np.linalg.norm(v[q : q + 4]))
        if abs(nq - 1.0) > 1e-6:
            raise _err(
                where, "state", f"expected a unit quaternion in [{q}:{q + 4}], got norm {nq}"
            )
    return StateSpec(state=v)


def _parse_state(
    d: Mapping[str, Any], where: str, model: ModelDescription, table: str | None = None
) -> StateSpec:
    """A state table: ``[start]``, ``[goal]`` or a goal event (``table``: its schema name,
    default ``where``)."""
    d = _take(d, where, table or where, (*_state_keys(model), "state"))
    if "state" in d:
        return _parse_plain_state(d, where, model)
    nl = len(models.linear_velocities(model))
    na = len(models.angular_velocities(model))
    out: dict[str, Any] = {
        "position": _vector(d, where, "position", len(model.positions)),
        "velocity": _vector(d, where, "velocity", nl, (0.0,) * nl),
        "angular_velocity": _vector(d, where, "angular_velocity", na, (0.0,) * na),
    }
    if model.quaternion is not None:
        axis = _vector(d, where, "axis", 3, (0.0, 0.0, 1.0))
        if np.linalg.norm(axis) == 0.0:
            raise _err(where, "axis", "expected a non-zero rotation axis")
        out.update(axis=axis, angle_deg=_number(d, where, "angle_deg", 0.0))
    if len(model.angles) == 1:
        out["heading_deg"] = _number(d, where, "heading_deg", 0.0)
    return StateSpec(**out)


def _parse_model(d: Mapping[str, Any], base: Path | None) -> ModelSpec:
    """``[model]``: a built-in ``kind`` (with its options) or a Python file's factory."""
    m = _take(d, "model", "model")
    kind = _string(m, "model", "kind", None, (*MODEL_KINDS, PYTHON_KIND))
    if kind in MODEL_KINDS:
        extra = [k for k in _PYTHON_KEYS if k in m]
        if extra:
            raise _err("model", extra[0], f'only for kind = "{PYTHON_KIND}", not {kind}')
        model = ModelSpec(
            kind=kind,
            **{k: _string(m, "model", k, d0, ch) for k, (d0, ch, _) in _BUILTIN_OPTIONS.items()},
        )
        for k, (_, _, what) in _BUILTIN_OPTIONS.items():
            if k in m and k not in models.model_options(kind):
                raise _err("model", k, f"{kind} has no {what}")
        return model
    for k in _BUILTIN_OPTIONS:
        if k in m:
            raise _err("model", k, f'a model of kind = "{PYTHON_KIND}" sets it in its factory')
    rel = _string(m, "model", "path", None)
    path = Path(rel).expanduser()
    if not path.is_absolute():
        path = (base if base is not None else Path.cwd()) / path
    options = m.get("options", {})
    if not isinstance(options, Mapping):
        raise _err("model", "options", f"expected a table of keyword arguments, got {options!r}")
    factory = _string(m, "model", "factory", "make_model")
    if not factory.isidentifier():
        raise _err("model", "factory", f"expected a Python function name, got {factory!r}")
    return ModelSpec(
        kind=kind,
        path=str(path.resolve()),
        factory=factory,
        options=copy.deepcopy(dict(options)),
    )


def _parse(data: Mapping[str, Any], name: str | None, base: Path | None = None) -> Scenario:
    top = _take(data, "scenario", "")
    t_final = _number(top, "", "t_final", positive=True)
    model = _parse_model(top.get("model", {}), base)
    desc = model.describe()
    if "start" not in top:
        raise ScenarioError("[start]: missing required table")
    start = _parse_state(top["start"], "start", desc)
    goal_default: dict[str, Any] = {"position": [0.0] * len(desc.positions)}
    goal = _parse_state(top.get("goal", goal_default), "goal", desc)
    truth = _parse_truth(top.get("truth", {}), desc)
    estimator = _parse_estimator(top.get("estimator", {}), desc)
    planner = _parse_planner(top.get("planner", {}), model)
    _check_rates(t_final, truth, estimator, planner)
    events = _parse_events(top.get("events", []), t_final, desc)
    _check_keep_out(planner.keep_out, desc, start, goal, events)
    return Scenario(
        name=_string(top, "", "name", name or "unnamed"),
        description=_string(top, "", "description", ""),
        t_final=t_final,
        model=model,
        truth=truth,
        start=start,
        goal=goal,
        goal_region=_parse_goal_region(top.get("goal_region", {})),
        estimator=estimator,
        planner=planner,
        plant=_parse_plant(top.get("plant", {}), desc),
        events=events,
        metrics=_parse_tolerances(top.get("metrics", {})),
        claims=_parse_claims(top.get("claims", {}), desc),
    )


def _parse_truth(d: Any, model: ModelDescription) -> TruthSpec:
    """``[truth]``: the true parameters, the simulation step and the sensor's noise."""
    tr = _take(d, "truth", "truth")
    noise = {
        k: _noise_std(tr, "truth", k) if k in tr else None
        for k in ("velocity_noise_std", "angular_velocity_noise_std")
    }
    return TruthSpec(
        theta=_theta(tr, "truth", "theta", model),
        dt=_number(tr, "truth", "dt", 0.01, positive=True),
        **noise,
    )


def _parse_goal_region(d: Any) -> GoalRegion:
    """``[goal_region]``: the error bounds of the goal region, and whether to stop there."""
    g = _take(d, "goal_region", "goal_region")
    return GoalRegion(
        position_tol=_number(g, "goal_region", "position_tol", 1e-3, positive=True),
        attitude_tol_deg=_number(g, "goal_region", "attitude_tol_deg", 0.1, positive=True),
        velocity_tol=_optional_number(g, "goal_region", "velocity_tol", positive=True),
        angular_velocity_tol=_optional_number(
            g, "goal_region", "angular_velocity_tol", positive=True
        ),
        stop=_bool(g, "goal_region", "stop", True),
    )


def _parse_estimator(d: Any, model: ModelDescription) -> EstimatorSpec:
    """``[estimator]``: the UKF, its prior and sensor model, its gate and its detector."""
    e = _take(d, "estimator", "estimator")
    where = "estimator"
    rate_hz = _number(e, where, "rate_hz", positive=True)
    return EstimatorSpec(
        rate_hz=rate_hz,
        theta0=_theta(e, where, "theta0", model),
        theta_std0=_std_vector(e, where, "theta_std0", model.ntheta),
        velocity_noise_std=_noise_std(e, where, "velocity_noise_std"),
        angular_velocity_noise_std=_noise_std(e, where, "angular_velocity_noise_std"),
        velocity_process_fraction=_number(
            e, where, "velocity_process_fraction", 1e-2, nonnegative=True
        ),
        param_process_std=_number(e, where, "param_process_std", 1e-5, nonnegative=True),
        alpha=_optional_number(e, where, "alpha", positive=True),
        beta=_optional_number(e, where, "beta"),
        kappa=_optional_number(e, where, "kappa"),
        substeps=_integer(e, where, "substeps", 1),
        detector=_parse_detector(e["detector"], rate_hz) if "detector" in e else None,
        gate=_gate(e, where, "gate"),
        reacquire=_count_or_false(e, where, "reacquire", 10),
        nis_window=_integer(e, where, "nis_window", 100),
    )


def _gate(d: Mapping[str, Any], where: str, key: str) -> float | None:
    """The innovation gate: a probability in (0, 1), or ``false`` (None: no gate)."""
    v = d.get(key, DEFAULT_GATE)
    if v is False:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 < v < 1.0:
        raise _err(where, key, f"expected a probability in (0, 1), or false, got {v!r}")
    return float(v)


def _count_or_false(d: Mapping[str, Any], where: str, key: str, default: int) -> int | None:
    """An integer >= 1, or ``false`` (None)."""
    v = d.get(key, default)
    if v is False:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise _err(where, key, f"expected an integer >= 1, or false, got {v!r}")
    return int(v)


def _parse_gamma(d: Any) -> GammaSpec:
    """``[planner.gamma]``: the information weight's schedule."""
    where = "planner.gamma"
    gd = _take(d, where, where)
    return GammaSpec(
        kind=_string(gd, where, "kind", "paper", GAMMA_KINDS),
        tau=_number(gd, where, "tau", 20.0, positive=True),
        value=_number(gd, where, "value", 1.0, nonnegative=True),
        scale=_number(gd, where, "scale", 1.0, nonnegative=True),
    )


def _parse_planner(d: Any, model: ModelSpec) -> PlannerSpec:
    """``[planner]``: horizon, weights, bounds, information term and solver settings."""
    p = _take(d, "planner", "planner")
    nth, nu, ne = model.ntheta, model.nu, model.nerror
    npos = len(model.describe().positions)
    planner = PlannerSpec(
        dt=_number(p, "planner", "dt", positive=True),
        horizon=_integer(p, "planner", "horizon", None),
        Q=_vector(p, "planner", "Q", ne, nonnegative=True),
        R=_vector(p, "planner", "R", nu, nonnegative=True),
        Q_terminal=(
            _vector(p, "planner", "Q_terminal", ne, nonnegative=True) if "Q_terminal" in p else None
        ),
        u_min=_vector(p, "planner", "u_min", nu),
        u_max=_vector(p, "planner", "u_max", nu),
        gamma=_parse_gamma(p.get("gamma", {})),
        criterion=_criterion(p, "planner", "criterion"),
        accumulate=_string(p, "planner", "accumulate", "sum", ("sum", "terminal")),
        info_scale=_info_scale(p, "planner", "info_scale", nth),
        info_mask=_info_mask(p, "planner", "info_mask", nth),
        keep_out=_parse_keep_out(p.get("keep_out", []), npos),
        max_iter=_integer(p, "planner", "max_iter", 0, minimum=1) if "max_iter" in p else None,
        tol=_optional_number(p, "planner", "tol", positive=True),
        time_limit=_optional_number(p, "planner", "time_limit", positive=True),
        excitation=_number(p, "planner", "excitation", 0.1, nonnegative=True),
        substeps=_integer(p, "planner", "substeps", 1),
    )
    if any(lo > hi for lo, hi in zip(planner.u_min, planner.u_max, strict=True)):
        raise _err(
            "planner", "u_min", f"u_min {list(planner.u_min)} exceeds u_max {list(planner.u_max)}"
        )
    return planner


def _parse_keep_out(raw: Any, npos: int) -> tuple[KeepOutSpec, ...]:
    """``[planner].keep_out``: an array of ``{ center = [...], radius = r }`` tables."""
    if not isinstance(raw, list):
        raise _err(
            "planner",
            "keep_out",
            f"expected an array of {{ center = [...], radius = r }} tables, got {raw!r}",
        )
    out = []
    for i, item in enumerate(raw):
        where = f"planner.keep_out[{i}]"
        if not isinstance(item, Mapping):
            raise ScenarioError(
                f"[{where}]: expected a table {{ center = [...], radius = r }}, got {item!r}"
            )
        unknown = [k for k in item if k not in ("center", "radius")]
        if unknown:
            raise _err(where, unknown[0], "unknown key (allowed: center, radius)")
        out.append(
            KeepOutSpec(
                center=_vector(item, where, "center", npos),
                radius=_number(item, where, "radius", positive=True),
            )
        )
    return tuple(out)


def _check_keep_out(
    spheres: Sequence[KeepOutSpec],
    model: ModelDescription,
    start: StateSpec,
    goal: StateSpec,
    events: Sequence[Event],
) -> None:
    """The start, the goal and every goal event lie outside every keep-out sphere."""
    states = [("the start", start), ("the goal", goal)]
    goals = [e for e in events if isinstance(e, GoalEvent)]
    states += [(f"the goal of the event at {e.t:g} s", e.goal) for e in goals]
    pos = list(model.positions)
    for i, sphere in enumerate(spheres):
        for what, state in states:
            d = float(np.linalg.norm(state.vector(model)[pos] - np.asarray(sphere.center)))
            if d <= sphere.radius:
                raise _err(
                    f"planner.keep_out[{i}]",
                    "radius",
                    f"expected a sphere that does not contain {what}: it lies at distance "
                    f"{d:.6g} m from the center, within the radius {sphere.radius:g} m",
                )


def _check_rates(
    t_final: float, truth: TruthSpec, estimator: EstimatorSpec, planner: PlannerSpec
) -> None:
    """Rates nest: truth steps inside a measurement interval, measurements inside a
    planning interval, planning intervals inside the run."""
    dt_meas = 1.0 / estimator.rate_hz
    _check_multiple("truth", "dt", dt_meas, truth.dt, "the measurement interval 1/rate_hz")
    _check_multiple("estimator", "rate_hz", planner.dt, dt_meas, "[planner].dt")
    _check_multiple("", "t_final", t_final, planner.dt, "[planner].dt")


_DETECTOR = "estimator.detector"


def _parse_detector(d: Any, rate_hz: float) -> DetectorSpec:
    """``[estimator.detector]``: the false-alarm rate (in measurements or per hour), the
    window, the GLR's channels and the hold-off."""
    d = _take(d, _DETECTOR, _DETECTOR)
    if "false_alarm_interval" in d and "false_alarm_per_hour" in d:
        raise _err(
            _DETECTOR,
            "false_alarm_per_hour",
            "expected at most one of 'false_alarm_interval' (measurements) and "
            "'false_alarm_per_hour'",
        )
    if "false_alarm_per_hour" in d:
        per_hour = _number(d, _DETECTOR, "false_alarm_per_hour", positive=True)
        interval = 3600.0 * rate_hz / per_hour
        key = "false_alarm_per_hour"
    else:
        interval = _number(d, _DETECTOR, "false_alarm_interval", 36000.0, positive=True)
        key = "false_alarm_interval"
    if interval < 1.0:
        raise _err(
            _DETECTOR, key, f"expected at most one false alarm per measurement, got {interval:g}"
        )
    window = _integer(d, _DETECTOR, "window", 50, minimum=2)
    channels = _integer(d, _DETECTOR, "channels", 10)
    if channels > window:
        raise _err(
            _DETECTOR, "channels", f"expected at most window = {window} channels, got {channels}"
        )
    holdoff = _integer(d, _DETECTOR, "holdoff", 0, minimum=0) if "holdoff" in d else None
    return DetectorSpec(
        false_alarm_interval=interval, window=window, channels=channels, holdoff=holdoff
    )


def _parse_tolerances(d: Any) -> ToleranceSpec:
    """``[metrics]``: the tolerances of a recovered estimate after a parameter change."""
    names = [f.name for f in dataclasses.fields(ToleranceSpec)]
    d = _take(d, "metrics", "metrics", names)
    default = ToleranceSpec()
    return ToleranceSpec(
        **{k: _number(d, "metrics", k, getattr(default, k), positive=True) for k in names}
    )


def _parse_claims(d: Any, model: ModelDescription) -> ClaimsSpec:
    """``[claims]``: the thresholds of the claims of a comparison."""
    d = _take(d, "claims", "claims")
    weak = d.get("weak_parameter")
    names = list(model.param_names)
    if weak is not None and weak not in names:
        raise _err("claims", "weak_parameter", f"expected one of {', '.join(names)}, got {weak!r}")
    return ClaimsSpec(
        weak_parameter=weak,
        weak_error_pct=_number(d, "claims", "weak_error_pct", 2.0, positive=True),
        weak_sigma_ratio=_number(d, "claims", "weak_sigma_ratio", 5.0, positive=True),
        detection_delay=_optional_number(d, "claims", "detection_delay", positive=True),
        recovery_time=_optional_number(d, "claims", "recovery_time", positive=True),
        false_alarms=(
            _integer(d, "claims", "false_alarms", 0, minimum=0) if "false_alarms" in d else None
        ),
        nees=_optional_number(d, "claims", "nees", positive=True),
    )


def _parse_plant(d: Mapping[str, Any], model: ModelDescription) -> PlantSpec:
    """``[plant]``: which simulator plays the truth."""
    p = _take(d, "plant", "plant")
    kind = _string(p, "plant", "kind", "model", PLANT_KINDS)
    if _PLANT_RIGID_ONLY[kind] and not is_rigid_body(model):
        raise _err(
            "plant",
            "kind",
            f'"{kind}" simulates a rigid body (RigidBody6: state [r, q, v, w], input [F, tau]), '
            f"not {model.name}",
        )
    return PlantSpec(kind=kind)


def _parse_events(raw: Any, t_final: float, model: ModelDescription) -> tuple[Event, ...]:
    """``[[events]]``: in time order, within ``[0, t_final]``."""
    if not isinstance(raw, list):
        raise ScenarioError(f"[[events]]: expected an array of tables, got {type(raw).__name__}")
    out: list[Event] = []
    for i, ev in enumerate(raw):
        where = f"events[{i}]"
        if not isinstance(ev, Mapping):
            raise ScenarioError(f"[{where}]: expected a table, got {type(ev).__name__}")
        event = _string(ev, where, "kind", None, EVENT_KINDS)
        only = ("t", "kind", *_state_keys(model), "state") if event == "goal" else None
        d = _take(ev, where, f"events.{event}", only)
        t = _number(d, where, "t", nonnegative=True)
        if t > t_final:
            raise _err(where, "t", f"expected a time in [0, t_final = {t_final:g}] s, got {t:g}")
        if out and t < out[-1].t:
            raise _err(
                where, "t", f"expected events in time order: {t:g} s comes after {out[-1].t:g} s"
            )
        rest = {k: v for k, v in d.items() if k not in ("t", "kind")}
        out.append(_EVENT_PARSERS[event](rest, where, t, model))
    return tuple(out)


def _inertia_entries(d: Mapping[str, Any], where: str) -> tuple[float, ...]:
    """``inertia``: a 3x3 table of numbers or the six entries xx, yy, zz, xy, xz, yz."""
    if "inertia" not in d:
        raise _err(where, "inertia", "missing required key")
    v = d["inertia"]
    flat = v if not (isinstance(v, list) and v and isinstance(v[0], list)) else sum(v, [])
    if not isinstance(flat, list) or not all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in flat
    ):
        raise _err(where, "inertia", f"expected a 3x3 matrix or 6 numbers, got {v!r}")
    try:
        return tuple(float(x) for x in inertia.tensor_entries(v, "inertia"))
    except FimrsError as exc:
        raise _err(
            where, "inertia", f"expected a symmetric 3x3 matrix or 6 numbers ({exc})"
        ) from None


def _parse_grasp(d: Mapping[str, Any], where: str, t: float, model: Any) -> GraspEvent:
    event = GraspEvent(
        t=t,
        mass=_number(d, where, "mass", positive=True),
        com=_vector(d, where, "com", 3),
        inertia=_inertia_entries(d, where),
        announced=_bool(d, where, "announced", False),
        theta_std=_std_vector(d, where, "theta_std", model.ntheta) if "theta_std" in d else None,
    )
    if event.theta_std is not None and not event.announced:
        raise _err(where, "theta_std", "only for an announced grasp (announced = true)")
    try:
        payload = event.payload
    except FimrsError as exc:
        raise _err(where, "inertia", f"expected a physical payload ({exc})") from None
    if model.ntheta not in (inertia.NFULL, inertia.NPRINCIPAL, 2):
        raise _err(
            where,
            "kind",
            "a grasp needs a model whose parameters are a rigid body's inertial "
            f"parameters (10, 4 or 2 of them), not {model.ntheta} ({list(model.param_names)})",
        )
    if model.ntheta != inertia.NFULL and not payload.on_axis:
        raise _err(
            where,
            "com" if any(payload.com) else "inertia",
            "a payload off the origin or with products of inertia needs a model with the "
            f"full inertial layout (10 parameters); {model.name} has {list(model.param_names)}",
        )
    return event


def _parse_goal(d: Mapping[str, Any], where: str, t: float, model: Any) -> GoalEvent:
    return GoalEvent(t=t, goal=_parse_state(d, where, model, "events.goal"))


def _parse_thruster(d: Mapping[str, Any], where: str, t: float, model: Any) -> ThrusterFaultEvent:
    index = _integer(d, where, "input", None, minimum=0)
    if index >= model.nu:
        raise _err(where, "input", f"expected an input index in [0, {model.nu}), got {index}")
    if ("scale" in d) == ("stuck" in d):
        raise _err(where, "scale", "expected exactly one of 'scale' and 'stuck'")
    return ThrusterFaultEvent(
        t=t,
        input=index,
        scale=_number(d, where, "scale") if "scale" in d else None,
        stuck=_number(d, where, "stuck") if "stuck" in d else None,
    )


_EVENT_PARSERS = {"grasp": _parse_grasp, "goal": _parse_goal, "thruster_fault": _parse_thruster}


def _check_multiple(where: str, key: str, big: float, small: float, what: str) -> None:
    ratio = big / small
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
        raise _err(where, key, f"{what} ({big:g} s) must be a whole multiple of {small:g} s")


# --------------------------------------------------------------------------- loading


def scenario_path(name: str) -> Path:
    """Path of a shipped scenario file by name (``"paper-6dof"``)."""
    return Path(str(resources.files("fimrs").joinpath("scenarios", f"{name}.toml")))


def list_scenarios() -> dict[str, str]:
    """Names and descriptions of the shipped scenarios."""
    root = resources.files("fimrs").joinpath("scenarios")
    out: dict[str, str] = {}
    for entry in sorted(root.iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[:-5]] = str(data.get("description", ""))
    return out


def scenario_file(name_or_path: str | Path) -> Path:
    """The file of a scenario: a path as given, or a shipped scenario's file by name.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped scenario's name (see ``fimrs scenarios``) or the path of a TOML file.

    Returns
    -------
    Path

    Raises
    ------
    ScenarioError
        Neither a file nor a shipped scenario's name.
    """
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    path = scenario_path(str(name_or_path))
    if not path.exists():
        known = ", ".join(list_scenarios())
        raise ScenarioError(f"unknown scenario {str(name_or_path)!r} (shipped: {known})")
    return path


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped scenario's name (see ``fimrs scenarios``) or the path of a TOML file.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Unknown scenario name, unreadable TOML, unknown keys or bad values.
    """
    path = scenario_file(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {str(path)!r}: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: expected UTF-8 text, got a file that is not UTF-8 text (byte "
            f"{exc.object[exc.start]:#04x} at offset {exc.start}); save it as UTF-8"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {exc}") from None
    return Scenario.from_dict(data, name=path.stem, base=path.resolve().parent)
