r"""Meshcat faces of a simulation: a live viewer and a self-contained HTML playback.

Only glue: the robot is drawn by Pinocchio's
:class:`pinocchio.visualize.MeshcatVisualizer`, the scene, animation and
viewer are the ``meshcat`` package's. ``meshcat`` is imported here only, so
``import ffsr_pin`` stays light and headless.

Two faces:

* :class:`MeshcatViewer` (live): starts a meshcat server bound to
  ``127.0.0.1`` only, shows a configuration (:meth:`MeshcatViewer.display`)
  and streams a :class:`~ffsr_pin.results.SimulationResult` in real time, or
  faster or slower (:meth:`MeshcatViewer.play`).
* :func:`export_html` (offline): ONE HTML file holding meshcat's viewer
  (its JavaScript inline), the scene and a meshcat animation. It plays in a
  browser with no network and no server.

What is shown, for a result with arrays ``t (N,)`` [s], ``q (N, n)`` joint
coordinates [rad or m], ``q_ref (N, n)``, ``base_position (N, 3)`` [m] and
``base_quaternion (N, 4)`` ``[x, y, z, w]``:

* the robot, base included, at frames sampled every :math:`1/f` seconds of
  simulated time (:math:`f` = ``fps``, 25 to 60) from the simulation's
  samples (the nearest sample; no interpolation beyond the browser's
  keyframe blending), so the animation lasts the simulated duration;
* the ACTUAL path of each end-effector frame, :math:`p(q_k, x_{b,k})`, and
  the DESIRED path :math:`p(q^{ref}_k, x_{b,k})`: the forward kinematics of
  the reference joint coordinates composed with the ACTUAL base pose
  :math:`x_{b,k}`, i.e. where the reference puts the tool given where the
  base really is. (A joint-space reference defines no world path by itself:
  the base motion that would go with it depends on the dynamics.) Both are
  drawn as trails growing with time, plus a marker at the current point;
* robots whose URDF has no visual: simple shapes per body (a box of the
  base's equivalent inertia, a cylinder per link segment, a sphere per
  joint), never an empty scene.

Conventions: a configuration passed to :meth:`MeshcatViewer.display` is
either the full Pinocchio configuration ``(nq,)`` (base pose first), the
manipulator part ``(nq_m,)`` or joint coordinates ``(n,)`` (continuous joints
as angles), as in :meth:`ffsr_pin.simulation.FreeFloatingPlant.configuration`.
"""

from __future__ import annotations

import base64
import contextlib
import html as html_lib
import io
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
import weakref
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .description import package_search_dirs, robot_from_description
from .exceptions import ConfigurationError, FfsrPinError, NonFiniteError, ShapeError
from .results import SimulationResult, atomic_write_text
from .robot import SpaceRobot

if TYPE_CHECKING:  # pragma: no cover
    import meshcat

__all__ = [
    "DEFAULT_FPS",
    "FPS_RANGE",
    "MeshcatViewer",
    "Playback",
    "VisualizationError",
    "default_end_effector_frames",
    "exit_on_sigterm",
    "export_html",
    "fallback_visual_model",
    "full_configurations",
    "render_html",
    "robot_for_result",
    "sample_result",
    "view_result",
]

log = logging.getLogger(__name__)

#: Frame rate of the playback [frames per s of simulated time].
DEFAULT_FPS = 30.0
#: Allowed playback frame rates [1/s].
FPS_RANGE = (25.0, 60.0)
#: Seconds to wait for the meshcat server subprocess to announce its URLs.
SERVER_START_TIMEOUT = 30.0

_ACTUAL_COLOR = 0xD62728  # red: actual end-effector path
_DESIRED_COLOR = 0x2CA02C  # green: desired end-effector path
_TRAIL_CHUNKS = 120  # at most this many line pieces per trail (each made visible at its time)
_ROOT = "ffsr"  # meshcat node of this module's own objects (trails, markers)
_REPEAT_FOREVER = 1_000_000  # meshcat/three.js repetitions for a looping animation


class VisualizationError(FfsrPinError, ValueError):
    """A result or option cannot be shown (missing array, bad frame rate, no robot...)."""


