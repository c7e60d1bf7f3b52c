"""The scenario format as data: every key of a scenario file, with its meaning, unit,
default and allowed values.

The validator (:mod:`fimrs.scenario`) reads the keys each table accepts from
:data:`SCHEMA`, so a key it accepts is a key documented here; :func:`render_markdown`
turns the schema into the scenario reference of the documentation (``docs/scenarios.md``,
regenerated with ``fimrs scenario reference > docs/scenarios.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "REQUIRED",
    "UNSET",
    "Key",
    "Section",
    "SECTIONS",
    "SCHEMA",
    "section_keys",
    "render_markdown",
]

#: The default of a key that must be given.
REQUIRED = "required"
#: The default of an optional key whose absence means "not used" (None in the scenario).
UNSET = "unset"


@dataclass(frozen=True)
class Key:
    """One key of a scenario table.

    Attributes
    ----------
    name : str
        The key as written in the file.
    doc : str
        What it means (Markdown).
    unit : str
        Its physical unit (empty for a dimensionless value, a name or a table).
    default : str
        The default as a TOML value (``0.01``, ``"inertial"``, ``true``),
        :data:`REQUIRED`, :data:`UNSET`, or a short description of a derived default.
    allowed : str
        The values the validator accepts.
    """

    name: str
    doc: str
    unit: str = ""
    default: str = REQUIRED
    allowed: str = ""


@dataclass(frozen=True)
class Section:
    """One table of a scenario file.

    Attributes
    ----------
    name : str
        The schema's name of the table: ``""`` (the top level), ``"model"``,
        ``"planner.gamma"``, ``"events.grasp"``, ...
    header : str
        How the table is written in the file (``[planner.gamma]``).
    doc : str
        What the table describes (Markdown).
    keys : tuple of Key
        Its keys, in the order of the reference.
    """

    name: str
    header: str
    doc: str
    keys: tuple[Key, ...]

    @property
    def names(self) -> tuple[str, ...]:
        """The names of the keys, in order."""
        return tuple(k.name for k in self.keys)

    def key(self, name: str) -> Key:
        """The key ``name`` (``KeyError`` if the table has none)."""
        for k in self.keys:
            if k.name == name:
                return k
        raise KeyError(f"[{self.name}] documents no key {name!r}")


_NTHETA = "`ntheta` numbers in the model's parameter order"


def _state_keys(table: str) -> tuple[Key, ...]:
    """The keys of a state table (``[start]``, ``[goal]``, a goal event)."""
    return (
        Key(
            "position",
            "The position states (`model.positions`: 3 for RigidBody6, 2 for Planar3).",
            "m",
            REQUIRED,
            "one number per position state",
        ),
        Key(
            "axis",
            "Rotation axis of the attitude (normalized on load); models with a quaternion "
            "(RigidBody6) only.",
            "",
            "[0.0, 0.0, 1.0]",
            "3 numbers, not all zero",
        ),
        Key(
            "angle_deg",
            "Rotation angle about `axis`; models with a quaternion only.",
            "deg",
            "0.0",
            "a number",
        ),
        Key(
            "heading_deg",
            "The angle state of a model with exactly one (Planar3's heading ψ).",
            "deg",
            "0.0",
            "a number",
        ),
        Key(
            "velocity",
            "Linear velocity, inertial frame, one entry per position axis.",
            "m/s",
            "zeros",
            "one number per position axis",
        ),
        Key(
            "angular_velocity",
            "Angular velocity, body frame (Planar3: the one rate ωz).",
            "rad/s",
            "zeros",
            "one number per angular velocity state",
        ),
        Key(
            "state",
            f"The whole state vector in the model's layout, instead of the named parts "
            f"(with a unit quaternion where the model has one). A {table} with `state` "
            "takes no other key.",
            "model units",
            UNSET,
            "`nx` numbers",
        ),
    )


_TOP = Section(
    "",
    "top level",
    "The keys outside any table, and the tables of a scenario.",
    (
        Key("name", "The scenario's name (reports, output directories).", "",
            "the file name without `.toml`", "a string"),
        Key("description", "One line saying what the scenario is.", "", '""', "a string"),
        Key("t_final", "Length of the run.", "s", REQUIRED,
            "a positive number, a whole multiple of `[planner].dt`"),
        Key("model", "The dynamics model: see `[model]`.", "", REQUIRED, "a table"),
        Key("truth", "The simulated robot: see `[truth]`.", "", REQUIRED, "a table"),
        Key("start", "The start state: see `[start]`.", "", REQUIRED, "a table"),
        Key("goal", "The goal state: see `[goal]`.", "", "the origin at rest", "a table"),
        Key("goal_region", "When the robot is at the goal: see `[goal_region]`.", "",
            "the defaults of `[goal_region]`", "a table"),
        Key("estimator", "The UKF and its sensor: see `[estimator]`.", "", REQUIRED, "a table"),
        Key("planner", "The NMPC: see `[planner]`.", "", REQUIRED, "a table"),
        Key("plant", "The simulator of the truth: see `[plant]`.", "", '{ kind = "model" }',
            "a table"),
        Key("events", "Things that happen during the run: see `[[events]]`.", "", "[]",
            "an array of tables"),
        Key("metrics", "Tolerances of a recovered estimate: see `[metrics]`.", "",
            "the defaults of `[metrics]`", "a table"),
        Key("claims", "Thresholds that `fimrs compare` checks: see `[claims]`.", "",
            "the defaults of `[claims]`", "a table"),
    ),
)  # fmt: skip

_MODEL = Section(
    "model",
    "[model]",
    "Which dynamics model the truth, the estimator and the planner share: a built-in model "
    "or a model of your own, made by a function in a Python file.",
    (
        Key("kind", "A built-in model, or `\"python\"` for a model made by `factory` in `path`.",
            "", REQUIRED, '"RigidBody6", "Planar3" or "python"'),
        Key("force_frame", "Frame of the commanded force: `\"inertial\"` (`v̇ = F/m`) or "
            "`\"body\"` (`v̇ = R(q) F/m`, body-fixed thrusters). RigidBody6 only.", "",
            '"inertial"', '"inertial" or "body"'),
        Key("inertia", "RigidBody6's parameters: `\"principal\"` (`θ = [m, Ixx, Iyy, Izz]`) "
            "or `\"full\"` (`θ = [m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`: the centre of "
            "mass and the inertia tensor about it, body axes). RigidBody6 only.", "",
            '"principal"', '"principal" or "full"'),
        Key("path", "The Python file that makes the model, relative to the scenario file. "
            '`kind = "python"` only (required there).', "", REQUIRED, "a path"),
        Key("factory", "The function of that file that returns the model (a "
            "`fimrs.CasadiModel`, for example). `kind = \"python\"` only.", "",
            '"make_model"', "a Python function name"),
        Key("options", "Keyword arguments of the factory. `kind = \"python\"` only.", "",
            "{}", "a table"),
    ),
)  # fmt: skip

_PLANT = Section(
    "plant",
    "[plant]",
    "Which simulator plays the truth.",
    (
        Key("kind", "`\"model\"`: the scenario's model with the true θ, RK4 at `[truth].dt`; "
            "`\"mujoco\"`: MuJoCo at the same step (rigid-body models only; needs "
            '`pip install "fimrs[mujoco]"`).', "", '"model"', '"model" or "mujoco"'),
    ),
)  # fmt: skip

_TRUTH = Section(
    "truth",
    "[truth]",
    "The simulated robot and its velocity sensor.",
    (
        Key("theta", "The true parameters (`[m, Ixx, Iyy, Izz]` for RigidBody6, `[m, Izz]` "
            "for Planar3, the ten inertial parameters with `inertia = \"full\"`), physical: "
            "positive where the model says so and, for RigidBody6, principal inertias of a "
            "rigid body (`Ixx + Iyy >= Izz` and its cyclic permutations).",
            "kg, kg m², m", REQUIRED, _NTHETA),
        Key("dt", "Fine RK4 step of the simulated robot.", "s", "0.01",
            "a positive number that divides the measurement interval `1/[estimator].rate_hz`"),
        Key("velocity_noise_std", "σ of the noise the simulated sensor adds to each linear "
            "velocity. Set it apart from `[estimator].velocity_noise_std` (the filter's `R` "
            "and the planner's `Sigma`) to run a filter whose noise model is wrong.", "m/s",
            "`[estimator].velocity_noise_std`", "a number in [1e-12, 1e6]"),
        Key("angular_velocity_noise_std", "σ of the noise the simulated sensor adds to each "
            "angular velocity (see `velocity_noise_std`).", "rad/s",
            "`[estimator].angular_velocity_noise_std`", "a number in [1e-12, 1e6]"),
    ),
)  # fmt: skip

_START = Section(
    "start",
    "[start]",
    "The start state, written the way people describe it (a position, an attitude as an "
    "axis and an angle, velocities) or as a plain state vector. The keys a model takes "
    "depend on its description: `axis`/`angle_deg` with a quaternion, `heading_deg` with one "
    "angle state.",
    _state_keys("[start]"),
)
_GOAL = Section(
    "goal",
    "[goal]",
    "The goal state (the keys of `[start]`). Without the table the goal is the origin, "
    "identity attitude, at rest.",
    _state_keys("[goal]"),
)

_GOAL_REGION = Section(
    "goal_region",
    "[goal_region]",
    "The goal region: the robot is at the goal while every error is below its bound. It "
    "defines `time_to_goal_s` and `settle_time_s`, and ends the run if `stop` is true.",
    (
        Key("position_tol", "Bound of the position error.", "m", "1e-3", "a positive number"),
        Key("attitude_tol_deg", "Bound of the attitude (or heading) error.", "deg", "0.1",
            "a positive number"),
        Key("velocity_tol", "Bound of ‖v − v_goal‖ (unset: not checked).", "m/s", UNSET,
            "a positive number"),
        Key("angular_velocity_tol", "Bound of ‖ω − ω_goal‖ (unset: not checked).", "rad/s",
            UNSET, "a positive number"),
        Key("stop", "End the run when the robot reaches the region (and no goal event is "
            "still to come).", "", "true", "true or false"),
    ),
)  # fmt: skip

_ESTIMATOR = Section(
    "estimator",
    "[estimator]",
    "The UKF that estimates the parameters from the measured velocities, and the sensor "
    "model it assumes.",
    (
        Key("rate_hz", "Measurement (and UKF) rate.", "Hz", REQUIRED,
            "a positive number; `[planner].dt` a whole multiple of `1/rate_hz`"),
        Key("theta0", "The initial guess, physical like `[truth].theta`.", "kg, kg m², m",
            REQUIRED, _NTHETA),
        Key("theta_std0", "Prior standard deviation of each parameter (wide priors are "
            "allowed).", "kg, kg m², m", REQUIRED, f"{_NTHETA}, positive"),
        Key("velocity_noise_std", "Measurement noise σ of each linear velocity, as the "
            "filter's `R` and the planner's `Sigma` assume it (the truth's too, unless "
            "`[truth].velocity_noise_std` says otherwise).", "m/s", REQUIRED,
            "a number in [1e-12, 1e6]"),
        Key("angular_velocity_noise_std", "Measurement noise σ of each angular velocity "
            "(see `velocity_noise_std`).", "rad/s", REQUIRED, "a number in [1e-12, 1e6]"),
        Key("velocity_process_fraction", "UKF process noise on the velocities per "
            "measurement step, as a fraction of the measurement noise covariance "
            "(`Q_vv = fraction · R`).", "", "1e-2", "a number >= 0"),
        Key("param_process_std", "UKF random-walk σ on each parameter per measurement step, "
            "relative to `theta0` (to `theta_std0` for a parameter that may take either "
            "sign).", "", "1e-5", "a number >= 0"),
        Key("alpha", "Sigma-point spread (unset: the UKF's default, 1).", "", UNSET,
            "a number in (0, 1]"),
        Key("beta", "Sigma-point prior-knowledge weight (unset: the UKF's default, 2).", "",
            UNSET, "a number >= 0"),
        Key("kappa", "Sigma-point secondary scaling (unset: the UKF's default, 0).", "",
            UNSET, "a number"),
        Key("substeps", "RK4 substeps of the UKF's process model per measurement interval.",
            "", "1", "an integer >= 1"),
        Key("gate", "Innovation gate: a measurement whose NIS exceeds the chi-square "
            "quantile of this probability is rejected (not used). `false`: every "
            "measurement is used.", "", "0.9999", "a probability in (0, 1), or false"),
        Key("reacquire", "After this many consecutive gated measurements the next one that "
            "fails the gate re-acquires the velocities (the prediction, not the sensor, is "
            "taken to be wrong). `false`: never re-acquire. Needs a gate.", "", "10",
            "an integer >= 1, or false"),
        Key("nis_window", "Window of the filter's consistency monitor (the `consistent` "
            "series of a result and the `inconsistent_fraction` metric).", "measurements",
            "100", "an integer >= 1"),
        Key("detector", "A detector of unannounced parameter changes: see "
            "`[estimator.detector]` (unset: the UKF assumes constant parameters).", "", UNSET,
            "a table"),
    ),
)  # fmt: skip

_DETECTOR = Section(
    "estimator.detector",
    "[estimator.detector]",
    "The UKF's detector of unannounced parameter changes (`fimrs.ChangeDetector`): a GLR "
    "test for a parameter jump over staggered onsets and a windowed NIS test. Give the "
    "false-alarm rate as at most one of `false_alarm_interval` and `false_alarm_per_hour`.",
    (
        Key("false_alarm_interval", "Mean number of measurements between false alarms.",
            "measurements", "36000.0", "a number >= 1"),
        Key("false_alarm_per_hour", "Mean false alarms per hour, converted with "
            "`[estimator].rate_hz` (`interval = 3600 rate_hz / per_hour`).", "1/h", UNSET,
            "a positive number, at most one alarm per measurement"),
        Key("window", "Window of the NIS test and the longest onset the GLR looks back.",
            "measurements", "50", "an integer >= 2"),
        Key("channels", "Staggered GLR onsets within the window.", "", "10",
            "an integer in [1, window]"),
        Key("holdoff", "Measurements without alarms after an alarm or an announced change "
            "(unset: `window`).", "measurements", UNSET, "an integer >= 0"),
    ),
)  # fmt: skip

_PLANNER = Section(
    "planner",
    "[planner]",
    "The information-aware NMPC (`fimrs.NMPC`). Its cost is "
    "`Σ_i [e_iᵀ Q e_i + u_{i-1}ᵀ R u_{i-1} + γ crit(F_i)]` over the horizon.",
    (
        Key("dt", "Planning interval; the planner runs at `1/dt` Hz.", "s", REQUIRED,
            "a positive number, a whole multiple of `1/[estimator].rate_hz`"),
        Key("horizon", "Number of planning intervals N.", "", REQUIRED, "an integer >= 1"),
        Key("Q", "Diagonal of the error weight. The error is `[r, attitude, v, ω]` for "
            "RigidBody6 (12 entries, the attitude error's three components) and the state "
            "difference for a model without a quaternion.", "", REQUIRED,
            "`ne` numbers >= 0"),
        Key("R", "Diagonal of the input weight.", "", REQUIRED, "`nu` numbers >= 0"),
        Key("Q_terminal", "Diagonal of an extra weight on the last error (unset: none).", "",
            UNSET, "`ne` numbers >= 0"),
        Key("u_min", "Lower input bounds (RigidBody6: `[F (N), τ (N m)]`).", "N, N m",
            REQUIRED, "`nu` numbers, each <= its `u_max`"),
        Key("u_max", "Upper input bounds.", "N, N m", REQUIRED, "`nu` numbers"),
        Key("gamma", "The information weight's schedule: see `[planner.gamma]`.", "",
            "the defaults of `[planner.gamma]`", "a table"),
        Key("criterion", "Optimality criterion of the Fisher information: `tr(F⁻¹)` (A), "
            "`log det F⁻¹` (D) or `λ_max(F⁻¹)` (E).", "", '"A"',
            '"A", "D" or "E" (either case)'),
        Key("accumulate", "`\"sum\"`: `Σ_i crit(F_i)` over the horizon (the paper's); "
            "`\"terminal\"`: `crit(F_N)`.", "", '"sum"', '"sum" or "terminal"'),
        Key("info_scale", "Scaling `D` of the information `D F D`: `\"nominal\"` scales by "
            "the planner's current estimate (relative uncertainty, so kg and kg m² weigh "
            "alike), `\"none\"` leaves it unscaled, a list scales by those numbers (a "
            "parameter's typical size, for one whose estimate may be near zero).",
            "kg, kg m², m (a list)", '"nominal"',
            f'"nominal", "none", or {_NTHETA}, positive'),
        Key("info_mask", "Only the parameters marked true enter the information term "
            "(through their marginal covariance); unset: all.", "", UNSET,
            "`ntheta` booleans, at least one true"),
        Key("keep_out", "Spheres (discs for a planar model) on the position states that the "
            "planned nodes must stay outside, each `{ center = [...], radius = r }` "
            "(obstacle avoidance). The start, the goal and every goal event must lie "
            "outside each one.", "m", "[]",
            "an array of tables with `center` (one number per position state) and `radius` "
            "(positive)"),
        Key("max_iter", "SQP iterations per solve in `sqp` mode (unset: the planner's "
            "default, 30).", "", UNSET, "an integer >= 1"),
        Key("tol", "SQP convergence tolerance (unset: the planner's default, 1e-5).", "",
            UNSET, "a positive number"),
        Key("time_limit", "Wall-time budget of one solve: no new SQP iteration starts that "
            "would not fit (status `time_limit`); unset: none. A run with a time limit "
            "depends on the machine's speed.", "s", UNSET, "a positive number"),
        Key("excitation", "Amplitude of the excitation probe that starts an input channel "
            "the goal does not drive (the zero-input pitfall), as a fraction of the half "
            "input range; 0 disables it.", "", "0.1", "a number >= 0"),
        Key("substeps", "RK4 substeps per planning interval.", "", "1", "an integer >= 1"),
    ),
)  # fmt: skip

_GAMMA = Section(
    "planner.gamma",
    "[planner.gamma]",
    "The information weight γ(t, e, P_θ) of each solve (`fimrs.gamma`).",
    (
        Key("kind", "`\"paper\"`: `scale·(exp(−t/tau) + ‖e‖)`; `\"constant\"`: "
            "`scale·value`; `\"zero\"`: no information term; `\"covariance\"`: "
            "`scale·value·mean_j(σ_j/σ0_j)` with `σ0 = theta_std0`.", "", '"paper"',
            '"paper", "constant", "zero" or "covariance"'),
        Key("tau", "Time constant of the paper's schedule.", "s", "20.0", "a positive number"),
        Key("value", "The constant of `constant` and `covariance`.", "", "1.0",
            "a number >= 0"),
        Key("scale", "Multiplier of the schedule (0: no information term).", "", "1.0",
            "a number >= 0"),
    ),
)  # fmt: skip

_EVENT_COMMON = (
    Key("t", "When the event happens (applied at the first measurement instant at or after "
        "it); events come in time order.", "s", REQUIRED, "a number in [0, t_final]"),
    Key("kind", "What happens.", "", REQUIRED, '"grasp", "goal" or "thruster_fault"'),
)  # fmt: skip

_GRASP = Section(
    "events.grasp",
    '[[events]] kind = "grasp"',
    "The robot grasps a payload: the truth becomes the rigid union of robot and payload. "
    "Unannounced, the estimator has to notice the change itself (`[estimator.detector]`); "
    "announced, it keeps its estimate and restarts its parameter covariance.",
    (
        *_EVENT_COMMON,
        Key("mass", "The payload's mass.", "kg", REQUIRED, "a positive number"),
        Key("com", "The payload's centre of mass in the robot's body frame, from the body "
            "origin (off the origin needs `inertia = \"full\"`).", "m", REQUIRED, "3 numbers"),
        Key("inertia", "The payload's inertia tensor about its centre of mass, body axes.",
            "kg m²", REQUIRED,
            "a symmetric 3x3 matrix, or the six entries xx, yy, zz, xy, xz, yz; physical"),
        Key("announced", "Tell the estimator of the grasp.", "", "false", "true or false"),
        Key("theta_std", "The parameter σ the estimator restarts from (announced grasps only).",
            "kg, kg m², m", "`[estimator].theta_std0`", f"{_NTHETA}, positive"),
    ),
)  # fmt: skip

_GOAL_EVENT = Section(
    "events.goal",
    '[[events]] kind = "goal"',
    "A new goal from `t` on: the keys of `[goal]` besides `t` and `kind`. The goal region, "
    "the stop test and the metrics follow the goal in effect.",
    (*_EVENT_COMMON, *_state_keys("goal event")),
)

_THRUSTER = Section(
    "events.thruster_fault",
    '[[events]] kind = "thruster_fault"',
    "From `t` on, one input delivers a multiple of its command or is stuck at a value. Give "
    "exactly one of `scale` and `stuck`.",
    (
        *_EVENT_COMMON,
        Key("input", "Index of the faulty input.", "", REQUIRED, "an integer in [0, nu)"),
        Key("scale", "The input delivers `scale` times its command.", "", UNSET, "a number"),
        Key("stuck", "The input is stuck at this value.", "N or N m", UNSET, "a number"),
    ),
)  # fmt: skip

_METRICS = Section(
    "metrics",
    "[metrics]",
    "When an estimate counts as recovered after a parameter change (a grasp): every "
    "parameter within its tolerance and within `sigma_tol` of its own σ.",
    (
        Key("mass_rel_tol", "Mass: relative error.", "", "0.02", "a positive number"),
        Key("com_tol", "Centre of mass `cx, cy, cz`: absolute error.", "m", "0.01",
            "a positive number"),
        Key("inertia_rel_tol", "Every inertia entry: absolute error as a fraction of the "
            "truth's largest principal moment.", "", "0.05", "a positive number"),
        Key("sigma_tol", "Error in σ of the estimator.", "σ", "3.0", "a positive number"),
        Key("detection_window", "A detection within this time after a change is the "
            "change's; any other is a false alarm.", "s", "10.0", "a positive number"),
    ),
)  # fmt: skip

_CLAIMS = Section(
    "claims",
    "[claims]",
    "Thresholds of the claims that `fimrs compare` checks. The paper's comparison (no "
    "grasp) reads the `weak_*` keys; a comparison with grasps reads the others, and a claim "
    "without its threshold is not checked.",
    (
        Key("weak_parameter", "The parameter the goal alone barely excites, whose learning "
            "the information term must enable (unset: the one with the largest relative σ "
            "at the end of the γ = 0 run).", "", UNSET, "a parameter name of the model"),
        Key("weak_error_pct", "With information, the weak parameter's final error at most "
            "this.", "%", "2.0", "a positive number"),
        Key("weak_sigma_ratio", "The weak parameter's final σ with γ = 0 at least this many "
            "times its σ with information.", "", "5.0", "a positive number"),
        Key("detection_delay", "Every grasp detected within this time in the runs with a "
            "detector.", "s", UNSET, "a positive number"),
        Key("recovery_time", "With detection and information, every parameter back within "
            "its tolerance (`[metrics]`) within this time after each grasp.", "s", UNSET,
            "a positive number"),
        Key("false_alarms", "At most this many false alarms in each run with a detector.", "",
            UNSET, "an integer >= 0"),
        Key("nees", "With detection and information, the mean NEES per parameter outside "
            "the changes' windows at most this (1 for a consistent estimator).", "", UNSET,
            "a positive number"),
    ),
)  # fmt: skip

#: Every table of a scenario file, in the order of the reference.
SECTIONS: tuple[Section, ...] = (
    _TOP,
    _MODEL,
    _PLANT,
    _TRUTH,
    _START,
    _GOAL,
    _GOAL_REGION,
    _ESTIMATOR,
    _DETECTOR,
    _PLANNER,
    _GAMMA,
    _GRASP,
    _GOAL_EVENT,
    _THRUSTER,
    _METRICS,
    _CLAIMS,
)
#: The tables by their schema name.
SCHEMA: dict[str, Section] = {s.name: s for s in SECTIONS}


def section_keys(section: str) -> tuple[str, ...]:
    """The keys the table ``section`` (a name of :data:`SCHEMA`) documents.

    Parameters
    ----------
    section : str
        ``""`` for the top level, ``"planner.gamma"``, ``"events.grasp"``, ...

    Returns
    -------
    tuple of str
    """
    try:
        return SCHEMA[section].names
    except KeyError:
        raise KeyError(
            f"no scenario table {section!r} (known: {', '.join(map(repr, SCHEMA))})"
        ) from None


def _cell(text: str) -> str:
    """Text for a Markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")


