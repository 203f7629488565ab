r"""Closed-loop simulation of the FULL free-floating plant (:mod:`ffsr_pin.sim.plant`) under a sampled-data controller.

The controller is sampled once per control period ``dt`` and its torque held over the period
(zero-order hold), as on a digital controller; the plant is stepped ``substeps`` times per period
by its integrator (:class:`~ffsr_pin.sim.plant.FreeFloatingPlant`). The loop keeps references to the
states it does not mutate and derives momentum and centre of mass in one pass at the end
(:func:`assemble_result`, shared with :func:`ffsr_pin.sim.batch.simulate_batch`). Events
(:mod:`ffsr_pin.sim.events`) split a run into phases; a free target is carried along. The plant's names
(:data:`INTEGRATORS`, :class:`FreeFloatingPlant`, :func:`step_coefficients`, the warnings) are
re-exported here for the callers that import them from this module.
"""

from __future__ import annotations

import math
import os
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..analysis.metrics import momentum_drift
from ..control.base import Controller, tracking_errors
from ..control.task_space.observation import ObservingController, observe
from ..control.task_space.paths import TaskTrajectory
from ..disturbances import Disturbance
from ..dynamics import configuration
from ..dynamics.reduction import full_velocity
from ..dynamics.wrenches import FrameWrench, check_pulse_schedule
from ..exceptions import ConfigurationError, ControllerError, EventError, ShapeError, SimulationDiverged
from ..model.description import describe_robot
from ..model.robot import SpaceRobot
from ..results import SimulationResult
from ..trajectories import Trajectory, guarded
from ..validation import as_vector
from .events import Event, Phases, check_events
from .plant import COULOMB_SMOOTHING_VELOCITY as COULOMB_SMOOTHING_VELOCITY  # re-exported (module doc)
from .plant import INTEGRATORS as INTEGRATORS
from .plant import ButcherTableau as ButcherTableau
from .plant import FreeFloatingPlant as FreeFloatingPlant
from .plant import JointDynamicsWarning as JointDynamicsWarning
from .plant import WrenchEdgeWarning as WrenchEdgeWarning
from .plant import _warn_once
from .plant import step_coefficients as step_coefficients
from .plant import torque_limits as plant_torque_limits
from .plant import urdf_joint_friction as urdf_joint_friction
from .target import Target
from .threads import single_threaded


