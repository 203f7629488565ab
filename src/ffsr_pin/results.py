"""Simulation results: named time series, diagnostics, atomic ``.npz`` save and load.

A :class:`SimulationResult` holds arrays sampled once per control period:
``t (N,)``; ``q, dq, q_ref, dq_ref, ddq_ref, tau (N, n)`` (``q`` holds joint
coordinates: continuous joints as angles); ``base_position (N, 3)`` [m];
``base_quaternion (N, 4)`` ``[x, y, z, w]``; ``momentum (N, 6)`` world-frame ``[p; L]`` about the world
origin; ``center_of_mass (N, 3)``; plus every internal the controller exposes
(e.g. ``f_hat``, ``lambda_hat``, ``omega``) and, when recorded, the true
``f``. Arrays are reachable as attributes (``result.q``) and by key
(``result["q"]``). ``tau[k]`` is the torque held over ``[t[k], t[k+1])``.

A saved ``.npz`` is portable: besides the arrays and ``meta`` it embeds the
description of the robot that was simulated (:func:`describe_robot`: the
URDF's text and the folders its meshes were found in, or the
example-robot-data name with the base and mount options), so that
:meth:`SimulationResult.rebuild_robot` (and ``ffsr-pin view``) works after
the URDF moved or on another machine. Files written before this lack it;
their robot is rebuilt from ``meta["robot_source"]`` as before.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .exceptions import FfsrPinError, InvalidRobotError

if TYPE_CHECKING:
    from .robot import SpaceRobot

_META_KEY = "__meta__"
_ROBOT_KEY = "__robot__"
_EXAMPLE_PREFIX = "example-robot-data:"
log = logging.getLogger(__name__)


def atomic_write_bytes(path: str | os.PathLike[str], write: Any, *, suffix: str = "") -> Path:
    """Write a file atomically: ``write(handle)`` into a temporary file, then rename over ``path``."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix + ".tmp", dir=target.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write text (UTF-8) atomically."""
    return atomic_write_bytes(path, lambda handle: handle.write(text.encode("utf-8")))


