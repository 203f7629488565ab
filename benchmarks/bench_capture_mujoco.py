"""Capture against MuJoCo: the post-capture velocity and 1 s of motion of the merged body (issue 14).

Two independent computations of the same capture of a free-floating target by the two-link robot's
end effector:

1. **The impact.** ffsr_pin (:func:`ffsr_pin.sim.capture.capture`: Pinocchio's CRBA and frame Jacobian)
   against the same law written with MuJoCo's own quantities: two MuJoCo models from the URDF, the
   robot and the robot with the target **merged** into ``link2`` (a child body welded at the placement
   the target has at the capture instant), ``mj_fullM`` of each and ``mj_jac`` at the target's centre
   of mass of the merged one; ``qvel+ = M_merged^-1 (M_robot qvel- + Jp^T p + Jr^T L_c)`` with the
   target's linear momentum ``p`` and its angular momentum ``L_c`` about its centre of mass (world).
2. **After the capture.** 1 s at 1 kHz from the post-capture state with the same torque held over each
   period, RK4 on both: ffsr_pin's :class:`~ffsr_pin.FreeFloatingPlant` of the augmented robot against
   ``mj_step`` of the merged MuJoCo model (zero gravity, no contacts or limits).

Reports the largest differences (velocity after the impact; joint angles, rates and base pose over
1 s) and the momentum of robot plus target before and after, about the world origin.

Usage::

    python benchmarks/bench_capture_mujoco.py [--json PATH]

Needs MuJoCo (the ``bench`` extra).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np
import pinocchio as pin

import ffsr_pin
from ffsr_pin.sim.capture import capture
from ffsr_pin.sim.loop import FreeFloatingPlant
from ffsr_pin.sim.target import Target, spatial_momentum

try:
    import mujoco
    from bench_simulation import mujoco_spec
except ImportError:  # pragma: no cover - optional benchmark dependency
    sys.exit("bench_capture_mujoco needs MuJoCo: pip install -e '.[bench]'  (or: pip install mujoco)")

DT = 1e-3
DURATION = 1.0


def mujoco_models(urdf: str, target: Target, link: str, placement: pin.SE3) -> tuple[Any, Any]:
    """The URDF on a free joint (zero gravity, RK4, no contacts or limits), without and with the target
    merged into ``link`` at ``placement`` (target frame in the link frame)."""
    models = []
    for merged in (False, True):
        spec = mujoco_spec(urdf, DT)
        if merged:
            body = spec.body(link).add_body(name="target")
            body.pos = placement.translation
            body.quat = pin.Quaternion(placement.rotation).coeffs()[[3, 0, 1, 2]]  # MuJoCo: w, x, y, z
            body.mass = float(target.inertia.mass)
            body.ipos = np.array(target.inertia.lever)
            rot = np.array(target.inertia.inertia)
            body.fullinertia = [rot[0, 0], rot[1, 1], rot[2, 2], rot[0, 1], rot[0, 2], rot[1, 2]]
            body.explicitinertial = True
        models.append(spec.compile())
    return models[0], models[1]


def to_mujoco(q_full: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio (xyz, quat xyzw; LOCAL base twist) -> MuJoCo (xyz, quat wxyz; world linear, local angular)."""
    R = pin.XYZQUATToSE3(q_full[:7]).rotation
    qpos = np.concatenate((q_full[:3], q_full[[6, 3, 4, 5]], q_full[7:]))
    qvel = np.concatenate((R @ v[:3], v[3:]))
    return qpos, qvel


def mujoco_capture(robot_model: Any, merged_model: Any, qpos: np.ndarray, qvel: np.ndarray,
                   target: Target, pose: np.ndarray, twist: np.ndarray, link: str) -> np.ndarray:
    """``qvel+`` from MuJoCo's mass matrices and the Jacobian at the target's centre of mass (module doc)."""
    mats = []
    for model in (robot_model, merged_model):
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        mats.append((M, data))
    (M_robot, _), (M_merged, data) = mats
    oMt = pin.XYZQUATToSE3(pose)
    com = oMt.act(np.array(target.inertia.lever))
    jacp, jacr = np.zeros((3, merged_model.nv)), np.zeros((3, merged_model.nv))
    # the compiler fuses the welded target into link2 (fusestatic): a point of link2
    mujoco.mj_jac(merged_model, data, jacp, jacr, com, merged_model.body(link).id)
    V = pin.Motion(twist)
    v_com = oMt.rotation @ (V.linear + np.cross(V.angular, np.array(target.inertia.lever)))  # world
    omega = oMt.rotation @ V.angular
    p = target.inertia.mass * v_com
    L_c = oMt.rotation @ np.array(target.inertia.inertia) @ oMt.rotation.T @ omega
    return np.linalg.solve(M_merged, M_robot @ qvel + jacp.T @ p + jacr.T @ L_c)


