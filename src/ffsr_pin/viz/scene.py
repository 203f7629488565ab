"""Building a meshcat scene: the robot (Pinocchio's MeshcatVisualizer), camera, trails, markers, animation."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ..model.robot import SpaceRobot
from .geometry import fallback_visual_model
from .sampling import Playback, joint_positions

if TYPE_CHECKING:  # pragma: no cover
    import meshcat

log = logging.getLogger("ffsr_pin.viz")

ACTUAL_COLOR = 0xD62728  # red: actual end-effector path
DESIRED_COLOR = 0x2CA02C  # green: desired end-effector path
REFERENCE_COLOR = 0x1F77B4  # blue: the task-space reference path (ee_position_ref)
TARGET_COLOR = 0xE0B000  # gold: the free-floating target (target_pose)
_TRAIL_CHUNKS = 120  # at most this many line pieces per trail (each made visible at its time)
ROOT = "ffsr"  # meshcat node of this package's own objects (trails, markers, reference path)
_REPEAT_FOREVER = 1_000_000  # meshcat/three.js repetitions for a looping animation


def robot_visualizer(robot: SpaceRobot, viewer: meshcat.Visualizer) -> Any:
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


def trail_objects(viewer: meshcat.Visualizer, name: str, points: np.ndarray, color: int, *,
                  chunks: int) -> list[tuple[str, int]]:
    """Draw ``points`` ``(K, 3)`` as ``chunks`` line pieces; returns ``(node, first frame)`` of each."""
    import meshcat.geometry as mg

    count = len(points)
    bounds = np.unique(np.linspace(0, count - 1, min(chunks, count - 1) + 1).round().astype(int))
    material = mg.LineBasicMaterial(color=color, linewidth=3)
    pieces = []
    for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        node = f"{ROOT}/trails/{name}/{i:04d}"
        viewer[node].set_object(mg.Line(mg.PointsGeometry(points[a:b + 1].T.astype(np.float32)), material))
        pieces.append((node, int(b)))
    return pieces


def reference_line(viewer: meshcat.Visualizer, points: np.ndarray) -> str:
    """Draw the task-space reference path ``points`` ``(K, 3)`` [m] as one static line; returns its node."""
    import meshcat.geometry as mg

    node = f"{ROOT}/reference/ee_position_ref"
    material = mg.LineBasicMaterial(color=REFERENCE_COLOR, linewidth=2)
    viewer[node].set_object(mg.Line(mg.PointsGeometry(points.T.astype(np.float32)), material))
    return node


def _marker(viewer: meshcat.Visualizer, name: str, color: int, radius: float) -> str:
    import meshcat.geometry as mg

    node = f"{ROOT}/markers/{name}"
    viewer[node].set_object(mg.Sphere(radius), mg.MeshLambertMaterial(color=color))
    return node


def _translation(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _target_box(viewer: meshcat.Visualizer, playback: Playback) -> tuple[str | None, list[np.ndarray]]:
    """The free-floating target as a box (``playback.target_sides``) centred on its centre of mass; its
    transforms ``(4, 4)`` per frame. ``(None, [])`` without a target."""
    if playback.target is None or playback.target_sides is None:
        return None, []
    import meshcat.geometry as mg

    node = f"{ROOT}/target"
    viewer[node].set_object(mg.Box(playback.target_sides.tolist()), mg.MeshLambertMaterial(color=TARGET_COLOR))
    com = pin.SE3(np.eye(3), np.zeros(3) if playback.target_com is None else playback.target_com)
    transforms = [(pin.XYZQUATToSE3(pose) * com).homogeneous for pose in playback.target]
    viewer[node].set_transform(transforms[0])
    return node, transforms


def build_scene(robot: SpaceRobot, viewer: meshcat.Visualizer, playback: Playback, *, trails: bool,
                loop: bool, speed: float = 1.0) -> Any:
    """Robot, trails and markers into ``viewer``, plus the meshcat animation of ``playback``.

    The browser plays the animation itself at ``speed`` times real time
    (keyframes every ``1/fps`` s of simulated time, clip rate ``fps * speed``).
    """
    from meshcat.animation import Animation

    vis = robot_visualizer(robot, viewer)
    vis.display(playback.q_full[0])
    base = _base_size(vis)
    all_points = [playback.q_full[:, :3], *playback.actual.values(), *playback.desired.values(),
                  joint_positions(robot, playback.q_full[:: max(1, len(playback.q_full) // 12)])]
    if playback.reference is not None:
        all_points.append(playback.reference)
    _frame_camera(viewer, np.vstack(all_points), base)
    scale = float(np.ptp(np.vstack(all_points), axis=0).max()) or 1.0
    radius = max(0.01, 0.012 * scale)

    pieces: list[tuple[str, int]] = []
    markers: list[tuple[str, np.ndarray]] = []
    target_node, target_transforms = _target_box(viewer, playback)
    if trails and playback.reference is not None:
        reference_line(viewer, playback.reference)
    if trails:
        for label, paths, color in (("actual", playback.actual, ACTUAL_COLOR),
                                    ("desired", playback.desired, DESIRED_COLOR)):
            for frame, points in paths.items():
                pieces += trail_objects(viewer, f"{label}_{frame}", points, color, chunks=_TRAIL_CHUNKS)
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
            if target_node is not None:
                frame[target_node].set_transform(target_transforms[k])
    finally:
        vis.viewer = root_visualizer
    end = float(keys[-1])
    for node, first in pieces:
        # Hidden from the start, shown once the path has reached the piece's end. meshcat gives every node its
        # own clip, as long as its last key, and loops each clip alone: a last key at the piece's reveal time
        # would restart the clip there (hidden again at once). So each clip also keys the animation's end.
        animation.at_frame(root_visualizer, 0.0)[node].set_property("visible", "boolean", False)
        animation.at_frame(root_visualizer, float(keys[first]))[node].set_property("visible", "boolean", True)
        animation.at_frame(root_visualizer, end)[node].set_property("visible", "boolean", True)
    viewer.set_animation(animation, play=True, repetitions=_REPEAT_FOREVER if loop else 1)
    return vis
