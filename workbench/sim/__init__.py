"""Simulator of the hybrid H-infinity / MRAC vibration-isolation loop
(plant, skyhook reference, H-infinity, MRAC, supervisor, bumpless transfer).

Does not import cvxpy or :mod:`workbench.hinf`: the controller is passed in.
"""

from .api import SATURATION_LIMIT_S, SimResult, simulate, simulate_batch, validate_controller
from .engine import SimSettings
from .scenario import Scenario

__all__ = ["Scenario", "simulate", "simulate_batch", "SimResult", "SimSettings", "validate_controller",
           "SATURATION_LIMIT_S"]
