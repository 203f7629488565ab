"""The robot and the configurations to show: a result's robot, and joint coordinates to full configurations.

The conversion itself is :mod:`ffsr_pin.dynamics.configuration`'s (the one home of
joint coordinates <-> Pinocchio configuration); this module applies it to
arrays of samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..dynamics import configuration
from ..exceptions import FfsrPinError, NonFiniteError, ShapeError, VisualizationError
from ..model.description import package_search_dirs, robot_from_description
from ..model.robot import SpaceRobot
from ..results import SimulationResult


def robot_for_result(result: SimulationResult, *, package_dirs: Sequence[str] = ()) -> SpaceRobot:
    """Rebuild the robot a result was simulated with.

    From ``result.robot_description`` (embedded in a saved ``.npz``;
    :func:`~ffsr_pin.model.description.robot_from_description`), which needs no
    file of the original machine; for a file written before descriptions were
    embedded, from ``result.meta["robot_source"]``: ``"example-robot-data:NAME"``
    mounted with the default base, or a URDF path.

    Args:
        package_dirs: folders searched first for ``package://`` meshes.

    Raises:
        VisualizationError: nothing recorded, or the robot cannot be rebuilt
            (the message names the source and says to pass ``robot=``).
    """
    if result.robot_description is not None:
        try:
            return robot_from_description(result.robot_description, package_dirs=package_dirs)
        except FfsrPinError as error:
            raise VisualizationError(f"cannot rebuild the robot embedded in this result ({error}); "
                                     "pass robot=SpaceRobot(...)") from None
    source = result.meta.get("robot_source")
    if not source:
        raise VisualizationError("the result records no robot (no embedded description, and "
                                 "meta['robot_source'] is missing); pass robot=SpaceRobot(...)")
    source = str(source)
    try:
        if source.startswith("example-robot-data:"):
            return SpaceRobot.from_example_robot(source.split(":", 1)[1])
        return SpaceRobot.from_urdf(source, package_dirs=package_search_dirs(source, package_dirs))
    except FfsrPinError as error:
        raise VisualizationError(
            f"cannot rebuild the robot of this result from {source!r} ({error}); pass robot=SpaceRobot(...)"
        ) from None


def full_configurations(robot: SpaceRobot, coordinates: Any, base_position: Any = None,
                        base_quaternion: Any = None) -> np.ndarray:
    """Full Pinocchio configurations ``(K, nq)`` from joint coordinates and base poses.

    Row ``k`` is :func:`ffsr_pin.dynamics.configuration.full_configuration` of
    ``coordinates[k]`` and ``[base_position[k], base_quaternion[k]]``.

    Args:
        robot: the robot.
        coordinates: ``(K, n)`` joint coordinates (continuous joints as angles [rad]).
        base_position: ``(K, 3)`` [m] (default: origin).
        base_quaternion: ``(K, 4)`` ``[x, y, z, w]`` (default: identity); unit norm
            (to :data:`ffsr_pin.dynamics.configuration.UNIT_NORM_TOLERANCE`, normalized here).

    Raises:
        ShapeError, NonFiniteError: wrong shapes or NaN/inf.
        ConfigurationError: a base quaternion far from unit norm.
    """
    coords = np.asarray(coordinates, dtype=float)
    if coords.ndim != 2 or coords.shape[1] != robot.n:
        raise ShapeError("q", (coords.shape[0] if coords.ndim else -1, robot.n), coords.shape,
                         hint="joint coordinates, one per degree of freedom")
    count = coords.shape[0]
    pos = np.zeros((count, 3)) if base_position is None else np.asarray(base_position, dtype=float)
    quat = (np.tile([0.0, 0.0, 0.0, 1.0], (count, 1)) if base_quaternion is None
            else np.asarray(base_quaternion, dtype=float))
    for name, array, width in (("q", coords, robot.n), ("base_position", pos, 3), ("base_quaternion", quat, 4)):
        if array.shape != (count, width):
            raise ShapeError(name, (count, width), array.shape)
        bad = np.argwhere(~np.isfinite(array))
        if len(bad):
            raise NonFiniteError(name, tuple(int(i) for i in bad[0]))
    out = np.empty((count, robot.model.nq))
    for k in range(count):
        out[k] = configuration.full_configuration(robot.model, coords[k], np.concatenate((pos[k], quat[k])))
    return out


def display_configuration(robot: SpaceRobot, q: Any, base_pose: Any = None) -> np.ndarray:
    """One full configuration ``(nq,)`` to show: a full configuration ``(nq,)`` (normalized), or joint
    coordinates ``(n,)`` with a base pose ``(7,)`` (default: origin, identity).

    Raises:
        VisualizationError: ``base_pose`` given with a full configuration.
        ShapeError, NonFiniteError, ConfigurationError: see :mod:`ffsr_pin.dynamics.configuration`.
    """
    if np.shape(q) == (robot.model.nq,):  # nq = 7 + nq_m > n: never mistaken for coordinates
        if base_pose is not None:
            raise VisualizationError("pass base_pose only with joint coordinates, not with a full configuration")
        return configuration.normalized_configuration(robot.model, q, "q")
    return configuration.full_configuration(robot.model, q, base_pose)


def default_end_effector_frames(robot: SpaceRobot) -> list[str]:
    """The frame(s) whose paths are drawn by default: :attr:`SpaceRobot.end_effector_frame` (the one rule)."""
    return [robot.end_effector_frame]
