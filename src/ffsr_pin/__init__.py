"""ffsr-pin: dynamics and control of free-floating space robots, on Pinocchio.

``import ffsr_pin`` is light and headless: plotting, meshcat and Dask are
imported only by the modules that need them (``plots``, ``viz``, ``campaign``).
"""

from . import controllers, disturbances, metrics, scenarios, trajectories
from .controllers import ComputedTorqueController, Controller, PDController
from .exceptions import (
    ConfigurationError,
    FfsrPinError,
    InvalidRobotError,
    NonFiniteError,
    ShapeError,
    SimulationDiverged,
    UnknownFrameError,
)
from .results import SimulationResult, load
from .robot import TWO_LINK_NOMINAL_URDF, TWO_LINK_URDF, SpaceRobot
from .simulation import INTEGRATORS, FreeFloatingPlant, simulate
from .trajectories import Reference, Trajectory

__version__ = "0.1.0"

__all__ = [
    "INTEGRATORS",
    "TWO_LINK_NOMINAL_URDF",
    "TWO_LINK_URDF",
    "ComputedTorqueController",
    "ConfigurationError",
    "Controller",
    "FfsrPinError",
    "FreeFloatingPlant",
    "InvalidRobotError",
    "NonFiniteError",
    "PDController",
    "Reference",
    "ShapeError",
    "SimulationDiverged",
    "SimulationResult",
    "SpaceRobot",
    "Trajectory",
    "UnknownFrameError",
    "__version__",
    "controllers",
    "disturbances",
    "load",
    "metrics",
    "scenarios",
    "simulate",
    "trajectories",
]
