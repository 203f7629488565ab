r"""Scaling a robot's masses and inertias: the one place where a body's inertia is rescaled.

Used for nominal models (:func:`ffsr_pin.scenario.presets.perturbed_copy`, a
scenario file's ``mass_scale``) and for the perturbed plants of a campaign
(:mod:`ffsr_pin.scenario.perturbation`).

A body inertia is :math:`(m, c, I_c)`: mass [kg], centre of mass ``c`` ``(3,)``
in the joint frame [m], rotational inertia about the centre of mass ``(3, 3)``
[kg m^2]. Scaling the mass by :math:`k` with the shape kept scales
:math:`I_c` by :math:`k` too.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import ConfigurationError
from ..validation import check_inertia
from .robot import SpaceRobot


def scaled_inertia(body: pin.Inertia, mass_scale: float, moment_scale: Any = None,
                   com_shift: Any = None, *, what: str = "body") -> pin.Inertia:
    r"""A body inertia with mass ``m * mass_scale``, lever ``c + com_shift`` and scaled second moments.

    The principal second moments :math:`s` of the rotational inertia about the
    centre of mass are multiplied by ``mass_scale * moment_scale`` ``(3,)``
    (axes in ascending order of the principal moments), so a physical inertia
    stays physical. Identity factors return ``body`` itself, unchanged to the
    bit; with ``moment_scale`` and ``com_shift`` left out (the shape kept) the
    result is exactly :math:`(k m, c, k I_c)`.

    Args:
        body: the inertia.
        mass_scale: the mass factor :math:`k > 0`.
        moment_scale: ``(3,)`` factors of the principal second moments (mass factor excluded); default ones.
        com_shift: ``(3,)`` centre-of-mass shift in the joint frame [m]; default zero.
        what: the body's name in error messages.

    Raises:
        InvalidRobotError: factors that make the body unphysical (a mass or second-moment factor
            <= 0), checked by :func:`~ffsr_pin.validation.check_inertia` naming ``what``, before
            Pinocchio would refuse it with a bare ``RuntimeError``.
    """
    if moment_scale is None and com_shift is None:
        if mass_scale == 1.0:
            return body
        check_inertia(float(body.mass) * mass_scale, mass_scale * np.array(body.inertia), what=what)
        return pin.Inertia(float(body.mass) * mass_scale, np.array(body.lever),
                           mass_scale * np.array(body.inertia))
    moment_scale = np.ones(3) if moment_scale is None else np.asarray(moment_scale, dtype=float)
    com_shift = np.zeros(3) if com_shift is None else np.asarray(com_shift, dtype=float)
    if mass_scale == 1.0 and np.all(moment_scale == 1.0) and not com_shift.any():
        return body
    moments, axes = np.linalg.eigh(np.array(body.inertia))
    second = 0.5 * (moments.sum() - 2.0 * moments)  # s_i = (l_j + l_k - l_i) / 2
    second = np.maximum(second, 0.0) * mass_scale * moment_scale
    new_moments = second.sum() - second  # l_i = s_j + s_k
    rotational = axes @ np.diag(new_moments) @ axes.T
    rotational = 0.5 * (rotational + rotational.T)
    check_inertia(float(body.mass) * mass_scale, rotational, what=what)
    return pin.Inertia(float(body.mass) * mass_scale, np.array(body.lever) + com_shift, rotational)


def scaled_arm(robot: SpaceRobot, mass_scale: float, *, name: str | None = None,
               source: str | None = None) -> SpaceRobot:
    """A new :class:`SpaceRobot` whose manipulator bodies have mass and inertia times ``mass_scale``.

    Centres of mass are kept; the base is unchanged. The copy never shares
    the model of ``robot``.

    Args:
        robot: the robot.
        mass_scale: the factor, ``> 0``.
        name: the copy's name (default ``robot.name``, with ``_mass_xK`` unless ``K == 1``).
        source: the copy's source (default ``robot.source``).

    Raises:
        ConfigurationError: ``mass_scale`` is not a positive number.
    """
    if not (np.isfinite(mass_scale) and mass_scale > 0):
        raise ConfigurationError(f"mass_scale must be a positive number, got {mass_scale}")
    model = pin.Model(robot.model)
    for j in range(2, model.njoints):
        model.inertias[j] = scaled_inertia(robot.model.inertias[j], float(mass_scale))
    if name is None:
        name = robot.name if mass_scale == 1.0 else f"{robot.name}_mass_x{mass_scale:g}"
    return robot.with_model(model, name=name, source=source)


def with_payload(robot: SpaceRobot, frame: str | int, payload: pin.Inertia, *, remove: bool = False,
                 name: str | None = None) -> SpaceRobot:
    r"""A new :class:`SpaceRobot` with ``payload`` rigidly added to (or removed from) the body carrying ``frame``.

    Same topology (joints, frames, ``nq``, ``nv``) as ``robot``: only the inertia of the frame's parent
    joint changes. The payload's inertia is given in ``frame`` (mass [kg], centre of mass ``(3,)`` [m]
    and rotational inertia about it ``(3, 3)`` [kg m^2], in the frame's axes) and transported to the
    joint with Pinocchio: :math:`I_j' = I_j \pm {}^jX_f^{*} I_p` (``frame.placement.act``; the sum or
    difference of the dynamic parameters, which are linear in the inertia). The copy never shares the
    model of ``robot``; its visuals are those of ``robot``.

    Args:
        robot: the robot.
        frame: a frame name or index of ``robot``.
        payload: the payload's inertia in ``frame``.
        remove: subtract instead of add (a payload dropped).
        name: the copy's name (default ``robot.name``).

    Raises:
        UnknownFrameError: ``frame`` is not a frame of ``robot``.
        InvalidRobotError: the body's new inertia is unphysical (e.g. more removed than was there),
            named by :func:`~ffsr_pin.validation.check_inertia`.
    """
    frame_id = robot.frame_id(frame)
    model = pin.Model(robot.model)
    placed = model.frames[frame_id].placement.act(payload)  # the payload in its parent joint's frame
    joint = int(model.frames[frame_id].parentJoint)
    params = model.inertias[joint].toDynamicParameters()
    params = params - placed.toDynamicParameters() if remove else params + placed.toDynamicParameters()
    body = pin.Inertia.FromDynamicParameters(params)
    check_inertia(float(body.mass), np.array(body.inertia),
                  what=f"{model.names[joint]} with the payload {'removed' if remove else 'added'}")
    model.inertias[joint] = body
    return robot.with_model(model, name=name or robot.name, same_geometry=True)
