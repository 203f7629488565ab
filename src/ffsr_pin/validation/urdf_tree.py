"""Whether a URDF's links and joints are one tree Pinocchio can build: names, joint types, parent and child
links, one root reaching every link, buildable joint axes, and the file's ``<mimic>`` couplings."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from ..exceptions import InvalidRobotError

#: Smallest norm of a URDF joint axis. Pinocchio normalizes the axis; a zero
#: or underflowing one (``0 0 0``, ``1e-320``) has no direction and aborts the
#: process in its C++ (an assertion). A URDF axis is meant to be a unit vector,
#: so one this short is a lost value, not a direction.
MIN_AXIS_NORM = 1e-6
#: URDF joint types whose ``<axis>`` Pinocchio uses.
_AXIS_JOINT_TYPES = ("revolute", "continuous", "prismatic")
#: The joint types of the URDF specification (urdfdom refuses any other).
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
#: Names Pinocchio gives to frames of its own in a free-floating model: the world (``universe``) and the free
#: flyer carrying the base (``root_joint``). A link or joint of the file named so would be confused with them.
PINOCCHIO_FRAME_NAMES = ("universe", "root_joint")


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
    links = _link_names(root, problems)
    joints, parent_joint, children = _joint_edges(root, links, problems)
    for kind, names in (("link", links), ("joint", joints)):
        problems += [(name, f"{kind} {name!r} has the name Pinocchio gives to "
                            f"{'the world' if name == 'universe' else 'the free flyer carrying the base'}: rename it")
                     for name in PINOCCHIO_FRAME_NAMES if name in names]
    if problems or not links:
        return problems
    return _root_problems(links, parent_joint, children)


def _link_names(root: ET.Element, problems: list[tuple[str | None, str]]) -> dict[str, None]:
    """The link names of the file, in file order (a dict as an ordered set); a missing or repeated name is a
    problem appended to ``problems``."""
    links: dict[str, None] = {}
    for element in root.findall("link"):
        name = element.get("name")
        if not name:
            problems.append((None, "a <link> has no name"))
        elif name in links:
            problems.append((name, f"link {name!r} is defined twice"))
        else:
            links[name] = None
    return links


def _joint_edges(root: ET.Element, links: dict[str, None], problems: list[tuple[str | None, str]]
                 ) -> tuple[set[str], dict[str, str], dict[str, list[str]]]:
    """The joints of the file as edges of the tree: ``(joint names, child link -> its joint, parent link -> child
    links)``; each problem of a joint (name, type, mimic, parent and child) is appended to ``problems``."""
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
        ends = _joint_ends(element, name, links, joints, problems)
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
    return seen, parent_joint, children


def _joint_ends(element: ET.Element, name: str, links: dict[str, None], joints: dict[str, str | None],
                problems: list[tuple[str | None, str]]) -> list[str]:
    """The parent and child links of joint ``name`` that exist (two for a sound joint); the problems of its type,
    its ``<mimic>`` and its ends are appended to ``problems``."""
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
    return ends


def _root_problems(links: dict[str, None], parent_joint: dict[str, str],
                   children: dict[str, list[str]]) -> list[tuple[str | None, str]]:
    """Why the joined links are not one tree: no root, several roots, or links no path from the root reaches."""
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


def axis_problems(root: ET.Element) -> list[tuple[str, str]]:
    """Every joint of a URDF whose ``<axis>`` cannot be built: ``(joint, problem)``, in file order."""
    return [(joint.get("name", "<unnamed>"), f"joint {joint.get('name', '<unnamed>')!r}: {problem}")
            for joint in root.findall("joint") if (problem := _axis_problem(joint)) is not None]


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
