r"""velocity :math:`\omega_b = J_{b\omega}^*\dot q` (angular rows of :math:`J_b^* = -H_b^{-1}H_{bm}`) to
:math:`K_a \log(R_b^T R_{b0})`; the trade-off is :attr:`~ReactionNullSpaceController.attitude_weight`.


On the reduced (zero-momentum) dynamics :math:`M^*\ddot q + c^* = \tau`, with the task error :math:`e`, the
rows :math:`J = J^*` of the task and the shared part of the laws in :mod:`.law` (:math:`J^\#` the damped
least-squares inverse, :func:`~ffsr_pin.control.task_space.paths.damped_pseudo_inverse`).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from ..base import Controller
from ..parameters import Parameter, check_values
from ..registry import register_controller
from .law import task_gain
from .observation import Observation
from .paths import TaskReference, damped_pseudo_inverse
from .resolved_rate import RESOLVED_RATE_PARAMETERS, ResolvedRateController
from .rns import projector
from .task_parameters import NONNEGATIVE, task_frame, task_sized


class ReactionNullSpaceController(ResolvedRateController):
    r"""RMRC that also commands the base angular velocity: reaction-null-space motion.

    With :math:`J_\omega` the angular rows of :math:`J_b^*` (LOCAL base frame),
    :math:`u_\omega = K_a\log(R_b^T R_{b0})` (the base attitude held at its first observed value
    :math:`R_{b0}`) and :math:`u_x = \dot x_d + K e`:

    * ``attitude_weight = inf`` (strict reaction null space, attitude first):
      :math:`\dot q_c = J_\omega^+ u_\omega + P(J P)^\#(u_x - J J_\omega^+ u_\omega) + N k_0(q_0 - q)`,
      :math:`P = I - J_\omega^+ J_\omega` the projector onto the reaction null space; the commanded
      rates give the base exactly :math:`u_\omega`, and the end effector follows as well as the
      remaining :math:`n - 3` DOF allow (damped where :math:`JP` loses rank).
    * finite :math:`w`: weighted damped least squares :math:`\min \lVert J\dot q - u_x\rVert^2 +
      w^2\lVert J_\omega\dot q - u_\omega\rVert^2 + \lambda^2\lVert\dot q\rVert^2`:
      ``w = 0`` is plain RMRC (the base rotates freely); growing ``w`` trades end-effector tracking
      for base attitude.

    Args:
        attitude_weight: :math:`w` [dimensionless: m/s of EE per rad/s of base] or ``inf``.
        attitude_gain: :math:`K_a` [1/s].
        others: see :class:`ResolvedRateController`.
    """

    name = "reaction_null_space"
    log_names: ClassVar[tuple[str, ...]] = ResolvedRateController.log_names + ("base_attitude_error",)

    def __init__(self, n: int, frame: str, *, dt: float, attitude_weight: float = math.inf,
                 attitude_gain: float = 5.0, **options: Any) -> None:
        check_values(REACTION_NULL_SPACE_PARAMETERS, {"attitude_weight": attitude_weight,
                                                      "attitude_gain": attitude_gain}, n)
        self.attitude_weight, self.attitude_gain = float(attitude_weight), float(attitude_gain)
        super().__init__(n, frame, dt=dt, **options)

    def reset(self) -> None:
        super().reset()
        self.base_attitude_ref: np.ndarray | None = None
        self.base_attitude_error = math.nan

    def rate_command(self, obs: Observation, ref: TaskReference, J: np.ndarray, e: np.ndarray) -> np.ndarray:
        if self.attitude_weight == 0.0:  # plain RMRC (no attitude rows: they would only add damping)
            return super().rate_command(obs, ref, J, e)
        if self.base_attitude_ref is None:
            self.base_attitude_ref = obs.base_rotation.copy()
        attitude = np.array(pin.log3(obs.base_rotation.T @ self.base_attitude_ref))  # base frame
        self.base_attitude_error = float(np.linalg.norm(attitude))
        u_x = ref.twist + task_gain(self.rate_gain, len(e), "rate_gain") @ e
        u_w = self.attitude_gain * attitude
        J_w = obs.base_jacobian[3:]
        z = self._posture_rate(obs)
        w = self.attitude_weight
        if math.isinf(w):
            J_w_pinv, P = projector(J_w)
            dq_w = J_w_pinv @ u_w
            JP = J @ P
            JP_inv = P @ damped_pseudo_inverse(JP, self.damping, self.threshold)
            dq = dq_w + JP_inv @ (u_x - J @ dq_w)
            # posture in the null space of both tasks: project onto P, then out of the EE task
            z_p = P @ z
            return dq + z_p - JP_inv @ (J @ z_p)
        A = np.vstack([J, w * J_w])
        b = np.concatenate([u_x, w * u_w])
        A_inv = damped_pseudo_inverse(A, self.damping, self.threshold)
        return A_inv @ b + z - A_inv @ (A @ z)



#: ``reaction_null_space``: :class:`ReactionNullSpaceController`.
REACTION_NULL_SPACE_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("attitude_weight", "number", math.inf, "", "weight w of the base-attitude task against the "
              "end-effector task (m/s of EE per rad/s of base); inf: strict reaction null space, 0: plain RMRC",
              low=0.0, finite=False),
    Parameter("attitude_gain", "number", 5.0, "1/s", "gain K_a of the base attitude feedback "
              "u_w = K_a log(R_b^T R_b0)", **NONNEGATIVE),
    *RESOLVED_RATE_PARAMETERS,
)


@register_controller("reaction_null_space", REACTION_NULL_SPACE_PARAMETERS)
def _reaction_null_space(scenario: Any, **params: Any) -> Controller:
    frame = task_frame(scenario, "reaction_null_space")
    task_sized(scenario, rate_gain=params["rate_gain"])
    return ReactionNullSpaceController(scenario.robot.n, frame, dt=scenario.dt, **params)

