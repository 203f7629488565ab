r"""Closed-loop simulation of the FULL free-floating plant under a sampled-data controller.

The plant is Pinocchio's ABA on the configuration manifold: state
``(q_full, v)`` with ``q_full = [base position, base quaternion, joints]``
and ``v = [base twist (LOCAL); joint rates]``. The generalized force is
``[0_6; tau - d(t, q, dq)]`` (no thruster: the base is free). The controller
is sampled once per control period ``dt`` and its torque held over the period
(zero-order hold), as on a digital controller.

Integrators are explicit Runge-Kutta schemes on the configuration manifold,
written for the structure of this plant:

* With zero gravity the accelerations do not depend on the base pose
  (``pin.aba`` is invariant under a change of the base pose: the difference
  is exactly zero). The joint state and the velocity ``v`` therefore form a
  closed system, integrated by the classical scheme (joint spaces are
  abelian). The stage configurations keep the base frozen (the accelerations
  do not see it) and move the joints in flat coordinates, one ``np.add``
  (``pin.integrate`` when a continuous joint is present); a non-zero gravity
  is refused.
* The base pose obeys ``g' = g v_b(t)`` with the base twist from the stages.
  It is advanced once per step by two exponentials (a commutator-free
  Lie-group update): ``g_{k+1} = g_k exp(h sum beta_i v_i) exp(h sum gamma_i v_i)``
  with ``beta + gamma = b``. For order >= 3, ``beta - gamma = (e_1 - e_s) / (3 c_s)``
  reproduces the Magnus term ``h^3/12 [v_b, dv_b/dt]`` (for ``"rk4"`` these
  are the weights of the fourth-order commutator-free method CF4 of
  Celledoni, Marthinsen and Owren); otherwise ``beta = gamma = b / 2``.

Every stage combination is one matrix product of precomputed coefficients
with the rows ``[v_k; a_1; ...; a_s]`` (Runge-Kutta-Nystrom form of the
scheme: ``q_i = q_k + h c_i v_k + h^2 sum_j (A^2)_ij a_j``,
``v_i = v_k + h sum_j a_ij a_j``). The cost for small systems is the
number of Python-level calls, so buffers and views are prepared once and the
simulator logs by appending references, deriving momentum and centre of mass
in one pass at the end. Available: ``"euler"``, ``"rk2"``
(midpoint), ``"rk3"`` (Kutta), ``"rk4"`` (classical, default).

The scheme's coefficients are computed here, once per integrator and step
size (:func:`step_coefficients`); the step itself runs in the robot's
dynamics backend (:mod:`ffsr_pin.backend`): in Python, or in one C++ call
(:mod:`ffsr_pin.kernel`, Pinocchio's C++ ``aba`` and ``integrate`` in the
same sequence). The two agree to rounding (tested); ``robot.kernel = None``
or ``FFSR_PIN_KERNEL=off`` selects the Python one.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from . import configuration
from .backend import StepCoefficients, checked_load
from .controllers.base import Controller, tracking_errors
from .description import describe_robot
from .disturbances import Disturbance, Friction, RowwiseLoad, stacked_load
from .events import Event, Phases, check_events
from .exceptions import ConfigurationError, ShapeError, SimulationDiverged
from .metrics import momentum_drift
from .reduction import full_velocity
from .results import SimulationResult
from .robot import SpaceRobot
from .target import Target
from .task_space.observation import ObservingController, observe
from .trajectories import Trajectory
from .validation import as_vector
from .wrenches import FrameWrench, pulse_edge_problems
from .wrenches import bind as bind_wrenches


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta scheme: nodes ``c``, strictly lower ``a``, weights ``b``, ``order``."""

    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    order: int


INTEGRATORS: dict[str, ButcherTableau] = {
    "euler": ButcherTableau((0.0,), ((),), (1.0,), 1),
    "rk2": ButcherTableau((0.0, 0.5), ((), (0.5,)), (0.0, 1.0), 2),
    "rk3": ButcherTableau((0.0, 0.5, 1.0), ((), (0.5,), (-1.0, 2.0)), (1 / 6, 2 / 3, 1 / 6), 3),
    "rk4": ButcherTableau((0.0, 0.5, 0.5, 1.0), ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
                          (1 / 6, 1 / 3, 1 / 3, 1 / 6), 4),
}


