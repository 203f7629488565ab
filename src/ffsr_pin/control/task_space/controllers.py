r"""Task-space controllers on the reduced (zero-momentum) dynamics :math:`M^*\ddot q + c^* = \tau`.

Each law is an :class:`~ffsr_pin.control.task_space.observation.ObservingController` that observes its
frame (pose, twist, :math:`J^*`, drift :math:`\dot J^*\dot q`) and the reduced terms
:math:`M^*, c^*, J_b^*`, and reads a :class:`~ffsr_pin.control.task_space.paths.TaskReference`. The task
is the reference's: position ``(3,)`` or pose ``(6,)``; with :math:`e = [p_d - p;\ \log(R_d R^T)]`
and :math:`J = J^*` (rows of the task), :math:`J^\#` the damped least-squares inverse
(:func:`~ffsr_pin.control.task_space.paths.damped_pseudo_inverse`, damping :math:`\lambda`, variable below
the singular-value threshold :math:`\epsilon`):

* :class:`ResolvedRateController` -- RMRC: :math:`\dot q_c = J^\#(\dot x_d + K e) + N k_0(q_0 - q)`,
  :math:`N = I - J^\# J`, tracked by the inner loop
  :math:`\tau = M^*(\ddot q_{ff} + K_v(\dot q_c - \dot q)) + c^*` with
  :math:`\ddot q_{ff} = (\dot q_{c,k} - \dot q_{c,k-1})/dt` (backward difference of the command).
* :class:`JacobianTransposeController` -- :math:`\tau = J^T(K_p e + K_d(\dot x_d - \dot x)) + c^* +
  N^T(-D_0\dot q)` (joint damping restricted to the null space; separate linear and angular gains).
* :class:`OperationalSpaceController` -- :math:`\Lambda^* = (J M^{*-1} J^T)^{-1}`,
  :math:`F = \Lambda^*(\ddot x_d + K_d(\dot x_d - \dot x) + K_p e - \dot J\dot q)`,
  :math:`\tau = J^T F + c^* + N_d^T M^*(k_0(q_0 - q) - d_0\dot q)` with the dynamically consistent
  :math:`N_d^T = I - J^T\bar J^T`, :math:`\bar J = M^{*-1}J^T\Lambda^*`; on the true model the task
  acceleration is exactly the commanded one and the posture term does not disturb it.
* :class:`TaskSpaceAdaptiveNN` -- the paper's adaptive NN law (any registered preset, e.g.
  ``"robust"``) on the task error mapped to the joints: it is given the joint reference
  :math:`q_d = q + J^\# e`, :math:`\dot q_d = J^\#\dot x_d + N k_0(q_0 - q)`,
  :math:`\ddot q_d = J^\#(\ddot x_d - \dot J\dot q)`, so its :math:`e = J^\# e_x` and
  :math:`s = J^\#(\dot x_d - J\dot q + \Lambda e_x) - N\dot q + \dots` are built from the task error.
* :class:`ReactionNullSpaceController` -- RMRC whose rate command also drives the base angular
  velocity :math:`\omega_b = J_{b\omega}^*\dot q` (angular rows of :math:`J_b^* = -H_b^{-1}H_{bm}`) to
  :math:`K_a \log(R_b^T R_{b0})`; the trade-off is :attr:`~ReactionNullSpaceController.attitude_weight`.

The posture :math:`q_0` of the null-space task is the first observed ``q`` unless given.
Every law logs ``ee_position``, ``ee_position_ref`` ``(3,)``, ``ee_rotation``, ``ee_rotation_ref``
``(3, 3)`` (NaN for a position-only task) and ``task_error`` (the norm of :math:`e`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dposv

from ...exceptions import ConfigurationError
from ...trajectories import Reference
from ...validation import as_vector
from ..base import Controller, gain
from ..parameters import FromPreset, Parameter, ParameterError, check_values
from ..registry import PARAMETERS, build_controller, register_controller
from .observation import FrameObservation, Observation, ObservationRequest, ObservingController
from .paths import TaskReference, TaskTrajectory, damped_pseudo_inverse, task_error
from .rns import projector

_NAN_ROTATION = np.full((3, 3), np.nan)


def _task_gain(value: Any, m: int, name: str) -> np.ndarray:
    """A task gain ``(m, m)`` diagonal from a scalar, or ``(6,)`` / ``(m,)`` entries (a 6-vector serves a
    position task with its first three)."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 1 and array.shape == (6,) and m == 3:
        array = array[:3]
    return _gain(array, m, name)


