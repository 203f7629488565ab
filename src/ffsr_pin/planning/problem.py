r"""The optimal-control problem on the robot's free-floating Pinocchio model, solved with Crocoddyl.

State :math:`x = (q_{full}, v)` of the robot's own model (free-flyer base, zero gravity),
control :math:`u = \tau` ``(n,)``: the joint torques only (Crocoddyl's
``ActuationModelFloatingBase``: the base is unactuated, so the total momentum is conserved by
the dynamics, :math:`\dot v = \mathrm{ABA}(q, v, [0_6; \tau])`). With base thrusters
(``thrusters=(F_max, T_max)``) the control is :math:`u = [w_b; \tau]` ``(6 + n,)``, :math:`w_b` the base's
wrench in its own frame (``ActuationModelFull``, box-bounded per component, costed
:math:`h\,w_{thr}|w_b|^2`), and the momentum changes by its impulse (:attr:`Plan.thrust_impulse`).
``N = T / h`` intervals of a zero-order-hold torque, each integrated by classical Runge-Kutta 4
(``IntegratedActionModelRK``, ``RKType.four``); Box-FDDP keeps :math:`|\tau_i| \le \tau_{max,i}`.
The cost, with the weights of :class:`Objective` (running terms are integrated over time: Crocoddyl
multiplies them by ``h``):

.. math::

    \sum_k h\,\big(w_{att} |\log(R_{b,0}^T R_{b,k})|^2 + w_{sm} |\dot q_k|^2 + w_{eff} |\tau_k|^2\big)
    + w_{att} |\log(R_{b,0}^T R_{b,N})|^2 + w_{goal} |p_N - p^*|^2
    + w_{ori} |\log(R^{*T} R_N)|^2 + \big[w_{vel} |\dot p_N - \dot p^*|^2 \text{ or } w_{rest} |\dot q_N|^2\big]

with :math:`R_b` the base attitude, :math:`p, R` the goal frame's world position and
orientation (the orientation term only when a goal orientation is given), :math:`\dot p` its
world velocity (the velocity term when a goal velocity is given, else the rest term).

Why RK4: the optimizer sees only the discrete map, which conserves momentum only up to its
truncation error, and it uses that error as a force when the objective asks for what physics
forbids. With Euler steps (error :math:`O(h)`) that happens at once (a trial ended with 32 N s of
momentum that must be 0); RK4's error is :math:`O(h^4)`. Even RK4 can be pushed: a base-attitude
objective on a planar two-link arm, which cannot move its hand without turning the base, reached
a momentum of 17.6 (largest component) at ``h = 0.02`` s. So the plan's own momentum is measured
(:attr:`Plan.momentum_drift`, flagged above :data:`MOMENTUM_DRIFT_WARNING`), and replaying the plan on the plant
(:mod:`ffsr_pin.planning.replay`) is the check, never the solver's word.

Crocoddyl counts the free flyer only by the joint NAME ``root_joint`` (``StateMultibody``,
``ActuationModelFloatingBase``); with any other name it would silently actuate the base
(``nu = nv``). :func:`crocoddyl_model` gives Crocoddyl a copy of the model whose joint 1 (the
free flyer every :class:`~ffsr_pin.model.robot.SpaceRobot` has) is named ``root_joint``, and
:func:`plan_motion` refuses an actuation whose ``nu`` is not the robot's ``n``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..dynamics import configuration
from ..exceptions import ConfigurationError, InvalidRobotError, ShapeError
from ..model.robot import SpaceRobot
from ..validation import as_vector
from .dependency import require_crocoddyl
from .trajectory import PlannedTrajectory

#: The joint name Crocoddyl takes for the free flyer (``StateMultibody``, ``ActuationModelFloatingBase``).
ROOT_JOINT = "root_joint"

#: Integrators of the intervals: Crocoddyl's Euler and Runge-Kutta models (``"rk4"``: the default; the others
#: are for studies of the discretization, see the module docstring).
PLAN_INTEGRATORS = ("rk4", "rk3", "rk2", "euler")

#: Default knot spacing [s] (the example's plan keeps its momentum within ~1e-5 of the base's with it).
DEFAULT_STEP = 0.025

#: A plan whose momentum drifts by more than this fraction of the arm's (:attr:`Plan.momentum_drift`)
#: has used the discretization error as a force: its replay will differ from it. Reported, never hidden.
MOMENTUM_DRIFT_WARNING = 1e-3


@dataclass(frozen=True)
class Objective:
    """The weights of the cost (see the module docstring for the formula).

    Attributes:
        base_attitude: :math:`w_{att}` [1/(rad^2 s)] running, [1/rad^2] terminal: base rotation from its start.
        smoothness: :math:`w_{sm}` [s/rad^2]: joint rates along the way.
        effort: :math:`w_{eff}` [1/(N^2 m^2 s)]: torques.
        goal_position: :math:`w_{goal}` [1/m^2]: the frame's final position error.
        goal_orientation: :math:`w_{ori}` [1/rad^2]: its final orientation error (when one is given).
        goal_velocity: :math:`w_{vel}` [s^2/m^2]: its final velocity error (when one is given).
        final_rest: :math:`w_{rest}` [s^2/rad^2]: the final joint rates (when no goal velocity is given).
        thrust: :math:`w_{thr}` [1/(N^2 s)], on the base thrusters' wrench :math:`|w_b|^2` (force and torque
            components alike) when the plan has thrusters (``plan_motion(thrusters=...)``).
    """

    base_attitude: float = 1e5
    smoothness: float = 1e-2
    effort: float = 1e-4
    goal_position: float = 1e5
    goal_orientation: float = 1e3
    goal_velocity: float = 1e3
    final_rest: float = 1e2
    thrust: float = 1e-2

    def __post_init__(self) -> None:
        for name, value in self.as_dict().items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigurationError(f"objective weight {name} must be finite and >= 0, got {value}")

    def as_dict(self) -> dict[str, float]:
        """``name -> weight``."""
        return {name: float(getattr(self, name)) for name in self.__dataclass_fields__}


@dataclass(frozen=True, eq=False)  # identity comparison: the fields are arrays
class Plan:
    """A solved plan: knots, torques, the joint trajectory any controller can track, and the solver's figures.

    Attributes:
        robot: the robot planned for.
        frame: the goal frame's name.
        goal_position: ``(3,)`` [m], world.
        goal_orientation: ``(3, 3)`` or ``None``.
        goal_velocity: ``(6,)`` ``[linear; angular]`` [m/s, rad/s] (world axes) or ``None`` (rest at the end).
        velocity_mask: ``(6,)`` which goal-velocity components are costed (``1``) or free (``0``).
        trajectory: the joint motion and its torques (:class:`~ffsr_pin.planning.trajectory.PlannedTrajectory`).
        q_full: ``(N + 1, nq)`` planned full configurations at the knots (base pose, then joints).
        v: ``(N + 1, nv)`` planned velocities (base twist LOCAL, then joint rates).
        torque_limits: ``(n,)`` [N m] (``inf``: unbounded).
        objective: the weights.
        integrator: the intervals' scheme (:data:`PLAN_INTEGRATORS`).
        step: ``h`` [s].
        duration: ``T`` [s].
        iterations: Box-FDDP iterations.
        converged: whether it met its stopping criterion.
        solve_time: wall clock of the solver [s].
        cost: the final cost.
        gap: largest difference between the solver's states and the rollout of its torques (the states kept
            here: the plan is always dynamically consistent with its torques).
        base_wrench: ``(N, 6)`` ``[force; torque]`` [N, N m] of the base thrusters, in the base frame (LOCAL),
            held over each interval like ``tau``; ``None`` without thrusters.
        thrusters: ``(F_max, T_max)`` [N, N m]: the bound on each force / torque component, or ``None``.
    """

    robot: SpaceRobot
    frame: str
    goal_position: np.ndarray
    goal_orientation: np.ndarray | None
    goal_velocity: np.ndarray | None
    velocity_mask: np.ndarray
    trajectory: PlannedTrajectory
    q_full: np.ndarray
    v: np.ndarray
    torque_limits: np.ndarray
    objective: Objective
    integrator: str
    step: float
    duration: float
    iterations: int
    converged: bool
    solve_time: float
    cost: float
    gap: float = 0.0
    base_wrench: np.ndarray | None = None
    thrusters: tuple[float, float] | None = None
    _cache: dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)

    @property
    def t(self) -> np.ndarray:
        """Knot times ``(N + 1,)`` [s]."""
        return self.trajectory.knots

    @property
    def tau(self) -> np.ndarray:
        """Planned torques ``(N, n)`` [N m], ``tau[k]`` held over ``[t_k, t_{k+1})``."""
        return self.trajectory.tau

    @property
    def base_quaternion(self) -> np.ndarray:
        """Planned base attitude ``(N + 1, 4)`` ``[x, y, z, w]``."""
        return self.q_full[:, 3:7]

    @property
    def base_rotation(self) -> np.ndarray:
        """Planned base rotation from its initial attitude ``(N + 1,)`` [rad], ``|log(R_0^T R_k)|``."""
        if "base_rotation" not in self._cache:
            R0 = pin.Quaternion(self.base_quaternion[0]).toRotationMatrix()
            self._cache["base_rotation"] = np.array([
                np.linalg.norm(pin.log3(R0.T @ pin.Quaternion(q).toRotationMatrix())) for q in self.base_quaternion])
        return self._cache["base_rotation"]

    @property
    def frame_position(self) -> np.ndarray:
        """Planned world position of the goal frame ``(N + 1, 3)`` [m]."""
        if "frame_position" not in self._cache:
            model, data = self.robot.model, self.robot.model.createData()
            frame = model.getFrameId(self.frame)
            rows = []
            for q in self.q_full:
                pin.framesForwardKinematics(model, data, q)
                rows.append(data.oMf[frame].translation.copy())
            self._cache["frame_position"] = np.array(rows)
        return self._cache["frame_position"]

    @property
    def momentum(self) -> np.ndarray:
        """World-frame momentum ``[p; L]`` of the planned knots ``(N + 1, 6)`` (zero for an exact plan)."""
        if "momentum" not in self._cache:
            self._cache["momentum"] = np.array([self.robot.momentum(q, v) for q, v in zip(self.q_full, self.v,
                                                                                         strict=True)])
        return self._cache["momentum"]

    @property
    def thrust_impulse(self) -> np.ndarray:
        r"""World impulse ``[p; L]`` about the world origin of the base thrusters from ``t = 0`` to each knot
        ``(N + 1, 6)`` [N s, N m s] (zeros without thrusters): :math:`\int {}^oX_b^{*} w_b\,dt`, each interval by the
        trapezoid rule on the knots' base poses (its error :math:`O(h^3)` per interval)."""
        if "thrust_impulse" not in self._cache:
            impulse = np.zeros((len(self.q_full), 6))
            if self.base_wrench is not None:
                for k, wrench in enumerate(self.base_wrench):
                    ends = [pin.XYZQUATToSE3(self.q_full[j, :7]).act(pin.Force(wrench)).vector for j in (k, k + 1)]
                    impulse[k + 1] = impulse[k] + 0.5 * self.step * (ends[0] + ends[1])
            self._cache["thrust_impulse"] = impulse
        return self._cache["thrust_impulse"]

    @property
    def momentum_drift(self) -> float:
        r"""The planned momentum's largest change (less the thrusters' impulse, :attr:`thrust_impulse`) relative
        to the momentum the arm's motion carries.

        :math:`\max` over the linear and the angular part of :math:`\max_k |h_k - h_0| / \max_k |h_{arm,k}|`,
        with :math:`h_{arm}` the momentum of the planned joint motion with the base held still (what the base
        has to balance; the base's own momentum, the plant's scale, is nearly zero in a plan that keeps the
        base still). Above :data:`MOMENTUM_DRIFT_WARNING` the optimizer used the discretization error.
        """
        arm = np.array([self.robot.momentum(q, np.concatenate([np.zeros(6), v[6:]]))
                        for q, v in zip(self.q_full, self.v, strict=True)])
        change = self.momentum - self.momentum[0] - self.thrust_impulse  # what the thrusters did not impart
        drift = []
        for part in (slice(0, 3), slice(3, 6)):
            scale = float(np.linalg.norm(arm[:, part], axis=1).max())
            drift.append(float(np.linalg.norm(change[:, part], axis=1).max()) / scale if scale > 0 else 0.0)
        return max(drift)

    @property
    def exploits_discretization(self) -> bool:
        """``True`` when :attr:`momentum_drift` exceeds :data:`MOMENTUM_DRIFT_WARNING`."""
        return self.momentum_drift > MOMENTUM_DRIFT_WARNING

    @property
    def goal_error(self) -> float:
        """Planned final distance of the frame from ``goal_position`` [m]."""
        return float(np.linalg.norm(self.frame_position[-1] - self.goal_position))

    def summary(self) -> dict[str, Any]:
        """The plan's figures as JSON-ready numbers (what ``metrics.json`` reports under ``plan``)."""
        return {
            "frame": self.frame, "duration": self.duration, "step": self.step, "knots": len(self.t),
            "integrator": self.integrator, "solver": "BoxFDDP", "iterations": self.iterations,
            "converged": self.converged, "solve_time": self.solve_time, "cost": self.cost, "gap": self.gap,
            "goal_error": self.goal_error, "base_rotation_max": float(self.base_rotation.max()),
            "momentum_max": float(np.abs(self.momentum).max()), "momentum_drift": self.momentum_drift,
            "exploits_discretization": self.exploits_discretization,
            "torque_ratio_max": float(np.max(np.abs(self.tau) / self.torque_limits)),
            "objective": self.objective.as_dict(),
            "thrusters": None if self.thrusters is None else {"force": self.thrusters[0], "torque": self.thrusters[1]},
        }


