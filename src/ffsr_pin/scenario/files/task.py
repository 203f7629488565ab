r"""The ``[task]`` table of a scenario file: a task-space reference instead of ``[trajectory]``.

Declared in :data:`TASK` (with :data:`PATH` and :data:`ROTATION`; :mod:`ffsr_pin.scenario.files.schema`,
listed in ``docs/cli.md``), the IK defaults read from :func:`~ffsr_pin.control.task_space.paths.inverse_kinematics`:

.. code-block:: toml

    [task]
    frame = "panda_hand_tcp"         # default: SpaceRobot.end_effector_frame
    orientation = "hold"             # "hold" (6-D pose task), "free" (3-D) or { axis = [0, 0, 1], angle = 0.5 }

    [task.path]                      # relative to the frame's initial position
    kind = "circle"                  # "line" (displacement) or "circle" (radius, axis, start_direction, angle)
    duration = 6.0                   # [s], quintic timing law

The initial pose is the frame's at ``[initial].q`` with the base at the origin (what
``ffsr-pin simulate`` starts from). The parsing follows :mod:`ffsr_pin.scenario.files.reader` (``FILE: KEY: problem``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ...control.task_space.paths import (
    CartesianPath,
    CirclePath,
    LinePath,
    SlerpOrientation,
    TaskTrajectory,
    inverse_kinematics,
)
from ...exceptions import FfsrPinError
from ...model.robot import SpaceRobot
from .schema import REQUIRED, Key, Table, default_of, read_table
from .values import Context

PATH_KINDS = ("line", "circle")
_IK = inverse_kinematics


def _not_parallel(out: dict[str, Any], path: str, ctx: Context) -> None:
    if out["kind"] == "circle":
        axis, direction = np.array(out["axis"]), np.array(out["start_direction"])
        if np.linalg.norm(np.cross(axis, direction)) < 1e-9 * np.linalg.norm(axis) * np.linalg.norm(direction):
            raise ctx.error(f"{path}.start_direction", "is parallel to the axis")


def _vector(name: str, doc: str, kinds: tuple[str, ...], **options: Any) -> Key:
    return Key(name, "array", REQUIRED, "m" if name == "displacement" else "", doc, shapes=((3,),), kinds=kinds,
               **options)


PATH = Table("task.path", (
    Key("kind", "string", doc="the path, relative to the frame's initial position", choices=PATH_KINDS,
        example="circle"),
    Key("duration", "number", unit="s", doc="quintic timing law", sign="positive", example=6.0),
    Key("t0", "number", 0.0, "s", "start time", sign="nonnegative"),
    _vector("displacement", "[dx, dy, dz]", ("line",)),
    Key("radius", "number", unit="m", doc="", sign="positive", kinds=("circle",), example=0.1),
    _vector("axis", "the circle's normal", ("circle",), sign="nonzero", example=[0.0, 0.0, 1.0]),
    _vector("start_direction", "centre -> initial position", ("circle",), sign="nonzero",
            example=[1.0, 0.0, 0.0]),
    Key("angle", "number", 2 * math.pi, "rad", "swept", kinds=("circle",)),
), "relative to the frame's initial position", (_not_parallel,))

ROTATION = Table("task.orientation", (
    Key("axis", "array", unit="", doc="a world axis", shapes=((3,),), sign="nonzero", example=[0.0, 0.0, 1.0]),
    Key("angle", "number", unit="rad", doc="rotated by along the path's timing law (geodesic on SO(3))",
        example=0.5),
), "instead of \"hold\" / \"free\": a rotation about a world axis")

def task_trajectory(spec: Mapping[str, Any], robot: SpaceRobot, q0: np.ndarray, t_final: float,
                    ctx: Context) -> TaskTrajectory:
    """The :class:`~ffsr_pin.control.task_space.paths.TaskTrajectory` of a validated ``[task]`` table."""
    frame = spec["frame"] or robot.end_effector_frame
    try:
        frame_id = robot.frame_id(frame)
    except FfsrPinError as error:
        raise ctx.error("task.frame", str(error)) from None
    pin.framesForwardKinematics(robot.model, robot.data, robot.full_configuration(q0))
    start = robot.data.oMf[frame_id]
    p0, R0 = start.translation.copy(), start.rotation.copy()
    path_spec = spec["path"]
    duration, t0 = path_spec["duration"], path_spec["t0"]
    position: CartesianPath
    if path_spec["kind"] == "line":
        position = LinePath(p0, p0 + np.array(path_spec["displacement"]), duration, t0)
    else:
        position = CirclePath.through(p0, path_spec["radius"], path_spec["axis"], path_spec["start_direction"],
                                      duration, angle=path_spec["angle"], t0=t0)
    orientation_spec = spec["orientation"]
    orientation: SlerpOrientation | None
    if orientation_spec == "free":
        orientation = None
    elif orientation_spec == "hold":
        orientation = SlerpOrientation(R0, R0, duration, t0)
    else:
        axis = np.array(orientation_spec["axis"]) / np.linalg.norm(orientation_spec["axis"])
        goal = pin.exp3(orientation_spec["angle"] * axis) @ R0  # a rotation about a world axis
        orientation = SlerpOrientation(R0, goal, duration, t0)
    try:
        return TaskTrajectory(robot, frame, position, orientation, q0, t_final=t_final, step=spec["ik_step"],
                              gain=spec["ik_gain"], damping=spec["ik_damping"], tolerance=spec["ik_tolerance"],
                              angular_tolerance=spec["ik_angular_tolerance"])
    except FfsrPinError as error:
        raise ctx.error("task", str(error)) from None


TASK = Table("task", (
    Key("frame", "string", None, doc="default: SpaceRobot.end_effector_frame", example="panda_hand_tcp"),
    Key("orientation", "table", "hold", doc="\"hold\": the initial orientation (6-D pose task); \"free\": "
        "position only (3-D)", words=("hold", "free"), table=ROTATION, example="hold"),
    Key("ik_step", "number", default_of(_IK, "step"), "s", "step of the IK that gives the joint reference",
        sign="positive"),
    Key("ik_gain", "number", default_of(_IK, "gain"), "1/s", "its error feedback", sign="nonnegative"),
    Key("ik_damping", "number", default_of(_IK, "damping"), doc="its damped least squares", sign="nonnegative"),
    Key("ik_tolerance", "number", default_of(_IK, "tolerance"), "m",
        "farthest the IK's frame may stay from the path (else refused)", sign="positive"),
    Key("ik_angular_tolerance", "number", default_of(_IK, "angular_tolerance"), "rad",
        "largest orientation error of a pose task's IK (else refused)", sign="positive"),
    Key("path", "table", table=PATH, missing="missing [task.path] table (required)"),
), "instead of [trajectory]: a task-space reference", builder=task_trajectory)


def task_spec(value: Any, ctx: Context) -> dict[str, Any]:
    """Validate a ``[task]`` table and fill in its defaults (idempotent)."""
    return read_table(TASK, value, "task", ctx)
