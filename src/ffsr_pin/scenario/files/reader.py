r"""Scenario files: a TOML description of a closed-loop run, validated on load.

Every table of a scenario file is declared once (:mod:`ffsr_pin.scenario.files.schema`): the plant and
the run in :mod:`~ffsr_pin.scenario.files.tables` (``[robot]``, ``[nominal]``, ``[trajectory]``,
``[[disturbance]]``, ``[[wrench]]``, ``[initial]``, ``[simulation]``), ``[target]`` and ``[[event]]`` in
:mod:`~ffsr_pin.scenario.files.events`, ``[task]`` in :mod:`~ffsr_pin.scenario.files.task`, ``[plan]`` in
:mod:`~ffsr_pin.scenario.files.plan`; ``[controller]`` takes the registry's declared parameters
(:mod:`ffsr_pin.control.parameters`). The key list of ``docs/cli.md`` is generated from these declarations
(:func:`key_list`). Every key is checked: an unknown key, a wrong type, a gain that is not positive, a gain
matrix that is not symmetric positive definite, a value out of its declared bounds or an array with the wrong
number of joints raises :class:`~ffsr_pin.ConfigurationError` naming the file and the key
(``FILE: TABLE.KEY: problem``).

.. code-block:: toml

    [robot]
    urdf = "two_link"
    [controller]
    name = "paper"                     # a registered preset, module:Class or path/to/file.py:Class
    Kp = 20.0                          # shared gains; [controller.options]: the preset's own parameters
    [trajectory]
    kind = "paper"
    [simulation]
    duration = 10.0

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

from ...control.base import Controller
from ...control.parameters import ParameterError, unknown_key_message
from ...control.registry import CONTROLLERS, PARAMETERS, is_reference, resolve_controller, shared_gains
from ...dynamics.wrenches import frame_index
from ...exceptions import ConfigurationError, FfsrPinError, ShapeError, UnknownFrameError
from ...model.robot import SpaceRobot
from ...sim.options import SimOptions
from ...sim.plant import torque_limits
from ...sim.target import Target
from ...trajectories import Trajectory
from ..presets import PAPER_GAINS, Scenario
from .events import EVENT, TARGET, build_events, event_specs
from .schema import Key, Table, described, joint_arrays, read_table, table_keys
from .tables import (
    DISTURBANCE,
    DISTURBANCE_KINDS,
    INITIAL,
    NOMINAL,
    ROBOT,
    SHIPPED_URDFS,
    SIMULATION,
    TRAJECTORY,
    TRAJECTORY_KINDS,
    WRENCH,
    WRENCH_KINDS,
    disturbance_from_parts,
    resolve_urdf,
    robot_from_spec,
    wrench_from_spec,
)
from .values import Context, plain, read_string, type_name

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["DISTURBANCE_KINDS", "SCENARIO", "SHIPPED_URDFS", "TRAJECTORY_KINDS", "WRENCH_KINDS",
           "controller_from_spec", "key_list", "load_scenario", "load_spec", "resolve_urdf", "robot_from_spec",
           "run_options", "scenario_from_spec", "validate_spec", "wrench_from_spec"]


# ---------------------------------------------------------------------------- [controller]
def _file_parameters(name: str) -> dict[str, Any] | None:
    """The declared parameters of preset ``name`` settable from a file (``None``: unknown or undeclared)."""
    declared = PARAMETERS.get(name) if name in CONTROLLERS else None
    return None if declared is None else {p.name: p for p in declared if p.kind != "object"}


def _controller_gain(key: str, value: Any, path: str, ctx: Context, name: str, n: int | None = None) -> Any:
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


def _controller_option(key: str, value: Any, ctx: Context, name: str, n: int | None = None) -> Any:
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


def _controller_spec(value: Any, path: str, ctx: Context) -> dict[str, Any]:
    """``[controller]``: its keys are the registry's declared parameters (:mod:`ffsr_pin.control.parameters`)."""
    if not isinstance(value, Mapping):
        raise ctx.error(path, f"expected a table, got {type_name(value)}")
    name = read_string(value, "name", "controller.name", ctx)
    if is_reference(name):  # module:Class or path/to/file.py:Class (relative to this file): loaded and registered
        base_dir = None if ctx.source is None else Path(ctx.source).resolve().parent
        try:
            name = resolve_controller(name, base_dir)
        except ConfigurationError as error:
            raise ctx.error("controller.name", str(error)) from None
    out: dict[str, Any] = {"name": name}
    options = value.get("options", {})
    if not isinstance(options, Mapping):
        raise ctx.error("controller.options", f"expected a table, got {type_name(options)}")
    out["options"] = {key: plain(_controller_option(key, item, ctx, name)) for key, item in options.items()}
    out["gains"] = {}
    for key, gain in value.items():
        if key in ("name", "options"):
            continue
        if key == "gains" and isinstance(gain, Mapping):  # also accept a [controller.gains] table
            for sub, item in gain.items():
                out["gains"][sub] = plain(_controller_gain(sub, item, f"controller.gains.{sub}", ctx, name))
            continue
        out["gains"][key] = plain(_controller_gain(key, gain, f"controller.{key}", ctx, name))
    return out