def crocoddyl_model(robot: SpaceRobot) -> pin.Model:
    """A copy of ``robot.model`` whose free flyer (joint 1) is named ``root_joint``, as Crocoddyl requires.

    Raises:
        InvalidRobotError: another joint already has that name (Crocoddyl would take it for the base).
    """
    model = pin.Model(robot.model)  # a copy: the robot's own model keeps its names
    if model.names[1] != ROOT_JOINT:
        if model.existJointName(ROOT_JOINT):
            raise InvalidRobotError(f"joint {model.getJointId(ROOT_JOINT)} is named {ROOT_JOINT!r} but is not the "
                                    f"free flyer (joint 1, {model.names[1]!r}); Crocoddyl takes that name for the base",
                                    source=robot.source)
        model.names[1] = ROOT_JOINT
    return model


def torque_limits_of(robot: SpaceRobot, limits: Any = None) -> np.ndarray:
    """Torque limits ``(n,)`` [N m]: ``limits`` (a number or ``(n,)``, each > 0; ``inf`` for none) or, by
    default, the URDF's ``effort`` limits (Pinocchio's ``effortLimit``; a joint without one is unbounded)."""
    if limits is None:
        urdf = np.array(robot.model.effortLimit[6:], dtype=float)
        return np.where((urdf > 0) & (urdf < 1e300), urdf, np.inf)  # Pinocchio's "no limit" is the largest double
    array = np.asarray(limits, dtype=float)
    array = np.full(robot.n, float(array)) if array.ndim == 0 else array
    if array.shape != (robot.n,):
        raise ShapeError("torque_limits", (robot.n,), array.shape)
    if not np.all(array > 0):  # NaN fails too
        raise ConfigurationError(f"torque limits must be > 0 (inf: none), got {array.tolist()}")
    return np.array(array, dtype=float)