def _warn_limit_violations(robot: SpaceRobot, t: np.ndarray, q: np.ndarray, dq: np.ndarray,
                           tau: np.ndarray) -> None:
    """Warn (once per robot and message) when a run leaves the URDF's position, velocity or effort limits.

    The plant enforces no position or velocity limit (a free-floating manipulator in a study, not a joint
    driver) and no effort limit unless ``simulate(torque_limits=...)`` asks; a run that stays inside them
    needs no word, one that leaves them is told which joint, which limit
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
        hint = "; torque_limits='urdf' saturates the torques at the effort limits" if any(
            "effort" in x for x in left) else ""
        _warn_once(robot, f"the run left the URDF joint limits, which the simulation does not enforce: "
                          f"{', '.join(left)}{hint}")


def controller_failure(controller: str, t: float, error: Exception, partial: Any) -> ControllerError:
    """The :class:`~ffsr_pin.exceptions.ControllerError` of ``error``, raised by controller ``controller`` at the
    control sample ``t`` [s] (:func:`simulate`, :func:`ffsr_pin.sim.batch.simulate_batch`): its message names the
    controller, the time, the exception and the line that raised it; ``partial`` is the result so far."""
    frames = traceback.extract_tb(error.__traceback__)[1:]  # [0] is the loop's own frame; [1] the controller's
    where = f" ({os.path.basename(frames[0].filename)}:{frames[0].lineno}, in {frames[0].name})" if frames else ""
    reason = " ".join(str(error).split()) or "(no message)"
    if isinstance(error, ValueError) and "read-only" in reason:
        reason += " (the reference's arrays are read-only: copy one to edit it, e.g. ref.q.copy())"
    return ControllerError(f"controller {controller!r} raised {type(error).__name__} at t = {t:.6g} s{where}: "
                           f"{reason}; the result up to then is in error.partial", controller=controller, time=t,
                           error=error, partial=partial)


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


def checked_timing(n: int, controller: Controller, trajectory: Trajectory, t_final: Any, dt: Any,
                   substeps: Any) -> int:
    """The number of control periods of a run of ``n`` joints, after refusing a controller or trajectory of
    another size, bad timing (:func:`control_periods`), a controller built for another ``dt`` or a bad
    ``substeps`` (the checks of :func:`simulate` and :func:`ffsr_pin.sim.batch.simulate_batch`).

    Raises:
        ShapeError, ConfigurationError: naming the argument.
    """
    if trajectory.n != n:
        raise ShapeError("trajectory", (n,), (trajectory.n,))
    if controller.n != n:
        raise ShapeError("controller", (n,), (controller.n,))
    steps = control_periods(t_final, dt)
    if controller.dt is not None and abs(controller.dt - dt) > 1e-12 * dt:
        raise ConfigurationError(f"controller was built for dt={controller.dt}, simulation uses dt={dt}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ConfigurationError(f"substeps must be an integer >= 1, got {substeps!r}")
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
                    events: list[dict[str, Any]] | None = None, external_wrenches: bool = False,
                    tau_command: np.ndarray | None = None, torque_limits: np.ndarray | None = None
                    ) -> SimulationResult:
    """The :class:`~ffsr_pin.results.SimulationResult` of one run from its logged tables (the one place that
    derives the momentum, centre of mass and drift; :func:`simulate` and :func:`ffsr_pin.sim.batch.simulate_batch`).

    Args:
        robot: the TRUE plant at the start of the run.
        segments: ``(first row, plant)`` per phase of the run (one: ``[(0, plant)]``); each phase's momentum
            log is one call of its plant's backend.
        t: ``(T,)`` [s]; ``q_table`` ``(T, nq)``, ``v_table`` ``(T, nv)``: the plant's states;
        tau: ``(T, n)`` [N m]; ``coordinates``: joint coordinates ``(T, n)`` (continuous angles unwrapped);
        reference: ``(T, 3, n)``: ``q_ref, dq_ref, ddq_ref``; logged: the controller's internals ``(T, ...)``;
        f: the recorded true ``f`` ``(T, n)`` or ``None``; meta: the run's options (``dt``, ``t_final``, ...).
        target, target_table: a free target and its ``(T, 17)`` log (:class:`ffsr_pin.sim.events.Phases`): pose,
            momentum at the world origin, centre of mass, attached flag; momentum and centre of mass are then
            those of robot plus target.
        events: the run's event records.
        external_wrenches: wrenches acted on the robot: its momentum is not conserved, so there is no
            drift figure (``momentum_drift`` and ``momentum_drift_abs`` are ``None``; the impulse-momentum
            theorem is the check then, ``tests/test_wrenches.py``).
        tau_command, torque_limits: with actuator limits, the controller's commands ``(T, n)`` [N m] (``tau`` is
            then the applied, saturated torque) and the limits ``(n,)``: the result gets the arrays
            ``tau_command`` and ``saturated`` ``(T, n)`` (1 where the command reached its limit: the actuator is
            saturated, whether the plant or the law clipped it) and
            ``meta["saturated_fraction"]`` ``(n,)`` (its mean per joint) and ``meta["torque_limits"]``.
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
    meta = dict(meta)
    if tau_command is not None and torque_limits is not None:
        saturated = (np.abs(tau_command) >= torque_limits).astype(float)  # the command reached the limit
        arrays.update(tau_command=np.ascontiguousarray(tau_command), saturated=saturated)
        fraction = saturated.mean(axis=0) if rows else np.zeros(len(torque_limits))
        meta.update(torque_limits=[float(x) for x in torque_limits], saturated_fraction=[float(x) for x in fraction])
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
    torque_limits: Any = None,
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
            position and velocity limits are never enforced: a run that leaves one is warned
            about once; torques are limited only by ``torque_limits``.
        max_joint_velocity: divergence bound on ``|dq|`` [rad/s].
        max_torque: divergence bound on ``|tau|`` [N m].
        record_f: also record the TRUE :math:`f = M^*\ddot q_r + C^*\dot q_r`
            (needs ``controller.Lambda``) as array ``f``.
        progress: a progress bar (default: on for long runs on a terminal).
        callback: called as ``callback(k, t)`` after each control period.
        torque_limits: actuator limits: ``None`` (none), ``"urdf"`` (the TRUE robot's URDF effort limits) or
            ``(n,)`` [N m] (:func:`~ffsr_pin.sim.plant.torque_limits`). The plant then applies
            :math:`\mathrm{clip}(\tau_c, -\bar\tau, \bar\tau)` of each command :math:`\tau_c` (the limits of the
            start, through every event); ``tau`` is the applied torque and the result also has ``tau_command``,
            ``saturated`` ``(N, n)`` and ``meta["saturated_fraction"]`` (:func:`assemble_result`). The
            divergence guard ``max_torque`` reads the command.
        wrenches: external wrenches on frames of the robot (:mod:`ffsr_pin.dynamics.wrenches`: constant,
            pulse, sum of sines, a callable), applied by the plant at every integrator stage.
        events: the run's events (:mod:`ffsr_pin.sim.events`: payload change, capture, release, switch),
            armed in order; each fires at a control sample, before the controller is sampled. The
            plant is rebuilt for a new robot; the controller is never told.
        target: a free-floating :class:`~ffsr_pin.sim.target.Target` (torque-free until a
            :class:`~ffsr_pin.sim.events.Capture`). With a target, ``momentum`` and ``center_of_mass``
            are those of robot plus target and the result has ``target_pose`` ``(N, 7)`` and
            ``target_attached`` ``(N,)`` (1 while held).

    Returns:
        A :class:`~ffsr_pin.results.SimulationResult`.

    The controller is handed copies of the state, a fresh observation (an observing controller) and the
    reference read-only (the library's trajectories) or as a copy: one that edits its arguments in place
    changes neither the plant, the trajectory nor the record.

    Raises:
        SimulationDiverged: a non-finite or out-of-bound state or torque, or a non-finite state of the
            target (``quantity`` ``"target"``); ``error.partial`` holds the result up to the last good sample.
        ControllerError: the controller raised (a :class:`SimulationDiverged` naming the controller, the
            time and the exception, which is ``error.error`` and the ``__cause__``; ``error.partial`` as above).
        ConfigurationError: a bad ``t_final``, ``dt``, ``substeps``, integrator or other option (named),
            or an event that cannot run (named ``events[i]``).
        ShapeError: inconsistent dimensions, or a controller that returns other than ``n`` torques
            (raised at the first such period, naming the controller).
    """
    n = robot.n
    steps = checked_timing(n, controller, trajectory, t_final, dt, substeps)
    limits = plant_torque_limits(robot, torque_limits)
    low_limits = -limits if limits is not None else limits
    Lambda = getattr(controller, "Lambda", None) if record_f else None
    if record_f and Lambda is None:
        raise ConfigurationError("record_f needs a controller with a 'Lambda' attribute")

    controller_name = getattr(controller, "name", type(controller).__name__)
    ik_deviation = getattr(trajectory, "deviation", None) if isinstance(trajectory, TaskTrajectory) else None
    events = check_events(events, robot, controller, trajectory, target, t_final)
    check_pulse_schedule(wrenches, t_final)  # a pulse outside the run: refused; partly outside: warned
    if target is not None and not isinstance(target, Target):
        raise ConfigurationError(f"target must be an ffsr_pin.sim.target.Target, got {type(target).__name__}")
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
    commands: list[np.ndarray] = []  # with limits: the controller's commands (states hold the applied torques)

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
                  "wall_time": wall, "controller": controller_name,
                  # a task-space reference: how far its IK stays from the path (control.task_space.paths)
                  **({"ik_deviation": ik_deviation} if ik_deviation is not None else {})},
            target=target, target_table=None if phases is None or target is None else
            np.array(phases.target_rows, dtype=float).reshape(rows, 17),
            events=None if phases is None else list(phases.records), external_wrenches=bool(wrenches),
            tau_command=None if limits is None else np.array(commands, dtype=float).reshape(rows, n),
            torque_limits=limits)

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
    pools = single_threaded()  # small arrays: a BLAS thread pool only fights other processes (threads.py)
    start = time.perf_counter()
    try:
        for k in range(steps + 1):
            t = k * dt
            try:
                fired = phases is not None and phases.check(k, t, dt, q_full, v, len(states))
            except EventError as error:  # an event that cannot do its job stops the run: the result so far
                error.partial = finish(k, time.perf_counter() - start)
                raise
            if fired and phases is not None:
                # a new phase: the plant of the new robot, the state after the event, a switched law
                q_full, v, plant = phases.q_full, phases.v, phases.plant
                plant_step, controller, trajectory = plant.stepper.step, phases.controller, phases.trajectory
                true_robot = phases.robot
                observing = controller if isinstance(controller, ObservingController) else None
            coords = q_full[7:] if flat else plant.joint_coordinates(q_full, near=coords)
            dq = v[6:]
            ref = trajectory.sample(t)
            # The controller gets its own copies of the state, the observation is one, the reference is read-only
            # or a copy (trajectories.guarded): editing them in place moves neither plant, trajectory nor record.
            if observing is not None:  # (its errors are the library's: outside the guard of the user's code)
                obs = observe(true_robot, q_full, v, observing.observes.frames, t=t, q=coords)
            try:
                if observing is None:
                    tau = np.asarray(controller.compute(t, coords.copy(), dq.copy(), guarded(ref)), dtype=float)
                else:
                    tau = np.asarray(observing.compute_observed(t, obs, guarded(ref)), dtype=float)
            except Exception as error:  # noqa: BLE001 - user code: stop with what was simulated, say who and when
                raise controller_failure(controller_name, t, error, finish(k, time.perf_counter() - start)) from error
            if tau.shape != (n,) or not (math.isfinite(tau_sq := tau @ tau) and tau_sq <= torque_bound_sq):
                if tau.shape != (n,):  # a programming error of the controller, not a divergence
                    raise ShapeError(f"tau returned by controller {controller_name}.compute at t = {t:.6g} s",
                                     (n,), tau.shape)
                if not np.isfinite(tau).all() or np.abs(tau).max() > max_torque:
                    raise SimulationDiverged(
                        f"controller torque diverged at t = {t:.6g} s (tau = {tau})", time=t, quantity="tau",
                        partial=finish(k, time.perf_counter() - start))
            if limits is not None:  # the actuator: the plant gets the saturated command
                commands.append(tau.copy())
                tau = np.minimum(np.maximum(tau, low_limits), limits)  # type: ignore[arg-type]
            record(t, coords, dq, ref, tau)
            if k == steps:
                break
            for sub in range(substeps):
                q_full, v, healthy = plant_step(t + sub * h, q_full, v, tau, max_joint_velocity)
            if phases is not None:
                phases.step_target(t, h, substeps)
                if not phases.target_finite():
                    raise SimulationDiverged(f"the target's state became non-finite at t = {t + dt:.6g} s",
                                             time=t + dt, quantity="target",
                                             partial=finish(k + 1, time.perf_counter() - start))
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
        pools.restore_original_limits()
        if bar is not None:
            bar.close()
    result = finish(steps + 1, time.perf_counter() - start)
    if phases is not None:
        phases.warn_not_fired(result.meta)  # events that never fired: in the result and a ScheduleWarning
    return result
