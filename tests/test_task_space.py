"""Task space: J* against finite differences of the pose along momentum-conserving motion, the RNS rates
against the full model's centroidal momentum, operational-space control against closed forms, paths,
the observation mechanism, and the two scenario files (floors: slow)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ffsr_pin import ConfigurationError, SpaceRobot, simulate
from ffsr_pin.control.baselines import ComputedTorqueController, PDController
from ffsr_pin.control.task_space import (
    CirclePath,
    LinePath,
    ObservingController,
    OperationalSpaceController,
    ReactionNullSpaceController,
    ResolvedRateController,
    SlerpOrientation,
    TaskReference,
    TaskSpaceAdaptiveNN,
    TaskTrajectory,
    control,
    inverse_kinematics,
    observe,
    path_deviation,
    quintic_timing,
    reaction_null_space_projector,
    reaction_null_space_rates,
    task_summary,
)
from ffsr_pin.control.task_space.paths import IK_TOLERANCE
from ffsr_pin.exceptions import FfsrPinError
from ffsr_pin.scenario.files.reader import load_scenario, load_spec, validate_spec
from ffsr_pin.sim.loop import FreeFloatingPlant
from urdf_factory import random_chain_urdf

ROOT = Path(__file__).resolve().parents[1]
ARMS = ["kinova", "panda"]  # Kinova: continuous joints (cos, sin in Pinocchio's configuration)
_ROBOTS: dict[str, SpaceRobot] = {}


def arm(name: str) -> SpaceRobot:
    if name not in _ROBOTS:
        _ROBOTS[name] = SpaceRobot.from_example_robot(name, base_mass=100.0, base_inertia=(10.0, 12.0, 14.0))
    return _ROBOTS[name]


def random_pose(rng: np.random.Generator) -> np.ndarray:
    quat = rng.standard_normal(4)
    return np.concatenate([rng.standard_normal(3), quat / np.linalg.norm(quat)])


def frame_pose(robot: SpaceRobot, q_full: np.ndarray, frame: str) -> pin.SE3:
    pin.framesForwardKinematics(robot.model, robot.data, q_full)
    return robot.data.oMf[robot.frame_id(frame)].copy()


# ---------------------------------------------------------------------------- J*
@pytest.mark.parametrize("name", ARMS)
def test_generalized_jacobian_matches_finite_difference_of_pose_along_zero_momentum_motion(name: str) -> None:
    robot = arm(name)
    rng = np.random.default_rng(3)
    frame = robot.end_effector_frame
    for _ in range(3):
        q, dq = robot.random_state(rng)
        q += 2.5  # continuous angles beyond pi
        pose = random_pose(rng)
        q_full = robot.full_configuration(q, pose)
        v = np.concatenate([robot.base_twist(q, dq, base_pose=pose), dq])
        # the motion conserves momentum: the full model's centroidal momentum of v is zero
        hg = pin.computeCentroidalMomentum(robot.model, robot.data, q_full, v).vector
        assert np.linalg.norm(hg) <= 1e-10 * robot.total_mass * np.linalg.norm(dq)
        h = 1e-6
        plus = frame_pose(robot, pin.integrate(robot.model, q_full, v * h), frame)
        minus = frame_pose(robot, pin.integrate(robot.model, q_full, -v * h), frame)
        linear = (plus.translation - minus.translation) / (2 * h)
        angular = pin.log3(plus.rotation @ minus.rotation.T) / (2 * h)  # world-axis angular velocity
        twist = robot.generalized_jacobian(q, frame, base_pose=pose) @ dq
        scale = np.linalg.norm(twist)
        assert np.linalg.norm(twist[:3] - linear) <= 1e-7 * scale
        assert np.linalg.norm(twist[3:] - angular) <= 1e-7 * scale


@pytest.mark.parametrize("name", ARMS)
def test_observation_drift_gives_the_task_acceleration_of_the_true_plant(name: str) -> None:
    """x'' = J* q'' + drift, against a central difference of the frame twist along the plant's own RK4 motion."""
    robot = arm(name)
    rng = np.random.default_rng(4)
    frame = robot.end_effector_frame
    q, dq = robot.random_state(rng, scale=0.5)
    tau = rng.standard_normal(robot.n)
    pose = random_pose(rng)
    q_full = robot.full_configuration(q, pose)
    v = np.concatenate([robot.base_twist(q, dq, base_pose=pose), dq])
    obs = observe(robot, q_full, v, [frame])
    ddq = robot.reduced_forward_dynamics(q, dq, tau)
    predicted = obs.frame(frame).jacobian @ ddq + obs.frame(frame).drift
    plant = FreeFloatingPlant(robot)
    h = 2e-5  # O(h^2) difference error ~1e-8 relative (accelerations reach 1e3 rad/s^2 on light wrists)
    twists = []
    for step in (h, -h):
        qn, vn = plant.step(0.0, q_full, v, tau, step)
        twists.append(observe(robot, qn, vn, [frame]).frame(frame).twist)
    measured = (twists[0] - twists[1]) / (2 * h)
    assert np.linalg.norm(predicted - measured) <= 1e-6 * max(1.0, np.linalg.norm(measured))
    # the observation's J* and twist are the robot's
    assert np.allclose(obs.frame(frame).jacobian, robot.generalized_jacobian(q, frame, base_pose=pose), atol=1e-12)
    assert np.allclose(obs.frame(frame).twist, obs.frame(frame).jacobian @ dq, atol=1e-10)
    assert np.allclose(obs.M, robot.generalized_inertia(q), atol=1e-10)
    assert np.allclose(obs.bias, robot.reduced_bias(q, dq), atol=1e-10)