def _rotation(value: Any) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape == (4,):  # [x, y, z, w]
        norm = np.linalg.norm(array)
        if not abs(norm - 1.0) < 1e-6:
            raise ConfigurationError(f"goal_orientation: a unit quaternion [x, y, z, w] is needed, norm {norm:.6g}")
        return pin.Quaternion(array / norm).toRotationMatrix()
    if array.shape == (3, 3):
        if not (np.allclose(array.T @ array, np.eye(3), atol=1e-9) and np.linalg.det(array) > 0):
            raise ConfigurationError("goal_orientation: the matrix is not a rotation")
        return array.copy()
    raise ShapeError("goal_orientation ([x, y, z, w] or a rotation matrix)", (4,), array.shape)


def _goal_velocity(value: Any) -> tuple[np.ndarray | None, np.ndarray]:
    if value is None:
        return None, np.zeros(6)
    array = np.asarray(value, dtype=float)
    if array.shape == (3,):
        return np.concatenate([array, np.zeros(3)]), np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    return as_vector(array, 6, "goal_velocity"), np.ones(6)


def _thrusters(value: Any) -> np.ndarray | None:
    """``(6,)`` component bounds ``[F, F, F, T, T, T]`` of ``thrusters = (F_max, T_max)``, or ``None``."""
    if value is None:
        return None
    try:
        force, torque = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ConfigurationError(f"thrusters must be (F_max [N], T_max [N m]), got {value!r}") from None
    if not (force > 0 and torque > 0 and math.isfinite(force) and math.isfinite(torque)):
        raise ConfigurationError(f"thruster bounds must be finite and > 0, got force {force!r}, torque {torque!r}")
    return np.array([force] * 3 + [torque] * 3)


