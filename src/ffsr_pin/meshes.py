"""Where the meshes of a URDF are looked for, and which of them cannot be found.

A URDF names its meshes as ``package://PKG/PATH``, ``file:///PATH``, or a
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
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from pathlib import Path

from .exceptions import ConfigurationError

_SCHEME = "://"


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
