"""Running a campaign on ``dask.distributed``: the cluster, the warm-up, the batches as they finish."""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..analysis import metrics
from ..exceptions import ConfigurationError
from ..scenario.perturbation import Uncertainty
from ..scenario.presets import Scenario
from ..sim.options import SimOptions
from .batches import default_batch_size, default_vectorize, run_batch_task, split_into_batches, warm_up
from .options import DEFAULT_SUCCESS_BOUND, RunOptions
from .report import write_report
from .scenario import resolve_scenario_and_options
from .statistics import CampaignSummary, stepping, summarize_store
from .store import INSTALL_HINT, finished_pairs, make_manifest, open_store, require_pyarrow, store_schema, write_part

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
    _check_counts(samples=samples, seed=seed, workers=workers, batch_size=batch_size, vectorize=vectorize,
                  success_bound=success_bound)
    controllers = list(dict.fromkeys(controllers))
    if not controllers:
        raise ConfigurationError("a campaign needs at least one controller name")
    scenario, file_options = resolve_scenario_and_options(scenario_or_path)  # a file's [simulation], [[wrench]]
    for name in controllers:
        scenario.controller(name)  # refuses an unknown name, listing the registered ones
    uncertainty = Uncertainty() if uncertainty is None else uncertainty
    options = RunOptions(tracking_window=tracking_window, success_bound=float(success_bound), save_series=save_series,
                         simulate_options=SimOptions.from_mapping(file_options).merged(
                             SimOptions.from_mapping(simulate_options, where="simulate_options")))
    options.check(scenario.t_final, scenario.dt)  # a window too short for the runs: refused before any run
    require_pyarrow()
    _require_dask()
    store_path = Path(store)
    schema = store_schema(scenario, uncertainty)
    done = finished_pairs(store_path)  # first: a damaged part file is refused before the manifest is rewritten
    manifest = open_store(store_path, make_manifest(scenario, uncertainty, seed, samples, controllers, options, schema),
                           resume)
    todo = {index: missing for index in range(int(samples))
            if (missing := [c for c in controllers if (index, c) not in done])}
    tally = _Tally()
    if todo:
        tally = _execute(scenario, todo, _Campaign(uncertainty, int(seed), controllers, options, store_path, schema),
                         scheduler=scheduler, workers=workers, vectorize=vectorize, batch_size=batch_size,
                         progress=progress, on_batch=on_batch)
    per_controller = summarize_store(store_path, controllers)
    stored = len(finished_pairs(store_path) & {(i, c) for i in range(samples) for c in controllers})
    page = write_report(store_path) if report else None
    t_run = tally.t_run if todo else time.perf_counter()
    return CampaignSummary(
        store=store_path, samples=int(manifest["samples"]), seed=int(seed), controllers=controllers,
        expected=samples * len(controllers), stored=stored, executed=tally.executed,
        skipped=samples * len(controllers) - sum(len(c) for c in todo.values()), failures=tally.failures,
        lost_batches=tally.lost, wall_time=time.perf_counter() - t0, startup_time=t_run - t0 if todo else 0.0,
        run_time=tally.run_time, workers=tally.workers, batch_size=tally.size, per_controller=per_controller,
        report=page, warm_up_time=tally.warm_up_time, vectorize=tally.lanes, stepped_together=tally.together,
        one_at_a_time=tally.alone)


def _require_dask() -> None:
    try:
        import dask  # noqa: F401
        import distributed  # noqa: F401
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error


def _check_counts(*, samples: Any, seed: Any, workers: Any, batch_size: Any, vectorize: Any,
                  success_bound: Any) -> None:
    """Refuse a bad count of :func:`run_campaign` (ConfigurationError naming it)."""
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


@dataclass(frozen=True)
class _Campaign:
    """What every task of a campaign is given, and where its rows go."""

    uncertainty: Uncertainty
    seed: int
    controllers: list[str]
    options: RunOptions
    store: Path
    schema: Any