def _import_meshcat() -> Any:
    """``meshcat`` (silencing the DeprecationWarning its server module raises on import with pyzmq >= 17)."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"meshcat\..*")
        warnings.filterwarnings("ignore", message=r".*zmq\.eventloop\.ioloop is deprecated.*")
        import meshcat
        import meshcat.servers.zmqserver  # noqa: F401
    return meshcat


# ---------------------------------------------------------------------------- configurations
def robot_for_result(result: SimulationResult, *, package_dirs: Sequence[str] = ()) -> SpaceRobot:
    """Rebuild the robot a result was simulated with.

    From ``result.robot_description`` (embedded in a saved ``.npz``;
    :func:`~ffsr_pin.description.robot_from_description`), which needs no
    file of the original machine; for a file written before descriptions were
    embedded, from ``result.meta["robot_source"]``: ``"example-robot-data:NAME"``
    mounted with the default base, or a URDF path.

    Args:
        package_dirs: folders searched first for ``package://`` meshes.

    Raises:
        VisualizationError: nothing recorded, or the robot cannot be rebuilt
            (the message names the source and says to pass ``robot=``).
    """
    if result.robot_description is not None:
        try:
            return robot_from_description(result.robot_description, package_dirs=package_dirs)
        except FfsrPinError as error:
            raise VisualizationError(f"cannot rebuild the robot embedded in this result ({error}); "
                                     "pass robot=SpaceRobot(...)") from None
    source = result.meta.get("robot_source")
    if not source:
        raise VisualizationError("the result records no robot (no embedded description, and "
                                 "meta['robot_source'] is missing); pass robot=SpaceRobot(...)")
    source = str(source)
    try:
        if source.startswith("example-robot-data:"):
            return SpaceRobot.from_example_robot(source.split(":", 1)[1])
        return SpaceRobot.from_urdf(source, package_dirs=package_search_dirs(source, package_dirs))
    except FfsrPinError as error:
        raise VisualizationError(
            f"cannot rebuild the robot of this result from {source!r} ({error}); pass robot=SpaceRobot(...)"
        ) from None


def full_configurations(robot: SpaceRobot, coordinates: Any, base_position: Any = None,
                        base_quaternion: Any = None) -> np.ndarray:
    """Full Pinocchio configurations ``(K, nq)`` from joint coordinates and base poses.

    Args:
        robot: the robot.
        coordinates: ``(K, n)`` joint coordinates (continuous joints as angles
            [rad]) or ``(K, nq_m)`` manipulator configurations.
        base_position: ``(K, 3)`` [m] (default: origin).
        base_quaternion: ``(K, 4)`` ``[x, y, z, w]`` (default: identity);
            normalized here.

    Raises:
        ShapeError, NonFiniteError: wrong shapes or NaN/inf.
    """
    model = robot.model
    coords = np.asarray(coordinates, dtype=float)
    if coords.ndim != 2 or coords.shape[1] not in (robot.n, robot.nq_joints):
        raise ShapeError("q", (coords.shape[0] if coords.ndim else -1, robot.n), coords.shape)
    count = coords.shape[0]
    pos = np.zeros((count, 3)) if base_position is None else np.asarray(base_position, dtype=float)
    quat = (np.tile([0.0, 0.0, 0.0, 1.0], (count, 1)) if base_quaternion is None
            else np.asarray(base_quaternion, dtype=float))
    for name, array, width in (("q", coords, coords.shape[1]), ("base_position", pos, 3),
                               ("base_quaternion", quat, 4)):
        if array.shape != (count, width):
            raise ShapeError(name, (count, width), array.shape)
        bad = np.argwhere(~np.isfinite(array))
        if len(bad):
            raise NonFiniteError(name, tuple(int(i) for i in bad[0]))
    norms = np.linalg.norm(quat, axis=1)
    if np.any(norms < 1e-9):
        raise VisualizationError(f"base_quaternion has a zero row (index {int(np.argmin(norms))})")
    out = np.empty((count, model.nq))
    out[:, :3] = pos
    out[:, 3:7] = quat / norms[:, None]
    if coords.shape[1] == robot.nq_joints:  # Pinocchio's own joint configuration (also when nq_m == n)
        out[:, 7:] = coords
    else:  # joint coordinates of continuous joints: through the manifold
        neutral = pin.neutral(model)
        tangent = np.zeros(model.nv)
        for k in range(count):
            tangent[6:] = coords[k]
            out[k, 7:] = pin.integrate(model, neutral, tangent)[7:]
    return out


def _configuration(robot: SpaceRobot, q: Any, base_pose: Any = None) -> np.ndarray:
    """One full configuration ``(nq,)`` from ``(nq,)``, ``(nq_m,)`` or ``(n,)`` (see the module doc)."""
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape == (robot.model.nq,):
        if base_pose is not None:
            raise VisualizationError("pass base_pose only with a manipulator configuration, not a full one")
        q_full = q.copy()
        q_full[3:7] /= max(float(np.linalg.norm(q_full[3:7])), 1e-12)
        if not np.all(np.isfinite(q_full)):
            raise NonFiniteError("q", int(np.argmax(~np.isfinite(q_full))))
        return q_full
    if q.shape not in ((robot.n,), (robot.nq_joints,)):
        raise ShapeError("q", (robot.model.nq,), q.shape)
    pose = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]) if base_pose is None else np.asarray(base_pose, float)
    if pose.shape != (7,):
        raise ShapeError("base_pose", (7,), pose.shape)
    return full_configurations(robot, q[None], pose[None, :3], pose[None, 3:])[0]


def default_end_effector_frames(robot: SpaceRobot) -> list[str]:
    """The frame(s) whose paths are drawn by default: :attr:`SpaceRobot.end_effector_frame` (the one rule)."""
    return [robot.end_effector_frame]


# ---------------------------------------------------------------------------- fallback geometry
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
    sides = _equivalent_box(float(inertia.mass), np.array(inertia.inertia), radius, scale)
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


def _equivalent_box(mass: float, inertia: np.ndarray, radius: float, scale: float) -> np.ndarray:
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


# ---------------------------------------------------------------------------- sampling a result
@dataclass(frozen=True)
class Playback:
    """A result sampled for display.

    Attributes:
        times: ``(K,)`` simulated time of each frame [s], from ``t[0]``.
        q_full: ``(K, nq)`` full configurations.
        actual: ``frame -> (K, 3)`` world positions of the frame [m].
        desired: ``frame -> (K, 3)`` [m] from ``q_ref`` with the actual base
            pose (empty without ``q_ref``).
        fps: frames per second of simulated time.
    """

    times: np.ndarray
    q_full: np.ndarray
    actual: dict[str, np.ndarray]
    desired: dict[str, np.ndarray]
    fps: float

    @property
    def duration(self) -> float:
        """Simulated duration shown [s]."""
        return float(self.times[-1] - self.times[0])


def _require(result: SimulationResult, names: Sequence[str]) -> None:
    if not isinstance(result, SimulationResult):
        raise VisualizationError(f"expected a SimulationResult, got {type(result).__name__}")
    missing = [n for n in names if n not in result]
    if missing:
        raise VisualizationError(f"the result has no array(s) {missing}; arrays: {', '.join(sorted(result))}")


def sample_result(robot: SpaceRobot, result: SimulationResult, *, fps: float = DEFAULT_FPS,
                  frames: Sequence[str] | str | None = None, fps_range: tuple[float, float] = FPS_RANGE) -> Playback:
    """Down-sample ``result`` to ``fps`` frames per second of simulated time.

    Frame ``k`` shows the sample nearest to ``t[0] + k / fps``; the last frame
    is the last sample, so the playback lasts ``t[-1] - t[0]`` seconds.

    Raises:
        VisualizationError: missing arrays, fewer than two samples, ``t`` not
            increasing, ``fps`` outside ``fps_range``.
        UnknownFrameError: an unknown frame name.
    """
    _require(result, ("t", "q", "base_position", "base_quaternion"))
    if not fps_range[0] <= fps <= fps_range[1]:
        raise ConfigurationError(f"fps must be in [{fps_range[0]:g}, {fps_range[1]:g}], got {fps!r}")
    t = np.asarray(result.t, dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise VisualizationError(f"a playback needs at least two samples, got t of shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise VisualizationError("result.t must be finite and strictly increasing")
    for name in ("q", "q_ref", "base_position", "base_quaternion"):
        if name in result:
            values = np.asarray(result[name], dtype=float)
            if values.ndim != 2 or len(values) != len(t):
                raise ShapeError(name, (len(t), values.shape[-1] if values.ndim else 1), values.shape)
            bad = np.argwhere(~np.isfinite(values))
            if len(bad):
                raise NonFiniteError(name, tuple(int(i) for i in bad[0]))
    duration = t[-1] - t[0]
    count = int(np.floor(duration * fps + 1e-9)) + 1
    times = t[0] + np.arange(count) / fps
    if times[-1] < t[-1] - 1e-9:
        times = np.append(times, t[-1])
    index = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    index -= (times - t[index - 1]) < (t[index] - times)  # nearest sample
    q_full = full_configurations(robot, result.q[index], result.base_position[index],
                                 result.base_quaternion[index])
    names = [frames] if isinstance(frames, str) else list(frames or default_end_effector_frames(robot))
    ids = {name: robot.frame_id(name) for name in names}
    actual = _frame_positions(robot, q_full, ids)
    desired: dict[str, np.ndarray] = {}
    if "q_ref" in result:
        q_ref_full = full_configurations(robot, result.q_ref[index], result.base_position[index],
                                         result.base_quaternion[index])
        desired = _frame_positions(robot, q_ref_full, ids)
    return Playback(times=times, q_full=q_full, actual=actual, desired=desired, fps=float(fps))


def _frame_positions(robot: SpaceRobot, q_full: np.ndarray, ids: dict[str, int]) -> dict[str, np.ndarray]:
    model, data = robot.model, robot.model.createData()
    out = {name: np.empty((len(q_full), 3)) for name in ids}
    for k, q in enumerate(q_full):
        pin.forwardKinematics(model, data, q)
        for name, frame_id in ids.items():
            out[name][k] = pin.updateFramePlacement(model, data, frame_id).translation
    return out


def _joint_positions(robot: SpaceRobot, q_full: np.ndarray) -> np.ndarray:
    """World positions ``(K * njoints, 3)`` [m] of every joint origin at each configuration."""
    data = robot.model.createData()
    points = []
    for q in q_full:
        pin.forwardKinematics(robot.model, data, q)
        points += [np.array(M.translation) for M in data.oMi[1:]]
    return np.array(points)


# ---------------------------------------------------------------------------- meshcat glue
class _SceneRecorder:
    """A meshcat "window" that records commands (as meshcat's server does) instead of sending them.

    Keeps meshcat's scene tree (last object, properties and transform of each
    node) and packs it into commands for the static HTML.
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.animation: bytes | None = None

    def send(self, command: Any) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = [p for p in str(data.get("path", "")).split("/") if p]
        if kind == "set_animation":
            self.animation = packed
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()

    def commands(self) -> list[bytes]:
        """Packed commands in replay order: objects, properties, transforms, then the animation."""
        from meshcat.servers.tree import walk

        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out


