"""Fallback geometry: simple shapes for a robot without visuals, so that a scene is never empty."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin


def fallback_visual_model(model: pin.Model) -> pin.GeometryModel:
    """Simple shapes for a model without visuals: never an empty scene.

    * the base (joint 1): a box with the base's principal inertia (the
      uniform box of the same mass and moments), clamped to sane sizes;
    * a cylinder along every link segment (parent joint origin to child joint
      origin, and joint origin to each frame placed away from it, e.g. a tool);
    * a sphere at every manipulator joint.

    Radii scale with the median segment length. Returns a ``pin.GeometryModel``.
    """
    import coal

    segments: list[tuple[int, int, np.ndarray, np.ndarray]] = []  # (joint, frame, start, end) in joint frame
    for j in range(2, model.njoints):
        parent = model.parents[j]
        end = np.array(model.jointPlacements[j].translation)
        if parent >= 1 and np.linalg.norm(end) > 1e-6:
            segments.append((parent, _parent_frame(model, parent), np.zeros(3), end))
    child_offsets = {j: [np.array(model.jointPlacements[c].translation) for c in range(2, model.njoints)
                         if model.parents[c] == j] for j in range(model.njoints)}
    for frame_id, frame in enumerate(model.frames):
        j = frame.parentJoint
        offset = np.array(frame.placement.translation)
        if j < 2 or np.linalg.norm(offset) < 1e-6:
            continue
        if any(np.linalg.norm(offset - c) < 1e-6 for c in child_offsets[j]):
            continue
        if any(s[0] == j and np.linalg.norm(s[3] - offset) < 1e-6 for s in segments):
            continue
        segments.append((j, frame_id, np.zeros(3), offset))
    lengths = [float(np.linalg.norm(s[3] - s[2])) for s in segments]
    scale = float(np.median(lengths)) if lengths else 0.3
    radius = max(0.01, 0.04 * scale)

    geom = pin.GeometryModel()

    def add(name: str, joint: int, frame: int, placement: pin.SE3, shape: Any, rgba: Sequence[float]) -> None:
        obj = pin.GeometryObject(name, joint, frame, placement, shape)
        obj.meshColor = np.array(rgba, dtype=float)
        geom.addGeometryObject(obj)

    inertia = model.inertias[1]
    sides = equivalent_box(float(inertia.mass), np.array(inertia.inertia), radius, scale)
    moments, axes = np.linalg.eigh(np.array(inertia.inertia))
    if np.linalg.det(axes) < 0:
        axes[:, 0] *= -1
    if not np.all(np.isfinite(sides)):
        axes = np.eye(3)
    add("fallback_base", 1, _parent_frame(model, 1), pin.SE3(axes, np.array(inertia.lever)),
        coal.Box(*np.nan_to_num(sides, nan=4 * radius)), (0.75, 0.75, 0.8, 1.0))
    for i, (joint, frame, start, end) in enumerate(segments):
        length = float(np.linalg.norm(end - start))
        add(f"fallback_link_{i}_{model.names[joint]}", joint, frame,
            pin.SE3(_rotation_z_to(end - start), 0.5 * (start + end)),
            coal.Cylinder(radius, length), (0.25, 0.45, 0.8, 1.0))
    for j in range(2, model.njoints):
        placement = model.jointPlacements[j]
        parent = model.parents[j]
        add(f"fallback_joint_{model.names[j]}", parent, _parent_frame(model, parent),
            pin.SE3(np.eye(3), np.array(placement.translation)), coal.Sphere(1.6 * radius),
            (0.15, 0.15, 0.15, 1.0))
    return geom


def _parent_frame(model: pin.Model, joint: int) -> int:
    for frame_id, frame in enumerate(model.frames):
        if frame.parentJoint == joint:
            return frame_id
    return 0


def equivalent_box(mass: float, inertia: np.ndarray, radius: float, scale: float) -> np.ndarray:
    """Sides ``(3,)`` [m] of the uniform box of ``mass`` with the principal moments of ``inertia``."""
    moments = np.linalg.eigvalsh(inertia)
    if mass <= 0:
        return np.full(3, np.nan)
    total = moments.sum()
    squares = 6.0 / mass * (total - 2.0 * moments)  # a_i^2 = 6 (I_j + I_k - I_i) / m
    sides = np.sqrt(np.clip(squares, 0.0, None))
    return np.clip(sides, 4 * radius, max(10.0 * scale, 4 * radius))


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation ``(3, 3)`` taking the z axis (coal's cylinder axis) to ``direction``."""
    z = direction / np.linalg.norm(direction)
    return np.array(pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix())
