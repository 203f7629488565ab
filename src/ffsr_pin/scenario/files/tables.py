"""The declared tables of a scenario file's plant and run: ``[robot]``, ``[nominal]``, ``[trajectory]``,
``[[disturbance]]``, ``[[wrench]]``, ``[initial]`` and ``[simulation]`` (:mod:`ffsr_pin.scenario.files.schema`),
with the constructors that build them.

Defaults a constructor states are read from it (:func:`~ffsr_pin.scenario.files.schema.default_of`): the
divergence bound ``max_joint_velocity`` and the integrator from :func:`~ffsr_pin.simulate`, the Coulomb
smoothing velocity from :class:`~ffsr_pin.disturbances.Friction`, the mount from
:func:`~ffsr_pin.model.robot.default_mount`, the base from :meth:`~ffsr_pin.SpaceRobot.from_example_robot`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ...disturbances import BoundedRandom, Disturbance, Friction, PaperDisturbance, SumOfDisturbances
from ...dynamics.wrenches import FRAMES_OF_EXPRESSION, ConstantWrench, FrameWrench, PulseWrench, SineWrench
from ...exceptions import ConfigurationError, FfsrPinError
from ...model.description import existing_dirs, package_search_dirs
from ...model.robot import TWO_LINK_NOMINAL_URDF, TWO_LINK_URDF, SpaceRobot, default_mount
from ...model.scaling import scaled_arm
from ...sim.loop import INTEGRATORS, control_periods, simulate
from ...trajectories import QuinticPointToPoint, SumOfSines, Trajectory, paper_trajectory
from .schema import Key, Table, default_of, joint_arrays
from .values import Context

#: Short names of the URDFs shipped with the package, usable as ``robot.urdf``.
SHIPPED_URDFS: dict[str, str] = {"two_link": TWO_LINK_URDF, "two_link_nominal": TWO_LINK_NOMINAL_URDF}

TRAJECTORY_KINDS = ("paper", "sines", "quintic")
DISTURBANCE_KINDS = ("paper", "friction", "random", "none")
WRENCH_KINDS = ("constant", "pulse", "sines")

_EXAMPLE = ("example", "applies only to an example-robot-data arm ('example')")
_BASE = SpaceRobot.from_example_robot


# ---------------------------------------------------------------------------- [robot], [nominal]
def _one_robot(out: dict[str, Any], path: str, ctx: Context) -> None:
    if out["urdf"] is not None and out["example"] is not None:
        raise ctx.error(path, "give either 'urdf' or 'example', not both")
    if out["urdf"] is None and out["example"] is None and path == "robot":
        raise ctx.error(path, "missing 'urdf' (a file or a shipped name) or 'example' (an example-robot-data arm)")


def _mount_default(out: dict[str, Any], path: str, ctx: Context) -> None:
    """The unset parts of an example arm's mount from :func:`default_mount` (it depends on ``base_size``)."""
    if "mount" in out:
        placement = default_mount(out["base_size"])
        mount = out["mount"]
        if mount["xyz"] is None:
            mount["xyz"] = placement.translation.tolist()
        if mount["rpy"] is None:
            mount["rpy"] = pin.rpy.matrixToRpy(placement.rotation).tolist()


def _folders(value: Any, path: str, ctx: Context) -> list[str]:
    dirs = [value] if isinstance(value, str) else value
    if not (isinstance(dirs, list) and all(isinstance(d, str) for d in dirs)):
        raise ctx.error(path, f"expected an array of folder names, got {type(dirs).__name__}")
    return list(dirs)


MOUNT = Table("robot.mount", (
    Key("xyz", "array", None, "m", "position of the arm's root in the base frame (default: the top face)",
        shapes=((3,),)),
    Key("rpy", "array", None, "rad", "its orientation, roll pitch yaw (default: aligned)", shapes=((3,),)),
), doc="with example: where the arm is mounted (default: robot.default_mount)")

def resolve_urdf(name: str, base_dir: str | os.PathLike[str]) -> str:
    """A shipped short name (:data:`SHIPPED_URDFS`) or a path relative to ``base_dir``.

    Raises:
        ConfigurationError: the file does not exist.
    """
    if name in SHIPPED_URDFS:
        return SHIPPED_URDFS[name]
    path = Path(name).expanduser()
    if not path.is_absolute():
        path = Path(base_dir) / path
    if not path.is_file():
        raise ConfigurationError(f"no such URDF {name!r} (looked for {path}); shipped names: "
                                 f"{', '.join(SHIPPED_URDFS)}")
    return str(path)


