r"""Closed-loop simulation of the FULL free-floating plant (:mod:`ffsr_pin.sim.plant`) under a sampled-data controller.

The controller is sampled once per control period ``dt`` and its torque held over the period
(zero-order hold), as on a digital controller; the plant is stepped ``substeps`` times per period
by its integrator (:class:`~ffsr_pin.sim.plant.FreeFloatingPlant`). The loop keeps references to the
states it does not mutate and derives momentum and centre of mass in one pass at the end
(:func:`~ffsr_pin.sim.record.assemble_result`, shared with :func:`ffsr_pin.sim.batch.simulate_batch`, as are the
guard, the divergence messages and the controller's sampling, :mod:`ffsr_pin.sim.core`, and the options,
:class:`~ffsr_pin.sim.options.SimOptions`). Events
(:mod:`ffsr_pin.sim.events`) split a run into phases; a free target is carried along. The plant's names
(:data:`INTEGRATORS`, :class:`FreeFloatingPlant`, :func:`step_coefficients`, the warnings) are
re-exported here for the callers that import them from this module.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..control.base import Controller
from ..control.task_space.paths import TaskTrajectory
from ..disturbances import Disturbance
from ..dynamics import configuration
from ..dynamics.backend import combined_joint_load
from ..dynamics.reduction import full_velocity
from ..dynamics.wrenches import FrameWrench, check_pulse_schedule
from ..exceptions import ConfigurationError, EventError, SimulationDiverged
from ..model.robot import SpaceRobot
from ..results import SimulationResult
from ..trajectories import Trajectory
from ..validation import as_vector
from .core import Guard, Law, running, target_divergence, torque_divergence
from .core import checked_timing as checked_timing  # re-exported: the callers that import them from this module
from .core import control_periods as control_periods
from .core import controller_failure as controller_failure
from .events import Event, Phases, check_events
from .options import DEFAULT_MAX_JOINT_VELOCITY, SimOptions, call_options
from .plant import COULOMB_SMOOTHING_VELOCITY as COULOMB_SMOOTHING_VELOCITY  # re-exported (module doc)
from .plant import INTEGRATORS as INTEGRATORS
from .plant import ButcherTableau as ButcherTableau
from .plant import FreeFloatingPlant as FreeFloatingPlant
from .plant import JointDynamicsWarning as JointDynamicsWarning
from .plant import WrenchEdgeWarning as WrenchEdgeWarning
from .plant import step_coefficients as step_coefficients
from .plant import torque_limits as plant_torque_limits
from .plant import urdf_joint_friction as urdf_joint_friction
from .record import RunLog
from .record import assemble_result as assemble_result
from .target import Target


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
    max_joint_velocity: float = DEFAULT_MAX_JOINT_VELOCITY,
    max_torque: float = np.inf,
    record_f: bool = False,
    progress: bool | None = None,
    callback: Callable[[int, float], None] | None = None,
    wrenches: Sequence[FrameWrench] = (),
    events: Sequence[Event] = (),
    target: Target | None = None,
    torque_limits: Any = None,
    options: SimOptions | None = None,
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
        callback, wrenches: see below and :class:`~ffsr_pin.sim.options.SimOptions` (every option of a run, which
            ``options`` gives at once).
        wrenches: external wrenches on frames of the robot (:mod:`ffsr_pin.dynamics.wrenches`: constant,
            pulse, sum of sines, a callable), applied by the plant at every integrator stage.
        events: the run's events (:mod:`ffsr_pin.sim.events`: payload change, capture, release, switch),
            armed in order; each fires at a control sample, before the controller is sampled. The
            plant is rebuilt for a new robot; the controller is never told.
        target: a free-floating :class:`~ffsr_pin.sim.target.Target` (torque-free until a
            :class:`~ffsr_pin.sim.events.Capture`). With a target, ``momentum`` and ``center_of_mass``
            are those of robot plus target and the result has ``target_pose`` ``(N, 7)`` and
            ``target_attached`` ``(N,)`` (1 while held).
        options: a :class:`~ffsr_pin.sim.options.SimOptions` instead of the option keywords (``integrator`` ...
            ``torque_limits``, ``wrenches``, ``callback``), which are then left at their defaults.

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
    options = call_options(options, {
        "integrator": integrator, "substeps": substeps, "joint_friction": joint_friction,
        "torque_limits": torque_limits, "max_joint_velocity": max_joint_velocity, "max_torque": max_torque,
        "record_f": record_f, "progress": progress, "wrenches": wrenches, "callback": callback})
    run = ClosedLoop(robot, controller, trajectory, t_final, dt, disturbance, options, events, target)
    check_pulse_schedule(options.wrenches, t_final)  # a pulse outside the run: refused; partly outside: warned
    result = run.run(*run.initial_state(q0, dq0, base_pose0, momentum0))
    if run.phases is not None:
        run.phases.warn_not_fired(result.meta)  # events that never fired: in the result and a ScheduleWarning
    return result


class ClosedLoop:
    """One run of :func:`simulate`: its checked set-up, its log and its loop (not a public API)."""

    def __init__(self, robot: SpaceRobot, controller: Controller, trajectory: Trajectory, t_final: float, dt: float,
                 disturbance: Disturbance | None, options: SimOptions, events: Sequence[Event],
                 target: Target | None) -> None:
        n = robot.n
        self.steps = checked_timing(n, controller, trajectory, t_final, dt, options.substeps)
        self.robot, self.controller, self.trajectory, self.options = robot, controller, trajectory, options
        self.t_final, self.dt, self.h, self.disturbance = t_final, dt, dt / options.substeps, disturbance
        self.limits = plant_torque_limits(robot, options.torque_limits)
        self.Lambda = getattr(controller, "Lambda", None) if options.record_f else None
        if options.record_f and self.Lambda is None:
            raise ConfigurationError("record_f needs a controller with a 'Lambda' attribute")
        events = check_events(events, robot, controller, trajectory, target, t_final)
        if target is not None and not isinstance(target, Target):
            raise ConfigurationError(f"target must be an ffsr_pin.sim.target.Target, got {type(target).__name__}")
        self.target = target
        self.plant = self.make_plant(robot)
        # Events or a target: the phases (events.Phases); without them the loop pays nothing for them.
        self.phases = None if not events and target is None else Phases(
            events, target, robot, self.plant, controller, trajectory, self.make_plant)
        if self.phases is not None:
            self.phases.prepare(step_coefficients(self.plant.tableau, self.h), self.h)
        self.law = Law(controller, robot)
        self.guard = Guard((n,), options.max_torque, options.max_joint_velocity, self.law.name,
                           limits=self.limits is not None)
        model = robot.model
        self.log = RunLog(1, self.steps + 1, model.nq, model.nv, n, coordinates=not self.plant.flat_joints,
                          commands=self.limits is not None, f=options.record_f, internals=controller.log_names)

    def make_plant(self, robot: SpaceRobot) -> FreeFloatingPlant:
        """The plant of ``robot`` (of the run or of a new phase) with the run's options, prepared for its step."""
        options = self.options
        plant = FreeFloatingPlant(robot, self.disturbance, options.integrator, joint_friction=options.joint_friction,
                                  wrenches=options.wrenches)
        plant.prepare(self.h)
        return plant

    def initial_state(self, q0: Any, dq0: Any, base_pose0: Any,
                      momentum0: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_full, v, coordinates)`` of the run's start (defaults: joints at zero and at rest, base at the origin,
        zero momentum). Raises ShapeError, ConfigurationError naming the argument."""
        n, model = self.robot.n, self.plant.model
        coords = np.zeros(n) if q0 is None else as_vector(q0, n, "q0")
        dq = np.zeros(n) if dq0 is None else as_vector(dq0, n, "dq0")
        q_full = configuration.full_configuration(model, coords, configuration.base_pose(base_pose0, "base_pose0"),
                                                  argument="q0")
        momentum = None if momentum0 is None else as_vector(momentum0, 6, "momentum0")
        return q_full, full_velocity(model, self.robot.data, q_full, dq, momentum), coords

    def run(self, q_full: np.ndarray, v: np.ndarray, coords: np.ndarray) -> SimulationResult:
        """The run from ``(q_full, v)`` (``coords``: its joint coordinates): its result, or the divergence that
        stopped it with ``partial`` filled in."""
        with running(self.controller, self.steps, self.options.progress) as bar:
            start = time.perf_counter()
            try:
                self.periods(q_full, v, coords, bar)
            except (SimulationDiverged, EventError) as error:  # the result up to the last good sample
                if error.partial is None:
                    error.partial = self.finish(time.perf_counter() - start)
                raise
        return self.finish(time.perf_counter() - start)

    def periods(self, q_full: np.ndarray, v: np.ndarray, coords: np.ndarray, bar: Any) -> None:
        """The control periods (the hot path: locals only; what the run does not use is one ``is None`` test)."""
        dt, h, steps, substeps = self.dt, self.h, self.steps, self.options.substeps
        vmax, callback, limits = self.options.max_joint_velocity, self.options.callback, self.limits
        low = -limits if limits is not None else np.zeros(0)
        log, phases, guard, law, trajectory = self.log, self.phases, self.guard, self.law, self.trajectory
        extras = phases is not None or self.Lambda is not None or bool(self.controller.log_names)
        plant, shape, every = self.plant, guard.shape, guard.every_period
        step, flat, command = plant.stepper.step, plant.flat_joints, None
        for k in range(steps + 1):
            t = k * dt
            if phases is not None and phases.check(k, t, dt, q_full, v, k):  # a new phase: plant, state, law
                q_full, v, plant, trajectory = phases.q_full, phases.v, phases.plant, phases.trajectory
                step, law = plant.stepper.step, Law(phases.controller, phases.robot)
            coords = q_full[7:] if flat else plant.joint_coordinates(q_full, near=coords)
            dq = v[6:]
            ref = trajectory.sample(t)
            tau = law(t, q_full, v, coords, dq, ref)
            if (every or k == steps or tau.shape != shape) and guard.torque_failures(t, tau):
                message, when, quantity = torque_divergence(t, tau)
                raise SimulationDiverged(message, time=when, quantity=quantity)
            if limits is not None:  # the actuator: the plant gets the saturated command
                command, tau = tau, np.minimum(np.maximum(tau, low), limits)
            log.record(k, q_full, v, tau, ref, coords, command)
            if extras:
                self.record_extras(k, q_full, coords, dq, ref, plant, law.controller)
            if k == steps:
                break
            if substeps == 1:
                q_full, v, healthy = step(t, q_full, v, tau, vmax)
            else:
                for sub in range(substeps):
                    q_full, v, healthy = step(t + sub * h, q_full, v, tau, vmax)
            if phases is not None:
                phases.step_target(t, h, substeps)
                if not phases.target_finite():
                    message, when, quantity = target_divergence(t + dt)
                    raise SimulationDiverged(message, time=when, quantity=quantity)
            if not healthy:  # the torque's divergence (its row dropped) or the state's
                (message, when, quantity), kept = guard.step_failure(t, dt, tau, q_full, v)
                log.recorded = k + kept
                raise SimulationDiverged(message, time=when, quantity=quantity)
            if bar is not None:
                bar.update(1)
            if callback is not None:
                callback(k, t)

    def record_extras(self, k: int, q_full: np.ndarray, coords: np.ndarray, dq: np.ndarray, ref: Any,
                      plant: FreeFloatingPlant, controller: Controller) -> None:
        """Row ``k`` of what only some runs log: the controller's internals, the TRUE ``f``, the target."""
        if controller.log_names:
            if type(controller).internals is Controller.internals and controller.batch_size is None:
                self.log.record_attributes(k, controller, controller.log_names)  # what internals() returns
            else:
                self.log.record_internals(k, controller.internals())
        if self.Lambda is not None:
            self.log.record_f(k, [plant.backend], coords, dq, ref, self.Lambda, (0,))
        if self.phases is not None:
            self.phases.record(q_full)

    def finish(self, wall: float) -> SimulationResult:
        """The result of the rows recorded so far (``wall``: the loop's wall time [s])."""
        rows, phases, trajectory = self.log.recorded, self.phases, self.trajectory
        ik_deviation = getattr(trajectory, "deviation", None) if isinstance(trajectory, TaskTrajectory) else None
        segments = [(0, self.plant)] if phases is None else phases.segments
        return assemble_result(
            self.robot, segments=segments, t=np.arange(rows) * self.dt, **self.log.columns(0, rows),
            meta={"dt": self.dt, "t_final": self.t_final, "integrator": self.options.integrator,
                  "substeps": self.options.substeps, "steps": rows, "wall_time": wall, "controller": self.law.name,
                  "controller_paths": self.law.paths(),  # e.g. the adaptive law's network: compiled or python
                  # the disturbance's path in the plant step: "native" (C++), "callback" (Python per stage), "none"
                  "joint_load": combined_joint_load([plant.stepper.joint_load for _, plant in segments]),
                  # a task-space reference: how far its IK stays from the path (control.task_space.paths)
                  **({"ik_deviation": ik_deviation} if ik_deviation is not None else {})},
            target=self.target, target_table=None if phases is None or self.target is None else
            np.array(phases.target_rows[:rows], dtype=float).reshape(rows, 17),
            events=None if phases is None else list(phases.records), external_wrenches=bool(self.options.wrenches),
            torque_limits=self.limits)
