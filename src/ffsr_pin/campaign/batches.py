"""Batches of runs: one task runs several samples, building each sample's perturbed plant once.

Everything here runs on a worker (or in-process for tests and benchmarks):
the scenario arrives as pickled bytes and is unpickled once per process.
"""

from __future__ import annotations

import copy
import os
import pickle
import socket
import time
import traceback
import warnings
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ControllerError, FeatureUnavailable, InvalidRobotError, SimulationDiverged
from ..results import SimulationResult
from ..scenario.perturbation import (
    Sample,
    Uncertainty,
    draw_sample,
    perturbed_batch_controller,
    perturbed_controller,
    perturbed_scenario,
)
from ..scenario.presets import Scenario
from ..sim.batch import simulate_batch
from ..sim.options import BATCHED
from .options import RunOptions, run_metrics, run_succeeded

_SCENARIO_CACHE: dict[str, Scenario] = {}


def scenario_from_bytes(token: str, payload: bytes) -> Scenario:
    """Unpickle the scenario once per worker process (the Pinocchio models are then reused)."""
    scenario = _SCENARIO_CACHE.get(token)
    if scenario is None:
        if len(_SCENARIO_CACHE) > 4:
            _SCENARIO_CACHE.clear()
        scenario = pickle.loads(payload)
        _SCENARIO_CACHE[token] = scenario
    return scenario


#: The :func:`~ffsr_pin.sim.loop.simulate` options that the batched loop (:func:`ffsr_pin.sim.batch.simulate_batch`)
#: also takes (:data:`ffsr_pin.sim.options.BATCHED`, declared on the options' fields); a campaign using any other
#: option runs one at a time (and says so: :func:`alone_reason`).
BATCH_OPTIONS = BATCHED


#: The ``alone_reason`` of a run that took the batched loop in a group of one: no other run of its controller
#: was left in its task (e.g. the last of ``N`` runs with ``N % vectorize == 1``, or a task of one sample).
ONLY_RUN = "the only run of its controller left in its task"


def alone_reason(scenario: Scenario, options: RunOptions, vectorize: int) -> str | None:
    """Why the runs of a campaign cannot be stepped together, whatever the controller (``None``: they can).

    The batched loop takes neither events nor a free target, nor the simulate options outside
    :data:`BATCH_OPTIONS` in use (the scenario's own and the campaign's, e.g. a scenario file's ``[[wrench]]``
    tables or a plan's base thrusters). The reason is stored with every
    run (column ``alone_reason``) and counted in the campaign's summary line and report.
    """
    if vectorize <= 1:
        return "--vectorize 1 (one at a time, as asked)"
    other = scenario.run_options(options.simulate_options).not_batched()
    if other:
        return f"simulate option{'s' if len(other) > 1 else ''} {', '.join(other)} not taken by the batched loop"
    if scenario.events:
        return "the scenario has events (the batched loop has none)"
    if scenario.target is not None:
        return "the scenario has a free target (the batched loop has none)"
    return None


def _new_row(index: int, name: str, seed: int, params: dict[str, Any], worker: str, stepped: int = 1,
             alone: str | None = None) -> dict[str, Any]:
    """A run's identity and how it was stepped: ``stepped`` runs advanced together (itself included; ``1``: by
    :func:`~ffsr_pin.sim.loop.simulate` alone, ``0``: not simulated), ``alone``: why not with others."""
    return {"sample": int(index), "controller": name, "seed": int(seed), **params, "worker": worker,
            "diverged_time": None, "reason": None, "stepped": int(stepped), "alone_reason": alone}


def _finish_row(row: dict[str, Any], outcome: SimulationResult | Exception | None, options: RunOptions, n: int,
                wall: float, cpu: float) -> dict[str, Any]:
    """Status, metrics, times and the success rule of a run from its outcome (the one rule of both loops)."""
    result: SimulationResult | None = None
    if isinstance(outcome, SimulationResult):
        row.update(status="ok", **run_metrics(outcome, options.tracking, options.learning))
        result = outcome
    elif isinstance(outcome, ControllerError):  # the law raised: an error, with the run up to then
        row.update(status="error", reason=str(outcome))
        result = outcome.partial
    elif isinstance(outcome, SimulationDiverged):
        row.update(status="diverged", reason=f"{outcome.quantity}: {outcome}", diverged_time=outcome.time)
        result = outcome.partial
    elif isinstance(outcome, Exception):
        last = traceback.extract_tb(outcome.__traceback__)[-1] if outcome.__traceback__ else None
        where = f" ({Path(last.filename).name}:{last.lineno})" if last is not None else ""
        row.update(status="error", reason=f"{type(outcome).__name__}: {outcome}{where}")
    row["wall_time"] = wall
    row["cpu_time"] = cpu
    row["success"] = run_succeeded(row["status"], [row.get(f"max_error_{j + 1}") for j in range(n)],
                                   options.success_bound)
    if options.save_series and result is not None:
        row["_series"] = result
    return row


