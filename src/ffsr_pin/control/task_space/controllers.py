r"""Task-space controllers on the reduced (zero-momentum) dynamics :math:`M^*\ddot q + c^* = \tau`.

Each law is an :class:`~ffsr_pin.control.task_space.observation.ObservingController` that observes its
frame (pose, twist, :math:`J^*`, drift :math:`\dot J^*\dot q`) and the reduced terms
:math:`M^*, c^*, J_b^*`, and reads a :class:`~ffsr_pin.control.task_space.paths.TaskReference`. The task
is the reference's: position ``(3,)`` or pose ``(6,)``; with :math:`e = [p_d - p;\ \log(R_d R^T)]`
and :math:`J = J^*` (rows of the task), :math:`J^\#` the damped least-squares inverse
(:func:`~ffsr_pin.control.task_space.paths.damped_pseudo_inverse`, damping :math:`\lambda`, variable below
the singular-value threshold :math:`\epsilon`):

* :class:`ResolvedRateController` -- RMRC: :math:`\dot q_c = J^\#(\dot x_d + K e) + N k_0(q_0 - q)`,
  :math:`N = I - J^\# J`, tracked by the inner loop
  :math:`\tau = M^*(\ddot q_{ff} + K_v(\dot q_c - \dot q)) + c^*` with
  :math:`\ddot q_{ff} = (\dot q_{c,k} - \dot q_{c,k-1})/dt` (backward difference of the command).
* :class:`JacobianTransposeController` -- :math:`\tau = J^T(K_p e + K_d(\dot x_d - \dot x)) + c^* +
  N^T(-D_0\dot q)` (joint damping restricted to the null space; separate linear and angular gains).
* :class:`OperationalSpaceController` -- :math:`\Lambda^* = (J M^{*-1} J^T)^{-1}`,
  :math:`F = \Lambda^*(\ddot x_d + K_d(\dot x_d - \dot x) + K_p e - \dot J\dot q)`,
  :math:`\tau = J^T F + c^* + N_d^T M^*(k_0(q_0 - q) - d_0\dot q)` with the dynamically consistent
  :math:`N_d^T = I - J^T\bar J^T`, :math:`\bar J = M^{*-1}J^T\Lambda^*`; on the true model the task
  acceleration is exactly the commanded one and the posture term does not disturb it.
* :class:`TaskSpaceAdaptiveNN` -- the paper's adaptive NN law (any registered preset, e.g.
  ``"robust"``) on the task error mapped to the joints: it is given the joint reference
  :math:`q_d = q + J^\# e`, :math:`\dot q_d = J^\#\dot x_d + N k_0(q_0 - q)`,
  :math:`\ddot q_d = J^\#(\ddot x_d - \dot J\dot q)`, so its :math:`e = J^\# e_x` and
  :math:`s = J^\#(\dot x_d - J\dot q + \Lambda e_x) - N\dot q + \dots` are built from the task error.
* :class:`ReactionNullSpaceController` -- RMRC whose rate command also drives the base angular
  velocity :math:`\omega_b = J_{b\omega}^*\dot q` (angular rows of :math:`J_b^* = -H_b^{-1}H_{bm}`) to
  :math:`K_a \log(R_b^T R_{b0})`; the trade-off is :attr:`~ReactionNullSpaceController.attitude_weight`.

The posture :math:`q_0` of the null-space task is the first observed ``q`` unless given.
Every law logs ``ee_position``, ``ee_position_ref`` ``(3,)``, ``ee_rotation``, ``ee_rotation_ref``
``(3, 3)`` (NaN for a position-only task) and ``task_error`` (the norm of :math:`e`).

The laws live one per module (:mod:`.law`: the shared part; :mod:`.resolved_rate`,
:mod:`.reaction_null_space`, :mod:`.jacobian_transpose`, :mod:`.operational_space`,
:mod:`.task_adaptive_nn`; the shared declarations in :mod:`.task_parameters`). This module keeps their names
importable from here (``ffsr_pin.control.task_space.controllers.X``).
"""


from __future__ import annotations

from .jacobian_transpose import JACOBIAN_TRANSPOSE_PARAMETERS, JacobianTransposeController
from .law import TaskSpaceController
from .operational_space import OPERATIONAL_SPACE_PARAMETERS, OperationalSpaceController
from .reaction_null_space import REACTION_NULL_SPACE_PARAMETERS, ReactionNullSpaceController
from .resolved_rate import RESOLVED_RATE_PARAMETERS, ResolvedRateController
from .task_adaptive_nn import INNER_PRESETS, TASK_ADAPTIVE_NN_PARAMETERS, TaskSpaceAdaptiveNN
from .task_parameters import (
    DAMPING,
    POSTURE,
    POSTURE_GAIN,
    RATE_GAIN,
    TASK_GAIN_SHAPES,
    THRESHOLD,
    VELOCITY_GAIN,
)

__all__ = [
    "DAMPING",
    "INNER_PRESETS",
    "JACOBIAN_TRANSPOSE_PARAMETERS",
    "OPERATIONAL_SPACE_PARAMETERS",
    "POSTURE",
    "POSTURE_GAIN",
    "RATE_GAIN",
    "REACTION_NULL_SPACE_PARAMETERS",
    "RESOLVED_RATE_PARAMETERS",
    "TASK_ADAPTIVE_NN_PARAMETERS",
    "TASK_GAIN_SHAPES",
    "THRESHOLD",
    "VELOCITY_GAIN",
    "JacobianTransposeController",
    "OperationalSpaceController",
    "ReactionNullSpaceController",
    "ResolvedRateController",
    "TaskSpaceAdaptiveNN",
    "TaskSpaceController",
]