def plan_motion(
    robot: SpaceRobot,
    goal_position: ArrayLike,
    duration: float,
    *,
    frame: str | None = None,
    goal_orientation: Any = None,
    goal_velocity: ArrayLike | None = None,
    q0: ArrayLike | None = None,
    base_pose: ArrayLike | None = None,
    objective: Objective | None = None,
    torque_limits: Any = None,
    step: float = DEFAULT_STEP,
    integrator: str = "rk4",
    max_iterations: int = 300,
    thrusters: tuple[float, float] | None = None,
) -> Plan:
    r"""Plan a rest-to-goal motion of ``frame`` to ``goal_position`` in ``duration`` (the module's problem).

    Args:
        robot: the robot (its own Pinocchio model is planned on; gravity zero, base free).
        goal_position: ``(3,)`` [m], world.
        duration: ``T`` [s], a whole number of ``step``.
        frame: the goal frame (default :attr:`~ffsr_pin.model.robot.SpaceRobot.end_effector_frame`).
        goal_orientation: ``None`` (free), a unit quaternion ``[x, y, z, w]`` or a ``(3, 3)`` rotation (world).
        goal_velocity: ``None`` (arrive at rest: the final joint rates are costed), ``(3,)`` linear [m/s]
            or ``(6,)`` ``[linear; angular]`` velocity of the frame at ``T`` (world axes).
        q0: initial joint coordinates ``(n,)`` (default zeros); the start is at rest (zero momentum).
        base_pose: initial base pose ``(7,)`` (default origin, identity).
        objective: the weights (default :class:`Objective`).
        torque_limits: ``None`` (the URDF's), a number or ``(n,)`` [N m] (``inf``: none).
        step: knot spacing ``h`` [s].
        integrator: one of :data:`PLAN_INTEGRATORS` (``"rk4"``; the others for studies).
        max_iterations: Box-FDDP iterations at most (the plan says whether it converged).
        thrusters: ``(F_max, T_max)`` [N, N m]: the base also gets a 6-D wrench in its own frame as controls
            (Crocoddyl's ``ActuationModelFull``: :math:`u = [w_b; \tau]`), each force component bounded by
            ``F_max`` and each torque component by ``T_max`` (a box, Box-FDDP), costed by ``objective.thrust``.
            The momentum then changes by the thrusters' impulse. ``None``: the base is unactuated.

    Raises:
        FeatureUnavailable, IncompatibleDependency: Crocoddyl missing or unusable with this ``pin``
            (:func:`~ffsr_pin.planning.dependency.require_crocoddyl`).
        ConfigurationError, ShapeError, UnknownFrameError: bad arguments.
    """
    crocoddyl = require_crocoddyl()
    objective = objective or Objective()
    intervals = _intervals(duration, step, integrator, max_iterations)
    frame_name = frame if frame is not None else robot.end_effector_frame
    frame_id = robot.frame_id(frame_name)
    position = as_vector(goal_position, 3, "goal_position")
    rotation = None if goal_orientation is None else _rotation(goal_orientation)
    velocity, mask = _goal_velocity(goal_velocity)
    goal = _Goal(frame_id, position, rotation, velocity, mask)
    limits = torque_limits_of(robot, torque_limits)
    q_start = robot.neutral() if q0 is None else configuration.coordinates(robot.model, q0)
    x0 = np.concatenate([robot.full_configuration(q_start, base_pose), np.zeros(robot.model.nv)])

    state = crocoddyl.StateMultibody(crocoddyl_model(robot))
    thrust_bounds = _thrusters(thrusters)
    knots = _Knots(crocoddyl, state, _actuation(crocoddyl, state, robot, thrust_bounds), x0, goal, objective,
                   thrust_bounds, robot.n, integrator, step)
    running = []
    for _ in range(intervals):
        interval = knots.action(False)
        bounds = limits if thrust_bounds is None else np.concatenate([thrust_bounds, limits])
        interval.u_lb, interval.u_ub = -bounds, bounds
        running.append(interval)
    problem = crocoddyl.ShootingProblem(x0, running, knots.action(True))
    solver = crocoddyl.SolverBoxFDDP(problem)
    xs_guess = [x0] * (intervals + 1)
    start = time.perf_counter()
    converged = bool(solver.solve(xs_guess, problem.quasiStatic(xs_guess[:-1]), max_iterations, False))
    solve_time = time.perf_counter() - start

    controls = np.array(solver.us)
    base_wrench = None if thrust_bounds is None else controls[:, :6].copy()
    # The plan is the solver's torques integrated by the problem's own dynamics (Crocoddyl's rollout): FDDP may
    # stop with small gaps between its shooting intervals, which a momentum check would otherwise count.
    xs = np.array(problem.rollout(list(controls)))
    gap = float(np.abs(xs - np.array(solver.xs)).max())
    trajectory, q_full, v = _replayed(robot, step, q_start, xs, controls, base_wrench)
    plan = Plan(robot=robot, frame=frame_name, goal_position=goal.position, goal_orientation=goal.rotation,
                goal_velocity=velocity, velocity_mask=mask, trajectory=trajectory, q_full=q_full, v=v,
                torque_limits=limits, objective=objective, integrator=integrator, step=float(step),
                duration=intervals * float(step), iterations=int(solver.iter), converged=converged,
                solve_time=solve_time, cost=float(solver.cost), gap=gap, base_wrench=base_wrench,
                thrusters=None if thrust_bounds is None else (float(thrust_bounds[0]), float(thrust_bounds[3])))
    trajectory.plan = plan
    return plan


