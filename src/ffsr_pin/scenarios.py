"""Named, validated set-ups: robot, nominal model, trajectory, disturbance, timing, gains.

:func:`paper_two_link` is the paper's Section 5. ``scenario.controller(name)``
builds a fresh controller from the registry :data:`CONTROLLERS`, which maps a
name to a factory ``factory(scenario, **overrides) -> Controller``; control-law
modules register their presets there with :func:`register_controller`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .controllers.base import Controller
from .controllers.baselines import ComputedTorqueController, PDController
from .disturbances import Disturbance, PaperDisturbance
from .exceptions import ConfigurationError
from .results import SimulationResult
from .robot import TWO_LINK_NOMINAL_URDF, TWO_LINK_URDF, SpaceRobot
from .trajectories import Trajectory, paper_trajectory

ControllerFactory = Callable[..., Controller]
#: name -> factory(scenario, **overrides)
CONTROLLERS: dict[str, ControllerFactory] = {}


def register_controller(name: str) -> Callable[[ControllerFactory], ControllerFactory]:
    """Decorator registering a controller factory under ``name``."""

    def decorate(factory: ControllerFactory) -> ControllerFactory:
        CONTROLLERS[name] = factory
        return factory

    return decorate


#: The paper's controller parameters (Section 5).
PAPER_GAINS: dict[str, float] = {
    "Kd": 15.0,  # [N m s/rad]
    "Kp": 20.0,  # [N m/rad]
    "epsilon_M": 0.9,  # [N m]
    "eta": 20.0,
    "Lambda": 6.0,  # [1/s]
    "gamma1": 8.0,
    "gamma2": 0.1,  # [1/s]
}


@dataclass
class Scenario:
    """A closed-loop set-up.

    Attributes:
        robot: the TRUE plant.
        nominal: the model a model-based controller may use (may equal ``robot``).
        trajectory, disturbance: the desired motion and the joint disturbance.
        t_final, dt: duration and control period [s].
        q0, dq0: initial joint coordinates and rates ``(n,)``.
        gains: named controller parameters shared by the presets.
        name: a label.
    """

    robot: SpaceRobot
    nominal: SpaceRobot
    trajectory: Trajectory
    disturbance: Disturbance | None
    t_final: float
    dt: float
    q0: np.ndarray
    dq0: np.ndarray
    gains: dict[str, float] = field(default_factory=lambda: dict(PAPER_GAINS))
    name: str = "scenario"

    def controller(self, name: str, **overrides: Any) -> Controller:
        """A fresh controller built by the factory registered as ``name``."""
        _load_control_laws()
        if name not in CONTROLLERS:
            raise ConfigurationError(f"unknown controller {name!r}; available: {', '.join(sorted(CONTROLLERS))}")
        return CONTROLLERS[name](self, **overrides)

    def run(self, controller: Controller | str, **options: Any) -> SimulationResult:
        """Simulate this scenario with ``controller`` (an object or a registered name)."""
        from .simulation import simulate

        if isinstance(controller, str):
            controller = self.controller(controller)
        return simulate(self.robot, controller, self.trajectory, t_final=self.t_final, dt=self.dt,
                        disturbance=self.disturbance, q0=self.q0, dq0=self.dq0, **options)


def _load_control_laws() -> None:
    """Import the modules that register presets (kept lazy to keep import light)."""
    import importlib

    for module in ("ffsr_pin.controllers.adaptive_nn",):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as error:
            if error.name != module:
                raise


@register_controller("pd")
def _pd(scenario: Scenario, **overrides: Any) -> Controller:
    g = {**scenario.gains, **overrides}
    return PDController(scenario.robot.n, Kp=g["Kp"], Kd=g["Kd"])


@register_controller("computed_torque")
def _computed_torque(scenario: Scenario, **overrides: Any) -> Controller:
    g = {**scenario.gains, **overrides}
    return ComputedTorqueController(scenario.nominal, Lambda=g["Lambda"], Kv=g.get("Kv", g["Kd"]))


def paper_two_link(*, disturbance_reading: str = "product") -> Scenario:
    """The paper's Section 5: two-link robot on a 300 kg base, 10 s at 1 kHz.

    True plant :data:`~ffsr_pin.TWO_LINK_URDF`, nominal model
    :data:`~ffsr_pin.TWO_LINK_NOMINAL_URDF` (the paper's estimates), the
    paper's trajectory and disturbance, ``q(0) = dq(0) = 0`` and the paper's
    gains :data:`PAPER_GAINS`. ``Kv`` of computed torque defaults to ``Kd``.
    """
    return Scenario(
        robot=SpaceRobot.from_urdf(TWO_LINK_URDF),
        nominal=SpaceRobot.from_urdf(TWO_LINK_NOMINAL_URDF),
        trajectory=paper_trajectory(),
        disturbance=PaperDisturbance(0.1, reading=disturbance_reading),
        t_final=10.0,
        dt=1e-3,
        q0=np.zeros(2),
        dq0=np.zeros(2),
        name="paper_two_link",
    )
