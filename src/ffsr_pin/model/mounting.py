"""An arm of ``example-robot-data`` mounted on a rigid spacecraft base: the Pinocchio model of
:meth:`ffsr_pin.model.robot.SpaceRobot.from_example_robot`.

The arm's fixed base is attached with Pinocchio's ``appendModel`` to a base body carried by a free
flyer (``root_joint``); the joints to lock, and the mimic joints with the joints they follow, are
removed at their neutral value (:func:`~ffsr_pin.model.urdf_reading.reduce_locked_joints`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidRobotError
from ..validation import check_inertia, check_urdf_file
from .urdf_reading import reduce_locked_joints

#: The base an example-robot-data arm is mounted on by default (:meth:`SpaceRobot.from_example_robot`,
#: a scenario file's ``[robot]`` table, ``ffsr-pin check --example-robot``): mass [kg], principal
#: moments about its centre of mass [kg m^2], edge of the drawn cube [m].
DEFAULT_BASE_MASS = 500.0
DEFAULT_BASE_INERTIA = (100.0, 100.0, 100.0)
DEFAULT_BASE_SIZE = 1.0


def default_mount(base_size: float = DEFAULT_BASE_SIZE) -> pin.SE3:
    """Where an example-robot-data arm's root sits on its base by default (:meth:`SpaceRobot.from_example_robot`,
    a scenario file's ``[robot] mount``): the centre of the top face of the base cube of edge ``base_size``
    [m], ``z = base_size / 2``, axes aligned with the base frame."""
    return pin.SE3(np.eye(3), np.array([0.0, 0.0, base_size / 2]))


#: Substrings of joint names locked by default when mounting an example-robot-data arm.
GRIPPER_JOINT_KEYWORDS = ("finger", "gripper", "hand", "jaw")


@dataclass(frozen=True)
class MountedArm:
    """An example-robot-data arm on a base, ready for :class:`~ffsr_pin.model.robot.SpaceRobot`.

    Attributes:
        model: the free-flyer model (base, then the arm), locked joints removed; named ``<name>_on_base``.
        visuals: its visual geometry (the base's cube and the arm's meshes).
        source: how messages name it, ``"example-robot-data:<name>"``.
        urdf: the arm's URDF file, and ``urdf_root`` its checked root element.
        arguments: the keyword arguments that build it again (``SpaceRobot.from_example_robot(**arguments)``),
            with the base inertia as a ``(3, 3)`` list and the joints actually locked.
    """

    model: pin.Model
    visuals: pin.GeometryModel
    source: str
    urdf: str
    urdf_root: ET.Element
    arguments: dict[str, Any]


def mount_example_robot(name: str, *, base_mass: float, base_inertia: Any, base_size: float,
                        mount: pin.SE3 | None, lock_joints: Sequence[str] | None) -> MountedArm:
    """Mount the example-robot-data arm ``name`` on a base (arguments as
    :meth:`~ffsr_pin.model.robot.SpaceRobot.from_example_robot`'s: ``base_mass`` [kg], ``base_inertia``
    ``(3,)`` principal moments or ``(3, 3)`` [kg m^2], ``base_size`` [m], ``mount`` the arm's root in the
    base frame, default on the top face; ``lock_joints`` default every joint with a
    :data:`GRIPPER_JOINT_KEYWORDS` substring).

    Raises:
        InvalidRobotError: unknown robot, a floating-base robot, invalid base inertia, unknown joint.
    """
    import coal
    import example_robot_data

    inertia = np.asarray(base_inertia, dtype=float)
    inertia = np.diag(inertia) if inertia.shape == (3,) else inertia
    check_inertia(float(base_mass), inertia, what="base")
    try:
        loader = example_robot_data.robots_loader.loader(name)
    except (ValueError, KeyError, ImportError) as error:
        raise InvalidRobotError(
            f"example-robot-data has no robot {name!r} ({error}); "
            f"some names: {', '.join(sorted(example_robot_data.robots_loader.ROBOTS)[:40])}"
        ) from None
    arm = loader.robot
    if arm.model.joints[1].shortname() == "JointModelFreeFlyer":
        raise InvalidRobotError(f"{name!r} is a floating-base robot, not an arm to mount")

    base = pin.Model()
    base.name = f"{name}_on_base"
    joint = base.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    base.appendBodyToJoint(joint, pin.Inertia(float(base_mass), np.zeros(3), inertia), pin.SE3.Identity())
    base_frame = base.addBodyFrame("spacecraft_base", joint, pin.SE3.Identity(), 0)
    base_visuals = pin.GeometryModel()
    box = pin.GeometryObject("base_box", base_frame, joint, pin.SE3.Identity(),
                             coal.Box(base_size, base_size, base_size))
    box.meshColor = np.array([0.75, 0.75, 0.8, 1.0])
    base_visuals.addGeometryObject(box)
    mount = mount if mount is not None else default_mount(base_size)
    try:
        model, visuals = pin.appendModel(base, arm.model, base_visuals, arm.visual_model, base_frame, mount)
    except ValueError as error:
        raise InvalidRobotError(f"cannot mount {name!r} on a base: {error}") from None

    # The arm's URDF: its mimic joints and the links that are unphysical before merging (same rule as from_urdf).
    source = f"example-robot-data:{name}"
    root = check_urdf_file(loader.df_path)
    if lock_joints is None:
        arm_joints = [model.names[j] for j in range(2, model.njoints)]
        lock_joints = [j for j in arm_joints if any(k in j.lower() for k in GRIPPER_JOINT_KEYWORDS)]
    model, visuals, locked = reduce_locked_joints(model, root, lock_joints, source=source, visuals=visuals)
    model.name = base.name
    arguments = {"name": name, "base_mass": base_mass, "base_inertia": inertia.tolist(), "base_size": base_size,
                 "mount": mount, "lock_joints": locked}
    return MountedArm(model, visuals, source, loader.df_path, root, arguments)
