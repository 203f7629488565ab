"""Named controller presets: ``name -> factory(scenario, **overrides) -> Controller``.

Control-law modules register their presets here with :func:`register_controller`
at import (``ffsr_pin.controllers`` imports them all), and
:meth:`ffsr_pin.scenarios.Scenario.controller` builds them by name. A factory
receives the scenario (robot, nominal model, trajectory, ``dt``, ``gains``)
and keyword overrides of the preset's parameters.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..exceptions import ConfigurationError
from .base import Controller

ControllerFactory = Callable[..., Controller]
#: name -> factory(scenario, **overrides)
CONTROLLERS: dict[str, ControllerFactory] = {}


def register_controller(name: str) -> Callable[[ControllerFactory], ControllerFactory]:
    """Decorator registering a controller factory under ``name``."""

    def decorate(factory: ControllerFactory) -> ControllerFactory:
        CONTROLLERS[name] = factory
        return factory

    return decorate


def available_controllers() -> list[str]:
    """Sorted names of every registered preset."""
    return sorted(CONTROLLERS)


def build_controller(name: str, scenario: Any, **overrides: Any) -> Controller:
    """A fresh controller of preset ``name`` for ``scenario``.

    Raises:
        ConfigurationError: unknown name (the message lists the available ones).
    """
    if name not in CONTROLLERS:
        raise ConfigurationError(f"unknown controller {name!r}; available: {', '.join(available_controllers())}")
    return CONTROLLERS[name](scenario, **overrides)


@register_controller("pd")
def _pd(scenario: Any, **overrides: Any) -> Controller:
    from .baselines import PDController

    g = {**scenario.gains, **overrides}
    return PDController(scenario.robot.n, Kp=g["Kp"], Kd=g["Kd"])


@register_controller("computed_torque")
def _computed_torque(scenario: Any, **overrides: Any) -> Controller:
    from .baselines import ComputedTorqueController

    g = {**scenario.gains, **overrides}
    return ComputedTorqueController(scenario.nominal, Lambda=g["Lambda"], Kv=g.get("Kv", g["Kd"]))
