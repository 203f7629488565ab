"""Robot descriptions: where a URDF's meshes are found, and what a saved result embeds to rebuild its robot.

**Meshes.** A URDF names its meshes as ``package://PKG/PATH``, ``file:///PATH``, or a
plain path. Pinocchio resolves them (``pinocchio::retrieveResourcePath``)
over a list of *package directories*: ``package://PKG/PATH`` (or
``model://``) is the first ``DIR/PKG/PATH`` that exists, a relative path the
first ``DIR/PATH``, ``file://`` and absolute paths are taken as they are.
Pinocchio appends the folders of ``$ROS_PACKAGE_PATH`` and
``$AMENT_PREFIX_PATH/share`` to the list it is given.

The command line and scenario files search, in this order
(:func:`package_search_dirs`): the folders given explicitly (``--package-dir``,
then the ``package_dirs`` key of the robot table), the URDF's folder and its
parent (the default of :meth:`SpaceRobot.from_urdf
<ffsr_pin.SpaceRobot.from_urdf>`), and example-robot-data's share folder
(:func:`example_robot_data_dirs`), so that a URDF copied out of
example-robot-data finds its meshes. :func:`missing_meshes` lists the visual
meshes that none of them resolves (what ``ffsr-pin check`` warns about).

**Descriptions.** :func:`describe_robot` gives a JSON-serializable
description of a :class:`~ffsr_pin.SpaceRobot` (the URDF's text and the
folders its meshes were found in, or the example-robot-data name with the
base and mount options); :func:`~ffsr_pin.simulate` stores it in the result,
:meth:`SimulationResult.save <ffsr_pin.results.SimulationResult.save>` embeds
it in the ``.npz``, and :func:`robot_from_description` rebuilds the robot
from it, without the original file (``ffsr-pin view`` on another machine).
"""

from __future__ import annotations

import logging
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import ConfigurationError, InvalidRobotError
from ..validation import check_urdf_text
from .robot import SpaceRobot
from .urdf_reading import build_urdf_model, reduce_locked_joints

_SCHEME = "://"
_EXAMPLE_PREFIX = "example-robot-data:"
log = logging.getLogger(__name__)


def example_robot_data_dirs() -> list[str]:
    """Package directories of the installed example-robot-data: ``SHARE`` and ``SHARE/example-robot-data/robots``.

    The first resolves its own URDFs' ``package://example-robot-data/robots/...`` paths, the second the
    ``package://ur_description/...`` style of the original packages. Empty when it is not installed.
    """
    try:
        from example_robot_data import getModelPath
    except ImportError:
        return []
    try:
        robots = Path(getModelPath("")).resolve()  # the first of its candidate "robots" folders that exists
    except OSError:
        return []
    if robots.name != "robots" or robots.parent.name != "example-robot-data":
        return []  # not the installed share folder (a stray "robots" folder on its search path)
    return [str(robots.parent.parent), str(robots)]


def existing_dirs(dirs: Iterable[str | os.PathLike[str]], base_dir: str | os.PathLike[str] = ".") -> list[str]:
    """Absolute paths of ``dirs`` (relative ones from ``base_dir``), each checked to be a folder.

    Raises:
        ConfigurationError: a folder does not exist (naming it and where it was looked for).
    """
    out = []
    for entry in dirs:
        path = Path(entry).expanduser()
        path = path if path.is_absolute() else Path(base_dir) / path
        if not path.is_dir():
            raise ConfigurationError(f"no such directory {os.fspath(entry)!r} (looked for {path})")
        out.append(str(path.resolve()))
    return out


def package_search_dirs(urdf: str | os.PathLike[str] | None = None,
                        explicit: Sequence[str | os.PathLike[str]] = ()) -> list[str]:
    """The package directories to search, in order, without repeats.

    Args:
        urdf: the URDF file (its folder and that folder's parent are searched), or ``None``.
        explicit: folders searched first, as given (make them absolute with :func:`existing_dirs`).
    """
    dirs = [os.fspath(d) for d in explicit]
    if urdf is not None:
        here = Path(urdf).resolve().parent
        dirs += [str(here), str(here.parent)]
    dirs += example_robot_data_dirs()
    return list(dict.fromkeys(dirs))


