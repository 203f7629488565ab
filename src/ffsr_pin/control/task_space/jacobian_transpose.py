r""":class:`JacobianTransposeController` -- :math:`\tau = J^T(K_p e + K_d(\dot x_d - \dot x)) + c^* +
N^T(-D_0\dot q)` (joint damping restricted to the null space; separate linear and angular gains).

On the reduced (zero-momentum) dynamics :math:`M^*\ddot q + c^* = \tau`, with the task error :math:`e`, the
rows :math:`J = J^*` of the task and the shared part of the laws in :mod:`.law` (:math:`J^\#` the damped
least-squares inverse, :func:`~ffsr_pin.control.task_space.paths.damped_pseudo_inverse`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...trajectories import Reference
from ..base import Controller
from ..parameters import TORQUE_LIMIT, Parameter, check_values
from ..registry import register_controller
from .law import TaskSpaceController, cached_gain
from .observation import Observation
from .paths import damped_pseudo_inverse
from .task_parameters import NONNEGATIVE, POSTURE, task_frame


class JacobianTransposeController(TaskSpaceController):
    r"""Jacobian-transpose PD on :math:`J^*` with bias compensation and null-space joint damping.

    :math:`\tau = J^T(K_p e + K_d(\dot x_d - \dot x)) + c^* + (I - J^T J^{\#T})(-D_0\dot q + K_0(q_0 - q))`.
    The gains act through :math:`J^T`, so the joint-space stiffness is :math:`J^T K_p J`: the angular rows
    need much smaller gains than the linear ones on a light wrist (sampled-loop stability,
    :math:`J^T K_d J\,dt / \lambda_{min}(M^*) < 2`).

    Args:
        Kp_linear, Kd_linear: linear rows [N/m, N s/m], scalar or ``(3,)``.
        Kp_angular, Kd_angular: angular rows [N m/rad, N m s/rad], scalar or ``(3,)`` (pose task only).
        null_damping: :math:`D_0` [N m s/rad]; null_stiffness: :math:`K_0` [N m/rad].
        projector_damping: constant :math:`\lambda` of the :math:`J^\#` of the null-space projector.
        torque_limit: see :class:`~ffsr_pin.control.task_space.law.TaskSpaceController`.
    """

    name = "jacobian_transpose"

    def __init__(self, n: int, frame: str, *, Kp_linear: Any = 2000.0, Kd_linear: Any = 100.0,
                 Kp_angular: Any = 20.0, Kd_angular: Any = 1.0, null_damping: float = 1.0, null_stiffness: float = 0.0,
                 projector_damping: float = 0.01, posture: Any = None, torque_limit: Any = None) -> None:
        check_values(JACOBIAN_TRANSPOSE_PARAMETERS, {
            "Kp_linear": Kp_linear, "Kd_linear": Kd_linear, "Kp_angular": Kp_angular, "Kd_angular": Kd_angular,
            "null_damping": null_damping, "null_stiffness": null_stiffness, "projector_damping": projector_damping,
            "posture": posture, "torque_limit": torque_limit}, n)
        self.Kp_linear, self.Kd_linear, self.Kp_angular, self.Kd_angular = Kp_linear, Kd_linear, Kp_angular, Kd_angular
        self.null_damping, self.null_stiffness = float(null_damping), float(null_stiffness)
        self.projector_damping = float(projector_damping)
        super().__init__(n, frame, posture=posture, posture_gain=0.0, torque_limit=torque_limit)

    def _gains(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        Kp, Kd = cached_gain(self.Kp_linear, 3, "Kp_linear"), cached_gain(self.Kd_linear, 3, "Kd_linear")
        if m == 3:
            return Kp, Kd
        zero = np.zeros((3, 3))
        Kpa, Kda = cached_gain(self.Kp_angular, 3, "Kp_angular"), cached_gain(self.Kd_angular, 3, "Kd_angular")
        return np.block([[Kp, zero], [zero, Kpa]]), np.block([[Kd, zero], [zero, Kda]])

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        task_ref, _, J, e, xdot = self._task(obs, ref)
        Kp, Kd = self._gains(len(e))
        force = Kp @ e + Kd @ (task_ref.twist - xdot)
        assert self.posture is not None
        tau0 = self.null_stiffness * (self.posture - obs.q) - self.null_damping * obs.dq
        Jinv = damped_pseudo_inverse(J, self.projector_damping)
        return self.saturate(J.T @ force + obs.bias + tau0 - J.T @ (Jinv.T @ tau0))



#: ``jacobian_transpose``: :class:`JacobianTransposeController`.
JACOBIAN_TRANSPOSE_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("Kp_linear", "gain", 2000.0, "N/m", "stiffness of the linear rows", shapes=((), (3,))),
    Parameter("Kd_linear", "gain", 100.0, "N s/m", "damping of the linear rows", shapes=((), (3,))),
    Parameter("Kp_angular", "gain", 20.0, "N m/rad", "stiffness of the angular rows (pose task)", shapes=((), (3,))),
    Parameter("Kd_angular", "gain", 1.0, "N m s/rad", "damping of the angular rows (pose task)", shapes=((), (3,))),
    Parameter("null_damping", "number", 1.0, "N m s/rad", "joint damping D_0 in the null space of the task",
              **NONNEGATIVE),
    Parameter("null_stiffness", "number", 0.0, "N m/rad", "joint stiffness K_0 towards the posture in the null "
              "space", **NONNEGATIVE),
    Parameter("projector_damping", "number", 0.01, "units of J", "constant damping of the J# of the null-space "
              "projector", **NONNEGATIVE),
    POSTURE, TORQUE_LIMIT,
)


@register_controller("jacobian_transpose", JACOBIAN_TRANSPOSE_PARAMETERS)
def _jacobian_transpose(scenario: Any, **params: Any) -> Controller:
    return JacobianTransposeController(scenario.robot.n, task_frame(scenario, "jacobian_transpose"), **params)

