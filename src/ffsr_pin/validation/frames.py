"""The one rule of every frame argument: a frame of the robot, by name or index, that moves with it."""

from __future__ import annotations

import difflib

import numpy as np
import pinocchio as pin

from ..exceptions import UnknownFrameError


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
