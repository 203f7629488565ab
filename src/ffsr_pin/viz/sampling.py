"""Sampling a result for playback: frames at a fixed rate of simulated time and the paths to draw.

Pure NumPy and Pinocchio (no meshcat): what a playback shows is testable
without a viewer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..exceptions import ConfigurationError, NonFiniteError, ShapeError, VisualizationError
from ..model.robot import SpaceRobot
from ..results import SimulationResult
from .configurations import default_end_effector_frames, full_configurations

#: Frame rate of the playback [frames per s of simulated time].
DEFAULT_FPS = 30.0
#: Allowed playback frame rates [1/s].
FPS_RANGE = (25.0, 60.0)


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
        reference: ``(K, 3)`` the task-space reference path ``ee_position_ref``
            [m] (world) at the frames' samples; ``None`` for a run without one.
        target: ``(K, 7)`` the free-floating target's pose (``target_pose``), ``None`` without a target.
        target_sides: ``(3,)`` [m] the box drawn for the target: the uniform box of its mass and
            principal moments (``meta["target"]``), centred on its centre of mass.
        target_com: ``(3,)`` [m] the target's centre of mass in its frame (where the box is centred).
    """

    times: np.ndarray
    q_full: np.ndarray
    actual: dict[str, np.ndarray]
    desired: dict[str, np.ndarray]
    fps: float
    reference: np.ndarray | None = None
    target: np.ndarray | None = None
    target_sides: np.ndarray | None = None
    target_com: np.ndarray | None = None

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
    for name in ("q", "q_ref", "base_position", "base_quaternion", "ee_position_ref"):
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
    reference = None
    if "ee_position_ref" in result:  # a task-space run: its reference path, world frame [m]
        reference = np.asarray(result["ee_position_ref"], dtype=float)[index]
        if reference.shape != (len(index), 3):
            raise ShapeError("ee_position_ref", (len(t), 3), np.shape(result["ee_position_ref"]))
    target, sides, com = _target(result, index)
    return Playback(times=times, q_full=q_full, actual=actual, desired=desired, fps=float(fps), reference=reference,
                    target=target, target_sides=sides, target_com=com)


def _target(result: SimulationResult, index: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None,
                                                                  np.ndarray | None]:
    """The target's poses at the frames' samples and the box drawn for it (``None`` without a target)."""
    if "target_pose" not in result:
        return None, None, None
    poses = np.asarray(result["target_pose"], dtype=float)
    if poses.shape != (len(result.t), 7) or not np.isfinite(poses).all():
        raise ShapeError("target_pose", (len(result.t), 7), poses.shape)
    described = result.meta.get("target") or {}
    mass = float(described.get("mass", 1.0))
    inertia = np.asarray(described.get("inertia", np.eye(3) * mass * 0.02), dtype=float)
    from .geometry import equivalent_box

    sides = equivalent_box(mass, inertia, 0.01, 10.0)
    return poses[index], sides, np.asarray(described.get("com", np.zeros(3)), dtype=float)


def _frame_positions(robot: SpaceRobot, q_full: np.ndarray, ids: dict[str, int]) -> dict[str, np.ndarray]:
    model, data = robot.model, robot.model.createData()
    out = {name: np.empty((len(q_full), 3)) for name in ids}
    for k, q in enumerate(q_full):
        pin.forwardKinematics(model, data, q)
        for name, frame_id in ids.items():
            out[name][k] = pin.updateFramePlacement(model, data, frame_id).translation
    return out


def joint_positions(robot: SpaceRobot, q_full: np.ndarray) -> np.ndarray:
    """World positions ``(K * njoints, 3)`` [m] of every joint origin at each configuration."""
    data = robot.model.createData()
    points = []
    for q in q_full:
        pin.forwardKinematics(robot.model, data, q)
        points += [np.array(M.translation) for M in data.oMi[1:]]
    return np.array(points)
