"""One convention for ``q`` (joint coordinates ``(n,)``), one rule for unit-norm blocks, one end-effector rule.

Kinova (example-robot-data) has continuous joints: Pinocchio's configuration has
``nq_m = 9`` entries for ``n = 6`` degrees of freedom, so every place that
confuses the two fails here. References are built independently: the full
configuration from ``(cos, sin)`` written by hand, ``pin.crba`` and the
reduction on it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ffsr_pin import SpaceRobot, metrics, reduction, scenarios
from ffsr_pin.control.base import tracking_errors
from ffsr_pin.dynamics.configuration import UNIT_NORM_TOLERANCE
from ffsr_pin.exceptions import ConfigurationError, ShapeError
from urdf_factory import dual_arm_urdf

PRESETS = ("pd", "computed_torque", "paper", "robust", "nn_nominal")


@pytest.fixture(scope="module")
def kinova() -> SpaceRobot:
    return SpaceRobot.from_example_robot("kinova")


def configuration_by_hand(robot: SpaceRobot, q: np.ndarray, pose: np.ndarray | None = None) -> np.ndarray:
    """Pinocchio's configuration of joint coordinates, written joint by joint (cos, sin for continuous)."""
    model = robot.model
    q_full = np.zeros(model.nq)
    q_full[:7] = [0, 0, 0, 0, 0, 0, 1] if pose is None else pose
    for j in range(2, model.njoints):
        joint = model.joints[j]
        angle = q[joint.idx_v - 6]
        if joint.nq == 2:  # continuous: (cos, sin)
            q_full[joint.idx_q:joint.idx_q + 2] = math.cos(angle), math.sin(angle)
        else:
            q_full[joint.idx_q] = angle
    return q_full


def test_kinova_has_continuous_joints(kinova: SpaceRobot) -> None:
    assert kinova.nq_joints > kinova.n == 6


