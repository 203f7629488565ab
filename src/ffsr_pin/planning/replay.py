r"""Replay a plan on the FULL plant, and run the motions it is compared with.

Never trust the planner: :func:`replay` runs the plan's joint trajectory on
:func:`~ffsr_pin.sim.loop.simulate` (the full free-floating plant, its own integrator and
control period) with a controller -- by default the planned torques alone, open loop -- and
returns an ordinary :class:`~ffsr_pin.results.SimulationResult` with the goal frame's path
(``ee_position``) and the plan on the same time grid (``q_plan``, ``dq_plan``, ``tau_plan``).
:func:`plan_figures_of_merit` measures it: goal error, base rotation, torques against the
limits, momentum drift, and how far the plant's motion is from the plan's own prediction.

The comparisons (same robot, start, duration, control period):

* :func:`joint_space_baseline` -- the plain rest-to-rest joint-space quintic to the plan's final
  configuration (the motion a planner is meant to beat), with the torque of that motion
  (:func:`inverse_dynamics_torque`) as its feed-forward;
* :func:`reaction_null_space_baseline` -- the ``reaction_null_space`` controller moving the frame
  along a straight line to the goal with the base attitude as a strict secondary task.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ..control.base import Controller
from ..control.task_space.metrics import base_rotation_angle
from ..control.task_space.paths import LinePath, TaskTrajectory
from ..control.task_space.reaction_null_space import ReactionNullSpaceController
from ..dynamics.wrenches import EDGE_TOLERANCE, FrameWrench
from ..exceptions import ConfigurationError, InvalidRobotError, ShapeError
from ..model.robot import SpaceRobot
from ..results import SimulationResult
from ..sim.loop import simulate
from ..trajectories import QuinticPointToPoint, Reference, Trajectory
from .problem import Plan

#: Registered controllers that are pure feedback: the plan's torques are added to them as feed-forward.
#: Every other controller computes its own model term, which the planned torque would count twice.
FEEDFORWARD_CONTROLLERS = ("pd",)

#: Torque ratio ``|tau| / limit`` the replay may reach and still be "within limits" (rounding only).
LIMIT_SLACK = 1.0 + 1e-9


class WithFeedforward(Controller):
    r""":math:`\tau = \tau_{ff}(t) + \tau_{inner}(t, q, \dot q, r)`: a feed-forward torque plus a controller.

    Args:
        feedforward: ``tau_ff(t) -> (n,)`` [N m].
        inner: the feedback controller, or ``None`` (the feed-forward alone: open loop).
        n: joints (needed without ``inner``).

    Logs ``tau_ff`` (and the inner controller's internals).
    """

    def __init__(self, feedforward: Callable[[float], np.ndarray], inner: Controller | None = None, *,
                 n: int | None = None) -> None:
        size = inner.n if inner is not None else n
        if size is None:
            raise ConfigurationError("WithFeedforward needs an inner controller or n")
        super().__init__(size, dt=None if inner is None else inner.dt)
        self.feedforward, self.inner = feedforward, inner
        self.name = "feedforward" if inner is None else f"{inner.name}+feedforward"
        self.log_names = ("tau_ff",) + (() if inner is None else tuple(inner.log_names))  # type: ignore[misc]
        self.tau_ff = np.zeros(size)

    def reset(self) -> None:
        self.tau_ff = np.zeros(self.n)
        if self.inner is not None:
            self.inner.reset()

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        self.tau_ff = np.asarray(self.feedforward(t), dtype=float)
        if self.inner is None:
            return self.tau_ff.copy()
        return self.tau_ff + self.inner.compute(t, q, dq, ref)

    def internals(self) -> dict[str, np.ndarray]:
        values = {"tau_ff": self.tau_ff.copy()}
        if self.inner is not None:
            values.update(self.inner.internals())
        return values


class HeldWrench(FrameWrench):
    r"""A wrench held constant over each interval of a grid: ``values[k]`` ``(6,)`` [N, N m] for
    :math:`t_k \le t < t_{k+1}`, zero outside ``[t_0, t_N)``; at a knot, the value of the side ``side`` (the
    plant passes its step's interior), so knots on the plant's step grid are integrated without an edge error.
    """

    kind = "held"

    def __init__(self, frame: str, knots: np.ndarray, values: np.ndarray, frame_of_expression: str = "local") -> None:
        super().__init__(frame, frame_of_expression)
        self.knots, self.values = np.asarray(knots, dtype=float), np.asarray(values, dtype=float)
        if self.values.shape != (len(self.knots) - 1, 6):
            raise ShapeError("held wrench values", (len(self.knots) - 1, 6), self.values.shape)
        self._zero = np.zeros(6)

    def value(self, t: float, q_full: np.ndarray, v: np.ndarray, side: float = 1.0) -> np.ndarray:
        probe = t + (EDGE_TOLERANCE if side > 0 else -EDGE_TOLERANCE) * max(1.0, abs(t))
        k = int(np.searchsorted(self.knots, probe, side="right")) - 1
        return self.values[k] if 0 <= k < len(self.values) else self._zero

    def edges(self) -> tuple[float, ...]:
        return tuple(float(t) for t in self.knots)


def base_body_frame(robot: SpaceRobot) -> str:
    """The name of the frame at the free flyer (joint 1) with the identity placement: where Pinocchio's free-flyer
    generalized force acts (a wrench in it, LOCAL, is the base components of Crocoddyl's full actuation).

    Raises:
        InvalidRobotError: the model has no such frame.
    """
    for frame in robot.model.frames:
        if frame.parentJoint == 1 and frame.placement.isIdentity() and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    raise InvalidRobotError("no body frame on the free flyer (joint 1) with the identity placement: nowhere to "
                            "apply the base thrusters' wrench", source=robot.source)


def thruster_wrench(plan: Plan) -> HeldWrench | None:
    """The plan's base thrusters as a wrench for the plant (:class:`HeldWrench` on :func:`base_body_frame`, LOCAL),
    ``None`` for a plan without thrusters."""
    if plan.base_wrench is None:
        return None
    return HeldWrench(base_body_frame(plan.robot), plan.t, plan.base_wrench, "local")


def inverse_dynamics_torque(robot: SpaceRobot, trajectory: Trajectory) -> Callable[[float], np.ndarray]:
    r"""``t -> tau`` [N m]: the torque that moves the joints along ``trajectory`` at zero momentum,
    :math:`M^*(q_d)\ddot q_d + C^*(q_d, \dot q_d)\dot q_d` (the robot's reduced dynamics)."""

    def torque(t: float) -> np.ndarray:
        ref = trajectory.sample(t)
        M, C = robot.generalized_inertia_and_coriolis(ref.q, ref.dq)
        return np.asarray(M @ ref.ddq + C @ ref.dq)

    return torque


def frame_positions(robot: SpaceRobot, result: SimulationResult, frame: str) -> np.ndarray:
    """World positions ``(N, 3)`` [m] of ``frame`` along a result (from its base pose and joint coordinates)."""
    frame_id = robot.frame_id(frame)
    data = robot.model.createData()
    rows = []
    for position, quaternion, q in zip(result["base_position"], result["base_quaternion"], result["q"], strict=True):
        pin.framesForwardKinematics(robot.model, data, robot.full_configuration(q, np.concatenate([position,
                                                                                                  quaternion])))
        rows.append(data.oMf[frame_id].translation.copy())
    return np.array(rows)


def _horizon(plan: Plan, t_final: float | None) -> float:
    horizon = plan.duration if t_final is None else float(t_final)
    if horizon < plan.duration - 1e-12:
        raise ConfigurationError(f"the replay ({horizon:g} s) is shorter than the plan ({plan.duration:g} s)")
    return horizon


def _check_grid(plan: Plan, dt: float) -> None:
    ratio = plan.step / dt
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ConfigurationError(f"the plan's step {plan.step:g} s is not a whole number of control periods "
                                 f"{dt:g} s: the planned torques would not switch on the plant's samples")


def replay(plan: Plan, controller: Controller | None = None, *, feedforward: bool = True, dt: float = 1e-3,
           t_final: float | None = None, **options: Any) -> SimulationResult:
    """Run ``plan`` on the full plant of ``plan.robot`` (:func:`~ffsr_pin.sim.loop.simulate`).

    Args:
        plan: a solved plan (its start: ``plan.q_full[0]``, at rest).
        controller: tracks ``plan.trajectory``; ``None``: the planned torques alone (open loop).
        feedforward: add the planned torques to ``controller`` (for a pure-feedback law, see
            :data:`FEEDFORWARD_CONTROLLERS`).
        dt: control period [s]; the plan's step must be a whole number of them.
        t_final: duration of the run [s] (default the plan's; longer: the reference then holds the end).
        options: more keywords of :func:`~ffsr_pin.sim.loop.simulate` (integrator, substeps, ...).

    Returns:
        The result, with ``ee_position`` (the goal frame, world [m]), ``q_plan``, ``dq_plan``, ``tau_plan``
        (the plan on the result's time grid; with thrusters ``thrust_plan`` ``(T, 6)``, the base wrench, LOCAL,
        applied on the plant from each sample on), and ``meta["plan"]`` (:meth:`Plan.summary`),
        ``meta["feedforward"]``.
    """
    _check_grid(plan, dt)
    trajectory = plan.trajectory
    if controller is None:
        runner: Controller = WithFeedforward(trajectory.torque, n=trajectory.n)
    elif feedforward:
        runner = WithFeedforward(trajectory.torque, controller)
    else:
        runner = controller
    thrust = thruster_wrench(plan)
    if thrust is not None:  # the planned base wrench acts on the plant, beside any wrench given
        options["wrenches"] = [*(options.get("wrenches") or []), thrust]
    result = simulate(plan.robot, runner, trajectory, t_final=_horizon(plan, t_final), dt=dt,
                      q0=trajectory.q[0], dq0=trajectory.dq[0], base_pose0=plan.q_full[0, :7], **options)
    return with_plan(plan, result, feedforward=controller is None or feedforward)


def with_plan(plan: Plan, result: SimulationResult, *, feedforward: bool) -> SimulationResult:
    """``result`` (a run along ``plan.trajectory``) with the arrays and meta :func:`replay` adds (in place)."""
    trajectory = plan.trajectory
    samples = [trajectory.sample(float(t)) for t in result["t"]]
    result.arrays["ee_position"] = frame_positions(plan.robot, result, plan.frame)
    result.arrays["q_plan"] = np.array([s.q for s in samples])
    result.arrays["dq_plan"] = np.array([s.dq for s in samples])
    result.arrays["tau_plan"] = np.array([trajectory.torque(float(t)) for t in result["t"]])
    thrust = thruster_wrench(plan)
    if thrust is not None:  # the base wrench held from each sample on (LOCAL, base frame)
        result.arrays["thrust_plan"] = np.array([thrust.value(float(t), plan.q_full[0], plan.v[0])
                                                 for t in result["t"]])
    result.meta["plan"] = plan.summary()
    result.meta["feedforward"] = feedforward
    return result


def joint_space_baseline(plan: Plan, controller: Controller | None = None, *, feedforward: bool = True,
                         dt: float = 1e-3, t_final: float | None = None, **options: Any) -> SimulationResult:
    """The joint-space quintic from the plan's start to its final configuration over the same duration, on the
    full plant, with its inverse-dynamics torque as feed-forward (alone when ``controller`` is ``None``);
    the same arrays as :func:`replay` besides the plan's."""
    trajectory = plan.trajectory
    quintic = QuinticPointToPoint(trajectory.q[0], trajectory.q[-1], plan.duration)
    torque = inverse_dynamics_torque(plan.robot, quintic)
    runner: Controller
    if controller is None:
        runner = WithFeedforward(torque, n=trajectory.n)
    else:
        runner = WithFeedforward(torque, controller) if feedforward else controller
    result = simulate(plan.robot, runner, quintic, t_final=_horizon(plan, t_final), dt=dt, q0=trajectory.q[0],
                      base_pose0=plan.q_full[0, :7], **options)
    result.arrays["ee_position"] = frame_positions(plan.robot, result, plan.frame)
    return result


def reaction_null_space_baseline(plan: Plan, *, dt: float = 1e-3, t_final: float | None = None,
                                 **options: Any) -> SimulationResult:
    """The ``reaction_null_space`` controller (its default gains, strict attitude priority) moving the plan's
    frame along a straight line from its start to the goal position over the plan's duration (quintic timing);
    position only. ``ee_position`` and ``ee_position_ref`` are in the result, as in any task-space run."""
    robot, trajectory = plan.robot, plan.trajectory
    start = plan.frame_position[0]
    horizon = _horizon(plan, t_final)
    path = TaskTrajectory(robot, plan.frame, LinePath(start, plan.goal_position, plan.duration), None,
                          trajectory.q[0], t_final=horizon, base_pose0=plan.q_full[0, :7])
    controller = ReactionNullSpaceController(robot.n, plan.frame, dt=dt)
    return simulate(robot, controller, path, t_final=horizon, dt=dt, q0=trajectory.q[0],
                    base_pose0=plan.q_full[0, :7], **options)


def plan_figures_of_merit(plan: Plan, replayed: SimulationResult,
                          baselines: Sequence[tuple[str, SimulationResult]] = ()) -> dict[str, Any]:
    """The floors of ``docs/planning.md`` measured on a replay (and the baselines' base rotation).

    Returns:
        ``goal_error`` [m] (replayed frame at ``T`` to the goal), ``goal_error_end`` [m] (at the end of the run),
        ``base_rotation_max`` [rad] (replayed, whole run), ``base_rotation_planned`` [rad],
        ``torque_ratio_max`` (largest ``|tau_i| / limit_i`` of the replay), ``within_torque_limits``,
        ``momentum_drift`` (the plant's relative drift, ``meta["momentum_drift"]`` of the run; ``None`` with
        thrusters, whose impulse changes it),
        ``plan_vs_replay_attitude`` [rad] and ``plan_vs_replay_frame`` [m] (largest difference at the knots),
        and per baseline ``NAME_base_rotation_max`` [rad] and ``rotation_ratio_NAME`` (replayed / baseline).
    """
    t = replayed["t"]
    knots = np.searchsorted(t, plan.t - 1e-9)
    if np.any(knots >= len(t)) or not np.allclose(t[knots], plan.t, atol=1e-9):
        raise ConfigurationError("the replay does not sample every knot of the plan")
    at_end = knots[-1]
    rotation = base_rotation_angle(replayed)
    attitude = []
    for k, index in enumerate(knots):
        planned = pin.Quaternion(plan.base_quaternion[k]).toRotationMatrix()
        plant = pin.Quaternion(replayed["base_quaternion"][index]).toRotationMatrix()
        attitude.append(np.linalg.norm(pin.log3(planned.T @ plant)))
    ratio = np.abs(replayed["tau"]) / plan.torque_limits
    drift = replayed.meta.get("momentum_drift")
    out: dict[str, Any] = {
        "goal_error": float(np.linalg.norm(replayed["ee_position"][at_end] - plan.goal_position)),
        "goal_error_end": float(np.linalg.norm(replayed["ee_position"][-1] - plan.goal_position)),
        "base_rotation_max": float(rotation.max()),
        "base_rotation_planned": float(plan.base_rotation.max()),
        "torque_ratio_max": float(ratio.max()),
        "within_torque_limits": bool(ratio.max() <= LIMIT_SLACK),
        # None when external wrenches act (thrusters): the plant's momentum is then not conserved (simulate's meta)
        "momentum_drift": None if drift is None else float(drift),
        "plan_vs_replay_attitude": float(max(attitude)),
        "plan_vs_replay_frame": float(np.linalg.norm(replayed["ee_position"][knots] - plan.frame_position,
                                                     axis=1).max()),
    }
    for name, baseline in baselines:
        peak = float(base_rotation_angle(baseline).max())
        out[f"{name}_base_rotation_max"] = peak
        out[f"rotation_ratio_{name}"] = out["base_rotation_max"] / peak if peak > 0 else float("inf")
        if "ee_position" in baseline:
            out[f"{name}_goal_error"] = float(np.linalg.norm(baseline["ee_position"][-1] - plan.goal_position))
    return out


def capture_figures_of_merit(plan: Plan, replayed: SimulationResult) -> dict[str, Any] | None:
    r"""The capture of a replay with a ``capture`` event (``None`` without one): how well the plan met the target.

    At the capture's row ``k`` (the configuration is continuous through the impact; the velocity before it is
    the record's ``velocity_before``) the grasp frame's world velocity :math:`\dot p_f` (Pinocchio,
    ``LOCAL_WORLD_ALIGNED``, of the robot before the capture) is compared with the target's grasp-point velocity
    :math:`R_t (v_t + \omega_t \times g)` from the record's ``target_pose`` and ``target_twist``.

    Returns:
        ``time`` [s], ``frame``, ``relative_velocity`` [m/s] :math:`|\dot p_f - \dot p_g|`, ``target_velocity``
        [m/s] :math:`|\dot p_g|`, ``relative_velocity_ratio`` (their ratio), ``contact_distance`` [m] (frame origin
        to grasp point), ``grasp_impulse`` ``(6,)`` [N s, N m s] (on the robot at the grasp, LOCAL),
        ``impulse_linear`` [N s] (its linear part's norm), ``energy_lost`` [J], ``momentum_before`` and
        ``momentum_after`` ``(6,)`` (world, robot plus target), ``momentum_error`` (relative, from the record)
        and ``momentum_drift_run`` [N s, N m s] (largest change of the run's ``momentum`` from its first row:
        robot plus target, through the capture).
    """
    records = [r for r in replayed.events if r["kind"] == "capture"]
    if not records:
        return None
    record = records[0]
    details, time = record["details"], float(record["time"])
    row = int(np.searchsorted(replayed["t"], time - 1e-9))
    robot = plan.robot
    q_full = robot.full_configuration(replayed["q"][row], np.concatenate([replayed["base_position"][row],
                                                                          replayed["base_quaternion"][row]]))
    frame_id = robot.frame_id(details["frame"])
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q_full, np.array(details["velocity_before"]))
    placement = pin.updateFramePlacement(robot.model, data, frame_id)
    hand = pin.getFrameVelocity(robot.model, data, frame_id, pin.LOCAL_WORLD_ALIGNED).linear
    grasp = np.array(replayed.meta["target"]["grasp_point"], dtype=float)
    oMt = pin.XYZQUATToSE3(np.array(details["target_pose"]))
    twist = np.array(details["target_twist"])
    target_velocity = oMt.rotation @ (twist[:3] + np.cross(twist[3:], grasp))
    relative = float(np.linalg.norm(hand - target_velocity))
    speed = float(np.linalg.norm(target_velocity))
    momentum = replayed["momentum"]
    return {
        "time": time, "frame": details["frame"], "relative_velocity": relative, "target_velocity": speed,
        "relative_velocity_ratio": relative / speed if speed > 0 else float("inf"),
        "contact_distance": float(np.linalg.norm(placement.translation - oMt.act(grasp))),
        "grasp_impulse": list(details["grasp_impulse"]),
        "impulse_linear": float(np.linalg.norm(details["grasp_impulse"][:3])),
        "energy_lost": float(details["energy_lost"]),
        "momentum_before": list(details["momentum_before"]), "momentum_after": list(details["momentum_after"]),
        "momentum_error": float(details["momentum_error"]),
        "momentum_drift_run": float(np.abs(momentum - momentum[0]).max()),
    }
