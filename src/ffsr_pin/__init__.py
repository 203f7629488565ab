"""ffsr-pin: dynamics and control of free-floating space robots, on Pinocchio.

``import ffsr_pin`` is light and headless: plotting, meshcat and Dask are
imported only by the modules that need them (``plots``, ``viz``, ``campaign``).

The public API: the robot (:class:`SpaceRobot`), the closed loop
(:func:`simulate`, :class:`FreeFloatingPlant`), the controllers (the paper's
:class:`AdaptiveNNRobustController`, and the PD and computed-torque
baselines), references, external wrenches on frames (``ffsr_pin.dynamics.wrenches``),
the result (:class:`SimulationResult`; read one with
:meth:`SimulationResult.load`), the dynamics backends by name (:func:`backends`,
:func:`available_backends`; ``SpaceRobot(model, backend=...)``) and the error tree. Everything else lives in
its module (``ffsr_pin.analysis.metrics``, ``ffsr_pin.scenario.presets``, ``ffsr_pin.viz``...).
"""

from . import _moved

_moved.install()  # the old module names (ffsr_pin.robot, ffsr_pin.simulation, ...) stay importable

from . import control, disturbances, trajectories  # noqa: E402
from . import control as controllers  # noqa: E402  (the package's name before the layers became folders)
from .analysis import metrics  # noqa: E402
from .control import AdaptiveNNRobustController, ComputedTorqueController, Controller, PDController  # noqa: E402
from .dynamics import wrenches  # noqa: E402
from .dynamics.registry import available_backends, backends  # noqa: E402
from .exceptions import (  # noqa: E402
    ConfigurationError,
    FfsrPinError,
    InvalidRobotError,
    NonFiniteError,
    ShapeError,
    SimulationDiverged,
    UnknownFrameError,
)
from .model.robot import TWO_LINK_NOMINAL_URDF, TWO_LINK_URDF, SpaceRobot  # noqa: E402
from .results import SimulationResult  # noqa: E402
from .scenario import presets as scenarios  # noqa: E402
from .sim.loop import FreeFloatingPlant, simulate  # noqa: E402
from .sim.options import SimOptions  # noqa: E402
from .trajectories import Reference, Trajectory  # noqa: E402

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
    "SimOptions",
    "SimulationDiverged",
    "SimulationResult",
    "SpaceRobot",
    "Trajectory",
    "UnknownFrameError",
    "__version__",
    "available_backends",
    "backends",
    "control",
    "controllers",
    "disturbances",
    "metrics",
    "scenarios",
    "simulate",
    "trajectories",
    "wrenches",
]
