"""Reading a URDF into Pinocchio: the model (urdfdom's diagnostics in the error), mimic joints locked, visuals.

Used by :class:`ffsr_pin.model.robot.SpaceRobot` (``from_urdf``, ``from_example_robot``,
``visual_model``); every failure is an :class:`~ffsr_pin.exceptions.InvalidRobotError`
(a :class:`~ffsr_pin.exceptions.MissingMeshError` for a mesh) naming the file.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import re
import sys
import tempfile
import threading
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidRobotError, MissingMeshError, RobotDescriptionWarning
from ..validation import mimic_joints

#: Serializes the redirection of file descriptor 2 (process-wide) around Pinocchio's parsers.
_STDERR_LOCK = threading.Lock()


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2 (urdfdom's diagnostics) into ``[text]``.

    urdfdom prints the reason a URDF is refused (two roots, a joint naming a
    missing link, a duplicate link) to stderr and Pinocchio raises a generic
    error; the text is captured here so that the project error can carry it.

    A fatal error inside (a segmentation fault, an abort) cannot restore the
    descriptor, so for the time of the redirection :mod:`faulthandler` reports
    fatal signals on the REAL stderr (the saved descriptor): such a crash
    prints ``Fatal Python error: ...`` and the Python traceback there instead
    of vanishing into the sink. (The structures known to crash Pinocchio are
    refused before it sees the file: :func:`ffsr_pin.validation.check_urdf_text`.)
    """
    captured: list[str] = []
    with _STDERR_LOCK, tempfile.TemporaryFile() as sink:
        sys.stderr.flush()
        try:
            saved = os.dup(2)
        except OSError:  # no file descriptor 2 (e.g. a windowless interpreter): nothing to capture
            yield [""]
            return
        was_enabled = faulthandler.is_enabled()
        faulthandler.enable(file=saved)
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            if was_enabled:  # as before, on the process's stderr (its former file is not known)
                faulthandler.enable(file=2)
            else:
                faulthandler.disable()
            os.close(saved)
            sink.seek(0)
            captured.append(sink.read().decode("utf-8", "replace"))


def _urdfdom_reason(text: str) -> str:
    """urdfdom's messages, without the C++ source locations it appends (``at line N in <file>``)."""
    lines = [line.strip() for line in text.splitlines()]
    lines = [re.sub(r"^Error:\s*", "", line) for line in lines if line and not re.match(r"at line \d+ in ", line)]
    return "; ".join(lines)


def build_urdf_model(source: str, *, xml: str | None = None) -> pin.Model:
    """``pin.buildModelFromUrdf`` of the file ``source`` (``pin.buildModelFromXML`` of ``xml`` when it is
    given; ``source`` then names it in messages) with a free-flyer root; urdfdom's stderr becomes the
    error message. Check the text first (:func:`ffsr_pin.validation.check_urdf_text`): Pinocchio
    crashes on some structures."""
    with _captured_stderr() as stderr:
        try:
            if xml is None:
                model = pin.buildModelFromUrdf(source, pin.JointModelFreeFlyer())
            else:
                model = pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
            error = None
        except (ValueError, RuntimeError) as caught:
            model, error = None, caught
    if model is None:
        reason = _urdfdom_reason(stderr[0])
        detail = f"urdfdom: {reason}" if reason else str(error)
        raise InvalidRobotError(f"Pinocchio could not build the model: {detail}", source=source)
    if stderr[0].strip():
        sys.stderr.write(stderr[0])  # warnings of a successful parse are not swallowed
    return model


