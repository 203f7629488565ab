r"""Reaction-null-space (RNS) motion: joint rates that leave the base attitude unchanged.

At zero momentum the base twist is :math:`v_b = J_b^*\dot q` with
:math:`J_b^* = -H_b^{-1}H_{bm}` (:func:`ffsr_pin.dynamics.reduction.base_jacobian`, LOCAL base frame). Its
angular rows :math:`J_\omega = J^*_{b,[3:6]}` ``(3, n)`` are the base's angular coupling; the
reaction null space is :math:`\ker J_\omega`, of dimension :math:`n - 3` when :math:`J_\omega` has
full rank, and its orthogonal projector is

.. math::

    P = I_n - J_\omega^+ J_\omega .

Any :math:`\dot q = P\dot q_0` gives :math:`\omega_b = J_\omega P\dot q_0 = 0`: the base does not
rotate (it may still translate: the linear momentum is shared through the centre of mass).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...dynamics import reduction
from ...model.robot import SpaceRobot
from ...validation import as_vector


def projector(J_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""``(J_w^+ (n, 3), P (n, n))`` of the angular coupling ``J_w`` ``(3, n)``: :math:`P = I - J_\omega^+J_\omega`."""
    J_w_pinv = np.linalg.pinv(J_w)
    return J_w_pinv, np.eye(J_w.shape[1]) - J_w_pinv @ J_w


def reaction_null_space_projector(robot: SpaceRobot, q: Any, *, base_pose: Any = None) -> tuple[np.ndarray,
                                                                                               np.ndarray]:
    r"""``(J_w (3, n), P (n, n))`` at joint coordinates ``q`` ``(n,)``: the base's angular coupling
    (LOCAL base frame, rad/s per joint rate) and the RNS projector."""
    J_b = reduction.base_jacobian(robot.model, robot.data, robot.full_configuration(q, base_pose))
    J_w = J_b[3:]
    return J_w, projector(J_w)[1]


def reaction_null_space_rates(robot: SpaceRobot, q: Any, dq: Any, *, base_pose: Any = None) -> np.ndarray:
    r""":math:`P\dot q` ``(n,)``: the part of ``dq`` that leaves the base angular velocity zero (zero momentum)."""
    _, P = reaction_null_space_projector(robot, q, base_pose=base_pose)
    return P @ as_vector(dq, robot.n, "dq")
