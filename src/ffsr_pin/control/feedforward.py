r"""The optional model feedforward of (14): :math:`M^*_{nom}(q)\ddot q_r + C^*_{nom}(q,\dot q)\dot q_r`.

The nominal model is a :class:`~ffsr_pin.model.robot.SpaceRobot` (Pinocchio's reduced dynamics at zero
momentum); the network then learns only the residual :math:`f - f_{nom}`.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ConfigurationError
from ..model.robot import SpaceRobot
from .batching import matvec


def model_force(model: SpaceRobot, q: np.ndarray, dq: np.ndarray, dq_r: np.ndarray, ddq_r: np.ndarray) -> np.ndarray:
    r""":math:`M^*(q)\ddot q_r + C^*(q,\dot q)\dot q_r` of ``model`` ``(n,)`` [N m]; for a batch of runs every
    argument is ``(B, n)`` and so is the result (one backend call for the ``B`` states)."""
    if q.ndim == 1:
        M, C = model.generalized_inertia_and_coriolis(q, dq)
        return M @ ddq_r + C @ dq_r
    M, C = model.generalized_inertia_and_coriolis_batch(q, dq)
    return matvec(M, ddq_r) + matvec(C, dq_r)


class ModelFeedforward:
    r""":math:`f_{nom} = M^*_{nom}(q)\ddot q_r + C^*_{nom}(q,\dot q)\dot q_r` ``(n,)`` [N m].

    Args:
        model: the nominal model.
        n: the controller's joint count (checked).
    """

    def __init__(self, model: SpaceRobot, n: int) -> None:
        if model.n != n:
            raise ConfigurationError(f"nominal: model has {model.n} joints, controller {n}")
        self.model = model

    def __call__(self, q: np.ndarray, dq: np.ndarray, dq_r: np.ndarray, ddq_r: np.ndarray) -> np.ndarray:
        """``(n,)`` [N m] at joint coordinates ``q``, rates ``dq`` and reference rates ``dq_r, ddq_r``
        (all ``(n,)``, or ``(B, n)`` for a batch of runs)."""
        return model_force(self.model, q, dq, dq_r, ddq_r)
