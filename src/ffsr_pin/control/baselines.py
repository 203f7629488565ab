r"""Honest baselines: PD, and computed torque on a nominal model.

Both use the paper's error signals (:func:`~ffsr_pin.control.base.tracking_errors`).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ..model.robot import SpaceRobot
from ..trajectories import Reference
from .base import Controller, gain, tracking_errors
from .batching import apply_gain
from .feedforward import model_force


class PDController(Controller):
    r""":math:`\tau = K_p e + K_d \dot e`.

    Args:
        n: joints.
        Kp: [N m/rad], scalar, ``(n,)`` or ``(n, n)``.
        Kd: [N m s/rad], same forms.
    """

    name = "pd"
    batchable = True

    def __init__(self, n: int, *, Kp: object, Kd: object) -> None:
        super().__init__(n)
        self.Kp = gain(Kp, n, "Kp")
        self.Kd = gain(Kd, n, "Kd")

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        return apply_gain(self.Kp, ref.q - q) + apply_gain(self.Kd, ref.dq - dq)


class ComputedTorqueController(Controller):
    r"""The paper's eq. (4) on a NOMINAL model:
    :math:`\tau = M^*_{nom}(q)\ddot q_r + C^*_{nom}(q, \dot q)\dot q_r + K_v s`.

    Args:
        nominal: the model the controller believes in (e.g. the paper's estimates).
        Lambda: :math:`\Lambda` [1/s].
        Kv: :math:`K_v` [N m s/rad].

    Exposes ``f_hat`` (the model term :math:`M^*\ddot q_r + C^*\dot q_r`) for logging.
    """

    name = "computed_torque"
    batchable = True
    log_names: ClassVar[tuple[str, ...]] = ("f_hat",)

    def __init__(self, nominal: SpaceRobot, *, Lambda: object, Kv: object) -> None:
        super().__init__(nominal.n)
        self.nominal = nominal
        self.Lambda = gain(Lambda, self.n, "Lambda")
        self.Kv = gain(Kv, self.n, "Kv")
        self.f_hat = np.zeros(self.n)

    def reset(self) -> None:
        self.f_hat = np.zeros(self.n if self.batch_size is None else (self.batch_size, self.n))

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        _, _, s, dq_r, ddq_r = tracking_errors(q, dq, ref, self.Lambda)
        self.f_hat = model_force(self.nominal, q, dq, dq_r, ddq_r)
        return self.f_hat + apply_gain(self.Kv, s)
