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
assembly, :func:`~ffsr_pin.sim.loop.assemble_result`). A run that diverges stops alone: it is
returned as a :class:`~ffsr_pin.exceptions.SimulationDiverged` with its time, reason and partial
result, and the others go on.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..control.base import Controller, tracking_errors
from ..disturbances import Disturbance, stacked_load
from ..dynamics import configuration
from ..dynamics.reduction import full_velocity
from ..exceptions import ConfigurationError, ShapeError, SimulationDiverged
from ..model.robot import SpaceRobot
from ..results import SimulationResult
from ..trajectories import Trajectory, guarded
from ..validation import as_vector
from .loop import (
    FreeFloatingPlant,
    _progress_bar,
    assemble_result,
    checked_timing,
    controller_failure,
    step_coefficients,
)
from .plant import torque_limits as plant_torque_limits
from .threads import single_threaded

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
    max_joint_velocity: float = 1e3,
    max_torque: float = np.inf,
    record_f: bool = False,
    progress: bool | None = None,
    torque_limits: Any = None,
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

    Returns:
        Per run its :class:`~ffsr_pin.results.SimulationResult`, or the
        :class:`~ffsr_pin.exceptions.SimulationDiverged` that stopped it (with ``partial``). ``meta["wall_time"]``
        of a run is its share (1/B) of the batch's loop.

    Raises:
        ConfigurationError: bad timing or options, a controller that is not a batch of ``B``, plants of
            different sizes, ``record_f`` with a controller without ``Lambda``.
        ShapeError: inconsistent dimensions; a controller returning other than ``(B, n)`` torques.
        ControllerError: the controller raised (it stops every run); ``error.partial`` is the list of the
            runs' results up to then. The controller gets copies of the states and the reference.
    """
    runs = len(robots)
    if runs < 1:
        raise ConfigurationError("a batch needs at least one robot")
    n, nq, nv = robots[0].n, robots[0].model.nq, robots[0].model.nv
    if any((r.model.nq, r.model.nv) != (nq, nv) for r in robots):
        raise ConfigurationError("the robots of a batch must share one topology (nq, nv)")
    if controller.batch_size != runs:
        raise ConfigurationError(f"controller {controller.name!r} must be a batch of {runs} runs "
                                 f"(controller.batched({runs})), got batch_size={controller.batch_size}")
    steps = checked_timing(n, controller, trajectory, t_final, dt, substeps)
    Lambda: Any = getattr(controller, "Lambda", None) if record_f else None
    if record_f and Lambda is None:
        raise ConfigurationError("record_f needs a controller with a 'Lambda' attribute")
    per_run = [plant_torque_limits(r, torque_limits) for r in robots]
    limits = None if per_run[0] is None else np.array(per_run)  # (runs, n)
    disturbances = [None] * runs if disturbances is None else list(disturbances)
    if len(disturbances) != runs:
        raise ConfigurationError(f"{runs} runs need {runs} disturbances (or None), got {len(disturbances)}")

    plants = [FreeFloatingPlant(r, d, integrator, joint_friction=joint_friction)
              for r, d in zip(robots, disturbances, strict=True)]
    stepper = plants[0].backend.batch_stepper([p.backend for p in plants], [p.stepper for p in plants],
                                              stacked_load([p.load for p in plants]))
    h = dt / substeps
    stepper.set_coefficients(step_coefficients(plants[0].tableau, h))  # the Python batch: each run's stepper

    coords = _rows(q0, runs, n, "q0")
    rates = _rows(dq0, runs, n, "dq0")
    pose = configuration.base_pose(base_pose0, "base_pose0")
    Q = np.array([configuration.full_configuration(r.model, c, pose, argument="q0")
                  for r, c in zip(robots, coords, strict=True)])
    V = np.array([full_velocity(r.model, r.data, q, dq, None) for r, q, dq in zip(robots, Q, rates, strict=True)])
    flat = all(p._flat_joints for p in plants)

    T = steps + 1
    # (runs, T, ...): a run's rows are contiguous, so its result is built without gathering
    log_q, log_v = np.empty((runs, T, nq)), np.empty((runs, T, nv))
    log_tau, log_coords = np.empty((runs, T, n)), np.empty((runs, T, n))
    log_command = None if limits is None else np.empty((runs, T, n))
    log_ref = np.empty((T, 3, n))
    log_f = np.empty((runs, T, n)) if record_f else None
    logged: dict[str, np.ndarray] = {}
    active = np.ones(runs)  # 1.0: still running (the compiled step reads it as doubles)
    ends = np.full(runs, T)  # rows logged per run
    failures: dict[int, tuple[str, float, str]] = {}  # run -> (message, time, quantity)
    controller_name = getattr(controller, "name", type(controller).__name__)
    torque_bound = max_torque

    def stop(b: int, rows: int, message: str, when: float, quantity: str) -> None:
        active[b] = 0.0
        ends[b] = rows
        failures[b] = (message, when, quantity)

    def results(limit: int, wall: float) -> list[SimulationResult]:
        """Each run's result from its logged rows, at most ``limit`` of them."""
        out = []
        for b, robot in enumerate(robots):
            rows = min(int(ends[b]), limit)
            out.append(assemble_result(
                robot, segments=[(0, plants[b])], t=np.arange(rows) * dt, q_table=log_q[b, :rows],
                v_table=log_v[b, :rows], tau=log_tau[b, :rows], coordinates=log_coords[b, :rows],
                reference=log_ref[:rows], logged={name: table[b, :rows] for name, table in logged.items()},
                f=None if log_f is None else log_f[b, :rows],
                meta={"dt": dt, "t_final": t_final, "integrator": integrator, "substeps": substeps, "steps": rows,
                      "wall_time": wall, "controller": controller_name},
                tau_command=None if log_command is None else log_command[b, :rows],
                torque_limits=None if limits is None else limits[b]))
        return out

    controller.reset()
    bar = _progress_bar(steps, progress)
    pools = single_threaded()  # small arrays: a BLAS thread pool only fights other processes (threads.py)
    start = time.perf_counter()
    try:
        for k in range(T):
            t = k * dt
            if flat:
                coords = Q[:, 7:]
            else:
                coords = np.array([p.joint_coordinates(q, near=c) for p, q, c in zip(plants, Q, coords, strict=True)])
            dq = V[:, 6:]
            ref = trajectory.sample(t)
            try:  # the law gets copies (as in simulate): editing them in place must not move the plants
                if failures:  # a stopped run's frozen state may make its (unused) numbers overflow
                    with np.errstate(all="ignore"):
                        tau = np.asarray(controller.compute(t, coords.copy(), dq.copy(), guarded(ref)), dtype=float)
                else:
                    tau = np.asarray(controller.compute(t, coords.copy(), dq.copy(), guarded(ref)), dtype=float)
            except Exception as error:  # noqa: BLE001 - user code: stop with what was simulated, say who and when
                raise controller_failure(controller_name, t, error,
                                         results(k, (time.perf_counter() - start) / runs)) from error
            if tau.shape != (runs, n):
                raise ShapeError(f"tau returned by controller {controller_name}.compute at t = {t:.6g} s",
                                 (runs, n), tau.shape)
            if not np.abs(tau).max() <= torque_bound:  # the cheap guard (NaN fails it); then per run
                with np.errstate(invalid="ignore"):
                    bad = ~(np.isfinite(tau).all(axis=1) & (np.abs(tau).max(axis=1) <= torque_bound)) & (active > 0)
                for b in np.flatnonzero(bad).tolist():
                    stop(b, k, f"controller torque diverged at t = {t:.6g} s (tau = {tau[b]})", t, "tau")
            if limits is not None:  # the actuators: the plants get the saturated commands
                assert log_command is not None
                log_command[:, k] = tau
                tau = np.minimum(np.maximum(tau, -limits), limits)
            log_q[:, k], log_v[:, k], log_tau[:, k], log_coords[:, k] = Q, V, tau, coords
            log_ref[k, 0], log_ref[k, 1], log_ref[k, 2] = ref.q, ref.dq, ref.ddq
            if log_f is not None:  # the TRUE f of each running run, from its own plant (as simulate records it)
                _, _, _, dq_r, ddq_r = tracking_errors(coords, dq, ref, Lambda)
                for b in np.flatnonzero(active > 0).tolist():
                    M, C = plants[b].backend.inertia_and_coriolis(coords[b], dq[b])
                    log_f[b, k] = M @ ddq_r[b] + C @ dq_r[b]
            for name, value in controller.internals().items():
                table = logged.get(name)
                if table is None:
                    shape = np.shape(value)
                    table = logged[name] = np.empty((shape[0], T, *shape[1:]))
                table[:, k] = value
            if k == steps:
                break
            tau_held = np.where(active[:, None] > 0, tau, 0.0) if failures else tau  # a stopped run's may be NaN
            for sub in range(substeps):
                Q, V, healthy, all_healthy = stepper.step(t + sub * h, Q, V, tau_held, active, max_joint_velocity)
            if not all_healthy:
                for b in np.flatnonzero((np.asarray(healthy) == 0) & (active > 0)).tolist():
                    if not (np.isfinite(V[b]).all() and np.isfinite(Q[b]).all()):
                        stop(b, k + 1, f"state became non-finite at t = {t + dt:.6g} s", t + dt, "state")
                    else:
                        stop(b, k + 1, f"joint velocity |dq| = {np.abs(V[b, 6:]).max():.3g} exceeded "
                                       f"{max_joint_velocity:g} rad/s at t = {t + dt:.6g} s", t + dt, "dq")
                    Q[b], V[b] = log_q[b, k], log_v[b, k]  # frozen at its last good state
            if bar is not None:
                bar.update(1)
    finally:
        pools.restore_original_limits()
        if bar is not None:
            bar.close()
    wall = (time.perf_counter() - start) / runs

    outcomes: list[RunOutcome] = []
    for b, result in enumerate(results(T, wall)):
        if b in failures:
            message, when, quantity = failures[b]
            outcomes.append(SimulationDiverged(message, time=when, quantity=quantity, partial=result))
        else:
            outcomes.append(result)
    return outcomes


__all__ = ["RunOutcome", "simulate_batch"]
