"""Building SpaceRobots, and refusing bad input with errors that name the problem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ffsr_pin
from ffsr_pin import (
    FfsrPinError,
    InvalidRobotError,
    NonFiniteError,
    ShapeError,
    SpaceRobot,
    UnknownFrameError,
)
from urdf_factory import inertial_xml

BASE = f'<link name="base">{inertial_xml(100.0, np.zeros(3), np.eye(3) * 10)}</link>'


def urdf(tmp_path: Path, body: str, *, name: str = "r.urdf") -> Path:
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?><robot name="r">{body}</robot>')
    return path


def joint(name: str, parent: str, child: str, kind: str = "revolute") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>'
            f'<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')


def link(name: str, mass: float, ixx: float = 1.0, iyy: float = 1.0, izz: float = 1.0) -> str:
    return (f'<link name="{name}"><inertial><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>')


def test_two_link_robot_matches_the_paper() -> None:
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    assert robot.n == 2 and robot.nq_joints == 2
    assert robot.model.nq == 9 and robot.model.nv == 8
    np.testing.assert_array_equal(robot.model.gravity.linear, 0.0)
    masses = [robot.model.inertias[j].mass for j in range(1, 4)]
    assert masses == [300.0, 10.0, 12.0]
    assert robot.model.inertias[1].inertia[2, 2] == 70.0
    assert robot.model.inertias[2].lever[0] == 0.6 and robot.model.inertias[3].lever[0] == 0.4
    assert robot.model.jointPlacements[2].translation[0] == 0.5  # b0
    assert robot.model.jointPlacements[3].translation[0] == pytest.approx(1.1)  # a1 + b1
    ee = robot.model.frames[robot.frame_id("end_effector")]
    assert ee.placement.translation[0] == pytest.approx(1.0)  # a2 + b2
    assert len(robot.visual_model.geometryObjects) == 3


def test_nominal_two_link_has_the_paper_estimates() -> None:
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_NOMINAL_URDF)
    assert [robot.model.inertias[j].mass for j in range(1, 4)] == [280.0, 8.0, 15.0]
    assert robot.model.inertias[2].lever[0] == 0.5 and robot.model.inertias[3].lever[0] == 0.3
    assert robot.model.jointPlacements[3].translation[0] == pytest.approx(0.95)


def test_joint_types_and_branches(robot_files: dict[str, Path]) -> None:
    robot = SpaceRobot.from_urdf(robot_files["dual_arm"])
    kinds = [robot.model.joints[j].shortname() for j in range(2, robot.model.njoints)]
    assert "JointModelRUBZ" not in kinds  # tilted axes are generic
    assert any("Unbounded" in k for k in kinds) and any("Prismatic" in k for k in kinds)
    assert robot.n == 6 and robot.nq_joints == 8  # two continuous joints have nq = 2
    assert "camera" in robot.frame_names  # massless frame link on a fixed joint is legal


def test_example_robot_mount_locks_fingers() -> None:
    robot = SpaceRobot.from_example_robot("panda", base_mass=400.0, base_inertia=(60.0, 70.0, 80.0))
    assert robot.n == 7
    assert not any("finger" in j for j in robot.joint_names)
    assert robot.total_mass > 400.0
    assert len(robot.visual_model.geometryObjects) > 1


def test_example_robot_bad_arguments() -> None:
    with pytest.raises(InvalidRobotError, match="no robot 'no_such_arm'"):
        SpaceRobot.from_example_robot("no_such_arm")
    with pytest.raises(InvalidRobotError, match="unknown joint"):
        SpaceRobot.from_example_robot("ur5", lock_joints=["nope"])
    with pytest.raises(InvalidRobotError, match="base"):
        SpaceRobot.from_example_robot("ur5", base_mass=-1.0)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InvalidRobotError, match="no such file"):
        SpaceRobot.from_urdf(tmp_path / "nothing.urdf")


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.urdf"
    path.write_text("  \n")
    with pytest.raises(InvalidRobotError, match="empty"):
        SpaceRobot.from_urdf(path)


def test_malformed_xml(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(InvalidRobotError, match="malformed XML"):
        SpaceRobot.from_urdf(path)


def test_not_a_urdf(tmp_path: Path) -> None:
    path = tmp_path / "scene.xml"
    path.write_text("<mujoco><worldbody/></mujoco>")
    with pytest.raises(InvalidRobotError, match="not a URDF"):
        SpaceRobot.from_urdf(path)


def test_moving_body_without_inertial(tmp_path: Path) -> None:
    path = urdf(tmp_path, BASE + joint("j1", "base", "ghost") + '<link name="ghost"/>')
    with pytest.raises(InvalidRobotError, match="'ghost'") as info:
        SpaceRobot.from_urdf(path)
    assert info.value.item == "ghost"


def test_massless_link_merged_into_massive_body_is_legal(tmp_path: Path) -> None:
    body = (BASE + joint("j1", "base", "hub") + '<link name="hub"/>'
            + joint("fix", "hub", "weight", kind="fixed") + link("weight", 2.0))
    robot = SpaceRobot.from_urdf(urdf(tmp_path, body))
    assert robot.n == 1 and robot.model.inertias[2].mass == 2.0


@pytest.mark.parametrize("mass", [0.0, -3.0])
def test_zero_or_negative_mass(tmp_path: Path, mass: float) -> None:
    path = urdf(tmp_path, BASE + joint("j1", "base", "arm") + link("arm", mass))
    with pytest.raises(InvalidRobotError, match="'arm'.*mass"):
        SpaceRobot.from_urdf(path)


def test_inertia_violating_triangle_inequality(tmp_path: Path) -> None:
    path = urdf(tmp_path, BASE + joint("j1", "base", "arm") + link("arm", 1.0, 0.1, 0.1, 1.0))
    with pytest.raises(InvalidRobotError, match="'arm'.*triangle"):
        SpaceRobot.from_urdf(path)


def test_inertia_not_positive_definite(tmp_path: Path) -> None:
    path = urdf(tmp_path, BASE + joint("j1", "base", "arm") + link("arm", 1.0, 1.0, 1.0, -0.5))
    with pytest.raises(InvalidRobotError, match="'arm'.*positive definite"):
        SpaceRobot.from_urdf(path)


def test_non_numeric_inertia(tmp_path: Path) -> None:
    bad = link("arm", 1.0).replace('ixx="1.0"', 'ixx="heavy"')
    with pytest.raises(InvalidRobotError, match="'arm'.*ixx"):
        SpaceRobot.from_urdf(urdf(tmp_path, BASE + joint("j1", "base", "arm") + bad))


def test_singular_base_inertia(tmp_path: Path) -> None:
    # every body is valid on its own, but the whole system has (numerically) no rotational inertia
    body = link("base", 1.0, 1e-14, 1e-14, 1e-14) + joint("j1", "base", "arm") + link("arm", 1.0, 1e-14, 1e-14, 1e-14)
    body = body.replace('<origin xyz="0.5 0 0"/>', '<origin xyz="0 0 0"/>')
    with pytest.raises(InvalidRobotError, match="H_b is singular"):
        SpaceRobot.from_urdf(urdf(tmp_path, body))


def test_robot_without_manipulator(tmp_path: Path) -> None:
    with pytest.raises(InvalidRobotError, match="no manipulator joint"):
        SpaceRobot.from_urdf(urdf(tmp_path, BASE))


@pytest.fixture(scope="module")
def two_link() -> SpaceRobot:
    return SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)


@pytest.mark.parametrize("method, args", [
    ("generalized_inertia", ([0.1],)),
    ("reduced_coriolis", ([0.1, 0.2], [1.0])),
    ("reduced_forward_dynamics", ([0.1, 0.2], [1.0, 2.0], [1.0, 2.0, 3.0])),
    ("base_twist", ([0.1, 0.2], np.zeros((2, 2)))),
])
def test_wrong_sizes_name_the_argument(two_link: SpaceRobot, method: str, args: tuple) -> None:
    with pytest.raises(ShapeError, match="argument '(q|dq|tau)'"):
        getattr(two_link, method)(*args)


@pytest.mark.parametrize("argument", ["q", "dq", "tau"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_names_the_argument(two_link: SpaceRobot, argument: str, bad: float) -> None:
    values = {"q": np.zeros(2), "dq": np.zeros(2), "tau": np.zeros(2)}
    values[argument][1] = bad
    with pytest.raises(NonFiniteError, match=f"'{argument}'.*index 1"):
        two_link.reduced_forward_dynamics(values["q"], values["dq"], values["tau"])


def test_unknown_frame_lists_valid_names(two_link: SpaceRobot) -> None:
    with pytest.raises(UnknownFrameError, match="'gripper'.*end_effector") as info:
        two_link.generalized_jacobian(np.zeros(2), "gripper")
    assert "link2" in info.value.valid
    assert isinstance(info.value, FfsrPinError)


def test_every_error_is_an_ffsr_pin_error() -> None:
    for error in (InvalidRobotError, UnknownFrameError, ShapeError, NonFiniteError,
                  ffsr_pin.ConfigurationError, ffsr_pin.SimulationDiverged):
        assert issubclass(error, FfsrPinError)
