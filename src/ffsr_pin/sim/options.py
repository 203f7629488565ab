r"""The options of a run: one frozen, validated object for :func:`~ffsr_pin.sim.loop.simulate`,
:func:`~ffsr_pin.sim.batch.simulate_batch`, :class:`~ffsr_pin.scenario.presets.Scenario` and campaigns.

:class:`SimOptions` holds how a run is stepped and guarded (integrator, substeps, joint friction,
actuator limits, the divergence bounds, what is recorded, progress, external wrenches, a per-period
callback). It is checked once, when it is made (a :class:`~ffsr_pin.exceptions.ConfigurationError`
naming the option), and says which of its options the batched loop takes (:data:`BATCHED`,
:meth:`SimOptions.not_batched`). It remembers which options were given (:meth:`SimOptions.given`):
what a campaign's manifest records and a resume compares, so that options left at their defaults
stay absent from it, as they always were.

(The name is not ``RunOptions``: :class:`ffsr_pin.campaign.RunOptions` is what a campaign computes of each
run, windows and success rule, and carries one :class:`SimOptions`.)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dynamics.wrenches import FrameWrench
from ..exceptions import ConfigurationError
from .plant import INTEGRATORS

#: Default divergence bound on ``|dq|`` [rad/s] (:attr:`SimOptions.max_joint_velocity`).
DEFAULT_MAX_JOINT_VELOCITY = 1e3


def _batched(default: Any) -> Any:
    """A field the batched loop (:func:`~ffsr_pin.sim.batch.simulate_batch`) takes."""
    return field(default=default, metadata={"batched": True})


@dataclass(frozen=True)
class SimOptions:
    r"""How a run is stepped, guarded and recorded (module docstring); every field is a keyword of
    :func:`~ffsr_pin.sim.loop.simulate` of the same name and meaning.

    Attributes:
        integrator: ``"rk4"`` (default), ``"rk3"``, ``"rk2"`` or ``"euler"`` (:data:`~ffsr_pin.sim.plant.INTEGRATORS`).
        substeps: plant steps per control period (an integer >= 1).
        joint_friction: apply the URDF's joint damping and Coulomb friction.
        torque_limits: actuator limits: ``None``, ``"urdf"`` or ``(n,)`` [N m] (checked against the robot when the
            run starts, :func:`~ffsr_pin.sim.plant.torque_limits`).
        max_joint_velocity: divergence bound on ``|dq|`` [rad/s], > 0.
        max_torque: divergence bound on ``|tau|`` [N m], > 0 (default ``inf``: only a non-finite torque diverges).
        record_f: also record the TRUE :math:`f = M^*\ddot q_r + C^*\dot q_r` (needs ``controller.Lambda``).
        progress: a progress bar (``None``: on for long runs on a terminal).
        wrenches: external wrenches on frames of the robot (:mod:`ffsr_pin.dynamics.wrenches`), a tuple.
        callback: ``callback(k, t)`` after each control period, or ``None``.
        explicit: the names given when it was made (:meth:`from_mapping`); with those whose value is not the
            default, they are :meth:`given`. Not compared.
    """

    integrator: str = _batched("rk4")
    substeps: int = _batched(1)
    joint_friction: bool = _batched(False)
    torque_limits: Any = _batched(None)
    max_joint_velocity: float = _batched(DEFAULT_MAX_JOINT_VELOCITY)
    max_torque: float = _batched(math.inf)
    record_f: bool = _batched(False)
    progress: bool | None = _batched(None)
    wrenches: tuple[FrameWrench, ...] = ()
    callback: Callable[[int, float], None] | None = None
    explicit: frozenset[str] = field(default=frozenset(), compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise ConfigurationError(f"unknown integrator {self.integrator!r}; choose from {', '.join(INTEGRATORS)}")
        substeps = self.substeps
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ConfigurationError(f"substeps must be an integer >= 1, got {substeps!r}")
        for name in ("joint_friction", "record_f"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ConfigurationError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.progress is not None and not isinstance(self.progress, (bool, np.bool_)):
            raise ConfigurationError(f"progress must be True, False or None, got {self.progress!r}")
        for name in ("max_joint_velocity", "max_torque"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not value > 0 or math.isnan(value):
                raise ConfigurationError(f"{name} must be a positive number (a divergence bound), got {value!r}")
        if self.callback is not None and not callable(self.callback):
            raise ConfigurationError(f"callback must be callable as callback(k, t), got {self.callback!r}")
        wrenches = self.wrenches  # one wrench or None: as the plant takes them (dynamics.wrenches.bind)
        wrenches = (wrenches,) if isinstance(wrenches, FrameWrench) else () if wrenches is None else wrenches
        if not isinstance(wrenches, Sequence):
            raise ConfigurationError(f"wrenches must be a sequence of FrameWrench, got {type(wrenches).__name__}")
        object.__setattr__(self, "wrenches", tuple(wrenches))
        unknown = set(self.explicit) - set(NAMES)
        if unknown:
            raise ConfigurationError(f"unknown option(s) {sorted(unknown)}; the options are {', '.join(NAMES)}")

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any] | SimOptions | None, *,
                     where: str = "simulate options") -> SimOptions:
        """The options named in ``options`` (a mapping ``name -> value``; a :class:`SimOptions` as is; ``None``: none),
        remembered as given (:meth:`given`).

        Raises:
            ConfigurationError: an unknown name (``where`` and the known names are in the message) or a bad value.
        """
        if options is None:
            return cls()
        if isinstance(options, SimOptions):
            return options
        unknown = sorted(set(options) - set(NAMES))
        if unknown:
            raise ConfigurationError(f"{where}: unknown option(s) {', '.join(map(repr, unknown))}; the options "
                                     f"are {', '.join(NAMES)}")
        return cls(**options, explicit=frozenset(options))

    def merged(self, other: Mapping[str, Any] | SimOptions | None) -> SimOptions:
        """These options with those given in ``other`` over them (a mapping or :class:`SimOptions`; ``None``: as is)."""
        given = other.given() if isinstance(other, SimOptions) else dict(other or {})
        if not given:
            return self
        unknown = sorted(set(given) - set(NAMES))
        if unknown:
            raise ConfigurationError(f"unknown option(s) {', '.join(map(repr, unknown))}; the options are "
                                     f"{', '.join(NAMES)}")
        return dataclasses.replace(self, **given, explicit=self.explicit | frozenset(given))

    def given(self) -> dict[str, Any]:
        """``name -> value`` of the options given when it was made or that differ from their defaults, in field
        order: what a run description records (``campaign.json``) and ``simulate(**options.given())`` passes."""
        return {name: getattr(self, name) for name in NAMES
                if name in self.explicit or not _is_default(name, getattr(self, name))}

    def not_batched(self) -> list[str]:
        """The options in use that the batched loop does not take (set to other than their defaults), sorted."""
        return sorted(name for name in NAMES if name not in BATCHED and not _is_default(name, getattr(self, name)))


def _is_default(name: str, value: Any) -> bool:
    default = _DEFAULTS[name]
    if value is default:
        return True
    if name == "wrenches":
        return len(value) == 0
    return default is not None and isinstance(value, (bool, int, float, str, np.number)) and value == default


#: The option names, in field order.
NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(SimOptions) if f.name != "explicit")
#: The options the batched loop (:func:`~ffsr_pin.sim.batch.simulate_batch`) takes.
BATCHED: frozenset[str] = frozenset(f.name for f in dataclasses.fields(SimOptions) if f.metadata.get("batched"))
_DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(SimOptions)}


def call_options(options: SimOptions | None, keywords: Mapping[str, Any]) -> SimOptions:
    """The options of a call of :func:`~ffsr_pin.sim.loop.simulate` or :func:`~ffsr_pin.sim.batch.simulate_batch`:
    its keywords (``name -> value``, the signature's defaults included), or ``options`` when it is given; then every
    keyword must be at its default.

    Raises:
        ConfigurationError: ``options`` and a keyword that differs from its default (given both ways).
    """
    if options is None:
        return SimOptions(**keywords)
    if not isinstance(options, SimOptions):
        raise ConfigurationError(f"options must be a SimOptions, got {type(options).__name__}")
    both = [name for name, value in keywords.items() if not _is_default(name, value)]
    if both:
        raise ConfigurationError(f"give the run options as options= or as keywords, not both ({', '.join(both)})")
    return options


__all__ = ["BATCHED", "DEFAULT_MAX_JOINT_VELOCITY", "NAMES", "SimOptions", "call_options"]
