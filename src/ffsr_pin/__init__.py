"""ffsr-pin: dynamics and control of free-floating space robots, on Pinocchio.

``import ffsr_pin`` is light and headless: plotting, meshcat and Dask are
imported only by the modules that need them (``plots``, ``viz``, ``campaign``).

The public API: the robot (:class:`SpaceRobot`), the closed loop
(:func:`simulate`, :class:`FreeFloatingPlant`), the controllers (the paper's
:class:`AdaptiveNNRobustController`, and the PD and computed-torque
baselines), references, external wrenches on frames (``ffsr_pin.wrenches``),
the result (:class:`SimulationResult`; read one with
:meth:`SimulationResult.load`) and the error tree. Everything else lives in
its module (``ffsr_pin.metrics``, ``ffsr_pin.scenarios``, ``ffsr_pin.viz``...).
"""

from . import controllers, disturbances, metrics, scenarios, trajectories, wrenches
from .controllers import AdaptiveNNRobustController, ComputedTorqueController, Controller, PDController
from .exceptions import (
    ConfigurationError,
    FfsrPinError,
    InvalidRobotError,
    NonFiniteError,
    ShapeError,
    SimulationDiverged,
    UnknownFrameError,
)
from .results import SimulationResult
from .robot import TWO_LINK_NOMINAL_URDF, TWO_LINK_URDF, SpaceRobot
from .simulation import FreeFloatingPlant, simulate
from .trajectories import Reference, Trajectory

__version__ = "0.1.0"

__all__ = [
    "AdaptiveNNRobustController",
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
    "metrics",
    "scenarios",
    "simulate",
    "trajectories",
    "wrenches",
]