def run_batch(scenario: Scenario, uncertainty: Uncertainty, seed: int, work: Sequence[tuple[int, Sequence[str]]],
              options: RunOptions, vectorize: int = 1) -> list[dict[str, Any]]:
    """Run a batch: for each ``(sample, controllers)`` build the sample's plant once, run each controller.

    With ``vectorize > 1`` the runs of one controller are stepped together, ``vectorize`` at a time
    (:func:`ffsr_pin.sim.batch.simulate_batch`); a controller with no batched form, simulate options the
    batched loop does not take (:data:`BATCH_OPTIONS`: e.g. wrenches) or a scenario with events or a
    target run one at a time. Both give the same rows (to rounding; tested). Every row says how its run
    was stepped: ``stepped`` (the runs advanced together, itself included; ``1`` alone, ``0`` not
    simulated) and ``alone_reason`` (why it was not stepped with others, e.g. :data:`ONLY_RUN` for a group of
    one; ``None`` when it was).

    Never raises for a bad run: a divergence, an invalid perturbed plant or
    any other exception becomes a row with ``status`` and ``reason``. A row
    depends only on ``(seed, sample, controller)``, not on the batch, the
    order or ``vectorize``: every run gets its own deep copy of the sample's disturbance.

    Returns:
        One row (``column -> value``) per run, ordered by ``(sample, controller)`` as in ``work``; with
        ``options.save_series`` a row also carries its result under the key ``"_series"``.
    """
    worker = f"{socket.gethostname()}:{os.getpid()}"
    n = scenario.robot.n
    samples: dict[int, tuple[Sample, Scenario | None, str | None]] = {}
    for index, _ in work:
        sample = draw_sample(scenario.robot, uncertainty, seed, index)
        try:
            samples[index] = (sample, perturbed_scenario(scenario, sample), None)
        except InvalidRobotError as error:
            samples[index] = (sample, None, str(error))
    rows: dict[tuple[int, str], dict[str, Any]] = {}
    general = alone_reason(scenario, options, vectorize)  # None: the batched loop can take these runs
    alone: dict[tuple[int, str], str] = {}  # (sample, controller) -> why it ran one at a time
    if general is None:
        by_controller: dict[str, list[int]] = {}
        for index, controllers in work:
            for name in controllers:
                if samples[index][1] is not None:
                    by_controller.setdefault(name, []).append(index)
        for name, indices in by_controller.items():
            for k in range(0, len(indices), vectorize):
                group = indices[k:k + vectorize]
                done, why = _run_vectorized(scenario, seed, name, group, samples, options, worker, n)
                rows.update(done)
                alone.update({(index, name): why for index in group if why is not None})
    for index, controllers in work:
        sample, perturbed, plant_error = samples[index]
        for name in controllers:
            if (index, name) in rows:
                continue
            row = _new_row(index, name, seed, sample.parameters(), worker, stepped=1,
                           alone=alone.get((index, name), general))
            start, cpu_start = time.perf_counter(), time.process_time()
            outcome: SimulationResult | Exception | None = None
            if perturbed is None:
                row.update(status="invalid_plant", reason=plant_error, stepped=0, alone_reason=None)
            else:
                try:
                    controller = perturbed_controller(scenario.controller(name), sample)
                    # each run its own copy of the disturbance: no run sees state left by another
                    fresh = replace(perturbed, disturbance=copy.deepcopy(perturbed.disturbance))
                    outcome = fresh.run(controller, options.simulate_options)
                except Exception as error:  # noqa: BLE001 - a campaign records, never dies of, one bad run
                    outcome = error
            rows[(index, name)] = _finish_row(row, outcome, options, n, time.perf_counter() - start,
                                              time.process_time() - cpu_start)
    return [rows[(index, name)] for index, controllers in work for name in controllers]


