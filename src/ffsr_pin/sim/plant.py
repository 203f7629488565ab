r"""The FULL free-floating plant: Pinocchio's ABA on the configuration manifold, its integrators.

The plant is Pinocchio's ABA on the configuration manifold: state
``(q_full, v)`` with ``q_full = [base position, base quaternion, joints]``
and ``v = [base twist (LOCAL); joint rates]``. The generalized force is
``[0_6; tau - d(t, q, dq)]`` (no thruster: the base is free). External wrenches on frames
(:mod:`ffsr_pin.dynamics.wrenches`) enter every stage as Pinocchio's per-joint forces.
The closed loop around the plant is :mod:`ffsr_pin.sim.loop`.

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
number of Python-level calls, so buffers and views are prepared once. Available: ``"euler"``, ``"rk2"``
(midpoint), ``"rk3"`` (Kutta), ``"rk4"`` (classical, default).

The scheme's coefficients are computed here, once per integrator and step
size (:func:`step_coefficients`); the step itself runs in the robot's
dynamics backend (:mod:`ffsr_pin.dynamics.backend`): in Python, or in one C++ call
(:mod:`ffsr_pin.dynamics.compiled`, Pinocchio's C++ ``aba`` and ``integrate`` in the
same sequence). The two agree to rounding (tested); the robot names its backend
(``SpaceRobot(model, backend="python")``, :mod:`ffsr_pin.dynamics.registry`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ..disturbances import Disturbance, Friction, NativeLoad, RowwiseLoad, native_load, stacked_load
from ..dynamics import configuration
from ..dynamics.backend import StepCoefficients, checked_load
from ..dynamics.wrenches import FrameWrench, pulse_edge_problems
from ..dynamics.wrenches import bind as bind_wrenches
from ..exceptions import ConfigurationError, FfsrPinWarning, ShapeError
from ..model.robot import SpaceRobot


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


class JointDynamicsWarning(FfsrPinWarning):
    """The URDF states joint dynamics (damping, friction) or limits that the simulation does not apply."""


_warned: set[str] = set()


def torque_limits(robot: SpaceRobot, limits: Any, *, argument: str = "torque_limits") -> np.ndarray | None:
    r"""The actuator limits :math:`\bar\tau` ``(n,)`` [N m] (``|tau_i| <= bar tau_i``) of ``robot``, or ``None``.

    Args:
        robot: the robot whose joints they bound (for ``"urdf"``: whose URDF effort limits are read,
            Pinocchio's ``model.effortLimit``, joint part).
        limits: ``None`` (no limit), ``"urdf"``, or ``(n,)`` positive numbers (``inf``: that joint unbounded).
        argument: the name used in the error messages (``"torque_limits"``, ``"simulation.torque_limits"``...).

    Raises:
        ShapeError: an array of another shape than ``(n,)``.
        ConfigurationError: a non-positive or NaN entry, another string than ``"urdf"``, or ``"urdf"`` when a
            joint's URDF states no (finite, positive) effort limit (the joints are named).
    """
    if limits is None:
        return None
    n = robot.n
    if isinstance(limits, str):
        if limits != "urdf":
            raise ConfigurationError(f"{argument}: expected None, 'urdf' or ({n},) numbers [N m], got {limits!r}")
        effort = np.array(robot.model.effortLimit[6:], dtype=float)
        missing = [name for name, value in zip(robot.joint_names, effort, strict=True)
                   if not (math.isfinite(value) and 0.0 < value < 1e30)]
        if missing:
            raise ConfigurationError(f"{argument} = 'urdf': the URDF of {robot.name} states no effort limit for "
                                     f"{', '.join(missing)}; give the limits as ({n},) numbers [N m]")
        return effort
    if isinstance(limits, bool):
        raise ConfigurationError(f"{argument}: expected None, 'urdf' or ({n},) numbers [N m], got {limits!r}")
    try:
        array = np.array(limits, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{argument}: expected None, 'urdf' or ({n},) numbers [N m], got "
                                 f"{type(limits).__name__}") from None
    if array.shape != (n,):
        raise ShapeError(argument, (n,), array.shape)
    if np.isnan(array).any() or (array <= 0).any():
        raise ConfigurationError(f"{argument}: every limit must be > 0 N m (inf: unbounded), got {array.tolist()}")
    return array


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


def warn_once(robot: SpaceRobot, message: str, file_message: str | None = None) -> None:
    """One :class:`JointDynamicsWarning` per robot and message; ``file_message``: the advice in a scenario file's
    terms (what ``ffsr-pin`` shows)."""
    text = f"ffsr_pin: {robot.name}: {message}"
    if text not in _warned:
        _warned.add(text)
        in_file = None if file_message is None else f"ffsr_pin: {robot.name}: {file_message}"
        warnings.warn(JointDynamicsWarning(text, file_message=in_file), stacklevel=4)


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
        what = f"the URDF joint damping and friction of {', '.join(unsimulated)} are not simulated"
        warn_once(robot, f"{what}; pass joint_friction=True to simulate() to apply them",
                   f"{what}; set [simulation] joint_friction = true in the scenario file to apply them")


class WrenchEdgeWarning(FfsrPinWarning):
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

    def native(self, n: int) -> NativeLoad | None:
        """The friction plus the disturbance as one :class:`~ffsr_pin.disturbances.NativeLoad`, when both have one."""
        friction = native_load(self.friction, n)
        if self.disturbance is None or friction is None:
            return friction
        disturbance = native_load(self.disturbance, n)
        return None if disturbance is None else friction + disturbance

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
        wrenches: external wrenches on frames (:mod:`ffsr_pin.dynamics.wrenches`), evaluated at every
            integrator stage at its time and true configuration (default none).

    Attributes:
        backend: the robot's dynamics backend (:attr:`SpaceRobot.backend`), which runs the step.
        stepper: this plant's :class:`~ffsr_pin.dynamics.backend.Stepper` (its own buffers, over the
            backend's model).
        load: what the joints' torque is reduced by, ``load(t, q, dq)`` ``(n,)`` [N m]:
            ``disturbance``, or with ``joint_friction`` the disturbance plus the friction; ``None``: nothing.
        wrenches: the :class:`~ffsr_pin.dynamics.wrenches.WrenchSet` bound to the model, or ``None``.
        flat_joints: ``True`` when the joint coordinates ``q`` are Pinocchio's own (no continuous joint):
            ``q_full[7:]``, no conversion.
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
        self.flat_joints = robot.nq_joints == robot.n  # no continuous joint: coordinates are q itself
        self.wrenches = bind_wrenches(self.model, wrenches)
        self.backend = robot.backend
        self.stepper = self.backend.stepper(self.load, self.wrenches)
        self._h: float | None = None

    def joint_coordinates(self, q_full: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
        """Joint coordinates ``(n,)`` of a (normalized) full configuration; ``near``: unwrap continuous angles.

        The simulator's own states are normalized by ``pin.integrate``, so the unchecked form
        (:func:`ffsr_pin.dynamics.configuration.coordinates_of_normalized`) is used.
        """
        if self.flat_joints:
            return q_full[7:]
        return configuration.coordinates_of_normalized(self.model, q_full, near, neutral=self._neutral)

    def configuration(self, coordinates: np.ndarray, base_pose: np.ndarray) -> np.ndarray:
        """Full configuration ``(nq,)`` from joint coordinates ``(n,)`` and a base pose ``(7,)``
        (:func:`ffsr_pin.dynamics.configuration.full_configuration`)."""
        return configuration.full_configuration(self.model, coordinates, base_pose, argument="coordinates")

    def prepare(self, h: float) -> None:
        """Give the stepper the coefficients of step size ``h`` [s] (when it changes)."""
        if h != self._h:
            self.stepper.set_coefficients(step_coefficients(self.tableau, h))
            self._h = h
            off = pulse_edge_problems(self.wrenches, h)
            if off:
                what = (f"ffsr_pin: pulse edges at t = {', '.join(f'{e:g}' for e in off)} s are not on the "
                        f"plant's step grid (h = {h:g} s): the impulse is in error by up to |w| h per edge")
                warnings.warn(WrenchEdgeWarning(
                    f"{what}; choose edges at multiples of dt / substeps",
                    file_message=f"{what}; choose [[wrench]] t0 and t1 at multiples of [simulation] control_period / "
                                 "substeps"), stacklevel=2)

    def step(self, t: float, q_full: np.ndarray, v: np.ndarray, tau: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance ``(q_full, v)`` by ``h`` [s] with ``tau`` held; returns the new state (new arrays)."""
        if h != self._h:
            self.prepare(h)
        q_new, v_new, _ = self.stepper.step(t, q_full, v, tau, math.inf)
        return q_new, v_new


