r"""Honest baselines: PD, and computed torque on a nominal model.

Both use the paper's error signals (:func:`~ffsr_pin.control.base.tracking_errors`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..model.robot import SpaceRobot
from ..trajectories import Reference
from .base import Controller, gain, tracking_errors
from .batching import apply_gain
from .feedforward import model_force


def saturation(limit: Any, n: int) -> np.ndarray | None:
    """The symmetric limit ``(n,)`` [N m] of a ``torque_limit`` (a number, ``(n,)`` or ``None``: no limit)."""
    if limit is None:
        return None
    cap = np.broadcast_to(np.asarray(limit, dtype=float), (n,)).copy()
    return cap if np.isfinite(cap).any() else None


class PDController(Controller):
    r""":math:`\tau = K_p e + K_d \dot e`.

    Args:
        n: joints.
        Kp: [N m/rad], scalar, ``(n,)`` or ``(n, n)``.
        Kd: [N m s/rad], same forms.
        torque_limit: the command is clipped to ``[-limit, limit]`` [N m] (scalar or ``(n,)``; ``None``: not).
    """

    name = "pd"
    batchable = True

    def __init__(self, n: int, *, Kp: object, Kd: object, torque_limit: Any = None) -> None:
        super().__init__(n)
        self.Kp = gain(Kp, n, "Kp")
        self.Kd = gain(Kd, n, "Kd")
        self.torque_limit = saturation(torque_limit, n)

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        tau = apply_gain(self.Kp, ref.q - q) + apply_gain(self.Kd, ref.dq - dq)
        if self.torque_limit is not None:
            tau = np.minimum(np.maximum(tau, -self.torque_limit), self.torque_limit)
        return tau


class ComputedTorqueController(Controller):
    r"""The paper's eq. (4) on a NOMINAL model:
    :math:`\tau = M^*_{nom}(q)\ddot q_r + C^*_{nom}(q, \dot q)\dot q_r + K_v s`.

    Args:
        nominal: the model the controller believes in (e.g. the paper's estimates).
        Lambda: :math:`\Lambda` [1/s].
        Kv: :math:`K_v` [N m s/rad].
        torque_limit: the command is clipped to ``[-limit, limit]`` [N m] (scalar or ``(n,)``; ``None``: not).

    Exposes ``f_hat`` (the model term :math:`M^*\ddot q_r + C^*\dot q_r`) for logging.
    """

    name = "computed_torque"
    batchable = True
    log_names: ClassVar[tuple[str, ...]] = ("f_hat",)

    def __init__(self, nominal: SpaceRobot, *, Lambda: object, Kv: object, torque_limit: Any = None) -> None:
        super().__init__(nominal.n)
        self.nominal = nominal
        self.Lambda = gain(Lambda, self.n, "Lambda")
        self.Kv = gain(Kv, self.n, "Kv")
        self.torque_limit = saturation(torque_limit, self.n)
        self.f_hat = np.zeros(self.n)

    def reset(self) -> None:
        self.f_hat = np.zeros(self.n if self.batch_size is None else (self.batch_size, self.n))

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        _, _, s, dq_r, ddq_r = tracking_errors(q, dq, ref, self.Lambda)
        self.f_hat = model_force(self.nominal, q, dq, dq_r, ddq_r)
        tau = self.f_hat + apply_gain(self.Kv, s)
        if self.torque_limit is not None:
            tau = np.minimum(np.maximum(tau, -self.torque_limit), self.torque_limit)
        return tau