class SimulationResult:
    """Time series of one closed-loop run plus its diagnostics.

    Attributes:
        arrays: ``name -> ndarray`` with a leading time axis of length ``N``.
        meta: diagnostics and settings (JSON-serializable): ``momentum_drift``
            (max relative change of the momentum), ``wall_time`` [s],
            ``steps``, ``dt``, ``integrator``, ``controller``, ``robot``...
        robot: the :class:`~ffsr_pin.SpaceRobot` that was simulated (set by
            :func:`~ffsr_pin.simulate`; ``None`` for a loaded result).
        robot_description: the embedded description read from a file
            (:func:`describe_robot`), or ``None``.
    """

    robot: SpaceRobot | None = None  # class defaults: results pickled before these existed
    robot_description: dict[str, Any] | None = None

    def __init__(self, arrays: dict[str, np.ndarray], meta: dict[str, Any] | None = None, *,
                 robot: SpaceRobot | None = None, robot_description: dict[str, Any] | None = None) -> None:
        self.arrays = dict(arrays)
        self.meta = dict(meta or {})
        self.robot = robot
        self.robot_description = robot_description

    def __getstate__(self) -> dict[str, Any]:
        # Travel (e.g. from a Dask worker) with the robot's description rather than its Pinocchio model.
        state = dict(self.__dict__)
        if state.get("robot") is not None:
            state["robot_description"] = self._description()
            state["robot"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(f"result has no array {name!r}; arrays: {', '.join(sorted(arrays))}")

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def __contains__(self, name: object) -> bool:
        return name in self.arrays

    def __iter__(self) -> Iterator[str]:
        return iter(self.arrays)

    def __len__(self) -> int:
        return len(self.arrays["t"]) if "t" in self.arrays else 0

    @property
    def n(self) -> int:
        """Number of joints (columns of ``tau``)."""
        return int(self.arrays["tau"].shape[1])

    def window(self, t_start: float, t_end: float = np.inf) -> np.ndarray:
        """Boolean mask ``(N,)`` of samples with ``t_start <= t <= t_end``."""
        t = self.arrays["t"]
        return (t >= t_start - 1e-12) & (t <= t_end + 1e-12)

    def truncated(self, count: int) -> SimulationResult:
        """The first ``count`` samples (used for partial results)."""
        return SimulationResult({k: v[:count] for k, v in self.arrays.items()}, dict(self.meta), robot=self.robot,
                                robot_description=self.robot_description)

    def _description(self) -> dict[str, Any] | None:
        """The robot's description: of the simulated robot, else the one read from a file."""
        if self.robot is not None:
            return describe_robot(self.robot)
        return self.robot_description

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write every array, the diagnostics and the robot's description to one ``.npz``, atomically.

        The file is written to a temporary file in the same folder, then renamed over ``path``.
        """
        payload = dict(self.arrays)
        payload[_META_KEY] = np.array(json.dumps(self.meta, default=json_default))
        description = self._description()
        if description is not None:
            payload[_ROBOT_KEY] = np.array(json.dumps(description))
        return atomic_write_bytes(path, lambda handle: np.savez_compressed(handle, **payload),  # type: ignore[arg-type]
                                  suffix=".npz")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SimulationResult:
        """Read a result written by :meth:`save` (also files without an embedded robot description).

        Raises:
            FfsrPinError: missing or unreadable file, or not a result.
        """
        try:
            with np.load(path, allow_pickle=False) as archive:
                arrays = {k: archive[k] for k in archive.files}
            meta = json.loads(str(arrays.pop(_META_KEY))) if _META_KEY in arrays else {}
            description = json.loads(str(arrays.pop(_ROBOT_KEY))) if _ROBOT_KEY in arrays else None
        except (OSError, ValueError) as error:
            raise FfsrPinError(f"{os.fspath(path)}: cannot read a simulation result ({error})") from None
        if "t" not in arrays:
            raise FfsrPinError(f"{os.fspath(path)}: not a simulation result (no 't' array)")
        return cls(arrays, meta, robot_description=description)

    def rebuild_robot(self, package_dirs: Sequence[str] = ()) -> SpaceRobot:
        """The robot this result was simulated with.

        The simulated robot itself when the result is in memory; else the embedded description
        (:func:`robot_from_description`); else, for a file written before descriptions were embedded,
        ``meta["robot_source"]``: ``"example-robot-data:NAME"`` mounted with the default base, or a URDF path.

        Args:
            package_dirs: folders searched first for ``package://`` meshes (e.g. on another machine).

        Raises:
            FfsrPinError: nothing recorded, or the robot cannot be built (the message says which).
        """
        if self.robot is not None:
            return self.robot
        if self.robot_description is not None:
            return robot_from_description(self.robot_description, package_dirs=package_dirs)
        source = self.meta.get("robot_source")
        if not source:
            raise FfsrPinError("the result records no robot (no embedded description, and "
                               "meta['robot_source'] is missing)")
        from . import meshes
        from .robot import SpaceRobot

        source = str(source)
        try:
            if source.startswith(_EXAMPLE_PREFIX):
                return SpaceRobot.from_example_robot(source[len(_EXAMPLE_PREFIX):])
            return SpaceRobot.from_urdf(source, package_dirs=meshes.package_search_dirs(source, package_dirs))
        except FfsrPinError as error:
            raise FfsrPinError(f"cannot rebuild the robot of this result from {source!r} ({error})") from None

    def to_html(self, path: str | os.PathLike[str], robot: Any = None, **options: Any) -> Path:
        """Write a self-contained HTML playback (see :mod:`ffsr_pin.viz`)."""
        from . import viz

        return viz.export_html(self, path, robot=robot, **options)

    def __repr__(self) -> str:
        span = f"t in [0, {self.arrays['t'][-1]:.4g}] s" if len(self) else "empty"
        return f"SimulationResult({len(self)} samples, {span}, arrays={sorted(self.arrays)})"


def load(path: str | os.PathLike[str]) -> SimulationResult:
    """Read a :class:`SimulationResult` from ``path`` (``.npz``)."""
    return SimulationResult.load(path)


# ---------------------------------------------------------------------------- robot descriptions
def describe_robot(robot: SpaceRobot) -> dict[str, Any] | None:
    """A JSON-serializable description from which :func:`robot_from_description` rebuilds ``robot``.

    * an example-robot-data arm on a base: ``{"kind": "example-robot-data", "name", "base_mass" [kg],
      "base_inertia" (3, 3) [kg m^2], "base_size" [m], "mount" (4, 4) homogeneous, "lock_joints"}``;
    * a robot loaded from a URDF file: ``{"kind": "urdf", "name", "source" (the file), "urdf" (its text),
      "package_dirs" (absolute)}``;
    * a robot rebuilt from a description: that description;
    * ``None`` for a robot built in Python from a Pinocchio model (nothing to describe it by).

    A robot derived from a loaded one (a mass-scaled nominal model, a campaign's perturbed plant) is
    described by what it was loaded from: the same kinematics and meshes, the loaded masses.
    """
    own = getattr(robot, "_description", None)
    if own is not None:
        return dict(own)
    args = robot._example_robot_args
    if args is not None:
        mount = args["mount"]
        return {"kind": "example-robot-data", "name": args["name"], "base_mass": float(args["base_mass"]),
                "base_inertia": np.asarray(args["base_inertia"], dtype=float).tolist(),
                "base_size": float(args["base_size"]),
                "mount": None if mount is None else np.asarray(mount.homogeneous).tolist(),
                "lock_joints": None if args["lock_joints"] is None else list(args["lock_joints"])}
    source = robot.source
    if source is not None and source.startswith(_EXAMPLE_PREFIX):
        return {"kind": "example-robot-data", "name": source[len(_EXAMPLE_PREFIX):]}
    if source is not None and os.path.isfile(source):
        from .meshes import read_urdf_text

        return {"kind": "urdf", "name": robot.name, "source": os.path.abspath(source), "urdf": read_urdf_text(source),
                "package_dirs": [os.path.abspath(d) for d in robot.package_dirs]}
    return None


def robot_from_description(description: dict[str, Any], *, package_dirs: Sequence[str] = ()) -> SpaceRobot:
    """The :class:`~ffsr_pin.SpaceRobot` of a :func:`describe_robot` description.

    A URDF is built from the embedded text, not from the file (which may have moved or changed). Its
    meshes are looked for in ``package_dirs``, then in the recorded folders that exist here, then in
    example-robot-data's share folder; the visuals are loaded at once, and when a mesh is still missing
    a warning lists the missing ones and the robot has no visuals (viewers draw simple shapes).

    Raises:
        InvalidRobotError: an unknown kind, or the robot cannot be built.
    """
    import pinocchio as pin

    from . import meshes
    from .robot import SpaceRobot

    kind = description.get("kind")
    if kind == "example-robot-data":
        mount = description.get("mount")
        options = {k: description[k] for k in ("base_mass", "base_inertia", "base_size", "lock_joints")
                   if description.get(k) is not None}
        robot = SpaceRobot.from_example_robot(str(description["name"]),
                                              mount=None if mount is None else pin.SE3(np.array(mount, dtype=float)),
                                              **options)
    elif kind == "urdf":
        text, source = str(description["urdf"]), description.get("source")
        recorded = [d for d in description.get("package_dirs", []) if os.path.isdir(d)]
        dirs = meshes.package_search_dirs(None, [*meshes.existing_dirs(package_dirs), *recorded])
        try:
            model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        except (ValueError, RuntimeError) as error:
            raise InvalidRobotError(f"Pinocchio could not build the embedded URDF: {error}", source=source) from None
        try:
            visuals = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL, package_dirs=dirs)
        except (ValueError, RuntimeError, OSError) as error:
            missing = meshes.missing_meshes(text, dirs)
            log.warning("%s: %s visual meshes not found (searched %s): %s; it is drawn as simple shapes",
                        description.get("name"), len(missing) or "some", ", ".join(dirs) or "no folder",
                        ", ".join(missing) or error)
            visuals = pin.GeometryModel()
        robot = SpaceRobot(model, visual_model=visuals, name=description.get("name"), source=source,
                           package_dirs=dirs)
    else:
        raise InvalidRobotError(f"unknown kind of robot description {kind!r}")
    robot._description = dict(description)  # type: ignore[attr-defined]  # a re-saved result embeds it again
    return robot


def json_default(value: Any) -> Any:
    """``json.dumps(..., default=json_default)``: NumPy arrays and scalars as plain lists and numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot serialize {type(value).__name__}")
