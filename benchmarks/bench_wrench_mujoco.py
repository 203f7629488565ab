"""External wrenches: ffsr_pin against MuJoCo's ``xfrc_applied`` on the same robot (issue 14's MuJoCo floor).

The robot is the paper's two-link arm on its base, built in MuJoCo from the same URDF (free joint on
the base, zero gravity, no contacts or limits, RK4). Three wrenches act in 3-D (the base tumbles out of
the arm's plane):

* a pulse [f; tau] expressed in the WORLD on the base frame (a thruster firing), t0 = 0.2 s, t1 = 0.5 s;
* a sum of sines expressed in the end effector's LOCAL axes on the end effector (a tool force);
* a constant WORLD force and torque on the end effector.

MuJoCo's ``xfrc_applied[body]`` is a wrench in world axes at the body's centre of mass; a wrench
``[f_w; tau_w]`` (world axes) at a frame origin ``p_F`` on that body is ``[f_w; tau_w + (p_F - c) x f_w]``
there, with ``(f_w, tau_w) = (R_F f, R_F tau)`` for a local one. MuJoCo holds ``xfrc_applied`` over
``mj_step`` unless it is set in ``mjcb_control``, which its RK4 calls at every stage with the stage's
state and time: the benchmark sets it there, so both sides integrate the same ODE with RK4 at the same
step (a pulse edge takes the value from inside the step on both). What is compared: the joint angles and
rates, the base position and orientation (and the base twist), over 1 s at h = 1e-4 s, as the largest
absolute difference; and, separately, the accelerations at 20 random states (``mj_forward`` against one
``aba`` with the plant's ``fext``), which has no integrator in it.

Usage::

    python benchmarks/bench_wrench_mujoco.py [--quick] [--json PATH]

(``FFSR_PIN_KERNEL=off`` runs it on the pure-Python plant path.)
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np
import pinocchio as pin

import ffsr_pin
from ffsr_pin import SpaceRobot, simulate
from ffsr_pin.control.base import Controller
from ffsr_pin.dynamics.wrenches import ConstantWrench, FrameWrench, PulseWrench, SineWrench, WrenchSet
from ffsr_pin.trajectories import Reference, SumOfSines

try:
    import mujoco
except ImportError:  # pragma: no cover - optional benchmark dependency
    sys.exit("bench_wrench_mujoco needs MuJoCo: pip install -e '.[bench]'  (or: pip install mujoco)")

from bench_simulation import mujoco_model

#: The issue's floor: trajectories agree to this over 1 s.
FLOOR = 1e-8


class ZeroTorque(Controller):
    name = "zero"

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        return np.zeros(self.n)


def wrenches() -> list[FrameWrench]:
    return [
        PulseWrench("base", [400.0, -250.0, 300.0, 60.0, -80.0, 50.0], 0.2, 0.5, frame_of_expression="world"),
        SineWrench("end_effector", [[30.0, -20.0, 40.0, 3.0, 5.0, -2.0], [10.0, 20.0, -15.0, 0.0, 2.0, 4.0]],
                   [1.5, 4.0], [0.3, -0.8], frame_of_expression="local"),
        ConstantWrench("end_effector", [20.0, 10.0, -30.0, 2.0, -1.0, 3.0], frame_of_expression="world"),
    ]


class MujocoWrenches:
    """Sets ``xfrc_applied`` from the wrenches at MuJoCo's current (stage) state: frame placements from
    MuJoCo's own body poses and the URDF frame offsets, the wrench laws from the wrench objects."""

    def __init__(self, robot: SpaceRobot, model: Any, items: list[FrameWrench]) -> None:
        self.items = items
        self.step_start, self.h = 0.0, model.opt.timestep
        self.rows = []
        for w in items:
            frame = robot.model.frames[robot.model.getFrameId(w.frame)]
            link = next(f.name for f in robot.model.frames  # the URDF link carried by the frame's joint
                        if f.parentJoint == frame.parentJoint and f.type == pin.FrameType.BODY)
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
            assert body >= 0, link
            # the URDF link frame is the Pinocchio joint frame: the frame's placement in it is fixed
            self.rows.append((body, frame.placement.rotation.copy(), frame.placement.translation.copy()))

    def __call__(self, model: Any, data: Any) -> None:
        data.xfrc_applied[:] = 0.0
        side = 1.0 if 2.0 * (data.time - self.step_start) <= self.h else -1.0
        for w, (body, R_rel, t_rel) in zip(self.items, self.rows, strict=True):
            R_body = data.xmat[body].reshape(3, 3)
            p = data.xpos[body] + R_body @ t_rel
            value = w.value(data.time, np.zeros(0), np.zeros(0), side)
            f, tau = value[:3], value[3:]
            if w.frame_of_expression == "local":
                R = R_body @ R_rel
                f, tau = R @ f, R @ tau
            data.xfrc_applied[body, :3] += f
            data.xfrc_applied[body, 3:] += tau + np.cross(p - data.xipos[body], f)


