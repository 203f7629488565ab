r"""Task-space references: Cartesian paths of a named frame, orientations on SO(3), and the joint
reference computed from them by inverse kinematics on :math:`J^*`.

Every path is a geometric curve traversed with a rest-to-rest quintic timing law
:math:`\sigma(\tau) = 10\tau^3 - 15\tau^4 + 6\tau^5`, :math:`\tau = (t - t_0)/T` clipped to
``[0, 1]`` (zero velocity and acceleration at both ends; held before and after), so position,
velocity and acceleration are in closed form:

* :class:`LinePath`: :math:`p = p_0 + \sigma (p_1 - p_0)`.
* :class:`CirclePath`: :math:`p = c + r(\cos\theta\, u + \sin\theta\, w)`, :math:`\theta = \sigma\Theta`,
  with :math:`u` the unit direction from the centre to the start point and :math:`w = a\times u`
  for the unit axis :math:`a` (right-handed about :math:`a`).
* :class:`SlerpOrientation`: :math:`R = R_0 \exp(\sigma\,\omega^\wedge)`,
  :math:`\omega = \log(R_0^T R_1)` (``pin.log3``/``pin.exp3``: the geodesic, no Euler angles);
  world angular velocity :math:`R_0\omega\dot\sigma` and acceleration :math:`R_0\omega\ddot\sigma`.

:class:`TaskTrajectory` is a :class:`~ffsr_pin.trajectories.Trajectory` whose samples are
:class:`TaskReference` (a :class:`~ffsr_pin.trajectories.Reference` with the task fields), so a
task-space controller reads the Cartesian reference and a joint-space controller the joint one.
The joint reference comes from :func:`inverse_kinematics`: closed-loop resolved-rate IK along the
path on the zero-momentum generalized Jacobian, the base integrated with its twist
(``pin.integrate`` of the full configuration), so it is the joint motion that moves the frame along
the path ON THE FREE-FLOATING robot from the given initial state; a cubic spline through its samples
gives :math:`q_d, \dot q_d, \ddot q_d`.
"""

from __future__ import annotations

import bisect
import functools
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ...exceptions import ConfigurationError
from ...model.robot import SpaceRobot
from ...trajectories import Reference, Trajectory
from ...validation import as_vector


def quintic_timing(t: float, duration: float, t0: float = 0.0) -> tuple[float, float, float]:
    r"""``(sigma, dsigma/dt, d2sigma/dt2)`` of the rest-to-rest quintic over ``[t0, t0 + duration]``, held outside."""
    x = min(max((t - t0) / duration, 0.0), 1.0)
    if not 0.0 < x < 1.0:
        return x, 0.0, 0.0
    return (10 * x**3 - 15 * x**4 + 6 * x**5, (30 * x**2 - 60 * x**3 + 30 * x**4) / duration,
            (60 * x - 180 * x**2 + 120 * x**3) / duration**2)


def _positive(value: float, name: str) -> float:
    if not (math.isfinite(value) and value > 0):
        raise ConfigurationError(f"{name} must be positive and finite, got {value}")
    return float(value)


def _unit(vector: Any, name: str) -> np.ndarray:
    vector = as_vector(vector, 3, name)
    norm = float(np.linalg.norm(vector))
    if norm < 1e-12:
        raise ConfigurationError(f"{name} must be a nonzero vector")
    return vector / norm


class CartesianPath(ABC):
    """A position path ``p(t)`` [m] in the world with exact derivatives."""

    duration: float
    t0: float

    @abstractmethod
    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p, dp, ddp)``, each ``(3,)`` [m, m/s, m/s^2], at time ``t`` [s]."""

    def sample_values(self, t: float) -> list[float]:
        """:meth:`sample`'s numbers as one list ``[p; dp; ddp]`` (9 floats): what a :class:`TaskTrajectory` copies
        into its sample's buffer. The library's paths compute them as floats (per entry the same arithmetic as
        :meth:`sample`, which is made from them) without a NumPy call per 3-vector."""
        p, dp, ddp = self.sample(t)
        return [*p.tolist(), *dp.tolist(), *ddp.tolist()]


def _from_values(values: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(p, dp, ddp)`` ``(3,)`` each of :meth:`CartesianPath.sample_values`'s list (views of one new array)."""
    array = np.array(values)
    return array[0:3], array[3:6], array[6:9]


