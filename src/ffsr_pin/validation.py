"""Physical and structural validity checks for robot descriptions and inputs.

Robot descriptions, in the order :meth:`ffsr_pin.SpaceRobot.from_urdf` applies them:

* :func:`check_urdf_file` (:func:`check_urdf_text` for XML text held in memory)
  reads the URDF with the standard XML parser before Pinocchio sees it and
  refuses, with a message naming the file (and the joint or link), what
  Pinocchio would crash on, misread or report only on stderr: a missing file
  or a directory, an empty file, a file not in UTF-8 (the only encoding
  urdfdom reads), malformed XML, a non-URDF root, links and joints that are
  not one tree (:func:`tree_problems`: a kinematic loop or a joint naming one
  link as parent and child makes Pinocchio recurse until the process dies), a
  physical number that is not finite or out of its range
  (:func:`number_problems`: a negative mass, damping, friction, effort or
  velocity limit, a lower limit above the upper one), a zero or underflowing
  joint axis (it aborts the process inside Pinocchio's C++).
* :func:`check_model_joints` refuses a built model that Pinocchio's C++ would
  abort on (a non-unit joint axis), that the free-floating plant cannot
  simulate (a ``JointModelMimic``) or whose joint numbers are unphysical
  (negative damping or friction, negative effort or velocity limits, a lower
  position limit above the upper one); it runs on every model, also one built
  by hand with the Pinocchio API.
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

import difflib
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
    UnknownFrameError,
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
#: The joint types of the URDF specification (urdfdom refuses any other).
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
#: Names Pinocchio gives to frames of its own in a free-floating model: the world (``universe``) and the free
#: flyer carrying the base (``root_joint``). A link or joint of the file named so would be confused with them.
PINOCCHIO_FRAME_NAMES = ("universe", "root_joint")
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


def tree_problems(root: ET.Element) -> list[tuple[str | None, str]]:
    """Why the links and joints of a URDF are not one tree: ``(link or joint at fault, problem)``, in file order.

    Pinocchio walks the tree urdfdom builds without checking it: a kinematic loop, a link with two
    parents or a joint naming one link as parent and child makes it recurse until the process dies
    (SIGSEGV, no message) or fail with a misleading one; a part of the file not connected to the root
    would be dropped silently. Checked, in this order: every link and joint has a name, used once; every
    joint has a URDF type (:data:`URDF_JOINT_TYPES`) and a parent and a child link that exist and
    differ; a ``<mimic>`` names another moving joint of the file; no link is the child of two joints; no name
    is one Pinocchio gives to a frame of its own (:data:`PINOCCHIO_FRAME_NAMES`); exactly one link is no
    joint's child (the root, the spacecraft base), and every link is reached from it.

    Returns:
        An empty list for a tree.
    """
    problems: list[tuple[str | None, str]] = []
    links: dict[str, None] = {}  # in file order
    for element in root.findall("link"):
        name = element.get("name")
        if not name:
            problems.append((None, "a <link> has no name"))
        elif name in links:
            problems.append((name, f"link {name!r} is defined twice"))
        else:
            links[name] = None
    elements = root.findall("joint")
    joints = {name: element.get("type") for element in elements if (name := element.get("name"))}
    seen: set[str] = set()
    parent_joint: dict[str, str] = {}  # child link -> the joint it is the child of
    children: dict[str, list[str]] = {}
    for element in elements:
        name = element.get("name")
        if not name:
            problems.append((None, "a <joint> has no name"))
            continue
        if name in seen:
            problems.append((name, f"joint {name!r} is defined twice"))
            continue
        seen.add(name)
        kind = element.get("type")
        if kind not in URDF_JOINT_TYPES:
            problems.append((name, f"joint {name!r} has type {kind!r}, not a URDF joint type "
                                   f"({', '.join(URDF_JOINT_TYPES)})"))
        mimic = element.find("mimic")
        followed = None if mimic is None else mimic.get("joint")
        if mimic is not None and (followed == name or joints.get(followed or "", "fixed") == "fixed"):
            problems.append((name, f"joint {name!r}: <mimic joint={followed!r}> must name another moving joint "
                                   "of the file"))
        ends = []
        for end in ("parent", "child"):
            tag = element.find(end)
            link = tag.get("link") if tag is not None else None
            if not link:
                problems.append((name, f"joint {name!r} has no <{end} link=\"...\"/>"))
            elif link not in links:
                problems.append((name, f"joint {name!r}: its {end} link {link!r} is not a <link> of the file"))
            else:
                ends.append(link)
        if len(ends) != 2:
            continue
        parent, child = ends
        if parent == child:
            problems.append((name, f"joint {name!r} has link {parent!r} as both its parent and its child"))
        elif child in parent_joint:
            problems.append((child, f"link {child!r} is the child of two joints, {parent_joint[child]!r} and "
                                    f"{name!r} (a kinematic loop; a URDF is a tree: one parent per link)"))
        else:
            parent_joint[child] = name
            children.setdefault(parent, []).append(child)
    for kind, names in (("link", links), ("joint", seen)):
        problems += [(name, f"{kind} {name!r} has the name Pinocchio gives to "
                            f"{'the world' if name == 'universe' else 'the free flyer carrying the base'}: rename it")
                     for name in PINOCCHIO_FRAME_NAMES if name in names]
    if problems or not links:
        return problems
    roots = [name for name in links if name not in parent_joint]
    if not roots:
        return [(None, "no root link: every link is the child of a joint (a kinematic loop)")]
    if len(roots) > 1:
        return [(roots[1], f"{len(roots)} root links, no joint's child: {', '.join(map(repr, roots))}; a URDF is "
                           "one tree with one root (the spacecraft base)")]
    reached, stack = {roots[0]}, [roots[0]]
    while stack:
        for child in children.get(stack.pop(), []):
            if child not in reached:
                reached.add(child)
                stack.append(child)
    loose = [name for name in links if name not in reached]
    if loose:  # each has one parent, yet the root is not above it: its chain of parents closes a cycle
        return [(loose[0], f"kinematic loop: link(s) {', '.join(map(repr, loose))} are joined to each other in a "
                           f"cycle, not to the root link {roots[0]!r}")]
    return []


def _numbers(element: ET.Element | None, key: str, default: str, count: int = 1) -> list[float] | str:
    """The ``count`` finite numbers of attribute ``key`` of ``element`` (``default`` when absent), or why not."""
    text = default if element is None else element.get(key, default)
    try:
        values = [float(x) for x in text.split()]
    except ValueError:
        values = []
    if len(values) != count:
        return f"{key}={text!r} is not {'a number' if count == 1 else f'{count} numbers'}"
    if not all(math.isfinite(x) for x in values):
        return f"{key}={text!r} is not finite"
    return values


def number_problems(root: ET.Element) -> list[tuple[str, str]]:
    """Every physical number of a URDF that is not finite or out of its range: ``(link or joint, problem)``.

    Links: the ``<inertial>`` origin (``xyz``, ``rpy``), mass (``>= 0`` [kg]; whether it is positive is
    judged on the merged body, :func:`check_model_inertias`) and inertia entries [kg m^2]. Joints: the
    origin; ``<limit>`` ``effort >= 0`` [N m or N] and ``velocity >= 0`` [rad/s or m/s], and for a
    revolute or prismatic joint ``lower <= upper`` [rad or m]; ``<dynamics>`` ``damping >= 0`` [N m s/rad]
    (a negative damping pumps energy in) and ``friction >= 0`` [N m]; ``<mimic>`` ``multiplier``,
    ``offset``. urdfdom reads NaN as a number in places (an ``<inertial>`` it then drops) and Pinocchio
    applies a negative damping or swapped limits as given, hence the check here.
    """
    problems: list[tuple[str, str]] = []

    def check(item: tuple[str, str], tag: str, element: ET.Element | None, key: str, default: str, count: int = 1,
              minimum: float | None = None, meaning: str = "") -> list[float] | None:
        kind, name = item
        values = _numbers(element, key, default, count)
        if isinstance(values, str):
            problems.append((name, f"{kind} {name!r}: <{tag}> {values}"))
            return None
        if minimum is not None and values[0] < minimum:
            problems.append((name, f"{kind} {name!r}: <{tag} {key}=\"{values[0]:g}\"> is negative ({meaning})"))
            return None
        return values

    for link in root.findall("link"):
        owner = ("link", link.get("name", "<unnamed>"))
        inertial = link.find("inertial")
        if inertial is None:
            continue
        for key in ("xyz", "rpy"):
            check(owner, "inertial><origin", inertial.find("origin"), key, "0 0 0", 3)
        check(owner, "mass", inertial.find("mass"), "value", "0", minimum=0.0, meaning="a mass is >= 0 kg")
        inertia = inertial.find("inertia")
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            check(owner, "inertia", inertia, key, "0")
    for joint in root.findall("joint"):
        owner = ("joint", joint.get("name", "<unnamed>"))
        for key in ("xyz", "rpy"):
            check(owner, "origin", joint.find("origin"), key, "0 0 0", 3)
        limit = joint.find("limit")
        if limit is not None:
            check(owner, "limit", limit, "effort", "0", minimum=0.0, meaning="an effort limit is >= 0 [N m or N]")
            check(owner, "limit", limit, "velocity", "0", minimum=0.0,
                  meaning="a velocity limit is >= 0 [rad/s or m/s]")
            lower, upper = check(owner, "limit", limit, "lower", "0"), check(owner, "limit", limit, "upper", "0")
            if joint.get("type") in ("revolute", "prismatic") and lower and upper and lower[0] > upper[0]:
                problems.append((owner[1], f"joint {owner[1]!r}: <limit lower=\"{lower[0]:g}\" "
                                           f"upper=\"{upper[0]:g}\">: the lower position limit is above the upper one"))
        dynamics = joint.find("dynamics")
        if dynamics is not None:
            check(owner, "dynamics", dynamics, "damping", "0", minimum=0.0,
                  meaning="viscous damping is >= 0 [N m s/rad]: a negative one pumps energy in")
            check(owner, "dynamics", dynamics, "friction", "0", minimum=0.0,
                  meaning="Coulomb friction is >= 0 [N m]")
        mimic = joint.find("mimic")
        if mimic is not None:
            check(owner, "mimic", mimic, "multiplier", "1")
            check(owner, "mimic", mimic, "offset", "0")
    return problems


#: How messages name a URDF given as XML text instead of a file (:meth:`ffsr_pin.SpaceRobot.from_urdf`).
URDF_TEXT_LABEL = "URDF text"
#: A "path" longer than this, or with a line break, is not quoted whole in a message.
_LONGEST_QUOTED_PATH = 300


def is_urdf_text(value: object) -> bool:
    """``True`` when ``value`` is URDF XML text rather than a path: a string whose first character other than
    blanks (and a byte-order mark) is ``<`` (what ``xacro`` and ``robot_descriptions`` users hold)."""
    return isinstance(value, str) and value.lstrip("\ufeff \t\r\n").startswith("<")


def require_file(path: str | os.PathLike[str]) -> str:
    """``path`` as a string, if it names an existing regular file.

    Raises:
        InvalidRobotError: ``"no such file"`` or ``"is a directory, not a URDF file"``; a string too long or
            with a line break to be a path is named by its length and first characters, on one line.
    """
    source = os.fspath(path)
    if os.path.isdir(source):
        raise InvalidRobotError("is a directory, not a URDF file", source=source)
    if not os.path.isfile(source):
        if len(source) > _LONGEST_QUOTED_PATH or "\n" in source or "\r" in source:
            raise InvalidRobotError(f"expected a URDF file path or URDF XML text (starting with '<'), got a string of "
                                    f"{len(source)} characters that is neither (it starts {source[:40]!r})")
        raise InvalidRobotError("no such file", source=source)
    return source


def check_urdf_file(path: str | os.PathLike[str]) -> ET.Element:
    """Check that ``path`` is a readable URDF that Pinocchio can build, and return its root element.

    The file's bytes are checked by :func:`check_urdf_text`.

    Raises:
        InvalidRobotError: a missing path or a directory, or a refusal of :func:`check_urdf_text`.
    """
    source = require_file(path)
    with open(source, "rb") as stream:
        return check_urdf_text(stream.read(), source=source)


def check_urdf_text(data: bytes, *, source: str) -> ET.Element:
    """Check that ``data`` (a URDF's bytes) is a URDF that Pinocchio can build, and return its root element.

    Refuses (see the module docstring) an empty or non-UTF-8 text, malformed XML, a root other than
    ``<robot>``, a URDF without links, and then, every one listed in one error: links and joints that
    are not one tree (:func:`tree_problems`), physical numbers that are not finite or out of range
    (:func:`number_problems`), joint axes that are zero, underflowing, non-finite or not three numbers.
    The physics of the inertials is judged on the merged bodies (:func:`check_model_inertias`), not here.

    Args:
        data: the URDF, as bytes.
        source: how messages name it (the file, or a label for text held in memory).

    Raises:
        InvalidRobotError: naming ``source`` and, where one is at fault, the link or joint (every
            problem is in the message, every link or joint at fault in ``items``).
    """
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
    if not root.findall("link"):
        raise InvalidRobotError("the URDF has no <link>", source=source)
    bad = [*tree_problems(root), *number_problems(root),
           *((joint.get("name", "<unnamed>"), f"joint {joint.get('name', '<unnamed>')!r}: {problem}")
             for joint in root.findall("joint") if (problem := _axis_problem(joint)) is not None)]
    if bad:
        names = [name for name, _ in bad if name is not None]
        refusal = InvalidRobotError("; ".join(problem for _, problem in bad), source=source,
                                    item=names[0] if names else None)
        refusal.items = list(dict.fromkeys(names))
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


def robot_frames(model: pin.Model) -> dict[str, int]:
    """Name -> index of every frame that moves with the robot: carried by a joint (the base's free flyer or a
    manipulator joint), not by the world (joint 0: ``universe`` and anything attached to it). For a name
    held by several frames, the first (``model.getFrameId``'s choice)."""
    ids: dict[str, int] = {}
    for index, frame in enumerate(model.frames):
        if frame.parentJoint != 0:
            ids.setdefault(frame.name, index)
    return ids


def frame_index(model: pin.Model, frame: str | int, frames: dict[str, int] | None = None) -> int:
    """The index of the robot frame ``frame`` (a name or an index) of ``model``: the one rule of every frame
    argument (wrenches, payloads, captures, triggers, task-space and Jacobian frames).

    A frame fixed in the world (``universe``) is refused: nothing applied to it acts on the robot, a payload
    on it changes nothing, and a capture into it holds nothing.

    Args:
        frames: :func:`robot_frames` of ``model``, when the caller keeps it (else computed).

    Raises:
        UnknownFrameError: naming the closest valid names and listing every frame of the robot.
    """
    frames = robot_frames(model) if frames is None else frames
    if isinstance(frame, (int, np.integer)) and not isinstance(frame, bool):
        if 0 <= frame < model.nframes and model.frames[int(frame)].parentJoint != 0:
            return int(frame)
        why = "is fixed in the world, not a frame of the robot" if 0 <= frame < model.nframes else "is no index"
        raise UnknownFrameError(str(frame), list(frames), why=why)
    index = frames.get(frame) if isinstance(frame, str) else None
    if index is not None:
        return index
    names = list(frames)
    why = ("is fixed in the world (attached to no joint of the robot): a frame argument must name a frame "
           "that moves with the robot") if isinstance(frame, str) and model.existFrame(frame) else ""
    raise UnknownFrameError(str(frame), names, why=why,
                            close=difflib.get_close_matches(str(frame), names, n=3, cutoff=0.5))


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