def _robot_visualizer(robot: SpaceRobot, viewer: meshcat.Visualizer) -> Any:
    """Pinocchio's MeshcatVisualizer for ``robot`` (fallback shapes without visuals), loaded in ``viewer``."""
    import warnings

    from pinocchio.visualize import MeshcatVisualizer

    try:
        visuals = robot.visual_model
    except (ValueError, RuntimeError, OSError) as error:  # e.g. a mesh file that cannot be found
        log.warning("cannot load the visuals of %s (%s); drawing simple shapes", robot.name, error)
        visuals = pin.GeometryModel()
    if visuals.ngeoms == 0:
        log.info("%s has no visual geometry; drawing simple shapes per body", robot.name)
        visuals = fallback_visual_model(robot.model)
    vis = MeshcatVisualizer(robot.model, visual_model=visuals)
    vis.initViewer(viewer=viewer)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        vis.loadViewerModel(rootNodeName="robot")
    skipped = [str(w.message).splitlines()[0] for w in caught
               if any(k in str(w.message).lower() for k in ("geometry object", "mesh"))]
    if skipped:
        log.warning("%d visual(s) of %s not shown: %s", len(skipped), robot.name, "; ".join(skipped[:3]))
    if len(skipped) == visuals.ngeoms:  # nothing could be drawn: fall back rather than show an empty scene
        vis = MeshcatVisualizer(robot.model, visual_model=fallback_visual_model(robot.model))
        vis.initViewer(viewer=viewer)
        vis.loadViewerModel(rootNodeName="robot")
    return vis


