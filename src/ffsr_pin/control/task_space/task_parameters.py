"""The declarations the task-space presets share (``ffsr_pin.control.parameters``) and the checks of a scenario
their factories share: its task frame, the size of a task gain.

Every preset declares its parameters (ffsr_pin.control.parameters): the names are the constructors'
keywords. The SHARED gains (a scenario file's [controller] keys, scenario.gains) are those with one meaning
across presets: the resolved-rate family's task gain, joint-rate loop, damped least squares and rate-level
posture task. The rest are each preset's options ([controller.options]); names that mean something else in
another preset differ (Kp_task of operational_space [1/s^2], Kp_linear of jacobian_transpose [N/m], the joint
Kp [N m/rad] of the joint-space presets).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...exceptions import ConfigurationError
from ..parameters import Parameter, ParameterError
from .paths import TaskTrajectory

#: Bounds of a non-negative / a positive number parameter.
NONNEGATIVE: dict[str, Any] = {"low": 0.0}
POSITIVE: dict[str, Any] = {"low": 0.0, "strict": True}
#: A task gain: a scalar, ``(3,)`` (position task) or ``(6,)`` ``[linear; angular]`` (a position task uses the
#: first three).
TASK_GAIN_SHAPES: tuple[tuple[int | str, ...], ...] = ((), (3,), (6,))

RATE_GAIN = Parameter("rate_gain", "gain", 20.0, "1/s", "task-error gain K of the rate command "
                      "J#(xdot_d + K e); (3,): position task, (6,): [linear; angular]", shapes=TASK_GAIN_SHAPES,
                      shared=True)
VELOCITY_GAIN = Parameter("velocity_gain", "number", 50.0, "1/s", "gain K_v of the joint-rate loop "
                          "tau = M*(ddq_ff + K_v (dq_c - dq)) + c* (keep K_v dt << 1)", shared=True, **POSITIVE)
DAMPING = Parameter("damping", "number", 0.05, "units of J", "largest damping lambda_max of the damped "
                    "least-squares inverse J#, reached at a singularity", shared=True, **NONNEGATIVE)
THRESHOLD = Parameter("threshold", "number", 0.05, "units of J", "smallest singular value epsilon of J below "
                      "which the damping of J# starts (0: constant damping lambda_max)", shared=True, **NONNEGATIVE)
POSTURE_GAIN = Parameter("posture_gain", "number", 1.0, "1/s", "gain k_0 of the null-space posture rate "
                         "N k_0 (q_0 - q)", shared=True, **NONNEGATIVE)
POSTURE = Parameter("posture", "number", None, "rad", "null-space posture q_0 (none: the first observed q)",
                    shapes=(("n",),), optional=True)


def task_frame(scenario: Any, name: str) -> str:
    """The frame of ``scenario``'s task-space reference (refused for a joint-space one, naming preset ``name``)."""
    trajectory = scenario.trajectory
    if not isinstance(trajectory, TaskTrajectory):
        raise ConfigurationError(f"controller {name!r} needs a task-space reference (a [task] table)")
    return trajectory.frame


def task_sized(scenario: Any, **gains: Any) -> None:
    """Refuse a ``(3,)`` task gain for a pose task (6 rows), under its name."""
    for key, value in gains.items():
        if np.shape(value) == (3,) and scenario.trajectory.dimension == 6:
            raise ParameterError(key, "has 3 entries, the task is a 6-D pose task: give a scalar or 6 entries")

