r"""The dynamics backends by name: which exist, which are available here (and why not), making one.

As qpsolvers names its solvers, ffsr-pin names its dynamics backends
(:class:`~ffsr_pin.dynamics.backend.DynamicsBackend`):

* ``"python"``: :class:`~ffsr_pin.dynamics.backend.PythonBackend`, Pinocchio's Python bindings;
  always available, the reference path;
* ``"compiled"``: :class:`~ffsr_pin.dynamics.compiled.CompiledBackend`, the same Pinocchio
  algorithms in one C++ call each; available where the kernel builds
  (:mod:`ffsr_pin.dynamics.kernel_build`: a C++ compiler and CMake, once, about a minute);
* ``"auto"``: the compiled one when it is available, else the Python one with one
  :class:`~ffsr_pin.exceptions.KernelUnavailableWarning` saying why (once per reason and process).

A robot names its backend, ``SpaceRobot(model, backend="auto" | "compiled" | "python")`` (and
its builders, ``from_urdf``, ``from_example_robot``...); the default is ``"auto"``. Asking for
``"compiled"`` where it cannot be built or cannot take the model raises
:class:`~ffsr_pin.exceptions.KernelUnavailableError` with the reason: nothing falls back
silently. :func:`backends` lists every backend with its availability and, for one that is not
available, why; :func:`available_backends` lists the names that are.

The environment variable ``FFSR_PIN_KERNEL`` sets what ``"auto"`` means for a whole process
(a robot that names ``"compiled"`` or ``"python"`` is not affected): ``auto`` (the default),
``off`` (the Python backend, no warning), ``require`` (the compiled one, raising
:class:`~ffsr_pin.exceptions.KernelUnavailableError` instead of falling back; CI sets it, so that
no test quietly runs without the compiled backend).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import pinocchio as pin

from ..exceptions import ConfigurationError, KernelUnavailableError, KernelUnavailableWarning
from . import kernel_build
from .backend import DynamicsBackend, PythonBackend
from .compiled import compiled_backend

#: The backends, in the order ``"auto"`` prefers them.
BACKEND_NAMES: tuple[str, ...] = ("compiled", "python")
#: What a robot may name: a backend, or ``"auto"``.
BACKEND_CHOICES: tuple[str, ...] = ("auto", *BACKEND_NAMES)
#: What each backend is (:func:`backends`).
DESCRIPTIONS = {
    "compiled": "Pinocchio's C++ algorithms in one call each (_kernel/kernel.cpp, built on first use)",
    "python": "Pinocchio's Python bindings and ffsr_pin.dynamics.reduction (the reference path)",
}
#: The values of ``FFSR_PIN_KERNEL`` and the backend each makes ``"auto"`` mean (``None``: compiled, else python).
MODES = {"auto": None, "off": "python", "require": "compiled"}

_warned: set[str] = set()


@dataclass(frozen=True)
class BackendInfo:
    """One dynamics backend as :func:`backends` reports it.

    Attributes:
        name: its name (``"compiled"``, ``"python"``).
        available: whether a robot can use it here.
        reason: why not, when it is not available (else ``None``).
        description: what it is.
    """

    name: str
    available: bool
    reason: str | None
    description: str


def mode() -> str:
    """``"auto"``, ``"off"`` or ``"require"`` from ``FFSR_PIN_KERNEL`` (what ``"auto"`` means in this process).

    Raises:
        KernelUnavailableError: another value.
    """
    value = os.environ.get("FFSR_PIN_KERNEL", "auto").strip().lower() or "auto"
    if value not in MODES:
        raise KernelUnavailableError(f"FFSR_PIN_KERNEL={value!r}: expected {', '.join(MODES)}")
    return value


def check_backend_name(name: str) -> str:
    """``name`` when it is one of :data:`BACKEND_CHOICES`.

    Raises:
        ConfigurationError: any other value, naming the choices.
    """
    if not isinstance(name, str) or name not in BACKEND_CHOICES:
        raise ConfigurationError(f"unknown dynamics backend {name!r}; choose from {', '.join(BACKEND_CHOICES)} "
                                 "(ffsr_pin.available_backends() lists those available here)")
    return name


def _compiled_unavailable() -> str | None:
    """Why the compiled backend cannot be used here (it is built on the first call), or ``None``."""
    try:
        kernel_build.load_module()
    except KernelUnavailableError as error:
        return str(error)
    return None


def backends() -> dict[str, BackendInfo]:
    """Every dynamics backend, by name, with its availability here and the reason when it is not available.

    The first call builds the compiled kernel if it is not in the cache (about a minute, once).
    """
    reasons = {"compiled": _compiled_unavailable(), "python": None}
    return {name: BackendInfo(name, reasons[name] is None, reasons[name], DESCRIPTIONS[name])
            for name in BACKEND_NAMES}


def available_backends() -> list[str]:
    """The names of the dynamics backends a robot can use here, in the order ``"auto"`` prefers them."""
    return [name for name, info in backends().items() if info.available]


def make_backend(model: pin.Model, name: str = "auto", data: pin.Data | None = None) -> DynamicsBackend:
    """The dynamics backend ``name`` (see the module docstring) for ``model`` (free-flyer root, zero gravity).

    Args:
        model: the robot's Pinocchio model.
        name: ``"auto"``, ``"compiled"`` or ``"python"``.
        data: a ``pin.Data`` of ``model`` for the Python backend (default: a new one).

    Raises:
        ConfigurationError: an unknown name.
        KernelUnavailableError: ``"compiled"`` (or ``"auto"`` with ``FFSR_PIN_KERNEL=require``) where the
            compiled backend cannot be built or cannot take ``model``; the message says why.
    """
    check_backend_name(name)
    if name == "python":
        return PythonBackend(model, data)
    if name == "compiled":
        try:
            return compiled_backend(model)
        except KernelUnavailableError as error:
            raise KernelUnavailableError(f"the compiled backend was asked for (backend='compiled') but {error}"
                                         ) from None
    wanted = MODES[mode()]
    if wanted == "python":
        return PythonBackend(model, data)
    try:
        return compiled_backend(model)
    except KernelUnavailableError as error:
        if wanted == "compiled":
            raise KernelUnavailableError(f"compiled kernel required (FFSR_PIN_KERNEL=require) but {error}") from None
        reason = str(error)
    if reason not in _warned:
        _warned.add(reason)
        warnings.warn(f"ffsr_pin: compiled kernel not used ({reason}); running the pure-Python path",
                      KernelUnavailableWarning, stacklevel=3)
    return PythonBackend(model, data)