def after_capture(robot: ffsr_pin.SpaceRobot, q_full: np.ndarray, v: np.ndarray, merged_mj: mujoco.MjModel,
                  qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """:data:`DURATION` at :data:`DT` from the post-capture state on both (RK4; the same torque held over each
    period): ffsr_pin's plant of the augmented ``robot`` from ``(q_full, v)`` and ``mj_step`` of ``merged_mj``
    from ``(qpos, qvel)``. Returns ffsr_pin's final ``(q_full, v)`` and the largest differences."""
    plant = FreeFloatingPlant(robot, None, "rk4")
    plant.prepare(DT)
    data = mujoco.MjData(merged_mj)
    data.qpos[:], data.qvel[:] = qpos, qvel
    q_ours, v_ours = q_full, v
    worst = {"q": 0.0, "dq": 0.0, "base_position": 0.0, "base_quaternion": 0.0}
    steps = int(round(DURATION / DT))
    for k in range(steps):
        t = k * DT
        tau = np.array([2.0 * np.sin(3 * t), -1.0 * np.cos(2 * t)])
        q_ours, v_ours = plant.step(t, q_ours, v_ours, tau, DT)
        data.qfrc_applied[6:] = tau
        mujoco.mj_step(merged_mj, data)
        mj_q, mj_v = to_mujoco(q_ours, v_ours)
        quat = mj_q[3:7] * np.sign(mj_q[3:7] @ data.qpos[3:7])
        worst["q"] = max(worst["q"], float(np.abs(mj_q[7:] - data.qpos[7:]).max()))
        worst["dq"] = max(worst["dq"], float(np.abs(mj_v[6:] - data.qvel[6:]).max()))
        worst["base_position"] = max(worst["base_position"], float(np.abs(mj_q[:3] - data.qpos[:3]).max()))
        worst["base_quaternion"] = max(worst["base_quaternion"], float(np.abs(quat - data.qpos[3:7]).max()))
    return q_ours, v_ours, worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", help="also write the figures as JSON")
    args = parser.parse_args(argv)

    robot = ffsr_pin.SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    rng = np.random.default_rng(14)
    attitude = pin.Quaternion(pin.rpy.rpyToMatrix(0.1, -0.05, 0.3)).coeffs()
    q_full = robot.full_configuration([0.6, -1.0], [0.1, -0.2, 0.05, *attitude])
    v = np.concatenate((0.05 * rng.standard_normal(6), [0.3, -0.2]))
    frame = "end_effector"
    pin.framesForwardKinematics(robot.model, robot.data, q_full)
    oMf = robot.data.oMf[robot.frame_id(frame)]
    # a tumbling box next to the end effector, off-centre and tilted (a fully 3-D impact)
    oMt = oMf * pin.SE3(pin.rpy.rpyToMatrix(0.4, 0.2, -0.3), np.array([0.15, 0.05, -0.03]))
    target = Target.of(30.0, [0.6, 0.8, 1.1], com=[0.02, -0.01, 0.03], pose=pin.SE3ToXYZQUAT(oMt),
                       twist=[0.05, 0.1, -0.02, 0.3, -0.4, 1.0])
    out = capture(robot, q_full, v, frame, target.inertia, target.pose, target.twist)

    joint = robot.model.frames[robot.frame_id(frame)].parentJoint
    placement = robot.data.oMi[joint].actInv(oMt)  # target in the frame of link2 (joint2's frame)
    robot_mj, merged_mj = mujoco_models(ffsr_pin.TWO_LINK_URDF, target, "link2", placement)
    qpos, qvel = to_mujoco(q_full, v)
    qvel_plus = mujoco_capture(robot_mj, merged_mj, qpos, qvel, target, target.pose, target.twist, "link2")
    assert merged_mj.body("link2").mass[0] == robot_mj.body("link2").mass[0] + target.inertia.mass
    _, ours_plus = to_mujoco(q_full, out.v)
    impact_diff = float(np.abs(qvel_plus - ours_plus).max())

    q_ours, v_ours, worst = after_capture(out.robot, q_full, out.v, merged_mj, qpos, qvel_plus)

    before = out.momentum_before
    after_run = ffsr_pin.sim.capture.robot_momentum(out.robot, q_ours, v_ours)
    figures = {
        "impact_velocity_diff": impact_diff,
        "after_1s_max_diff": worst,
        "momentum_error_at_capture": out.details()["momentum_error"],
        "momentum_drift_after_1s": float(np.linalg.norm(after_run - before) / np.linalg.norm(before)),
        "energy_lost": out.energy_lost,
        "target_momentum": spatial_momentum(target.inertia, target.pose, target.twist).tolist(),
        "mujoco": mujoco.__version__, "pinocchio": pin.__version__,
    }
    print("Capture of a tumbling 30 kg box by the two-link robot's end effector, against MuJoCo (merged body)")
    print(f"  post-capture velocity, largest difference to MuJoCo's mass matrices and Jacobian: {impact_diff:.2e}")
    print(f"  1 s at 1 kHz after the capture (RK4 both), largest difference: joint angle {worst['q']:.2e} rad, "
          f"joint rate {worst['dq']:.2e} rad/s, base position {worst['base_position']:.2e} m, "
          f"base quaternion {worst['base_quaternion']:.2e}")
    print(f"  momentum of robot plus target: {figures['momentum_error_at_capture']:.1e} relative across the impact, "
          f"{figures['momentum_drift_after_1s']:.1e} after 1 s; kinetic energy lost {out.energy_lost:.4g} J")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as stream:
            json.dump(figures, stream, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
