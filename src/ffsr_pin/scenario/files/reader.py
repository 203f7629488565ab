r"""Scenario files: a TOML description of a closed-loop run, validated on load.

A scenario file has these tables (every key is checked: an unknown key, a
wrong type, a gain that is not positive, a gain matrix that is not symmetric positive
definite, a value out of its declared bounds or an array with the wrong number of joints raises
:class:`~ffsr_pin.ConfigurationError` naming the file and the key):

.. code-block:: toml

    name = "paper_two_link"            # optional label (default: the file name)
    description = "..."                # optional

    [robot]                            # the TRUE plant; exactly one of urdf / example
    urdf = "two_link"                  # a shipped URDF ("two_link", "two_link_nominal")
                                       # or a path relative to this file
    # package_dirs = ["meshes_root"]   # with urdf: folders where package:// meshes are looked
                                       #   for (relative to this file), before the URDF's folder,
                                       #   its parent and example-robot-data's share folder
    # example = "panda"                # an example-robot-data arm mounted on a base:
    # base_mass = 400.0                #   [kg] (default 500)
    # base_inertia = [60.0, 70.0, 80.0]#   [kg m^2], (3,) principal moments or (3, 3) (default 100 each)
    # base_size = 1.0                  #   [m], edge of the drawn cube
    # mount = { xyz = [0.0, 0.0, 0.5], rpy = [0.0, 0.0, 0.0] }  # arm root in the base frame [m], [rad]
    # lock_joints = ["panda_finger_joint1", "panda_finger_joint2"]  # default: gripper joints

    [nominal]                          # optional: the model a model-based controller uses
    urdf = "two_link_nominal"          # same keys as [robot], or none of urdf/example to
    # mass_scale = 0.9                 # derive it from the robot; mass_scale (> 0) scales
                                       # every manipulator body's mass and inertia

    [controller]
    name = "paper"                     # a registered preset, module:Class or path/to/file.py:Class (relative
                                       #   to this file; ffsr_pin.control.registry.resolve_controller)
    Kp = 20.0                          # shared gains (registry.shared_gains): scalar > 0, (n,) list
    Kd = [15.0, 15.0]                  #   of entries > 0, or an (n, n) symmetric positive-definite matrix
    [controller.options]               # parameters declared by the named preset (registry.PARAMETERS),
                                       #   checked on read, given only to that controller

    [trajectory]
    kind = "paper"                     # "paper" (2 joints), "sines" or "quintic"
    # sines:   amplitudes (n,) or (n, K) [rad], frequencies [rad/s], phases [rad], offset (n,)
    # quintic: goal (n,), start (n,) (default: initial.q), duration [s], t0 [s]

    [disturbance]                      # optional; or an array [[disturbance]] (summed)
    kind = "paper"                     # "paper", "friction", "random" or "none"
    amplitude = 0.1                    # paper: a; reading = "product" | "sum"
    # friction: viscous [N m s/rad], coulomb [N m], smoothing_velocity [rad/s]
    # random:   amplitude [N m], seed, hold [s]

    [[wrench]]                         # optional, any number: a wrench [f; tau] (N, N m) on a frame
    frame = "end_effector"             # a frame of the robot's model (its origin is the point)
    frame_of_expression = "world"      # "world" (world axes) or "local" (the frame's axes)
    kind = "pulse"                     # "constant" | "pulse" | "sines"
    value = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]   # constant, pulse: [fx, fy, fz, tx, ty, tz]
    t0 = 0.2                           # pulse: on for t0 < t < t1 [s]
    t1 = 0.4
    # sines: amplitudes (6,) or (K, 6), frequencies (K,) [Hz], phases (K,) [rad] (default 0)

    [initial]                          # optional, default zeros
    q = [0.0, 0.0]                     # joint coordinates (n,) [rad or m]
    dq = [0.0, 0.0]                    # joint rates (n,)

    [simulation]
    duration = 10.0                    # [s], a whole number of control periods
    control_period = 0.001             # [s]
    integrator = "rk4"                 # "euler", "rk2", "rk3", "rk4"
    substeps = 1
    max_joint_velocity = 1000.0        # [rad/s], divergence bound
    record_f = false                   # also record the TRUE f (needs a controller with Lambda)
    joint_friction = false             # apply the URDF's <dynamics damping friction> in the plant
    torque_limits = "urdf"             # optional: actuator limits, "urdf" (effort limits) or (n,) [N m]

    [plan]                             # instead of [trajectory]: a motion planned with Crocoddyl
                                       #   (ffsr_pin.scenario.files.plan; the plan extra)
    [target]                           # optional: a free-floating target (ffsr_pin.scenario.files.events)
    [[event]]                          # optional: events during the run (ffsr_pin.scenario.files.events)

:func:`load_spec` parses and validates a file into a plain dictionary with
every default filled in; :func:`scenario_from_spec` builds the robots and
checks every dimension against the robot's ``n``; :func:`load_scenario` does
both. The controller named in the file is built by :func:`controller_from_spec`
and the simulation options by :func:`run_options`.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ...control.base import Controller
from ...control.parameters import ParameterError, unknown_key_message
from ...control.registry import CONTROLLERS, PARAMETERS, is_reference, resolve_controller, shared_gains
from ...disturbances import BoundedRandom, Disturbance, Friction, PaperDisturbance, SumOfDisturbances
from ...dynamics.wrenches import FRAMES_OF_EXPRESSION, ConstantWrench, FrameWrench, PulseWrench, SineWrench, frame_index
from ...exceptions import ConfigurationError, FfsrPinError, ShapeError, UnknownFrameError
from ...model.description import existing_dirs, package_search_dirs
from ...model.robot import (
    DEFAULT_BASE_INERTIA,
    DEFAULT_BASE_MASS,
    DEFAULT_BASE_SIZE,
    TWO_LINK_NOMINAL_URDF,
    TWO_LINK_URDF,
    SpaceRobot,
)
from ...model.scaling import scaled_arm
from ...sim.loop import INTEGRATORS, control_periods
from ...sim.plant import torque_limits
from ...sim.target import Target
from ...trajectories import QuinticPointToPoint, SumOfSines, Trajectory, paper_trajectory
from ..presets import PAPER_GAINS, Scenario
from .events import build_events, build_target, event_specs, target_spec
from .values import _array, _Context, _number, _plain, _string, _table, _type_name, _vector_or_number

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: Short names of the URDFs shipped with the package, usable as ``robot.urdf``.
SHIPPED_URDFS: dict[str, str] = {"two_link": TWO_LINK_URDF, "two_link_nominal": TWO_LINK_NOMINAL_URDF}

TRAJECTORY_KINDS = ("paper", "sines", "quintic")
DISTURBANCE_KINDS = ("paper", "friction", "random", "none")

_TOP_KEYS = ("name", "description", "robot", "nominal", "controller", "trajectory", "disturbance",
             "initial", "simulation", "task", "plan", "wrench", "target", "event")
WRENCH_KINDS = ("constant", "pulse", "sines")
_ROBOT_KEYS = ("urdf", "package_dirs", "example", "base_mass", "base_inertia", "base_size", "mount",
               "lock_joints")
_EXAMPLE_ONLY = ("base_mass", "base_inertia", "base_size", "mount", "lock_joints")


# ---------------------------------------------------------------------------- validation of the file
def _robot_spec(value: Any, key: str, ctx: _Context, *, nominal: bool) -> dict[str, Any]:
    allowed = _ROBOT_KEYS + (("mass_scale",) if nominal else ())
    table = _table(value, key, ctx, allowed)
    out: dict[str, Any] = {}
    urdf = _string(table, "urdf", f"{key}.urdf", ctx, None)
    example = _string(table, "example", f"{key}.example", ctx, None)
    if urdf is not None and example is not None:
        raise ctx.error(key, "give either 'urdf' or 'example', not both")
    if urdf is None and example is None and not nominal:
        raise ctx.error(key, "missing 'urdf' (a file or a shipped name) or 'example' (an example-robot-data arm)")
    out["urdf"], out["example"] = urdf, example
    if "package_dirs" in table:
        if urdf is None:
            raise ctx.error(f"{key}.package_dirs", "applies only to a URDF ('urdf')")
        dirs = table["package_dirs"]
        dirs = [dirs] if isinstance(dirs, str) else dirs
        if not (isinstance(dirs, list) and all(isinstance(d, str) for d in dirs)):
            raise ctx.error(f"{key}.package_dirs", f"expected an array of folder names, got {_type_name(dirs)}")
        out["package_dirs"] = list(dirs)
    if example is None:
        for name in _EXAMPLE_ONLY:
            if name in table:
                raise ctx.error(f"{key}.{name}", "applies only to an example-robot-data arm ('example')")
    else:
        out["base_mass"] = _number(table, "base_mass", f"{key}.base_mass", ctx, DEFAULT_BASE_MASS, positive=True)
        inertia = table.get("base_inertia", list(DEFAULT_BASE_INERTIA))
        array = _array(inertia, f"{key}.base_inertia", ctx, ndim=(1, 2))
        if array.shape not in ((3,), (3, 3)):
            raise ctx.error(f"{key}.base_inertia", f"expected 3 principal moments or a 3x3 matrix, got {array.shape}")
        out["base_inertia"] = array.tolist()
        out["base_size"] = _number(table, "base_size", f"{key}.base_size", ctx, DEFAULT_BASE_SIZE, positive=True)
        mount = _table(table.get("mount", {}), f"{key}.mount", ctx, ("xyz", "rpy"))
        xyz = _array(mount.get("xyz", [0.0, 0.0, out["base_size"] / 2]), f"{key}.mount.xyz", ctx)
        rpy = _array(mount.get("rpy", [0.0, 0.0, 0.0]), f"{key}.mount.rpy", ctx)
        for name, array in (("xyz", xyz), ("rpy", rpy)):
            if array.shape != (3,):
                raise ctx.error(f"{key}.mount.{name}", f"expected 3 numbers, got {array.size}")
        out["mount"] = {"xyz": xyz.tolist(), "rpy": rpy.tolist()}
        lock = table.get("lock_joints")
        if lock is not None and not (isinstance(lock, list) and all(isinstance(j, str) for j in lock)):
            raise ctx.error(f"{key}.lock_joints", "expected an array of joint names")
        out["lock_joints"] = lock
    if nominal:
        out["mass_scale"] = _number(table, "mass_scale", f"{key}.mass_scale", ctx, 1.0, positive=True)
    return out


def _file_parameters(name: str) -> dict[str, Any] | None:
    """The declared parameters of preset ``name`` settable from a file (``None``: unknown or undeclared)."""
    declared = PARAMETERS.get(name) if name in CONTROLLERS else None
    return None if declared is None else {p.name: p for p in declared if p.kind != "object"}


def _controller_gain(key: str, value: Any, path: str, ctx: _Context, name: str, n: int | None = None) -> Any:
    """A shared gain of ``[controller]`` (a key of ``scenario.gains``), checked by its declaration."""
    gains = shared_gains()
    if key not in gains:
        own = _file_parameters(name) or {}
        if key in own:
            raise ctx.error(path, f"{key!r} is an option of controller {name!r}, not a shared gain; "
                                  "put it under [controller.options]")
        raise ctx.error(path, unknown_key_message(key, ["name", "options", *gains], "key under [controller]"))
    try:
        return gains[key].check(value, n)
    except ParameterError as error:
        raise ctx.error(path, error.problem) from None


def _switch_gain(key: str, value: Any, path: str, ctx: _Context) -> Any:
    """A shared gain of a switch event's ``gains`` table (``event[i].gains.KEY``), checked by its declaration."""
    gains = shared_gains()
    if key not in gains:
        raise ctx.error(path, unknown_key_message(key, list(gains), "shared gain"))
    try:
        return gains[key].check(value, None)
    except ParameterError as error:
        raise ctx.error(path, error.problem) from None


