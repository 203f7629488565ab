"""Physical and structural validity checks for robot descriptions and inputs.

Robot descriptions, in the order :meth:`ffsr_pin.SpaceRobot.from_urdf` applies them:

* :func:`check_urdf_file` reads the URDF with the standard XML parser before
  Pinocchio sees it and refuses, with a message naming the file (and the
  joint or link), what Pinocchio would crash on, misread or report only on
  stderr: a missing file or a directory, an empty file, a file not in UTF-8
  (the only encoding urdfdom reads), malformed XML, a non-URDF root, a
  non-numeric inertial, a zero or underflowing joint axis (it aborts the
  process inside Pinocchio's C++).
* :func:`check_model_joints` refuses a built model that Pinocchio's C++ would
  abort on (a non-unit joint axis) or that the free-floating plant cannot
  simulate (a ``JointModelMimic``); it runs on every model, also one built by
  hand with the Pinocchio API.
* :func:`check_model_inertias` checks the bodies of the built model, i.e.
  after fixed joints have been merged, because they are what the dynamics
  uses: every moving body needs a positive mass and a positive-definite
  rotational inertia obeying the triangle inequality. Every bad body is
  reported, with the links merged into it.
* :func:`link_inertia_problems` lists the links whose own ``<inertial>`` is
  unphysical before merging (a massless sensor or a rank-1 inertia on a fixed
  joint is common in real robots); :func:`warn_link_inertias` turns them into
  one :class:`~ffsr_pin.exceptions.RobotDescriptionWarning` when the merged
  bodies are physical.

:func:`as_vector` is the single gate for array arguments (shape, finiteness).
"""

from __future__ import annotations

import math
import os
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .exceptions import (
    ConfigurationError,
    InvalidRobotError,
    NonFiniteError,
    RobotDescriptionWarning,
    ShapeError,
)

#: Relative tolerance on the triangle inequality of principal moments.
TRIANGLE_RTOL = 1e-9
#: Smallest norm of a URDF joint axis. Pinocchio normalizes the axis; a zero
#: or underflowing one (``0 0 0``, ``1e-320``) has no direction and aborts the
#: process in its C++ (an assertion). A URDF axis is meant to be a unit vector,
#: so one this short is a lost value, not a direction.
MIN_AXIS_NORM = 1e-6
#: Pinocchio's test of a unit axis in a built model (Eigen ``isUnitary``):
#: ``|a.a - 1| <= 1e-12``; beyond it its C++ asserts when the model is copied.
UNIT_AXIS_TOLERANCE = 1e-12
#: URDF joint types whose ``<axis>`` Pinocchio uses.
_AXIS_JOINT_TYPES = ("revolute", "continuous", "prismatic")
#: Pinocchio joint models carrying a unit axis (attribute names).
_AXIS_ATTRIBUTES = {
    "JointModelRevoluteUnaligned": ("axis",),
    "JointModelRevoluteUnboundedUnaligned": ("axis",),  # not exposed by every Pinocchio version
    "JointModelPrismaticUnaligned": ("axis",),
    "JointModelHelicalUnaligned": ("axis",),
    "JointModelUniversal": ("axis1", "axis2"),
}


def inertia_problem(mass: float, inertia: np.ndarray) -> str | None:
    """Why a rigid-body inertia is unphysical, or ``None`` when it is valid.

    Args:
        mass: body mass [kg]; must be finite and > 0.
        inertia: rotational inertia about the centre of mass, ``(3, 3)`` [kg m^2];
            must be symmetric positive definite with principal moments
            ``I1 <= I2 + I3`` (and permutations).

    Returns:
        A phrase to follow the body's name, e.g. ``"has mass 0.0 kg; ..."``.
    """
    if not np.isfinite(mass) or mass <= 0.0:
        return f"has mass {mass!r} kg; a moving body needs a finite positive mass"
    inertia = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(inertia)):
        return "has a non-finite inertia"
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(inertia).max())):
        return "has a non-symmetric inertia"
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0.0:
        return f"has an inertia that is not positive definite (principal moments {moments.tolist()} kg m^2)"
    if moments[2] > moments[0] + moments[1] + TRIANGLE_RTOL * moments.sum():
        return (f"has principal moments {moments.tolist()} kg m^2 that violate the triangle "
                "inequality I3 <= I1 + I2 (no real mass distribution has them)")
    return None