# ---------------------------------------------------------------------------- reaction null space
@pytest.mark.parametrize("name", ARMS)
def test_rns_rates_leave_zero_base_angular_velocity_against_centroidal_momentum(name: str) -> None:
    robot = arm(name)
    rng = np.random.default_rng(5)
    for _ in range(3):
        q, dq0 = robot.random_state(rng)
        pose = random_pose(rng)
        dq = reaction_null_space_rates(robot, q, dq0, base_pose=pose)
        assert np.linalg.norm(dq) > 0.1 * np.linalg.norm(dq0)  # not the trivial zero
        # Independent route: give the base NO angular velocity and the linear velocity that zeroes the
        # linear momentum (from the full model's centroidal momentum, linear in v); the whole momentum is
        # then zero iff dq is in the reaction null space.
        q_full = robot.full_configuration(q, pose)

        def hg(vb_linear: np.ndarray, dq_: np.ndarray, q_full: np.ndarray = q_full) -> np.ndarray:
            v = np.concatenate([vb_linear, np.zeros(3), dq_])
            return pin.computeCentroidalMomentum(robot.model, robot.data, q_full, v).vector.copy()

        A = np.column_stack([hg(e, np.zeros(robot.n))[:3] for e in np.eye(3)])
        vb = np.linalg.solve(A, -hg(np.zeros(3), dq)[:3])
        scale = robot.total_mass * np.linalg.norm(dq)
        assert np.linalg.norm(hg(vb, dq)) <= 1e-12 * scale
        # ... which the reduction's own base twist confirms, and an arbitrary dq fails
        twist = robot.base_twist(q, dq, base_pose=pose)
        assert np.linalg.norm(twist[3:]) <= 1e-13 * np.linalg.norm(dq)
        assert np.allclose(twist[:3], vb, atol=1e-12 * np.linalg.norm(dq))
        vb0 = np.linalg.solve(A, -hg(np.zeros(3), dq0)[:3])
        assert np.linalg.norm(hg(vb0, dq0)[3:]) > 1e-6 * robot.total_mass * np.linalg.norm(dq0)  # the test can fail
        J_w, P = reaction_null_space_projector(robot, q, base_pose=pose)
        assert np.allclose(P @ P, P, atol=1e-12) and np.allclose(P, P.T, atol=1e-12)
        assert np.linalg.norm(J_w @ P) <= 1e-13


# ---------------------------------------------------------------------------- operational space
@pytest.fixture(scope="module")
def three_dof(tmp_path_factory: pytest.TempPathFactory) -> SpaceRobot:
    path = tmp_path_factory.mktemp("arm3") / "arm3.urdf"
    path.write_text(random_chain_urdf(3, seed=2))
    return SpaceRobot.from_urdf(path)


def _task_reference(robot: SpaceRobot, frame: str, q_full: np.ndarray, rng: np.random.Generator,
                    pose_task: bool) -> TaskReference:
    placement = frame_pose(robot, q_full, frame)
    zeros = np.zeros(robot.n)
    R = placement.rotation @ pin.exp3(0.05 * rng.standard_normal(3)) if pose_task else None
    return TaskReference(zeros, zeros, zeros, frame, placement.translation + 0.01 * rng.standard_normal(3),
                         rng.standard_normal(3), rng.standard_normal(3), R, rng.standard_normal(3),
                         rng.standard_normal(3))


def _task_acceleration(robot: SpaceRobot, frame: str, q_full: np.ndarray, v: np.ndarray,
                       tau: np.ndarray) -> np.ndarray:
    """The frame's classical acceleration under joint torques tau on the FULL model (ABA, free base)."""
    a = pin.aba(robot.model, robot.data, q_full, v, np.concatenate([np.zeros(6), tau]))
    pin.forwardKinematics(robot.model, robot.data, q_full, v, a)
    return pin.getFrameClassicalAcceleration(robot.model, robot.data, robot.frame_id(frame),
                                             pin.LOCAL_WORLD_ALIGNED).vector


def test_operational_space_on_a_3dof_arm_matches_closed_forms(three_dof: SpaceRobot) -> None:
    robot = three_dof
    frame = robot.end_effector_frame
    rng = np.random.default_rng(6)
    for _ in range(3):
        q, dq = robot.random_state(rng)
        pose = random_pose(rng)
        q_full = robot.full_configuration(q, pose)
        v = np.concatenate([robot.base_twist(q, dq, base_pose=pose), dq])
        obs = observe(robot, q_full, v, [frame])
        controller = OperationalSpaceController(robot.n, frame)
        J = obs.frame(frame).jacobian[:3]
        Lam, _ = controller.task_inertia(obs.M, J)
        # square J*: Lambda* = J*^-T M* J*^-1
        J_inv = np.linalg.inv(J)
        assert np.allclose(Lam, J_inv.T @ obs.M @ J_inv, rtol=1e-9, atol=1e-9 * np.abs(Lam).max())
        # a second route: J* M*^-1 J*^T = J H^-1 J^T - J_b H_b^-1 J_b^T on the full model
        H_inv = pin.computeMinverse(robot.model, robot.data, q_full)
        H_inv = np.triu(H_inv) + np.triu(H_inv, 1).T
        H_b = pin.crba(robot.model, robot.data, q_full)[:6, :6]
        J_full = pin.computeFrameJacobian(robot.model, robot.data, q_full, robot.frame_id(frame),
                                          pin.LOCAL_WORLD_ALIGNED)[:3]
        inverse = J_full @ H_inv @ J_full.T - J_full[:, :6] @ np.linalg.solve(H_b, J_full[:, :6].T)
        assert np.allclose(np.linalg.inv(Lam), inverse, rtol=1e-9, atol=1e-9 * np.abs(inverse).max())
        # closed loop on the full plant: the task acceleration is the commanded one
        ref = _task_reference(robot, frame, q_full, rng, pose_task=False)
        tau = controller.compute_observed(0.0, obs, ref)
        achieved = _task_acceleration(robot, frame, q_full, v, tau)[:3]
        commanded = controller.task_acceleration_command[:3]
        assert np.linalg.norm(achieved - commanded) <= 1e-9 * np.linalg.norm(commanded)