def _frame_camera(viewer: meshcat.Visualizer, points: np.ndarray, base_size: float) -> None:
    """Center the scene on ``points`` ``(K, 3)`` and back the camera off to see them all.

    meshcat orbits its camera about the world origin; the scene (node
    ``/meshcat``) is shifted so that the centre of the points is there.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.5 * base_size, 0.2)
    shift = np.eye(4)
    shift[:3, 3] = -center
    viewer.set_transform(shift)
    # meshcat's grid (an inertial reference for the drift) just below the scene, its axes helper hidden
    viewer["/Grid"].set_transform(_translation(np.array([0.0, 0.0, lo[2] - center[2] - 0.5 * base_size - 0.05])))
    viewer["/Axes"].set_property("visible", False)
    direction = np.array([0.2, -0.55, 1.0])  # from slightly right, in front and well above (world z up)
    eye = 1.7 * radius * direction / np.linalg.norm(direction)
    # meshcat's camera lives in a y-up frame: world (x, y, z) is (x, z, -y) there.
    viewer["/Cameras/default/rotated/<object>"].set_property("position", [eye[0], eye[2], -eye[1]])


def _base_size(vis: Any) -> float:
    sizes = [max(getattr(g.geometry, "halfSide", np.zeros(3))) * 2 for g in vis.visual_model.geometryObjects
             if g.parentJoint == 1 and hasattr(g.geometry, "halfSide")]
    return float(max(sizes, default=0.5))


def _trail_objects(viewer: meshcat.Visualizer, name: str, points: np.ndarray, color: int, *,
                   chunks: int) -> list[tuple[str, int]]:
    """Draw ``points`` ``(K, 3)`` as ``chunks`` line pieces; returns ``(node, first frame)`` of each."""
    import meshcat.geometry as mg

    count = len(points)
    bounds = np.unique(np.linspace(0, count - 1, min(chunks, count - 1) + 1).round().astype(int))
    material = mg.LineBasicMaterial(color=color, linewidth=3)
    pieces = []
    for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        node = f"{_ROOT}/trails/{name}/{i:04d}"
        viewer[node].set_object(mg.Line(mg.PointsGeometry(points[a:b + 1].T.astype(np.float32)), material))
        pieces.append((node, int(b)))
    return pieces


def _marker(viewer: meshcat.Visualizer, name: str, color: int, radius: float) -> str:
    import meshcat.geometry as mg

    node = f"{_ROOT}/markers/{name}"
    viewer[node].set_object(mg.Sphere(radius), mg.MeshLambertMaterial(color=color))
    return node


def _translation(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _build_scene(robot: SpaceRobot, viewer: meshcat.Visualizer, playback: Playback, *, trails: bool,
                 loop: bool, speed: float = 1.0) -> Any:
    """Robot, trails and markers into ``viewer``, plus the meshcat animation of ``playback``.

    The browser plays the animation itself at ``speed`` times real time
    (keyframes every ``1/fps`` s of simulated time, clip rate ``fps * speed``).
    """
    from meshcat.animation import Animation

    vis = _robot_visualizer(robot, viewer)
    vis.display(playback.q_full[0])
    base = _base_size(vis)
    all_points = [playback.q_full[:, :3], *playback.actual.values(), *playback.desired.values(),
                  _joint_positions(robot, playback.q_full[:: max(1, len(playback.q_full) // 12)])]
    _frame_camera(viewer, np.vstack(all_points), base)
    scale = float(np.ptp(np.vstack(all_points), axis=0).max()) or 1.0
    radius = max(0.01, 0.012 * scale)

    pieces: list[tuple[str, int]] = []
    markers: list[tuple[str, np.ndarray]] = []
    if trails:
        for label, paths, color in (("actual", playback.actual, _ACTUAL_COLOR),
                                    ("desired", playback.desired, _DESIRED_COLOR)):
            for frame, points in paths.items():
                pieces += _trail_objects(viewer, f"{label}_{frame}", points, color, chunks=_TRAIL_CHUNKS)
                node = _marker(viewer, f"{label}_{frame}", color, radius * (1.0 if label == "actual" else 0.8))
                viewer[node].set_transform(_translation(points[0]))
                markers.append((node, points))

    animation = Animation(default_framerate=playback.fps * speed)
    keys = (playback.times - playback.times[0]) * playback.fps  # keyframe times in frames (three.js/meshcat)
    root_visualizer = vis.viewer
    try:
        for k, q in enumerate(playback.q_full):
            frame = animation.at_frame(root_visualizer, float(keys[k]))
            vis.viewer = frame  # Pinocchio places every visual through vis.viewer[node].set_transform
            vis.display(q)
            for node, points in markers:
                frame[node].set_transform(_translation(points[k]))
    finally:
        vis.viewer = root_visualizer
    for node, first in pieces:
        # boolean tracks hold the last key: hidden from the start, shown once the path has reached its end
        animation.at_frame(root_visualizer, 0.0)[node].set_property("visible", "boolean", False)
        animation.at_frame(root_visualizer, float(keys[first]))[node].set_property("visible", "boolean", True)
    viewer.set_animation(animation, play=True, repetitions=_REPEAT_FOREVER if loop else 1)
    return vis


# ---------------------------------------------------------------------------- offline HTML
_HTML_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; overflow: hidden; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#ffsr-overlay {{ position: absolute; left: 10px; top: 8px; font: 13px/1.4 sans-serif; color: #fff;
  background: rgba(0, 0, 0, 0.45); padding: 6px 10px; border-radius: 4px; pointer-events: none; }}
#ffsr-overlay .swatch {{ display: inline-block; width: 18px; height: 3px; vertical-align: middle; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="ffsr-overlay"><b>{heading}</b><br>
<span id="ffsr-time">t = 0.00 s</span> / {duration:.2f} s &middot; {fps:g} fps{legend}</div>
<script type="application/json" id="ffsr-playback">{meta_json}</script>
<script>
{meshcat_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = {commands_json};
  for (var i = 0; i < commands.length; i++) {{
    var raw = atob(commands[i]);
    var bytes = new Uint8Array(raw.length);
    for (var j = 0; j < raw.length; j++) {{ bytes[j] = raw.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
  var label = document.getElementById("ffsr-time");
  var t0 = {t0!r};
  function tick() {{
    var shown = viewer.animator.actions.reduce(function (a, b) {{ return Math.max(a, b.time); }}, 0);
    label.textContent = "t = " + (t0 + shown).toFixed(2) + " s";
    requestAnimationFrame(tick);
  }}
  tick();
}})();
</script>
</body>
</html>
"""


