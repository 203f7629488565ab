r"""The ``[plan]`` table of a scenario file: a motion planned with Crocoddyl instead of ``[trajectory]``.

.. code-block:: toml

    [plan]
    frame = "panda_hand_tcp"          # the goal frame (default: SpaceRobot.end_effector_frame)
    goal_position = [0.64, 0.2, 1.14] # [m], world (the base starts at the origin, identity)
    goal_orientation = "free"         # "free" (default), "hold" (the frame's initial orientation),
                                      #   or a unit quaternion [x, y, z, w] (world)
    # goal_velocity = [0.0, 0.0, 0.0] # [m/s], the frame's world velocity at the end (default: the
                                      #   joints at rest, costed by objective.final_rest)
    # goal = "target"                 # instead of goal_position / goal_velocity: the [target]'s grasp
                                      #   point, position and world velocity at t = duration, predicted
                                      #   by its own torque-free motion (a capture approach)
    duration = 3.0                    # [s], a whole number of steps
    step = 0.025                      # [s], knot spacing (a whole number of control periods)
    max_iterations = 300              # Box-FDDP iterations at most
    torque_limits = "urdf"            # "urdf" (the URDF's effort limits), a number or (n,) [N m]
    compare = ["quintic", "reaction_null_space"]   # baselines ``ffsr-pin plan`` runs (default both)
    # thrusters = { force = 5.0, torque = 2.0 }   # base thrusters: a 6-D wrench on the base (its frame) as
                                      #   extra controls, each force component <= force [N], each torque
                                      #   component <= torque [N m]; costed by objective.thrust (default: none)

    [plan.objective]                  # weights (ffsr_pin.planning.Objective); defaults shown
    base_attitude = 1e5
    smoothness = 1e-2
    effort = 1e-4
    goal_position = 1e5
    goal_orientation = 1e3
    goal_velocity = 1e3
    final_rest = 1e2
    thrust = 1e-2                     # [1/(N^2 s)], the thrusters' wrench (with thrusters only)

The plan starts from ``[initial].q`` at rest (``[initial].dq`` must be zero). Building the scenario
solves the plan (:func:`plan_from_spec`); its trajectory is the plan's. The parsing follows
:mod:`ffsr_pin.scenario.files.reader` (``FILE: KEY: problem``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ...exceptions import ConfigurationError, FfsrPinError, ShapeError
from ...model.robot import SpaceRobot
from ...planning import DEFAULT_STEP, Objective, Plan, plan_motion
from ...sim.target import Target, predict_grasp
from .values import _array, _Context, _is_number, _number, _string, _table, _type_name

_PLAN_KEYS = ("frame", "goal", "goal_position", "goal_orientation", "goal_velocity", "duration", "step",
              "max_iterations", "torque_limits", "compare", "objective", "thrusters")
#: The baselines ``ffsr-pin plan`` can compare a plan with.
BASELINES = ("quintic", "reaction_null_space")


def _vector(value: Any, size: int, path: str, ctx: _Context) -> list[float]:
    array = _array(value, path, ctx)
    if array.shape != (size,):
        raise ctx.error(path, f"expected {size} numbers, got {array.size}")
    return [float(x) for x in array]


def plan_spec(value: Any, ctx: _Context) -> dict[str, Any]:
    """Validate a ``[plan]`` table and fill in its defaults (idempotent)."""
    table = _table(value, "plan", ctx, _PLAN_KEYS)
    out: dict[str, Any] = {"frame": _string(table, "frame", "plan.frame", ctx, None)}
    goal = table.get("goal")
    if goal is not None and goal != "target":
        raise ctx.error("plan.goal", f"{goal!r}: the only named goal is 'target' (the [target]'s grasp point)")
    out["goal"] = goal
    if goal == "target":
        for key in ("goal_position", "goal_velocity"):
            if table.get(key) is not None:
                raise ctx.error(f"plan.{key}", "goal = 'target' sets it (the target's grasp point at the plan's end)")
        out["goal_position"] = None
    elif "goal_position" not in table:
        raise ctx.error("plan.goal_position", "missing (required): the frame's goal [x, y, z] [m], world "
                                              "(or goal = 'target')")
    else:
        out["goal_position"] = _vector(table["goal_position"], 3, "plan.goal_position", ctx)
    orientation = table.get("goal_orientation", "free")
    if isinstance(orientation, str):
        if orientation not in ("free", "hold"):
            raise ctx.error("plan.goal_orientation", f"{orientation!r} is not one of free, hold (or [x, y, z, w])")
        out["goal_orientation"] = orientation
    else:
        quaternion = np.array(_vector(orientation, 4, "plan.goal_orientation", ctx))
        if not abs(np.linalg.norm(quaternion) - 1.0) < 1e-6:
            raise ctx.error("plan.goal_orientation", f"a unit quaternion [x, y, z, w] is needed, norm "
                                                     f"{np.linalg.norm(quaternion):.6g}")
        out["goal_orientation"] = quaternion.tolist()
    velocity = table.get("goal_velocity")
    out["goal_velocity"] = None if velocity is None else _vector(velocity, 3, "plan.goal_velocity", ctx)
    out["duration"] = _number(table, "duration", "plan.duration", ctx, positive=True)
    out["step"] = _number(table, "step", "plan.step", ctx, DEFAULT_STEP, positive=True)
    intervals = round(out["duration"] / out["step"])
    if intervals < 1 or abs(intervals * out["step"] - out["duration"]) > 1e-9 * out["duration"]:
        raise ctx.error("plan.duration", f"{out['duration']:g} s is not a whole number of steps {out['step']:g} s")
    out["max_iterations"] = _number(table, "max_iterations", "plan.max_iterations", ctx, 300, integer=True,
                                    positive=True)
    limits = table.get("torque_limits", "urdf")
    if isinstance(limits, str):
        if limits != "urdf":
            raise ctx.error("plan.torque_limits", f"{limits!r}: expected 'urdf', a number or one per joint [N m]")
        out["torque_limits"] = "urdf"
    elif _is_number(limits):
        out["torque_limits"] = _number(table, "torque_limits", "plan.torque_limits", ctx, positive=True)
    else:
        array = _array(limits, "plan.torque_limits", ctx)
        if not (array > 0).all():
            raise ctx.error("plan.torque_limits", f"every limit must be > 0, got {array.tolist()}")
        out["torque_limits"] = array.tolist()
    compare = table.get("compare", list(BASELINES))
    if not (isinstance(compare, list) and all(isinstance(c, str) for c in compare)):
        raise ctx.error("plan.compare", f"expected an array of names, got {_type_name(compare)}")
    for name in compare:
        if name not in BASELINES:
            raise ctx.error("plan.compare", f"unknown baseline {name!r}; choose from {', '.join(BASELINES)}")
    out["compare"] = list(compare)
    thrusters = table.get("thrusters")
    if thrusters is None:
        out["thrusters"] = None
    else:
        bounds = _table(thrusters, "plan.thrusters", ctx, ("force", "torque"))
        for key in ("force", "torque"):
            if key not in bounds:
                raise ctx.error(f"plan.thrusters.{key}", "missing (required): the bound per component "
                                                         "[N] (force) / [N m] (torque)")
        out["thrusters"] = {key: _number(bounds, key, f"plan.thrusters.{key}", ctx, positive=True)
                            for key in ("force", "torque")}
    weights = _table(table.get("objective", {}), "plan.objective", ctx, tuple(Objective.__dataclass_fields__))
    defaults = Objective().as_dict()
    out["objective"] = {name: _number(weights, name, f"plan.objective.{name}", ctx, default, nonnegative=True)
                        for name, default in defaults.items()}
    return out


def plan_from_spec(spec: Mapping[str, Any], robot: SpaceRobot, q0: np.ndarray, ctx: _Context, *,
                   target: Target | None = None, h: float | None = None, integrator: str = "rk4") -> Plan:
    """Solve the plan of a validated ``[plan]`` table from ``q0`` at rest (base at the origin, identity).

    With ``goal = "target"`` the goal is ``target``'s grasp point, position and world velocity at the plan's
    duration, predicted by :func:`~ffsr_pin.sim.target.predict_grasp` with the run's step ``h`` [s] and
    ``integrator`` (so the prediction is the target's motion in the replay, step for step).

    Raises:
        ConfigurationError: ``FILE: plan...: problem`` (an unknown frame, a limit of the wrong size).
        FeatureUnavailable, IncompatibleDependency: Crocoddyl missing or unusable (unchanged: the fix is an
            installation, not the file).
    """
    frame = spec["frame"] or robot.end_effector_frame
    try:
        robot.frame_id(frame)
    except FfsrPinError as error:
        raise ctx.error("plan.frame", str(error)) from None
    orientation: Any = spec["goal_orientation"]
    if orientation == "free":
        orientation = None
    elif orientation == "hold":
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, robot.full_configuration(q0))
        orientation = data.oMf[robot.frame_id(frame)].rotation.copy()
    goal, velocity = spec["goal_position"], spec["goal_velocity"]
    if spec.get("goal") == "target":
        if target is None:
            raise ctx.error("plan.goal", "goal = 'target' needs a [target] table")
        goal, velocity = predict_grasp(target, spec["duration"], h=h or spec["step"], integrator=integrator)
    limits = spec["torque_limits"]
    if isinstance(limits, list) and len(limits) != robot.n:
        raise ctx.error("plan.torque_limits", f"has {len(limits)} entries, the robot has {robot.n} joints")
    try:
        return plan_motion(robot, goal, spec["duration"], frame=frame,
                           goal_orientation=orientation, goal_velocity=velocity, q0=q0,
                           objective=Objective(**spec["objective"]),
                           torque_limits=None if limits == "urdf" else limits, step=spec["step"],
                           max_iterations=spec["max_iterations"],
                           thrusters=None if spec.get("thrusters") is None else
                           (spec["thrusters"]["force"], spec["thrusters"]["torque"]))
    except (ConfigurationError, ShapeError) as error:
        raise ctx.error("plan", str(error)) from None
