r"""Motion planning on the robot's own free-floating Pinocchio model, solved with Crocoddyl (``docs/planning.md``).

:func:`plan_motion` solves a point-to-point optimal-control problem (a goal for a frame, a duration,
costs on the base attitude, effort and smoothness, torque limits) and returns a :class:`Plan`, whose
``trajectory`` is an ordinary :class:`~ffsr_pin.trajectories.Trajectory` (any controller tracks it) that
also carries the planned torques. :func:`replay` runs a plan on the full plant; its figures of merit come
from the plant, not from the solver (:func:`plan_figures_of_merit`; a capture approach:
:func:`capture_figures_of_merit`).

Crocoddyl is an optional dependency (the ``plan`` extra); :func:`require_crocoddyl` refuses a ``pin`` /
``crocoddyl`` pair that would crash (:mod:`ffsr_pin.planning.dependency`). Importing this package does not
import Crocoddyl.
"""

from __future__ import annotations

from .dependency import COMPATIBLE, require_crocoddyl
from .problem import DEFAULT_STEP, Objective, Plan, plan_motion, torque_limits_of
from .replay import (
    FEEDFORWARD_CONTROLLERS,
    WithFeedforward,
    capture_figures_of_merit,
    joint_space_baseline,
    plan_figures_of_merit,
    reaction_null_space_baseline,
    replay,
    with_plan,
)
from .trajectory import PlannedTrajectory

__all__ = [
    "COMPATIBLE",
    "DEFAULT_STEP",
    "FEEDFORWARD_CONTROLLERS",
    "Objective",
    "Plan",
    "PlannedTrajectory",
    "WithFeedforward",
    "capture_figures_of_merit",
    "joint_space_baseline",
    "plan_figures_of_merit",
    "plan_motion",
    "reaction_null_space_baseline",
    "replay",
    "require_crocoddyl",
    "torque_limits_of",
    "with_plan",
]