def _meshcat_js() -> str:
    meshcat = _import_meshcat()

    path = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as error:
        raise VisualizationError(f"meshcat's viewer script is missing ({path}: {error}); reinstall meshcat") from None


def render_html(robot: SpaceRobot, result: SimulationResult, *, fps: float = DEFAULT_FPS,
                frames: Sequence[str] | str | None = None, trails: bool = True, loop: bool = True,
                title: str | None = None) -> tuple[str, dict[str, Any]]:
    """The playback page as text, and its metadata (see :func:`export_html`)."""
    meshcat = _import_meshcat()

    playback = sample_result(robot, result, fps=fps, frames=frames)
    recorder = _SceneRecorder()
    viewer = meshcat.Visualizer(window=recorder)
    _build_scene(robot, viewer, playback, trails=trails, loop=loop)
    commands = [base64.b64encode(c).decode("ascii") for c in recorder.commands()]
    controller = result.meta.get("controller")
    heading = title or " - ".join(str(x) for x in (robot.name, controller) if x)
    meta = {
        "robot": robot.name, "controller": controller, "fps": playback.fps, "frames": len(playback.times),
        "duration": playback.duration, "t0": float(playback.times[0]),
        "trails": {"actual": sorted(playback.actual) if trails else [],
                   "desired": sorted(playback.desired) if trails else []},
        "desired_path": "forward kinematics of q_ref with the actual base pose",
        "loop": loop,
    }
    legend = ""
    if trails:
        legend = (f'<br><span class="swatch" style="background:#{_ACTUAL_COLOR:06x}"></span> actual '
                  f'&nbsp;<span class="swatch" style="background:#{_DESIRED_COLOR:06x}"></span> desired '
                  "end-effector path")
    page = _HTML_TEMPLATE.format(
        title=html_lib.escape(heading or "ffsr-pin playback"), heading=html_lib.escape(heading or "playback"),
        duration=playback.duration, fps=playback.fps, legend=legend,
        meta_json=json.dumps(meta).replace("</", "<\\/"), meshcat_js=_meshcat_js(),
        commands_json=json.dumps(commands), t0=float(playback.times[0]),
    )
    return page, meta