def to_mujoco(q_full: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio (x, y, z, w; base twist local) -> MuJoCo (w, x, y, z; linear world, angular local)."""
    qpos = np.concatenate([q_full[:3], [q_full[6]], q_full[3:6], q_full[7:]])
    R = pin.Quaternion(q_full[3:7]).toRotationMatrix()
    qvel = np.concatenate([R @ v[:3], v[3:]])
    return qpos, qvel


def trajectory_comparison(robot: SpaceRobot, t_final: float, h: float) -> dict[str, float]:
    # a shorter run (the test's 0.05 s) leaves out the pulse, which would fire after it (simulate refuses it)
    items = [w for w in wrenches() if not (isinstance(w, PulseWrench) and w.t0 >= t_final)]
    rng = np.random.default_rng(0)
    q0, dq0 = 0.5 * rng.standard_normal(2), 0.5 * rng.standard_normal(2)
    momentum0 = rng.standard_normal(6)
    ours = simulate(robot, ZeroTorque(2), SumOfSines(np.zeros((2, 1)), np.ones((2, 1))), t_final=t_final, dt=h,
                    q0=q0, dq0=dq0, momentum0=momentum0, wrenches=items)
    model = mujoco_model(ffsr_pin.TWO_LINK_URDF, h)
    data = mujoco.MjData(model)
    q_full = np.concatenate([ours.base_position[0], ours.base_quaternion[0], ours.q[0]])
    v0 = ffsr_pin.dynamics.reduction.full_velocity(robot.model, robot.data, q_full, dq0, momentum0)
    data.qpos[:], data.qvel[:] = to_mujoco(q_full, v0)
    callback = MujocoWrenches(robot, model, items)
    mujoco.set_mjcb_control(callback)
    rows = []
    try:
        steps = int(round(t_final / h))
        for k in range(steps + 1):
            rows.append(np.concatenate([data.qpos, data.qvel]))
            if k == steps:
                break
            callback.step_start = data.time
            mujoco.mj_step(model, data)
    finally:
        mujoco.set_mjcb_control(None)
    table = np.array(rows)
    nq = model.nq
    quat_ours = np.concatenate([ours.base_quaternion[:, 3:], ours.base_quaternion[:, :3]], axis=1)  # (w, x, y, z)
    quat_mj = table[:, 3:7] * np.sign(np.sum(table[:, 3:7] * quat_ours, axis=1))[:, None]
    return {
        "h_s": h, "t_final_s": t_final,
        "joint_angle_rad": float(np.abs(table[:, 7:nq] - ours.q).max()),
        "joint_rate_rad_s": float(np.abs(table[:, nq + 6:] - ours.dq).max()),
        "base_position_m": float(np.abs(table[:, :3] - ours.base_position).max()),
        "base_quaternion": float(np.abs(quat_mj - quat_ours).max()),
        "base_travel_m": float(np.abs(ours.base_position - ours.base_position[0]).max()),
        "base_rotation_rad": float(2 * np.arccos(min(1.0, abs(float(quat_ours[0] @ quat_ours[-1]))))),
        "joint_travel_rad": float(np.abs(ours.q - ours.q[0]).max()),
    }


def acceleration_comparison(robot: SpaceRobot, samples: int) -> float:
    """Largest relative difference of the accelerations at random states with the wrenches at t = 0.3 s."""
    items = wrenches()
    bound = WrenchSet(robot.model, items)
    model = mujoco_model(ffsr_pin.TWO_LINK_URDF, 1e-3)
    data = mujoco.MjData(model)
    callback = MujocoWrenches(robot, model, items)
    pdata = robot.model.createData()
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(samples):
        quat = rng.standard_normal(4)
        q_full = np.concatenate([rng.standard_normal(3), quat / np.linalg.norm(quat), rng.uniform(-3, 3, 2)])
        v = rng.standard_normal(robot.model.nv)
        a = pin.aba(robot.model, pdata, q_full, v, np.zeros(robot.model.nv),
                    bound.joint_forces(0.3, 1.0, q_full, v)).copy()
        data.qpos[:], data.qvel[:] = to_mujoco(q_full, v)
        data.time = 0.3
        mujoco.mj_forward(model, data)  # positions and velocities for the callback's poses
        callback(model, data)
        mujoco.mj_forward(model, data)
        # MuJoCo's free-joint acceleration: d/dt of (world linear velocity of the origin, local angular)
        R = pin.Quaternion(q_full[3:7]).toRotationMatrix()
        linear = R @ (a[:3] + np.cross(v[3:6], v[:3]))
        ours = np.concatenate([linear, a[3:]])
        worst = max(worst, float(np.abs(data.qacc - ours).max() / max(1.0, np.abs(ours).max())))
    return worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a 0.2 s run (smoke test)")
    parser.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    args = parser.parse_args(argv)
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    figures: dict[str, Any] = {"acceleration_relative": acceleration_comparison(robot, 20)}
    figures["trajectory"] = trajectory_comparison(robot, 0.2 if args.quick else 1.0, 1e-4)
    traj = figures["trajectory"]
    worst = max(traj["joint_angle_rad"], traj["joint_rate_rad_s"], traj["base_position_m"], traj["base_quaternion"])
    figures["worst_trajectory_difference"] = worst
    print(f"ffsr_pin {ffsr_pin.__version__} ({robot.backend.name} backend), pinocchio {pin.__version__}, "
          f"mujoco {mujoco.__version__}")
    print(f"accelerations at 20 random states with the three wrenches: max relative difference "
          f"{figures['acceleration_relative']:.2e}")
    print(f"trajectory over {traj['t_final_s']:g} s, RK4 at h = {traj['h_s']:g} s (base travels "
          f"{traj['base_travel_m']:.3f} m and turns {traj['base_rotation_rad']:.3f} rad, joints move "
          f"{traj['joint_travel_rad']:.3f} rad):")
    for key in ("joint_angle_rad", "joint_rate_rad_s", "base_position_m", "base_quaternion"):
        print(f"  max |ours - MuJoCo| {key:<18} {traj[key]:.2e}")
    print(f"worst {worst:.2e} (floor {FLOOR:g}): {'PASS' if worst <= FLOOR else 'FAIL'}")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(figures, handle, indent=2)
    return 0 if worst <= FLOOR and figures["acceleration_relative"] <= 1e-10 else 1


if __name__ == "__main__":
    raise SystemExit(main())
