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

from typing import TYPE_CHECKING

from fimrs import gamma, inertia, models, reference
from fimrs._core import (
    QUATERNION_TOLERANCE,
    UKF,
    ChangeDetector,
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
from fimrs.campaign import CampaignInterrupted, RunError, montecarlo, run_seeds, sweep
from fimrs.models import ModelDescription
from fimrs.nmpc import NMPC, Plan, Status
from fimrs.scenario import Scenario, load_scenario
from fimrs.sim import SimResult, simulate

if TYPE_CHECKING:
    from fimrs.casadi_model import CasadiModel

__all__ = [
    # models
    "RigidBody6",
    "Planar3",
    "CasadiModel",
    "Rollout",
    "models",
    "ModelDescription",
    "inertia",
    # information
    "fisher_information",
    "info_cost",
    "info_gauss_newton",
    # estimation
    "UKF",
    "UKFHistory",
    "ChangeDetector",
    # planning
    "NMPC",
    "Plan",
    "Status",
    "gamma",
    "reference",
    # closed loop
    "Scenario",
    "load_scenario",
    "simulate",
    "SimResult",
    "plots",
    # campaigns
    "montecarlo",
    "sweep",
    "run_seeds",
    "RunError",
    "CampaignInterrupted",
    # errors and constants
    "FimrsError",
    "NumericalError",
    "QUATERNION_TOLERANCE",
    "__version__",
]


def __getattr__(name: str):
    # matplotlib and casadi are heavy: ``fimrs.plots`` and ``fimrs.CasadiModel`` are
    # imported on first use only.
    import importlib

    if name == "plots":
        return importlib.import_module("fimrs.plots")
    if name == "CasadiModel":
        return importlib.import_module("fimrs.casadi_model").CasadiModel
    raise AttributeError(f"module 'fimrs' has no attribute {name!r}")
