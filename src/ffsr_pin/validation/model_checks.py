"""Checks of a built Pinocchio model: every moving body (after fixed joints are merged) physical, every joint
one that Pinocchio's C++ and the free-floating plant can run, with physical numbers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidRobotError
from .inertia import inertia_problem

#: Pinocchio's test of a unit axis in a built model (Eigen ``isUnitary``):
#: ``|a.a - 1| <= 1e-12``; beyond it its C++ asserts when the model is copied.
UNIT_AXIS_TOLERANCE = 1e-12
#: Pinocchio joint models carrying a unit axis (attribute names).
_AXIS_ATTRIBUTES = {
    "JointModelRevoluteUnaligned": ("axis",),
    "JointModelRevoluteUnboundedUnaligned": ("axis",),  # not exposed by every Pinocchio version
    "JointModelPrismaticUnaligned": ("axis",),
    "JointModelHelicalUnaligned": ("axis",),
    "JointModelUniversal": ("axis1", "axis2"),
}


def body_names(model: pin.Model) -> list[str]:
    """Name of the body (URDF link) carried by each joint of ``model``, index-aligned.

    Index 0 is ``"universe"``. The body of joint ``j`` is the first BODY frame
    whose parent joint is ``j``; for models without such a frame the joint name
    is used.
    """
    names = [model.names[j] for j in range(model.njoints)]
    found = [False] * model.njoints
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY and not found[frame.parentJoint]:
            names[frame.parentJoint] = frame.name
            found[frame.parentJoint] = True
    return names


def merged_links(model: pin.Model) -> list[list[str]]:
    """The links (BODY frames) whose inertias make up the body of each joint, index-aligned.

    The first is the joint's own link (:func:`body_names`); the others were
    rigidly attached to it by fixed joints (or locked joints) and merged.
    """
    links: list[list[str]] = [[] for _ in range(model.njoints)]
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY:
            links[frame.parentJoint].append(frame.name)
    return links


def check_model_inertias(model: pin.Model, *, source: str | None = None) -> None:
    """Refuse a model with an unphysical moving body (after fixed joints are merged).

    The body of joint ``j`` (``model.inertias[j]``) carries the link of that
    joint plus every link rigidly attached to it. Each must satisfy
    :func:`inertia_problem`; the message lists EVERY bad body, with the links
    merged into it, and ``error.items`` their names.

    Raises:
        InvalidRobotError: ``item`` is the first bad body, ``items`` all of them.
    """
    names = body_names(model)
    merged = merged_links(model)
    bad = []
    for j in range(1, model.njoints):
        body = model.inertias[j]
        problem = inertia_problem(float(body.mass), np.array(body.inertia))
        if problem is not None:
            others = [name for name in merged[j] if name != names[j]]
            with_links = f" (with merged link(s) {', '.join(map(repr, others))})" if others else ""
            bad.append((names[j], f"link {names[j]!r}{with_links} {problem}"))
    if bad:
        error = InvalidRobotError("; ".join(message for _, message in bad), source=source, item=bad[0][0])
        error.items = [name for name, _ in bad]
        raise error


def _joint_problems(joint: Any, name: str) -> list[str]:
    """Why a Pinocchio joint model (generic or concrete, composites recursed) is refused."""
    shortname = joint.shortname()
    if shortname == "JointModelMimic":
        return [f"joint {name!r} is a mimic joint (JointModelMimic): ffsr-pin cannot simulate it, since "
                "Pinocchio's ABA, which the free-floating plant uses, does not support mimic joints; "
                "lock it and the joint it follows (pin.buildReducedModel), or load the URDF with "
                "SpaceRobot.from_urdf, which does that"]
    concrete = joint.extract() if hasattr(joint, "extract") else joint
    if shortname == "JointModelComposite":
        return [problem for part in concrete.joints for problem in _joint_problems(part, name)]
    problems = []
    for attribute in _AXIS_ATTRIBUTES.get(shortname, ()):
        if not hasattr(concrete, attribute):
            continue  # RevoluteUnboundedUnaligned hides its axis in Python; only Pinocchio's parsers make one
        axis = np.array(getattr(concrete, attribute), dtype=float)
        squared = float(axis @ axis) if np.all(np.isfinite(axis)) else math.nan
        if not abs(squared - 1.0) <= UNIT_AXIS_TOLERANCE:
            problems.append(f"joint {name!r} ({shortname}) has {attribute} {axis.tolist()} of norm "
                            f"{math.sqrt(squared):.3g}; Pinocchio needs a unit axis (its C++ aborts the "
                            "process otherwise)")
    return problems


def _joint_number_problems(model: pin.Model, j: int) -> list[str]:
    """Why the numbers of joint ``j`` of a built model are unphysical: ``model.damping`` [N m s/rad] and
    ``model.friction`` [N m] finite and ``>= 0``, ``model.effortLimit`` and ``model.velocityLimit`` ``>= 0``,
    ``model.lowerPositionLimit <= model.upperPositionLimit`` (NaN fails every test)."""
    joint, name = model.joints[j], model.names[j]
    v, q = slice(joint.idx_v, joint.idx_v + joint.nv), slice(joint.idx_q, joint.idx_q + joint.nq)
    problems = []
    for what, values, finite in (("damping", model.damping[v], True), ("friction", model.friction[v], True),
                                 ("effort limit", model.effortLimit[v], False),
                                 ("velocity limit", model.velocityLimit[v], False)):
        values = np.asarray(values, dtype=float)
        if not (np.all(values >= 0.0) and (not finite or np.all(np.isfinite(values)))):
            problems.append(f"joint {name!r} has {what} {values.tolist()}: it must be "
                            f"{'finite and ' if finite else ''}>= 0")
    lower, upper = np.asarray(model.lowerPositionLimit[q], dtype=float), np.asarray(model.upperPositionLimit[q],
                                                                                     dtype=float)
    if not np.all(lower <= upper):
        problems.append(f"joint {name!r} has lower position limit {lower.tolist()} above the upper one "
                        f"{upper.tolist()}")
    return problems


def check_model_joints(model: pin.Model, *, source: str | None = None) -> None:
    """Refuse joints that abort Pinocchio's C++ or that the plant cannot simulate.

    A joint axis must be a unit vector (:data:`UNIT_AXIS_TOLERANCE`, Pinocchio's
    own test: copying the model, e.g. for the compiled kernel, asserts
    otherwise); a mimic joint is refused (ABA does not support it); the joint's
    numbers must be physical (:func:`_joint_number_problems`). Every bad joint
    is listed.

    Raises:
        InvalidRobotError: ``item`` is the first bad joint.
    """
    bad = [(model.names[j], problem) for j in range(1, model.njoints)
           for problem in [*_joint_problems(model.joints[j], model.names[j]), *_joint_number_problems(model, j)]]
    if bad:
        error = InvalidRobotError("; ".join(problem for _, problem in bad), source=source, item=bad[0][0])
        error.items = list(dict.fromkeys(name for name, _ in bad))
        raise error