def export_html(result: SimulationResult, path: str | os.PathLike[str], *, robot: SpaceRobot | None = None,
                **options: Any) -> Path:
    """Write ONE self-contained HTML file that plays ``result`` in a browser, offline.

    The file holds meshcat's viewer script inline and the scene as embedded
    meshcat commands: no network, no server. It shows the robot (base drifting
    and rotating, arm moving), the actual and desired end-effector paths as
    growing trails, a time read-out; it loops (meshcat's panel: play, pause,
    reset, time scrubber, speed).

    Args:
        result: a :class:`~ffsr_pin.results.SimulationResult` with ``t (N,)``,
            ``q (N, n)``, ``base_position (N, 3)``, ``base_quaternion (N, 4)``
            and (for the desired trail) ``q_ref (N, n)``.
        path: the ``.html`` file to write (atomically; parents created).
        robot: the robot that was simulated; default: rebuilt from the
            result (:func:`robot_for_result`).
        **options: ``fps`` (frames per second of simulated time, 25 to 60,
            default 30), ``frames`` (frame name(s) whose paths are drawn,
            default :func:`default_end_effector_frames`), ``trails`` (default
            ``True``), ``loop`` (default ``True``), ``title``.

    Returns:
        The path written.

    Raises:
        VisualizationError: the result cannot be shown or the robot not rebuilt.
        ConfigurationError: an unknown option or an ``fps`` out of range.
        UnknownFrameError: an unknown frame in ``frames``.
    """
    allowed = {"fps", "frames", "trails", "loop", "title"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ConfigurationError(f"unknown export_html option(s) {unknown}; options: {', '.join(sorted(allowed))}")
    if not isinstance(result, SimulationResult):
        raise VisualizationError(f"expected a SimulationResult, got {type(result).__name__}")
    robot = robot if robot is not None else robot_for_result(result)
    page, meta = render_html(robot, result, **options)
    target = atomic_write_text(path, page)
    log.info("wrote %s: %d frames at %g fps over %.3g s, %.2f MB", target, meta["frames"], meta["fps"],
             meta["duration"], len(page.encode("utf-8")) / 1e6)
    return target


# ---------------------------------------------------------------------------- live viewer
def _serve(parent_pid: int) -> None:  # pragma: no cover - runs in the server subprocess
    """Entry point of the server subprocess: meshcat's ZMQ/websocket bridge, HTTP on 127.0.0.1 only.

    Changes to meshcat's bridge (0.3.2):

    * ``wait`` is answered through the ZMQ stream. meshcat answers it on the
      raw socket from a timer callback; the stream then misses the next
      request, and the client hangs in its next ``send`` (the viewer froze
      right after ``wait()`` once a browser had connected).
    * ``clients`` answers the number of connected browsers
      (:meth:`MeshcatViewer.wait` polls it, so waiting can time out).
    * A browser that connects gets every object first and the animation
      last (meshcat sends the root's animation before the objects it drives).
    * The server stops when ``parent_pid`` is no longer its parent: a killed
      viewer process leaves no server behind.
    """
    import tornado.ioloop
    from meshcat.servers import zmqserver
    from meshcat.servers.tree import walk

    class LocalBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self) -> Any:
            app = super().make_app()
            listen = app.listen
            app.listen = lambda port, **kwargs: listen(port, address="127.0.0.1", **kwargs)
            return app

        def wait_for_websockets(self) -> None:
            if self.websocket_pool:
                self.zmq_stream.send(b"ok")
            else:
                self.ioloop.call_later(0.1, self.wait_for_websockets)

        def handle_zmq(self, frames: list[bytes]) -> None:
            if frames[0] == b"clients":
                self.zmq_socket.send(str(len(self.websocket_pool)).encode("ascii"))
            else:
                super().handle_zmq(frames)

        def send_scene(self, websocket: Any) -> None:
            animations = []
            for node in walk(self.tree):
                if node.object is not None:
                    websocket.write_message(node.object, binary=True)
                for prop in node.properties:
                    websocket.write_message(prop, binary=True)
                if node.transform is not None:
                    websocket.write_message(node.transform, binary=True)
                if node.animation is not None:
                    animations.append(node.animation)
            for animation in animations:
                websocket.write_message(animation, binary=True)

    bridge = LocalBridge(host="127.0.0.1")
    sys.stdout.write(f"zmq_url={bridge.zmq_url}\nweb_url={bridge.web_url}\n")
    sys.stdout.flush()
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)  # the parent stops reading: later prints must not hit a closed pipe

    def stop_if_orphaned() -> None:
        if os.getppid() != parent_pid:
            tornado.ioloop.IOLoop.current().stop()

    tornado.ioloop.PeriodicCallback(stop_if_orphaned, 500).start()
    bridge.run()


