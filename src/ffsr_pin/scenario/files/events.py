r"""The ``[target]`` table and the ``[[event]]`` tables of a scenario file (:mod:`ffsr_pin.scenario.files.reader`).

.. code-block:: toml

    [target]                           # optional: a free-floating rigid body (ffsr_pin.sim.target)
    mass = 20.0                        # [kg]; with inertia [kg m^2] about the centre of mass:
    inertia = [0.5, 0.6, 0.7]          #   (3,) principal moments or (3, 3), in the target frame
    # box = [0.4, 0.4, 0.4]            # or the sides [m] of a uniform box (instead of inertia)
    # urdf = "satellite.urdf"          # or a URDF without moving joints (instead of mass/inertia)
    com = [0.0, 0.0, 0.0]              # [m] centre of mass in the target frame (not with urdf)
    position = [2.3, 0.3, 0.0]         # [m] world position of the target frame
    rpy = [0.0, 0.0, 0.0]              # [rad] its orientation (roll, pitch, yaw)
    linear_velocity = [-0.05, 0.0, 0.0]  # [m/s] of the target frame origin, world axes
    angular_velocity = [0.0, 0.0, 0.5]   # [rad/s] world axes
    grasp_point = [0.0, 0.0, 0.0]      # [m] in the target frame: what 'distance' measures to
    name = "target"

    [[event]]                          # events, armed in the order written (ffsr_pin.sim.events)
    kind = "capture"                   # "capture", "release", "payload" or "switch"
    frame = "end_effector"             # capture: the grasp frame (default: the end effector)
    # reach = 0.5                      # capture: the grasp point must be within this [m] of the frame's
                                       #   origin when it fires (default events.DEFAULT_CAPTURE_REACH)
    distance = 0.05                    # trigger: 'distance_frame' (default: 'frame', else the end
    # distance_frame = "end_effector"  #   effector) within this distance [m] of the grasp point;
    # time = 2.0                       #   or a time [s] (exactly one of time / distance)

    [[event]]
    kind = "payload"                   # payload: mass [kg], com (3,) [m], inertia [kg m^2] in 'frame'
    frame = "link2"
    mass = 2.0
    inertia = [0.01, 0.01, 0.01]
    # remove = true                    # take the payload away instead
    time = 6.0

    [[event]]
    kind = "switch"                    # a new reference from this event on: a [trajectory] table,
    time = 8.0                         #   and/or the preset rebuilt with other shared gains
    trajectory = { kind = "quintic", goal = [0.0, 0.0], duration = 1.5, t0 = 8.0 }
    gains = { Kp = 40.0, Kd = 20.0 }   #   (a fresh controller: adaptive estimates start again)

Every key is checked (unknown keys, types, signs, exactly one trigger); the frames and dimensions are
checked against the robot when the scenario is built, naming ``event[i].KEY``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ...exceptions import FfsrPinError, UnknownFrameError
from ...model.robot import SpaceRobot
from ...sim.events import DEFAULT_CAPTURE_REACH, Capture, Event, PayloadChange, Release, Switch, TargetWithin
from ...sim.target import Target
from ...trajectories import Trajectory
from ...validation import inertia_problem
from .values import _array, _Context, _number, _plain, _string, _table, _type_name

EVENT_KINDS = ("capture", "release", "payload", "switch")
_TRIGGER_KEYS = ("time", "distance", "distance_frame")
_EVENT_KEYS: dict[str, tuple[str, ...]] = {
    "capture": ("kind", "frame", "reach", *_TRIGGER_KEYS),
    "release": ("kind", *_TRIGGER_KEYS),
    "payload": ("kind", "frame", "mass", "com", "inertia", "remove", *_TRIGGER_KEYS),
    "switch": ("kind", "trajectory", "gains", *_TRIGGER_KEYS),
}
_TARGET_KEYS = ("mass", "inertia", "box", "urdf", "com", "position", "rpy", "linear_velocity", "angular_velocity",
                "grasp_point", "name")


def _vector3(table: Mapping[str, Any], key: str, path: str, ctx: _Context, default: Any) -> list[float]:
    array = _array(table.get(key, default), path, ctx)
    if array.shape != (3,):
        raise ctx.error(path, f"expected 3 numbers, got {array.size}")
    return array.tolist()


def _inertia3(value: Any, path: str, ctx: _Context) -> list[Any]:
    array = _array(value, path, ctx, ndim=(1, 2))
    if array.shape not in ((3,), (3, 3)):
        raise ctx.error(path, f"expected 3 principal moments or a 3x3 matrix, got shape {array.shape}")
    return array.tolist()


def target_spec(value: Any, ctx: _Context) -> dict[str, Any]:
    """The validated ``[target]`` table, defaults filled in."""
    table = _table(value, "target", ctx, _TARGET_KEYS)
    table = {k: v for k, v in table.items() if v is not None}  # a validated spec validates again
    out: dict[str, Any] = {"urdf": _string(table, "urdf", "target.urdf", ctx, None)}
    if out["urdf"] is not None:
        for key in ("mass", "inertia", "box", "com"):
            if key in table:
                raise ctx.error(f"target.{key}", "the inertia comes from 'urdf': give one or the other")
        out.update(mass=None, inertia=None, box=None, com=None)
    else:
        out["mass"] = _number(table, "mass", "target.mass", ctx, positive=True)
        if ("inertia" in table) == ("box" in table):
            raise ctx.error("target", "give exactly one of 'inertia' (about the centre of mass) or 'box' (sides)")
        out["inertia"] = _inertia3(table["inertia"], "target.inertia", ctx) if "inertia" in table else None
        out["box"] = _vector3(table, "box", "target.box", ctx, None) if "box" in table else None
        if out["box"] is not None and min(out["box"]) <= 0:
            raise ctx.error("target.box", f"sides must be positive, got {out['box']}")
        out["com"] = _vector3(table, "com", "target.com", ctx, [0.0, 0.0, 0.0])
    if "position" not in table:
        raise ctx.error("target.position", "missing (required): the target's world position [m]")
    for key in ("position", "rpy", "linear_velocity", "angular_velocity", "grasp_point"):
        out[key] = _vector3(table, key, f"target.{key}", ctx, [0.0, 0.0, 0.0])
    out["name"] = _string(table, "name", "target.name", ctx, "target")
    return out


def event_specs(value: Any, ctx: _Context, trajectory_spec: Callable[[Any, _Context], dict[str, Any]],
                gain_check: Callable[[str, Any, str, _Context], Any]) -> list[dict[str, Any]]:
    """The validated ``[[event]]`` tables (an array of tables), in order; a switch's ``trajectory`` table is
    validated by ``trajectory_spec`` (the ``[trajectory]`` check of :mod:`ffsr_pin.scenario.files.reader`), each of its
    ``gains`` by ``gain_check(name, value, path, ctx)`` (a shared gain of ``[controller]``)."""
    tables = value if isinstance(value, list) else [value]
    out = []
    for i, raw in enumerate(tables):
        key = f"event[{i}]"
        if not isinstance(raw, Mapping):
            raise ctx.error(key, f"expected a table, got {_type_name(raw)}")
        kind = _string(raw, "kind", f"{key}.kind", ctx, choices=EVENT_KINDS)
        table = _table(raw, key, ctx, _EVENT_KEYS[kind])
        table = {k: v for k, v in table.items() if v is not None}  # a validated spec validates again
        spec: dict[str, Any] = {"kind": kind}
        if ("time" in table) == ("distance" in table):
            raise ctx.error(key, "give exactly one trigger: 'time' [s] or 'distance' [m] (to the target's grasp point)")
        spec["time"] = _number(table, "time", f"{key}.time", ctx, None, nonnegative=True)
        spec["distance"] = _number(table, "distance", f"{key}.distance", ctx, None, positive=True)
        spec["distance_frame"] = _string(table, "distance_frame", f"{key}.distance_frame", ctx, None)
        if spec["distance_frame"] is not None and spec["distance"] is None:
            raise ctx.error(f"{key}.distance_frame", "applies only with 'distance'")
        if kind in ("capture", "payload"):
            if kind == "payload" and "frame" not in table:
                raise ctx.error(f"{key}.frame", "missing (required: the frame whose body carries the payload)")
            spec["frame"] = _string(table, "frame", f"{key}.frame", ctx, None)
        if kind == "capture":
            spec["reach"] = _number(table, "reach", f"{key}.reach", ctx, DEFAULT_CAPTURE_REACH, positive=True)
        if kind == "payload":
            spec["mass"] = _number(table, "mass", f"{key}.mass", ctx, positive=True)
            spec["com"] = _vector3(table, "com", f"{key}.com", ctx, [0.0, 0.0, 0.0])
            spec["inertia"] = _inertia3(table.get("inertia", [0.0, 0.0, 0.0]), f"{key}.inertia", ctx)
            spec["remove"] = table.get("remove", False)
            if not isinstance(spec["remove"], bool):
                raise ctx.error(f"{key}.remove", f"expected a boolean, got {_type_name(spec['remove'])}")
        if kind == "switch":
            if "trajectory" not in table and "gains" not in table:
                raise ctx.error(key, "give 'trajectory' (the reference from this event on), 'gains' (the preset "
                                     "rebuilt with these shared gains) or both")
            spec["trajectory"] = (None if "trajectory" not in table
                                  else trajectory_spec(table["trajectory"], _Prefixed(ctx, f"{key}.")))
            gains = table.get("gains")
            if gains is not None and not isinstance(gains, Mapping):
                raise ctx.error(f"{key}.gains", f"expected a table of shared gains, got {_type_name(gains)}")
            spec["gains"] = None if gains is None else {
                name: _plain(gain_check(name, item, f"{key}.gains.{name}", ctx)) for name, item in gains.items()}
        out.append(spec)
    return out


class _Prefixed(_Context):
    """A context whose keys are prefixed (``event[i].trajectory.goal``)."""

    def __init__(self, ctx: _Context, prefix: str) -> None:
        super().__init__(ctx.source)
        self.prefix = prefix

    def error(self, key: str, message: str) -> Any:
        return super().error(self.prefix + key, message)


def build_target(spec: Mapping[str, Any], ctx: _Context, resolve_urdf: Callable[[str], str]) -> Target:
    """The :class:`~ffsr_pin.sim.target.Target` of a validated ``[target]`` table (world velocities to LOCAL);
    ``resolve_urdf(name)`` finds its URDF file."""
    rotation = pin.rpy.rpyToMatrix(np.array(spec["rpy"], dtype=float))
    pose = pin.SE3ToXYZQUAT(pin.SE3(rotation, np.array(spec["position"], dtype=float)))
    twist = np.concatenate((rotation.T @ np.array(spec["linear_velocity"]),  # world axes -> LOCAL
                            rotation.T @ np.array(spec["angular_velocity"])))
    try:
        if spec["urdf"] is not None:
            return Target.from_urdf(resolve_urdf(spec["urdf"]), pose=pose, twist=twist,
                                    grasp_point=spec["grasp_point"], name=spec["name"])
        if spec["box"] is not None:
            return Target.box(spec["mass"], spec["box"], pose=pose, twist=twist, com=spec["com"],
                              grasp_point=spec["grasp_point"], name=spec["name"])
        return Target.of(spec["mass"], spec["inertia"], com=spec["com"], pose=pose, twist=twist,
                         grasp_point=spec["grasp_point"], name=spec["name"])
    except FfsrPinError as error:
        raise ctx.error("target", str(error)) from None


def build_events(specs: list[dict[str, Any]], robot: SpaceRobot, ctx: _Context,
                 trajectory: Callable[[dict[str, Any], _Context], Trajectory]) -> list[Event]:
    """The :mod:`ffsr_pin.sim.events` of validated ``[[event]]`` tables, frames and sizes checked against ``robot``;
    ``trajectory(spec, ctx)`` builds a switch's reference."""
    events: list[Event] = []
    for i, spec in enumerate(specs):
        key = f"event[{i}]"
        for name in ("frame", "distance_frame"):
            frame = spec.get(name)
            if frame is not None:
                try:
                    robot.frame_id(frame)  # a frame that moves with the robot (not the world's)
                except UnknownFrameError as error:
                    raise ctx.error(f"{key}.{name}", str(error)) from None
        trigger: dict[str, Any] = {"at": spec["time"]}
        if spec["distance"] is not None:
            frame = spec["distance_frame"] or spec.get("frame") or robot.end_effector_frame
            trigger = {"when": TargetWithin(frame, spec["distance"])}
        kind = spec["kind"]
        if kind == "capture":
            events.append(Capture(frame=spec["frame"], reach=spec.get("reach", DEFAULT_CAPTURE_REACH), **trigger))
        elif kind == "release":
            events.append(Release(**trigger))
        elif kind == "payload":
            inertia = np.asarray(spec["inertia"], dtype=float)
            inertia = np.diag(inertia) if inertia.shape == (3,) else inertia
            if inertia.any():  # zero: a point mass; else a physical rotational inertia
                problem = inertia_problem(spec["mass"], inertia)
                if problem is not None:
                    raise ctx.error(f"{key}.inertia", f"the payload {problem}")
            payload = pin.Inertia(spec["mass"], np.array(spec["com"], dtype=float), inertia)
            events.append(PayloadChange(frame=spec["frame"], payload=payload, remove=spec["remove"], **trigger))
        else:
            switched = None if spec["trajectory"] is None else trajectory(spec["trajectory"], _Prefixed(ctx, f"{key}."))
            events.append(Switch(trajectory=switched, gains=spec.get("gains"), **trigger))
    return events
