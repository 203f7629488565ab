r"""The shared part of the task-space laws: :class:`TaskSpaceController` (the observed frame, the task error,
the logged internals, the actuator limit) and the task gains read every control period.

The laws themselves, one module each (``docs/task-space.md``): :mod:`.resolved_rate`,
:mod:`.reaction_null_space`, :mod:`.jacobian_transpose`, :mod:`.operational_space`,
:mod:`.task_adaptive_nn`. With :math:`e = [p_d - p;\ \log(R_d R^T)]` (rows of the task: position ``(3,)``
or pose ``(6,)``) and :math:`J = J^*` (the same rows).

The posture :math:`q_0` of the null-space task is the first observed ``q`` unless given. Every law logs
``ee_position``, ``ee_position_ref`` ``(3,)``, ``ee_rotation``, ``ee_rotation_ref`` ``(3, 3)`` (NaN for a
position-only task) and ``task_error`` (the norm of :math:`e`).
"""

from __future__ import annotations

import functools
import math
from typing import Any, ClassVar

import numpy as np

from ...exceptions import ConfigurationError
from ...trajectories import Reference
from ...validation import as_vector
from ..base import gain
from ..baselines import saturation
from .observation import FrameObservation, Observation, ObservationRequest, ObservingController
from .paths import TaskReference, task_error

_NAN_ROTATION = np.full((3, 3), np.nan)


def task_gain(value: Any, m: int, name: str) -> np.ndarray:
    """A task gain ``(m, m)`` diagonal from a scalar, or ``(6,)`` / ``(m,)`` entries (a 6-vector serves a
    position task with its first three)."""
    if type(value) is float:  # the per-step path of a scalar gain: no array to build
        return _checked_gain((), (value,), m, name)
    array = np.asarray(value, dtype=float)
    if array.ndim == 1 and array.shape == (6,) and m == 3:
        array = array[:3]
    return cached_gain(array, m, name)


def task_gain_product(value: Any, x: np.ndarray, name: str) -> np.ndarray:
    """``task_gain(value, m, name) @ x`` ``(m,)`` for ``x`` ``(m,)``. A valid scalar gain (positive and finite: what
    :func:`task_gain` checks of a scalar) is the product by that scalar, bitwise what the product by its diagonal
    matrix gives for a finite ``x`` (one rounded product per entry, the other terms exact zeros), without building
    or looking up the matrix; any other value goes through :func:`task_gain` (and its error, if it is not a gain)."""
    if type(value) is float and 0.0 < value < math.inf:
        return value * x
    return task_gain(value, len(x), name).dot(x)


def cached_gain(value: Any, n: int, name: str) -> np.ndarray:
    """:func:`~ffsr_pin.control.base.gain` of ``value`` (read-only), checked once per distinct value: the laws
    read their gains every control period, and the check (an eigen-decomposition) cost more than the law."""
    if type(value) is float:  # the per-step path of a scalar gain: no array to build
        return _checked_gain((), (value,), n, name)
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return gain(value, n, name)  # not numbers: gain's own error
    return _checked_gain(array.shape, tuple(array.ravel().tolist()), n, name)


@functools.lru_cache(maxsize=256)
def _checked_gain(shape: tuple[int, ...], entries: tuple[float, ...], n: int, name: str) -> np.ndarray:
    array = np.array(entries, dtype=float).reshape(shape)
    matrix = gain(array if array.ndim else float(array), n, name)
    matrix.flags.writeable = False  # shared by every call with the same value
    return matrix


class TaskSpaceController(ObservingController):
    """Shared part of the task-space laws: the observed frame, the task error, the logged internals and the
    actuator limit.

    The subclasses check their keyword arguments against the declarations of their presets
    (:data:`~ffsr_pin.control.task_space.resolved_rate.RESOLVED_RATE_PARAMETERS`, ...; a bad value raises
    :class:`~ffsr_pin.control.parameters.ParameterError` naming it).

    Args:
        n: joints.
        frame: the controlled frame (the reference's ``frame`` must match).
        dt: control period [s] (``None``: memoryless law).
        posture: the null-space posture ``q_0`` ``(n,)`` (default: the first observed ``q``).
        posture_gain: :math:`k_0` [1/s] of the null-space task.
        torque_limit: the actuator limit of each joint [N m] (scalar or ``(n,)``; ``None``: none): the law's command
            is saturated there (:meth:`saturate`; the laws of this package integrate nothing, so nothing winds
            up; ``task_adaptive_nn``'s inner joint law saturates and stops its adaptation itself).
    """

    log_names: ClassVar[tuple[str, ...]] = ("ee_position", "ee_position_ref", "ee_rotation", "ee_rotation_ref",
                                            "task_error")

    def __init__(self, n: int, frame: str, *, dt: float | None = None, posture: Any = None,
                 posture_gain: float = 1.0, torque_limit: Any = None) -> None:
        super().__init__(n, dt=dt)
        if not isinstance(frame, str):
            raise ConfigurationError(f"frame must be a frame name, got {frame!r}")
        self.frame = frame
        self.observes = ObservationRequest(frames=(frame,))
        self.posture_given = None if posture is None else as_vector(posture, n, "posture").copy()
        self.posture_gain = float(posture_gain)
        self.torque_limit = saturation(torque_limit, n)  # (n,) or None
        self.reset()

    def reset(self) -> None:
        self.posture = None if self.posture_given is None else self.posture_given.copy()
        self.ee_position = np.full(3, np.nan)
        self.ee_position_ref = np.full(3, np.nan)
        self.ee_rotation = _NAN_ROTATION.copy()
        self.ee_rotation_ref = _NAN_ROTATION.copy()
        self.task_error = math.nan

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        """The command ``tau`` ``(n,)`` [N m] clipped to ``[-torque_limit, torque_limit]`` (unchanged without one)."""
        if self.torque_limit is None:
            return tau
        return np.minimum(np.maximum(tau, -self.torque_limit), self.torque_limit)

    def _task(self, obs: Observation, ref: Reference) -> tuple[TaskReference, FrameObservation, np.ndarray,
                                                              np.ndarray, np.ndarray]:
        """``(ref, frame, J (m, n), e (m,), xdot (m,))`` and the logged internals updated."""
        if not isinstance(ref, TaskReference):
            raise ConfigurationError(f"controller {self.name!r} needs a task-space reference (TaskReference, from a "
                                     "TaskTrajectory / a [task] table), got a joint-space one")
        if ref.frame != self.frame:
            raise ConfigurationError(f"controller {self.name!r} controls frame {self.frame!r}, "
                                     f"the reference is for {ref.frame!r}")
        if self.posture is None:
            self.posture = obs.q.copy()
        frame = obs.frame(self.frame)
        m = ref.dimension
        e = task_error(frame.position, frame.rotation, ref)
        self.ee_position, self.ee_position_ref = frame.position, ref.position
        self.ee_rotation = frame.rotation
        self.ee_rotation_ref = _NAN_ROTATION if ref.rotation is None else ref.rotation
        self.task_error = math.sqrt(e.dot(e))  # (a NumPy float: math.sqrt takes it as it is)
        if m == 6:  # a pose task: all rows (no view to make)
            return ref, frame, frame.jacobian, e, frame.twist
        return ref, frame, frame.jacobian[:m], e, frame.twist[:m]

    def _posture_rate(self, obs: Observation) -> np.ndarray:
        assert self.posture is not None
        return self.posture_gain * (self.posture - obs.q)