def _stop_process(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@contextlib.contextmanager
def exit_on_sigterm() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise ``SystemExit(128 + signal)``.

    Python's default for these signals ends the process at once, skipping
    ``finally`` clauses and context managers, e.g. the
    :meth:`MeshcatViewer.close` that stops the meshcat server. Used by
    ``ffsr-pin view``; the previous handlers are restored on exit. Outside the
    main thread (where handlers cannot be installed) it does nothing.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise SystemExit(128 + signum)

    previous = {}
    for name in ("SIGTERM", "SIGHUP"):
        number = getattr(signal, name, None)
        if number is not None:
            previous[number] = signal.signal(number, handler)
    try:
        yield
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


class MeshcatViewer:
    """A live meshcat viewer of a :class:`SpaceRobot` (server on 127.0.0.1 only).

    Starts meshcat's server in a subprocess whose web server listens on the
    loopback interface only (see :func:`_serve` for what it changes in
    meshcat's server), connects to it and loads the robot (Pinocchio's
    MeshcatVisualizer; simple shapes for a robot without visuals). Nothing is
    printed: the URL is :attr:`url`. Use as a context manager or call
    :meth:`close`; the server also stops when this process ends (normally,
    or killed: the server watches its parent).

    Two ways to show a result: :meth:`animate` (the browser plays a meshcat
    animation by itself; every browser that connects, now or later, plays it
    from the start; what ``ffsr-pin view`` uses) and :meth:`play` (streams
    the configurations from Python in real time; a browser that connects
    late sees the rest only).

    Args:
        robot: the robot to show.
        zmq_url: connect to an already running ``meshcat-server`` instead of
            starting one (its binding is then the caller's business).

    Attributes:
        url: the web address to open, e.g. ``http://127.0.0.1:7000/static/``.
        robot: the robot.
        visualizer: the ``pinocchio.visualize.MeshcatVisualizer``.
        viewer: the ``meshcat.Visualizer``.
        animation_duration: wall-clock duration [s] of one pass of the last
            :meth:`animate` (``None`` before).
    """

    def __init__(self, robot: SpaceRobot, *, zmq_url: str | None = None) -> None:
        meshcat = _import_meshcat()

        self.robot = robot
        self._process: subprocess.Popen[bytes] | None = None
        if zmq_url is None:
            zmq_url, self._process = self._start_server()
            self._finalizer = weakref.finalize(self, _stop_process, self._process)
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL; we return it instead
            self.viewer = meshcat.Visualizer(zmq_url=zmq_url)
        self.url: str = self.viewer.url()
        self.zmq_url = zmq_url
        self.visualizer = _robot_visualizer(robot, self.viewer)
        self._trail_nodes: list[str] = []
        self.animation_duration: float | None = None
        self.display(robot.full_configuration(robot.neutral()))

    @staticmethod
    def _start_server() -> tuple[str, subprocess.Popen[bytes]]:
        errors = tempfile.TemporaryFile()
        # the server imports this very ffsr_pin (e.g. a source tree on sys.path, not an installed copy)
        package_parent = str(Path(__file__).resolve().parent.parent)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (package_parent, os.environ.get("PYTHONPATH"))
                                                          if p))
        process = subprocess.Popen(
            [sys.executable, "-u", "-c", f"from ffsr_pin.viz import _serve; _serve({os.getpid()})"],
            stdout=subprocess.PIPE, stderr=errors, stdin=subprocess.DEVNULL, start_new_session=True, env=env,
        )
        urls: dict[str, str] = {}
        deadline = time.monotonic() + SERVER_START_TIMEOUT
        assert process.stdout is not None
        while len(urls) < 2 and time.monotonic() < deadline:
            line = process.stdout.readline().decode("utf-8", "replace").strip()
            if not line and process.poll() is not None:
                break
            key, _, value = line.partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        if len(urls) < 2:
            _stop_process(process)
            errors.seek(0)
            detail = errors.read().decode("utf-8", "replace").strip().splitlines()[-3:]
            raise VisualizationError(f"the meshcat server did not start: {' | '.join(detail) or 'no output'}")
        errors.close()
        process.stdout.close()
        return urls["zmq_url"], process

    @property
    def server_pid(self) -> int | None:
        """Process id of the meshcat server started by this viewer (``None`` with an external server)."""
        return None if self._process is None else self._process.pid

    # -------------------------------------------------------------- use
    def browser_count(self) -> int | None:
        """Browsers connected now; ``None`` for an external server that cannot tell."""
        socket = self.viewer.window.zmq_socket
        socket.send(b"clients")
        reply = socket.recv().decode("utf-8", "replace")
        return int(reply) if reply.isdigit() else None

    def wait(self, timeout: float | None = None) -> None:
        """Block until a browser is connected to :attr:`url` (at most ``timeout`` seconds; default: no limit).

        Raises:
            VisualizationError: no browser connected within ``timeout``.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            count = self.browser_count()
            if count is None:  # an external meshcat-server: its own (blocking) wait
                self.viewer.wait()
                return
            if count > 0:
                return
            if deadline is not None and time.monotonic() >= deadline:
                raise VisualizationError(f"no browser connected to {self.url} within {timeout:g} s")
            time.sleep(0.1)

    def display(self, q: Any, *, base_pose: Any = None) -> np.ndarray:
        """Show one configuration; returns the full configuration ``(nq,)`` shown.

        Args:
            q: full configuration ``(nq,)``, manipulator configuration
                ``(nq_m,)`` or joint coordinates ``(n,)``.
            base_pose: ``(7,)`` ``[x, y, z, qx, qy, qz, qw]`` with a
                manipulator ``q`` (default: origin, identity).
        """
        q_full = _configuration(self.robot, q, base_pose)
        self.visualizer.display(q_full)
        return q_full

    def animate(self, result: SimulationResult, *, speed: float = 1.0, fps: float = DEFAULT_FPS,
                trails: bool = True, frames: Sequence[str] | str | None = None, loop: bool = True) -> float:
        """Send ``result`` as a meshcat animation that the browser plays by itself; returns one pass [s].

        The scene is the one of :func:`export_html` (robot, growing actual
        and desired end-effector trails, camera framing the motion), played
        at ``speed`` times real time: one pass lasts the simulated duration
        divided by ``speed`` seconds. It replaces the scene shown so far. The
        server keeps it: every browser that connects, also later, plays it
        from the start; meshcat's panel pauses, scrubs and replays it.

        Args:
            result: the result (see :func:`export_html`).
            speed: playback speed factor (``2``: twice real time).
            fps: keyframes per second of simulated time (25 to 60).
            trails: draw the end-effector paths.
            frames: frame name(s) whose paths are drawn (default
                :func:`default_end_effector_frames`).
            loop: repeat forever (else play once).

        Raises:
            ConfigurationError: ``speed <= 0`` or ``fps`` out of range.
        """
        if not (np.isfinite(speed) and speed > 0):
            raise ConfigurationError(f"speed must be a positive number, got {speed!r}")
        playback = sample_result(self.robot, result, fps=fps, frames=frames)
        self.viewer.delete()
        self._trail_nodes = []
        self.visualizer = _build_scene(self.robot, self.viewer, playback, trails=trails, loop=loop, speed=speed)
        self.animation_duration = playback.duration / speed
        return self.animation_duration

    def play(self, result: SimulationResult, *, speed: float = 1.0, fps: float = DEFAULT_FPS,
             trails: bool = True, frames: Sequence[str] | str | None = None,
             sleep: Callable[[float], None] = time.sleep) -> float:
        """Stream ``result`` to the viewer in real time times ``speed``; returns the wall time [s].

        ``speed=2`` plays twice as fast, ``0.5`` at half speed. Frames are
        sampled every ``1/fps`` s of simulated time (10 to 60 fps); a frame
        that is late is shown anyway, so a slow link shows fewer, not later,
        frames. ``trails`` draws the whole actual and desired end-effector
        paths first. (:meth:`animate` leaves the timing to the browser.)

        Raises:
            ConfigurationError: ``speed <= 0`` or ``fps`` out of range.
        """
        if not (np.isfinite(speed) and speed > 0):
            raise ConfigurationError(f"speed must be a positive number, got {speed!r}")
        playback = sample_result(self.robot, result, fps=fps, frames=frames, fps_range=(10.0, 60.0))
        self.clear_trails()
        if trails:
            for label, paths, color in (("actual", playback.actual, _ACTUAL_COLOR),
                                        ("desired", playback.desired, _DESIRED_COLOR)):
                for frame, points in paths.items():
                    self._trail_nodes += [n for n, _ in _trail_objects(self.viewer, f"{label}_{frame}",
                                                                       points, color, chunks=1)]
        start = time.perf_counter()
        for k, q_full in enumerate(playback.q_full):
            due = (playback.times[k] - playback.times[0]) / speed
            lag = due - (time.perf_counter() - start)
            if lag > 0:
                sleep(lag)
            elif k + 1 < len(playback.q_full) and -lag > 1.0 / (fps * speed):
                continue  # behind by more than a frame: skip this one
            self.visualizer.display(q_full)
        return time.perf_counter() - start

    def clear_trails(self) -> None:
        """Remove the trails drawn by :meth:`play` or :meth:`animate`."""
        self.viewer[_ROOT].delete()
        self._trail_nodes = []

    def static_html(self) -> str:
        """The current scene as meshcat's standalone HTML (a snapshot, no animation)."""
        return str(self.viewer.static_html())

    def close(self) -> None:
        """Stop the server started by this viewer (no-op when connected to an external one)."""
        if self._process is not None:
            self._finalizer()
            self._process = None

    def __enter__(self) -> MeshcatViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"MeshcatViewer({self.robot.name!r}, url={self.url!r})"


