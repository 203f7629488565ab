"""The physical numbers of a URDF: finite and in their ranges (masses, inertias, limits, damping, friction),
and the links whose own ``<inertial>`` is unphysical before fixed joints are merged."""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from ..exceptions import InvalidRobotError, RobotDescriptionWarning
from .inertia import inertia_problem


def _float_attr(element: ET.Element, key: str, *, link: str, source: str) -> float:
    try:
        return float(element.get(key, "0"))
    except ValueError:
        raise InvalidRobotError(
            f"link {link!r}: attribute {key}={element.get(key)!r} is not a number",
            source=source,
            item=link,
        ) from None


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