def _intervals(duration: float, step: float, integrator: str, max_iterations: int) -> int:
    """The number of intervals ``T / h`` of the plan, once its arguments are checked."""
    if integrator not in PLAN_INTEGRATORS:
        raise ConfigurationError(f"unknown plan integrator {integrator!r}; choose from {', '.join(PLAN_INTEGRATORS)}")
    if not (math.isfinite(step) and step > 0 and math.isfinite(duration) and duration > 0):
        raise ConfigurationError(f"duration and step must be positive, got {duration} and {step}")
    intervals = round(duration / step)
    if intervals < 1 or abs(intervals * step - duration) > 1e-9 * duration:
        raise ConfigurationError(f"the plan's duration {duration:g} s is not a whole number of steps {step:g} s")
    if not (isinstance(max_iterations, int) and max_iterations >= 1):
        raise ConfigurationError(f"max_iterations must be a positive integer, got {max_iterations!r}")
    return intervals


def _actuation(crocoddyl: Any, state: Any, robot: SpaceRobot, thrust_bounds: np.ndarray | None) -> Any:
    """The joints' torques as controls (``nu = n``), with the base's 6-D thruster wrench first when
    ``thrust_bounds`` is given (``u = [w_b (6, the free flyer's LOCAL force); tau]``)."""
    actuation = crocoddyl.ActuationModelFloatingBase(state)
    if actuation.nu != robot.n:  # the root-joint guard: the base must never be actuated by mistake
        raise InvalidRobotError(f"Crocoddyl's floating-base actuation has nu = {actuation.nu}, the robot has "
                                f"n = {robot.n} joints: it did not recognize the free flyer", source=robot.source)
    return actuation if thrust_bounds is None else crocoddyl.ActuationModelFull(state)