def _controller_option(key: str, value: Any, ctx: _Context, name: str, n: int | None = None) -> Any:
    """An option of ``[controller.options]``, checked by the declaration of the named preset (unchecked for a
    preset registered without declarations or an unknown name, which fails when the controller is built)."""
    declared = _file_parameters(name)
    if declared is None:
        return value
    path = f"controller.options.{key}"
    if key not in declared:
        python_only = [p.name for p in PARAMETERS[name] or () if p.kind == "object"]
        hint = f" ({key} can be set from Python only)" if key in python_only else ""
        raise ctx.error(path, unknown_key_message(key, declared, f"option of controller {name!r}") + hint)
    try:
        return declared[key].check(value, n)
    except ParameterError as error:
        raise ctx.error(path, error.problem) from None


def _controller_spec(value: Any, ctx: _Context) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ctx.error("controller", f"expected a table, got {_type_name(value)}")
    name = _string(value, "name", "controller.name", ctx)
    if is_reference(name):  # module:Class or path/to/file.py:Class (relative to this file): loaded and registered
        base_dir = None if ctx.source is None else Path(ctx.source).resolve().parent
        try:
            name = resolve_controller(name, base_dir)
        except ConfigurationError as error:
            raise ctx.error("controller.name", str(error)) from None
    out: dict[str, Any] = {"name": name}
    options = value.get("options", {})
    if not isinstance(options, Mapping):
        raise ctx.error("controller.options", f"expected a table, got {_type_name(options)}")
    out["options"] = {key: _plain(_controller_option(key, item, ctx, name)) for key, item in options.items()}
    out["gains"] = {}
    for key, gain in value.items():
        if key in ("name", "options"):
            continue
        if key == "gains" and isinstance(gain, Mapping):  # also accept a [controller.gains] table
            for sub, item in gain.items():
                out["gains"][sub] = _plain(_controller_gain(sub, item, f"controller.gains.{sub}", ctx, name))
            continue
        out["gains"][key] = _plain(_controller_gain(key, gain, f"controller.{key}", ctx, name))
    return out


