r"""Many closed-loop runs stepped as one array computation (a Monte-Carlo campaign's inner loop).

:func:`simulate_batch` advances ``B`` runs of one robot family together, one control period at a
time: each run has its own TRUE plant (a perturbed model of the same topology), initial state,
disturbance and controller state; they share the trajectory, the control period and the law. Per
period the reference is sampled once, the law is evaluated once over ``(B, n)`` arrays (a
controller's :meth:`~ffsr_pin.control.base.Controller.batched` copy: the same code as one run),
and the plants are stepped in one call (the backend's
:meth:`~ffsr_pin.dynamics.backend.DynamicsBackend.batch_stepper`: a C++ loop over the runs with the
joint load evaluated once per stage for the batch, or each run's own Python step).
Everything is logged into preallocated ``(B, T, ...)`` tables.

Run ``b`` computes what :func:`ffsr_pin.sim.loop.simulate` computes for it alone, to rounding (the
same plant scheme, :func:`~ffsr_pin.sim.loop.step_coefficients`, the same law, the same result
assembly, :func:`~ffsr_pin.sim.record.assemble_result`; the guard and the divergence messages of
:mod:`ffsr_pin.sim.core`). A run that diverges stops alone: it is
returned as a :class:`~ffsr_pin.exceptions.SimulationDiverged` with its time, reason and partial
result, and the others go on.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..control.base import Controller
from ..disturbances import Disturbance, stacked_load
from ..dynamics import configuration
from ..dynamics.reduction import full_velocity
from ..exceptions import ConfigurationError, ControllerError, ShapeError, SimulationDiverged
from ..model.robot import SpaceRobot
from ..results import SimulationResult
from ..trajectories import Trajectory
from ..validation import as_vector
from .core import Divergence, Guard, Law, checked_timing, running, torque_divergence
from .options import DEFAULT_MAX_JOINT_VELOCITY, SimOptions, call_options
from .plant import FreeFloatingPlant, step_coefficients
from .plant import torque_limits as plant_torque_limits
from .record import RunLog, assemble_result

#: What one run of a batch ends as: its result, or its divergence (``error.partial`` holds the result so far).
RunOutcome = SimulationResult | SimulationDiverged


def _rows(value: Any, runs: int, n: int, name: str) -> np.ndarray:
    """``(runs, n)`` from ``None`` (zeros), one ``(n,)`` vector for every run, or one row per run."""
    if value is None:
        return np.zeros((runs, n))
    array = np.asarray(value, dtype=float)
    if array.ndim == 1:
        return np.tile(as_vector(array, n, name), (runs, 1))
    if array.shape != (runs, n):
        raise ShapeError(name, (runs, n), array.shape)
    return np.array([as_vector(row, n, f"{name}[{b}]") for b, row in enumerate(array)])


def simulate_batch(
    robots: Sequence[SpaceRobot],
    controller: Controller,
    trajectory: Trajectory,
    *,
    t_final: float,
    dt: float,
    disturbances: Sequence[Disturbance | None] | None = None,
    q0: np.ndarray | None = None,
    dq0: np.ndarray | None = None,
    base_pose0: np.ndarray | None = None,
    integrator: str = "rk4",
    substeps: int = 1,
    joint_friction: bool = False,
    max_joint_velocity: float = DEFAULT_MAX_JOINT_VELOCITY,
    max_torque: float = np.inf,
    record_f: bool = False,
    progress: bool | None = None,
    torque_limits: Any = None,
    options: SimOptions | None = None,
) -> list[RunOutcome]:
    r"""Run ``B = len(robots)`` closed loops together (module docstring); one outcome per run, in order.

    Args:
        robots: the TRUE plants ``(B,)``: one topology (same ``nq``, ``nv``), any masses, inertias, geometry.
        controller: a batch of ``B`` (``law.batched(B)``, or a
            :class:`~ffsr_pin.scenario.perturbation.PerturbedController` around one); sampled once per period ``dt``,
            its torque held.
        trajectory: the desired motion, shared.
        t_final, dt: as for :func:`~ffsr_pin.sim.loop.simulate` [s].
        disturbances: one ``d(t, q, dq)`` (or ``None``) per run.
        q0, dq0: initial joint coordinates and rates: ``(n,)`` for every run or ``(B, n)`` (default zero).
        base_pose0: initial base pose ``(7,)`` of every run (default origin, identity); zero momentum.
        integrator, substeps, joint_friction, max_joint_velocity, max_torque, progress: as for
            :func:`~ffsr_pin.sim.loop.simulate`.
        record_f: also record each run's TRUE :math:`f = M^*\ddot q_r + C^*\dot q_r` ``(T, n)`` (array ``f``,
            as :func:`~ffsr_pin.sim.loop.simulate`; needs ``controller.Lambda``): one reduction of run ``b``'s
            own plant per period and run.
        torque_limits: as for :func:`~ffsr_pin.sim.loop.simulate` (``"urdf"``: each run's own robot's).
        options: a :class:`~ffsr_pin.sim.options.SimOptions` instead of the option keywords (then left at their
            defaults); it may use only the options the batched loop takes (:data:`~ffsr_pin.sim.options.BATCHED`).

    Returns:
        Per run its :class:`~ffsr_pin.results.SimulationResult`, or the
        :class:`~ffsr_pin.exceptions.SimulationDiverged` that stopped it (with ``partial``). ``meta["wall_time"]``
        of a run is its share (1/B) of the batch's loop.

    Raises:
        ConfigurationError: bad timing or options (one the batched loop does not take, named), a controller
            that is not a batch of ``B``, plants of different sizes, ``record_f`` with a controller without
            ``Lambda``.
        ShapeError: inconsistent dimensions; a controller returning other than ``(B, n)`` torques.
        ControllerError: the controller raised (it stops every run); ``error.partial`` is the list of the
            runs' results up to then. The controller gets copies of the states and the reference.
    """
    options = call_options(options, {
        "integrator": integrator, "substeps": substeps, "joint_friction": joint_friction,
        "torque_limits": torque_limits, "max_joint_velocity": max_joint_velocity, "max_torque": max_torque,
        "record_f": record_f, "progress": progress})
    not_taken = options.not_batched()
    if not_taken:
        raise ConfigurationError(f"the batched loop does not take the option(s) {', '.join(not_taken)} "
                                 "(simulate does: run them one at a time)")
    batch = BatchLoop(robots, controller, trajectory, t_final, dt, disturbances, options)
    return batch.run(*batch.initial_state(q0, dq0, base_pose0))


class BatchLoop:
    """One call of :func:`simulate_batch`: its checked set-up, its log and its loop (not a public API)."""

    def __init__(self, robots: Sequence[SpaceRobot], controller: Controller, trajectory: Trajectory, t_final: float,
                 dt: float, disturbances: Sequence[Disturbance | None] | None, options: SimOptions) -> None:
        runs = self.runs = len(robots)
        if runs < 1:
            raise ConfigurationError("a batch needs at least one robot")
        n, nq, nv = robots[0].n, robots[0].model.nq, robots[0].model.nv
        if any((r.model.nq, r.model.nv) != (nq, nv) for r in robots):
            raise ConfigurationError("the robots of a batch must share one topology (nq, nv)")
        if controller.batch_size != runs:
            raise ConfigurationError(f"controller {controller.name!r} must be a batch of {runs} runs "
                                     f"(controller.batched({runs})), got batch_size={controller.batch_size}")
        self.steps = checked_timing(n, controller, trajectory, t_final, dt, options.substeps)
        self.robots, self.controller, self.trajectory, self.options = list(robots), controller, trajectory, options
        self.t_final, self.dt, self.h = t_final, dt, dt / options.substeps
        self.Lambda: Any = getattr(controller, "Lambda", None) if options.record_f else None
        if options.record_f and self.Lambda is None:
            raise ConfigurationError("record_f needs a controller with a 'Lambda' attribute")
        per_run = [plant_torque_limits(r, options.torque_limits) for r in robots]
        self.limits = None if per_run[0] is None else np.array(per_run)  # (runs, n)
        disturbances = [None] * runs if disturbances is None else list(disturbances)
        if len(disturbances) != runs:
            raise ConfigurationError(f"{runs} runs need {runs} disturbances (or None), got {len(disturbances)}")
        self.plants = [FreeFloatingPlant(r, d, options.integrator, joint_friction=options.joint_friction)
                       for r, d in zip(robots, disturbances, strict=True)]
        self.stepper = self.plants[0].backend.batch_stepper(
            [p.backend for p in self.plants], [p.stepper for p in self.plants],
            stacked_load([p.load for p in self.plants]))
        self.stepper.set_coefficients(step_coefficients(self.plants[0].tableau, self.h))
        self.flat = all(p.flat_joints for p in self.plants)
        self.law = Law(controller)
        self.guard = Guard((runs, n), options.max_torque, options.max_joint_velocity, self.law.name,
                           limits=self.limits is not None)
        self.log = RunLog(runs, self.steps + 1, nq, nv, n, coordinates=True, commands=self.limits is not None,
                          f=options.record_f, batch=True)
        self.active = np.ones(runs)  # 1.0: still running (the compiled step reads it as doubles)
        self.ends = np.full(runs, self.steps + 1)  # rows logged per run
        self.failures: dict[int, Divergence] = {}

    def initial_state(self, q0: Any, dq0: Any, base_pose0: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Q (B, nq), V (B, nv), coordinates (B, n))`` of the start (zero momentum)."""
        runs, n = self.runs, self.robots[0].n
        coords, rates = _rows(q0, runs, n, "q0"), _rows(dq0, runs, n, "dq0")
        pose = configuration.base_pose(base_pose0, "base_pose0")
        Q = np.array([configuration.full_configuration(r.model, c, pose, argument="q0")
                      for r, c in zip(self.robots, coords, strict=True)])
        V = np.array([full_velocity(r.model, r.data, q, dq, None) for r, q, dq in zip(self.robots, Q, rates,
                                                                                       strict=True)])
        return Q, V, coords

    def run(self, Q: np.ndarray, V: np.ndarray, coords: np.ndarray) -> list[RunOutcome]:
        """Every run from ``(Q, V)``: one outcome per run (a law that raises stops them all: ControllerError)."""
        with running(self.controller, self.steps, self.options.progress) as bar:
            start = time.perf_counter()
            try:
                self.periods(Q, V, coords, bar)
            except ControllerError as error:  # every run up to then
                error.partial = self.results((time.perf_counter() - start) / self.runs)
                raise
        outcomes: list[RunOutcome] = []
        for b, result in enumerate(self.results((time.perf_counter() - start) / self.runs)):
            if b in self.failures:
                message, when, quantity = self.failures[b]
                outcomes.append(SimulationDiverged(message, time=when, quantity=quantity, partial=result))
            else:
                outcomes.append(result)
        return outcomes

    def stop(self, b: int, rows: int, divergence: Divergence) -> None:
        """Run ``b`` stops with ``rows`` rows logged: its state is frozen, its torque no longer applied."""
        self.active[b] = 0.0
        self.ends[b] = rows
        self.failures[b] = divergence
        self.law.quiet = True  # a stopped run's frozen state may make its (unused) numbers overflow

    def periods(self, Q: np.ndarray, V: np.ndarray, coords: np.ndarray, bar: Any) -> None:
        """The control periods of every run together."""
        dt, h, steps, substeps = self.dt, self.h, self.steps, self.options.substeps
        vmax, limits, log, law, active = self.options.max_joint_velocity, self.limits, self.log, self.law, self.active
        backends, command, guard = [p.backend for p in self.plants], None, self.guard
        for k in range(steps + 1):
            t = k * dt
            coords = Q[:, 7:] if self.flat else np.array([p.joint_coordinates(q, near=c)
                                                          for p, q, c in zip(self.plants, Q, coords, strict=True)])
            dq = V[:, 6:]
            ref = self.trajectory.sample(t)
            tau = law(t, Q, V, coords, dq, ref)
            if guard.every_period or k == steps or tau.shape != guard.shape:
                for b in guard.torque_failures(t, tau):
                    if active[b] > 0:
                        self.stop(b, k, torque_divergence(t, tau[b]))
            if limits is not None:  # the actuators: the plants get the saturated commands
                command, tau = tau, np.minimum(np.maximum(tau, -limits), limits)
            log.record(k, Q, V, tau, ref, coords, command)
            if self.Lambda is not None:  # the TRUE f of each running run, from its own plant
                log.record_f(k, backends, coords, dq, ref, self.Lambda, np.flatnonzero(active > 0).tolist())
            log.record_internals(k, self.controller.internals())
            if k == steps:
                break
            held = np.where(active[:, None] > 0, tau, 0.0) if self.failures else tau  # a stopped run's may be NaN
            for sub in range(substeps):
                Q, V, healthy, all_healthy = self.stepper.step(t + sub * h, Q, V, held, active, vmax)
            if not all_healthy:
                for b in np.flatnonzero((np.asarray(healthy) == 0) & (active > 0)).tolist():
                    divergence, kept = guard.step_failure(t, dt, tau[b], Q[b], V[b])  # the torque's or the state's
                    self.stop(b, k + kept, divergence)
                    Q[b], V[b] = log.q[b, k], log.v[b, k]  # frozen at its last good state
            if bar is not None:
                bar.update(1)

    def results(self, wall: float) -> list[SimulationResult]:
        """Each run's result from its logged rows (at most those recorded); ``wall`` [s]: each run's share."""
        out = []
        options = self.options
        for b, robot in enumerate(self.robots):
            rows = min(int(self.ends[b]), self.log.recorded)
            out.append(assemble_result(
                robot, segments=[(0, self.plants[b])], t=np.arange(rows) * self.dt, **self.log.columns(b, rows),
                meta={"dt": self.dt, "t_final": self.t_final, "integrator": options.integrator,
                      "substeps": options.substeps, "steps": rows, "wall_time": wall, "controller": self.law.name,
                      "controller_paths": self.law.paths(),  # e.g. the adaptive law's network: compiled or python
                      "joint_load": self.stepper.joint_load},
                torque_limits=None if self.limits is None else self.limits[b]))
        return out


__all__ = ["RunOutcome", "simulate_batch"]