class LinePath(CartesianPath):
    """Straight line from ``start`` to ``goal`` (``(3,)`` [m]) over ``duration`` [s] from ``t0``, quintic timing."""

    def __init__(self, start: Any, goal: Any, duration: float, t0: float = 0.0) -> None:
        self.start, self.goal = as_vector(start, 3, "start").copy(), as_vector(goal, 3, "goal").copy()
        self.duration, self.t0 = _positive(duration, "duration"), float(t0)
        self._start, self._delta = self.start.tolist(), (self.goal - self.start).tolist()

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _from_values(self.sample_values(t))

    def sample_values(self, t: float) -> list[float]:
        s, ds, dds = quintic_timing(t, self.duration, self.t0)
        (x, y, z), (dx, dy, dz) = self._start, self._delta  # p = start + s (goal - start)
        return [x + s * dx, y + s * dy, z + s * dz, ds * dx, ds * dy, ds * dz, dds * dx, dds * dy, dds * dz]


class CirclePath(CartesianPath):
    r"""Arc of ``angle`` [rad] (default a full turn) on a circle of ``radius`` [m] about ``centre`` ``(3,)``.

    Args:
        axis: the circle's normal ``(3,)`` (the arc turns right-handed about it).
        start_direction: ``(3,)`` from the centre towards the start point (its part normal to ``axis``).
        duration, t0: the quintic timing law [s].
    """

    def __init__(self, centre: Any, radius: float, axis: Any, start_direction: Any, duration: float, *,
                 angle: float = 2 * math.pi, t0: float = 0.0) -> None:
        self.centre = as_vector(centre, 3, "centre").copy()
        self.radius = _positive(radius, "radius")
        self.axis = _unit(axis, "axis")
        direction = as_vector(start_direction, 3, "start_direction")
        self.u = _unit(direction - (direction @ self.axis) * self.axis, "start_direction (normal to axis)")
        self.w = np.cross(self.axis, self.u)
        self._floats = (*self.centre.tolist(), *self.u.tolist(), *self.w.tolist())  # (sample_values)
        self.angle = float(angle)
        self.duration, self.t0 = _positive(duration, "duration"), float(t0)

    @classmethod
    def through(cls, start: Any, radius: float, axis: Any, start_direction: Any, duration: float, *,
                angle: float = 2 * math.pi, t0: float = 0.0) -> CirclePath:
        """The circle that STARTS at ``start`` ``(3,)``: its centre is ``start - radius * u``."""
        axis_u = _unit(axis, "axis")
        direction = as_vector(start_direction, 3, "start_direction")
        u = _unit(direction - (direction @ axis_u) * axis_u, "start_direction (normal to axis)")
        centre = as_vector(start, 3, "start") - _positive(radius, "radius") * u
        return cls(centre, radius, axis_u, u, duration, angle=angle, t0=t0)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _from_values(self.sample_values(t))

    def sample_values(self, t: float) -> list[float]:
        s, ds, dds = quintic_timing(t, self.duration, self.t0)
        theta, dtheta, ddtheta = self.angle * s, self.angle * ds, self.angle * dds
        c, sn, r = math.cos(theta), math.sin(theta), self.radius
        # radial = c u + sn w, tangent = -sn u + c w: each row a u + b w
        a, b = r * c, r * sn  # p - centre
        da, db = -r * dtheta * sn, r * dtheta * c  # dp
        dda, ddb = -r * (ddtheta * sn + dtheta * dtheta * c), r * (ddtheta * c - dtheta * dtheta * sn)  # ddp
        cx, cy, cz, ux, uy, uz, wx, wy, wz = self._floats
        return [cx + (a * ux + b * wx), cy + (a * uy + b * wy), cz + (a * uz + b * wz),
                da * ux + db * wx, da * uy + db * wy, da * uz + db * wz,
                dda * ux + ddb * wx, dda * uy + ddb * wy, dda * uz + ddb * wz]


