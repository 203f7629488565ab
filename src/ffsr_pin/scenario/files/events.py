r"""The ``[target]`` table and the ``[[event]]`` tables of a scenario file (:mod:`ffsr_pin.scenario.files.reader`).

Declared in :data:`TARGET` and :data:`EVENT` (:mod:`ffsr_pin.scenario.files.schema`; their keys, units and
defaults are listed in ``docs/cli.md``, generated from these declarations):

.. code-block:: toml

    [target]                           # a free-floating rigid body (ffsr_pin.sim.target)
    mass = 20.0                        # [kg]; with inertia, or box, or instead urdf
    inertia = [0.5, 0.6, 0.7]
    position = [2.3, 0.3, 0.0]         # [m] world position of the target frame
    linear_velocity = [-0.05, 0.0, 0.0]

    [[event]]                          # events, armed in the order written (ffsr_pin.sim.events)
    kind = "capture"                   # "capture", "release", "payload" or "switch"
    distance = 0.05                    # trigger: a distance [m] to the grasp point, or a time [s]

Every key is checked (unknown keys, types, signs, exactly one trigger); the frames and dimensions are
checked against the robot when the scenario is built, naming ``event[i].KEY``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ...control.parameters import ParameterError, unknown_key_message
from ...control.registry import shared_gains
from ...exceptions import FfsrPinError, UnknownFrameError
from ...model.robot import SpaceRobot
from ...sim.events import DEFAULT_CAPTURE_REACH, Capture, Event, PayloadChange, Release, Switch, TargetWithin
from ...sim.target import Target
from ...validation import inertia_problem
from .schema import REQUIRED, Key, Table, default_of, read_table
from .tables import TRAJECTORY
from .values import Context, plain, type_name

EVENT_KINDS = ("capture", "release", "payload", "switch")
_ZERO3 = (0.0, 0.0, 0.0)


def _inertia_source(out: dict[str, Any], path: str, ctx: Context) -> None:
    """Either ``urdf`` or ``mass`` with exactly one of ``inertia`` / ``box`` (``com`` defaults to the origin)."""
    if out["urdf"] is not None:
        for key in ("mass", "inertia", "box", "com"):
            if out[key] is not None:
                raise ctx.error(f"{path}.{key}", "the inertia comes from 'urdf': give one or the other")
        return
    if out["mass"] is None:
        raise ctx.error(f"{path}.mass", "missing (required)")
    if (out["inertia"] is None) == (out["box"] is None):
        raise ctx.error(path, "give exactly one of 'inertia' (about the centre of mass) or 'box' (sides)")
    if out["com"] is None:
        out["com"] = list(_ZERO3)


def _vector(name: str, doc: str, unit: str = "m", default: Any = _ZERO3, **options: Any) -> Key:
    return Key(name, "array", default, unit, doc, shapes=((3,),), **options)


def _one_trigger(out: dict[str, Any], path: str, ctx: Context) -> None:
    if (out["time"] is None) == (out["distance"] is None):
        raise ctx.error(path, "give exactly one trigger: 'time' [s] or 'distance' [m] (to the target's grasp point)")
    if out["kind"] == "switch" and out["trajectory"] is None and out["gains"] is None:
        raise ctx.error(path, "give 'trajectory' (the reference from this event on), 'gains' (the preset "
                              "rebuilt with these shared gains) or both")


def _switch_gains(value: Any, path: str, ctx: Context) -> dict[str, Any]:
    """A switch's ``gains`` table: each a shared gain of ``[controller]``, checked by its declaration."""
    if not isinstance(value, Mapping):
        raise ctx.error(path, f"expected a table of shared gains, got {type_name(value)}")
    gains = shared_gains()
    out = {}
    for name, item in value.items():
        if name not in gains:
            raise ctx.error(f"{path}.{name}", unknown_key_message(name, list(gains), "shared gain"))
        try:
            out[name] = plain(gains[name].check(item, None))
        except ParameterError as error:
            raise ctx.error(f"{path}.{name}", error.problem) from None
    return out


def build_target(spec: Mapping[str, Any], ctx: Context, resolve_urdf: Callable[[str], str], **_: Any) -> Target:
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


def _event(spec: Mapping[str, Any], *, robot: SpaceRobot, q0: np.ndarray, path: str, ctx: Context) -> Event:
    """The :mod:`ffsr_pin.sim.events` event of one validated ``[[event]]`` table, its frames checked on ``robot``
    (a switch's reference built by :data:`~ffsr_pin.scenario.files.tables.TRAJECTORY`, from ``q0``)."""
    for name in ("frame", "distance_frame"):
        frame = spec.get(name)
        if frame is not None:
            try:
                robot.frame_id(frame)  # a frame that moves with the robot (not the world's)
            except UnknownFrameError as error:
                raise ctx.error(f"{path}.{name}", str(error)) from None
    trigger: dict[str, Any] = {"at": spec.get("time")}
    if spec.get("distance") is not None:
        frame = spec.get("distance_frame") or spec.get("frame") or robot.end_effector_frame
        trigger = {"when": TargetWithin(frame, spec["distance"])}
    kind = spec["kind"]
    if kind == "capture":
        return Capture(frame=spec.get("frame"), reach=spec.get("reach", DEFAULT_CAPTURE_REACH), **trigger)
    if kind == "release":
        return Release(**trigger)
    if kind == "payload":
        inertia = np.asarray(spec["inertia"], dtype=float)
        inertia = np.diag(inertia) if inertia.shape == (3,) else inertia
        if inertia.any():  # zero: a point mass; else a physical rotational inertia
            problem = inertia_problem(spec["mass"], inertia)
            if problem is not None:
                raise ctx.error(f"{path}.inertia", f"the payload {problem}")
        payload = pin.Inertia(spec["mass"], np.array(spec["com"], dtype=float), inertia)
        return PayloadChange(frame=spec["frame"], payload=payload, remove=spec["remove"], **trigger)
    switched = None if spec.get("trajectory") is None else TRAJECTORY.build(
        spec["trajectory"], n=robot.n, q0=q0, path=f"{path}.trajectory", ctx=ctx)
    return Switch(trajectory=switched, gains=spec.get("gains"), **trigger)


