r""":class:`OperationalSpaceController` -- :math:`\Lambda^* = (J M^{*-1} J^T)^{-1}`,
:math:`F = \Lambda^*(\ddot x_d + K_d(\dot x_d - \dot x) + K_p e - \dot J\dot q)`,
:math:`\tau = J^T F + c^* + N_d^T M^*(k_0(q_0 - q) - d_0\dot q)` with the dynamically consistent
:math:`N_d^T = I - J^T\bar J^T`, :math:`\bar J = M^{*-1}J^T\Lambda^*`; on the true model the task
acceleration is exactly the commanded one and the posture term does not disturb it.

On the reduced (zero-momentum) dynamics :math:`M^*\ddot q + c^* = \tau`, with the task error :math:`e`, the
rows :math:`J = J^*` of the task and the shared part of the laws in :mod:`.law` (:math:`J^\#` the damped
least-squares inverse, :func:`~ffsr_pin.control.task_space.paths.damped_pseudo_inverse`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from scipy.linalg.lapack import dposv

from ...trajectories import Reference
from ..base import Controller
from ..parameters import TORQUE_LIMIT, Parameter, check_values
from ..registry import register_controller
from .law import TaskSpaceController, task_gain_product
from .observation import Observation
from .task_parameters import NONNEGATIVE, POSTURE, TASK_GAIN_SHAPES, task_frame, task_sized


class OperationalSpaceController(TaskSpaceController):
    r"""Operational-space control with :math:`\Lambda^* = (J^* M^{*-1} J^{*T})^{-1}` (module doc).

    Args:
        Kp_task: :math:`K_p` [1/s^2], scalar or ``(m,)``; Kd_task: :math:`K_d` [1/s].
        posture_stiffness: :math:`k_0` [1/s^2]; posture_damping: :math:`d_0` [1/s] (null-space task).
        regularization: :math:`\lambda^2` added to :math:`J M^{*-1} J^T` before inverting (0: the exact
            :math:`\Lambda^*`; > 0 bounds :math:`\Lambda^*` near singularities at the price of
            an acceleration error there).
        torque_limit: see :class:`~ffsr_pin.control.task_space.law.TaskSpaceController`.
    """

    name = "operational_space"
    log_names: ClassVar[tuple[str, ...]] = TaskSpaceController.log_names + ("task_acceleration_command",)

    def __init__(self, n: int, frame: str, *, Kp_task: Any = 400.0, Kd_task: Any = 40.0,
                 posture_stiffness: float = 10.0, posture_damping: float = 5.0, regularization: float = 0.0,
                 posture: Any = None, torque_limit: Any = None) -> None:
        check_values(OPERATIONAL_SPACE_PARAMETERS, {
            "Kp_task": Kp_task, "Kd_task": Kd_task, "posture_stiffness": posture_stiffness,
            "posture_damping": posture_damping, "regularization": regularization, "posture": posture,
            "torque_limit": torque_limit}, n)
        self.Kp_task, self.Kd_task = Kp_task, Kd_task
        self.posture_stiffness = float(posture_stiffness)
        self.posture_damping, self.regularization = float(posture_damping), float(regularization)
        super().__init__(n, frame, posture=posture, posture_gain=posture_stiffness, torque_limit=torque_limit)

    def reset(self) -> None:
        super().reset()
        self.task_acceleration_command = np.full(6, np.nan)

    def _projected(self, M: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r"""``(M*^{-1} J^T (n, m), J M*^{-1} J^T (m, m) + regularization I)``."""
        # one LAPACK Cholesky solve (potrf + potrs, as cho_factor + cho_solve, without their per-call checks)
        _, MinvJT, info = dposv(M, J.T)
        if info != 0:
            raise np.linalg.LinAlgError(f"M* is not positive definite (LAPACK dposv info {info})")
        A = J.dot(MinvJT)  # (ndarray.dot: the BLAS call of @, without the ufunc's per-call cost; bitwise the same)
        if self.regularization:
            A = A + self.regularization * np.eye(len(A))
        return MinvJT, A

    def task_inertia(self, M: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r"""``(Lambda* (m, m), M*^{-1} J^T (n, m))``."""
        MinvJT, A = self._projected(M, J)
        return np.linalg.inv(A), MinvJT

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        task_ref, frame, J, e, xdot = self._task(obs, ref)
        m = len(e)
        a_cmd = (task_ref.task_acceleration + task_gain_product(self.Kd_task, task_ref.twist - xdot, "Kd_task")
                 + task_gain_product(self.Kp_task, e, "Kp_task"))
        self.task_acceleration_command = a_cmd if m == 6 else np.concatenate([a_cmd, np.full(6 - m, np.nan)])
        assert self.posture is not None
        posture = self.posture_stiffness * (self.posture - obs.q) - self.posture_damping * obs.dq  # (n,) [rad/s^2]
        M = obs.M
        tau0 = M.dot(posture)  # (ndarray.dot here: the BLAS calls of @, bitwise, at a fraction of its per-call cost)
        # J^T F + N_d^T tau0 with F = Lambda* (a_cmd - drift) and N_d^T = I - J^T Jbar^T, Jbar^T = Lambda* J M*^-1:
        # J^T Lambda* (a_cmd - drift - J posture) + tau0, one solve with A = Lambda*^-1 instead of its inverse.
        _, A = self._projected(M, J)
        rhs = a_cmd - (frame.drift if m == 6 else frame.drift[:m]) - J.dot(posture)
        _, y, info = dposv(A, rhs)
        if info != 0:  # A numerically not positive definite (at a singularity): LU, which raises if singular
            y = np.linalg.solve(A, rhs)
        return self.saturate(y.dot(J) + obs.bias + tau0)  # y J = J^T y


#: ``operational_space``: :class:`OperationalSpaceController`.
OPERATIONAL_SPACE_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("Kp_task", "gain", 400.0, "1/s^2", "task stiffness K_p of the commanded task acceleration",
              shapes=TASK_GAIN_SHAPES),
    Parameter("Kd_task", "gain", 40.0, "1/s", "task damping K_d (critical: 2 sqrt(K_p))", shapes=TASK_GAIN_SHAPES),
    Parameter("posture_stiffness", "number", 10.0, "1/s^2", "stiffness k_0 of the null-space posture "
              "acceleration", **NONNEGATIVE),
    Parameter("posture_damping", "number", 5.0, "1/s", "damping d_0 of the null-space posture acceleration",
              **NONNEGATIVE),
    Parameter("regularization", "number", 0.0, "", "added to J M*^-1 J^T before inverting (0: the exact "
              "Lambda*; > 0 bounds Lambda* near singularities)", **NONNEGATIVE),
    POSTURE, TORQUE_LIMIT,
)


@register_controller("operational_space", OPERATIONAL_SPACE_PARAMETERS)
def _operational_space(scenario: Any, **params: Any) -> Controller:
    frame = task_frame(scenario, "operational_space")
    task_sized(scenario, Kp_task=params["Kp_task"], Kd_task=params["Kd_task"])
    return OperationalSpaceController(scenario.robot.n, frame, **params)

