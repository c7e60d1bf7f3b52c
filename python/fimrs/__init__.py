"""fimrs: information-aware planning for robots with uncertain dynamics parameters.

A Rust core (``fimrs._core``) implements quaternion rigid-body propagation, the
exact derivatives of the discrete RK4 map, the parameter sensitivities, the
Fisher information matrix with its optimality criteria and their exact input
gradient, an Unscented Kalman Filter, and the NMPC's QP stage (assembly and
Clarabel solves). Python runs the information-aware sequential-QP NMPC and the
closed loop.

Reference: K. Albee, M. Ekal, R. Ventura, R. Linares, "Combining Parameter
Identification and Trajectory Optimization: Real-time Planning for Information
Gain", ASTRA 2019.
"""

from fimrs import gamma, models, reference
from fimrs._core import (
    QUATERNION_TOLERANCE,
    UKF,
    FimrsError,
    NumericalError,
    Planar3,
    RigidBody6,
    Rollout,
    UKFHistory,
    __version__,
    fisher_information,
    info_cost,
    info_gauss_newton,
)
from fimrs.models import ModelDescription
from fimrs.nmpc import NMPC, Plan
from fimrs.scenario import Scenario, load_scenario
from fimrs.sim import SimResult, simulate

__all__ = [
    # models
    "RigidBody6",
    "Planar3",
    "Rollout",
    "models",
    "ModelDescription",
    # information
    "fisher_information",
    "info_cost",
    "info_gauss_newton",
    # estimation
    "UKF",
    "UKFHistory",
    # planning
    "NMPC",
    "Plan",
    "gamma",
    "reference",
    # closed loop
    "Scenario",
    "load_scenario",
    "simulate",
    "SimResult",
    "plots",
    # errors and constants
    "FimrsError",
    "NumericalError",
    "QUATERNION_TOLERANCE",
    "__version__",
]


def __getattr__(name: str):
    # matplotlib is heavy: ``fimrs.plots`` is imported on first use only.
    if name == "plots":
        import importlib

        return importlib.import_module("fimrs.plots")
    raise AttributeError(f"module 'fimrs' has no attribute {name!r}")