@dataclass(frozen=True, eq=False)
class _Goal:
    """Where the plan ends: the frame's index, position ``(3,)`` [m], rotation ``(3, 3)`` or ``None`` (free),
    velocity ``(6,)`` or ``None`` (at rest) and the mask of its costed components ``(6,)``."""

    frame_id: int
    position: np.ndarray
    rotation: np.ndarray | None
    velocity: np.ndarray | None
    mask: np.ndarray


@dataclass(frozen=True, eq=False)
class _Knots:
    """The action models of the shooting problem: the costs of :class:`Objective` on Crocoddyl's free-floating
    forward dynamics, integrated over one step ``h`` (running knots) or none (the terminal knot)."""

    crocoddyl: Any
    state: Any
    actuation: Any
    x0: np.ndarray
    goal: _Goal
    objective: Objective
    thrust_bounds: np.ndarray | None
    n: int
    integrator: str
    step: float

    def state_cost(self, weights: np.ndarray) -> Any:
        """A weighted squared difference of the state to ``x0``."""
        crocoddyl, state = self.crocoddyl, self.state
        activation = crocoddyl.ActivationModelWeightedQuad(weights)
        return crocoddyl.CostModelResidual(state, activation,
                                           crocoddyl.ResidualModelState(state, self.x0, self.actuation.nu))

    def action(self, terminal: bool) -> Any:
        """A running knot's action model (``terminal=False``) or the terminal one."""
        crocoddyl, nv = self.crocoddyl, self.state.nv
        attitude, joint_rates = np.zeros(2 * nv), np.zeros(2 * nv)
        attitude[3:6] = 1.0  # the rotation part of the base's SE(3) difference: log(R_b0^T R_b)
        joint_rates[nv + 6:] = 1.0
        costs = crocoddyl.CostModelSum(self.state, self.actuation.nu)
        costs.addCost("base_attitude", self.state_cost(attitude), self.objective.base_attitude)
        (self._terminal_costs if terminal else self._running_costs)(costs, joint_rates)
        dynamics = crocoddyl.DifferentialActionModelFreeFwdDynamics(self.state, self.actuation, costs)
        h = 0.0 if terminal else self.step
        if self.integrator == "euler":
            return crocoddyl.IntegratedActionModelEuler(dynamics, h)
        kind = {"rk2": crocoddyl.RKType.two, "rk3": crocoddyl.RKType.three,
                "rk4": crocoddyl.RKType.four}[self.integrator]
        return crocoddyl.IntegratedActionModelRK(dynamics, kind, h)

    def _running_costs(self, costs: Any, joint_rates: np.ndarray) -> None:
        crocoddyl, state, nu, objective = self.crocoddyl, self.state, self.actuation.nu, self.objective
        costs.addCost("smoothness", self.state_cost(joint_rates), objective.smoothness)
        if self.thrust_bounds is None:
            costs.addCost("effort", crocoddyl.CostModelResidual(
                state, crocoddyl.ResidualModelControl(state, nu)), objective.effort)
        else:  # w_thr |w_b|^2 + w_eff |tau|^2
            weights = np.concatenate([np.full(6, objective.thrust), np.full(self.n, objective.effort)])
            costs.addCost("effort", crocoddyl.CostModelResidual(
                state, crocoddyl.ActivationModelWeightedQuad(weights),
                crocoddyl.ResidualModelControl(state, nu)), 1.0)

    def _terminal_costs(self, costs: Any, joint_rates: np.ndarray) -> None:
        crocoddyl, state, nu, objective, goal = self.crocoddyl, self.state, self.actuation.nu, self.objective, self.goal
        costs.addCost("goal_position", crocoddyl.CostModelResidual(
            state, crocoddyl.ResidualModelFrameTranslation(state, goal.frame_id, goal.position, nu)),
            objective.goal_position)
        if goal.rotation is not None:
            costs.addCost("goal_orientation", crocoddyl.CostModelResidual(
                state, crocoddyl.ResidualModelFrameRotation(state, goal.frame_id, goal.rotation, nu)),
                objective.goal_orientation)
        if goal.velocity is not None:
            residual = crocoddyl.ResidualModelFrameVelocity(state, goal.frame_id, pin.Motion(goal.velocity),
                                                            pin.LOCAL_WORLD_ALIGNED, nu)
            costs.addCost("goal_velocity", crocoddyl.CostModelResidual(
                state, crocoddyl.ActivationModelWeightedQuad(goal.mask), residual), objective.goal_velocity)
        else:
            costs.addCost("final_rest", self.state_cost(joint_rates), objective.final_rest)


