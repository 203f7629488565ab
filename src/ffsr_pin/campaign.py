r"""Monte-Carlo robustness campaigns on Dask: sample a scenario's uncertainty, run every sample per controller.

:func:`run_campaign` draws samples ``0 .. N-1`` of an
:class:`~ffsr_pin.perturbation.Uncertainty` (sample ``i`` depends only on
``(seed, i)``), and runs the closed loop of each sample for each named
controller on ``dask.distributed``: an embedded ``LocalCluster`` on this
machine's cores (loopback only, one single-threaded worker process per
core) or, with ``scheduler="tcp://host:port"``, an existing cluster.

Work unit: one task runs a *batch* of samples; for each sample it builds the
perturbed TRUE plant once and runs every requested controller on it. The
scenario travels as pickled bytes and is unpickled once per worker process
(cached by its hash), so a worker reuses its nominal Pinocchio model across
tasks and no task depends on data held by another worker.

Store (a directory)::

    STORE/campaign.json            manifest: scenario, seed, uncertainty, options
    STORE/runs/part-*.parquet      one part per finished batch, written atomically
    STORE/series/<controller>/sample-NNNNNN.npz   (optional) full time series
    STORE/report/                  index.md, report.html, PNG figures

One row per run (see ``docs/campaign.md`` for every column): ``sample``,
``controller``, ``status`` (``"ok"``, ``"diverged"``, ``"invalid_plant"``,
``"error"``), ``reason``, ``success``, the sample's parameters, and the
figures of :func:`ffsr_pin.metrics.summary` flattened per joint
(``max_error_1``, ...). Rows stream to disk as batches finish; the client
holds at most the rows of the batches in flight.

Fault tolerance: a run that diverges is a row with its reason; a lost worker's
batch is recomputed by Dask and written once, when it finishes; an
interrupted campaign keeps every part written, and ``resume=True`` runs only
the missing ``(sample, controller)`` pairs.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import logging
import math
import os
import pickle
import socket
import time
import traceback
import uuid
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import metrics
from .exceptions import ConfigurationError, FfsrPinError, InvalidRobotError, SimulationDiverged
from .perturbation import Uncertainty, draw_sample, perturbed_controller, perturbed_scenario
from .results import SimulationResult, atomic_write_bytes, atomic_write_text
from .scenarios import Scenario

if TYPE_CHECKING:
    import argparse

    import pyarrow as pa

#: Store format version (the manifest's ``format``).
STORE_FORMAT = 1
#: Default success bound on ``max_j max_t |e_j|`` over the tracking window [rad].
DEFAULT_SUCCESS_BOUND = 0.1
#: Metric columns given per joint (suffix ``_1 .. _n``), in :func:`ffsr_pin.metrics.summary`'s naming.
PER_JOINT_METRICS = ("rms_error", "max_error", "iae", "max_torque", "torque_variation", "model_error")
#: Scalar metric columns.
SCALAR_METRICS = ("torque_energy", "momentum_drift", "final_lambda_hat")
#: Columns that vary between identical campaigns (excluded when comparing stores).
NONDETERMINISTIC_COLUMNS = ("wall_time", "cpu_time", "worker")
#: The statuses a run can end with.
STATUSES = ("ok", "diverged", "invalid_plant", "error")
#: Dask settings of the embedded cluster's workers: no statistical profiler (it samples the running
#: task's stack every 10 ms, holding the GIL) and slower housekeeping ticks; runs are seconds long.
_QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}
_INSTALL_HINT = 'campaigns need Dask and pyarrow: pip install "ffsr-pin[campaign]"'


# ---------------------------------------------------------------------------------------------- options
@dataclass(frozen=True)
class RunOptions:
    """What every run of a campaign computes (identical on all workers).

    Attributes:
        tracking_window: the window of the error metrics and the success rule, a
            :class:`~ffsr_pin.metrics.Window` or ``(t_start, t_end)`` [s] (clipped to
            the run); ``None``: :data:`ffsr_pin.metrics.TRACKING_WINDOW`. The rule
            that resolves a window is in :mod:`ffsr_pin.metrics` (section *Windows*).
        learning_window: the same for ``model_error`` (default :data:`~ffsr_pin.metrics.LEARNING_WINDOW`).
        success_bound: a run succeeds when it does not diverge and
            ``max_j max_{t in window} |e_j(t)| <= success_bound`` [rad] (:func:`run_succeeded`).
        save_series: also store each run's full time series (``.npz``).
        simulate_options: keyword options passed to :func:`~ffsr_pin.simulation.simulate`.
    """

    tracking_window: metrics.Window | tuple[float, float] | None = None
    learning_window: metrics.Window | tuple[float, float] | None = None
    success_bound: float = DEFAULT_SUCCESS_BOUND
    save_series: bool = False
    simulate_options: dict[str, Any] = field(default_factory=dict)

    @property
    def tracking(self) -> metrics.Window:
        """The tracking window as a :class:`~ffsr_pin.metrics.Window`."""
        return metrics.as_window(self.tracking_window or metrics.TRACKING_WINDOW)

    @property
    def learning(self) -> metrics.Window:
        """The learning window as a :class:`~ffsr_pin.metrics.Window`."""
        return metrics.as_window(self.learning_window or metrics.LEARNING_WINDOW)

    def windows(self, t_final: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """The tracking and learning windows ``(start, end)`` [s] on a run from 0 to ``t_final`` [s]."""
        return self.tracking.bounds(0.0, t_final), self.learning.bounds(0.0, t_final)

    def check(self, t_final: float, dt: float) -> None:
        """Refuse windows that hold too few samples of a run of ``t_final`` [s] sampled every ``dt`` [s].

        Raises:
            ConfigurationError: naming the window (see :meth:`ffsr_pin.metrics.Window.mask`).
        """
        t = np.arange(int(round(t_final / dt)) + 1) * dt
        self.tracking.mask(t, "tracking window")
        self.learning.mask(t, "learning window")


# ---------------------------------------------------------------------------------------------- one run
def run_metrics(result: SimulationResult, tracking_window: metrics.Window | tuple[float, float],
                learning_window: metrics.Window | tuple[float, float]) -> dict[str, float | None]:
    """The figures of :func:`ffsr_pin.metrics.summary`, flattened per joint (``name_1 .. name_n``).

    Errors [rad] and torque variation over ``tracking_window``; ``model_error``
    over ``learning_window`` (``None`` if the controller exposes no ``f_hat``
    or ``f`` was not recorded); ``iae`` [rad s], torque peak [N m] and
    ``torque_energy`` [N^2 m^2 s] over the whole run.
    """
    summary = metrics.summary(result, tracking_window=tracking_window, learning_window=learning_window)
    out: dict[str, float | None] = {}
    for name in PER_JOINT_METRICS:
        values = summary[name]
        for j in range(result.n):
            out[f"{name}_{j + 1}"] = None if values is None else float(values[j])
    for name in ("torque_energy", "momentum_drift", "final_lambda_hat"):
        out[name] = None if summary[name] is None else float(summary[name])
    return out


def run_succeeded(status: str, max_errors: Iterable[float | None], success_bound: float) -> bool:
    """The success rule: ``status == "ok"`` and ``max_j max_error_j <= success_bound`` [rad].

    Args:
        status: the run's status (:data:`STATUSES`).
        max_errors: the run's ``max_error_1 .. max_error_n`` over the tracking window [rad]
            (``None``: not computed, which fails).
        success_bound: the bound [rad]; a run exactly at the bound succeeds.
    """
    errors = [math.nan if e is None else float(e) for e in max_errors]
    if status != "ok" or not errors or not all(math.isfinite(e) for e in errors):
        return False
    return max(errors) <= success_bound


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
    from . import controllers as _controllers  # noqa: F401  (importing controllers registers every preset)
    from . import simulation  # noqa: F401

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


# ---------------------------------------------------------------------------------------------- store
def _require_pyarrow() -> Any:
    try:
        import pyarrow as pa
        import pyarrow.parquet  # noqa: F401
    except ImportError as error:
        raise ImportError(_INSTALL_HINT) from error
    return pa


def store_schema(scenario: Scenario, uncertainty: Uncertainty) -> pa.Schema:
    """The Parquet schema of a campaign's rows (fixed by the robot's links and joints)."""
    pa = _require_pyarrow()
    params = draw_sample(scenario.robot, uncertainty, 0, 0).parameters()
    fields = [pa.field("sample", pa.int64(), nullable=False), pa.field("controller", pa.string(), nullable=False),
              pa.field("seed", pa.int64(), nullable=False), pa.field("status", pa.string(), nullable=False),
              pa.field("reason", pa.string()), pa.field("success", pa.bool_(), nullable=False),
              pa.field("diverged_time", pa.float64())]
    fields += [pa.field(k, pa.int64() if isinstance(v, int) else pa.float64()) for k, v in params.items()]
    fields += [pa.field(f"{m}_{j + 1}", pa.float64()) for m in PER_JOINT_METRICS for j in range(scenario.robot.n)]
    fields += [pa.field(m, pa.float64()) for m in SCALAR_METRICS]
    fields += [pa.field("wall_time", pa.float64()), pa.field("cpu_time", pa.float64()), pa.field("worker", pa.string())]
    return pa.schema(fields)


def _runs_dir(store: Path) -> Path:
    return store / "runs"


def part_files(store: str | os.PathLike[str]) -> list[Path]:
    """The finished part files of a store, sorted by name."""
    return sorted(_runs_dir(Path(store)).glob("part-*.parquet"))


def load_store(store: str | os.PathLike[str], columns: Sequence[str] | None = None) -> pa.Table:
    """Every row of a store as one ``pyarrow.Table``, sorted by ``(sample, controller)``.

    Args:
        store: the campaign directory.
        columns: read only these columns (``None``: all).

    Raises:
        FfsrPinError: no store there.
    """
    pa = _require_pyarrow()
    import pyarrow.parquet as pq

    files = part_files(store)
    if not (Path(store) / "campaign.json").is_file():
        raise FfsrPinError(f"{os.fspath(store)}: not a campaign store (no campaign.json)")
    if not files:
        manifest = json.loads((Path(store) / "campaign.json").read_text())
        return pa.schema(_schema_from_manifest(manifest)).empty_table()
    cols = None if columns is None else list(dict.fromkeys(["sample", "controller", *columns]))
    table = pa.concat_tables([pq.read_table(f, columns=cols) for f in files])
    return table.sort_by([("sample", "ascending"), ("controller", "ascending")])


def _schema_from_manifest(manifest: dict[str, Any]) -> list[Any]:
    pa = _require_pyarrow()
    return [pa.field(name, pa.type_for_alias(kind)) for name, kind in manifest["columns"]]


def _finished_pairs(store: Path) -> set[tuple[int, str]]:
    import pyarrow.parquet as pq

    done: set[tuple[int, str]] = set()
    for f in part_files(store):
        table = pq.read_table(f, columns=["sample", "controller"])
        done.update(zip(table.column("sample").to_pylist(), table.column("controller").to_pylist(), strict=True))
    return done


def _write_part(store: Path, rows: list[dict[str, Any]], schema: pa.Schema) -> Path:
    pa = _require_pyarrow()
    import pyarrow.parquet as pq

    for row in rows:
        series = row.pop("_series", None)
        if series is not None:
            series.save(store / "series" / row["controller"] / f"sample-{row['sample']:06d}.npz")
    table = pa.Table.from_pylist(rows, schema=schema)
    first = min(row["sample"] for row in rows)
    path = _runs_dir(store) / f"part-{first:06d}-{uuid.uuid4().hex[:12]}.parquet"

    def write(handle: Any) -> None:
        buffer = io.BytesIO()
        pq.write_table(table, buffer)
        handle.write(buffer.getvalue())

    return atomic_write_bytes(path, write)


def _manifest(scenario: Scenario, uncertainty: Uncertainty, seed: int, samples: int, controllers: Sequence[str],
              options: RunOptions, schema: pa.Schema) -> dict[str, Any]:
    tracking, learning = options.windows(scenario.t_final)
    return {
        "format": STORE_FORMAT,
        "scenario": scenario.name, "t_final": scenario.t_final, "dt": scenario.dt,
        "robot": scenario.robot.name, "nominal": scenario.nominal.name,
        "n": scenario.robot.n, "seed": int(seed), "samples": int(samples), "controllers": list(controllers),
        "uncertainty": uncertainty.as_dict(),
        "tracking_window": list(tracking), "learning_window": list(learning),
        "success_bound": options.success_bound,
        "columns": [[f.name, str(f.type)] for f in schema],
    }


_MUST_MATCH = ("format", "scenario", "t_final", "dt", "n", "seed", "uncertainty", "tracking_window",
               "learning_window", "success_bound")


def _open_store(store: Path, manifest: dict[str, Any], resume: bool) -> dict[str, Any]:
    path = store / "campaign.json"
    if path.is_file():
        old = json.loads(path.read_text())
        if not resume and part_files(store):
            raise ConfigurationError(
                f"{store} already holds a campaign ({len(part_files(store))} part files); "
                "pass resume=True (--resume) to finish it, or choose another store")
        if resume:
            diff = [k for k in _MUST_MATCH if old.get(k) != manifest.get(k)]
            if diff:
                detail = "; ".join(f"{k}: stored {old.get(k)!r}, now {manifest.get(k)!r}" for k in diff)
                raise ConfigurationError(f"cannot resume {store}: the campaign differs ({detail})")
            manifest = dict(manifest)
            manifest["samples"] = max(int(old["samples"]), manifest["samples"])
            manifest["controllers"] = list(dict.fromkeys([*old["controllers"], *manifest["controllers"]]))
    atomic_write_text(path, json.dumps(manifest, indent=2))
    return manifest


# ---------------------------------------------------------------------------------------------- summary
@dataclass
class ControllerSummary:
    """Figures of one controller over a campaign.

    Attributes:
        runs: rows stored; successes: rows with ``success``; statuses: count per status.
        success_rate: ``successes / runs``.
        percentiles: ``metric -> {"p5", "p50", "p95", "max"}`` over the runs with status ``"ok"``.
        worst: the ``sample`` ids of the (up to 5) runs with the largest worst-joint ``max_error``.
    """

    runs: int
    successes: int
    statuses: dict[str, int]
    percentiles: dict[str, dict[str, float]]
    worst: list[int]

    @property
    def success_rate(self) -> float:
        return self.successes / self.runs if self.runs else math.nan


@dataclass
class CampaignSummary:
    """What a campaign did and found.

    Attributes:
        store: the store directory.
        samples, seed, controllers: the campaign.
        expected: ``(sample, controller)`` pairs the campaign covers; stored: pairs in the store.
        executed: runs executed by THIS call (``0`` for a complete resumed store).
        skipped: pairs already in the store at the start (resume).
        failures: runs of this call with a status other than ``"ok"``.
        lost_batches: batches that could not be computed (e.g. a task that killed
            workers repeatedly); their pairs are missing and ``resume`` retries them.
        wall_time: total [s]; startup_time: cluster start, connection and the workers' warm-up [s];
            run_time: from the first submission to the last part written [s].
        warm_up_time: the slowest worker's warm-up (part of ``startup_time``) [s].
        workers: worker processes of the cluster; batch_size: samples per task.
        per_controller: ``name -> ControllerSummary`` over the whole store.
        report: the report page, if written.
    """

    store: Path
    samples: int
    seed: int
    controllers: list[str]
    expected: int
    stored: int
    executed: int
    skipped: int
    failures: int
    lost_batches: int
    wall_time: float
    startup_time: float
    run_time: float
    workers: int
    batch_size: int
    per_controller: dict[str, ControllerSummary]
    report: Path | None = None
    warm_up_time: float = 0.0

    @property
    def complete(self) -> bool:
        """Every expected pair is in the store."""
        return self.stored >= self.expected and self.lost_batches == 0

    @property
    def runs_per_second(self) -> float:
        """Runs executed by this call per second of :attr:`run_time`."""
        return self.executed / self.run_time if self.run_time > 0 else math.nan

    def table(self) -> str:
        """A plain-text table: per controller, runs, success rate, statuses, median and p95 worst error."""
        lines = [f"{'controller':<18} {'runs':>6} {'success':>8} {'p50 max|e|':>11} {'p95 max|e|':>11}  statuses"]
        for name, s in self.per_controller.items():
            p = s.percentiles.get("max_error_worst", {})
            lines.append(f"{name:<18} {s.runs:>6} {100 * s.success_rate:>7.1f}% {p.get('p50', math.nan):>11.4g} "
                         f"{p.get('p95', math.nan):>11.4g}  {s.statuses}")
        return "\n".join(lines)


def summarize_store(store: str | os.PathLike[str], controllers: Iterable[str] | None = None,
                    success_bound: float | None = None) -> dict[str, ControllerSummary]:
    """Per-controller figures of a store (success rate, statuses, metric percentiles, worst cases).

    Args:
        store: the campaign directory.
        controllers: which controllers (default: all in the store).
        success_bound: recompute ``success`` with this bound [rad] instead of the stored one.
    """
    table = load_store(store).to_pydict()
    n = json.loads((Path(store) / "campaign.json").read_text())["n"]
    names = list(controllers) if controllers is not None else sorted(set(table.get("controller", [])))
    metric_names = [f"{m}_{j + 1}" for m in PER_JOINT_METRICS for j in range(n)] + list(SCALAR_METRICS)
    out = {}
    rows = len(table.get("sample", []))
    for name in names:
        idx = [i for i in range(rows) if table["controller"][i] == name]
        statuses = {s: sum(table["status"][i] == s for i in idx) for s in STATUSES}
        ok = [i for i in idx if table["status"][i] == "ok"]
        worst_err = {i: max(table[f"max_error_{j + 1}"][i] for j in range(n)) for i in ok}
        if success_bound is None:
            successes = sum(bool(table["success"][i]) for i in idx)
        else:
            successes = sum(run_succeeded(table["status"][i], [table[f"max_error_{j + 1}"][i] for j in range(n)],
                                          success_bound) for i in idx)
        percentiles: dict[str, dict[str, float]] = {}
        columns = {m: [table[m][i] for i in ok] for m in metric_names}
        columns["max_error_worst"] = [worst_err[i] for i in ok]
        for metric, values in columns.items():
            clean = np.array([v for v in values if v is not None], dtype=float)
            if clean.size:
                p5, p50, p95 = np.percentile(clean, [5, 50, 95])
                percentiles[metric] = {"p5": float(p5), "p50": float(p50), "p95": float(p95),
                                       "max": float(clean.max())}
        worst = sorted(ok, key=lambda i: -worst_err[i])[:5]
        out[name] = ControllerSummary(runs=len(idx), successes=int(successes), statuses=statuses,
                                      percentiles=percentiles, worst=[int(table["sample"][i]) for i in worst])
    return out


# ---------------------------------------------------------------------------------------------- report
def write_report(store: str | os.PathLike[str], *, success_bound: float | None = None) -> Path:
    """Write ``STORE/report/index.md`` (PNG figures beside it) and a self-contained ``report.html``.

    Figures: distribution of the worst-joint ``max_error`` per controller (with
    the success bound), success rate and status counts, and the worst cases
    with their sample parameters. Returns the Markdown page.
    """
    import base64

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    store = Path(store)
    manifest = json.loads((store / "campaign.json").read_text())
    bound = manifest["success_bound"] if success_bound is None else success_bound
    summaries = summarize_store(store, success_bound=success_bound)
    table = load_store(store).to_pydict()
    n = manifest["n"]
    folder = store / "report"
    folder.mkdir(parents=True, exist_ok=True)
    figures: list[tuple[str, str]] = []

    def save(fig: Any, name: str, caption: str) -> None:
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        atomic_write_bytes(folder / name, lambda handle: handle.write(buffer.getvalue()))
        figures.append((name, caption))

    fig, ax = plt.subplots(figsize=(7, 4))
    for name in summaries:
        worst = [max(table[f"max_error_{j + 1}"][i] for j in range(n)) for i in range(len(table["sample"]))
                 if table["controller"][i] == name and table["status"][i] == "ok"]
        if worst:
            ax.hist(np.log10(np.maximum(worst, 1e-12)), bins=40, alpha=0.6, label=name)
    ax.axvline(np.log10(bound), color="k", linestyle="--", label=f"bound {bound:g} rad")
    ax.set_xlabel(r"$\log_{10}$ max$_j$ max$_t |e_j|$ over the tracking window [rad]")
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts: no 0.5 runs
    ax.legend()
    save(fig, "max_error.png", "Distribution of the worst-joint tracking error (runs that did not diverge).")

    fig, ax = plt.subplots(figsize=(7, 3.5))
    names = list(summaries)
    bottom = np.zeros(len(names))
    for status in STATUSES:
        counts = np.array([summaries[c].statuses[status] for c in names], dtype=float)
        if status == "ok":
            succ = np.array([summaries[c].successes for c in names], dtype=float)
            ax.bar(names, succ, bottom=bottom, label="ok, success")
            bottom += succ
            counts = counts - succ
            ax.bar(names, counts, bottom=bottom, label="ok, error above bound")
        else:
            ax.bar(names, counts, bottom=bottom, label=status)
        bottom += counts
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=8)
    save(fig, "outcomes.png", "Outcome of every run per controller.")

    lines = [f"# Campaign report: {manifest['scenario']}", "",
             f"Seed {manifest['seed']}, {manifest['samples']} samples, "
             f"controllers {', '.join(manifest['controllers'])}; "
             f"tracking window {manifest['tracking_window']} s. A run **succeeds** when it does not diverge and "
             f"max_j max_t |e_j| over the window <= {bound:g} rad.", "",
             "| controller | runs | success rate | ok | diverged | invalid plant | error | "
             "p50 max-error [rad] | p95 max-error [rad] | max [rad] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in summaries.items():
        p = s.percentiles.get("max_error_worst", {})
        lines.append(f"| {name} | {s.runs} | {100 * s.success_rate:.1f} % | {s.statuses['ok']} | "
                     f"{s.statuses['diverged']} | {s.statuses['invalid_plant']} | {s.statuses['error']} | "
                     f"{p.get('p50', math.nan):.4g} | {p.get('p95', math.nan):.4g} | {p.get('max', math.nan):.4g} |")
    lines += ["", "## Metric percentiles (runs that did not diverge)", ""]
    for name, s in summaries.items():
        lines += [f"### {name}", "", "| metric | p5 | p50 | p95 | max |", "|---|---|---|---|---|"]
        for metric, p in s.percentiles.items():
            lines.append(f"| {metric} | {p['p5']:.4g} | {p['p50']:.4g} | {p['p95']:.4g} | {p['max']:.4g} |")
        lines.append("")
    lines += ["## Worst cases", ""]
    param_cols = [c for c, _ in manifest["columns"] if c.startswith(("link_mass", "base_mass", "disturbance",
                                                                       "delay"))]
    lines += ["| controller | sample | worst max-error [rad] | " + " | ".join(param_cols) + " |",
              "|---|---|---|" + "---|" * len(param_cols)]
    where = {(table["sample"][i], table["controller"][i]): i for i in range(len(table["sample"]))}
    for name, s in summaries.items():
        for sample in s.worst:
            i = where[(sample, name)]
            worst = max(table[f"max_error_{j + 1}"][i] for j in range(n))
            values = " | ".join(f"{table[c][i]:.4g}" for c in param_cols)
            lines.append(f"| {name} | {sample} | {worst:.4g} | {values} |")
    failed = [i for i in range(len(table["sample"])) if table["status"][i] != "ok"][:20]
    if failed:
        lines += ["", "## Failed runs (first 20)", "", "| controller | sample | status | reason |", "|---|---|---|---|"]
        for i in failed:
            reason = (table["reason"][i] or "").replace("|", "/")
            lines.append(f"| {table['controller'][i]} | {table['sample'][i]} | {table['status'][i]} | {reason} |")
    lines += ["", "## Figures", ""]
    for name, caption in figures:
        lines += [f"![{caption}]({name})", "", caption, ""]
    markdown = "\n".join(lines)
    page = atomic_write_text(folder / "index.md", markdown)

    import html

    body = []
    for line in lines:
        if line.startswith("!["):
            name = line[line.rindex("](") + 2:-1]
            data = base64.b64encode((folder / name).read_bytes()).decode()
            body.append(f'<img src="data:image/png;base64,{data}" alt="{html.escape(name)}">')
        elif line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
        elif line.startswith("|---"):
            continue
        elif line.startswith("|"):
            cells = "".join(f"<td>{html.escape(c.strip())}</td>" for c in line.strip("|").split("|"))
            body.append(f"<tr>{cells}</tr>")
        elif line:
            body.append(f"<p>{html.escape(line)}</p>")
    html_text, in_table = [], False
    for item in body:
        if item.startswith("<tr>") and not in_table:
            html_text.append("<table border=1 cellspacing=0 cellpadding=3>")
            in_table = True
        if not item.startswith("<tr>") and in_table:
            html_text.append("</table>")
            in_table = False
        html_text.append(item)
    if in_table:
        html_text.append("</table>")
    atomic_write_text(folder / "report.html", "<!doctype html><meta charset=utf-8><title>campaign report</title>"
                      "<body style='font-family:sans-serif'>" + "\n".join(html_text) + "</body>")
    return page


# ---------------------------------------------------------------------------------------------- campaign
def resolve_scenario(scenario_or_path: Scenario | str | os.PathLike[str]) -> Scenario:
    """A :class:`Scenario` as is, the built-in name ``"paper_two_link"``, or a TOML file (``config.load_scenario``)."""
    if isinstance(scenario_or_path, Scenario):
        return scenario_or_path
    text = os.fspath(scenario_or_path)
    if text == "paper_two_link":
        from .scenarios import paper_two_link

        return paper_two_link()
    if not os.path.isfile(text):
        raise ConfigurationError(f"no scenario file {text!r} (or use the built-in name 'paper_two_link')")
    from .config import load_scenario  # type: ignore[import-not-found,unused-ignore]

    return load_scenario(text)  # type: ignore[no-any-return,unused-ignore]


def _batches(todo: dict[int, list[str]], batch_size: int) -> list[list[tuple[int, list[str]]]]:
    items = sorted(todo.items())
    return [items[k:k + batch_size] for k in range(0, len(items), batch_size)]


def _default_batch_size(samples: int, workers: int) -> int:
    # Enough tasks for balance (>= 4 per worker) and for losing little to a killed worker, at most 8 samples each.
    return max(1, min(8, samples // max(1, 4 * workers)))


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
        batch_size: samples per task (default: ``N / (4 workers)``, between 1 and 8).
        success_bound: [rad], see :class:`RunOptions`.
        tracking_window: a :class:`~ffsr_pin.metrics.Window` or ``(t_start, t_end)`` [s], see :class:`RunOptions`.
        save_series: also store every run's time series.
        report: write the report page at the end.
        simulate_options: passed to :func:`~ffsr_pin.simulation.simulate`.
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
    if not success_bound > 0:
        raise ConfigurationError(f"success_bound must be positive [rad], got {success_bound}")
    controllers = list(dict.fromkeys(controllers))
    if not controllers:
        raise ConfigurationError("a campaign needs at least one controller name")
    scenario = resolve_scenario(scenario_or_path)
    for name in controllers:
        scenario.controller(name)  # refuses an unknown name, listing the registered ones
    uncertainty = Uncertainty() if uncertainty is None else uncertainty
    options = RunOptions(tracking_window=tracking_window, success_bound=float(success_bound),
                         save_series=save_series, simulate_options=dict(simulate_options or {}))
    options.check(scenario.t_final, scenario.dt)  # a window too short for the runs: refused before any run
    _require_pyarrow()
    try:
        import dask
        from distributed import Client, LocalCluster, as_completed
    except ImportError as error:
        raise ImportError(_INSTALL_HINT) from error

    store_path = Path(store)
    schema = store_schema(scenario, uncertainty)
    manifest = _open_store(store_path, _manifest(scenario, uncertainty, seed, samples, controllers, options, schema),
                           resume)
    done = _finished_pairs(store_path)
    todo: dict[int, list[str]] = {}
    for index in range(int(samples)):
        missing = [c for c in controllers if (index, c) not in done]
        if missing:
            todo[index] = missing
    total_runs = sum(len(c) for c in todo.values())
    skipped = samples * len(controllers) - total_runs

    payload = pickle.dumps(scenario, protocol=pickle.HIGHEST_PROTOCOL)
    token = hashlib.sha256(payload).hexdigest()
    executed = failures = lost = 0
    cluster = None
    n_workers = 0
    size = 0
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
            warm = [client.submit(_warm_up, token, payload, uncertainty, int(seed), controllers, options,
                                  workers=[address], allow_other_workers=False, pure=False,
                                  key=f"ffsr-warm-up-{uuid.uuid4().hex[:8]}")
                    for address in client.scheduler_info().get("workers", {})]
            warm_up_time = max((f.result() for f in warm), default=0.0)
            for f in warm:
                f.release()
            size = batch_size or _default_batch_size(len(todo), max(1, n_workers))
            t_run = time.perf_counter()
            futures = [client.submit(_run_batch_task, token, payload, uncertainty, int(seed),
                                     [(i, list(c)) for i, c in batch], options, pure=False,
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
        report=page, warm_up_time=warm_up_time)


# ---------------------------------------------------------------------------------------------- CLI
def add_cli(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``campaign`` sub-command to an ``argparse`` sub-parser group; its ``func`` returns an exit code."""
    import argparse
    parser = subparsers.add_parser(
        "campaign", help="Monte-Carlo robustness campaign on Dask",
        description="Sample the uncertainty of a scenario and run every sample for each controller "
                    "(embedded LocalCluster, or --scheduler tcp://host:port). Results stream into a Parquet store.")
    parser.add_argument("scenario", help="scenario TOML file, or the built-in name paper_two_link")
    parser.add_argument("--samples", type=int, required=True, help="number of samples N")
    parser.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    parser.add_argument("--out", required=True, help="store directory")
    parser.add_argument("--controllers", default="pd,computed_torque",
                        help="comma-separated registered controller names (default pd,computed_torque)")
    parser.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    parser.add_argument("--resume", action="store_true", help="run only the pairs missing from the store")
    parser.add_argument("--workers", type=int, default=None, help="workers of the embedded cluster (default: cores)")
    parser.add_argument("--batch-size", type=int, default=None, help="samples per task")
    parser.add_argument("--uncertainty", default=None,
                        help="TOML file with an [uncertainty] table (or top-level keys), or 'none'")
    parser.add_argument("--success-bound", type=float, default=DEFAULT_SUCCESS_BOUND,
                        help=f"success bound on the worst tracking error [rad] (default {DEFAULT_SUCCESS_BOUND})")
    parser.add_argument("--series", action="store_true", help="also store every run's time series")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    # the top-level flags of ffsr-pin, also accepted after the subcommand (SUPPRESS keeps one given before it)
    parser.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="no progress bar (as --no-progress)")
    parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the traceback of errors")
    parser.set_defaults(func=_cli_campaign)
    return parser


