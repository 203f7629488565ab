r"""The ``[task]`` table of a scenario file: a task-space reference instead of ``[trajectory]``.

.. code-block:: toml

    [task]
    frame = "panda_hand_tcp"         # default: SpaceRobot.end_effector_frame
    orientation = "hold"             # "hold": keep the initial orientation (a 6-D pose task);
                                     # "free": position only (3-D task);
                                     # or { axis = [0, 0, 1], angle = 0.5 }: rotate by angle [rad] about
                                     #   a world axis along the path's timing law (geodesic on SO(3))
    ik_step = 0.002                  # [s], step of the IK that gives the joint reference
    ik_gain = 50.0                   # [1/s], its error feedback
    ik_damping = 0.001               # its damped least squares
    ik_tolerance = 0.01              # [m], farthest the IK's frame may stay from the path (else refused)
    ik_angular_tolerance = 0.05      # [rad], largest orientation error of a pose task's IK (else refused)

    [task.path]                      # relative to the frame's initial position
    kind = "circle"                  # "line" or "circle"
    duration = 6.0                   # [s], quintic timing law
    t0 = 0.5                         # [s], start time
    # line:   displacement = [dx, dy, dz] [m]
    # circle: radius [m], axis (normal), start_direction (centre -> initial position), angle [rad] (2 pi)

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
    IK_ANGULAR_TOLERANCE,
    IK_TOLERANCE,
    CartesianPath,
    CirclePath,
    LinePath,
    SlerpOrientation,
    TaskTrajectory,
)
from ...exceptions import FfsrPinError
from ...model.robot import SpaceRobot
from .values import _array, _Context, _number, _string, _table, _type_name

PATH_KINDS = ("line", "circle")
_TASK_KEYS = ("frame", "orientation", "path", "ik_step", "ik_gain", "ik_damping", "ik_tolerance",
              "ik_angular_tolerance")
_PATH_KEYS = {"line": ("kind", "duration", "t0", "displacement"),
              "circle": ("kind", "duration", "t0", "radius", "axis", "start_direction", "angle")}


def _vector3(table: Mapping[str, Any], key: str, path: str, ctx: _Context, default: Any = None) -> list[float]:
    value = table.get(key, default)
    if value is None:
        raise ctx.error(path, "missing (required)")
    array = _array(value, path, ctx)
    if array.shape != (3,):
        raise ctx.error(path, f"expected 3 numbers, got {array.size}")
    if key in ("axis", "start_direction") and not np.linalg.norm(array) > 0:
        raise ctx.error(path, "must be a nonzero vector")
    return [float(x) for x in array]


def task_spec(value: Any, ctx: _Context) -> dict[str, Any]:
    """Validate a ``[task]`` table and fill in its defaults (idempotent)."""
    table = _table(value, "task", ctx, _TASK_KEYS)
    out: dict[str, Any] = {"frame": _string(table, "frame", "task.frame", ctx, None)}
    orientation = table.get("orientation", "hold")
    if isinstance(orientation, str):
        if orientation not in ("hold", "free"):
            raise ctx.error("task.orientation", f"{orientation!r} is not one of hold, free (or a table)")
        out["orientation"] = orientation
    elif isinstance(orientation, Mapping):
        rotation = _table(orientation, "task.orientation", ctx, ("axis", "angle"))
        out["orientation"] = {"axis": _vector3(rotation, "axis", "task.orientation.axis", ctx),
                              "angle": _number(rotation, "angle", "task.orientation.angle", ctx)}
    else:
        raise ctx.error("task.orientation", f"expected a string or a table, got {_type_name(orientation)}")
    out["ik_step"] = _number(table, "ik_step", "task.ik_step", ctx, 2e-3, positive=True)
    out["ik_gain"] = _number(table, "ik_gain", "task.ik_gain", ctx, 50.0, nonnegative=True)
    out["ik_damping"] = _number(table, "ik_damping", "task.ik_damping", ctx, 1e-3, nonnegative=True)
    out["ik_tolerance"] = _number(table, "ik_tolerance", "task.ik_tolerance", ctx, IK_TOLERANCE, positive=True)
    out["ik_angular_tolerance"] = _number(table, "ik_angular_tolerance", "task.ik_angular_tolerance", ctx,
                                          IK_ANGULAR_TOLERANCE, positive=True)
    if "path" not in table:
        raise ctx.error("task.path", "missing [task.path] table (required)")
    raw_path = table["path"]
    if not isinstance(raw_path, Mapping):
        raise ctx.error("task.path", f"expected a table, got {_type_name(raw_path)}")
    kind = _string(raw_path, "kind", "task.path.kind", ctx, choices=PATH_KINDS)
    path_table = _table(raw_path, "task.path", ctx, _PATH_KEYS[kind])
    path: dict[str, Any] = {"kind": kind,
                            "duration": _number(path_table, "duration", "task.path.duration", ctx, positive=True),
                            "t0": _number(path_table, "t0", "task.path.t0", ctx, 0.0, nonnegative=True)}
    if kind == "line":
        path["displacement"] = _vector3(path_table, "displacement", "task.path.displacement", ctx)
    else:
        path["radius"] = _number(path_table, "radius", "task.path.radius", ctx, positive=True)
        path["axis"] = _vector3(path_table, "axis", "task.path.axis", ctx)
        path["start_direction"] = _vector3(path_table, "start_direction", "task.path.start_direction", ctx)
        axis, direction = np.array(path["axis"]), np.array(path["start_direction"])
        if np.linalg.norm(np.cross(axis, direction)) < 1e-9 * np.linalg.norm(axis) * np.linalg.norm(direction):
            raise ctx.error("task.path.start_direction", "is parallel to the axis")
        path["angle"] = _number(path_table, "angle", "task.path.angle", ctx, 2 * math.pi)
    out["path"] = path
    return out


def task_trajectory(spec: Mapping[str, Any], robot: SpaceRobot, q0: np.ndarray, t_final: float,
                    ctx: _Context) -> TaskTrajectory:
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