class SlerpOrientation:
    r"""Geodesic on SO(3) from ``start`` to ``goal`` (``(3, 3)`` rotations) with quintic timing.

    ``sample(t)`` gives ``(R (3, 3), omega (3,), domega (3,))``, angular velocity and acceleration in world axes.

    Attributes:
        held: ``goal`` equals ``start`` (element for element): a constant orientation, ``R = start`` exactly and zero
            rates at every ``t``. Decided here, once: the rotation vector :math:`\log(R_0^T R_0)` is not exactly zero
            in floating point (``~1e-16``), and a slerp by it would move ``R`` by rounding at every sample.
    """

    def __init__(self, start: Any, goal: Any, duration: float, t0: float = 0.0) -> None:
        self.start = _rotation(start, "start")
        self.goal = _rotation(goal, "goal")
        self.held = bool(np.array_equal(self.start, self.goal))
        # body-axis rotation vector (a held orientation: exactly zero)
        self.axis_angle = np.zeros(3) if self.held else np.array(pin.log3(self.start.T @ self.goal))
        self.world_axis_angle = self.start @ self.axis_angle
        self.duration, self.t0 = _positive(duration, "duration"), float(t0)
        self._held_values = [0.0] * 6 + self.start.ravel().tolist()  # (sample_values of a held orientation)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.held:
            return self.start.copy(), np.zeros(3), np.zeros(3)
        s, ds, dds = quintic_timing(t, self.duration, self.t0)
        return self.start @ pin.exp3(s * self.axis_angle), ds * self.world_axis_angle, dds * self.world_axis_angle

    def sample_values(self, t: float) -> list[float]:
        """:meth:`sample`'s numbers as one list ``[omega; domega; R]`` (15 floats, ``R`` by rows): what a
        :class:`TaskTrajectory` copies into its sample's buffer (a held orientation's: made once)."""
        if self.held:
            return self._held_values.copy()
        R, w, dw = self.sample(t)
        return [*w.tolist(), *dw.tolist(), *R.ravel().tolist()]


def _rotation(value: Any, name: str) -> np.ndarray:
    R = np.asarray(value, dtype=float)
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise ConfigurationError(f"{name} must be a finite (3, 3) rotation matrix, got shape {R.shape}")
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
        raise ConfigurationError(f"{name} is not a rotation matrix (R^T R != I or det R <= 0)")
    return R


@dataclass(frozen=True)
class TaskReference(Reference):
    """A :class:`~ffsr_pin.trajectories.Reference` (joint ``q, dq, ddq`` from IK) plus the task reference.

    Attributes:
        frame: the controlled frame.
        position, velocity, acceleration: ``(3,)`` [m, m/s, m/s^2], world.
        rotation: ``(3, 3)`` or ``None`` (position-only task); angular_velocity, angular_acceleration:
            ``(3,)`` world [rad/s, rad/s^2] (zeros for a position-only task).
    """

    frame: str
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    rotation: np.ndarray | None
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray

    @property
    def dimension(self) -> int:
        """6 for a pose task, 3 for a position-only task."""
        return 3 if self.rotation is None else 6

    # (cached: a TaskTrajectory's sample holds them already, as views of its buffer; see _sample)
    @functools.cached_property
    def twist(self) -> np.ndarray:
        """Desired ``[linear; angular]`` velocity, ``(dimension,)``."""
        return self.velocity if self.rotation is None else np.concatenate([self.velocity, self.angular_velocity])

    @functools.cached_property
    def task_acceleration(self) -> np.ndarray:
        """Desired ``[linear; angular]`` acceleration, ``(dimension,)``."""
        if self.rotation is None:
            return self.acceleration
        return np.concatenate([self.acceleration, self.angular_acceleration])


def task_error(position: np.ndarray, rotation: np.ndarray, ref: TaskReference) -> np.ndarray:
    r"""Task error ``(dimension,)``: :math:`[p_d - p;\ \log(R_d R^T)]` (world axes; the angular part is the
    rotation vector taking the frame to the desired orientation, ``pin.log3``)."""
    e_p = ref.position - position
    if ref.rotation is None:
        return e_p
    return np.concatenate([e_p, pin.log3(ref.rotation.dot(rotation.T))])  # (.dot: @'s BLAS call, bitwise)


