"""Task-space control of free-floating robots: observations, Cartesian references, controllers on the
reduced dynamics with the generalized Jacobian, and reaction-null-space motion (``docs/task-space.md``).

Importing this package registers the presets ``resolved_rate``, ``reaction_null_space``,
``jacobian_transpose``, ``operational_space`` and ``task_adaptive_nn``.
"""

from .controllers import (
    JacobianTransposeController,
    OperationalSpaceController,
    ReactionNullSpaceController,
    ResolvedRateController,
    TaskSpaceAdaptiveNN,
    TaskSpaceController,
)
from .metrics import base_rotation_angle, task_summary
from .observation import (
    FrameObservation,
    Observation,
    ObservationRequest,
    ObservingController,
    control,
    observe,
)
from .paths import (
    CartesianPath,
    CirclePath,
    LinePath,
    SlerpOrientation,
    TaskReference,
    TaskTrajectory,
    damped_pseudo_inverse,
    inverse_kinematics,
    path_deviation,
    quintic_timing,
    task_error,
)
from .rns import reaction_null_space_projector, reaction_null_space_rates

__all__ = [
    "CartesianPath",
    "CirclePath",
    "FrameObservation",
    "JacobianTransposeController",
    "LinePath",
    "Observation",
    "ObservationRequest",
    "ObservingController",
    "OperationalSpaceController",
    "ReactionNullSpaceController",
    "ResolvedRateController",
    "SlerpOrientation",
    "TaskReference",
    "TaskSpaceAdaptiveNN",
    "TaskSpaceController",
    "TaskTrajectory",
    "base_rotation_angle",
    "control",
    "damped_pseudo_inverse",
    "inverse_kinematics",
    "observe",
    "path_deviation",
    "quintic_timing",
    "reaction_null_space_projector",
    "reaction_null_space_rates",
    "task_error",
    "task_summary",
]
