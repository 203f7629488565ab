r"""Capture of a free-floating target, a perfectly inelastic impact through the grasp, and its release.

The model. At the capture instant the target (inertia :math:`I_t` in its frame ``t``, pose
``oMt``, LOCAL twist :math:`V_t`) becomes rigidly attached to the robot's grasp frame ``f``
(carried by joint ``j``) at the relative placement :math:`{}^fM_t = ({}^oM_f)^{-1}\,{}^oM_t` it has
at that instant. The impact is impulsive and perfectly inelastic: the configuration does not change
during it, an impulse :math:`\iota` ``(6,)`` acts between target and robot through the grasp only,
and afterwards the target moves with the frame: :math:`V_t^+ = {}^tX_f J_f v^+`. Integrating the
equations of motion of robot and target over the vanishing impact time, the generalized momentum of
both together is conserved:

.. math::

    H_{aug}(q)\,v^+ = H(q)\,v^- + J_f(q)^T h_t, \qquad
    H_{aug} = H + J_f^T I_t^f J_f,

with :math:`H` the robot's joint-space inertia (``pin.crba``), :math:`J_f` the grasp frame's
Jacobian in the LOCAL frame ``f`` (``pin.computeFrameJacobian``), :math:`I_t^f = {}^fX_t^{*} I_t\,{}^tX_f`
the target's inertia expressed in ``f`` and :math:`h_t = {}^fX_t^{*}(I_t V_t)` its spatial momentum in
``f``. :math:`H_{aug}` is computed as the CRBA of the augmented robot (the target's inertia added to
joint ``j``'s body, :func:`ffsr_pin.model.scaling.with_payload`), so the plant continues with the same
model it is solved with. The impulse on the robot at the grasp (LOCAL ``f``) is
:math:`\iota = h_t - I_t^f J_f v^+` (the momentum the target loses), the generalized impulse
:math:`J_f^T \iota = H (v^+ - v^-)`; the base receives no external impulse, so the total spatial
momentum of robot plus target about the world origin is unchanged. The kinetic energy cannot
increase: with :math:`w = (v, V_t^f)` and the mass metric :math:`M = \mathrm{diag}(H, I_t^f)`,
:math:`w^+` is the :math:`M`-orthogonal projection of :math:`w^-` onto the attached motions
(:math:`V_t^f = J_f v`), so the energy lost is :math:`\tfrac12 \lVert w^- - w^+ \rVert_M^2 \ge 0`, the
kinetic energy of the velocity jump of robot and target.

The release (:func:`release`) is the capture undone with no impulse: the configuration and the robot's
velocity :math:`v` are unchanged, the target's inertia is taken off the grasp frame's body (payload changes
made since the capture stay), and the target leaves with the twist of the frame that held it,
:math:`V_t = {}^tX_f J_f v` at the pose :math:`{}^oM_t = {}^oM_f\,{}^fM_t`. The momentum of robot plus target
is then unchanged (the robot's :math:`H v` loses exactly the target's :math:`I_t V_t`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg import cho_factor, cho_solve

from ..dynamics.reduction import momentum_in_world_frame
from ..exceptions import SingularInertiaError
from ..model.robot import SpaceRobot
from ..model.scaling import with_payload
from .target import kinetic_energy, spatial_momentum


@dataclass(frozen=True)
class CaptureOutcome:
    """What a capture does (see the module docstring for the model).

    Attributes:
        robot: the augmented robot (the target's inertia on the grasp frame's body); same topology.
        v: post-capture velocity :math:`v^+` ``(nv,)`` (base twist LOCAL, joint rates).
        velocity_jump: :math:`v^+ - v^-` ``(nv,)``.
        generalized_impulse: :math:`J_f^T \\iota = H (v^+ - v^-)` ``(nv,)`` [N s, N m s].
        grasp_impulse: :math:`\\iota` ``(6,)`` ``[linear; angular]`` [N s, N m s]: the impulse on the
            robot at the grasp frame, in the grasp frame (LOCAL).
        placement: :math:`{}^fM_t` the target's placement in the grasp frame.
        kinetic_energy_before, kinetic_energy_after: [J], robot plus target.
        momentum_before, momentum_after: ``(6,)`` world ``[p; L]`` about the world origin, robot plus target.
    """

    robot: SpaceRobot
    v: np.ndarray
    velocity_jump: np.ndarray
    generalized_impulse: np.ndarray
    grasp_impulse: np.ndarray
    placement: pin.SE3
    kinetic_energy_before: float
    kinetic_energy_after: float
    momentum_before: np.ndarray
    momentum_after: np.ndarray

    @property
    def energy_lost(self) -> float:
        """Kinetic energy dissipated by the impact [J] (``>= 0`` up to rounding)."""
        return self.kinetic_energy_before - self.kinetic_energy_after

    def details(self) -> dict[str, Any]:
        """The JSON-serializable record of the event (``result.events[i]["details"]``)."""
        scale = max(float(np.linalg.norm(self.momentum_before)), 1e-300)
        return {
            "velocity_before": (self.v - self.velocity_jump).tolist(), "velocity_after": self.v.tolist(),
            "velocity_jump": self.velocity_jump.tolist(),
            "generalized_impulse": self.generalized_impulse.tolist(), "grasp_impulse": self.grasp_impulse.tolist(),
            "placement": pin.SE3ToXYZQUAT(self.placement).tolist(),
            "kinetic_energy_before": self.kinetic_energy_before, "kinetic_energy_after": self.kinetic_energy_after,
            "energy_lost": self.energy_lost,
            "momentum_before": self.momentum_before.tolist(), "momentum_after": self.momentum_after.tolist(),
            "momentum_error": float(np.linalg.norm(self.momentum_after - self.momentum_before)) / scale,
        }


def robot_momentum(robot: SpaceRobot, q_full: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World spatial momentum ``(6,)`` about the world origin of the robot alone (first six rows of ``H v``)."""
    h_b = pin.crba(robot.model, robot.data, q_full)[:6] @ v
    return momentum_in_world_frame(q_full, h_b)


