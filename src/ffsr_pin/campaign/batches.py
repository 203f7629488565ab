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
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..exceptions import InvalidRobotError, SimulationDiverged
from ..perturbation import Uncertainty, draw_sample, perturbed_controller, perturbed_scenario
from ..results import SimulationResult
from ..scenarios import Scenario
from .options import RunOptions, run_metrics, run_succeeded

_SCENARIO_CACHE: dict[str, Scenario] = {}


def _scenario_from_bytes(token: str, payload: bytes) -> Scenario:
    """Unpickle the scenario once per worker process (the Pinocchio models are then reused)."""
    scenario = _SCENARIO_CACHE.get(token)
    if scenario is None:
        if len(_SCENARIO_CACHE) > 4:
            _SCENARIO_CACHE.clear()
        scenario = pickle.loads(payload)
        _SCENARIO_CACHE[token] = scenario
    return scenario


def run_batch(scenario: Scenario, uncertainty: Uncertainty, seed: int,
              work: Sequence[tuple[int, Sequence[str]]], options: RunOptions) -> list[dict[str, Any]]:
    """Run a batch: for each ``(sample, controllers)`` build the sample's plant once, run each controller.

    Never raises for a bad run: a divergence, an invalid perturbed plant or
    any other exception becomes a row with ``status`` and ``reason``. A row
    depends only on ``(seed, sample, controller)``, not on the batch or the
    order: every run gets its own deep copy of the sample's disturbance.

    Returns:
        One row (``column -> value``) per run; with ``options.save_series``
        a row also carries its result under the key ``"_series"``.
    """
    worker = f"{socket.gethostname()}:{os.getpid()}"
    tracking, learning = options.tracking, options.learning
    rows = []
    for index, controllers in work:
        sample = draw_sample(scenario.robot, uncertainty, seed, index)
        params = sample.parameters()
        plant_error: str | None = None
        try:
            perturbed = perturbed_scenario(scenario, sample)
        except InvalidRobotError as error:
            plant_error = str(error)
        for name in controllers:
            row: dict[str, Any] = {"sample": int(index), "controller": name, "seed": int(seed), **params,
                                   "worker": worker, "diverged_time": None, "reason": None}
            start, cpu_start = time.perf_counter(), time.process_time()
            result: SimulationResult | None = None
            if plant_error is not None:
                row.update(status="invalid_plant", reason=plant_error)
            else:
                try:
                    controller = perturbed_controller(scenario.controller(name), sample)
                    # each run its own copy of the disturbance: no run sees state left by another
                    fresh = replace(perturbed, disturbance=copy.deepcopy(perturbed.disturbance))
                    result = fresh.run(controller, **options.simulate_options)
                    row.update(status="ok", **run_metrics(result, tracking, learning))
                except SimulationDiverged as error:
                    row.update(status="diverged", reason=f"{error.quantity}: {error}", diverged_time=error.time)
                    result = error.partial
                except Exception as error:  # noqa: BLE001 - a campaign records, never dies of, one bad run
                    last = traceback.extract_tb(error.__traceback__)[-1]
                    row.update(status="error", reason=f"{type(error).__name__}: {error} "
                                                      f"({Path(last.filename).name}:{last.lineno})")
            row["wall_time"] = time.perf_counter() - start
            row["cpu_time"] = time.process_time() - cpu_start
            row["success"] = run_succeeded(row["status"], [row.get(f"max_error_{j + 1}")
                                                           for j in range(scenario.robot.n)], options.success_bound)
            if options.save_series and result is not None:
                row["_series"] = result
            rows.append(row)
    return rows


#: Simulated time [s] of each controller's warm-up run on a fresh worker (see :func:`_warm_up`).
WARM_UP_TIME = 1.0
_WARMED: set[str] = set()


def _warm_up(token: str, payload: bytes, uncertainty: Uncertainty, seed: int, controllers: list[str],
             options: RunOptions) -> float:
    """Warm a worker before the campaign's clock starts; returns the seconds it took (0 if already warm).

    Imports the simulator and the control laws, caches the scenario, then runs
    sample 0 of every controller over ``min(t_final, WARM_UP_TIME)`` (result
    discarded): a fresh process runs its first closed loops markedly slower
    (first-call caches, page faults, allocator growth), a cost a long campaign
    pays once. Done once per worker process and scenario, in the worker's
    task thread, like the runs.
    """
    start = time.perf_counter()
    from .. import controllers as _controllers  # noqa: F401  (importing controllers registers every preset)
    from .. import simulation  # noqa: F401

    scenario = _scenario_from_bytes(token, payload)
    if token in _WARMED:
        return 0.0
    _WARMED.add(token)
    short = replace(scenario, t_final=min(scenario.t_final, WARM_UP_TIME))
    # the default (fractional) windows: a campaign's windows in seconds may not fit the short run
    run_batch(short, uncertainty, seed, [(0, list(controllers))],
              replace(options, tracking_window=None, learning_window=None, save_series=False))
    return time.perf_counter() - start


def _run_batch_task(token: str, payload: bytes, uncertainty: Uncertainty, seed: int,
                    work: list[tuple[int, list[str]]], options: RunOptions) -> list[dict[str, Any]]:
    """The Dask task: :func:`run_batch` on the worker's cached scenario."""
    return run_batch(_scenario_from_bytes(token, payload), uncertainty, seed, work, options)


def _batches(todo: dict[int, list[str]], batch_size: int) -> list[list[tuple[int, list[str]]]]:
    items = sorted(todo.items())
    return [items[k:k + batch_size] for k in range(0, len(items), batch_size)]


def _default_batch_size(samples: int, workers: int) -> int:
    # Enough tasks for balance (>= 4 per worker) and for losing little to a killed worker, at most 8 samples each.
    return max(1, min(8, samples // max(1, 4 * workers)))