def damped_pseudo_inverse(J: np.ndarray, damping: float, threshold: float = 0.0) -> np.ndarray:
    r"""Damped least-squares inverse :math:`J^\# = J^T (J J^T + \lambda^2 I)^{-1}` ``(n, m)`` of ``J`` ``(m, n)``.

    With ``threshold`` :math:`\epsilon > 0` the damping is variable (Nakamura & Hanafusa;
    Maciejewski & Klein): :math:`\lambda^2 = \lambda_{max}^2 (1 - (\sigma_{min}/\epsilon)^2)` when the
    smallest singular value :math:`\sigma_{min} < \epsilon`, else 0 (the exact pseudo-inverse away from
    singularities); ``threshold = 0``: constant :math:`\lambda` = ``damping``.
    """
    m = J.shape[0]
    if threshold > 0.0:
        sigma_min = float(np.linalg.svd(J, compute_uv=False)[-1])
        lam2 = damping**2 * (1.0 - (sigma_min / threshold) ** 2) if sigma_min < threshold else 0.0
    else:
        lam2 = damping**2
    return np.linalg.solve(J @ J.T + lam2 * np.eye(m), J).T


#: Default largest distance [m] between the IK's frame and the path (:func:`inverse_kinematics`).
IK_TOLERANCE = 0.01
#: Default largest orientation error [rad] of the IK's frame on a pose path (:func:`inverse_kinematics`).
IK_ANGULAR_TOLERANCE = 0.05