def _trajectory_spec(value: Any, ctx: _Context) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ctx.error("trajectory", f"expected a table, got {_type_name(value)}")
    kind = _string(value, "kind", "trajectory.kind", ctx, choices=TRAJECTORY_KINDS)
    allowed: dict[str, tuple[str, ...]] = {
        "paper": ("kind",),
        "sines": ("kind", "amplitudes", "frequencies", "phases", "offset"),
        "quintic": ("kind", "start", "goal", "duration", "t0"),
    }
    table = _table(value, "trajectory", ctx, allowed[kind])
    out: dict[str, Any] = {"kind": kind}
    if kind == "sines":
        for name in ("amplitudes", "frequencies", "phases"):
            if table.get(name) is None:
                if name == "phases":
                    out[name] = None
                    continue
                raise ctx.error(f"trajectory.{name}", "missing (required for kind = 'sines')")
            out[name] = _array(table[name], f"trajectory.{name}", ctx, ndim=(1, 2)).tolist()
        offset = table.get("offset")
        out["offset"] = None if offset is None else _array(offset, "trajectory.offset", ctx).tolist()
    elif kind == "quintic":
        if "goal" not in table:
            raise ctx.error("trajectory.goal", "missing (required for kind = 'quintic')")
        out["goal"] = _array(table["goal"], "trajectory.goal", ctx).tolist()
        start = table.get("start")
        out["start"] = None if start is None else _array(start, "trajectory.start", ctx).tolist()
        out["duration"] = _number(table, "duration", "trajectory.duration", ctx, positive=True)
        out["t0"] = _number(table, "t0", "trajectory.t0", ctx, 0.0, nonnegative=True)
    return out