@pytest.mark.parametrize("name", ARMS)
def test_operational_space_posture_term_does_not_disturb_the_task(name: str) -> None:
    robot = arm(name)
    frame = robot.end_effector_frame
    rng = np.random.default_rng(7)
    q, dq = robot.random_state(rng, scale=0.5)
    q_full = robot.full_configuration(q)
    v = np.concatenate([robot.base_twist(q, dq), dq])
    obs = observe(robot, q_full, v, [frame])
    ref = _task_reference(robot, frame, q_full, rng, pose_task=name == "kinova")
    m = ref.dimension
    accelerations = []
    for gain in (0.0, 50.0):
        controller = OperationalSpaceController(robot.n, frame, posture_stiffness=gain, posture=q + 0.3)
        tau = controller.compute_observed(0.0, obs, ref)
        accelerations.append(_task_acceleration(robot, frame, q_full, v, tau)[:m])
        assert np.linalg.norm(accelerations[-1] - controller.task_acceleration_command[:m]) <= 1e-8 * np.linalg.norm(
            accelerations[-1])
    assert np.allclose(accelerations[0], accelerations[1], atol=1e-8 * np.linalg.norm(accelerations[0]))


# ---------------------------------------------------------------------------- paths
def _central(fn, t: float, h: float = 1e-5):
    return (fn(t + h) - fn(t - h)) / (2 * h)


def test_paths_derivatives_match_finite_differences_and_rest_at_the_ends() -> None:
    circle = CirclePath(centre=[0.1, 0.2, 0.3], radius=0.2, axis=[0.0, 1.0, 1.0], start_direction=[1.0, 0.0, 0.0],
                        duration=2.0, angle=1.5 * math.pi, t0=0.5)
    line = LinePath([0.0, 0.0, 0.0], [0.3, -0.1, 0.2], duration=1.5, t0=0.2)
    for path in (circle, line):
        for t in (0.7, 1.1, 1.6):
            p, dp, ddp = path.sample(t)
            assert np.allclose(dp, _central(lambda s, path=path: path.sample(s)[0], t), atol=1e-8)
            assert np.allclose(ddp, _central(lambda s, path=path: path.sample(s)[1], t), atol=1e-7)
        for t in (0.0, 10.0):
            _, dp, ddp = path.sample(t)
            assert not dp.any() and not ddp.any()
    # the circle lies on its circle, turns right-handed about its axis, ends at the commanded angle
    p_end = circle.sample(10.0)[0] - circle.centre
    assert np.isclose(np.linalg.norm(p_end), 0.2) and abs(p_end @ circle.axis) < 1e-12
    assert np.isclose(math.atan2(p_end @ circle.w, p_end @ circle.u) % (2 * math.pi), 1.5 * math.pi)
    assert quintic_timing(1.0, 2.0, 0.0)[0] == 0.5
    start = CirclePath.through([1.0, 2.0, 3.0], 0.1, [0, 0, 1], [0, 1, 0], 1.0)
    assert np.allclose(start.sample(0.0)[0], [1.0, 2.0, 3.0]) and np.allclose(start.centre, [1.0, 1.9, 3.0])


def test_slerp_orientation_is_the_geodesic_with_world_angular_velocity() -> None:
    rng = np.random.default_rng(8)
    R0, R1 = pin.exp3(rng.standard_normal(3)), pin.exp3(rng.standard_normal(3))
    path = SlerpOrientation(R0, R1, duration=2.0, t0=0.1)
    assert np.allclose(path.sample(0.0)[0], R0) and np.allclose(path.sample(5.0)[0], R1, atol=1e-12)
    for t in (0.4, 1.0, 1.7):
        R, w, dw = path.sample(t)
        h = 1e-5
        w_fd = pin.log3(path.sample(t + h)[0] @ path.sample(t - h)[0].T) / (2 * h)
        assert np.allclose(w, w_fd, atol=1e-8)
        assert np.allclose(dw, _central(lambda s: path.sample(s)[1], t), atol=1e-7)
    with pytest.raises(ConfigurationError, match="rotation"):
        SlerpOrientation(2 * R0, R1, 1.0)