# ---------------------------------------------------------------------------- the file
def _task_spec(value: Any, path: str, ctx: Context) -> dict[str, Any]:
    from .task import TASK  # task-space paths: read only by a file that has a [task]

    return read_table(TASK, value, path, ctx)


def _plan_spec(value: Any, path: str, ctx: Context) -> dict[str, Any]:
    from .plan import PLAN  # the planning layer: read only by a file that has a [plan]

    return read_table(PLAN, value, path, ctx)


def _one_reference(out: dict[str, Any], path: str, ctx: Context) -> None:
    """Exactly one of [trajectory], [task] (a task-space reference) and [plan] (a planned motion); the name."""
    if out["plan"] is not None:
        for other in ("trajectory", "task"):
            if out[other] is not None:
                raise ctx.error("plan", f"give either [plan] (a planned motion) or [{other}], not both")
    if out["task"] is not None and out["trajectory"] is not None:
        raise ctx.error("task", "give either [task] (a task-space reference) or [trajectory], not both")
    if out["trajectory"] is None and out["task"] is None and out["plan"] is None:
        raise ctx.error("trajectory", "missing [trajectory] table (required)")
    if out["name"] is None:
        out["name"] = Path(ctx.source).stem if ctx.source else "scenario"


def _required(name: str) -> str:
    return f"missing [{name}] table (required)"


#: The whole file: its top-level keys and tables, in the order of the key list.
SCENARIO = Table("", (
    Key("name", "string", None, doc="optional label (default: the file name)", example="paper_two_link"),
    Key("description", "string", "", doc="optional"),
    Key("robot", "table", table=ROBOT, missing=_required("robot")),
    Key("nominal", "table", None, table=NOMINAL),
    Key("controller", "custom", doc="a registered preset, module:Class or path/to/file.py:Class",
        read=_controller_spec, missing=_required("controller")),
    Key("trajectory", "table", None, table=TRAJECTORY),
    Key("task", "custom", None, doc="instead of [trajectory]: a task-space reference", read=_task_spec),
    Key("plan", "custom", None, doc="instead of [trajectory]: a planned motion", read=_plan_spec),
    Key("disturbance", "tables", [], table=DISTURBANCE),
    Key("wrench", "tables", [], table=WRENCH),
    Key("initial", "table", {}, table=INITIAL),
    Key("target", "table", None, table=TARGET),
    Key("event", "custom", [], doc="events during the run (each event[i], also a single table)",
        read=lambda value, path, ctx: event_specs(value, ctx)),
    Key("simulation", "table", table=SIMULATION, missing=_required("simulation")),
), rules=(_one_reference,), header=False)


def key_list() -> str:
    """Every table and key of a scenario file, from the declarations (the key list of ``docs/cli.md``)."""
    from .plan import PLAN
    from .task import TASK

    controller = "\n".join([
        "[controller]                       # the registry's declared parameters (docs/controllers.md)",
        'name = "paper"                     # a registered preset, module:Class or path/to/file.py:Class',
        "Kp = 20.0                          # shared gains (registry.shared_gains): scalar > 0, (n,) or (n, n)",
        "[controller.options]               # the named preset's own parameters (registry.PARAMETERS)"])
    labels = Table("", SCENARIO.keys[:2], header=False)  # name, description; then the tables in file order
    tables = [labels, ROBOT, NOMINAL, None, TRAJECTORY, TASK, PLAN, DISTURBANCE, WRENCH, INITIAL, SIMULATION,
              TARGET, EVENT]
    return "\n\n".join(controller if table is None else described([table]) for table in tables)