def _default_cell(default: str) -> str:
    if default == REQUIRED:
        return "**required**"
    if default == UNSET:
        return "unset"
    if default[:1] in '0123456789-[{"' or default in ("true", "false"):
        return f"`{default}`"
    return default


def _render_section(section: Section) -> list[str]:
    lines = [f"## `{section.header}`" if section.name else "## Top level", "", section.doc, ""]
    lines += ["| key | meaning | unit | default | allowed |", "|---|---|---|---|---|"]
    for k in section.keys:
        cells = (f"`{k.name}`", k.doc, k.unit, _default_cell(k.default), k.allowed)
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return [*lines, ""]


_PREAMBLE = """\
# Scenario format

A scenario is a TOML file that describes one closed-loop experiment: the robot, its start
and goal, the estimator, the planner, and what happens during the run. `fimrs scenarios`
lists the shipped ones and where their files are; `fimrs scenario show NAME` prints one.
`fimrs.load_scenario` validates a file: an unknown key or a bad value is an error that
names the key (`[planner].horizon: expected an integer >= 1, got -3`).

Units are SI (s, m, kg, kg m², N, N m) except where a key's name says otherwise
(`_deg`, `_hz`, `_pct`). "unset" means the key is optional and its absence means the
feature is off or the component's own default is used. `ntheta`, `nu`, `nx` and `ne` are
the model's numbers of parameters, inputs, states and error components (RigidBody6: 4, 6,
13, 12; Planar3: 2, 3, 6, 6).

Command-line overrides use the same keys: `fimrs run paper-6dof --set planner.horizon=20`.

This page is generated from the validator's schema (`fimrs.scenario_schema`); `fimrs
scenario reference` prints it.
"""


def render_markdown() -> str:
    """The scenario reference as Markdown (the text of ``docs/scenarios.md``).

    Returns
    -------
    str
        One section per table of :data:`SECTIONS`, each a table of its keys with their
        meaning, unit, default and allowed values.
    """
    lines = [_PREAMBLE]
    for section in SECTIONS:
        lines += _render_section(section)
    return "\n".join(lines).rstrip("\n") + "\n"