#: Width :math:`v_s` [rad/s or m/s] of the smoothed sign :math:`\tanh(\dot q / v_s)` of the URDF's Coulomb friction.
COULOMB_SMOOTHING_VELOCITY = 1e-2


class JointDynamicsWarning(UserWarning):
    """The URDF states joint dynamics (damping, friction) or limits that the simulation does not apply."""


_warned: set[str] = set()


def urdf_joint_friction(robot: SpaceRobot) -> Friction | None:
    r"""The URDF's ``<dynamics damping="b" friction="f_c"/>`` of the joints as a
    :class:`~ffsr_pin.disturbances.Friction`.

    :math:`d = b\,\dot q + f_c \tanh(\dot q / v_s)` ``(n,)`` [N m] with ``b``
    [N m s/rad], ``f_c`` [N m] per joint from Pinocchio's ``model.damping`` and
    ``model.friction`` (joint part, ``[6:]``) and :math:`v_s` =
    :data:`COULOMB_SMOOTHING_VELOCITY`: Coulomb friction with the sign smoothed
    over :math:`|\dot q| \lesssim v_s` (a stiction-free regularization: a
    joint slows to rest, then its rate decays exponentially with rate
    :math:`f_c / (M^* v_s)`). ``None`` when every coefficient is zero.
    """
    viscous = np.array(robot.model.damping[6:], dtype=float)
    coulomb = np.array(robot.model.friction[6:], dtype=float)
    if not (viscous.any() or coulomb.any()):
        return None
    return Friction(viscous=viscous, coulomb=coulomb, smoothing_velocity=COULOMB_SMOOTHING_VELOCITY)


def _warn_once(robot: SpaceRobot, message: str) -> None:
    text = f"ffsr_pin: {robot.name}: {message}"
    if text not in _warned:
        _warned.add(text)
        warnings.warn(text, JointDynamicsWarning, stacklevel=4)


def _warn_unsimulated_joint_dynamics(robot: SpaceRobot, joint_friction: bool) -> None:
    """Warn (once per robot and message) about URDF damping/friction left out of the plant."""
    model = robot.model
    unsimulated = []
    for name, j in zip(robot.joint_names, range(2, model.njoints), strict=True):
        joint = model.joints[j]
        v_range = slice(joint.idx_v, joint.idx_v + joint.nv)
        damping, friction = model.damping[v_range], model.friction[v_range]
        if not joint_friction and (damping.any() or friction.any()):
            unsimulated.append(f"{name} (damping {damping.max():g}, friction {friction.max():g})")
    if unsimulated:
        _warn_once(robot, f"the URDF joint damping and friction of {', '.join(unsimulated)} are not simulated; "
                          "pass joint_friction=True to simulate() to apply them")


def _warn_limit_violations(robot: SpaceRobot, t: np.ndarray, q: np.ndarray, dq: np.ndarray,
                           tau: np.ndarray) -> None:
    """Warn (once per robot and message) when a run leaves the URDF's position, velocity or effort limits.

    The plant does not enforce limits (a free-floating manipulator in a study, not a joint driver); a
    run that stays inside them needs no word, one that leaves them is told which joint, which limit
    and when first. ``t`` ``(T,)`` [s], ``q``, ``dq``, ``tau`` ``(T, n)``.
    """
    model = robot.model
    left = []
    for name, j in zip(robot.joint_names, range(2, model.njoints), strict=True):
        joint = model.joints[j]
        if joint.nv != 1:
            continue  # multi-DOF joints: Pinocchio's bounds are on the configuration, not on coordinates
        i, iq = joint.idx_v - 6, joint.idx_q
        checks = [("effort", np.abs(tau[:, i]) > model.effortLimit[joint.idx_v] * (1 + 1e-12)),
                  ("velocity", np.abs(dq[:, i]) > model.velocityLimit[joint.idx_v] * (1 + 1e-12))]
        if joint.nq == 1:  # a continuous joint's (cos, sin) bounds are not limits
            checks.append(("position", (q[:, i] < model.lowerPositionLimit[iq] - 1e-12)
                           | (q[:, i] > model.upperPositionLimit[iq] + 1e-12)))
        for kind, outside in checks:
            if outside.any():
                left.append(f"{name} {kind} (first at t = {t[np.argmax(outside)]:.4g} s)")
    if left:
        _warn_once(robot, f"the run left the URDF joint limits, which the simulation does not enforce: "
                          f"{', '.join(left)}")