def view_result(result: SimulationResult, *, robot: SpaceRobot | None = None, speed: float = 1.0,
                wait_for_browser: bool = True, timeout: float | None = None,
                announce: Callable[[str], None] | None = None, **options: Any) -> MeshcatViewer:
    """Play a result in a live viewer (``ffsr-pin view RESULT.npz``; ``--html`` uses :func:`export_html`).

    Starts a :class:`MeshcatViewer` and sends the result as an animation
    (:meth:`MeshcatViewer.animate`: the browser plays it by itself, from the
    start for every browser that connects, looping). Then it calls
    ``announce(message)`` (e.g. ``print``) with the URL, saying that it waits
    for a browser; waits for one (``wait_for_browser``, at most ``timeout``
    seconds) and announces that it plays. Returns the viewer, still open:
    close it (or use it as a context manager); its server also stops when
    this process ends.

    Args:
        result, robot: as :func:`export_html`.
        speed: playback speed factor.
        wait_for_browser: block until a browser is connected.
        timeout: at most this long [s] (default: no limit).
        announce: called with each message for the user.
        **options: ``fps``, ``frames``, ``trails``, ``loop`` of
            :meth:`MeshcatViewer.animate`.

    Raises:
        ConfigurationError: an unknown option, bad ``speed`` or ``fps``.
        VisualizationError: the result cannot be shown, or no browser within ``timeout``.
    """
    allowed = {"fps", "frames", "trails", "loop"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ConfigurationError(f"unknown view_result option(s) {unknown}; options: {', '.join(sorted(allowed))}")
    robot = robot if robot is not None else robot_for_result(result)
    say = announce if announce is not None else (lambda message: None)
    viewer = MeshcatViewer(robot)
    try:
        duration = viewer.animate(result, speed=speed, **options)
        if wait_for_browser:
            say(f"meshcat viewer at {viewer.url} - waiting for a browser to connect (open that address; "
                "Ctrl-C to quit)")
            viewer.wait(timeout)
            say(f"browser connected: playing {duration * speed:.2f} s of simulated time at speed {speed:g} "
                f"({duration:.2f} s per pass{', looping' if options.get('loop', True) else ''})")
        else:
            say(f"meshcat viewer at {viewer.url} (open it in a browser)")
    except BaseException:
        viewer.close()
        raise
    return viewer