def check_inertia(
    mass: float, inertia: np.ndarray, *, what: str, source: str | None = None
) -> None:
    """Refuse an unphysical rigid-body inertia (see :func:`inertia_problem`).

    Args:
        mass: body mass [kg].
        inertia: rotational inertia about the centre of mass ``(3, 3)`` [kg m^2].
        what: the name used in messages (link or body name).
        source: the file the body comes from, for messages.

    Raises:
        InvalidRobotError: naming ``what``.
    """
    problem = inertia_problem(mass, inertia)
    if problem is not None:
        raise InvalidRobotError(f"link {what!r} {problem}", source=source, item=what)


def _float_attr(element: ET.Element, key: str, *, link: str, source: str) -> float:
    try:
        return float(element.get(key, "0"))
    except ValueError:
        raise InvalidRobotError(
            f"link {link!r}: attribute {key}={element.get(key)!r} is not a number",
            source=source,
            item=link,
        ) from None


def _decode(data: bytes, source: str) -> None:
    """Refuse a file urdfdom cannot read: it reads UTF-8 only, whatever the XML declaration says."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")) or b"\x00" in data[:200]:
        raise InvalidRobotError(
            "the file is UTF-16 (or UTF-32) encoded; Pinocchio's URDF parser (urdfdom) reads UTF-8 "
            "only: convert it, e.g. iconv -f UTF-16 -t UTF-8", source=source)
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        declared = re.match(rb"\s*<\?xml[^>]*encoding\s*=\s*[\"']([^\"']+)", data)
        encoding = declared.group(1).decode("ascii", "replace") if declared else "latin-1?"
        raise InvalidRobotError(
            f"the file is not UTF-8 (byte 0x{data[error.start]:02x} on line {line}; declared encoding "
            f"{encoding!r}); Pinocchio's URDF parser (urdfdom) reads UTF-8 only: re-save it as UTF-8, "
            f"e.g. iconv -f {encoding.upper().rstrip('?')} -t UTF-8", source=source) from None


def _link_inertial(link: ET.Element, source: str) -> tuple[float, np.ndarray] | None:
    """``(mass [kg], inertia (3, 3) [kg m^2])`` declared by ``link``, or ``None`` without ``<inertial>``."""
    name = link.get("name", "<unnamed>")
    inertial = link.find("inertial")
    if inertial is None:
        return None
    mass_el = inertial.find("mass")
    mass = _float_attr(mass_el, "value", link=name, source=source) if mass_el is not None else 0.0
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        return mass, np.zeros((3, 3))
    v = {k: _float_attr(inertia_el, k, link=name, source=source)
         for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    return mass, np.array([
        [v["ixx"], v["ixy"], v["ixz"]],
        [v["ixy"], v["iyy"], v["iyz"]],
        [v["ixz"], v["iyz"], v["izz"]],
    ])


def _axis_problem(joint: ET.Element) -> str | None:
    """Why the ``<axis>`` of a URDF joint cannot be built, or ``None``."""
    if joint.get("type") not in _AXIS_JOINT_TYPES:
        return None
    axis = joint.find("axis")
    if axis is None:
        return None  # urdfdom's default, (1, 0, 0)
    text = axis.get("xyz", "1 0 0")
    try:
        xyz = [float(x) for x in text.split()]
    except ValueError:
        xyz = []
    if len(xyz) != 3:
        return f"axis xyz={text!r} is not three numbers"
    if not all(math.isfinite(x) for x in xyz):
        return f"axis xyz={text!r} is not finite"
    norm = math.hypot(*xyz)  # scaled: no underflow for tiny components
    if norm < MIN_AXIS_NORM:
        return (f"axis xyz={text!r} has norm {norm:.3g} < {MIN_AXIS_NORM:g}: a joint axis must be a "
                "nonzero direction (a unit vector in URDF)")
    return None


def require_file(path: str | os.PathLike[str]) -> str:
    """``path`` as a string, if it names an existing regular file.

    Raises:
        InvalidRobotError: ``"no such file"`` or ``"is a directory, not a URDF file"``.
    """
    source = os.fspath(path)
    if os.path.isdir(source):
        raise InvalidRobotError("is a directory, not a URDF file", source=source)
    if not os.path.isfile(source):
        raise InvalidRobotError("no such file", source=source)
    return source


def check_urdf_file(path: str | os.PathLike[str]) -> ET.Element:
    """Check that ``path`` is a readable URDF that Pinocchio can build, and return its root element.

    Refuses (see the module docstring) a missing path or a directory, an empty
    or non-UTF-8 file, malformed XML, a root other than ``<robot>``, a file
    without links, a non-numeric ``<inertial>`` attribute, and every joint
    whose axis is zero, underflowing, non-finite or not three numbers. The
    physics of the inertials is judged on the merged bodies
    (:func:`check_model_inertias`), not here.

    Raises:
        InvalidRobotError: naming the file and, where one is at fault, the
            link or joint (all bad joints are listed, and in ``items``).
    """
    source = require_file(path)
    with open(source, "rb") as stream:
        data = stream.read()
    if not data.strip():
        raise InvalidRobotError("the file is empty", source=source)
    _decode(data, source)
    try:
        root = ET.fromstring(data)
    except ET.ParseError as error:
        raise InvalidRobotError(f"malformed XML: {error}", source=source) from None
    if root.tag != "robot":
        raise InvalidRobotError(
            f"not a URDF: the root element is <{root.tag}>, expected <robot>", source=source
        )
    links = root.findall("link")
    if not links:
        raise InvalidRobotError("the URDF has no <link>", source=source)
    for link in links:
        _link_inertial(link, source)  # raises on a non-numeric attribute
    bad = [(joint.get("name", "<unnamed>"), problem) for joint in root.findall("joint")
           if (problem := _axis_problem(joint)) is not None]
    if bad:
        refusal = InvalidRobotError("; ".join(f"joint {name!r}: {problem}" for name, problem in bad),
                                    source=source, item=bad[0][0])
        refusal.items = [name for name, _ in bad]
        raise refusal
    return root


def link_inertia_problems(root: ET.Element, *, source: str = "") -> list[str]:
    """Every link whose own ``<inertial>`` is unphysical before fixed joints are merged.

    Links without ``<inertial>`` and explicitly massless ones (zero mass and
    zero inertia: frames) are not listed: they are judged after merging.

    Returns:
        ``"link 'NAME' <problem>"`` for each bad link, in file order.
    """
    problems = []
    for link in root.findall("link"):
        declared = _link_inertial(link, source)
        if declared is None:
            continue
        mass, inertia = declared
        if mass == 0.0 and not inertia.any():
            continue  # an explicitly massless frame link; legal if merged into a massive body
        problem = inertia_problem(mass, inertia)
        if problem is not None:
            problems.append(f"link {link.get('name', '<unnamed>')!r} {problem}")
    return problems


def warn_link_inertias(problems: Sequence[str], *, source: str | None = None) -> None:
    """One :class:`RobotDescriptionWarning` listing links unphysical before merging (none: silent)."""
    if problems:
        prefix = f"{source}: " if source else ""
        warnings.warn(
            f"{prefix}{len(problems)} link(s) have an unphysical inertial of their own, but every body "
            "they are merged into (the fixed-joint merge the dynamics uses) is physical, so the robot "
            f"is accepted: {'; '.join(problems)}",
            RobotDescriptionWarning,
            stacklevel=3,
        )


@dataclass(frozen=True)
class Mimic:
    """A URDF ``<mimic>``: ``q[joint] = multiplier * q[follows] + offset``."""

    joint: str
    follows: str
    multiplier: float
    offset: float


def mimic_joints(root: ET.Element) -> list[Mimic]:
    """The mimic joints of a URDF, in file order."""
    out = []
    for joint in root.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is not None:
            try:
                multiplier = float(mimic.get("multiplier", "1"))
                offset = float(mimic.get("offset", "0"))
            except ValueError:
                raise InvalidRobotError(
                    f"joint {joint.get('name')!r}: <mimic> multiplier/offset is not a number",
                    item=joint.get("name")) from None
            out.append(Mimic(joint.get("name", "<unnamed>"), mimic.get("joint", ""), multiplier, offset))
    return out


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


def check_model_joints(model: pin.Model, *, source: str | None = None) -> None:
    """Refuse joints that abort Pinocchio's C++ or that the plant cannot simulate.

    A joint axis must be a unit vector (:data:`UNIT_AXIS_TOLERANCE`, Pinocchio's
    own test: copying the model, e.g. for the compiled kernel, asserts
    otherwise); a mimic joint is refused (ABA does not support it). Every bad
    joint is listed.

    Raises:
        InvalidRobotError: ``item`` is the first bad joint.
    """
    bad = [(model.names[j], problem) for j in range(1, model.njoints)
           for problem in _joint_problems(model.joints[j], model.names[j])]
    if bad:
        error = InvalidRobotError("; ".join(problem for _, problem in bad), source=source, item=bad[0][0])
        error.items = list(dict.fromkeys(name for name, _ in bad))
        raise error


def as_vector(value: object, size: int, argument: str) -> np.ndarray:
    """Return ``value`` as a finite float vector of shape ``(size,)``.

    Raises:
        ShapeError: wrong shape (the message names ``argument``).
        NonFiniteError: NaN or inf inside.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(argument, (size,), ()) from None
    if array.shape != (size,):
        raise ShapeError(argument, (size,), tuple(array.shape))
    if not np.isfinite(array).all():
        raise NonFiniteError(argument, int(np.flatnonzero(~np.isfinite(array))[0]))
    return array