def _gain(value: Any, n: int, name: str) -> np.ndarray:
    """:func:`~ffsr_pin.control.base.gain` of ``value`` (read-only), checked once per distinct value: the laws
    read their gains every control period, and the check (an eigen-decomposition) cost more than the law."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return gain(value, n, name)  # not numbers: gain's own error
    return _checked_gain(array.shape, tuple(array.ravel().tolist()), n, name)


@functools.lru_cache(maxsize=256)
def _checked_gain(shape: tuple[int, ...], entries: tuple[float, ...], n: int, name: str) -> np.ndarray:
    array = np.array(entries, dtype=float).reshape(shape)
    matrix = gain(array if array.ndim else float(array), n, name)
    matrix.flags.writeable = False  # shared by every call with the same value
    return matrix


class TaskSpaceController(ObservingController):
    """Shared part of the task-space laws: the observed frame, the task error and the logged internals.

    The subclasses check their keyword arguments against the declarations of their presets
    (:data:`RESOLVED_RATE_PARAMETERS`, ...; a bad value raises
    :class:`~ffsr_pin.control.parameters.ParameterError` naming it).

    Args:
        n: joints.
        frame: the controlled frame (the reference's ``frame`` must match).
        dt: control period [s] (``None``: memoryless law).
        posture: the null-space posture ``q_0`` ``(n,)`` (default: the first observed ``q``).
        posture_gain: :math:`k_0` [1/s] of the null-space task.
    """

    log_names: ClassVar[tuple[str, ...]] = ("ee_position", "ee_position_ref", "ee_rotation", "ee_rotation_ref",
                                            "task_error")

    def __init__(self, n: int, frame: str, *, dt: float | None = None, posture: Any = None,
                 posture_gain: float = 1.0) -> None:
        super().__init__(n, dt=dt)
        if not isinstance(frame, str):
            raise ConfigurationError(f"frame must be a frame name, got {frame!r}")
        self.frame = frame
        self.observes = ObservationRequest(frames=(frame,))
        self.posture_given = None if posture is None else as_vector(posture, n, "posture").copy()
        self.posture_gain = float(posture_gain)
        self.reset()

    def reset(self) -> None:
        self.posture = None if self.posture_given is None else self.posture_given.copy()
        self.ee_position = np.full(3, np.nan)
        self.ee_position_ref = np.full(3, np.nan)
        self.ee_rotation = _NAN_ROTATION.copy()
        self.ee_rotation_ref = _NAN_ROTATION.copy()
        self.task_error = math.nan

    def _task(self, obs: Observation, ref: Reference) -> tuple[TaskReference, FrameObservation, np.ndarray,
                                                              np.ndarray, np.ndarray]:
        """``(ref, frame, J (m, n), e (m,), xdot (m,))`` and the logged internals updated."""
        if not isinstance(ref, TaskReference):
            raise ConfigurationError(f"controller {self.name!r} needs a task-space reference (TaskReference, from a "
                                     "TaskTrajectory / a [task] table), got a joint-space one")
        if ref.frame != self.frame:
            raise ConfigurationError(f"controller {self.name!r} controls frame {self.frame!r}, "
                                     f"the reference is for {ref.frame!r}")
        if self.posture is None:
            self.posture = obs.q.copy()
        frame = obs.frame(self.frame)
        m = ref.dimension
        e = task_error(frame.position, frame.rotation, ref)
        self.ee_position, self.ee_position_ref = frame.position, ref.position
        self.ee_rotation = frame.rotation
        self.ee_rotation_ref = _NAN_ROTATION if ref.rotation is None else ref.rotation
        self.task_error = float(np.linalg.norm(e))
        return ref, frame, frame.jacobian[:m], e, frame.twist[:m]

    def _posture_rate(self, obs: Observation) -> np.ndarray:
        assert self.posture is not None
        return self.posture_gain * (self.posture - obs.q)


class ResolvedRateController(TaskSpaceController):
    r"""Resolved-motion-rate control on :math:`J^*` with a torque inner loop (module doc).

    Args:
        n, frame, dt, posture, posture_gain: see :class:`TaskSpaceController` (``dt`` required).
        rate_gain: :math:`K` [1/s] of the task error, scalar or ``(m,)``.
        velocity_gain: :math:`K_v` [1/s] of the joint-rate loop (keep :math:`K_v\,dt \ll 1`).
        damping: :math:`\lambda` of the damped least squares [m/s per rad/s, i.e. the units of
            :math:`J`]: the largest damping, reached at a singularity.
        threshold: :math:`\epsilon`, smallest singular value of :math:`J` below which damping starts
            (0: constant damping :math:`\lambda`).
        feedforward: use the backward-difference :math:`\ddot q_{ff}`.
    """

    name = "resolved_rate"
    log_names: ClassVar[tuple[str, ...]] = TaskSpaceController.log_names + ("dq_command",)

    def __init__(self, n: int, frame: str, *, dt: float, rate_gain: Any = 20.0, velocity_gain: float = 50.0,
                 damping: float = 0.05, threshold: float = 0.05, feedforward: bool = True,
                 posture: Any = None, posture_gain: float = 1.0) -> None:
        if dt is None:
            raise ConfigurationError("dt: resolved-rate control needs its control period (feed-forward)")
        checked = check_values(RESOLVED_RATE_PARAMETERS, {
            "rate_gain": rate_gain, "velocity_gain": velocity_gain, "damping": damping, "threshold": threshold,
            "feedforward": feedforward, "posture": posture, "posture_gain": posture_gain}, n)
        self.rate_gain = checked["rate_gain"]
        self.velocity_gain = float(velocity_gain)
        self.damping, self.threshold, self.feedforward = float(damping), float(threshold), bool(feedforward)
        super().__init__(n, frame, dt=dt, posture=posture, posture_gain=posture_gain)

    def reset(self) -> None:
        super().reset()
        self.dq_command = np.zeros(self.n)
        self._previous: np.ndarray | None = None

    def rate_command(self, obs: Observation, ref: TaskReference, J: np.ndarray, e: np.ndarray) -> np.ndarray:
        """:math:`\\dot q_c` ``(n,)`` [rad/s] (overridden by the reaction-null-space law)."""
        u = ref.twist + _task_gain(self.rate_gain, len(e), "rate_gain") @ e
        Jinv = damped_pseudo_inverse(J, self.damping, self.threshold)
        z = self._posture_rate(obs)
        return Jinv @ u + z - Jinv @ (J @ z)

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        task_ref, _, J, e, _ = self._task(obs, ref)
        dq_c = self.rate_command(obs, task_ref, J, e)
        assert self.dt is not None
        ddq = self.velocity_gain * (dq_c - obs.dq)
        if self.feedforward and self._previous is not None:
            ddq += (dq_c - self._previous) / self.dt
        self._previous = dq_c
        self.dq_command = dq_c
        return obs.M @ ddq + obs.bias


class ReactionNullSpaceController(ResolvedRateController):
    r"""RMRC that also commands the base angular velocity: reaction-null-space motion.

    With :math:`J_\omega` the angular rows of :math:`J_b^*` (LOCAL base frame),
    :math:`u_\omega = K_a\log(R_b^T R_{b0})` (the base attitude held at its first observed value
    :math:`R_{b0}`) and :math:`u_x = \dot x_d + K e`:

    * ``attitude_weight = inf`` (strict reaction null space, attitude first):
      :math:`\dot q_c = J_\omega^+ u_\omega + P(J P)^\#(u_x - J J_\omega^+ u_\omega) + N k_0(q_0 - q)`,
      :math:`P = I - J_\omega^+ J_\omega` the projector onto the reaction null space; the commanded
      rates give the base exactly :math:`u_\omega`, and the end effector follows as well as the
      remaining :math:`n - 3` DOF allow (damped where :math:`JP` loses rank).
    * finite :math:`w`: weighted damped least squares :math:`\min \lVert J\dot q - u_x\rVert^2 +
      w^2\lVert J_\omega\dot q - u_\omega\rVert^2 + \lambda^2\lVert\dot q\rVert^2`:
      ``w = 0`` is plain RMRC (the base rotates freely); growing ``w`` trades end-effector tracking
      for base attitude.

    Args:
        attitude_weight: :math:`w` [dimensionless: m/s of EE per rad/s of base] or ``inf``.
        attitude_gain: :math:`K_a` [1/s].
        others: see :class:`ResolvedRateController`.
    """

    name = "reaction_null_space"
    log_names: ClassVar[tuple[str, ...]] = ResolvedRateController.log_names + ("base_attitude_error",)

    def __init__(self, n: int, frame: str, *, dt: float, attitude_weight: float = math.inf,
                 attitude_gain: float = 5.0, **options: Any) -> None:
        check_values(REACTION_NULL_SPACE_PARAMETERS, {"attitude_weight": attitude_weight,
                                                      "attitude_gain": attitude_gain}, n)
        self.attitude_weight, self.attitude_gain = float(attitude_weight), float(attitude_gain)
        super().__init__(n, frame, dt=dt, **options)

    def reset(self) -> None:
        super().reset()
        self.base_attitude_ref: np.ndarray | None = None
        self.base_attitude_error = math.nan

    def rate_command(self, obs: Observation, ref: TaskReference, J: np.ndarray, e: np.ndarray) -> np.ndarray:
        if self.attitude_weight == 0.0:  # plain RMRC (no attitude rows: they would only add damping)
            return super().rate_command(obs, ref, J, e)
        if self.base_attitude_ref is None:
            self.base_attitude_ref = obs.base_rotation.copy()
        attitude = np.array(pin.log3(obs.base_rotation.T @ self.base_attitude_ref))  # base frame
        self.base_attitude_error = float(np.linalg.norm(attitude))
        u_x = ref.twist + _task_gain(self.rate_gain, len(e), "rate_gain") @ e
        u_w = self.attitude_gain * attitude
        J_w = obs.base_jacobian[3:]
        z = self._posture_rate(obs)
        w = self.attitude_weight
        if math.isinf(w):
            J_w_pinv, P = projector(J_w)
            dq_w = J_w_pinv @ u_w
            JP = J @ P
            JP_inv = P @ damped_pseudo_inverse(JP, self.damping, self.threshold)
            dq = dq_w + JP_inv @ (u_x - J @ dq_w)
            # posture in the null space of both tasks: project onto P, then out of the EE task
            z_p = P @ z
            return dq + z_p - JP_inv @ (J @ z_p)
        A = np.vstack([J, w * J_w])
        b = np.concatenate([u_x, w * u_w])
        A_inv = damped_pseudo_inverse(A, self.damping, self.threshold)
        return A_inv @ b + z - A_inv @ (A @ z)


class JacobianTransposeController(TaskSpaceController):
    r"""Jacobian-transpose PD on :math:`J^*` with bias compensation and null-space joint damping.

    :math:`\tau = J^T(K_p e + K_d(\dot x_d - \dot x)) + c^* + (I - J^T J^{\#T})(-D_0\dot q + K_0(q_0 - q))`.
    The gains act through :math:`J^T`, so the joint-space stiffness is :math:`J^T K_p J`: the angular rows
    need much smaller gains than the linear ones on a light wrist (sampled-loop stability,
    :math:`J^T K_d J\,dt / \lambda_{min}(M^*) < 2`).

    Args:
        Kp_linear, Kd_linear: linear rows [N/m, N s/m], scalar or ``(3,)``.
        Kp_angular, Kd_angular: angular rows [N m/rad, N m s/rad], scalar or ``(3,)`` (pose task only).
        null_damping: :math:`D_0` [N m s/rad]; null_stiffness: :math:`K_0` [N m/rad].
        projector_damping: constant :math:`\lambda` of the :math:`J^\#` of the null-space projector.
    """

    name = "jacobian_transpose"

    def __init__(self, n: int, frame: str, *, Kp_linear: Any = 2000.0, Kd_linear: Any = 100.0,
                 Kp_angular: Any = 20.0, Kd_angular: Any = 1.0, null_damping: float = 1.0, null_stiffness: float = 0.0,
                 projector_damping: float = 0.01, posture: Any = None) -> None:
        check_values(JACOBIAN_TRANSPOSE_PARAMETERS, {
            "Kp_linear": Kp_linear, "Kd_linear": Kd_linear, "Kp_angular": Kp_angular, "Kd_angular": Kd_angular,
            "null_damping": null_damping, "null_stiffness": null_stiffness, "projector_damping": projector_damping,
            "posture": posture}, n)
        self.Kp_linear, self.Kd_linear, self.Kp_angular, self.Kd_angular = Kp_linear, Kd_linear, Kp_angular, Kd_angular
        self.null_damping, self.null_stiffness = float(null_damping), float(null_stiffness)
        self.projector_damping = float(projector_damping)
        super().__init__(n, frame, posture=posture, posture_gain=0.0)

    def _gains(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        Kp, Kd = _gain(self.Kp_linear, 3, "Kp_linear"), _gain(self.Kd_linear, 3, "Kd_linear")
        if m == 3:
            return Kp, Kd
        zero = np.zeros((3, 3))
        Kpa, Kda = _gain(self.Kp_angular, 3, "Kp_angular"), _gain(self.Kd_angular, 3, "Kd_angular")
        return np.block([[Kp, zero], [zero, Kpa]]), np.block([[Kd, zero], [zero, Kda]])

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        task_ref, _, J, e, xdot = self._task(obs, ref)
        Kp, Kd = self._gains(len(e))
        force = Kp @ e + Kd @ (task_ref.twist - xdot)
        assert self.posture is not None
        tau0 = self.null_stiffness * (self.posture - obs.q) - self.null_damping * obs.dq
        Jinv = damped_pseudo_inverse(J, self.projector_damping)
        return J.T @ force + obs.bias + tau0 - J.T @ (Jinv.T @ tau0)


class OperationalSpaceController(TaskSpaceController):
    r"""Operational-space control with :math:`\Lambda^* = (J^* M^{*-1} J^{*T})^{-1}` (module doc).

    Args:
        Kp_task: :math:`K_p` [1/s^2], scalar or ``(m,)``; Kd_task: :math:`K_d` [1/s].
        posture_stiffness: :math:`k_0` [1/s^2]; posture_damping: :math:`d_0` [1/s] (null-space task).
        regularization: :math:`\lambda^2` added to :math:`J M^{*-1} J^T` before inverting (0: the exact
            :math:`\Lambda^*`; > 0 bounds :math:`\Lambda^*` near singularities at the price of
            an acceleration error there).
    """

    name = "operational_space"
    log_names: ClassVar[tuple[str, ...]] = TaskSpaceController.log_names + ("task_acceleration_command",)

    def __init__(self, n: int, frame: str, *, Kp_task: Any = 400.0, Kd_task: Any = 40.0,
                 posture_stiffness: float = 10.0, posture_damping: float = 5.0, regularization: float = 0.0,
                 posture: Any = None) -> None:
        check_values(OPERATIONAL_SPACE_PARAMETERS, {
            "Kp_task": Kp_task, "Kd_task": Kd_task, "posture_stiffness": posture_stiffness,
            "posture_damping": posture_damping, "regularization": regularization, "posture": posture}, n)
        self.Kp_task, self.Kd_task = Kp_task, Kd_task
        self.posture_stiffness = float(posture_stiffness)
        self.posture_damping, self.regularization = float(posture_damping), float(regularization)
        super().__init__(n, frame, posture=posture, posture_gain=posture_stiffness)

    def reset(self) -> None:
        super().reset()
        self.task_acceleration_command = np.full(6, np.nan)

    def task_inertia(self, M: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r"""``(Lambda* (m, m), M*^{-1} J^T (n, m))``."""
        # one LAPACK Cholesky solve (potrf + potrs, as cho_factor + cho_solve, without their per-call checks)
        _, MinvJT, info = dposv(M, J.T)
        if info != 0:
            raise np.linalg.LinAlgError(f"M* is not positive definite (LAPACK dposv info {info})")
        A = J @ MinvJT
        if self.regularization:
            A = A + self.regularization * np.eye(len(A))
        return np.linalg.inv(A), MinvJT

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        task_ref, frame, J, e, xdot = self._task(obs, ref)
        m = len(e)
        a_cmd = (task_ref.task_acceleration + _task_gain(self.Kd_task, m, "Kd_task") @ (task_ref.twist - xdot)
                 + _task_gain(self.Kp_task, m, "Kp_task") @ e)
        self.task_acceleration_command = np.concatenate([a_cmd, np.full(6 - m, np.nan)])
        Lam, MinvJT = self.task_inertia(obs.M, J)
        F = Lam @ (a_cmd - frame.drift[:m])
        assert self.posture is not None
        tau0 = obs.M @ (self.posture_stiffness * (self.posture - obs.q) - self.posture_damping * obs.dq)
        Jbar = MinvJT @ Lam  # dynamically consistent inverse (n, m)
        return J.T @ F + obs.bias + tau0 - J.T @ (Jbar.T @ tau0)


class TaskSpaceAdaptiveNN(TaskSpaceController):
    r"""A joint-space law (the adaptive NN law) driven by the task error mapped to the joints (module doc).

    Args:
        inner: the joint-space controller, e.g. an
            :class:`~ffsr_pin.control.adaptive_law.AdaptiveNNRobustController` (not modified).
        frame: the controlled frame.
        damping, threshold: of :math:`J^\#`.
        posture_gain: :math:`k_0` [1/s].
    """

    name = "task_adaptive_nn"

    def __init__(self, inner: Controller, frame: str, *, damping: float = 0.05, threshold: float = 0.05,
                 posture: Any = None, posture_gain: float = 1.0) -> None:
        if isinstance(inner, ObservingController):
            raise ConfigurationError("TaskSpaceAdaptiveNN wraps a joint-space controller")
        check_values(TASK_ADAPTIVE_NN_PARAMETERS, {"damping": damping, "threshold": threshold, "posture": posture,
                                                   "posture_gain": posture_gain}, inner.n)
        self.inner = inner
        self.damping, self.threshold = float(damping), float(threshold)
        super().__init__(inner.n, frame, dt=inner.dt, posture=posture, posture_gain=posture_gain)
        self.log_names = TaskSpaceController.log_names + tuple(inner.log_names)  # type: ignore[misc]

    def reset(self) -> None:
        super().reset()
        if hasattr(self, "inner"):
            self.inner.reset()

    def internals(self) -> dict[str, np.ndarray]:
        values = {name: np.asarray(getattr(self, name), dtype=float) for name in TaskSpaceController.log_names}
        values.update(self.inner.internals())
        return values

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        task_ref, frame, J, e, _ = self._task(obs, ref)
        Jinv = damped_pseudo_inverse(J, self.damping, self.threshold)
        z = self._posture_rate(obs)
        joint_ref = Reference(q=obs.q + Jinv @ e, dq=Jinv @ task_ref.twist + z - Jinv @ (J @ z),
                              ddq=Jinv @ (task_ref.task_acceleration - frame.drift[:len(e)]))
        return self.inner.compute(t, obs.q, obs.dq, joint_ref)


# ---------------------------------------------------------------------------- registry presets
# Every preset declares its parameters (ffsr_pin.control.parameters): the names are the constructors'
# keywords. The SHARED gains (a scenario file's [controller] keys, scenario.gains) are those with one meaning
# across presets: the resolved-rate family's task gain, joint-rate loop, damped least squares and rate-level
# posture task. The rest are each preset's options ([controller.options]); names that mean something else in
# another preset differ (Kp_task of operational_space [1/s^2], Kp_linear of jacobian_transpose [N/m], the joint
# Kp [N m/rad] of the joint-space presets).
_NONNEGATIVE: dict[str, Any] = {"low": 0.0}
_POSITIVE: dict[str, Any] = {"low": 0.0, "strict": True}
#: A task gain: a scalar, ``(3,)`` (position task) or ``(6,)`` ``[linear; angular]`` (a position task uses the
#: first three).
TASK_GAIN_SHAPES: tuple[tuple[int | str, ...], ...] = ((), (3,), (6,))

RATE_GAIN = Parameter("rate_gain", "gain", 20.0, "1/s", "task-error gain K of the rate command "
                      "J#(xdot_d + K e); (3,): position task, (6,): [linear; angular]", shapes=TASK_GAIN_SHAPES,
                      shared=True)
VELOCITY_GAIN = Parameter("velocity_gain", "number", 50.0, "1/s", "gain K_v of the joint-rate loop "
                          "tau = M*(ddq_ff + K_v (dq_c - dq)) + c* (keep K_v dt << 1)", shared=True, **_POSITIVE)
DAMPING = Parameter("damping", "number", 0.05, "units of J", "largest damping lambda_max of the damped "
                    "least-squares inverse J#, reached at a singularity", shared=True, **_NONNEGATIVE)
THRESHOLD = Parameter("threshold", "number", 0.05, "units of J", "smallest singular value epsilon of J below "
                      "which the damping of J# starts (0: constant damping lambda_max)", shared=True, **_NONNEGATIVE)
POSTURE_GAIN = Parameter("posture_gain", "number", 1.0, "1/s", "gain k_0 of the null-space posture rate "
                         "N k_0 (q_0 - q)", shared=True, **_NONNEGATIVE)
POSTURE = Parameter("posture", "number", None, "rad", "null-space posture q_0 (none: the first observed q)",
                    shapes=(("n",),), optional=True)

#: ``resolved_rate``: :class:`ResolvedRateController` (``frame`` and ``dt`` from the scenario).
RESOLVED_RATE_PARAMETERS: tuple[Parameter, ...] = (
    RATE_GAIN, VELOCITY_GAIN, DAMPING, THRESHOLD,
    Parameter("feedforward", "boolean", True, "", "add the backward difference of the rate command as "
              "acceleration feed-forward"),
    POSTURE, POSTURE_GAIN,
)

#: ``reaction_null_space``: :class:`ReactionNullSpaceController`.
REACTION_NULL_SPACE_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("attitude_weight", "number", math.inf, "", "weight w of the base-attitude task against the "
              "end-effector task (m/s of EE per rad/s of base); inf: strict reaction null space, 0: plain RMRC",
              low=0.0, finite=False),
    Parameter("attitude_gain", "number", 5.0, "1/s", "gain K_a of the base attitude feedback "
              "u_w = K_a log(R_b^T R_b0)", **_NONNEGATIVE),
    *RESOLVED_RATE_PARAMETERS,
)

#: ``jacobian_transpose``: :class:`JacobianTransposeController`.
JACOBIAN_TRANSPOSE_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("Kp_linear", "gain", 2000.0, "N/m", "stiffness of the linear rows", shapes=((), (3,))),
    Parameter("Kd_linear", "gain", 100.0, "N s/m", "damping of the linear rows", shapes=((), (3,))),
    Parameter("Kp_angular", "gain", 20.0, "N m/rad", "stiffness of the angular rows (pose task)", shapes=((), (3,))),
    Parameter("Kd_angular", "gain", 1.0, "N m s/rad", "damping of the angular rows (pose task)", shapes=((), (3,))),
    Parameter("null_damping", "number", 1.0, "N m s/rad", "joint damping D_0 in the null space of the task",
              **_NONNEGATIVE),
    Parameter("null_stiffness", "number", 0.0, "N m/rad", "joint stiffness K_0 towards the posture in the null "
              "space", **_NONNEGATIVE),
    Parameter("projector_damping", "number", 0.01, "units of J", "constant damping of the J# of the null-space "
              "projector", **_NONNEGATIVE),
    POSTURE,
)

#: ``operational_space``: :class:`OperationalSpaceController`.
OPERATIONAL_SPACE_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("Kp_task", "gain", 400.0, "1/s^2", "task stiffness K_p of the commanded task acceleration",
              shapes=TASK_GAIN_SHAPES),
    Parameter("Kd_task", "gain", 40.0, "1/s", "task damping K_d (critical: 2 sqrt(K_p))", shapes=TASK_GAIN_SHAPES),
    Parameter("posture_stiffness", "number", 10.0, "1/s^2", "stiffness k_0 of the null-space posture "
              "acceleration", **_NONNEGATIVE),
    Parameter("posture_damping", "number", 5.0, "1/s", "damping d_0 of the null-space posture acceleration",
              **_NONNEGATIVE),
    Parameter("regularization", "number", 0.0, "", "added to J M*^-1 J^T before inverting (0: the exact "
              "Lambda*; > 0 bounds Lambda* near singularities)", **_NONNEGATIVE),
    POSTURE,
)

#: The joint presets ``task_adaptive_nn`` can wrap: those declaring the parameters of ``robust`` (the adaptive
#: NN presets), whose parameters it passes on (below).
_INNER_TEMPLATE = "robust"
_INNER_NAMES = [p.name for p in PARAMETERS[_INNER_TEMPLATE] or ()]
INNER_PRESETS: tuple[str, ...] = tuple(name for name, declared in PARAMETERS.items()
                                       if declared is not None and [p.name for p in declared] == _INNER_NAMES)

#: ``task_adaptive_nn``: :class:`TaskSpaceAdaptiveNN` around a joint preset ``inner``. Its own parameters, then
#: the inner preset's, each passed on only when given (checked again by the inner preset's declaration, which
#: resolves the rest: its defaults and the shared joint gains Kp, Kd, Lambda, ... of ``scenario.gains``).
TASK_ADAPTIVE_NN_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("inner", "choice", _INNER_TEMPLATE, "", "the joint-space adaptive preset driven by the task error",
              choices=INNER_PRESETS),
    DAMPING, THRESHOLD, POSTURE, POSTURE_GAIN,
    *(replace(p, default=FromPreset("inner"), shared=False, description=f"inner preset: {p.description}")
      for p in PARAMETERS[_INNER_TEMPLATE] or ()),
)


def _task_frame(scenario: Any, name: str) -> str:
    trajectory = scenario.trajectory
    if not isinstance(trajectory, TaskTrajectory):
        raise ConfigurationError(f"controller {name!r} needs a task-space reference (a [task] table)")
    return trajectory.frame


def _task_sized(scenario: Any, **gains: Any) -> None:
    """Refuse a ``(3,)`` task gain for a pose task (6 rows), under its name."""
    for key, value in gains.items():
        if np.shape(value) == (3,) and scenario.trajectory.dimension == 6:
            raise ParameterError(key, "has 3 entries, the task is a 6-D pose task: give a scalar or 6 entries")


@register_controller("resolved_rate", RESOLVED_RATE_PARAMETERS)
def _resolved_rate(scenario: Any, **params: Any) -> Controller:
    frame = _task_frame(scenario, "resolved_rate")
    _task_sized(scenario, rate_gain=params["rate_gain"])
    return ResolvedRateController(scenario.robot.n, frame, dt=scenario.dt, **params)


@register_controller("reaction_null_space", REACTION_NULL_SPACE_PARAMETERS)
def _reaction_null_space(scenario: Any, **params: Any) -> Controller:
    frame = _task_frame(scenario, "reaction_null_space")
    _task_sized(scenario, rate_gain=params["rate_gain"])
    return ReactionNullSpaceController(scenario.robot.n, frame, dt=scenario.dt, **params)


@register_controller("jacobian_transpose", JACOBIAN_TRANSPOSE_PARAMETERS)
def _jacobian_transpose(scenario: Any, **params: Any) -> Controller:
    return JacobianTransposeController(scenario.robot.n, _task_frame(scenario, "jacobian_transpose"), **params)


@register_controller("operational_space", OPERATIONAL_SPACE_PARAMETERS)
def _operational_space(scenario: Any, **params: Any) -> Controller:
    frame = _task_frame(scenario, "operational_space")
    _task_sized(scenario, Kp_task=params["Kp_task"], Kd_task=params["Kd_task"])
    return OperationalSpaceController(scenario.robot.n, frame, **params)


@register_controller("task_adaptive_nn", TASK_ADAPTIVE_NN_PARAMETERS)
def _task_adaptive_nn(scenario: Any, *, inner: str, damping: float, threshold: float, posture: Any,
                      posture_gain: float, **inner_params: Any) -> Controller:
    frame = _task_frame(scenario, "task_adaptive_nn")
    given = {key: value for key, value in inner_params.items() if not isinstance(value, FromPreset)}
    return TaskSpaceAdaptiveNN(build_controller(inner, scenario, **given), frame, damping=damping,
                               threshold=threshold, posture=posture, posture_gain=posture_gain)
