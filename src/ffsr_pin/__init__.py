"""ffsr-pin: dynamics and control of free-floating space robots, on Pinocchio."""

from .exceptions import (
    ConfigurationError,
    FfsrPinError,
    InvalidRobotError,
    NonFiniteError,
    ShapeError,
    SimulationDiverged,
    UnknownFrameError,
)
from .robot import TWO_LINK_NOMINAL_URDF, TWO_LINK_URDF, SpaceRobot

__version__ = "0.1.0"

__all__ = [
    "TWO_LINK_NOMINAL_URDF",
    "TWO_LINK_URDF",
    "ConfigurationError",
    "FfsrPinError",
    "InvalidRobotError",
    "NonFiniteError",
    "ShapeError",
    "SimulationDiverged",
    "SpaceRobot",
    "UnknownFrameError",
    "__version__",
]