def _disturbance_spec(value: Any, key: str, ctx: _Context) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ctx.error(key, f"expected a table, got {_type_name(value)}")
    kind = _string(value, "kind", f"{key}.kind", ctx, choices=DISTURBANCE_KINDS)
    allowed: dict[str, tuple[str, ...]] = {
        "paper": ("kind", "amplitude", "reading"),
        "friction": ("kind", "viscous", "coulomb", "smoothing_velocity"),
        "random": ("kind", "amplitude", "seed", "hold"),
        "none": ("kind",),
    }
    table = _table(value, key, ctx, allowed[kind])
    out: dict[str, Any] = {"kind": kind}
    if kind == "paper":
        out["amplitude"] = _number(table, "amplitude", f"{key}.amplitude", ctx, 0.1)
        out["reading"] = _string(table, "reading", f"{key}.reading", ctx, "product", choices=("product", "sum"))
    elif kind == "friction":
        for name in ("viscous", "coulomb"):
            item = _vector_or_number(table.get(name, 0.0), f"{key}.{name}", ctx, nonnegative=True)
            out[name] = item.tolist() if isinstance(item, np.ndarray) else item
        out["smoothing_velocity"] = _number(table, "smoothing_velocity", f"{key}.smoothing_velocity", ctx, 1e-2,
                                            positive=True)
    elif kind == "random":
        if "amplitude" not in table:
            raise ctx.error(f"{key}.amplitude", "missing (required for kind = 'random')")
        item = _vector_or_number(table["amplitude"], f"{key}.amplitude", ctx, nonnegative=True)
        out["amplitude"] = item.tolist() if isinstance(item, np.ndarray) else item
        out["seed"] = _number(table, "seed", f"{key}.seed", ctx, 0, integer=True, nonnegative=True)
        out["hold"] = _number(table, "hold", f"{key}.hold", ctx, 0.05, positive=True)
    return out


def _wrench_spec(value: Any, key: str, ctx: _Context) -> dict[str, Any]:
    """One ``[[wrench]]`` table (see :mod:`ffsr_pin.dynamics.wrenches`); the frame is checked against the
    robot later."""
    if not isinstance(value, Mapping):
        raise ctx.error(key, f"expected a table, got {_type_name(value)}")
    kind = _string(value, "kind", f"{key}.kind", ctx, choices=WRENCH_KINDS)
    common = ("frame", "frame_of_expression", "kind")
    allowed = {"constant": ("value",), "pulse": ("value", "t0", "t1"),
               "sines": ("amplitudes", "frequencies", "phases")}
    table = _table(value, key, ctx, common + allowed[kind])
    out: dict[str, Any] = {
        "frame": _string(table, "frame", f"{key}.frame", ctx),
        "frame_of_expression": _string(table, "frame_of_expression", f"{key}.frame_of_expression", ctx, "world",
                                       choices=FRAMES_OF_EXPRESSION),
        "kind": kind,
    }
    for name in allowed[kind]:
        path = f"{key}.{name}"
        if name in ("t0", "t1"):
            out[name] = _number(table, name, path, ctx)
        elif name == "phases" and table.get(name) is None:
            out[name] = None
        elif name not in table:
            raise ctx.error(path, f"missing (required for kind = {kind!r})")
        else:
            out[name] = _array(table[name], path, ctx, ndim=(1, 2) if name == "amplitudes" else (1,)).tolist()
    try:
        wrench_from_spec(out)  # shapes (6,), (K, 6), (K,), t0 < t1: the library's own checks
    except FfsrPinError as error:
        raise ctx.error(key, str(error)) from None
    return out