TARGET = Table("target", (
    Key("mass", "number", None, "kg", "with inertia or box (not with urdf)", sign="positive", example=20.0),
    Key("inertia", "array", None, "kg m^2", "(3,) principal moments or (3, 3) about the centre of mass, target "
        "frame", shapes=((3,), (3, 3)), example=[0.5, 0.6, 0.7]),
    _vector("box", "or the sides of a uniform box (instead of inertia)", default=None, sign="positive",
            entry="side"),
    Key("urdf", "string", None, doc="or a URDF without moving joints (instead of mass/inertia)"),
    _vector("com", "centre of mass in the target frame (not with urdf; default 0)", default=None),
    _vector("position", "world position of the target frame", default=REQUIRED, example=[2.3, 0.3, 0.0],
            missing="missing (required): the target's world position [m]"),
    _vector("rpy", "its orientation (roll, pitch, yaw)", "rad"),
    _vector("linear_velocity", "of the target frame origin, world axes", "m/s"),
    _vector("angular_velocity", "world axes", "rad/s"),
    _vector("grasp_point", "in the target frame: what 'distance' measures to"),
    Key("name", "string", default_of(Target.of, "name"), doc="its label"),
), "optional: a free-floating rigid body (ffsr_pin.sim.target)", (_inertia_source,), build_target)


EVENT = Table("event", (
    Key("kind", "string", doc="events, armed in the order written (ffsr_pin.sim.events)", choices=EVENT_KINDS,
        example="capture"),
    Key("frame", "string", None, doc="the grasp frame (default: the end effector)", kinds=("capture",)),
    Key("reach", "number", DEFAULT_CAPTURE_REACH, "m", "the grasp point must be within this of the frame's origin "
        "when it fires", sign="positive", kinds=("capture",)),
    Key("frame", "string", doc="the frame whose body carries the payload", kinds=("payload",),
        missing="missing (required: the frame whose body carries the payload)"),
    Key("mass", "number", unit="kg", doc="the payload's mass", sign="positive", kinds=("payload",)),
    _vector("com", "its centre of mass in 'frame'", kinds=("payload",)),
    Key("inertia", "array", _ZERO3, "kg m^2", "(3,) or (3, 3) about its centre of mass (default: a point mass)",
        shapes=((3,), (3, 3)), kinds=("payload",)),
    Key("remove", "boolean", False, doc="take the payload away instead", kinds=("payload",)),
    Key("trajectory", "table", None, doc="the reference from this event on, a [trajectory] table",
        table=TRAJECTORY, kinds=("switch",), example={"kind": "quintic", "goal": [0.0, 0.0], "duration": 1.5}),
    Key("gains", "custom", None, doc="and/or the preset rebuilt with these shared gains (a fresh controller)",
        read=_switch_gains, kinds=("switch",), example={"Kp": 40.0, "Kd": 20.0}),
    Key("time", "number", None, "s", "trigger: a time (exactly one of time / distance)", sign="nonnegative"),
    Key("distance", "number", None, "m", "trigger: 'distance_frame' within this of the target's grasp point",
        sign="positive", example=0.05),
    Key("distance_frame", "string", None, doc="default: 'frame', else the end effector",
        requires=("distance", "applies only with 'distance'")),
), "optional: events during the run", (_one_trigger,), _event, array=True)


def target_spec(value: Any, ctx: Context) -> dict[str, Any]:
    """The validated ``[target]`` table, defaults filled in."""
    return read_table(TARGET, value, "target", ctx)


def event_specs(value: Any, ctx: Context) -> list[dict[str, Any]]:
    """The validated ``[[event]]`` tables (an array of tables), in order."""
    return [read_table(EVENT, table, f"event[{i}]", ctx)
            for i, table in enumerate(value if isinstance(value, list) else [value])]


def build_events(specs: list[dict[str, Any]], robot: SpaceRobot, ctx: Context, q0: np.ndarray) -> list[Event]:
    """The :mod:`ffsr_pin.sim.events` of validated ``[[event]]`` tables, in order (:data:`EVENT`'s builder)."""
    return [EVENT.build(spec, robot=robot, q0=q0, path=f"event[{i}]", ctx=ctx) for i, spec in enumerate(specs)]