def test_reduction_takes_joint_coordinates(kinova: SpaceRobot) -> None:
    rng = np.random.default_rng(3)
    for _ in range(3):
        q, dq = rng.uniform(-3, 3, kinova.n), rng.standard_normal(kinova.n)
        q_full = configuration_by_hand(kinova, q)
        np.testing.assert_allclose(kinova.full_configuration(q), q_full, atol=1e-15)
        M_ref, C_ref = reduction.generalized_inertia_and_coriolis(kinova.model, kinova.data, q_full, dq)
        M, C = kinova.generalized_inertia_and_coriolis(q, dq)  # the kernel, when built
        np.testing.assert_allclose(M, M_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(C, C_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(kinova.generalized_inertia(q), M_ref, rtol=1e-12, atol=1e-14)
        J_ref = reduction.generalized_jacobian(kinova.model, kinova.data, q_full, kinova.frame_id(
            kinova.end_effector_frame), pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(kinova.generalized_jacobian(q, kinova.end_effector_frame), J_ref, atol=1e-14)


def test_a_pinocchio_configuration_is_refused_with_the_convention(kinova: SpaceRobot) -> None:
    q_full = configuration_by_hand(kinova, np.full(kinova.n, 0.2))
    with pytest.raises(ShapeError, match="joint coordinates"):
        kinova.generalized_inertia(q_full[7:])
    np.testing.assert_allclose(kinova.joint_coordinates(q_full), np.full(kinova.n, 0.2), atol=1e-15)


def test_joint_coordinates_unwrap_continuous_angles(kinova: SpaceRobot) -> None:
    q = np.array([3.0, 0.1, 0.2, -3.0, 0.4, 2.5])
    q_full = configuration_by_hand(kinova, q + np.array([0.5, 0, 0, -0.5, 0, 1.0]))
    continuous = [kinova.model.joints[j].nq == 2 for j in range(2, kinova.model.njoints)]
    wrapped = kinova.joint_coordinates(q_full)
    assert np.all(np.abs(wrapped) <= np.pi)
    unwrapped = kinova.joint_coordinates(q_full, near=q)
    expected = q + np.array([0.5, 0, 0, -0.5, 0, 1.0])
    np.testing.assert_allclose(unwrapped[continuous], expected[continuous], atol=1e-12)


def test_nominal_feedforward_on_continuous_joints(kinova: SpaceRobot) -> None:
    """``computed_torque`` = M*_nom qddot_r + C*_nom qdot_r + Kv s, references by hand."""
    scenario = scenarios.arm_on_base("kinova", t_final=0.1)
    controller = scenario.controller("computed_torque")
    rng = np.random.default_rng(5)
    q, dq = rng.uniform(-3, 3, kinova.n), rng.standard_normal(kinova.n)
    ref = scenario.trajectory.sample(0.05)
    e, de, s, dq_r, ddq_r = tracking_errors(q, dq, ref, controller.Lambda)
    nominal = scenario.nominal
    M, C = reduction.generalized_inertia_and_coriolis(nominal.model, nominal.data,
                                                      configuration_by_hand(nominal, q), dq)
    tau = controller.compute(0.05, q, dq, ref)
    np.testing.assert_allclose(tau, M @ ddq_r + C @ dq_r + controller.Kv @ s, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_runs_on_a_robot_with_continuous_joints(preset: str) -> None:
    # 10 kHz: the paper's unsafeguarded law is not sampled-data stable at 1 kHz on Kinova's
    # 1e-4 kg m^2 wrist (the paper's gains, unscaled); the convention is what is tested here.
    scenario = scenarios.arm_on_base("kinova", t_final=0.3, dt=1e-4)
    result = scenario.run(preset)
    error = np.abs(result["q"] - result["q_ref"]).max()
    assert error < 0.05, f"{preset}: max |e| = {error:.3g} rad"
    assert result["q"].shape == (result["t"].size, 6)


def test_desired_torque_on_continuous_joints(kinova: SpaceRobot) -> None:
    scenario = scenarios.arm_on_base("kinova", t_final=0.1)
    times = np.linspace(0.0, 0.1, 3)
    tau = metrics.desired_torque(scenario.robot, scenario.trajectory, times)
    for k, t in enumerate(times):
        ref = scenario.trajectory.sample(float(t))
        q_full = configuration_by_hand(scenario.robot, ref.q)
        M, C = reduction.generalized_inertia_and_coriolis(scenario.robot.model, scenario.robot.data, q_full, ref.dq)
        np.testing.assert_allclose(tau[k], M @ ref.ddq + C @ ref.dq, rtol=1e-10, atol=1e-12)


def test_simulation_unwraps_a_continuous_joint_past_pi(kinova: SpaceRobot) -> None:
    """Start a continuous joint at 3.1 rad moving at +2 rad/s: its recorded coordinate passes pi smoothly."""
    from ffsr_pin import simulate
    from ffsr_pin.control.base import Controller
    from ffsr_pin.trajectories import SumOfSines

    class Zero(Controller):
        def compute(self, t, q, dq, ref):  # type: ignore[no-untyped-def]
            return np.zeros(self.n)

    continuous = [j - 2 for j in range(2, kinova.model.njoints) if kinova.model.joints[j].nq == 2]
    q0, dq0 = np.zeros(kinova.n), np.zeros(kinova.n)
    q0[continuous[0]], dq0[continuous[0]] = 3.1, 2.0
    trajectory = SumOfSines(np.zeros((kinova.n, 1)), np.ones((kinova.n, 1)), offset=q0)
    result = simulate(kinova, Zero(kinova.n), trajectory, t_final=0.2, dt=1e-3, q0=q0, dq0=dq0)
    angle = result["q"][:, continuous[0]]
    assert angle[-1] > np.pi + 0.2  # passed pi, not wrapped to -pi
    assert np.abs(np.diff(angle)).max() < 0.01  # no 2 pi jump
    # the recorded rate integrates to the recorded angle (trapezoid, 1e-3 s steps)
    integrated = angle[0] + np.concatenate([[0.0], np.cumsum(0.5 * (result["dq"][1:, continuous[0]]
                                                                       + result["dq"][:-1, continuous[0]]) * 1e-3)])
    np.testing.assert_allclose(angle, integrated, atol=1e-6)


# ----------------------------------------------------------------------------- unit-norm blocks
def test_momentum_and_com_normalize_a_nearly_unit_quaternion(kinova: SpaceRobot) -> None:
    rng = np.random.default_rng(2)
    quat = rng.standard_normal(4)
    quat /= np.linalg.norm(quat)
    pose = np.concatenate([rng.standard_normal(3), quat])
    q = rng.uniform(-2, 2, kinova.n)
    q_full = configuration_by_hand(kinova, q, pose)
    v = rng.standard_normal(kinova.model.nv)
    h, c = kinova.momentum(q_full, v), kinova.center_of_mass(q_full)
    nudged = q_full.copy()
    nudged[3:7] *= 1.0 + 0.5 * UNIT_NORM_TOLERANCE
    np.testing.assert_allclose(kinova.momentum(nudged, v), h, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(kinova.center_of_mass(nudged), c, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("method", ["momentum", "center_of_mass", "joint_coordinates"])
def test_a_scaled_quaternion_or_cos_sin_pair_is_refused(kinova: SpaceRobot, method: str) -> None:
    q_full = configuration_by_hand(kinova, np.full(kinova.n, 0.3))
    v = np.zeros(kinova.model.nv)
    args = {"momentum": lambda x: (x, v), "center_of_mass": lambda x: (x,), "joint_coordinates": lambda x: (x,)}
    bad_base = q_full.copy()
    bad_base[3:7] *= 2.0
    with pytest.raises(ConfigurationError, match="base pose"):
        getattr(kinova, method)(*args[method](bad_base))
    joint = next(j for j in range(2, kinova.model.njoints) if kinova.model.joints[j].nq == 2)
    bad_pair = q_full.copy()
    idx = kinova.model.joints[joint].idx_q
    bad_pair[idx:idx + 2] *= 2.0
    with pytest.raises(ConfigurationError, match=kinova.model.names[joint]):
        getattr(kinova, method)(*args[method](bad_pair))
    bad_pair[idx:idx + 2] = 0.0
    with pytest.raises(ConfigurationError, match=kinova.model.names[joint]):
        getattr(kinova, method)(*args[method](bad_pair))


def test_base_pose_argument_follows_the_same_rule(kinova: SpaceRobot) -> None:
    q = np.zeros(kinova.n)
    pose = np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0 + 0.5 * UNIT_NORM_TOLERANCE])
    np.testing.assert_allclose(kinova.full_configuration(q, pose)[3:7], [0, 0, 0, 1], atol=1e-15)
    pose[6] = 1.5  # formerly normalized without a word
    with pytest.raises(ConfigurationError, match="base_pose"):
        kinova.full_configuration(q, pose)
    with pytest.raises(ConfigurationError, match="base_pose"):
        kinova.base_twist(q, q, base_pose=pose)


# ----------------------------------------------------------------------------- end-effector frame
def test_end_effector_is_the_tip_of_the_longest_chain(tmp_path: Path) -> None:
    robot = SpaceRobot.from_urdf(write(tmp_path, dual_arm_urdf()))
    frame = robot.end_effector_frame
    model = robot.model
    joint = model.frames[robot.frame_id(frame)].parentJoint
    depth = {0: -1}
    for j in range(1, model.njoints):
        depth[j] = depth[model.parents[j]] + 1
    assert depth[joint] == max(depth.values())


@pytest.mark.parametrize(("path", "not_expected"), [
    ("tiago_description/robots/tiago.urdf", "wheel"),
    ("baxter_description/urdf/baxter.urdf", "screen"),
])
def test_end_effector_rule_ignores_substring_matches(path: str, not_expected: str) -> None:
    import example_robot_data

    urdf = Path(example_robot_data.getModelPath(path)) / path
    robot = SpaceRobot.from_urdf(urdf, validate=False)
    assert not_expected not in robot.end_effector_frame


@pytest.mark.parametrize("name", ["ur5", "panda", "kinova"])
def test_check_and_playback_agree_on_the_end_effector(name: str) -> None:
    from ffsr_pin import check, viz

    robot = SpaceRobot.from_example_robot(name)
    assert check.default_frame(robot) == robot.end_effector_frame
    assert viz.default_end_effector_frames(robot) == [robot.end_effector_frame]


def write(folder: Path, text: str) -> Path:
    path = folder / "robot.urdf"
    path.write_text(text)
    return path


def test_an_arm_on_base_from_a_robot_is_the_named_arms_scenario() -> None:
    """``arm_on_base(name, robot=robot)`` (e.g. a chain of the benchmarks) builds what ``arm_on_base(name)`` builds
    for that robot."""
    named = scenarios.arm_on_base("kinova", t_final=0.1)
    robot = SpaceRobot.from_example_robot("kinova", base_mass=scenarios.DEFAULT_BASE_MASS)
    given = scenarios.arm_on_base("kinova", robot=robot, t_final=0.1)
    assert given.robot is robot and given.name == named.name
    for t in (0.0, 0.05):
        np.testing.assert_array_equal(given.trajectory.sample(t).q, named.trajectory.sample(t).q)
    np.testing.assert_array_equal(given.gains["Kd"], named.gains["Kd"])
    np.testing.assert_array_equal(given.q0, named.q0)
