"""Task-space control of free-floating robots: observations, Cartesian references, controllers on the
reduced dynamics with the generalized Jacobian, and reaction-null-space motion (``docs/task-space.md``).

Importing this package registers the presets ``resolved_rate``, ``reaction_null_space``,
``jacobian_transpose``, ``operational_space`` and ``task_adaptive_nn``.
"""

# The laws register their presets on import, one module each, in the registry's listing order: kept as written.
# isort: off
from .resolved_rate import ResolvedRateController
from .reaction_null_space import ReactionNullSpaceController
from .jacobian_transpose import JacobianTransposeController
from .operational_space import OperationalSpaceController
from .task_adaptive_nn import TaskSpaceAdaptiveNN
# isort: on
from .law import TaskSpaceController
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
