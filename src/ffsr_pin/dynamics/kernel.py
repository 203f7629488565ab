"""The names of ``ffsr_pin.kernel`` before the compiled backend was split, kept importable for one release.

The build cache is :mod:`ffsr_pin.dynamics.kernel_build`, the adapter (the
compiled :class:`~ffsr_pin.dynamics.backend.DynamicsBackend`)
:mod:`ffsr_pin.dynamics.compiled`, and the choice of a backend by name
:mod:`ffsr_pin.dynamics.registry` (``SpaceRobot(model, backend=...)``). New code
imports those.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

import pinocchio as pin

from ..exceptions import KernelError as KernelError  # re-exported: the kernel's place in the error tree
from ..exceptions import KernelUnavailableError as KernelUnavailableError
from ..exceptions import KernelUnavailableWarning as KernelUnavailableWarning
from . import kernel_build
from .backend import BatchStepper, DynamicsBackend, Stepper
from .compiled import CompiledBackend as CompiledBackend
from .compiled import CompiledBatchStepper as CompiledBatchStepper
from .compiled import CompiledStepper as CompiledStepper
from .kernel_build import CMAKE_LISTS as CMAKE_LISTS
from .kernel_build import INSTALL_HINT as INSTALL_HINT
from .kernel_build import MODULE_NAME as MODULE_NAME
from .kernel_build import SOURCE as SOURCE
from .kernel_build import cache_dir as cache_dir
from .registry import make_backend
from .registry import mode as mode


def load_module() -> ModuleType | None:
    """The compiled extension module, or ``None`` when it cannot be built
    (:func:`ffsr_pin.dynamics.kernel_build.load_module` raises the reason instead)."""
    try:
        return kernel_build.load_module()
    except KernelUnavailableError:
        return None


def build(model: pin.Model) -> CompiledBackend | None:
    """The backend ``"auto"`` makes for ``model`` when it is the compiled one, else ``None``
    (:func:`ffsr_pin.dynamics.registry.make_backend`)."""
    if mode() == "off":
        return None
    chosen = make_backend(model, "auto")
    return chosen if isinstance(chosen, CompiledBackend) else None


def select(model: pin.Model, data: pin.Data | None = None) -> DynamicsBackend:
    """``make_backend(model, "auto", data)`` (:func:`ffsr_pin.dynamics.registry.make_backend`)."""
    return make_backend(model, "auto", data)


def batch_stepper(backends: Sequence[DynamicsBackend], steppers: Callable[[], list[Stepper]],
                  batched_load: Any) -> BatchStepper:
    """``backends[0].batch_stepper(backends, steppers(), batched_load)``
    (:meth:`ffsr_pin.dynamics.backend.DynamicsBackend.batch_stepper`)."""
    return backends[0].batch_stepper(backends, steppers(), batched_load)