def accepted_tables() -> dict[str, tuple[str, ...]]:
    """``table -> its declared keys`` for every table of a scenario file (for tests and tools)."""
    from .plan import PLAN
    from .task import TASK

    out = table_keys(SCENARIO, "(top level)")
    for table in (TASK, PLAN, EVENT):
        out.update(table_keys(table))
    return out


def validate_spec(raw: Mapping[str, Any], *, source: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Validate a parsed scenario (e.g. from :mod:`tomllib`) and fill in the defaults.

    Checks every key, type and sign that does not need the robot (by the declarations, :data:`SCENARIO`);
    the dimensions are checked by :func:`scenario_from_spec`. Idempotent: the output is a valid input.

    Args:
        raw: the parsed file.
        source: the file, named in messages.

    Returns:
        A plain dictionary with the tables of the key list, defaults filled in.

    Raises:
        ConfigurationError: ``"FILE: KEY: problem"``.
    """
    return read_table(SCENARIO, raw, "", Context(None if source is None else os.fspath(source)))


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
def _robots(spec: Mapping[str, Any], base_dir: str | os.PathLike[str], package_dirs: Sequence[str],
            ctx: Context) -> tuple[SpaceRobot, SpaceRobot]:
    """The true robot and the nominal model; the wrenches' frames checked on the robot."""
    try:
        robot = ROBOT.build(spec["robot"], base_dir=base_dir, package_dirs=package_dirs)
    except FfsrPinError as error:
        raise ctx.error("robot", str(error)) from None
    try:
        nominal = NOMINAL.build(spec["nominal"] or {}, base_dir=base_dir, like=robot, package_dirs=package_dirs)
    except FfsrPinError as error:
        raise ctx.error("nominal", str(error)) from None
    if nominal.n != robot.n:
        raise ctx.error("nominal", f"has {nominal.n} joints, the robot has {robot.n}")
    for i, part in enumerate(spec["wrench"]):  # the frames exist on this robot (close names suggested)
        try:
            frame_index(robot.model, part["frame"])
        except UnknownFrameError as error:
            raise ctx.error(f"wrench[{i}].frame", str(error)) from None
    return robot, nominal


def _gains(controller: Mapping[str, Any], n: int, ctx: Context) -> dict[str, Any]:
    """The scenario's shared gains (the paper's, overridden by the file's), every joint dimension checked."""
    gains: dict[str, Any] = dict(PAPER_GAINS)
    for key, value in controller["gains"].items():
        gains[key] = _controller_gain(key, value, f"controller.{key}", ctx, controller["name"], n)
    for key, value in controller["options"].items():  # their joint dimensions, before anything runs
        _controller_option(key, value, ctx, controller["name"], n)
    return gains


def _reference(spec: Mapping[str, Any], robot: SpaceRobot, q0: np.ndarray, dq0: np.ndarray, ctx: Context,
               target: Target | None) -> Trajectory:
    if spec.get("plan") is not None:
        if np.any(dq0 != 0.0):
            raise ctx.error("initial.dq", "a [plan] starts at rest: the initial joint rates must be zero")
        return _plan_trajectory(spec, robot, q0, ctx, target)
    if spec.get("task") is not None:
        from .task import TASK

        return TASK.build(spec["task"], robot=robot, q0=q0, t_final=spec["simulation"]["duration"], ctx=ctx)
    return TRAJECTORY.build(spec["trajectory"], n=robot.n, q0=q0, path="trajectory", ctx=ctx)


def _torque_limits(limits: Any, robots: Mapping[str, SpaceRobot], ctx: Context) -> Any:
    """``[simulation] torque_limits``: its size, and for ``"urdf"`` that both robots state effort limits."""
    for which, model in robots.items():
        try:
            torque_limits(model, limits, argument="simulation.torque_limits")
        except (ConfigurationError, ShapeError) as error:
            raise ctx.error("simulation.torque_limits", f"{which}: {error}") from None
    return limits if limits == "urdf" else np.array(limits, dtype=float)


def scenario_from_spec(spec: Mapping[str, Any], *, base_dir: str | os.PathLike[str] = ".",
                       source: str | os.PathLike[str] | None = None,
                       package_dirs: Sequence[str] = ()) -> Scenario:
    """Build the :class:`~ffsr_pin.scenario.presets.Scenario` of a spec, checking dimensions against the robot.

    Each table is built by its declaration's constructor (:meth:`~ffsr_pin.scenario.files.schema.Table.build`).
    The controller is not built here (see :func:`controller_from_spec`): a scenario can be run with any
    registered controller.

    Args:
        spec: from :func:`load_spec` or :func:`validate_spec` (validated again here).
        base_dir: directory against which relative URDF paths are resolved.
        source: the file, named in messages.
        package_dirs: folders searched first for ``package://`` meshes (see :func:`robot_from_spec`).

    Raises:
        ConfigurationError: ``"FILE: KEY: problem"``.
    """
    ctx = Context(None if source is None else os.fspath(source))
    spec = validate_spec(spec, source=source)
    robot, nominal = _robots(spec, base_dir, package_dirs, ctx)
    n = robot.n
    q0, dq0 = INITIAL.build(spec["initial"], n=n, path="initial", ctx=ctx)
    gains = _gains(spec["controller"], n, ctx)
    target = None if spec["target"] is None else TARGET.build(spec["target"], ctx=ctx,
                                                              resolve_urdf=lambda name: resolve_urdf(name, base_dir))
    scenario = Scenario(robot=robot, nominal=nominal, trajectory=_reference(spec, robot, q0, dq0, ctx, target),
                        disturbance=disturbance_from_parts(spec["disturbance"], n, ctx),
                        t_final=spec["simulation"]["duration"], dt=spec["simulation"]["control_period"],
                        q0=q0, dq0=dq0, gains=gains, name=spec["name"],
                        options=SimOptions.from_mapping(run_options(spec), where="simulation"))
    if spec["controller"]["options"]:  # the named controller's [controller.options]: built with them under that name
        scenario.controller_options = {spec["controller"]["name"]: dict(spec["controller"]["options"])}
    joint_arrays(SIMULATION, spec["simulation"], n, "simulation", ctx)
    limits = spec["simulation"]["torque_limits"]
    if limits is not None:
        scenario.torque_limits = _torque_limits(limits, {"robot": robot, "nominal": nominal}, ctx)
    if spec["target"] is not None or spec["event"]:
        scenario.target = target
        scenario.events = build_events(spec["event"], robot, ctx, q0)
        if scenario.target is None and any(e["kind"] == "capture" or e.get("distance") is not None
                                           for e in spec["event"]):
            raise ctx.error("event", "a capture or a 'distance' trigger needs a [target] table")
    return scenario


def _plan_trajectory(spec: Mapping[str, Any], robot: SpaceRobot, q0: np.ndarray, ctx: Context,
                     target: Target | None) -> Trajectory:
    """The solved plan's trajectory (``trajectory.plan`` is the :class:`~ffsr_pin.planning.Plan`); a goal on
    ``target`` is predicted with the run's own step (control period / substeps) and integrator."""
    from .plan import PLAN

    sim = spec["simulation"]
    plan = PLAN.build(spec["plan"], robot=robot, q0=q0, ctx=ctx, target=target,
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
    ctx = Context(None if source is None else os.fspath(source))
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
    """Keyword options of :func:`~ffsr_pin.simulate` (beyond the scenario's own) from ``[simulation]``
    (:data:`~ffsr_pin.scenario.files.tables.SIMULATE_OPTIONS`) and the ``[[wrench]]`` tables."""
    options = SIMULATION.build(spec["simulation"])
    if spec.get("wrench"):
        options["wrenches"] = [WRENCH.build(part) for part in spec["wrench"]]
    return options


def load_scenario(path: str | os.PathLike[str], *, package_dirs: Sequence[str] = ()) -> Scenario:
    """Read, validate and build the scenario of a TOML file (relative URDF paths from its directory).

    ``package_dirs`` are searched first for ``package://`` meshes (see :func:`robot_from_spec`).

    Raises:
        ConfigurationError: naming the file and the key.
    """
    spec = load_spec(path)
    return scenario_from_spec(spec, base_dir=Path(path).resolve().parent, source=path, package_dirs=package_dirs)
