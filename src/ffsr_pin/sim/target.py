r"""A free-floating target: a rigid body drifting and tumbling, torque-free, until it is captured.

The target is one rigid body with a frame ``t`` (its pose in the world, ``oMt``), an inertia
:math:`I_t` (mass, centre of mass and rotational inertia, in ``t``) and a twist :math:`V_t`
``[linear; angular]`` of its frame origin expressed in ``t`` (LOCAL, Pinocchio's free-flyer
convention). Its motion is that of a torque-free rigid body, computed by Pinocchio: a one-body
``pin.Model`` on a free flyer, stepped by the simulator's own scheme
(:class:`~ffsr_pin.dynamics.backend.PythonStepper`: ``pin.aba`` for Euler's equations, ``pin.integrate`` on
SE(3); the same Runge-Kutta stages and commutator-free pose update as the robot). Its spatial momentum
about the world origin is :math:`h = {}^oX_t^{*}(I_t V_t)` (``oMt.act(Force)``), conserved while it
is free.

The grasp point ``grasp_point`` ``(3,)`` [m] in ``t`` (default: its origin) is what a distance
trigger (:class:`ffsr_pin.sim.events.TargetWithin`) measures to.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..dynamics import configuration
from ..dynamics.backend import PythonStepper, StepCoefficients
from ..exceptions import ConfigurationError, InvalidRobotError
from ..model.urdf_reading import build_urdf_model
from ..validation import as_vector, check_inertia, check_urdf_file
from .plant import INTEGRATORS, step_coefficients


@dataclass(frozen=True)
class Target:
    """A free rigid body: its inertia and its initial pose and twist.

    Attributes:
        inertia: ``pin.Inertia`` in the target frame (mass [kg], centre of mass ``(3,)`` [m], rotational
            inertia about the centre of mass ``(3, 3)`` [kg m^2]).
        pose: ``(7,)`` ``[x, y, z, qx, qy, qz, qw]`` of the target frame in the world at ``t = 0``.
        twist: ``(6,)`` ``[linear; angular]`` of the target frame origin, in the target frame (LOCAL)
            [m/s, rad/s].
        grasp_point: ``(3,)`` [m] in the target frame: the point a distance trigger measures to.
        name: a label (drawn in the playback).
        urdf: the URDF the inertia was read from, if any (recorded in the result's meta).
    """

    inertia: pin.Inertia
    pose: np.ndarray
    twist: np.ndarray
    grasp_point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    name: str = "target"
    urdf: str | None = None

    @classmethod
    def box(cls, mass: float, sides: Any, *, pose: Any = None, twist: Any = None, **options: Any) -> Target:
        r"""A uniform box of ``mass`` [kg] and ``sides`` ``(3,)`` [m], centre of mass at the frame origin:
        :math:`I_{ii} = m (a_j^2 + a_k^2) / 12`."""
        sides = as_vector(sides, 3, "sides")
        if not (np.all(sides > 0) and math.isfinite(mass) and mass > 0):
            raise ConfigurationError(f"a target box needs mass > 0 and sides > 0, got {mass!r}, {sides.tolist()}")
        squares = sides * sides
        moments = mass / 12.0 * (squares.sum() - squares)
        return cls.of(mass, np.diag(moments), pose=pose, twist=twist, **options)

    @classmethod
    def of(cls, mass: float, inertia: Any, *, com: Any = None, pose: Any = None, twist: Any = None,
           grasp_point: Any = None, name: str = "target", urdf: str | None = None) -> Target:
        """A target from its mass [kg], rotational inertia about the centre of mass (``(3,)`` principal
        moments or ``(3, 3)``) [kg m^2], centre of mass ``com`` ``(3,)`` [m] in its frame (default zero),
        initial ``pose`` ``(7,)`` (default identity) and LOCAL ``twist`` ``(6,)`` (default zero).

        Raises:
            InvalidRobotError: an unphysical inertia (named ``target``).
            ShapeError, NonFiniteError, ConfigurationError: a bad vector (named).
        """
        rotational = np.asarray(inertia, dtype=float)
        rotational = np.diag(rotational) if rotational.shape == (3,) else rotational
        check_inertia(float(mass), rotational, what=name)
        lever = np.zeros(3) if com is None else as_vector(com, 3, "com")
        return cls(pin.Inertia(float(mass), lever, rotational), configuration.base_pose(pose, "pose"),
                   np.zeros(6) if twist is None else as_vector(twist, 6, "twist"),
                   np.zeros(3) if grasp_point is None else as_vector(grasp_point, 3, "grasp_point"), name, urdf)

    @classmethod
    def from_urdf(cls, path: str | os.PathLike[str], *, pose: Any = None, twist: Any = None,
                  grasp_point: Any = None, name: str | None = None) -> Target:
        """A target whose inertia is that of a URDF with no moving joint (every link fixed to the root:
        Pinocchio merges them into one body).

        Raises:
            InvalidRobotError: the file cannot be read, is not a URDF Pinocchio can build (checked first, as
                for a robot: :func:`~ffsr_pin.validation.check_urdf_file`) or has a moving joint.
        """
        source = os.fspath(path)
        check_urdf_file(source)  # what Pinocchio would crash on or misread
        model = build_urdf_model(source)
        if model.nv != 6:
            raise InvalidRobotError(f"a target is one rigid body: its URDF has {model.nv - 6} moving "
                                    "joint DOF(s)", source=source)
        body = model.inertias[1]
        return cls.of(float(body.mass), np.array(body.inertia), com=np.array(body.lever), pose=pose,
                      twist=twist, grasp_point=grasp_point, name=name or model.name or "target", urdf=source)

    def model(self) -> pin.Model:
        """The one-body Pinocchio model of the target: a free flyer carrying :attr:`inertia`, zero gravity."""
        model = pin.Model()
        model.name = self.name
        joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "target_joint")
        model.appendBodyToJoint(joint, self.inertia, pin.SE3.Identity())
        model.addBodyFrame("target", joint, pin.SE3.Identity(), 0)
        model.gravity = pin.Motion.Zero()
        return model

    def describe(self) -> dict[str, Any]:
        """A JSON-serializable description (saved in the result's ``meta["target"]``, read by the playback)."""
        return {"name": self.name, "mass": float(self.inertia.mass), "com": np.array(self.inertia.lever).tolist(),
                "inertia": np.array(self.inertia.inertia).tolist(), "pose": self.pose.tolist(),
                "twist": self.twist.tolist(), "grasp_point": self.grasp_point.tolist(), "urdf": self.urdf}


def spatial_momentum(inertia: pin.Inertia, pose: np.ndarray, twist: np.ndarray) -> np.ndarray:
    r"""World spatial momentum ``[p; L]`` ``(6,)`` about the world origin of a body of ``inertia`` (in its
    frame) at ``pose`` ``(7,)`` with LOCAL ``twist`` ``(6,)``: :math:`{}^oX_t^{*}(I_t V_t)`."""
    oMt = pin.XYZQUATToSE3(pose)
    return oMt.act(inertia * pin.Motion(twist)).vector


def kinetic_energy(inertia: pin.Inertia, twist: np.ndarray) -> float:
    r""":math:`\tfrac12 V^T I V` [J] of a body of ``inertia`` with twist ``V`` (both in the body frame)."""
    return 0.5 * float(twist @ (inertia.matrix() @ twist))


class TargetMotion:
    """The target's torque-free motion, stepped alongside the plant with the plant's own scheme.

    Attributes:
        pose: ``(7,)`` current pose; twist: ``(6,)`` current LOCAL twist.
    """

    def __init__(self, target: Target) -> None:
        self.target = target
        self.model = target.model()
        self._stepper = PythonStepper(self.model, None)
        self._none = np.zeros(0)
        self._h: float | None = None
        self.pose = target.pose.copy()
        self.twist = target.twist.copy()

    def prepare(self, coefficients: StepCoefficients, h: float) -> None:
        """Use the plant's step coefficients of step size ``h`` [s]."""
        if h != self._h:
            self._stepper.set_coefficients(coefficients)
            self._h = h

    def step(self, t: float) -> None:
        """Advance by one step of the prepared size."""
        self.pose, self.twist, _ = self._stepper.step(t, self.pose, self.twist, self._none, math.inf)

    def momentum(self) -> np.ndarray:
        """World spatial momentum ``(6,)`` about the world origin (:func:`spatial_momentum`)."""
        return spatial_momentum(self.target.inertia, self.pose, self.twist)

    def grasp_position(self) -> np.ndarray:
        """World position ``(3,)`` [m] of the grasp point."""
        return np.asarray(pin.XYZQUATToSE3(self.pose).act(self.target.grasp_point))

    def grasp_velocity(self) -> np.ndarray:
        r"""World velocity ``(3,)`` [m/s] of the grasp point :math:`g`: :math:`R_t (v_t + \omega_t \times g)`
        (the LOCAL twist moved to the point, rotated to world axes)."""
        linear, angular = self.twist[:3], self.twist[3:]
        rotation = pin.XYZQUATToSE3(self.pose).rotation
        return np.asarray(rotation @ (linear + np.cross(angular, self.target.grasp_point)))


def predict_grasp(target: Target, t: float, *, h: float, integrator: str = "rk4") -> tuple[np.ndarray, np.ndarray]:
    """World position ``(3,)`` [m] and velocity ``(3,)`` [m/s] of ``target``'s grasp point at time ``t`` [s] of
    its torque-free motion, stepped exactly as a run steps it (:class:`TargetMotion`, step ``h`` [s] of the
    plant's ``integrator``: a run with control period ``dt`` and ``substeps`` has ``h = dt / substeps``).

    Raises:
        ConfigurationError: ``t`` not a whole number ``>= 0`` of steps ``h``, or an unknown integrator.
    """
    if integrator not in INTEGRATORS:
        raise ConfigurationError(f"unknown integrator {integrator!r}; choose from {', '.join(INTEGRATORS)}")
    steps = round(t / h) if (math.isfinite(t) and math.isfinite(h) and h > 0) else -1
    if steps < 0 or abs(steps * h - t) > 1e-9 * max(t, h):
        raise ConfigurationError(f"predicting the target at t = {t!r} s: not a whole number of steps h = {h!r} s")
    motion = TargetMotion(target)
    motion.prepare(step_coefficients(INTEGRATORS[integrator], h), h)
    for k in range(steps):
        motion.step(k * h)
    return motion.grasp_position(), motion.grasp_velocity()
