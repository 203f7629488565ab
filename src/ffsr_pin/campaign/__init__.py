r"""Monte-Carlo robustness campaigns on Dask: sample a scenario's uncertainty, run every sample per controller.

:func:`run_campaign` draws samples ``0 .. N-1`` of an
:class:`~ffsr_pin.scenario.perturbation.Uncertainty` (sample ``i`` depends only on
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
figures of :func:`ffsr_pin.analysis.metrics.summary` flattened per joint
(``max_error_1``, ...). Rows stream to disk as batches finish; the client
holds at most the rows of the batches in flight.

Fault tolerance: a run that diverges is a row with its reason; a lost worker's
batch is recomputed by Dask and written once, when it finishes; an
interrupted campaign keeps every part written, and ``resume=True`` runs only
the missing ``(sample, controller)`` pairs.

The package, by concept: :mod:`~ffsr_pin.campaign.options` (what a run
computes, the success rule), :mod:`~ffsr_pin.campaign.batches` (a task's
runs), :mod:`~ffsr_pin.campaign.store` (the Parquet store and resume),
:mod:`~ffsr_pin.campaign.statistics`, :mod:`~ffsr_pin.campaign.report`
(Markdown, rendered to HTML by Python-Markdown),
:mod:`~ffsr_pin.campaign.scenario` (the scenario and the spreads) and
:mod:`~ffsr_pin.campaign.orchestration` (Dask). The command line is
``ffsr-pin campaign`` (:mod:`ffsr_pin.cli`).
"""

# run_batch_task, warm_up, scenario_from_bytes, default_batch_size: what a worker does, also called in-process by
# the benchmarks and tests (without Dask)
from .batches import WARM_UP_TIME, default_batch_size, run_batch, run_batch_task, scenario_from_bytes, warm_up
from .options import (
    DEFAULT_SUCCESS_BOUND,
    NONDETERMINISTIC_COLUMNS,
    PER_JOINT_METRICS,
    SCALAR_METRICS,
    STATUSES,
    RunOptions,
    run_metrics,
    run_succeeded,
)
from .orchestration import run_campaign
from .report import write_report
from .scenario import load_uncertainty, resolve_scenario, resolve_scenario_and_options
from .statistics import CampaignSummary, ControllerSummary, summarize_store
from .store import STORE_FORMAT, load_store, make_manifest, open_store, part_files, store_schema, write_part

__all__ = [
    "DEFAULT_SUCCESS_BOUND",
    "NONDETERMINISTIC_COLUMNS",
    "PER_JOINT_METRICS",
    "SCALAR_METRICS",
    "STATUSES",
    "STORE_FORMAT",
    "WARM_UP_TIME",
    "CampaignSummary",
    "ControllerSummary",
    "RunOptions",
    "default_batch_size",
    "load_store",
    "load_uncertainty",
    "make_manifest",
    "open_store",
    "part_files",
    "resolve_scenario",
    "resolve_scenario_and_options",
    "run_batch",
    "run_batch_task",
    "run_campaign",
    "run_metrics",
    "run_succeeded",
    "scenario_from_bytes",
    "store_schema",
    "summarize_store",
    "warm_up",
    "write_part",
    "write_report",
]