def robot_from_spec(robot_spec: Mapping[str, Any], *, base_dir: str | os.PathLike[str],
                    like: SpaceRobot | None = None, package_dirs: Sequence[str] = ()) -> SpaceRobot:
    """Build a :class:`~ffsr_pin.SpaceRobot` from a validated ``[robot]`` or ``[nominal]`` table.

    Args:
        robot_spec: the table (from :func:`~ffsr_pin.scenario.files.reader.validate_spec`).
        base_dir: the directory relative URDF paths and ``package_dirs`` are resolved in.
        like: the robot a ``[nominal]`` table without ``urdf``/``example`` is derived from.
        package_dirs: folders searched for ``package://`` meshes before the table's own
            ``package_dirs`` (e.g. ``--package-dir``; absolute, or relative to the working directory).

    Raises:
        ConfigurationError, InvalidRobotError: missing file or folder, or unusable robot.
    """
    if robot_spec.get("urdf") is not None:
        urdf = resolve_urdf(robot_spec["urdf"], base_dir)
        try:
            own = existing_dirs(robot_spec.get("package_dirs") or (), base_dir)
        except ConfigurationError as error:
            raise ConfigurationError(f"package_dirs: {error}") from None
        dirs = package_search_dirs(urdf, [*existing_dirs(package_dirs), *own])
        robot = SpaceRobot.from_urdf(urdf, package_dirs=dirs)
    elif robot_spec.get("example") is not None:
        mount = robot_spec.get("mount")
        placement = default_mount(robot_spec["base_size"]) if not mount else pin.SE3(
            pin.rpy.rpyToMatrix(np.array(mount["rpy"], dtype=float)), np.array(mount["xyz"], dtype=float))
        robot = SpaceRobot.from_example_robot(
            robot_spec["example"], base_mass=robot_spec["base_mass"],
            base_inertia=np.array(robot_spec["base_inertia"], dtype=float), base_size=robot_spec["base_size"],
            mount=placement, lock_joints=robot_spec.get("lock_joints"))
    elif like is not None:
        robot = like
    else:
        raise ConfigurationError("a robot needs 'urdf' or 'example'")
    scale = float(robot_spec.get("mass_scale", 1.0))
    if robot is like or scale != 1.0:
        robot = scaled_arm(robot, scale)  # a nominal model never shares the plant's object
    return robot


_ROBOT_KEYS = (
    Key("urdf", "string", None, doc="a shipped URDF (\"two_link\", \"two_link_nominal\") or a path relative to "
        "this file", example="two_link"),
    Key("package_dirs", "custom", None, doc="with urdf: folders searched first for package:// meshes "
        "(relative to this file)", read=_folders, requires=("urdf", "applies only to a URDF ('urdf')")),
    Key("example", "string", None, doc="instead of urdf: an example-robot-data arm mounted on a base"),
    Key("base_mass", "number", default_of(_BASE, "base_mass"), "kg", "with example: the base's mass",
        sign="positive", requires=_EXAMPLE),
    Key("base_inertia", "array", default_of(_BASE, "base_inertia"), "kg m^2",
        "with example: principal moments (3,) or (3, 3) about its centre of mass", shapes=((3,), (3, 3)),
        requires=_EXAMPLE),
    Key("base_size", "number", default_of(_BASE, "base_size"), "m", "with example: edge of the drawn cube",
        sign="positive", requires=_EXAMPLE),
    Key("mount", "table", {}, table=MOUNT, requires=_EXAMPLE),
    Key("lock_joints", "strings", None, doc="with example: joints locked (default: the gripper's)",
        requires=_EXAMPLE),
)
ROBOT = Table("robot", _ROBOT_KEYS, "the TRUE plant: exactly one of urdf / example", (_one_robot, _mount_default),
              robot_from_spec)
NOMINAL = Table("nominal", _ROBOT_KEYS + (
    Key("mass_scale", "number", 1.0, doc="scales every manipulator body's mass and inertia", sign="positive"),),
    "optional: the model a model-based controller uses; no urdf/example: derived from [robot]",
    (_one_robot, _mount_default), robot_from_spec)


# ---------------------------------------------------------------------------- [trajectory]
_JOINT_ROWS = (("n",), ("n", "K"))


def _trajectory(values: Mapping[str, Any], *, n: int, q0: np.ndarray, path: str, ctx: Context) -> Trajectory:
    spec = joint_arrays(TRAJECTORY, values, n, path, ctx)
    kind = spec["kind"]
    if kind == "paper":
        if n != 2:
            raise ctx.error(f"{path}.kind", f"the paper's trajectory is for 2 joints, the robot has {n}")
        return paper_trajectory()
    if kind == "sines":
        arrays = {name: spec[name].reshape(n, -1) for name in ("amplitudes", "frequencies", "phases")
                  if spec.get(name) is not None}
        for name in ("frequencies", "phases"):
            if name in arrays and arrays[name].shape != arrays["amplitudes"].shape:
                raise ctx.error(f"{path}.{name}",
                                f"shape {arrays[name].shape} differs from amplitudes {arrays['amplitudes'].shape}")
        return SumOfSines(arrays["amplitudes"], arrays["frequencies"], arrays.get("phases"), spec.get("offset"))
    start = q0 if spec.get("start") is None else spec["start"]
    return QuinticPointToPoint(start, spec["goal"], spec["duration"], spec["t0"])