def capture(robot: SpaceRobot, q_full: np.ndarray, v: np.ndarray, frame: str | int, inertia: pin.Inertia,
            pose: np.ndarray, twist: np.ndarray) -> CaptureOutcome:
    """The robot at ``(q_full, v)`` captures a target of ``inertia`` at ``pose`` ``(7,)`` with LOCAL ``twist``
    ``(6,)`` with its frame ``frame``: the augmented robot and the post-capture velocity (module docstring).

    Raises:
        UnknownFrameError: ``frame`` is not a frame of ``robot``.
        SingularInertiaError: the augmented joint-space inertia is not positive definite.
    """
    frame_id = robot.frame_id(frame)
    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, q_full)  # (computeFrameJacobian does not leave data.oMi at q_full)
    oMf = pin.SE3(pin.updateFramePlacement(model, data, frame_id))
    J = pin.computeFrameJacobian(model, data, q_full, frame_id, pin.LOCAL)
    fMt = oMf.actInv(pin.XYZQUATToSE3(pose))
    h_target = fMt.act(inertia * pin.Motion(twist)).vector  # the target's momentum in the grasp frame
    H = pin.crba(model, data, q_full)
    augmented = with_payload(robot, frame_id, fMt.act(inertia))
    H_aug = pin.crba(augmented.model, augmented.data, q_full)
    try:
        v_plus = cho_solve(cho_factor(H_aug), H @ v + J.T @ h_target)
    except np.linalg.LinAlgError:
        raise SingularInertiaError("the augmented joint-space inertia at capture is not positive definite") from None
    inertia_f = fMt.act(inertia).matrix()
    grasp_impulse = h_target - inertia_f @ (J @ v_plus)
    before = robot_momentum(robot, q_full, v) + spatial_momentum(inertia, pose, twist)
    after = robot_momentum(augmented, q_full, v_plus)
    return CaptureOutcome(
        robot=augmented, v=v_plus, velocity_jump=v_plus - v, generalized_impulse=H @ (v_plus - v),
        grasp_impulse=grasp_impulse, placement=fMt,
        kinetic_energy_before=0.5 * float(v @ H @ v) + kinetic_energy(inertia, twist),
        kinetic_energy_after=0.5 * float(v_plus @ H_aug @ v_plus),
        momentum_before=before, momentum_after=after)


@dataclass(frozen=True)
class ReleaseOutcome:
    """What a release does (module docstring).

    Attributes:
        robot: the robot without the target; same topology.
        pose: ``(7,)`` the target's pose at the release; twist: ``(6,)`` its LOCAL twist (the frame's motion).
        kinetic_energy: [J] the target's, leaving.
        momentum_before, momentum_after: ``(6,)`` world ``[p; L]`` about the world origin, robot plus target.
    """

    robot: SpaceRobot
    pose: np.ndarray
    twist: np.ndarray
    kinetic_energy: float
    momentum_before: np.ndarray
    momentum_after: np.ndarray

    def details(self) -> dict[str, Any]:
        """The JSON-serializable record of the event (``result.events[i]["details"]``)."""
        scale = max(float(np.linalg.norm(self.momentum_before)), 1e-300)
        return {"target_pose": self.pose.tolist(), "target_twist": self.twist.tolist(),
                "target_kinetic_energy": self.kinetic_energy, "momentum_before": self.momentum_before.tolist(),
                "momentum_after": self.momentum_after.tolist(),
                "momentum_error": float(np.linalg.norm(self.momentum_after - self.momentum_before)) / scale}


def release(robot: SpaceRobot, q_full: np.ndarray, v: np.ndarray, frame: str, placement: pin.SE3,
            inertia: pin.Inertia) -> ReleaseOutcome:
    """The robot at ``(q_full, v)``, holding a target of ``inertia`` on ``frame`` at ``placement`` (:math:`{}^fM_t`,
    :attr:`CaptureOutcome.placement`), lets it go with no impulse (module docstring).

    Raises:
        UnknownFrameError: ``frame`` is not a frame of ``robot``.
    """
    without = with_payload(robot, frame, placement.act(inertia), remove=True)
    frame_id = without.frame_id(frame)
    model, data = without.model, without.data
    pin.forwardKinematics(model, data, q_full)
    oMt = pin.updateFramePlacement(model, data, frame_id) * placement
    V_f = pin.Motion(pin.computeFrameJacobian(model, data, q_full, frame_id, pin.LOCAL) @ v)
    pose, twist = pin.SE3ToXYZQUAT(oMt), placement.actInv(V_f).vector
    return ReleaseOutcome(
        robot=without, pose=pose, twist=twist, kinetic_energy=kinetic_energy(inertia, twist),
        momentum_before=robot_momentum(robot, q_full, v),
        momentum_after=robot_momentum(without, q_full, v) + spatial_momentum(inertia, pose, twist))