def is_checked_vector(value: Any, size: int) -> bool:
    """``True`` when ``value`` is already what :func:`as_vector` returns unchanged: a finite float64 array
    of shape ``(size,)`` (a short path for per-step calls: about 0.5 us against 1.5 us for the full check,
    which runs, and names the problem, whenever this says ``False``; a huge finite vector whose ``v . v``
    overflows just takes the full check)."""
    return (type(value) is np.ndarray and value.dtype.char == "d" and value.shape == (size,)
            and math.isfinite(value.dot(value)))


def as_matrix_gain(value: object, size: int, argument: str) -> np.ndarray:
    """Return a gain given as a scalar, a ``(size,)`` diagonal or a ``(size, size)`` matrix.

    The result is a ``(size, size)`` symmetric positive-definite matrix.

    Raises:
        ShapeError, NonFiniteError, ConfigurationError: naming ``argument``.
    """
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.ndim == 1:
        array = np.diag(as_vector(array, size, argument))
    if array.shape != (size, size):
        raise ShapeError(argument, (size, size), tuple(array.shape))
    if not np.isfinite(array).all():
        raise NonFiniteError(argument, "matrix")
    if not np.allclose(array, array.T):
        raise ConfigurationError(f"gain {argument!r} must be symmetric")
    if np.linalg.eigvalsh(array)[0] <= 0.0:
        raise ConfigurationError(f"gain {argument!r} must be positive definite")
    return array