def _replayed(robot: SpaceRobot, step: float, q_start: np.ndarray, xs: np.ndarray, controls: np.ndarray,
              base_wrench: np.ndarray | None) -> tuple[PlannedTrajectory, np.ndarray, np.ndarray]:
    """The planned trajectory of the rolled-out states ``xs`` ``(N + 1, nq + nv)`` under ``controls``
    ``(N, nu)``, with the full configurations ``(N + 1, nq)`` and velocities ``(N + 1, nv)``."""
    us = controls if base_wrench is None else controls[:, 6:]
    nq, intervals = robot.model.nq, len(controls)
    q_full, v = xs[:, :nq], xs[:, nq:]
    q_joints = [q_start]
    for q in q_full[1:]:
        q_joints.append(robot.joint_coordinates(q, near=q_joints[-1]))
    data = robot.model.createData()
    base_free = np.zeros(6)

    def acceleration(k: int, j: int) -> np.ndarray:  # at knot k under interval j's controls
        wrench = base_free if base_wrench is None else base_wrench[j]
        return np.array(pin.aba(robot.model, data, q_full[k], v[k], np.concatenate([wrench, us[j]])))[6:]

    trajectory = PlannedTrajectory(step, np.array(q_joints), v[:, 6:],
                                   [acceleration(k, k) for k in range(intervals)],
                                   [acceleration(k + 1, k) for k in range(intervals)], us)
    return trajectory, q_full, v