TRAJECTORY = Table("trajectory", (
    Key("kind", "string", doc="the reference", choices=TRAJECTORY_KINDS, example="paper"),
    Key("amplitudes", "array", unit="rad", doc="(n,) or (n, K)", shapes=_JOINT_ROWS, kinds=("sines",)),
    Key("frequencies", "array", unit="rad/s", doc="the shape of amplitudes", shapes=_JOINT_ROWS, kinds=("sines",)),
    Key("phases", "array", None, "rad", "the shape of amplitudes (default 0)", shapes=_JOINT_ROWS,
        kinds=("sines",)),
    Key("offset", "array", None, "rad", "(n,) added (default 0)", shapes=(("n",),), kinds=("sines",)),
    Key("start", "array", None, "rad", "(n,) (default: initial.q)", shapes=(("n",),), kinds=("quintic",)),
    Key("goal", "array", unit="rad", doc="(n,)", shapes=(("n",),), kinds=("quintic",)),
    Key("duration", "number", unit="s", doc="of the motion", sign="positive", kinds=("quintic",)),
    Key("t0", "number", default_of(QuinticPointToPoint, "t0"), "s", "its start", sign="nonnegative",
        kinds=("quintic",)),
), "the joint reference (or [task], or [plan])", builder=_trajectory)


# ---------------------------------------------------------------------------- [[disturbance]]
def _disturbance(values: Mapping[str, Any], *, n: int, path: str, ctx: Context) -> Disturbance | None:
    part = joint_arrays(DISTURBANCE, values, n, path, ctx)
    kind = part["kind"]
    if kind == "paper":
        return PaperDisturbance(part["amplitude"], reading=part["reading"])
    if kind == "friction":
        return Friction(part["viscous"], part["coulomb"], part["smoothing_velocity"])
    if kind == "random":
        return BoundedRandom(part["amplitude"], n, seed=part["seed"], hold=part["hold"])
    return None


_PER_JOINT = ((), ("n",))
DISTURBANCE = Table("disturbance", (
    Key("kind", "string", doc="or an array [[disturbance]] (summed)", choices=DISTURBANCE_KINDS, example="paper"),
    Key("amplitude", "number", default_of(PaperDisturbance, "amplitude"), doc="the paper's a", kinds=("paper",)),
    Key("reading", "string", default_of(PaperDisturbance, "reading"), doc="of the paper's formula",
        choices=("product", "sum"), kinds=("paper",)),
    Key("viscous", "array", default_of(Friction, "viscous"), "N m s/rad", "scalar or (n,)", sign="nonnegative",
        shapes=_PER_JOINT, kinds=("friction",)),
    Key("coulomb", "array", default_of(Friction, "coulomb"), "N m", "scalar or (n,)", sign="nonnegative",
        shapes=_PER_JOINT, kinds=("friction",)),
    Key("smoothing_velocity", "number", default_of(Friction, "smoothing_velocity"), "rad/s",
        "width of the smoothed sign", sign="positive", kinds=("friction",)),
    Key("amplitude", "array", unit="N m", doc="bound, scalar or (n,)", sign="nonnegative", shapes=_PER_JOINT,
        kinds=("random",)),
    Key("seed", "integer", default_of(BoundedRandom, "seed"), doc="of the random generator", sign="nonnegative",
        kinds=("random",)),
    Key("hold", "number", default_of(BoundedRandom, "hold"), "s", "each value held this long", sign="positive",
        kinds=("random",)),
), "optional joint-torque disturbance", builder=_disturbance, array=True)


def disturbance_from_parts(parts: Sequence[Mapping[str, Any]], n: int, ctx: Context) -> Disturbance | None:
    """The disturbance of the validated ``[[disturbance]]`` tables (their sum; ``None`` for none)."""
    built = [DISTURBANCE.build(part, n=n, path="disturbance" if len(parts) == 1 else f"disturbance[{i}]",
                               ctx=ctx) for i, part in enumerate(parts)]
    built = [part for part in built if part is not None]
    if not built:
        return None
    return built[0] if len(built) == 1 else SumOfDisturbances(built)


# ---------------------------------------------------------------------------- [[wrench]]
def wrench_from_spec(spec: Mapping[str, Any]) -> FrameWrench:
    """The :class:`~ffsr_pin.dynamics.wrenches.FrameWrench` of one validated ``[[wrench]]`` table."""
    frame, expressed, kind = spec["frame"], spec["frame_of_expression"], spec["kind"]
    if kind == "constant":
        return ConstantWrench(frame, spec["value"], frame_of_expression=expressed)
    if kind == "pulse":
        return PulseWrench(frame, spec["value"], spec["t0"], spec["t1"], frame_of_expression=expressed)
    return SineWrench(frame, spec["amplitudes"], spec["frequencies"], spec["phases"], frame_of_expression=expressed)


