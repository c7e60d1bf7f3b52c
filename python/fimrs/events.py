"""Things that happen during a closed-loop run: the ``[[events]]`` of a scenario.

Each event has a time ``t`` (s, in ``[0, t_final]``, in time order) and a ``kind``:

``grasp``
    The robot grasps a payload (``mass``, ``com``: its centre of mass in the robot's body
    frame relative to the body origin, ``inertia``: 3x3 about its centre of mass in the
    body axes, or the six entries xx, yy, zz, xy, xz, yz). The plant's truth becomes the
    rigid union (:func:`fimrs.inertia.combine`). With ``announced = true`` the loop also
    tells the estimator, which keeps its estimate and restarts its parameter covariance at
    ``diag(theta_std²)`` (``theta_std``: one standard deviation per parameter, in the
    model's order; default ``[estimator].theta_std0``) through
    ``estimator.reset_parameters(theta=None, P_theta=...)``. Unannounced, the estimator
    has to notice the change itself.
``goal``
    A new goal (the keys of the ``[goal]`` table): ``planner.set_goal`` from then on; the
    goal region, the stop test and the metrics follow the goal in effect.
``thruster_fault``
    From ``t`` on, input ``input`` delivers ``scale`` times the command
    (:class:`fimrs.faults.ScaledThruster`) or is ``stuck`` at a value
    (:class:`fimrs.faults.StuckThruster`).

The loop applies an event at the first measurement instant at or after its time (within
1e-9 s); an event at ``t_final`` comes after the last step and changes nothing. What was
applied when is recorded in :attr:`fimrs.SimResult.events`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from fimrs.errors import fail
from fimrs.faults import Fault, ScaledThruster, StuckThruster
from fimrs.plant import Payload

__all__ = [
    "EVENT_KINDS",
    "GraspEvent",
    "GoalEvent",
    "ThrusterFaultEvent",
    "Event",
    "EventRunner",
]

#: The ``kind`` of each event table.
EVENT_KINDS = ("grasp", "goal", "thruster_fault")
#: How far before its time an event may be applied (s), for times rounded to the grid.
_EPS = 1e-9


@dataclass(frozen=True)
class GraspEvent:
    """The robot grasps a payload at ``t`` (see the module's notes)."""

    t: float
    mass: float
    com: tuple[float, ...]
    inertia: tuple[float, ...]
    announced: bool = False
    theta_std: tuple[float, ...] | None = None
    kind: ClassVar[str] = "grasp"

    @property
    def payload(self) -> Payload:
        """The grasped payload."""
        return Payload(self.mass, self.com, self.inertia, name=f"payload_t{self.t:g}")

    def to_dict(self, model: Any) -> dict[str, Any]:
        """The event's table (what the scenario parser reads back)."""
        d: dict[str, Any] = {"t": self.t, "kind": self.kind, "mass": self.mass}
        d.update(com=list(self.com), inertia=list(self.inertia), announced=self.announced)
        if self.theta_std is not None:
            d["theta_std"] = list(self.theta_std)
        return d


@dataclass(frozen=True)
class GoalEvent:
    """A new goal from ``t`` on; ``goal`` is a :class:`fimrs.scenario.StateSpec`."""

    t: float
    goal: Any
    kind: ClassVar[str] = "goal"

    def to_dict(self, model: Any) -> dict[str, Any]:
        """The event's table (what the scenario parser reads back)."""
        return {"t": self.t, "kind": self.kind, **self.goal.to_dict(model)}


@dataclass(frozen=True)
class ThrusterFaultEvent:
    """Input ``input`` scaled by ``scale`` or stuck at ``stuck`` from ``t`` on."""

    t: float
    input: int
    scale: float | None = None
    stuck: float | None = None
    kind: ClassVar[str] = "thruster_fault"

    def fault(self) -> Fault:
        """The actuator fault of this event."""
        if self.stuck is not None:
            return StuckThruster(input=self.input, value=self.stuck, t=self.t)
        return ScaledThruster(input=self.input, scale=float(self.scale), t=self.t)

    def to_dict(self, model: Any) -> dict[str, Any]:
        """The event's table (what the scenario parser reads back)."""
        d: dict[str, Any] = {"t": self.t, "kind": self.kind, "input": self.input}
        d.update({"stuck": self.stuck} if self.stuck is not None else {"scale": self.scale})
        return d


Event = GraspEvent | GoalEvent | ThrusterFaultEvent


class EventRunner:
    """Applies a scenario's events to a run as their times come.

    Parameters
    ----------
    events : sequence of Event
        In time order.
    plant, planner, estimator : objects
        The run's; a grasp calls ``plant.grasp``, an announced one
        ``estimator.reset_parameters``, a goal ``planner.set_goal``.
    model : ModelDescription
        Reads a goal event's state.
    theta_std0 : sequence of float
        The default σ of an announced grasp.
    x_goal : array
        The goal at the start.

    Raises
    ------
    fimrs.FimrsError
        An event needs a method that the planner or the estimator does not have (checked
        before the run starts).
    """

    def __init__(
        self,
        events: Any,
        *,
        plant: Any,
        planner: Any,
        estimator: Any,
        model: Any,
        theta_std0: Any,
        x_goal: np.ndarray,
    ) -> None:
        self.pending = list(events)
        self.plant, self.planner, self.estimator, self.model = plant, planner, estimator, model
        self.theta_std0 = np.asarray(theta_std0, dtype=float)
        self.x_goal = np.asarray(x_goal, dtype=float).copy()
        self.log: list[dict[str, Any]] = []
        self._check_interfaces()

    def _check_interfaces(self) -> None:
        if any(isinstance(e, GoalEvent) for e in self.pending):
            if not callable(getattr(self.planner, "set_goal", None)):
                raise fail(
                    "goal event", "a planner with set_goal(x_goal)", type(self.planner).__name__
                )
        if any(isinstance(e, GraspEvent) and e.announced for e in self.pending):
            if not callable(getattr(self.estimator, "reset_parameters", None)):
                raise fail(
                    "announced grasp event",
                    "an estimator with reset_parameters(theta, P_theta)",
                    type(self.estimator).__name__,
                )

    def faults(self) -> list[Fault]:
        """The actuator faults of the thruster-fault events (each acts from its time)."""
        return [e.fault() for e in self.pending if isinstance(e, ThrusterFaultEvent)]

    @property
    def goal_pending(self) -> bool:
        """A goal event is still to come."""
        return any(isinstance(e, GoalEvent) for e in self.pending)

    def fire(self, t: float) -> None:
        """Apply every pending event whose time has come by ``t``."""
        while self.pending and self.pending[0].t <= t + _EPS:
            event = self.pending.pop(0)
            record = {"t": float(t), "t_event": float(event.t), "kind": event.kind}
            record.update(self._apply(event))
            self.log.append(record)

    def _apply(self, event: Event) -> dict[str, Any]:
        if isinstance(event, GraspEvent):
            return self._grasp(event)
        if isinstance(event, GoalEvent):
            self.x_goal = event.goal.vector(self.model)
            self.planner.set_goal(self.x_goal)
            return {"x_goal": self.x_goal.tolist()}
        fault = event.fault()
        return {"input": event.input, "fault": repr(fault)}

    def _grasp(self, event: GraspEvent) -> dict[str, Any]:
        self.plant.grasp(event.payload)
        out: dict[str, Any] = {"announced": event.announced, "mass": event.mass}
        out.update(com=list(event.com), theta_true=np.asarray(self.plant.theta).tolist())
        if event.announced:
            std = self.theta_std0 if event.theta_std is None else np.asarray(event.theta_std)
            self.estimator.reset_parameters(theta=None, P_theta=np.diag(np.square(std)))
            out["theta_std"] = std.tolist()
        return out
