r"""Joint coordinates and Pinocchio configurations: the one place that converts between them.

Every public method of ffsr-pin that takes a manipulator state takes **joint
coordinates** ``q`` ``(n,)`` and joint rates ``dq`` ``(n,)``: one number per
degree of freedom, the convention of the controllers, the trajectories, the
metrics and the result arrays. Pinocchio's own **configuration** ``q_full``
``(nq,)`` (base pose, then every joint's ``nq_j`` entries: ``(cos, sin)`` for
a continuous joint, a quaternion for a spherical one) appears only where a
method says ``q_full``.

The chart: ``q_full = integrate(neutral, [0_6; q])`` with the base pose
written into ``q_full[:7]``. For revolute and prismatic joints the coordinate
is the configuration itself; for a continuous joint it is the angle (so a
continuous joint is controlled exactly like a revolute one); for a multi-DOF
joint (spherical, planar) it is the exponential chart at the neutral
configuration. Back from a configuration, ``q = difference(neutral,
q_full)[6:]`` gives continuous angles in :math:`(-\pi, \pi]`; given the
previous coordinates ``near`` (as the simulator does each step), the angle is
unwrapped to the one nearest ``near``.

Unit-norm blocks (the base quaternion, a continuous joint's ``(cos, sin)``,
a spherical joint's quaternion) follow one rule at every entry point:
a block whose norm is within :data:`UNIT_NORM_TOLERANCE` of 1 is normalized
(floating-point round-off, values rounded for printing); one farther away is
refused with a :class:`~ffsr_pin.exceptions.ConfigurationError` that names
the joint, because it is not a pose (a scaled or zero quaternion, Euler
angles in a quaternion slot) and normalizing it would silently change the
answer.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import ConfigurationError, ShapeError
from ..validation import as_vector, is_checked_vector

#: Largest ``| |u| - 1 |`` of a unit-norm block of a configuration that is normalized without a word;
#: beyond it the configuration is refused. 1e-2 admits quaternions rounded to three digits.
UNIT_NORM_TOLERANCE = 1e-2

#: Base pose at the origin with the identity orientation ``[x, y, z, qx, qy, qz, qw]`` (read-only).
IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
IDENTITY_POSE.flags.writeable = False


def is_flat(model: pin.Model) -> bool:
    """``True`` when every manipulator joint is 1-D with ``nq_j == nv_j`` (coordinates ARE the configuration)."""
    return model.nq - 7 == model.nv - 6


def normalized_configuration(model: pin.Model, q_full: Any, argument: str = "q_full") -> np.ndarray:
    """``q_full`` ``(nq,)`` checked and with every unit-norm block normalized (a new array).

    Raises:
        ShapeError: wrong size.
        NonFiniteError: a NaN or infinite entry.
        ConfigurationError: a block whose norm is farther than :data:`UNIT_NORM_TOLERANCE` from 1
            (the error names the joint and the norm).
    """
    if not is_checked_vector(q_full, model.nq):
        q_full = as_vector(q_full, model.nq, argument)
    with np.errstate(invalid="ignore", divide="ignore"):
        normalized = pin.normalize(model, q_full.copy())
    # The per-step path (a plant's state): Pinocchio's test of every unit block, | |u| - 1 | < tolerance, is the
    # rule below, so nothing is to be refused; otherwise the loop finds the block and names it.
    if pin.isNormalized(model, q_full, UNIT_NORM_TOLERANCE):
        return normalized
    neutral = pin.neutral(model)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq == joint.nv:
            continue  # no unit-norm block
        block = slice(joint.idx_q, joint.idx_q + joint.nq)
        # Normalizing u changes it by exactly | |u| - 1 |; a zero block stays zero and is caught by
        # Pinocchio's own test of the normalized block.
        deviation = float(np.linalg.norm(normalized[block] - q_full[block]))
        alone = neutral.copy()
        alone[block] = normalized[block]
        if not pin.isNormalized(model, alone, 1e-9):
            deviation = float("inf")
        if not deviation <= UNIT_NORM_TOLERANCE:
            what = "the base pose" if j == 1 else f"joint {model.names[j]!r} ({joint.shortname()})"
            values = np.array2string(q_full[block], precision=4)
            raise ConfigurationError(
                f"argument {argument!r}: the unit-norm part of {what} (entries "
                f"{joint.idx_q}..{joint.idx_q + joint.nq - 1} = {values}) is off unit norm by {deviation:.3g} "
                f"(> {UNIT_NORM_TOLERANCE:g}); pass a unit quaternion / (cos, sin) pair")
    return normalized


def normalized_plant_state(model: pin.Model, q_full: np.ndarray) -> np.ndarray:
    """A plant's configuration ``(nq,)`` with its unit blocks normalized (a new array, bitwise what
    :func:`normalized_configuration` returns for it): the per-period path of a loop, whose plant's guard has
    checked the state (a finite float64 ``(nq,)``, unit blocks integrated on their manifold); nothing is checked."""
    return pin.normalize(model, q_full)  # Pinocchio's binding returns a new vector and leaves its argument alone


def base_pose(pose: Any, argument: str = "base_pose") -> np.ndarray:
    """A base pose ``(7,)`` ``[x, y, z, qx, qy, qz, qw]`` checked and normalized (``None``: the identity)."""
    if pose is None:
        return IDENTITY_POSE
    pose = as_vector(pose, 7, argument).copy()
    norm = float(np.linalg.norm(pose[3:]))
    if not abs(norm - 1.0) <= UNIT_NORM_TOLERANCE:
        raise ConfigurationError(
            f"argument {argument!r} has a quaternion of norm {norm:.6g}; expected 1 within {UNIT_NORM_TOLERANCE:g}")
    pose[3:] /= norm
    return pose


def coordinates(model: pin.Model, q: Any, argument: str = "q") -> np.ndarray:
    """``q`` checked as joint coordinates ``(n,)``; a Pinocchio configuration ``(nq_m,)`` is refused with a hint."""
    n = model.nv - 6
    if np.shape(q) == (model.nq - 7,) and model.nq - 7 != n:
        raise ShapeError(argument, (n,), (model.nq - 7,),
                         hint="q is joint coordinates (one per DOF; a continuous joint's angle, not cos/sin); "
                              "convert a Pinocchio configuration with SpaceRobot.joint_coordinates(q_full)")
    return as_vector(q, n, argument)


def full_configuration(model: pin.Model, q: Any, pose: Any = None, *, argument: str = "q") -> np.ndarray:
    """Full configuration ``(nq,)`` from joint coordinates ``q`` ``(n,)`` and a base pose ``(7,)``."""
    q = coordinates(model, q, argument)
    pose = base_pose(pose)
    if is_flat(model):
        return np.concatenate((pose, q))
    q_full = pin.integrate(model, pin.neutral(model), np.concatenate((np.zeros(6), q)))
    q_full[:7] = pose
    return q_full


def joint_configuration(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's manipulator configuration ``(nq_m,)`` of checked coordinates ``q`` ``(n,)``."""
    if is_flat(model):
        return q
    return pin.integrate(model, pin.neutral(model), np.concatenate((np.zeros(6), q)))[7:]