def reduce_locked_joints(model: pin.Model, root: ET.Element, lock: Sequence[str], *, source: str | None,
                 visuals: pin.GeometryModel | None = None,
                 ) -> tuple[pin.Model, pin.GeometryModel | None, list[str]]:
    """Lock the joints ``lock`` plus every mimic joint of ``root`` and the joint it follows.

    ffsr-pin does not simulate mimic couplings (Pinocchio's ABA, the plant's
    forward dynamics, does not support ``JointModelMimic``), and treating them
    as independent joints would be silently wrong. A mimic joint and the joint
    it follows are therefore locked (``pin.buildReducedModel``) at the neutral
    configuration with the mimic joint at ``multiplier * q_follows + offset``,
    so that the coupling holds; one warning lists those not already in ``lock``.

    Returns:
        The reduced model, the reduced ``visuals`` (``None`` if none given)
        and the names of all locked joints.

    Raises:
        InvalidRobotError: a joint to lock is not in the model.
    """
    joints = [model.names[j] for j in range(2, model.njoints)]  # the manipulator's (not the free flyer)
    mimics = [m for m in mimic_joints(root) if m.joint in joints]
    names = list(dict.fromkeys([*lock, *(n for m in mimics for n in (m.joint, m.follows))]))
    missing = [n for n in names if n not in joints]
    if missing:
        raise InvalidRobotError(f"cannot lock unknown joint(s) {missing}; joints: {', '.join(joints)}",
                                source=source)
    if not names:
        return model, visuals, []
    q_ref = pin.neutral(model)
    for mimic in mimics:
        follows = model.joints[model.getJointId(mimic.follows)]
        joint = model.joints[model.getJointId(mimic.joint)]
        value = mimic.multiplier * (q_ref[follows.idx_q] if follows.nq == 1 else 0.0) + mimic.offset
        if joint.nq == 1:
            q_ref[joint.idx_q] = value
        elif joint.nq == 2:  # continuous: (cos, sin)
            q_ref[joint.idx_q:joint.idx_q + 2] = (np.cos(value), np.sin(value))
    added = [m for m in mimics if m.joint not in lock or m.follows not in lock]  # not already asked for
    if added:
        followed = ", ".join(dict.fromkeys(repr(m.follows) for m in added))
        warnings.warn(
            f"{source + ': ' if source else ''}ffsr-pin does not simulate mimic joints (Pinocchio's ABA, "
            "which the free-floating plant uses, does not support them): locked, at the neutral pose "
            "where the coupling holds, the mimic joint(s) "
            + ", ".join(f"{m.joint!r} (follows {m.follows!r})" for m in added)
            + f" and the joint(s) they follow, {followed}",
            RobotDescriptionWarning, stacklevel=3)
    ids = [model.getJointId(n) for n in names]
    if visuals is None:
        reduced = pin.buildReducedModel(model, ids, q_ref)
    else:
        reduced, visuals = pin.buildReducedModel(model, visuals, ids, q_ref)
    reduced.name = model.name
    return reduced, visuals, names


def build_visuals(model: pin.Model, source: str, package_dirs: Sequence[str], *,
                  xml: str | None = None) -> pin.GeometryModel:
    """``pin.buildGeomFromUrdf`` (visuals) of the file ``source`` (``pin.buildGeomFromUrdfString`` of ``xml``
    when it is given); a mesh it cannot find or read becomes a :class:`MissingMeshError`."""
    with _captured_stderr() as stderr:
        try:
            if xml is not None:
                return pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL,
                                                   package_dirs=list(package_dirs))
            return pin.buildGeomFromUrdf(model, source, pin.GeometryType.VISUAL, package_dirs=list(package_dirs))
        except (ValueError, RuntimeError) as error:
            text = str(error)
    if stderr[0].strip():
        sys.stderr.write(stderr[0])
    # Pinocchio: "Mesh package://p/m.stl could not be found."; coal/assimp: "Unable to open file "/abs/m.stl"."
    found = re.search(r"Mesh (.+?) could not be found", text) or re.search(r'Unable to open file "([^"]+)"', text)
    mesh = found.group(1) if found else "?"
    searched = ", ".join(package_dirs) if package_dirs else "none"
    reason = "" if found else f" ({' '.join(text.split())})"
    raise MissingMeshError(
        f"cannot load the visuals: mesh {mesh!r} not found or unreadable{reason}; package dirs searched: "
        f"{searched} (pass package_dirs=[...] to SpaceRobot.from_urdf)",
        mesh=mesh, package_dirs=package_dirs, source=source)