def _load_uncertainty(option: str | None) -> Uncertainty | None:
    if option is None:
        return None
    if option == "none":
        return Uncertainty.none()
    import tomllib

    try:
        with open(option, "rb") as handle:
            data = tomllib.load(handle)
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise ConfigurationError(f"{option}: cannot read the uncertainty file ({error})") from None
    return Uncertainty.from_mapping(data.get("uncertainty", data))


def _cli_campaign(args: argparse.Namespace) -> int:
    import sys

    try:
        summary = run_campaign(
            args.scenario, samples=args.samples, seed=args.seed,
            controllers=[c.strip() for c in args.controllers.split(",") if c.strip()], store=args.out,
            scheduler=args.scheduler, resume=args.resume, workers=args.workers,
            uncertainty=_load_uncertainty(args.uncertainty),
            progress=not (args.no_progress or getattr(args, "quiet", False)),
            batch_size=args.batch_size, success_bound=args.success_bound, save_series=args.series)
    except (FfsrPinError, ImportError) as error:
        if getattr(args, "debug", False):
            raise
        print(f"ffsr-pin: error: {error}", file=sys.stderr)
        return 2
    print(summary.table())
    print(f"{summary.executed} runs executed ({summary.skipped} already stored), {summary.failures} failed, "
          f"{summary.wall_time:.1f} s; store {summary.store}; report {summary.report}")
    if not summary.complete:
        print(f"ffsr-pin: campaign incomplete: {summary.expected - summary.stored} runs missing "
              f"({summary.lost_batches} lost batches); rerun with --resume", file=sys.stderr)
        return 1
    return 0


__all__ = [
    "DEFAULT_SUCCESS_BOUND",
    "CampaignSummary",
    "ControllerSummary",
    "RunOptions",
    "add_cli",
    "load_store",
    "part_files",
    "resolve_scenario",
    "run_batch",
    "run_campaign",
    "run_metrics",
    "run_succeeded",
    "store_schema",
    "summarize_store",
    "write_report",
]