class WrenchEdgeWarning(UserWarning):
    """A pulse wrench jumps inside a plant step (its impulse is then only first-order accurate)."""


class _JointLoad:
    """``d(t, q, dq) + friction(dq)``: the user's disturbance (shape-checked) plus the URDF's joint friction."""

    def __init__(self, disturbance: Disturbance | None, friction: Friction) -> None:
        self.disturbance = disturbance
        self.friction = friction

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        load = self.friction(t, q, dq)
        if self.disturbance is not None:
            load = load + checked_load(self.disturbance, t, q, dq)
        return load

    @classmethod
    def stack(cls, parts: list[_JointLoad]) -> Any:
        """The batched form (:func:`ffsr_pin.disturbances.stacked_load`) when the parts' terms have one."""
        friction = stacked_load([p.friction for p in parts])
        disturbance = stacked_load([p.disturbance for p in parts])
        if isinstance(friction, RowwiseLoad) or isinstance(disturbance, RowwiseLoad):
            return None
        stacked = cls.__new__(cls)
        stacked.friction, stacked.disturbance = friction, disturbance
        return stacked


def step_coefficients(tableau: ButcherTableau, h: float) -> StepCoefficients:
    r"""The plant step of ``tableau`` at step size ``h`` [s] as combinations of ``[v_k; a_1; ...; a_s]``.

    Stage ``i`` (Runge-Kutta-Nystrom form): configuration increment
    :math:`h c_i v_k + h^2 \sum_j (A^2)_{ij} a_j`, velocity :math:`v_k + h \sum_j a_{ij} a_j`, at
    :math:`t + c_i h`. The base pose is advanced by two exponentials with weights
    :math:`\beta, \gamma = (b \pm \text{split}) / 2` (the commutator-free update, see the module
    docstring); the new velocity is :math:`v_k + h \sum_j b_j a_j`. Both backends run exactly these
    numbers: nothing of the scheme is written elsewhere.
    """
    s = len(tableau.c)
    A = np.zeros((s, s))
    for i, row in enumerate(tableau.a):
        A[i, :len(row)] = row
    b, c = np.array(tableau.b, dtype=float), A.sum(axis=1)
    split = np.zeros(s)
    if tableau.order >= 3:  # reproduces the Magnus term h^3/12 [v_b, dv_b/dt]
        split[0], split[-1] = 1.0 / (3.0 * c[-1]), -1.0 / (3.0 * c[-1])
    A2 = A @ A
    tangent, velocity = np.zeros((s, s + 1)), np.zeros((s, s + 1))
    tangent[:, 0], tangent[:, 1:] = h * c, h * h * A2
    velocity[:, 0], velocity[:, 1:] = 1.0, h * A
    final = np.zeros((3, s + 1))
    for r, weights in enumerate((0.5 * (b + split), 0.5 * (b - split))):  # the two exponentials
        final[r, 0], final[r, 1:] = h * weights.sum(), h * h * (weights @ A)
    final[2, 0], final[2, 1:] = 1.0, h * b  # new velocity
    return StepCoefficients(tangent, velocity, h * c, final)