def inverse_kinematics(
    robot: SpaceRobot, frame: str, position: CartesianPath, orientation: SlerpOrientation | None, q0: Any, *,
    t_final: float, base_pose0: Any = None, step: float = 2e-3, gain: float = 50.0, damping: float = 1e-3,
    posture_gain: float = 1.0, tolerance: float = IK_TOLERANCE, angular_tolerance: float = IK_ANGULAR_TOLERANCE,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Joint coordinates along a task path on the free-floating robot at zero momentum.

    Closed-loop resolved-rate IK: :math:`\dot q = J^{*\#}(\dot x_d + K e) + (I - J^{*\#}J^*) k_0 (q_0 - q)`
    (damped least squares, ``damping`` :math:`\lambda`; ``posture_gain`` :math:`k_0` [1/s] pulls the
    redundant motion back to ``q0``), the full configuration advanced by
    ``pin.integrate(q_full, [J_b^* dq; dq] h)`` (explicit Euler, step ``h``) so that the base moves as
    momentum conservation makes it. Continuous joints: coordinates unwrapped along the run.

    The IK's frame must stay on the path: within ``tolerance`` [m] of the path's point and, on a pose path,
    ``angular_tolerance`` [rad] of its orientation, at every step (:func:`path_deviation` gives the figures).
    A path the robot cannot follow (out of reach, through a singularity) is refused rather than returned as
    a reference that wanders off (joint angles of hundreds of radians).

    Returns:
        ``(times (T,), q (T, n))`` on ``[0, t_final]`` at the given step.

    Raises:
        ConfigurationError: the frame leaves the path by more than the tolerances (the message gives when,
            how far, and the largest deviation).
    """
    times, rows, deviation = path_deviation(robot, frame, position, orientation, q0, t_final=t_final,
                                            base_pose0=base_pose0, step=step, gain=gain, damping=damping,
                                            posture_gain=posture_gain)
    _refuse_off_path(frame, times, deviation, _positive(tolerance, "tolerance"),
                     _positive(angular_tolerance, "angular_tolerance"))
    return times, rows


def _refuse_off_path(frame: str, times: np.ndarray, deviation: np.ndarray, tolerance: float,
                     angular_tolerance: float) -> None:
    """Raise when ``deviation`` ``(T, 2)`` (position [m], orientation [rad]) leaves the tolerances, or is not finite."""
    off = ~((deviation[:, 0] <= tolerance) & (deviation[:, 1] <= angular_tolerance))  # NaN, inf: off
    if not off.any():
        return
    k = int(np.argmax(off))
    finite = deviation[np.isfinite(deviation).all(axis=1)]
    worst = finite.max(axis=0) if len(finite) else np.array([math.inf, math.inf])
    raise ConfigurationError(
        f"the task path is not reachable by {frame!r}: the IK leaves it at t = {times[k]:.4g} s "
        f"({deviation[k, 0]:.3g} m from the path, {deviation[k, 1]:.3g} rad off its orientation; tolerances "
        f"{tolerance:g} m, {angular_tolerance:g} rad) and is up to {worst[0]:.3g} m and {worst[1]:.3g} rad away; "
        "shorten the path, move it within the arm's reach, start from another configuration, or (a path the IK "
        "only lags behind) raise the IK's gain or the tolerances")


def path_deviation(
    robot: SpaceRobot, frame: str, position: CartesianPath, orientation: SlerpOrientation | None, q0: Any, *,
    t_final: float, base_pose0: Any = None, step: float = 2e-3, gain: float = 50.0, damping: float = 1e-3,
    posture_gain: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The IK of :func:`inverse_kinematics` (same arguments), unchecked, and how far it stays from the path.

    Returns:
        ``(times (T,), q (T, n), deviation (T, 2))``: ``deviation[k]`` is the distance [m] of the frame from
        the path's point and the angle [rad] between its orientation and the path's (0 for a position path)
        at ``times[k]``. The IK stops at the first non-finite state (the later rows repeat the last finite
        coordinates; their deviation is ``inf``).
    """
    model, backend = robot.model, robot.backend
    ids = [robot.frame_id(frame)]
    q = as_vector(q0, robot.n, "q0").copy()
    rest = q.copy()
    q_full = robot.full_configuration(q, base_pose0)
    count = int(math.ceil(t_final / step - 1e-9))
    times = np.linspace(0.0, count * step, count + 1)
    rows = np.zeros((count + 1, robot.n))
    deviation = np.full((count + 1, 2), math.inf)
    zero_v = np.zeros(model.nv)
    for k, t in enumerate(times):
        if not (np.isfinite(q).all() and np.isfinite(q_full).all()):
            rows[k:] = rows[k - 1]
            break
        rows[k] = q
        # one call of the robot's backend: the frame's placement, J* and J_b* (compiled: one C++ call)
        _, _, base_jacobian, _, ((translation, rotation, _, jacobian, _),) = backend.observation(q_full, zero_v, ids)
        ref = _sample(frame, position, orientation, float(t), q, q, q)
        error = task_error(translation, rotation, ref)
        deviation[k] = np.linalg.norm(error[:3]), np.linalg.norm(error[3:])
        if k == count:
            break
        m = ref.dimension
        J = jacobian[:m]
        Jinv = damped_pseudo_inverse(J, damping)
        dq = Jinv @ (ref.twist + gain * error)
        dq += posture_gain * (rest - q - Jinv @ (J @ (rest - q)))
        v = np.concatenate([base_jacobian @ dq, dq])
        q_full = pin.integrate(model, q_full, v * step)
        q = robot.joint_coordinates(q_full, near=q + dq * step)
    return times, rows, deviation


def _sample(frame: str, position: CartesianPath, orientation: SlerpOrientation | None, t: float,
            q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, *, read_only: bool = False) -> TaskReference:
    """The reference at ``t``; ``read_only``: the paths' values (``sample_values``) in one new read-only buffer whose
    parts the reference holds (``q``, ``dq``, ``ddq`` are the caller's to make read-only)."""
    if not read_only:
        p, dp, ddp = position.sample(t)
        R, w, dw = (None, np.zeros(3), np.zeros(3)) if orientation is None else orientation.sample(t)
        return TaskReference(q, dq, ddq, frame, p, dp, ddp, R, w, dw)
    # one new array and one flag per sample (not a view per array), made of the paths' values: [p, dp, w, ddp, dw(, R)]
    # (15,) or (24,), so that the twist [dp; w] and the task acceleration [ddp; dw] of a pose task are views of it too
    values = position.sample_values(t)
    angular = [0.0] * 6 if orientation is None else orientation.sample_values(t)
    task = np.array(values[:6] + angular[:3] + values[6:] + angular[3:])
    task.flags.writeable = False  # new here: its parts are read-only views
    # the frozen dataclass's fields set at once, as own_copy sets them (its __init__ sets them one by one through
    # object.__setattr__, which cost more than the rest of the sample), with its cached twist and task acceleration
    ref = object.__new__(TaskReference)
    ref.__dict__.update(q=q, dq=dq, ddq=ddq, frame=frame, position=task[0:3], velocity=task[3:6],
                        acceleration=task[9:12], rotation=None if orientation is None else task[15:24].reshape(3, 3),
                        angular_velocity=task[6:9], angular_acceleration=task[12:15])
    if orientation is not None:  # (a position task's are its velocity and acceleration: the properties return them)
        ref.__dict__.update(twist=task[3:9], task_acceleration=task[9:15])
    return ref


class TaskTrajectory(Trajectory):
    """A task-space reference for ``frame`` whose samples are :class:`TaskReference`.

    Args:
        robot: the robot the joint reference is computed on (:func:`inverse_kinematics`).
        frame: the controlled frame.
        position: the position path.
        orientation: the orientation path, or ``None`` for a position-only task.
        q0: initial joint coordinates ``(n,)`` (the simulation's).
        t_final: horizon [s] of the joint reference (held after it).
        base_pose0: initial base pose ``(7,)`` (the simulation's).
        ik_options: keyword options of :func:`inverse_kinematics` (``tolerance`` [m], ``angular_tolerance``
            [rad]: how far the IK may stay from the path).

    Attributes:
        deviation: the largest distance [m] and orientation error [rad] of the IK's frame from the path,
            ``{"position": ..., "orientation": ...}`` (``simulate`` records it as ``meta["ik_deviation"]``).

    Raises:
        ConfigurationError: the path is not reachable (:func:`inverse_kinematics`).
    """

    def __init__(self, robot: SpaceRobot, frame: str, position: CartesianPath,
                 orientation: SlerpOrientation | None, q0: Any, *, t_final: float, base_pose0: Any = None,
                 tolerance: float = IK_TOLERANCE, angular_tolerance: float = IK_ANGULAR_TOLERANCE,
                 **ik_options: Any) -> None:
        robot.frame_id(frame)
        self.n = robot.n
        self.frame, self.position, self.orientation = frame, position, orientation
        self.times, self.q_table, deviation = path_deviation(robot, frame, position, orientation, q0,
                                                             t_final=t_final, base_pose0=base_pose0, **ik_options)
        _refuse_off_path(frame, self.times, deviation, _positive(tolerance, "tolerance"),
                         _positive(angular_tolerance, "angular_tolerance"))
        self.deviation = {"position": float(deviation[:, 0].max()), "orientation": float(deviation[:, 1].max())}
        from scipy.interpolate import CubicSpline  # here: scipy.interpolate costs 0.2 s at `import ffsr_pin`

        spline = CubicSpline(self.times, self.q_table, axis=0, bc_type="clamped")
        # its pieces, evaluated here per sample (three scipy calls cost more than the task-space law): on piece i,
        # [q; dq; ddq] (3 n,) = pieces[i] (3 n, 4) @ [x^3, x^2, x, 1] with x = t - x_i (one matrix-vector product)
        c0, c1, c2, c3 = spline.c  # (T - 1, n) each: q = c0 x^3 + c1 x^2 + c2 x + c3
        zero = np.zeros_like(c0)
        self._breaks: list[float] = spline.x.tolist()
        self._pieces = np.ascontiguousarray(np.stack([np.stack([c0, c1, c2, c3], axis=-1),
                                                      np.stack([zero, 3.0 * c0, 2.0 * c1, c2], axis=-1),
                                                      np.stack([zero, zero, 6.0 * c0, 2.0 * c1], axis=-1)],
                                                     axis=1)).reshape(len(c0), 3 * self.n, 4)

    @property
    def dimension(self) -> int:
        """6 for a pose task, 3 for a position-only task."""
        return 3 if self.orientation is None else 6

    def sample(self, t: float) -> TaskReference:
        """The reference at ``t`` [s]: the joint reference (the IK's cubic spline, held outside ``[0, t_final]``)
        and the task's. Its arrays are read-only (new each call), as the library's joint trajectories make
        theirs: the loop hands it to the controller as it is."""
        breaks = self._breaks
        tc = min(max(t, 0.0), breaks[-1])
        i = min(max(bisect.bisect_right(breaks, tc) - 1, 0), len(breaks) - 2)  # x_i <= tc < x_{i+1} (last: <=)
        x = tc - breaks[i]
        joint = self._pieces[i].dot(np.array([x * x * x, x * x, x, 1.0]))  # (3 n,): q, dq, ddq
        n = self.n
        if tc != t:  # held
            joint[n:] = 0.0
        joint.flags.writeable = False  # new here: its parts are read-only views
        return _sample(self.frame, self.position, self.orientation, t, joint[:n], joint[n:2 * n], joint[2 * n:],
                       read_only=True)