def wrench_from_spec(spec: Mapping[str, Any]) -> FrameWrench:
    """The :class:`~ffsr_pin.dynamics.wrenches.FrameWrench` of one validated ``[[wrench]]`` table."""
    frame, expressed, kind = spec["frame"], spec["frame_of_expression"], spec["kind"]
    if kind == "constant":
        return ConstantWrench(frame, spec["value"], frame_of_expression=expressed)
    if kind == "pulse":
        return PulseWrench(frame, spec["value"], spec["t0"], spec["t1"], frame_of_expression=expressed)
    return SineWrench(frame, spec["amplitudes"], spec["frequencies"], spec["phases"], frame_of_expression=expressed)


def validate_spec(raw: Mapping[str, Any], *, source: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Validate a parsed scenario (e.g. from :mod:`tomllib`) and fill in the defaults.

    Checks every key, type and sign that does not need the robot; the
    dimensions are checked by :func:`scenario_from_spec`. Idempotent: the
    output is a valid input.

    Args:
        raw: the parsed file.
        source: the file, named in messages.

    Returns:
        A plain dictionary with the tables of the module docstring, defaults filled in.

    Raises:
        ConfigurationError: ``"FILE: KEY: problem"``.
    """
    ctx = _Context(None if source is None else os.fspath(source))
    top = _table(raw, "", ctx, _TOP_KEYS)
    has_task = top.get("task") is not None  # a [task] table (task_space.config) replaces [trajectory]
    has_plan = top.get("plan") is not None  # so does a [plan] table (scenario.files.plan)
    for key in ("robot", "controller", "trajectory", "simulation"):
        if key not in top and not (key == "trajectory" and (has_task or has_plan)):
            raise ctx.error(key, f"missing [{key}] table (required)")
    stem = Path(ctx.source).stem if ctx.source else "scenario"
    spec: dict[str, Any] = {
        "name": _string(top, "name", "name", ctx, stem),
        "description": _string(top, "description", "description", ctx, ""),
        "robot": _robot_spec(top["robot"], "robot", ctx, nominal=False),
        "nominal": None if top.get("nominal") is None else _robot_spec(top["nominal"], "nominal", ctx, nominal=True),
        "controller": _controller_spec(top["controller"], ctx),
        "trajectory": None if has_task or has_plan else _trajectory_spec(top["trajectory"], ctx),
    }
    if has_plan:
        from .plan import plan_spec

        for other in ("trajectory", "task"):
            if top.get(other) is not None:
                raise ctx.error("plan", f"give either [plan] (a planned motion) or [{other}], not both")
        spec["plan"] = plan_spec(top["plan"], ctx)
    if has_task:
        from .task import task_spec

        if top.get("trajectory") is not None:
            raise ctx.error("task", "give either [task] (a task-space reference) or [trajectory], not both")
        spec["task"] = task_spec(top["task"], ctx)
    disturbance = top.get("disturbance", [])
    parts = disturbance if isinstance(disturbance, list) else [disturbance]
    spec["disturbance"] = [_disturbance_spec(part, f"disturbance[{i}]" if isinstance(disturbance, list)
                                             else "disturbance", ctx) for i, part in enumerate(parts)]
    wrenches = top.get("wrench", [])
    wrench_parts = wrenches if isinstance(wrenches, list) else [wrenches]
    spec["wrench"] = [_wrench_spec(part, f"wrench[{i}]" if isinstance(wrenches, list) else "wrench", ctx)
                      for i, part in enumerate(wrench_parts)]
    initial = _table(top.get("initial", {}), "initial", ctx, ("q", "dq"))
    spec["initial"] = {k: (None if initial.get(k) is None else _array(initial[k], f"initial.{k}", ctx).tolist())
                       for k in ("q", "dq")}
    spec["target"] = None if top.get("target") is None else target_spec(top["target"], ctx)
    spec["event"] = [] if top.get("event") is None else event_specs(top["event"], ctx, _trajectory_spec,
                                                                      _switch_gain)
    sim = _table(top["simulation"], "simulation", ctx,
                 ("duration", "control_period", "integrator", "substeps", "max_joint_velocity", "record_f",
                  "joint_friction", "torque_limits"))
    duration = _number(sim, "duration", "simulation.duration", ctx, positive=True)
    dt = _number(sim, "control_period", "simulation.control_period", ctx, 1e-3, positive=True)
    try:
        control_periods(duration, dt)
    except ConfigurationError as error:
        raise ctx.error("simulation.duration", str(error)) from None
    flags = {}
    for key in ("record_f", "joint_friction"):
        flags[key] = sim.get(key, False)
        if not isinstance(flags[key], bool):
            raise ctx.error(f"simulation.{key}", f"expected a boolean, got {_type_name(flags[key])}")
    limits = sim.get("torque_limits")
    if limits is not None and limits != "urdf":
        if isinstance(limits, str):
            raise ctx.error("simulation.torque_limits", f"expected \"urdf\" or an array [N m], got {limits!r}")
        limits = _array(limits, "simulation.torque_limits", ctx)
        if (limits <= 0).any():
            raise ctx.error("simulation.torque_limits", f"every limit must be > 0 N m, got {limits.tolist()}")
        limits = limits.tolist()
    spec["simulation"] = {
        "duration": duration,
        "control_period": dt,
        "integrator": _string(sim, "integrator", "simulation.integrator", ctx, "rk4", choices=tuple(INTEGRATORS)),
        "substeps": _number(sim, "substeps", "simulation.substeps", ctx, 1, integer=True, positive=True),
        "max_joint_velocity": _number(sim, "max_joint_velocity", "simulation.max_joint_velocity", ctx, 1e3,
                                      positive=True),
        **flags,
        "torque_limits": limits,
    }
    return spec


def load_spec(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate a scenario file (see the module docstring for its keys).

    Raises:
        ConfigurationError: missing file, invalid TOML, or an invalid key
            (the message names the file and the key).
    """
    source = os.fspath(path)
    try:
        with open(source, "rb") as stream:
            raw = tomllib.load(stream)
    except FileNotFoundError:
        raise ConfigurationError(f"{source}: no such scenario file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigurationError(f"{source}: cannot read the file ({error})") from None
    except tomllib.TOMLDecodeError as error:
        raise ConfigurationError(f"{source}: invalid TOML: {error}") from None
    return validate_spec(raw, source=source)


# ---------------------------------------------------------------------------- building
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
        robot_spec: the table (from :func:`validate_spec`).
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
        mount = robot_spec.get("mount") or {"xyz": [0.0, 0.0, robot_spec["base_size"] / 2], "rpy": [0.0, 0.0, 0.0]}
        placement = pin.SE3(pin.rpy.rpyToMatrix(np.array(mount["rpy"], dtype=float)),
                            np.array(mount["xyz"], dtype=float))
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


def _sized(value: Any, n: int, key: str, ctx: _Context) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (n,):
        raise ctx.error(key, f"has {array.size} entries, the robot has {n} joints")
    return array


def _trajectory(spec: Mapping[str, Any], n: int, q0: np.ndarray, ctx: _Context) -> Trajectory:
    kind = spec["kind"]
    if kind == "paper":
        if n != 2:
            raise ctx.error("trajectory.kind", f"the paper's trajectory is for 2 joints, the robot has {n}")
        return paper_trajectory()
    if kind == "sines":
        arrays = {}
        for name in ("amplitudes", "frequencies", "phases"):
            if spec.get(name) is None:
                continue
            array = np.asarray(spec[name], dtype=float)
            array = array.reshape(-1, 1) if array.ndim == 1 else array
            if array.shape[0] != n:
                raise ctx.error(f"trajectory.{name}", f"has {array.shape[0]} rows (joints), the robot has {n}")
            arrays[name] = array
        for name in ("frequencies", "phases"):
            if name in arrays and arrays[name].shape != arrays["amplitudes"].shape:
                raise ctx.error(f"trajectory.{name}",
                                f"shape {arrays[name].shape} differs from amplitudes {arrays['amplitudes'].shape}")
        offset = None if spec.get("offset") is None else _sized(spec["offset"], n, "trajectory.offset", ctx)
        return SumOfSines(arrays["amplitudes"], arrays["frequencies"], arrays.get("phases"), offset)
    start = q0 if spec.get("start") is None else _sized(spec["start"], n, "trajectory.start", ctx)
    goal = _sized(spec["goal"], n, "trajectory.goal", ctx)
    return QuinticPointToPoint(start, goal, spec["duration"], spec["t0"])


def _per_joint(value: Any, n: int, key: str, ctx: _Context) -> float | np.ndarray:
    return float(value) if np.ndim(value) == 0 else _sized(value, n, key, ctx)


def _disturbance(parts: list[dict[str, Any]], n: int, ctx: _Context) -> Disturbance | None:
    built: list[Disturbance] = []
    for i, part in enumerate(parts):
        key = "disturbance" if len(parts) == 1 else f"disturbance[{i}]"
        kind = part["kind"]
        if kind == "paper":
            built.append(PaperDisturbance(part["amplitude"], reading=part["reading"]))
        elif kind == "friction":
            built.append(Friction(_per_joint(part["viscous"], n, f"{key}.viscous", ctx),
                                  _per_joint(part["coulomb"], n, f"{key}.coulomb", ctx),
                                  part["smoothing_velocity"]))
        elif kind == "random":
            built.append(BoundedRandom(_per_joint(part["amplitude"], n, f"{key}.amplitude", ctx), n,
                                       seed=part["seed"], hold=part["hold"]))
    if not built:
        return None
    return built[0] if len(built) == 1 else SumOfDisturbances(built)


def scenario_from_spec(spec: Mapping[str, Any], *, base_dir: str | os.PathLike[str] = ".",
                       source: str | os.PathLike[str] | None = None,
                       package_dirs: Sequence[str] = ()) -> Scenario:
    """Build the :class:`~ffsr_pin.scenario.presets.Scenario` of a spec, checking dimensions against the robot.

    The controller is not built here (see :func:`controller_from_spec`): a
    scenario can be run with any registered controller.

    Args:
        spec: from :func:`load_spec` or :func:`validate_spec` (validated again here).
        base_dir: directory against which relative URDF paths are resolved.
        source: the file, named in messages.
        package_dirs: folders searched first for ``package://`` meshes (see :func:`robot_from_spec`).

    Raises:
        ConfigurationError: ``"FILE: KEY: problem"``.
    """
    ctx = _Context(None if source is None else os.fspath(source))
    spec = validate_spec(spec, source=source)
    try:
        robot = robot_from_spec(spec["robot"], base_dir=base_dir, package_dirs=package_dirs)
    except FfsrPinError as error:
        raise ctx.error("robot", str(error)) from None
    try:
        nominal = robot_from_spec(spec["nominal"] or {}, base_dir=base_dir, like=robot, package_dirs=package_dirs)
    except FfsrPinError as error:
        raise ctx.error("nominal", str(error)) from None
    n = robot.n
    if nominal.n != n:
        raise ctx.error("nominal", f"has {nominal.n} joints, the robot has {n}")
    for i, part in enumerate(spec["wrench"]):  # the frames exist on this robot (close names suggested)
        try:
            frame_index(robot.model, part["frame"])
        except UnknownFrameError as error:
            raise ctx.error(f"wrench[{i}].frame", str(error)) from None
    q0 = np.zeros(n) if spec["initial"]["q"] is None else _sized(spec["initial"]["q"], n, "initial.q", ctx)
    dq0 = np.zeros(n) if spec["initial"]["dq"] is None else _sized(spec["initial"]["dq"], n, "initial.dq", ctx)
    controller = spec["controller"]
    gains: dict[str, Any] = dict(PAPER_GAINS)
    for key, value in controller["gains"].items():
        gains[key] = _controller_gain(key, value, f"controller.{key}", ctx, controller["name"], n)
    for key, value in controller["options"].items():  # their joint dimensions, before anything runs
        _controller_option(key, value, ctx, controller["name"], n)
    trajectory: Trajectory
    target = None if spec.get("target") is None else build_target(spec["target"], ctx,
                                                                  lambda name: resolve_urdf(name, base_dir))
    if spec.get("plan") is not None:
        if np.any(dq0 != 0.0):
            raise ctx.error("initial.dq", "a [plan] starts at rest: the initial joint rates must be zero")
        trajectory = _plan_trajectory(spec, robot, q0, ctx, target)
    elif spec.get("task") is not None:
        trajectory = _task_trajectory(spec, robot, q0, ctx)
    else:
        trajectory = _trajectory(spec["trajectory"], n, q0, ctx)
    scenario = Scenario(
        robot=robot,
        nominal=nominal,
        trajectory=trajectory,
        disturbance=_disturbance(spec["disturbance"], n, ctx),
        t_final=spec["simulation"]["duration"],
        dt=spec["simulation"]["control_period"],
        q0=q0,
        dq0=dq0,
        gains=gains,
        name=spec["name"],
    )
    if controller["options"]:  # the named controller's [controller.options]: it is built with them under that name
        scenario.controller_options = {controller["name"]: dict(controller["options"])}
    limits = spec["simulation"].get("torque_limits")
    if limits is not None:  # its size, and for "urdf" that both robots state effort limits
        for which, model in (("robot", robot), ("nominal", nominal)):
            try:
                torque_limits(model, limits, argument="simulation.torque_limits")
            except (ConfigurationError, ShapeError) as error:
                raise ctx.error("simulation.torque_limits", f"{which}: {error}") from None
        scenario.torque_limits = limits if limits == "urdf" else np.array(limits, dtype=float)
    if spec.get("target") is not None or spec.get("event"):
        scenario.target = target
        scenario.events = build_events(spec.get("event") or [], robot, ctx,
                                       lambda part, where: _trajectory(part, n, q0, where))
        if scenario.target is None and any(e["kind"] == "capture" or e["distance"] is not None
                                           for e in spec["event"]):
            raise ctx.error("event", "a capture or a 'distance' trigger needs a [target] table")
    return scenario


def _task_trajectory(spec: Mapping[str, Any], robot: SpaceRobot, q0: np.ndarray, ctx: _Context) -> Trajectory:
    from .task import task_trajectory

    return task_trajectory(spec["task"], robot, q0, spec["simulation"]["duration"], ctx)


def _plan_trajectory(spec: Mapping[str, Any], robot: SpaceRobot, q0: np.ndarray, ctx: _Context,
                     target: Target | None) -> Trajectory:
    """The solved plan's trajectory (``trajectory.plan`` is the :class:`~ffsr_pin.planning.Plan`); a goal on
    ``target`` is predicted with the run's own step (control period / substeps) and integrator."""
    from .plan import plan_from_spec

    sim = spec["simulation"]
    plan = plan_from_spec(spec["plan"], robot, q0, ctx, target=target,
                          h=sim["control_period"] / sim["substeps"], integrator=sim["integrator"])
    if plan.duration > spec["simulation"]["duration"] + 1e-12:
        raise ctx.error("simulation.duration", f"{spec['simulation']['duration']:g} s is shorter than the plan "
                                               f"({plan.duration:g} s)")
    return plan.trajectory


def controller_from_spec(spec: Mapping[str, Any], scenario: Scenario, name: str | None = None, *,
                         source: str | os.PathLike[str] | None = None) -> Controller:
    """A fresh controller: ``name`` (default: the file's ``controller.name``) from the registry.

    The file's ``[controller.options]`` are passed to the factory only for the
    controller the file names; gains are shared through ``scenario.gains``. With a ``[plan]``, a
    pure-feedback controller (:data:`ffsr_pin.planning.FEEDFORWARD_CONTROLLERS`) gets the planned
    torques as feed-forward (:class:`ffsr_pin.planning.WithFeedforward`).

    Raises:
        ConfigurationError: unknown name (``controller.name``), a parameter the controller refuses
            (``controller.KEY`` or ``controller.options.KEY``), or a failed build (``controller``);
            the message names the file.
    """
    ctx = _Context(None if source is None else os.fspath(source))
    own = spec["controller"]["name"]
    try:  # a preset, an entry point, or module:Class / path/to/file.py:Class (relative to the working directory)
        chosen = resolve_controller(own if name is None else name)
    except ConfigurationError as error:
        raise ctx.error("controller.name" if name is None else "controller", str(error)) from None
    options = dict(spec["controller"]["options"]) if chosen == own else {}
    try:
        controller = scenario.controller(chosen, **options)
    except ParameterError as error:  # checked when the file was read; here for a spec edited in Python
        key = error.key.removeprefix("gains.")
        path = f"controller.options.{key}" if key in options else f"controller.{key}"
        raise ctx.error(path, f"controller {chosen!r}: {error.problem}") from None
    except FfsrPinError as error:
        raise ctx.error("controller", f"cannot build controller {chosen!r}: {error}") from None
    plan = getattr(scenario.trajectory, "plan", None)
    if plan is not None and spec.get("plan") is not None:
        from ...planning import FEEDFORWARD_CONTROLLERS, WithFeedforward

        if chosen in FEEDFORWARD_CONTROLLERS:
            return WithFeedforward(plan.trajectory.torque, controller)
    return controller


def run_options(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword options of :func:`~ffsr_pin.simulate` (beyond the scenario's own) from ``[simulation]``."""
    sim = spec["simulation"]
    options = {k: sim[k] for k in ("integrator", "substeps", "max_joint_velocity", "record_f", "joint_friction")}
    if spec.get("wrench"):
        options["wrenches"] = [wrench_from_spec(part) for part in spec["wrench"]]
    return options


def load_scenario(path: str | os.PathLike[str], *, package_dirs: Sequence[str] = ()) -> Scenario:
    """Read, validate and build the scenario of a TOML file (relative URDF paths from its directory).

    ``package_dirs`` are searched first for ``package://`` meshes (see :func:`robot_from_spec`).

    Raises:
        ConfigurationError: naming the file and the key.
    """
    spec = load_spec(path)
    return scenario_from_spec(spec, base_dir=Path(path).resolve().parent, source=path, package_dirs=package_dirs)
