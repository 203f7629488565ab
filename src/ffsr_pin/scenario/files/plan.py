r"""The ``[plan]`` table of a scenario file: a motion planned with Crocoddyl instead of ``[trajectory]``.

Declared in :data:`PLAN` (with :data:`OBJECTIVE`, the weights of :class:`~ffsr_pin.planning.Objective`, and
:data:`THRUSTERS`; :mod:`ffsr_pin.scenario.files.schema`, listed in ``docs/cli.md``), the defaults read from
:func:`~ffsr_pin.planning.plan_motion`:

.. code-block:: toml

    [plan]
    frame = "panda_hand_tcp"          # the goal frame (default: SpaceRobot.end_effector_frame)
    goal_position = [0.64, 0.2, 1.14] # [m], world (or goal = "target": the [target]'s grasp point)
    duration = 3.0                    # [s], a whole number of steps

    [plan.objective]                  # weights (ffsr_pin.planning.Objective)
    base_attitude = 1e5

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
from ...planning import Objective, Plan, plan_motion
from ...sim.target import Target, predict_grasp
from .schema import Key, Table, default_of, joint_arrays, read_table
from .values import Context

#: The baselines ``ffsr-pin plan`` can compare a plan with.
BASELINES = ("quintic", "reaction_null_space")


def _goal(out: dict[str, Any], path: str, ctx: Context) -> None:
    """``goal = "target"`` sets the goal position and velocity; otherwise a goal position is required."""
    if out["goal"] == "target":
        for key in ("goal_position", "goal_velocity"):
            if out[key] is not None:
                raise ctx.error(f"{path}.{key}", "goal = 'target' sets it (the target's grasp point at the plan's end)")
    elif out["goal_position"] is None:
        raise ctx.error(f"{path}.goal_position", "missing (required): the frame's goal [x, y, z] [m], world "
                                                 "(or goal = 'target')")
    quaternion = out["goal_orientation"]
    if not isinstance(quaternion, str) and not abs(np.linalg.norm(quaternion) - 1.0) < 1e-6:
        raise ctx.error(f"{path}.goal_orientation", f"a unit quaternion [x, y, z, w] is needed, norm "
                                                    f"{np.linalg.norm(quaternion):.6g}")


def _whole_steps(out: dict[str, Any], path: str, ctx: Context) -> None:
    intervals = round(out["duration"] / out["step"])
    if intervals < 1 or abs(intervals * out["step"] - out["duration"]) > 1e-9 * out["duration"]:
        raise ctx.error(f"{path}.duration", f"{out['duration']:g} s is not a whole number of steps {out['step']:g} s")


OBJECTIVE = Table("plan.objective", tuple(
    Key(name, "number", default, doc="weight (ffsr_pin.planning.Objective)", sign="nonnegative")
    for name, default in Objective().as_dict().items()),
    "the weights of ffsr_pin.planning.Objective")
THRUSTERS = Table("plan.thrusters", tuple(
    Key(name, "number", unit=unit, doc=f"bound on each {name} component", sign="positive", example=example,
        missing="missing (required): the bound per component [N] (force) / [N m] (torque)")
    for name, unit, example in (("force", "N", 5.0), ("torque", "N m", 2.0))),
    "base thrusters: a 6-D wrench on the base (its frame) as extra controls, costed by objective.thrust")
_PLAN = plan_motion

def plan_from_spec(spec: Mapping[str, Any], robot: SpaceRobot, q0: np.ndarray, ctx: Context, *,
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
    limits = joint_arrays(PLAN, spec, robot.n, "plan", ctx)["torque_limits"]  # (n,): one per joint
    try:
        return plan_motion(robot, goal, spec["duration"], frame=frame,
                           goal_orientation=orientation, goal_velocity=velocity, q0=q0,
                           objective=Objective(**spec["objective"]),
                           torque_limits=None if isinstance(limits, str) else limits, step=spec["step"],
                           max_iterations=spec["max_iterations"],
                           thrusters=None if spec.get("thrusters") is None else
                           (spec["thrusters"]["force"], spec["thrusters"]["torque"]))
    except (ConfigurationError, ShapeError) as error:
        raise ctx.error("plan", str(error)) from None


PLAN = Table("plan", (
    Key("frame", "string", None, doc="the goal frame (default: SpaceRobot.end_effector_frame)"),
    Key("goal", "string", None, doc="instead of goal_position / goal_velocity: the [target]'s grasp point at "
        "t = duration, predicted by its own motion", choices=("target",)),
    Key("goal_position", "array", None, "m", "world (the base starts at the origin, identity)", shapes=((3,),),
        example=[0.64, 0.2, 1.14]),
    Key("goal_orientation", "array", "free", doc="\"hold\": the frame's initial one; or a unit quaternion "
        "[x, y, z, w], world", words=("free", "hold"), shapes=((4,),)),
    Key("goal_velocity", "array", None, "m/s", "the frame's world velocity at the end (default: at rest)",
        shapes=((3,),)),
    Key("duration", "number", unit="s", doc="a whole number of steps", sign="positive", example=3.0),
    Key("step", "number", default_of(_PLAN, "step"), "s", "knot spacing (a whole number of control periods)",
        sign="positive"),
    Key("max_iterations", "integer", default_of(_PLAN, "max_iterations"), doc="Box-FDDP iterations at most",
        sign="positive"),
    Key("torque_limits", "array", "urdf", "N m", "a number or (n,) (or the URDF's effort limits)",
        words=("urdf",), sign="positive", shapes=((), ("n",)), entry="limit"),
    Key("compare", "strings", list(BASELINES), doc="baselines ffsr-pin plan runs", choices=BASELINES,
        entry="baseline"),
    Key("objective", "table", {}, table=OBJECTIVE),
    Key("thrusters", "table", None, table=THRUSTERS),
), "instead of [trajectory]: a motion planned with Crocoddyl (the plan extra)", (_goal, _whole_steps), plan_from_spec)


def plan_spec(value: Any, ctx: Context) -> dict[str, Any]:
    """Validate a ``[plan]`` table and fill in its defaults (idempotent)."""
    return read_table(PLAN, value, "plan", ctx)