def _library_checks(out: dict[str, Any], path: str, ctx: Context) -> None:
    try:
        wrench_from_spec(out)  # shapes (6,), (K, 6), (K,), t0 < t1: the library's own checks
    except FfsrPinError as error:
        raise ctx.error(path, str(error)) from None


WRENCH = Table("wrench", (
    Key("frame", "string", doc="a frame of the robot's model (its origin is the point)", example="end_effector"),
    Key("frame_of_expression", "string", default_of(ConstantWrench, "frame_of_expression"),
        doc="world axes or the frame's", choices=FRAMES_OF_EXPRESSION),
    Key("kind", "string", doc="the time law", choices=WRENCH_KINDS, example="pulse"),
    Key("value", "array", unit="N, N m", doc="[fx, fy, fz, tx, ty, tz]", shapes=(("m",),),
        kinds=("constant", "pulse"), example=[0.0, 0.0, 5.0, 0.0, 0.0, 0.0]),
    Key("t0", "number", unit="s", doc="on for t0 < t < t1", kinds=("pulse",), example=0.2),
    Key("t1", "number", unit="s", doc="", kinds=("pulse",), example=0.4),
    Key("amplitudes", "array", unit="N, N m", doc="(6,) or (K, 6)", shapes=(("m",), ("K", "m")),
        kinds=("sines",)),
    Key("frequencies", "array", unit="Hz", doc="(K,)", shapes=(("K",),), kinds=("sines",)),
    Key("phases", "array", None, "rad", "(K,) (default 0)", shapes=(("K",),), kinds=("sines",)),
), "optional, any number: a wrench [f; tau] on a frame", (_library_checks,),
    lambda values, **_: wrench_from_spec(values), array=True)


# ---------------------------------------------------------------------------- [initial], [simulation]
def _initial(values: Mapping[str, Any], *, n: int, path: str, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
    """``(q0, dq0)``, zeros where unset, their sizes checked against the robot's ``n``."""
    initial = joint_arrays(INITIAL, values, n, path, ctx)
    return tuple(np.zeros(n) if initial[k] is None else initial[k] for k in ("q", "dq"))  # type: ignore[return-value]


INITIAL = Table("initial", (
    Key("q", "array", None, "rad or m", "joint coordinates (n,) (default zeros)", shapes=(("n",),)),
    Key("dq", "array", None, "rad/s or m/s", "joint rates (n,) (default zeros)", shapes=(("n",),)),
), "optional: the initial joint state", builder=_initial)


#: The keys of ``[simulation]`` handed to :func:`~ffsr_pin.simulate` as keyword options
#: (:func:`~ffsr_pin.scenario.files.reader.run_options`).
SIMULATE_OPTIONS = ("integrator", "substeps", "max_joint_velocity", "record_f", "joint_friction")


def _simulate_options(values: Mapping[str, Any], **_: Any) -> dict[str, Any]:
    """The keyword options of :func:`~ffsr_pin.simulate` that ``[simulation]`` sets (:data:`SIMULATE_OPTIONS`)."""
    return {key: values[key] for key in SIMULATE_OPTIONS}


def _whole_periods(out: dict[str, Any], path: str, ctx: Context) -> None:
    try:
        control_periods(out["duration"], out["control_period"])
    except ConfigurationError as error:
        raise ctx.error(f"{path}.duration", str(error)) from None


SIMULATION = Table("simulation", (
    Key("duration", "number", unit="s", doc="a whole number of control periods", sign="positive", example=10.0),
    Key("control_period", "number", 1e-3, "s", "the controller's sample period", sign="positive"),
    Key("integrator", "string", default_of(simulate, "integrator"), doc="of the plant",
        choices=tuple(INTEGRATORS)),
    Key("substeps", "integer", default_of(simulate, "substeps"), doc="integrator steps per control period",
        sign="positive"),
    Key("max_joint_velocity", "number", default_of(simulate, "max_joint_velocity"), "rad/s", "divergence bound",
        sign="positive"),
    Key("record_f", "boolean", default_of(simulate, "record_f"),
        doc="also record the TRUE f (needs a controller with Lambda)"),
    Key("joint_friction", "boolean", default_of(simulate, "joint_friction"),
        doc="apply the URDF's <dynamics damping friction> in the plant"),
    Key("torque_limits", "array", None, "N m", "actuator limits: \"urdf\" (effort limits) or (n,)",
        words=("urdf",), sign="positive", shapes=(("n",),), entry="limit"),
), "the run", (_whole_periods,), _simulate_options)

