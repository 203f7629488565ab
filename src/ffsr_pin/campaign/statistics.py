"""Statistics of a store: success rates, statuses, metric percentiles and worst cases per controller."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .options import PER_JOINT_METRICS, SCALAR_METRICS, STATUSES, run_succeeded
from .store import load_store, read_manifest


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
        vectorize: runs stepped together inside a task (1: one at a time): what was asked.
        stepped_together: runs of THIS call that the batched loop advanced together with others: what was done.
        one_at_a_time: runs of this call that ran alone, counted by the reason they did (:func:`stepping`).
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
    vectorize: int = 1
    stepped_together: int = 0
    one_at_a_time: dict[str, int] = field(default_factory=dict)

    def stepping(self) -> str:
        """How this call's runs were stepped, for the summary line: ``"64 stepped together"``, or with the runs
        that ran one at a time and why (:func:`stepping_text`)."""
        return stepping_text(self.stepped_together, self.one_at_a_time)

    @property
    def complete(self) -> bool:
        """Every expected pair is in the store."""
        return self.stored >= self.expected and self.lost_batches == 0

    @property
    def runs_per_second(self) -> float:
        """Runs executed by this call per second of :attr:`run_time`."""
        return self.executed / self.run_time if self.run_time > 0 else math.nan

    def table(self) -> str:
        """A plain-text table, names over ``[units]``: per controller, runs, success rate, the median and 95th
        percentile of the worst-joint tracking error [mrad], and the count of each outcome."""
        columns = ["runs", "success", "p50 max e", "p95 max e", "ok", "diverged", "invalid plant", "error"]
        units = ["", "[%]", "[mrad]", "[mrad]", "", "", "", ""]
        rows = []
        for name, s in self.per_controller.items():
            p = s.percentiles.get("max_error_worst", {})
            rows.append([name, str(s.runs), f"{100 * s.success_rate:.1f}", f"{1e3 * p.get('p50', math.nan):.4g}",
                         f"{1e3 * p.get('p95', math.nan):.4g}", str(s.statuses["ok"]), str(s.statuses["diverged"]),
                         str(s.statuses["invalid_plant"]), str(s.statuses["error"])])
        header, unit_row = ["controller", *columns], ["", *units]
        widths = [max(len(r[i]) for r in [header, unit_row, *rows]) for i in range(len(header))]

        def line(cells: list[str]) -> str:
            return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                             for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()

        return "\n".join([line(header), line(unit_row), *map(line, rows)])


def stepping(stepped: Iterable[int | None], reasons: Iterable[str | None]) -> tuple[int, dict[str, int]]:
    """``(runs stepped together with others, {reason: runs that ran one at a time})`` from the ``stepped`` and
    ``alone_reason`` columns of a campaign's rows (runs not simulated, ``stepped == 0``, are in neither; a row of
    an earlier store without the columns counts as ``"not recorded (stored by an earlier version)"``)."""
    together = 0
    alone: dict[str, int] = {}
    for count, reason in zip(stepped, reasons, strict=True):
        if count is None:
            reason = "not recorded (stored by an earlier version)"
        elif count > 1:
            together += 1
            continue
        elif count == 0:
            continue
        key = reason or "alone"
        alone[key] = alone.get(key, 0) + 1
    return together, alone


def stepping_text(together: int, alone: dict[str, int]) -> str:
    """``"64 stepped together"``, ``"0 stepped together, 64 one at a time (64: REASON)"``, ... (:func:`stepping`)."""
    if not alone:
        return f"{together} stepped together"
    reasons = "; ".join(f"{count}: {reason}" for reason, count in sorted(alone.items(), key=lambda kv: -kv[1]))
    return f"{together} stepped together, {sum(alone.values())} one at a time ({reasons})"


def summarize_store(store: str | os.PathLike[str], controllers: Iterable[str] | None = None,
                    success_bound: float | None = None) -> dict[str, ControllerSummary]:
    """Per-controller figures of a store (success rate, statuses, metric percentiles, worst cases).

    Args:
        store: the campaign directory.
        controllers: which controllers (default: all in the store).
        success_bound: recompute ``success`` with this bound [rad] instead of the stored one.
    """
    table = load_store(store).to_pydict()
    n = read_manifest(store)["n"]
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
