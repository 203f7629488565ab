"""Running a campaign on ``dask.distributed``: the cluster, the warm-up, the batches as they finish."""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..analysis import metrics
from ..exceptions import ConfigurationError
from ..scenario.perturbation import Uncertainty
from ..scenario.presets import Scenario
from .batches import _batches, _default_batch_size, _default_vectorize, _run_batch_task, _warm_up
from .options import DEFAULT_SUCCESS_BOUND, RunOptions
from .report import write_report
from .scenario import resolve_scenario_and_options
from .statistics import CampaignSummary, stepping, summarize_store
from .store import INSTALL_HINT, _finished_pairs, _manifest, _open_store, _require_pyarrow, _write_part, store_schema

#: Dask settings of the embedded cluster's workers: no statistical profiler (it samples the running
#: task's stack every 10 ms, holding the GIL) and slower housekeeping ticks; runs are seconds long.
_QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}


def run_campaign(
    scenario_or_path: Scenario | str | os.PathLike[str],
    *,
    samples: int,
    seed: int,
    controllers: Sequence[str],
    store: str | os.PathLike[str],
    scheduler: str | None = None,
    resume: bool = False,
    workers: int | None = None,
    uncertainty: Uncertainty | None = None,
    progress: bool = True,
    batch_size: int | None = None,
    vectorize: int | None = None,
    success_bound: float = DEFAULT_SUCCESS_BOUND,
    tracking_window: metrics.Window | tuple[float, float] | None = None,
    save_series: bool = False,
    report: bool = True,
    simulate_options: dict[str, Any] | None = None,
    on_batch: Callable[[int, int], None] | None = None,
) -> CampaignSummary:
    """Run a Monte-Carlo campaign: samples ``0 .. samples-1`` times ``controllers``, into ``store``.

    Args:
        scenario_or_path: a :class:`Scenario`, ``"paper_two_link"`` or a scenario TOML file.
        samples: number of samples ``N >= 1``.
        seed: campaign seed ``>= 0``; sample ``i`` depends only on ``(seed, i)``.
        controllers: registered controller names (``scenario.controller(name)``).
        store: the store directory (created).
        scheduler: address of an existing Dask scheduler (``"tcp://host:port"``);
            ``None``: an embedded ``LocalCluster`` on 127.0.0.1.
        resume: finish the campaign in ``store``: run only the missing pairs.
        workers: worker processes of the embedded cluster (default: the CPU count).
        uncertainty: the spreads (default :class:`Uncertainty()`).
        progress: a tqdm bar with runs done, failures and rate.
        batch_size: samples per task (default: ``vectorize`` when runs are stepped together, else
            ``N / (4 workers)`` between 1 and 8).
        vectorize: runs of one controller stepped together inside a task (:func:`ffsr_pin.sim.batch.simulate_batch`);
            ``1``: one at a time; default: ``N / (2 workers)`` between 1 and
            :data:`~ffsr_pin.campaign.batches.MAX_DEFAULT_VECTORIZE`. The stored figures do not depend on it
            (to rounding), so a store may be resumed with another value.
        success_bound: [rad], see :class:`RunOptions`.
        tracking_window: a :class:`~ffsr_pin.analysis.metrics.Window` or ``(t_start, t_end)`` [s], see
            :class:`RunOptions`.
        save_series: also store every run's time series.
        report: write the report page at the end.
        simulate_options: passed to :func:`~ffsr_pin.sim.loop.simulate` (over a scenario file's own
            ``[simulation]`` and ``[[wrench]]`` options).
        on_batch: called on the client as ``on_batch(runs_done, runs_total)`` after each part is written.

    Returns:
        A :class:`CampaignSummary`.

    Raises:
        ConfigurationError: bad options, unknown controller, a store holding a
            different campaign, or an existing store without ``resume``.
    """
    t0 = time.perf_counter()
    if samples < 1 or int(samples) != samples:
        raise ConfigurationError(f"samples must be a positive integer, got {samples!r}")
    if seed < 0 or int(seed) != seed:
        raise ConfigurationError(f"seed must be a non-negative integer, got {seed!r}")
    if workers is not None and workers < 1:
        raise ConfigurationError(f"workers must be >= 1, got {workers}")
    if batch_size is not None and batch_size < 1:
        raise ConfigurationError(f"batch_size must be >= 1, got {batch_size}")
    if vectorize is not None and (isinstance(vectorize, bool) or int(vectorize) != vectorize or vectorize < 1):
        raise ConfigurationError(f"vectorize must be an integer >= 1 (runs stepped together), got {vectorize!r}")
    if not success_bound > 0:
        raise ConfigurationError(f"success_bound must be positive [rad], got {success_bound}")
    controllers = list(dict.fromkeys(controllers))
    if not controllers:
        raise ConfigurationError("a campaign needs at least one controller name")
    scenario, file_options = resolve_scenario_and_options(scenario_or_path)  # a file's [simulation], [[wrench]]
    for name in controllers:
        scenario.controller(name)  # refuses an unknown name, listing the registered ones
    uncertainty = Uncertainty() if uncertainty is None else uncertainty
    options = RunOptions(tracking_window=tracking_window, success_bound=float(success_bound),
                         save_series=save_series, simulate_options={**file_options, **(simulate_options or {})})
    options.check(scenario.t_final, scenario.dt)  # a window too short for the runs: refused before any run
    _require_pyarrow()
    try:
        import dask
        from distributed import Client, LocalCluster, as_completed
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error

    store_path = Path(store)
    schema = store_schema(scenario, uncertainty)
    done = _finished_pairs(store_path)  # first: a damaged part file is refused before the manifest is rewritten
    manifest = _open_store(store_path, _manifest(scenario, uncertainty, seed, samples, controllers, options, schema),
                           resume)
    todo: dict[int, list[str]] = {}
    for index in range(int(samples)):
        missing = [c for c in controllers if (index, c) not in done]
        if missing:
            todo[index] = missing
    total_runs = sum(len(c) for c in todo.values())
    skipped = samples * len(controllers) - total_runs

    payload = pickle.dumps(scenario, protocol=pickle.HIGHEST_PROTOCOL)
    token = hashlib.sha256(payload).hexdigest()
    executed = failures = lost = together = 0
    alone: dict[str, int] = {}  # reason -> runs of this call that ran one at a time
    cluster = None
    n_workers = 0
    size = lanes = 0
    t_run = time.perf_counter()
    run_time = warm_up_time = 0.0
    bar = None
    if total_runs:
        if scheduler is None:
            n_workers = workers or os.cpu_count() or 1
            with dask.config.set(_QUIET_WORKERS):
                cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0",
                                       silence_logs=logging.CRITICAL)
            client = Client(cluster)
        else:
            client = Client(scheduler)
        try:
            n_workers = len(client.scheduler_info().get("workers", {})) or n_workers
            # Warm every worker (imports, the scenario, a short run per controller) off the clock of the runs,
            # in its task thread: one pinned task per worker.
            lanes = int(vectorize) if vectorize is not None else _default_vectorize(len(todo), max(1, n_workers))
            warm = [client.submit(_warm_up, token, payload, uncertainty, int(seed), controllers, options, lanes,
                                  workers=[address], allow_other_workers=False, pure=False,
                                  key=f"ffsr-warm-up-{uuid.uuid4().hex[:8]}")
                    for address in client.scheduler_info().get("workers", {})]
            warm_up_time = max((f.result() for f in warm), default=0.0)
            for f in warm:
                f.release()
            size = batch_size or (lanes if lanes > 1 else _default_batch_size(len(todo), max(1, n_workers)))
            t_run = time.perf_counter()
            futures = [client.submit(_run_batch_task, token, payload, uncertainty, int(seed),
                                     [(i, list(c)) for i, c in batch], options, lanes, pure=False,
                                     key=f"ffsr-campaign-{batch[0][0]:06d}-{uuid.uuid4().hex[:8]}")
                       for batch in _batches(todo, size)]
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=total_runs, unit="run", desc="campaign", smoothing=0.1)
            for future in as_completed(futures):
                try:
                    rows = future.result()
                except Exception:  # noqa: BLE001 - e.g. KilledWorker: the pairs stay missing for --resume
                    lost += 1
                    future.release()
                    continue
                future.release()
                _write_part(store_path, rows, schema)
                executed += len(rows)
                failures += sum(row["status"] != "ok" for row in rows)
                stepped, why = stepping([r["stepped"] for r in rows], [r["alone_reason"] for r in rows])
                together += stepped
                for reason, count in why.items():
                    alone[reason] = alone.get(reason, 0) + count
                if bar is not None:
                    bar.update(len(rows))
                    bar.set_postfix(failures=failures, refresh=False)
                if on_batch is not None:
                    on_batch(executed, total_runs)
            run_time = time.perf_counter() - t_run  # the last part is written; shutting down is not run time
        finally:
            if bar is not None:
                bar.close()
            client.close()
            if cluster is not None:
                cluster.close()
    per_controller = summarize_store(store_path, controllers)
    stored = len(_finished_pairs(store_path) & {(i, c) for i in range(samples) for c in controllers})
    page = write_report(store_path) if report else None
    return CampaignSummary(
        store=store_path, samples=int(manifest["samples"]), seed=int(seed), controllers=controllers,
        expected=samples * len(controllers), stored=stored, executed=executed, skipped=skipped, failures=failures,
        lost_batches=lost, wall_time=time.perf_counter() - t0, startup_time=t_run - t0 if total_runs else 0.0,
        run_time=run_time, workers=n_workers, batch_size=size, per_controller=per_controller,
        report=page, warm_up_time=warm_up_time, vectorize=lanes, stepped_together=together, one_at_a_time=alone)