@dataclass
class _Tally:
    """What one call of :func:`run_campaign` did (the fields of its :class:`CampaignSummary`)."""

    executed: int = 0
    failures: int = 0
    lost: int = 0
    together: int = 0
    alone: dict[str, int] = field(default_factory=dict)  # reason -> runs of this call that ran one at a time
    workers: int = 0
    size: int = 0
    lanes: int = 0
    t_run: float = 0.0
    run_time: float = 0.0
    warm_up_time: float = 0.0

    def add(self, rows: list[dict[str, Any]]) -> None:
        """Count a written part's rows."""
        self.executed += len(rows)
        self.failures += sum(row["status"] != "ok" for row in rows)
        stepped, why = stepping([r["stepped"] for r in rows], [r["alone_reason"] for r in rows])
        self.together += stepped
        for reason, count in why.items():
            self.alone[reason] = self.alone.get(reason, 0) + count


def _execute(scenario: Scenario, todo: dict[int, list[str]], campaign: _Campaign, *, scheduler: str | None,
             workers: int | None, vectorize: int | None, batch_size: int | None, progress: bool,
             on_batch: Callable[[int, int], None] | None) -> _Tally:
    """Run the ``todo`` pairs on a cluster (an embedded one, or ``scheduler``'s), writing each part as it finishes."""
    import dask
    from distributed import Client, LocalCluster

    tally = _Tally()
    cluster = None
    if scheduler is None:
        tally.workers = workers or os.cpu_count() or 1
        with dask.config.set(_QUIET_WORKERS):
            cluster = LocalCluster(n_workers=tally.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0",
                                   silence_logs=logging.CRITICAL)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        tally.workers = len(client.scheduler_info().get("workers", {})) or tally.workers
        tally.lanes = int(vectorize) if vectorize is not None else default_vectorize(len(todo), max(1, tally.workers))
        tally.size = batch_size or (tally.lanes if tally.lanes > 1 else
                                    default_batch_size(len(todo), max(1, tally.workers)))
        _submit_and_write(client, scenario, todo, campaign, tally, progress, on_batch)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return tally


def _submit_and_write(client: Any, scenario: Scenario, todo: dict[int, list[str]], campaign: _Campaign,
                      tally: _Tally, progress: bool, on_batch: Callable[[int, int], None] | None) -> None:
    """Warm every worker, submit the batches, write each part as it finishes (counted in ``tally``)."""
    from distributed import as_completed

    payload = pickle.dumps(scenario, protocol=pickle.HIGHEST_PROTOCOL)
    token = hashlib.sha256(payload).hexdigest()
    total = sum(len(c) for c in todo.values())
    # Warm every worker (imports, the scenario, a short run per controller) off the clock of the runs,
    # in its task thread: one pinned task per worker.
    warm = [client.submit(warm_up, token, payload, campaign.uncertainty, campaign.seed, campaign.controllers,
                          campaign.options, tally.lanes, workers=[address], allow_other_workers=False, pure=False,
                          key=f"ffsr-warm-up-{uuid.uuid4().hex[:8]}")
            for address in client.scheduler_info().get("workers", {})]
    tally.warm_up_time = max((f.result() for f in warm), default=0.0)
    for f in warm:
        f.release()
    tally.t_run = time.perf_counter()
    futures = [client.submit(run_batch_task, token, payload, campaign.uncertainty, campaign.seed,
                             [(i, list(c)) for i, c in batch], campaign.options, tally.lanes, pure=False,
                             key=f"ffsr-campaign-{batch[0][0]:06d}-{uuid.uuid4().hex[:8]}")
               for batch in split_into_batches(todo, tally.size)]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="run", desc="campaign", smoothing=0.1)
    try:
        for future in as_completed(futures):
            try:
                rows = future.result()
            except Exception:  # noqa: BLE001 - e.g. KilledWorker: the pairs stay missing for --resume
                tally.lost += 1
                future.release()
                continue
            future.release()
            write_part(campaign.store, rows, campaign.schema)
            tally.add(rows)
            if bar is not None:
                bar.update(len(rows))
                bar.set_postfix(failures=tally.failures, refresh=False)
            if on_batch is not None:
                on_batch(tally.executed, total)
        tally.run_time = time.perf_counter() - tally.t_run  # the last part is written; shutting down is not run time
    finally:
        if bar is not None:
            bar.close()