def test_a_held_orientation_is_exactly_its_start_at_every_instant() -> None:
    """``goal == start`` is decided once (``held``): R is the start bitwise and the rates are exact zeros, though the
    rotation vector log(R0^T R0) of the same rotation is not exactly zero in floating point (a slerp by it would
    move R by rounding). Through the [task] table's ``orientation = "hold"`` too, in the sampled reference."""
    R0 = pin.exp3(np.random.default_rng(8).standard_normal(3))
    assert np.array(pin.log3(R0.T @ R0)).any()  # the float test it replaces: not zero for this R0
    held = SlerpOrientation(R0, R0.copy(), 1.0, 0.1)
    moving = SlerpOrientation(R0, pin.exp3(np.array([0.0, 0.0, 1e-3])) @ R0, 1.0)
    assert held.held and not moving.held
    for t in (0.0, 0.35, 0.6, 2.0):
        R, w, dw = held.sample(t)
        assert np.array_equal(R, R0) and not w.any() and not dw.any()
    trajectory = load_scenario(ROOT / "examples" / "panda_task_space.toml").trajectory
    assert isinstance(trajectory, TaskTrajectory) and trajectory.orientation is not None
    assert trajectory.orientation.held
    for t in (0.0, 1.3, 7.9):
        ref = trajectory.sample(t)
        assert np.array_equal(ref.rotation, trajectory.orientation.start)
        assert not ref.angular_velocity.any() and not ref.angular_acceleration.any()