def _environment_dirs() -> list[str]:
    """The folders Pinocchio appends: ``$ROS_PACKAGE_PATH`` and ``$AMENT_PREFIX_PATH/share``."""
    ros = [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    ament = [os.path.join(d, "share") for d in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if d]
    return ros + ament


def resolve_mesh(filename: str, package_dirs: Sequence[str]) -> str | None:
    """The file Pinocchio would load for the mesh ``filename``, or ``None`` when there is none.

    Follows ``pinocchio::retrieveResourcePath`` (module docstring) over ``package_dirs`` and the
    environment's folders.
    """
    dirs = [*package_dirs, *_environment_dirs()]
    if _SCHEME in filename:
        scheme, rest = filename.split(_SCHEME, 1)
        if scheme == "file":
            candidates = [rest]
        elif scheme in ("package", "model"):
            candidates = [os.path.join(d, rest) for d in dirs]
        else:
            return None  # Pinocchio refuses other schemes
    elif os.path.isabs(filename):
        candidates = [filename]
    else:
        candidates = [os.path.join(d, filename) for d in dirs]
    return next((c for c in candidates if os.path.isfile(c)), None)


def visual_meshes(urdf_text: str) -> list[str]:
    """The ``filename`` of every ``<link><visual><geometry><mesh>`` of a URDF, in file order, without repeats.

    Returns an empty list for text that is not well-formed XML (the file checks report that).
    """
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError:
        return []
    names = [mesh.get("filename", "") for mesh in root.iterfind("./link/visual/geometry/mesh")]
    return list(dict.fromkeys(name for name in names if name))


def read_urdf_text(path: str | os.PathLike[str]) -> str:
    """The text of a URDF file: UTF-8, or Latin-1 for a file that is not UTF-8 (every byte maps to one character).

    Raises:
        OSError: the file cannot be read.
    """
    data = Path(path).read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def missing_meshes(urdf_text: str, package_dirs: Sequence[str]) -> list[str]:
    """The visual meshes of a URDF (its text) that no package directory resolves, in file order.

    Args:
        urdf_text: the URDF (e.g. :func:`read_urdf_text`).
        package_dirs: the folders searched (e.g. :func:`package_search_dirs`).
    """
    return [name for name in visual_meshes(urdf_text) if resolve_mesh(name, package_dirs) is None]


def describe_robot(robot: SpaceRobot) -> dict[str, Any] | None:
    """A JSON-serializable description from which :func:`robot_from_description` rebuilds ``robot``.

    * an example-robot-data arm on a base: ``{"kind": "example-robot-data", "name", "base_mass" [kg],
      "base_inertia" (3, 3) [kg m^2], "base_size" [m], "mount" (4, 4) homogeneous, "lock_joints"}``;
    * a robot loaded from a URDF file: ``{"kind": "urdf", "name", "source" (the file), "urdf" (its text),
      "package_dirs" (absolute)}`` (``"source": None`` for one loaded from XML text);
    * a robot rebuilt from a description: that description;
    * ``None`` for a robot built in Python from a Pinocchio model (nothing to describe it by).

    Computed once per robot (the URDF is read on first use) and kept on it.

    A robot derived from a loaded one (a mass-scaled nominal model, a campaign's perturbed plant) is
    described by what it was loaded from: the same kinematics and meshes, the loaded masses.
    """
    if robot.embedded_description is None:
        robot.embedded_description = _describe(robot)  # once per robot: what it was loaded as
    return robot.embedded_description


def _describe(robot: SpaceRobot) -> dict[str, Any] | None:
    args = robot.example_robot_args
    if args is not None:
        mount = args["mount"]
        return {"kind": "example-robot-data", "name": args["name"], "base_mass": float(args["base_mass"]),
                "base_inertia": np.asarray(args["base_inertia"], dtype=float).tolist(),
                "base_size": float(args["base_size"]),
                "mount": None if mount is None else np.asarray(mount.homogeneous).tolist(),
                "lock_joints": None if args["lock_joints"] is None else list(args["lock_joints"])}
    if robot.urdf_text is not None:  # loaded from XML text: the text is the description
        return {"kind": "urdf", "name": robot.name, "source": None, "urdf": robot.urdf_text,
                "package_dirs": [os.path.abspath(d) for d in robot.package_dirs]}
    source = robot.source
    if source is not None and source.startswith(_EXAMPLE_PREFIX):
        return {"kind": "example-robot-data", "name": source[len(_EXAMPLE_PREFIX):]}
    if source is not None and os.path.isfile(source):
        return {"kind": "urdf", "name": robot.name, "source": os.path.abspath(source), "urdf": read_urdf_text(source),
                "package_dirs": [os.path.abspath(d) for d in robot.package_dirs]}
    return None


def robot_from_description(description: dict[str, Any], *, package_dirs: Sequence[str] = (),
                           backend: str = "auto") -> SpaceRobot:
    """The :class:`~ffsr_pin.SpaceRobot` of a :func:`describe_robot` description.

    A URDF is built from the embedded text, not from the file (which may have moved or changed). Its
    meshes are looked for in ``package_dirs``, then in the recorded folders that exist here, then in
    example-robot-data's share folder; the visuals are loaded at once, and when a mesh is still missing
    a warning lists the missing ones and the robot has no visuals (viewers draw simple shapes).

    ``backend`` names its dynamics backend (see :class:`~ffsr_pin.SpaceRobot`).

    Raises:
        InvalidRobotError: an unknown kind, a missing entry, or the robot cannot be built.
    """
    kind = description.get("kind")
    required = {"example-robot-data": ("name",), "urdf": ("urdf",)}.get(str(kind))
    if required is None:
        raise InvalidRobotError(f"unknown kind of robot description {kind!r}")
    absent = [key for key in required if not isinstance(description.get(key), str)]
    if absent:
        raise InvalidRobotError(f"the {kind} robot description has no {', '.join(absent)!r} text")
    if kind == "example-robot-data":
        mount = description.get("mount")
        options = {k: description[k] for k in ("base_mass", "base_inertia", "base_size", "lock_joints")
                   if description.get(k) is not None}
        robot = SpaceRobot.from_example_robot(str(description["name"]),
                                              mount=None if mount is None else pin.SE3(np.array(mount, dtype=float)),
                                              backend=backend, **options)
    else:
        text, source = str(description["urdf"]), description.get("source")
        recorded = [d for d in description.get("package_dirs", []) if os.path.isdir(d)]
        dirs = package_search_dirs(None, [*existing_dirs(package_dirs), *recorded])
        label = f"the URDF embedded for {source or description.get('name') or 'the robot'}"
        root = check_urdf_text(text.encode("utf-8"), source=label)  # what Pinocchio would crash on
        model, _, _ = reduce_locked_joints(build_urdf_model(label, xml=text), root, (), source=label)
        try:
            visuals = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL, package_dirs=dirs)
        except (ValueError, RuntimeError, OSError) as error:
            missing = missing_meshes(text, dirs)
            log.warning("%s: %s visual meshes not found (searched %s): %s; it is drawn as simple shapes",
                        description.get("name"), len(missing) or "some", ", ".join(dirs) or "no folder",
                        ", ".join(missing) or error)
            visuals = pin.GeometryModel()
        robot = SpaceRobot(model, visual_model=visuals, name=description.get("name"), source=source,
                           package_dirs=dirs, backend=backend)
    robot.embedded_description = dict(description)  # a re-saved result embeds it again
    return robot