def joint_coordinates(model: pin.Model, q_full: Any, near: Any = None, *, argument: str = "q_full") -> np.ndarray:
    r"""Joint coordinates ``(n,)`` of a full configuration ``(nq,)`` (normalized first, see module doc).

    Args:
        near: previous coordinates ``(n,)``: continuous angles are unwrapped to the nearest ones
            (``near + difference(configuration(near), q_full)``); default: in :math:`(-\pi, \pi]`.
    """
    q_full = normalized_configuration(model, q_full, argument)
    if near is not None:
        near = as_vector(near, model.nv - 6, "near")
    return coordinates_of_normalized(model, q_full, near)


def coordinates_of_normalized(model: pin.Model, q_full: np.ndarray, near: np.ndarray | None = None, *,
                              neutral: np.ndarray | None = None) -> np.ndarray:
    """:func:`joint_coordinates` of a configuration known to be valid and normalized (no checks).

    For loops that produce their own configurations with ``pin.integrate``
    (the simulator, each step); ``neutral`` is ``pin.neutral(model)`` if the
    caller keeps it.
    """
    if is_flat(model):
        return q_full[7:].copy()
    neutral = pin.neutral(model) if neutral is None else neutral
    if near is None:
        return pin.difference(model, neutral, q_full)[6:]
    nearby = pin.integrate(model, neutral, np.concatenate((np.zeros(6), near)))
    nearby[:7] = q_full[:7]
    return near + pin.difference(model, nearby, q_full)[6:]