@pytest.mark.parametrize("name", ARMS)
def test_joint_reference_from_ik_moves_the_frame_along_the_path_on_the_free_floating_robot(name: str) -> None:
    """Computed torque on the TRUE model tracking the IK's joint reference puts the EE on the Cartesian path."""
    robot = arm(name)
    frame = robot.end_effector_frame
    q0 = np.array([0.3, 2.9, 1.3, -2.07, 1.4, 3.0]) if name == "kinova" else np.array(
        [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    start = frame_pose(robot, robot.full_configuration(q0), frame)
    path = LinePath(start.translation, start.translation + [0.0, 0.05, 0.05], duration=0.8, t0=0.1)
    trajectory = TaskTrajectory(robot, frame, path, SlerpOrientation(start.rotation, start.rotation, 1.0), q0,
                                t_final=1.0, step=1e-3)
    result = simulate(robot, ComputedTorqueController(robot, Lambda=20.0, Kv=20.0 * np.diag(
        robot.generalized_inertia(q0))), trajectory, t_final=1.0, dt=1e-3, q0=q0)
    assert np.abs(result["q"] - result["q_ref"]).max() < 1e-4
    for k in (0, 500, 1000):
        q_full = np.concatenate([result["base_position"][k], result["base_quaternion"][k], np.zeros(0)])
        q_full = robot.full_configuration(result["q"][k], q_full)
        p = frame_pose(robot, q_full, frame).translation
        assert np.linalg.norm(p - path.sample(result["t"][k])[0]) < 2e-4


# ---------------------------------------------------------------------------- observation mechanism
def test_observing_controller_refuses_joint_space_call_and_control_dispatches_both() -> None:
    robot = arm("kinova")
    frame = robot.end_effector_frame
    controller = ResolvedRateController(robot.n, frame, dt=1e-3)
    assert isinstance(controller, ObservingController)
    q = np.full(robot.n, 4.0)  # continuous angles beyond pi
    ref = _task_reference(robot, frame, robot.full_configuration(q), np.random.default_rng(0), pose_task=True)
    with pytest.raises(ConfigurationError, match="observes more than"):
        controller.compute(0.0, q, np.zeros(robot.n), ref)
    q_full, v = robot.full_configuration(q), np.zeros(robot.model.nv)
    tau = control(controller, robot, 0.0, q_full, v, ref, q=q)
    assert tau.shape == (robot.n,) and np.isfinite(tau).all()
    assert np.allclose(controller.ee_position, frame_pose(robot, q_full, frame).translation)
    pd = PDController(robot.n, Kp=1.0, Kd=1.0)  # v = 0: tau = Kp e
    assert np.allclose(control(pd, robot, 0.0, q_full, v, ref, q=q), ref.q - q)
    with pytest.raises(ConfigurationError, match="task-space reference"):
        controller.compute_observed(0.0, observe(robot, q_full, v, [frame]), ref.__class__.__mro__[1](q, q, q))


def test_rns_controller_keeps_attitude_and_plain_rmrc_rotates_the_base() -> None:
    """Short closed-loop run on the Panda: a 3 cm lift (position task, 3 DOF) inside the 4-D reaction null space."""
    robot = arm("panda")
    frame = robot.end_effector_frame
    q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    start = frame_pose(robot, robot.full_configuration(q0), frame)
    path = LinePath(start.translation, start.translation + [0.0, 0.0, 0.03], duration=0.6, t0=0.1)
    trajectory = TaskTrajectory(robot, frame, path, None, q0, t_final=0.8)
    figures = {}
    for weight in (math.inf, 0.0):
        controller = ReactionNullSpaceController(robot.n, frame, dt=1e-3, attitude_weight=weight)
        figures[weight] = task_summary(simulate(robot, controller, trajectory, t_final=0.8, dt=1e-3, q0=q0))
    assert figures[math.inf]["ee_error_max"] < 1e-4 and figures[0.0]["ee_error_max"] < 1e-4
    assert figures[math.inf]["ee_travel"] > 0.0299
    assert figures[math.inf]["base_rotation"] < 1e-3 * figures[0.0]["base_rotation"]


@pytest.mark.parametrize("make", [OperationalSpaceController, ResolvedRateController])
def test_task_space_control_with_continuous_joints_kinova(make) -> None:
    """The Kinova's continuous joints start beyond pi and keep their unwrapped angles along a pose task."""
    robot = arm("kinova")
    frame = robot.end_effector_frame
    q0 = np.array([0.3, 2.9, 1.3, -2.07, 1.4, 3.0])
    start = frame_pose(robot, robot.full_configuration(q0), frame)
    path = CirclePath.through(start.translation, 0.03, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], duration=0.6, t0=0.1)
    goal = pin.exp3(np.array([0.0, 0.0, 0.2])) @ start.rotation
    trajectory = TaskTrajectory(robot, frame, path, SlerpOrientation(start.rotation, goal, 0.6, 0.1), q0,
                                t_final=0.8)
    controller = make(robot.n, frame, dt=1e-3) if make is ResolvedRateController else make(robot.n, frame)
    result = simulate(robot, controller, trajectory, t_final=0.8, dt=1e-3, q0=q0)
    figures = task_summary(result)
    assert figures["ee_error_max"] < 5e-4 and figures["ee_orientation_error_max_settled"] < 1e-3  # half the 1 mm floor
    assert np.isclose(result["q"][0, 5], 3.0) and np.abs(np.diff(result["q"], axis=0)).max() < 0.01


def test_task_adaptive_nn_wraps_the_joint_law_with_the_task_error() -> None:
    scenario = load_scenario(ROOT / "examples" / "panda_task_space.toml")
    controller = scenario.controller("task_adaptive_nn")
    assert isinstance(controller, TaskSpaceAdaptiveNN)
    assert {"ee_position", "lambda_hat", "f_hat"} <= set(controller.internals())
    result = simulate(scenario.robot, controller, scenario.trajectory, t_final=0.2, dt=scenario.dt, q0=scenario.q0)
    assert np.isfinite(result["tau"]).all() and result["lambda_hat"].shape == (201,)
    assert task_summary(result)["ee_error_max"] < 1e-3


# ---------------------------------------------------------------------------- scenario files
def test_task_table_is_validated_by_name(tmp_path: Path) -> None:
    raw = load_spec(ROOT / "examples" / "reaction_null_space.toml")
    raw = json.loads(json.dumps(raw, default=float))
    assert validate_spec(raw)["task"]["path"]["kind"] == "line"
    bad = json.loads(json.dumps(raw, default=float))
    bad["task"]["path"]["radius"] = 0.1
    with pytest.raises(ConfigurationError, match="task.path.radius: unknown key"):
        validate_spec(bad)
    bad = json.loads(json.dumps(raw, default=float))
    bad["task"]["orientation"] = "euler"
    with pytest.raises(ConfigurationError, match="task.orientation"):
        validate_spec(bad)
    bad = json.loads(json.dumps(raw, default=float))
    bad["trajectory"] = {"kind": "paper"}
    with pytest.raises(ConfigurationError, match="not both"):
        validate_spec(bad)
    bad = json.loads(json.dumps(raw, default=float))
    bad["task"]["frame"] = "no_such_frame"
    with pytest.raises(ConfigurationError, match="task.frame: unknown frame"):
        from ffsr_pin.scenario.files.reader import scenario_from_spec

        scenario_from_spec(bad)


# ---------------------------------------------------------------------------- declared parameters
TASK_PRESETS = ["resolved_rate", "reaction_null_space", "jacobian_transpose", "operational_space",
                "task_adaptive_nn"]
_SCENARIOS: dict[str, object] = {}


def task_scenario(example: str = "reaction_null_space"):
    """A shipped task-space scenario (cached: building it runs the IK of its path)."""
    if example not in _SCENARIOS:
        _SCENARIOS[example] = load_scenario(ROOT / "examples" / f"{example}.toml")
    return _SCENARIOS[example]


def task_file(tmp_path: Path, preset: str, gains: str = "", options: str = "") -> Path:
    """``examples/reaction_null_space.toml`` with its controller table replaced."""
    text = (ROOT / "examples" / "reaction_null_space.toml").read_text()
    start, end = text.index("[controller]"), text.index("[task]")
    table = f'[controller]\nname = "{preset}"\n{gains}' + (f"[controller.options]\n{options}" if options else "")
    path = tmp_path / "task.toml"
    path.write_text(text[:start] + table + "\n" + text[end:])
    return path


def read_refusal(path: Path) -> str:
    with pytest.raises(ConfigurationError) as info:
        load_spec(path)  # refused when the file is read, before any robot is built
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    return message


def file_options(preset: str) -> list[str]:
    from ffsr_pin.control.registry import PARAMETERS

    return [p.name for p in PARAMETERS[preset] or () if p.kind != "object"]


@pytest.mark.parametrize("preset", TASK_PRESETS)
def test_unknown_option_of_a_task_preset_is_refused_with_the_key_file_and_allowed_names(tmp_path: Path,
                                                                                        preset: str) -> None:
    message = read_refusal(task_file(tmp_path, preset, options="foo = 1\n"))  # before: passed on unchecked
    assert f": controller.options.foo: unknown option of controller {preset!r}; allowed: " in message
    assert file_options(preset) and all(name in message for name in file_options(preset))


def test_unknown_or_misplaced_task_gain_under_controller_is_refused(tmp_path: Path) -> None:
    message = read_refusal(task_file(tmp_path, "resolved_rate", gains="rate_gian = 20.0\n"))
    assert ": controller.rate_gian: unknown key under [controller]" in message and "did you mean 'rate_gain'" in message
    for old in ("osc_Kp", "jt_Kp"):  # the renamed keys of before are gone (one mechanism)
        assert f"controller.{old}: unknown key" in read_refusal(task_file(tmp_path, "operational_space",
                                                                          gains=f"{old} = 400.0\n"))
    message = read_refusal(task_file(tmp_path, "reaction_null_space", gains="attitude_gain = 5.0\n"))
    assert "controller.attitude_gain: 'attitude_gain' is an option of controller 'reaction_null_space'" in message


def _task_bad_values(p) -> list[object]:
    if p.kind == "choice":
        return ["no_such_choice"]
    if p.kind == "boolean":
        return ["yes"]
    if p.kind == "integer":
        return [p.low - 1, 1.5]
    if p.kind == "gain":
        return [0.0, -1.0, [1.0, 2.0]]  # two entries: neither a scalar, (3,) nor (6,)
    bad: list[object] = ["text"]
    if p.low is not None:
        bad.append(p.low if p.strict else p.low - 1.0)
    return bad


def _own_parameters(preset: str):
    from ffsr_pin.control.parameters import FromPreset
    from ffsr_pin.control.registry import PARAMETERS

    return [p for p in PARAMETERS[preset] or () if p.kind != "object" and not isinstance(p.default, FromPreset)]


TASK_CASES = [(preset, p, value) for preset in TASK_PRESETS for p in _own_parameters(preset)
              for value in _task_bad_values(p)]


@pytest.mark.parametrize(("preset", "p", "value"), TASK_CASES,
                         ids=[f"{c[0]}-{c[1].name}-{c[2]!r}" for c in TASK_CASES])
def test_every_task_parameter_bound_is_checked_by_name_in_files_and_python(tmp_path: Path, preset, p, value) -> None:
    literal = {str: lambda v: f'"{v}"', list: lambda v: str(v)}.get(type(value), str)(value)
    where = "gains" if p.shared else "options"
    message = read_refusal(task_file(tmp_path, preset, **{where: f"{p.name} = {literal}\n"}))
    assert f": controller.{'' if p.shared else 'options.'}{p.name}: " in message
    from ffsr_pin.control.parameters import ParameterError

    with pytest.raises(ParameterError) as info:
        task_scenario().controller(preset, **{p.name: value})
    assert info.value.key == p.name
    if p.name != "inner":  # the constructors check the same declarations
        from ffsr_pin.control.task_space import JacobianTransposeController

        n = task_scenario().robot.n
        make = {"resolved_rate": lambda **kw: ResolvedRateController(n, "f", dt=1e-3, **kw),
                "reaction_null_space": lambda **kw: ReactionNullSpaceController(n, "f", dt=1e-3, **kw),
                "jacobian_transpose": lambda **kw: JacobianTransposeController(n, "f", **kw),
                "operational_space": lambda **kw: OperationalSpaceController(n, "f", **kw),
                "task_adaptive_nn": lambda **kw: TaskSpaceAdaptiveNN(PDController(n, Kp=1.0, Kd=1.0), "f", **kw)}
        with pytest.raises(ParameterError) as info:
            make[preset](**{p.name: value})
        assert info.value.key == p.name


@pytest.mark.parametrize("preset", TASK_PRESETS)
def test_python_api_refuses_an_unknown_keyword_of_a_task_preset(preset: str) -> None:
    from ffsr_pin.control.parameters import ParameterError
    from ffsr_pin.control.registry import PARAMETERS

    with pytest.raises(ParameterError) as info:
        task_scenario().controller(preset, foo=1)
    assert info.value.key == "foo" and all(p.name in str(info.value) for p in PARAMETERS[preset] or ())


def test_task_declarations_are_the_constructors_signatures() -> None:
    import inspect

    from ffsr_pin.control.parameters import FromPreset, FromScenario
    from ffsr_pin.control.registry import PARAMETERS
    from ffsr_pin.control.task_space import JacobianTransposeController

    classes = {"resolved_rate": ResolvedRateController, "jacobian_transpose": JacobianTransposeController,
               "operational_space": OperationalSpaceController, "task_adaptive_nn": TaskSpaceAdaptiveNN}
    for preset, cls in classes.items():
        signature = inspect.signature(cls.__init__).parameters
        keywords = {k: v.default for k, v in signature.items() if v.kind is inspect.Parameter.KEYWORD_ONLY
                    and k != "dt"}
        # a default the scenario gives (FromScenario: torque_limit) is the constructor's None
        declared = {p.name: None if isinstance(p.default, FromScenario) else p.default
                    for p in PARAMETERS[preset] or () if not isinstance(p.default, FromPreset)}
        declared.pop("inner", None)  # the factory's: which preset to build (the constructor takes the controller)
        assert declared == keywords, preset
    signature = inspect.signature(ReactionNullSpaceController.__init__).parameters
    own = {k: v.default for k, v in signature.items() if v.kind is inspect.Parameter.KEYWORD_ONLY and k != "dt"}
    rns = {p.name: p.default for p in PARAMETERS["reaction_null_space"] or ()}
    assert rns == {**own, **{p.name: p.default for p in PARAMETERS["resolved_rate"] or ()}}


def test_shared_task_gains_reach_every_preset_that_declares_them_and_options_only_the_named_one(
        tmp_path: Path) -> None:
    from ffsr_pin.scenario.files.reader import controller_from_spec, scenario_from_spec

    gains = "rate_gain = 7.0\nvelocity_gain = 30.0\ndamping = 0.02\nthreshold = 0.01\nposture_gain = 2.0\n"
    path = task_file(tmp_path, "reaction_null_space", gains=gains, options="attitude_gain = 3.0\n")
    spec = load_spec(path)
    scenario = scenario_from_spec(spec, base_dir=path.parent, source=path)
    rns = controller_from_spec(spec, scenario, source=path)
    plain = controller_from_spec(spec, scenario, "resolved_rate", source=path)
    wrapped = controller_from_spec(spec, scenario, "task_adaptive_nn", source=path)
    for controller in (rns, plain):
        assert (controller.rate_gain, controller.velocity_gain) == (7.0, 30.0)
    for controller in (rns, plain, wrapped):
        assert (controller.damping, controller.threshold, controller.posture_gain) == (0.02, 0.01, 2.0)
    assert rns.attitude_gain == 3.0
    assert ReactionNullSpaceController(scenario.robot.n, "f", dt=1e-3).attitude_gain == 5.0  # the declared default


def test_task_adaptive_nn_validates_its_inner_presets_parameters(tmp_path: Path) -> None:
    from ffsr_pin.control.parameters import ParameterError
    from ffsr_pin.scenario.files.reader import controller_from_spec, scenario_from_spec

    message = read_refusal(task_file(tmp_path, "task_adaptive_nn", options="nodes = 0\n"))
    assert ": controller.options.nodes: must be >= 1" in message  # before: passed to the inner preset unchecked
    message = read_refusal(task_file(tmp_path, "task_adaptive_nn", options='inner = "pd"\n'))
    assert ": controller.options.inner: 'pd' is not one of paper, robust, model_free, nn_nominal" in message
    scenario = task_scenario()
    with pytest.raises(ParameterError) as info:
        scenario.controller("task_adaptive_nn", nodez=16)
    assert info.value.key == "nodez" and "did you mean 'nodes'" in str(info.value)
    assert "lambda0" in str(info.value) and "posture_gain" in str(info.value)  # inner's and own names
    # given inner parameters reach the inner law; the others are the inner preset's own resolution
    wrapped = scenario.controller("task_adaptive_nn", nodes=16, lambda0=2.0)
    assert wrapped.inner.network.centres.shape[1] == 16 and wrapped.inner.lambda0 == 2.0
    for inner in ("robust", "paper"):
        alone = scenario.controller(inner)
        inside = scenario.controller("task_adaptive_nn", inner=inner).inner
        assert inside.name == inner and np.array_equal(inside.eta, alone.eta) and inside.lambda0 == alone.lambda0
    path = task_file(tmp_path, "task_adaptive_nn", options='inner = "paper"\nnodes = 8\n')
    spec = load_spec(path)
    built = controller_from_spec(spec, scenario_from_spec(spec, base_dir=path.parent, source=path), source=path)
    assert built.inner.name == "paper" and built.inner.network.centres.shape[1] == 8


def test_a_position_task_gain_is_refused_for_a_pose_task_under_its_name() -> None:
    from ffsr_pin.control.parameters import ParameterError

    scenario = task_scenario("panda_task_space")  # a 6-D pose task
    for preset, key in (("resolved_rate", "rate_gain"), ("operational_space", "Kp_task")):
        with pytest.raises(ParameterError, match=f"^{key}: has 3 entries, the task is a 6-D pose task"):
            scenario.controller(preset, **{key: [1.0, 2.0, 3.0]})
    assert np.allclose(task_scenario().controller("resolved_rate", rate_gain=[1.0, 2.0, 3.0]).rate_gain,
                       [1.0, 2.0, 3.0])  # fine for the position task


def test_a_task_gain_product_is_the_gain_matrix_times_the_vector_bitwise() -> None:
    """A valid scalar gain is multiplied as a scalar, any other through its matrix: both give task_gain(...) @ x
    exactly (finite x over many magnitudes), and a bad gain is refused with task_gain's error."""
    from ffsr_pin.control.task_space.law import task_gain, task_gain_product

    rng = np.random.default_rng(22)
    for m in (3, 6):
        for value in (40.0, 1e-7, 3.3e5, rng.uniform(0.1, 100.0, 6), rng.uniform(0.1, 100.0, m), 7):
            for _ in range(200):
                x = rng.standard_normal(m) * 10.0 ** rng.uniform(-12, 12, m)
                assert np.array_equal(task_gain_product(value, x, "Kp_task"), task_gain(value, m, "Kp_task") @ x)
    for bad in (-1.0, 0.0, math.nan, math.inf):
        with pytest.raises(FfsrPinError) as want:
            task_gain(bad, 6, "Kp_task")
        with pytest.raises(type(want.value), match=re.escape(str(want.value))):
            task_gain_product(bad, np.ones(6), "Kp_task")


def test_an_option_may_not_reuse_a_shared_gains_name_with_another_meaning() -> None:
    from ffsr_pin.control.parameters import Parameter
    from ffsr_pin.control.registry import CONTROLLERS, register_controller

    with pytest.raises(ValueError, match="'Kp' is declared differently"):
        register_controller("_test_task_kp", (Parameter("Kp", "gain", 400.0, "1/s^2"),))
    with pytest.raises(ValueError, match="'posture_gain' is declared differently"):  # the same the other way
        register_controller("_test_task_posture", (Parameter("posture_gain", "number", 1.0, "1/s^2", shared=True),))
    assert "_test_task_kp" not in CONTROLLERS and "_test_task_posture" not in CONTROLLERS


@pytest.mark.slow
def test_panda_task_space_scenario_floor(tmp_path: Path) -> None:
    from ffsr_pin.cli import main

    assert main(["-q", "simulate", str(ROOT / "examples" / "panda_task_space.toml"), "--out", str(tmp_path)]) == 0
    task = json.loads((tmp_path / "metrics.json").read_text())["metrics"]["task"]
    assert task["ee_error_max_settled"] <= 1e-3
    assert task["base_translation"] > 1e-3 and task["base_rotation"] > 1e-2  # the base really drifts
    for figure in ("ee_path", "ee_error", "base_attitude"):
        assert (tmp_path / f"{figure}.png").stat().st_size > 1000
    result = np.load(tmp_path / "operational_space.npz")
    assert result["ee_position"].shape == result["ee_position_ref"].shape == (8001, 3)
    assert result["ee_rotation"].shape == result["ee_rotation_ref"].shape == (8001, 3, 3)


@pytest.mark.slow
def test_reaction_null_space_scenario_floor(tmp_path: Path) -> None:
    from ffsr_pin.cli import main

    assert main(["-q", "compare", str(ROOT / "examples" / "reaction_null_space.toml"), "--out", str(tmp_path),
                 "--controllers", "reaction_null_space,resolved_rate"]) == 0
    runs = json.loads((tmp_path / "metrics.json").read_text())["controllers"]
    rns, plain = runs["reaction_null_space"]["task"], runs["resolved_rate"]["task"]
    assert rns["base_rotation"] <= 1e-3 and rns["ee_travel"] >= 0.1
    assert plain["ee_travel"] >= 0.1 and plain["base_rotation"] >= 10 * rns["base_rotation"]
    assert (tmp_path / "compare_base_attitude.png").stat().st_size > 1000


# ---------------------------------------------------------------------------- an unreachable path
def _reach_bound(robot: SpaceRobot, frame: str) -> float:
    """An upper bound [m] on the distance of ``frame`` from the base origin in any configuration: the sum of the
    joint offsets along the chain and the frame's offset (plus every centre of mass lever, which bounds how far
    the base origin is from the system's centre of mass, itself fixed at zero momentum)."""
    model = robot.model
    links = sum(np.linalg.norm(model.jointPlacements[j].translation) for j in range(2, model.njoints))
    levers = max(np.linalg.norm(model.inertias[j].lever) for j in range(1, model.njoints))
    return float(links + np.linalg.norm(model.frames[robot.frame_id(frame)].placement.translation) + 2 * levers)


def test_an_unreachable_task_path_is_refused_with_how_far_the_ik_stays(three_dof: SpaceRobot) -> None:
    """A line ending 10 m out of a ~1 m arm's reach: the IK (base free, zero momentum) cannot follow it. Refused,
    with the figures; the same path within reach gives a reference that stays on it, whose deviation is reported."""
    robot, frame = three_dof, three_dof.end_effector_frame
    q0 = np.array([0.3, -0.4, 0.5])
    start = frame_pose(robot, robot.full_configuration(q0), frame).translation
    bound = _reach_bound(robot, frame)
    far = start + np.array([1.0, 0.0, 0.0]) * (10.0 + 2 * bound)
    with pytest.raises(ConfigurationError, match=r"not reachable by .* leaves it at t = .* m from the path") as info:
        TaskTrajectory(robot, frame, LinePath(start, far, duration=0.4, t0=0.05), None, q0, t_final=0.5)
    worst = float(str(info.value).split("is up to ")[1].split(" m")[0])
    # at the end the path is 10 m beyond any point the frame can reach around the fixed centre of mass
    assert worst >= 10.0
    times, q, deviation = path_deviation(robot, frame, LinePath(start, far, duration=0.4, t0=0.05), None, q0,
                                         t_final=0.5)
    first = int(np.argmax(~(deviation[:, 0] <= IK_TOLERANCE)))
    assert 0 < first and f"t = {times[first]:.4g} s" in str(info.value)
    with pytest.raises(ConfigurationError, match="not reachable"):
        inverse_kinematics(robot, frame, LinePath(start, far, duration=0.4, t0=0.05), None, q0, t_final=0.5)
    near = LinePath(start, start + [0.0, 0.02, 0.02], duration=0.4, t0=0.05)
    trajectory = TaskTrajectory(robot, frame, near, None, q0, t_final=0.5, step=1e-3)
    assert trajectory.deviation["position"] < 1e-2 * IK_TOLERANCE
    # the reported figure is what a controller tracking the reference closely sees on the TRUE plant
    result = simulate(robot, ComputedTorqueController(robot, Lambda=20.0, Kv=20.0 * np.diag(
        robot.generalized_inertia(q0))), trajectory, t_final=0.5, dt=1e-3, q0=q0)
    assert result.meta["ik_deviation"] == trajectory.deviation
    distances = [np.linalg.norm(frame_pose(robot, robot.full_configuration(
        result["q"][k], np.concatenate([result["base_position"][k], result["base_quaternion"][k]])), frame).translation
        - near.sample(result["t"][k])[0]) for k in range(0, 501, 50)]
    assert max(distances) < trajectory.deviation["position"] + 2e-4


def test_an_unreachable_task_path_in_a_file_is_refused_naming_the_table(tmp_path: Path) -> None:
    text = (ROOT / "examples" / "reaction_null_space.toml").read_text()
    text = text.replace("displacement = [0.0, 0.0, 0.15]", "displacement = [3.0, 0.0, 0.0]")
    text = text.replace("duration = 4.0 ", "duration = 0.6 ").replace("duration = 5.0 ", "duration = 0.8 ")
    path = tmp_path / "far.toml"
    path.write_text(text)
    with pytest.raises(ConfigurationError, match=rf"^{path}: task: the task path is not reachable .* m from the path"):
        load_scenario(path)
    path.write_text(text.replace("[task]\n", "[task]\nik_tolerance = -1.0\n"))
    with pytest.raises(ConfigurationError, match=r"task\.ik_tolerance"):
        load_spec(path)