class FreeFloatingPlant:
    r"""The full free-floating dynamics of a :class:`SpaceRobot` with a joint disturbance.

    The joints see :math:`\tau - d(t, q, \dot q)`, and with ``joint_friction``
    :math:`\tau - d - b\,\dot q - f_c \tanh(\dot q / v_s)` with the URDF's
    viscous damping ``b`` and Coulomb friction ``f_c`` (:func:`urdf_joint_friction`).
    Joint limits are never enforced. Building a plant warns once
    (:class:`JointDynamicsWarning`) about URDF damping or friction it leaves
    out; :func:`simulate` warns once when a run leaves a joint's position,
    velocity or effort limit (which joint, which limit, first when).

    Args:
        robot: the TRUE robot.
        disturbance: ``d(t, q, dq)`` ``(n,)`` [N m] or ``None``.
        integrator: a name of :data:`INTEGRATORS`.
        joint_friction: apply the URDF's joint damping and Coulomb friction (default off).
        wrenches: external wrenches on frames (:mod:`ffsr_pin.wrenches`), evaluated at every
            integrator stage at its time and true configuration (default none).

    Attributes:
        backend: the robot's dynamics backend (:attr:`SpaceRobot.backend`), which runs the step.
        stepper: this plant's :class:`~ffsr_pin.backend.Stepper` (its own buffers, over the
            backend's model).
        load: what the joints' torque is reduced by, ``load(t, q, dq)`` ``(n,)`` [N m]:
            ``disturbance``, or with ``joint_friction`` the disturbance plus the friction; ``None``: nothing.
        wrenches: the :class:`~ffsr_pin.wrenches.WrenchSet` bound to the model, or ``None``.
    """

    def __init__(self, robot: SpaceRobot, disturbance: Disturbance | None = None,
                 integrator: str = "rk4", *, joint_friction: bool = False,
                 wrenches: Sequence[FrameWrench] = ()) -> None:
        if integrator not in INTEGRATORS:
            raise ConfigurationError(f"unknown integrator {integrator!r}; choose from {', '.join(INTEGRATORS)}")
        self.robot = robot
        self.model = robot.model
        if np.any(self.model.gravity.vector != 0.0):
            raise ConfigurationError("FreeFloatingPlant assumes zero gravity (the base pose is frozen in the stages)")
        self.disturbance = disturbance
        friction = urdf_joint_friction(robot) if joint_friction else None
        self.load: Any = disturbance if friction is None else _JointLoad(disturbance, friction)
        _warn_unsimulated_joint_dynamics(robot, joint_friction)
        self.tableau = INTEGRATORS[integrator]
        self.integrator = integrator
        self._neutral = pin.neutral(self.model)
        self._flat_joints = robot.nq_joints == robot.n  # no continuous joint: coordinates are q itself
        self.wrenches = bind_wrenches(self.model, wrenches)
        self.backend = robot.backend
        self.stepper = self.backend.stepper(self.load, self.wrenches)
        self._h: float | None = None

    def joint_coordinates(self, q_full: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
        """Joint coordinates ``(n,)`` of a (normalized) full configuration; ``near``: unwrap continuous angles.

        The simulator's own states are normalized by ``pin.integrate``, so the unchecked form
        (:func:`ffsr_pin.configuration.coordinates_of_normalized`) is used.
        """
        if self._flat_joints:
            return q_full[7:]
        return configuration.coordinates_of_normalized(self.model, q_full, near, neutral=self._neutral)

    def configuration(self, coordinates: np.ndarray, base_pose: np.ndarray) -> np.ndarray:
        """Full configuration ``(nq,)`` from joint coordinates ``(n,)`` and a base pose ``(7,)``
        (:func:`ffsr_pin.configuration.full_configuration`)."""
        return configuration.full_configuration(self.model, coordinates, base_pose, argument="coordinates")

    def prepare(self, h: float) -> None:
        """Give the stepper the coefficients of step size ``h`` [s] (when it changes)."""
        if h != self._h:
            self.stepper.set_coefficients(step_coefficients(self.tableau, h))
            self._h = h
            off = pulse_edge_problems(self.wrenches, h)
            if off:
                warnings.warn(f"ffsr_pin: pulse edges at t = {', '.join(f'{e:g}' for e in off)} s are not on the "
                              f"plant's step grid (h = {h:g} s): the impulse is in error by up to |w| h per edge; "
                              "choose edges at multiples of dt / substeps", WrenchEdgeWarning, stacklevel=2)

    def step(self, t: float, q_full: np.ndarray, v: np.ndarray, tau: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance ``(q_full, v)`` by ``h`` [s] with ``tau`` held; returns the new state (new arrays)."""
        if h != self._h:
            self.prepare(h)
        q_new, v_new, _ = self.stepper.step(t, q_full, v, tau, math.inf)
        return q_new, v_new


def control_periods(t_final: Any, dt: Any) -> int:
    """The number of control periods ``t_final / dt``, refused unless both are finite positive numbers [s]
    and ``t_final`` is a whole number (at least one) of periods ``dt`` (to ``1e-9`` relative).

    Raises:
        ConfigurationError: naming ``t_final`` or ``dt`` and the value given.
    """
    for name, value in (("dt", dt), ("t_final", t_final)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ConfigurationError(f"{name} must be a number of seconds, got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise ConfigurationError(f"{name} must be a finite positive duration [s], got {name}={value!r}")
    periods = t_final / dt
    steps = int(round(periods)) if math.isfinite(periods) else 0
    if steps < 1 or abs(steps * dt - t_final) > 1e-9 * max(1.0, t_final):
        nearest = max(1, steps) * dt
        raise ConfigurationError(f"t_final={t_final!r} is not a whole number of control periods dt={dt!r} "
                                 f"(t_final / dt = {periods:.6g}; e.g. t_final={nearest:.6g})")
    return steps


def _progress_bar(total: int, enabled: bool | None) -> Any:
    if enabled is None:
        enabled = total >= 2000 and sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", desc="simulate", leave=False, mininterval=0.5)


def assemble_result(robot: SpaceRobot, *, segments: Sequence[tuple[int, FreeFloatingPlant]], t: np.ndarray,
                    q_table: np.ndarray, v_table: np.ndarray, tau: np.ndarray, coordinates: np.ndarray,
                    reference: np.ndarray, logged: dict[str, np.ndarray], f: np.ndarray | None, meta: dict[str, Any],
                    target: Target | None = None, target_table: np.ndarray | None = None,
                    events: list[dict[str, Any]] | None = None, external_wrenches: bool = False) -> SimulationResult:
    """The :class:`~ffsr_pin.results.SimulationResult` of one run from its logged tables (the one place that
    derives the momentum, centre of mass and drift; :func:`simulate` and :func:`ffsr_pin.batch.simulate_batch`).

    Args:
        robot: the TRUE plant at the start of the run.
        segments: ``(first row, plant)`` per phase of the run (one: ``[(0, plant)]``); each phase's momentum
            log is one call of its plant's backend.
        t: ``(T,)`` [s]; ``q_table`` ``(T, nq)``, ``v_table`` ``(T, nv)``: the plant's states;
        tau: ``(T, n)`` [N m]; ``coordinates``: joint coordinates ``(T, n)`` (continuous angles unwrapped);
        reference: ``(T, 3, n)``: ``q_ref, dq_ref, ddq_ref``; logged: the controller's internals ``(T, ...)``;
        f: the recorded true ``f`` ``(T, n)`` or ``None``; meta: the run's options (``dt``, ``t_final``, ...).
        target, target_table: a free target and its ``(T, 17)`` log (:class:`ffsr_pin.events.Phases`): pose,
            momentum at the world origin, centre of mass, attached flag; momentum and centre of mass are then
            those of robot plus target.
        events: the run's event records.
        external_wrenches: wrenches acted on the robot: its momentum is not conserved, so there is no
            drift figure (``momentum_drift`` and ``momentum_drift_abs`` are ``None``; the impulse-momentum
            theorem is the check then, ``tests/test_wrenches.py``).
    """
    rows = len(t)
    centroidal = np.empty((rows, 9))
    base_momentum = np.empty((rows, 6))
    masses = np.empty(rows)
    for i, (first, phase_plant) in enumerate(segments):  # one call per phase for its table
        last = segments[i + 1][0] if i + 1 < len(segments) else rows
        if last > first:
            centroidal[first:last] = phase_plant.backend.centroidal(q_table[first:last], v_table[first:last])
            # base momentum I_b v_b (base frame), the scale of the drift figure
            base_momentum[first:last] = v_table[first:last, :6] @ phase_plant.model.inertias[1].matrix().T
            masses[first:last] = phase_plant.robot.total_mass
    linear, com = centroidal[:, :3], centroidal[:, 6:]
    # world momentum about the world origin from the centroidal one: [p; L_G + c x p]
    momentum = np.concatenate([linear, centroidal[:, 3:6] + np.cross(com, linear)], axis=1)
    extra: dict[str, np.ndarray] = {}
    if target is not None and target_table is not None:  # robot plus the target while it is free
        free = target_table[:, 16] == 0.0
        momentum = momentum + target_table[:, 7:13]
        m_t = float(target.inertia.mass)
        com = np.where(free[:, None], (masses[:, None] * com + m_t * target_table[:, 13:16]) / (masses[:, None] + m_t),
                       com)
        extra = {"target_pose": target_table[:, :7], "target_attached": target_table[:, 16]}
    arrays = {
        "t": t, "q": coordinates, "dq": v_table[:, 6:],
        "q_ref": reference[:, 0], "dq_ref": reference[:, 1], "ddq_ref": reference[:, 2], "tau": tau,
        "base_position": q_table[:, :3], "base_quaternion": q_table[:, 3:7],
        "momentum": momentum, "center_of_mass": com, **extra,
    }
    arrays = {k: np.ascontiguousarray(a) for k, a in arrays.items()}
    arrays.update(logged)
    if f is not None:
        arrays["f"] = f
    meta = {**meta, "robot": robot.name, "robot_source": robot.source, "nq_joints": robot.nq_joints}
    if external_wrenches:
        meta.update(momentum_drift=None, momentum_drift_abs=None, external_wrenches=True)
    else:
        meta.update(momentum_drift(arrays["momentum"], base_momentum))
    if target is not None:
        meta["target"] = target.describe()
    _warn_limit_violations(robot, arrays["t"], arrays["q"], arrays["dq"], arrays["tau"])
    return SimulationResult(arrays, meta, robot_description=describe_robot(robot),  # save() embeds it
                            events=events)

def simulate(
    robot: SpaceRobot,
    controller: Controller,
    trajectory: Trajectory,
    *,
    t_final: float,
    dt: float,
    disturbance: Disturbance | None = None,
    q0: np.ndarray | None = None,
    dq0: np.ndarray | None = None,
    base_pose0: np.ndarray | None = None,
    momentum0: np.ndarray | None = None,
    integrator: str = "rk4",
    substeps: int = 1,
    joint_friction: bool = False,
    max_joint_velocity: float = 1e3,
    max_torque: float = np.inf,
    record_f: bool = False,
    progress: bool | None = None,
    callback: Callable[[int, float], None] | None = None,
    wrenches: Sequence[FrameWrench] = (),
    events: Sequence[Event] = (),
    target: Target | None = None,
) -> SimulationResult:
    r"""Run ``controller`` on the full free-floating plant of ``robot`` along ``trajectory``.

    Args:
        robot: the TRUE plant.
        controller: sampled once per period ``dt``; its torque is held.
        trajectory: gives ``ref`` (``.q, .dq, .ddq``) at each sample time.
        t_final: duration [s]: finite, positive and a whole number (>= 1) of periods ``dt``.
        dt: control period [s], finite and positive.
        disturbance: ``d(t, q, dq)`` acting at the joints.
        q0, dq0: initial joint coordinates and rates ``(n,)`` (default zero).
        base_pose0: initial base pose ``(7,)`` (default origin, identity).
        momentum0: initial world-frame momentum ``(6,)`` (default zero: the
            base twist follows from the joint rates).
        integrator: ``"rk4"`` (default), ``"rk3"``, ``"rk2"`` or ``"euler"``.
        substeps: plant steps per control period (an integer >= 1).
        joint_friction: apply the URDF's joint damping ``b`` and Coulomb friction
            ``f_c`` (Pinocchio's ``model.damping``, ``model.friction``): the joints see
            :math:`\tau - d - b\dot q - f_c \tanh(\dot q / v_s)`, :math:`v_s` =
            :data:`COULOMB_SMOOTHING_VELOCITY` (see :class:`FreeFloatingPlant`). Default
            off: the plant warns once that the URDF's values are not simulated. Joint
            limits are never enforced: a run that leaves one is warned about once.
        max_joint_velocity: divergence bound on ``|dq|`` [rad/s].
        max_torque: divergence bound on ``|tau|`` [N m].
        record_f: also record the TRUE :math:`f = M^*\ddot q_r + C^*\dot q_r`
            (needs ``controller.Lambda``) as array ``f``.
        progress: a progress bar (default: on for long runs on a terminal).
        callback: called as ``callback(k, t)`` after each control period.
        wrenches: external wrenches on frames of the robot (:mod:`ffsr_pin.wrenches`: constant,
            pulse, sum of sines, a callable), applied by the plant at every integrator stage.
        events: the run's events (:mod:`ffsr_pin.events`: payload change, capture, release, switch),
            armed in order; each fires at a control sample, before the controller is sampled. The
            plant is rebuilt for a new robot; the controller is never told.
        target: a free-floating :class:`~ffsr_pin.target.Target` (torque-free until a
            :class:`~ffsr_pin.events.Capture`). With a target, ``momentum`` and ``center_of_mass``
            are those of robot plus target and the result has ``target_pose`` ``(N, 7)`` and
            ``target_attached`` ``(N,)`` (1 while held).

    Returns:
        A :class:`~ffsr_pin.results.SimulationResult`.

    Raises:
        SimulationDiverged: a non-finite or out-of-bound state or torque;
            ``error.partial`` holds the result up to the last good sample.
        ConfigurationError: a bad ``t_final``, ``dt``, ``substeps``, integrator or other option (named),
            or an event that cannot run (named ``events[i]``).
        ShapeError: inconsistent dimensions, or a controller that returns other than ``n`` torques
            (raised at the first such period, naming the controller).
    """
    n = robot.n
    if trajectory.n != n:
        raise ShapeError("trajectory", (n,), (trajectory.n,))
    if controller.n != n:
        raise ShapeError("controller", (n,), (controller.n,))
    steps = control_periods(t_final, dt)
    if controller.dt is not None and abs(controller.dt - dt) > 1e-12 * dt:
        raise ConfigurationError(f"controller was built for dt={controller.dt}, simulation uses dt={dt}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ConfigurationError(f"substeps must be an integer >= 1, got {substeps!r}")
    Lambda = getattr(controller, "Lambda", None) if record_f else None
    if record_f and Lambda is None:
        raise ConfigurationError("record_f needs a controller with a 'Lambda' attribute")

    controller_name = getattr(controller, "name", type(controller).__name__)
    events = check_events(events, robot, controller, trajectory, target, t_final)
    if target is not None and not isinstance(target, Target):
        raise ConfigurationError(f"target must be an ffsr_pin.target.Target, got {type(target).__name__}")
    plant = FreeFloatingPlant(robot, disturbance, integrator, joint_friction=joint_friction, wrenches=wrenches)
    model = plant.model
    coords0 = np.zeros(n) if q0 is None else as_vector(q0, n, "q0")
    dq = np.zeros(n) if dq0 is None else as_vector(dq0, n, "dq0")
    q_full = configuration.full_configuration(model, coords0, configuration.base_pose(base_pose0, "base_pose0"),
                                              argument="q0")
    momentum = None if momentum0 is None else as_vector(momentum0, 6, "momentum0")
    v = full_velocity(model, robot.data, q_full, dq, momentum)
    h = dt / substeps

    def make_plant(new_robot: SpaceRobot) -> FreeFloatingPlant:
        new = FreeFloatingPlant(new_robot, disturbance, integrator, joint_friction=joint_friction,
                                wrenches=wrenches)
        new.prepare(h)
        return new

    # Events or a target: the phases (events.Phases); without them the loop below is unchanged.
    phases = None if not events and target is None else Phases(events, target, robot, plant, controller,
                                                                 trajectory, make_plant)

    # Per sample, the loop only appends references to arrays it does not mutate (the plant returns
    # new arrays); finish() converts once and derives the momentum and centre of mass in one batch.
    states: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (q_full, v, tau)
    coord_rows: list[np.ndarray] = []  # with continuous joints: coordinates unwrapped along the run (else q_full[7:])
    refs: list[Any] = []
    logged: dict[str, list[np.ndarray]] = {name: [] for name in controller.log_names}
    f_rows: list[np.ndarray] = []

    def finish(count: int, wall: float) -> SimulationResult:
        rows = len(states)
        reference = np.array([(r.q, r.dq, r.ddq) for r in refs], dtype=float).reshape(len(refs), 3, n)
        q_table = np.array([s[0] for s in states], dtype=float).reshape(rows, model.nq)
        return assemble_result(
            robot, segments=[(0, plant)] if phases is None else phases.segments, t=np.arange(rows) * dt,
            q_table=q_table,
            v_table=np.array([s[1] for s in states], dtype=float).reshape(rows, model.nv),
            tau=np.array([s[2] for s in states], dtype=float).reshape(rows, n),
            coordinates=q_table[:, 7:] if flat else np.array(coord_rows, dtype=float).reshape(rows, n),
            reference=reference,
            logged={k: np.asarray(v_, dtype=float) for k, v_ in logged.items()},
            f=np.asarray(f_rows, dtype=float) if record_f else None,
            meta={"dt": dt, "t_final": t_final, "integrator": integrator, "substeps": substeps, "steps": count,
                  "wall_time": wall, "controller": controller_name},
            target=target, target_table=None if phases is None or target is None else
            np.array(phases.target_rows, dtype=float).reshape(rows, 17),
            events=None if phases is None else list(phases.records), external_wrenches=bool(wrenches))

    def record(t: float, coords: np.ndarray, dq_: np.ndarray, ref: Any, tau: np.ndarray) -> None:
        if not flat:
            coord_rows.append(coords)
        states.append((q_full, v, tau.copy()))  # tau copied: a controller may reuse its output buffer
        refs.append(ref)
        if logged:
            for name, value in controller.internals().items():
                logged[name].append(value.copy())
        if Lambda is not None:
            _, _, _, dq_r, ddq_r = tracking_errors(coords, dq_, ref, Lambda)
            M, C = plant.backend.inertia_and_coriolis(coords, dq_)
            f_rows.append(M @ ddq_r + C @ dq_r)
        if phases is not None:
            phases.record(q_full)

    # Cheap per-step guards (the torque here, the state in the step); the exact checks run only when they fail.
    torque_bound_sq = max_torque * max_torque
    controller.reset()
    bar = _progress_bar(steps, progress)
    plant.prepare(h)
    if phases is not None:
        phases.prepare(step_coefficients(plant.tableau, h), h)
    plant_step = plant.stepper.step  # the backend's step (compiled: no Python frame); it evaluates the guard
    flat = plant._flat_joints
    coords = coords0
    # A controller that observes more than (q, dq) gets its Observation of the TRUE plant (task_space.observation).
    observing = controller if isinstance(controller, ObservingController) else None
    true_robot = robot  # the plant's robot of the current phase (robot: the one the run starts with)
    start = time.perf_counter()
    try:
        for k in range(steps + 1):
            t = k * dt
            if phases is not None and phases.check(k, t, dt, q_full, v, len(states)):
                # a new phase: the plant of the new robot, the state after the event, a switched law
                q_full, v, plant = phases.q_full, phases.v, phases.plant
                plant_step, controller, trajectory = plant.stepper.step, phases.controller, phases.trajectory
                true_robot = phases.robot
                observing = controller if isinstance(controller, ObservingController) else None
            coords = q_full[7:] if flat else plant.joint_coordinates(q_full, near=coords)
            dq = v[6:]
            ref = trajectory.sample(t)
            if observing is None:
                tau = np.asarray(controller.compute(t, coords, dq, ref), dtype=float)
            else:
                obs = observe(true_robot, q_full, v, observing.observes.frames, t=t, q=coords)
                tau = np.asarray(observing.compute_observed(t, obs, ref), dtype=float)
            if tau.shape != (n,) or not (math.isfinite(tau_sq := tau @ tau) and tau_sq <= torque_bound_sq):
                if tau.shape != (n,):  # a programming error of the controller, not a divergence
                    raise ShapeError(f"tau returned by controller {controller_name}.compute at t = {t:.6g} s",
                                     (n,), tau.shape)
                if not np.isfinite(tau).all() or np.abs(tau).max() > max_torque:
                    raise SimulationDiverged(
                        f"controller torque diverged at t = {t:.6g} s (tau = {tau})", time=t, quantity="tau",
                        partial=finish(k, time.perf_counter() - start))
            record(t, coords, dq, ref, tau)
            if k == steps:
                break
            for sub in range(substeps):
                q_full, v, healthy = plant_step(t + sub * h, q_full, v, tau, max_joint_velocity)
            if phases is not None:
                phases.step_target(t, h, substeps)
            if not healthy:
                if not (np.isfinite(v).all() and np.isfinite(q_full).all()):
                    raise SimulationDiverged(f"state became non-finite at t = {t + dt:.6g} s", time=t + dt,
                                             quantity="state", partial=finish(k + 1, time.perf_counter() - start))
                if np.abs(v[6:]).max() > max_joint_velocity:
                    raise SimulationDiverged(
                        f"joint velocity |dq| = {np.abs(v[6:]).max():.3g} exceeded {max_joint_velocity:g} rad/s "
                        f"at t = {t + dt:.6g} s", time=t + dt, quantity="dq",
                        partial=finish(k + 1, time.perf_counter() - start))
            if bar is not None:
                bar.update(1)
            if callback is not None:
                callback(k, t)
    finally:
        if bar is not None:
            bar.close()
    return finish(steps + 1, time.perf_counter() - start)