def _run_vectorized(scenario: Scenario, seed: int, name: str, indices: list[int],
                    samples: dict[int, tuple[Sample, Scenario | None, str | None]], options: RunOptions,
                    worker: str, n: int) -> tuple[dict[tuple[int, str], dict[str, Any]], str | None]:
    """``(rows, None)``: the rows of controller ``name`` on ``indices`` stepped together; ``({}, why)`` when the law
    has no batched form or the batch fails as a whole (then the caller runs them one at a time, each with its own
    row, and stores ``why`` with them)."""
    chosen = [samples[i] for i in indices]
    plants = [perturbed for _, perturbed, _ in chosen if perturbed is not None]  # indices hold valid plants only
    start, cpu_start = time.perf_counter(), time.process_time()
    try:
        controller = perturbed_batch_controller(scenario.controller(name), [sample for sample, _, _ in chosen])
        outcomes = simulate_batch(
            [p.robot for p in plants], controller, scenario.trajectory, t_final=scenario.t_final, dt=scenario.dt,
            disturbances=[copy.deepcopy(p.disturbance) for p in plants], q0=np.array([p.q0 for p in plants]),
            dq0=np.array([p.dq0 for p in plants]), options=scenario.run_options(options.simulate_options))
    except FeatureUnavailable as error:
        return {}, str(error)  # "controller 'name' (Class) has no batched form; ..."
    except Exception as error:  # noqa: BLE001 - e.g. one run's bad disturbance: run them alone, each gets its reason
        why = f"stepped together, the batch failed as a whole ({type(error).__name__}: {error})"
        warnings.warn(f"ffsr_pin: the {len(indices)} runs of {name!r} {why}; running them one at a time",
                      RuntimeWarning, stacklevel=2)
        return {}, why
    share = len(indices)
    wall, cpu = (time.perf_counter() - start) / share, (time.process_time() - cpu_start) / share
    out = {}
    for index, (sample, _, _), outcome in zip(indices, chosen, outcomes, strict=True):
        row = _new_row(index, name, seed, sample.parameters(), worker, stepped=share,
                       alone=ONLY_RUN if share == 1 else None)
        out[(index, name)] = _finish_row(row, outcome, options, n, wall, cpu)
    return out, None


#: Simulated time [s] of each controller's warm-up run on a fresh worker (see :func:`warm_up`).
WARM_UP_TIME = 1.0
_WARMED: set[str] = set()


def warm_up(token: str, payload: bytes, uncertainty: Uncertainty, seed: int, controllers: list[str],
             options: RunOptions, vectorize: int = 1) -> float:
    """Warm a worker before the campaign's clock starts; returns the seconds it took (0 if already warm).

    Imports the simulator and the control laws, caches the scenario, then runs
    sample 0 of every controller over ``min(t_final, WARM_UP_TIME)`` (result
    discarded): a fresh process runs its first closed loops markedly slower
    (first-call caches, page faults, allocator growth), a cost a long campaign
    pays once. Done once per worker process and scenario, in the worker's
    task thread, like the runs.
    """
    start = time.perf_counter()
    from .. import control as _controllers  # noqa: F401  (importing controllers registers every preset)
    from ..sim import loop as simulation  # noqa: F401

    scenario = scenario_from_bytes(token, payload)
    if token in _WARMED:
        return 0.0
    _WARMED.add(token)
    short = replace(scenario, t_final=min(scenario.t_final, WARM_UP_TIME))
    # the default (fractional) windows: a campaign's windows in seconds may not fit the short run
    run_batch(short, uncertainty, seed, [(0, list(controllers)), (1, list(controllers))],
              replace(options, tracking_window=None, learning_window=None, save_series=False), min(vectorize, 2))
    return time.perf_counter() - start


def run_batch_task(token: str, payload: bytes, uncertainty: Uncertainty, seed: int,
                    work: list[tuple[int, list[str]]], options: RunOptions, vectorize: int = 1) -> list[dict[str, Any]]:
    """The Dask task: :func:`run_batch` on the worker's cached scenario."""
    return run_batch(scenario_from_bytes(token, payload), uncertainty, seed, work, options, vectorize)


def split_into_batches(todo: dict[int, list[str]], batch_size: int) -> list[list[tuple[int, list[str]]]]:
    items = sorted(todo.items())
    return [items[k:k + batch_size] for k in range(0, len(items), batch_size)]


def default_batch_size(samples: int, workers: int) -> int:
    # Enough tasks for balance (>= 4 per worker) and for losing little to a killed worker, at most 8 samples each.
    return max(1, min(8, samples // max(1, 4 * workers)))


#: Largest default number of runs stepped together (``--vectorize``): past it the per-run cost grows again
#: (the batch's arrays leave the caches; docs/performance.md).
MAX_DEFAULT_VECTORIZE = 128


def default_vectorize(samples: int, workers: int) -> int:
    # Runs stepped together: as many as keep >= 2 tasks per worker (balance, little lost to a killed worker),
    # at most MAX_DEFAULT_VECTORIZE.
    return max(1, min(MAX_DEFAULT_VECTORIZE, samples // max(1, 2 * workers)))
