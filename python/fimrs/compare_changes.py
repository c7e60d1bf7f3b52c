"""The ``compare`` experiment of a scenario whose parameters change (grasp events).

Four closed loops (:data:`CHANGE_RUNS`) on variants of the scenario that differ only in how
the estimator learns of the grasps: detected by the UKF's change detector, with and
without information weighting; not at all (a UKF that assumes constant parameters); or
announced (the grasp events call ``reset_parameters``). The report holds their metrics
(detection delay, time until every parameter is back within tolerance, NEES, settling,
fuel), the claims of the scenario's ``[claims]`` table checked against them, and the
figures (:data:`CHANGE_FIGURES`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from fimrs._output import _plots
from fimrs._plotstyle import finish
from fimrs.events import GraspEvent
from fimrs.scenario import DetectorSpec, Scenario

__all__ = ["CHANGE_RUNS", "CHANGE_FIGURES", "has_grasps", "change_variant", "RunSpec"]


@dataclass(frozen=True)
class RunSpec:
    """How one run of the comparison learns of the grasps."""

    detect: bool
    info: bool
    announced: bool


#: The runs: label → how the estimator learns of the grasps.
CHANGE_RUNS = {
    "detection, info": RunSpec(detect=True, info=True, announced=False),
    "detection, γ=0": RunSpec(detect=True, info=False, announced=False),
    "constant θ": RunSpec(detect=False, info=True, announced=False),
    "announced": RunSpec(detect=False, info=True, announced=True),
}

#: The figures (as PNG, the default format), in the order the report lists them.
CHANGE_FIGURES = ("change-parameters.png", "change-detector.png", "change-tracking.png")


def has_grasps(sc: Scenario) -> bool:
    """The scenario has grasp events (its parameters change during the run)."""
    return any(isinstance(e, GraspEvent) for e in sc.events)


def change_variant(sc: Scenario, spec: RunSpec) -> Scenario:
    """The scenario with its grasps announced or not and its detector on or off (the
    scenario's ``[estimator.detector]``, or the default detector if it has none)."""
    d = sc.to_dict()
    d["estimator"].pop("detector", None)
    if spec.detect:
        detector = sc.estimator.detector or DetectorSpec()
        d["estimator"]["detector"] = {k: v for k, v in vars(detector).items() if v is not None}
    for event in d["events"]:
        if event["kind"] == "grasp":
            event["announced"] = spec.announced
            if not spec.announced:
                event.pop("theta_std", None)
    return Scenario.from_dict(d, name=sc.name)


def change_runs(
    sc: Scenario, *, seed: int, planner: str, progress: bool
) -> tuple[dict[str, Any], dict[str, float]]:
    """The runs of :data:`CHANGE_RUNS` and their wall times."""
    from fimrs.sim import simulate

    results, walls = {}, {}
    for label, spec in CHANGE_RUNS.items():
        t0 = time.perf_counter()
        results[label] = simulate(
            change_variant(sc, spec),
            info=spec.info,
            seed=seed,
            planner=planner,
            progress=progress,
        )
        results[label].options["run"] = label
        walls[label] = time.perf_counter() - t0
    return results, walls


def grasp_times(results: dict[str, Any]) -> list[float]:
    """The times at which the grasps were applied (from the first run's event log)."""
    first = next(iter(results.values()))
    return [float(e["t"]) for e in first.events if e["kind"] == "grasp"]


def _zoom(sc: Scenario, changes: list[float]) -> tuple[float, float]:
    """The time window of the zoomed figure: 5 s before the first change to the recovery
    time (or detection window) after the last one."""
    after = max(sc.claims.recovery_time or 0.0, 2.0 * sc.metrics.detection_window)
    return max(0.0, changes[0] - 5.0), min(sc.t_final, changes[-1] + after + 5.0)


def change_figures(results: dict[str, Any]) -> dict[str, Any]:
    """The figures of :data:`CHANGE_FIGURES`, by file stem."""
    from fimrs import change_plots as cp

    sc = next(iter(results.values())).scenario
    changes = grasp_times(results)
    t0, t1 = _zoom(sc, changes)
    tracking = _plots().plot_tracking(results)
    cp.mark_times(tracking.axes, changes)
    for legend in tracking.legends:  # again, with the changes
        legend.remove()
    finish(tracking, tracking.axes, owned=True, title=None)
    detecting = {k: r for k, r in results.items() if CHANGE_RUNS[k].detect}
    return {
        "change-parameters": cp.plot_parameters_window(results, t0, t1, changes),
        "change-detector": cp.plot_detector(detecting, changes),
        "change-tracking": tracking,
    }
