r""":class:`ResolvedRateController` -- RMRC: :math:`\dot q_c = J^\#(\dot x_d + K e) + N k_0(q_0 - q)`,
:math:`N = I - J^\# J`, tracked by the inner loop
:math:`\tau = M^*(\ddot q_{ff} + K_v(\dot q_c - \dot q)) + c^*` with
:math:`\ddot q_{ff} = (\dot q_{c,k} - \dot q_{c,k-1})/dt` (backward difference of the command).

On the reduced (zero-momentum) dynamics :math:`M^*\ddot q + c^* = \tau`, with the task error :math:`e`, the
rows :math:`J = J^*` of the task and the shared part of the laws in :mod:`.law` (:math:`J^\#` the damped
least-squares inverse, :func:`~ffsr_pin.control.task_space.paths.damped_pseudo_inverse`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ...exceptions import ConfigurationError
from ...trajectories import Reference
from ..base import Controller
from ..parameters import TORQUE_LIMIT, Parameter, check_values
from ..registry import register_controller
from .law import TaskSpaceController, task_gain
from .observation import Observation
from .paths import TaskReference, damped_pseudo_inverse
from .task_parameters import DAMPING, POSTURE, POSTURE_GAIN, RATE_GAIN, THRESHOLD, VELOCITY_GAIN, task_frame, task_sized


class ResolvedRateController(TaskSpaceController):
    r"""Resolved-motion-rate control on :math:`J^*` with a torque inner loop (module doc).

    Args:
        n, frame, dt, posture, posture_gain: see :class:`TaskSpaceController` (``dt`` required).
        rate_gain: :math:`K` [1/s] of the task error, scalar or ``(m,)``.
        velocity_gain: :math:`K_v` [1/s] of the joint-rate loop (keep :math:`K_v\,dt \ll 1`).
        damping: :math:`\lambda` of the damped least squares [m/s per rad/s, i.e. the units of
            :math:`J`]: the largest damping, reached at a singularity.
        threshold: :math:`\epsilon`, smallest singular value of :math:`J` below which damping starts
            (0: constant damping :math:`\lambda`).
        feedforward: use the backward-difference :math:`\ddot q_{ff}`.
        torque_limit: see :class:`~ffsr_pin.control.task_space.law.TaskSpaceController`.
    """

    name = "resolved_rate"
    log_names: ClassVar[tuple[str, ...]] = TaskSpaceController.log_names + ("dq_command",)

    def __init__(self, n: int, frame: str, *, dt: float, rate_gain: Any = 20.0, velocity_gain: float = 50.0,
                 damping: float = 0.05, threshold: float = 0.05, feedforward: bool = True,
                 posture: Any = None, posture_gain: float = 1.0, torque_limit: Any = None) -> None:
        if dt is None:
            raise ConfigurationError("dt: resolved-rate control needs its control period (feed-forward)")
        checked = check_values(RESOLVED_RATE_PARAMETERS, {
            "rate_gain": rate_gain, "velocity_gain": velocity_gain, "damping": damping, "threshold": threshold,
            "feedforward": feedforward, "posture": posture, "posture_gain": posture_gain,
            "torque_limit": torque_limit}, n)
        self.rate_gain = checked["rate_gain"]
        self.velocity_gain = float(velocity_gain)
        self.damping, self.threshold, self.feedforward = float(damping), float(threshold), bool(feedforward)
        super().__init__(n, frame, dt=dt, posture=posture, posture_gain=posture_gain, torque_limit=torque_limit)

    def reset(self) -> None:
        super().reset()
        self.dq_command = np.zeros(self.n)
        self._previous: np.ndarray | None = None

    def rate_command(self, obs: Observation, ref: TaskReference, J: np.ndarray, e: np.ndarray) -> np.ndarray:
        """:math:`\\dot q_c` ``(n,)`` [rad/s] (overridden by the reaction-null-space law)."""
        u = ref.twist + task_gain(self.rate_gain, len(e), "rate_gain") @ e
        Jinv = damped_pseudo_inverse(J, self.damping, self.threshold)
        z = self._posture_rate(obs)
        return Jinv @ u + z - Jinv @ (J @ z)

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        task_ref, _, J, e, _ = self._task(obs, ref)
        dq_c = self.rate_command(obs, task_ref, J, e)
        assert self.dt is not None
        ddq = self.velocity_gain * (dq_c - obs.dq)
        if self.feedforward and self._previous is not None:
            ddq += (dq_c - self._previous) / self.dt
        self._previous = dq_c
        self.dq_command = dq_c
        return self.saturate(obs.M @ ddq + obs.bias)



#: ``resolved_rate``: :class:`ResolvedRateController` (``frame`` and ``dt`` from the scenario).
RESOLVED_RATE_PARAMETERS: tuple[Parameter, ...] = (
    RATE_GAIN, VELOCITY_GAIN, DAMPING, THRESHOLD,
    Parameter("feedforward", "boolean", True, "", "add the backward difference of the rate command as "
              "acceleration feed-forward"),
    POSTURE, POSTURE_GAIN, TORQUE_LIMIT,
)



@register_controller("resolved_rate", RESOLVED_RATE_PARAMETERS)
def _resolved_rate(scenario: Any, **params: Any) -> Controller:
    frame = task_frame(scenario, "resolved_rate")
    task_sized(scenario, rate_gain=params["rate_gain"])
    return ResolvedRateController(scenario.robot.n, frame, dt=scenario.dt, **params)

