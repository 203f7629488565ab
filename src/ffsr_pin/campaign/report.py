"""The report of a store: ``index.md`` with PNG figures beside it, and a self-contained ``report.html``."""

from __future__ import annotations

import base64
import html
import io
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..results import atomic_write_bytes, atomic_write_text
from .options import STATUSES
from .statistics import stepping, summarize_store
from .store import load_store, read_manifest

#: (unit, scale from the stored SI value) of a store's metric columns, by name without the joint suffix; joint
#: errors in mrad as everywhere else (revolute joints).
METRIC_UNITS: dict[str, tuple[str, float]] = {
    "rms_error": ("mrad", 1e3), "max_error": ("mrad", 1e3), "iae": ("rad s", 1.0), "max_torque": ("N m", 1.0),
    "torque_variation": ("N m", 1.0), "model_error": ("-", 1.0), "torque_energy": ("N^2 m^2 s", 1.0),
    "momentum_drift": ("-", 1.0), "final_lambda_hat": ("-", 1.0),
}


def _metric_unit(metric: str) -> tuple[str, float]:
    base = metric.removesuffix("_worst").rstrip("0123456789").removesuffix("_")
    return METRIC_UNITS.get(base, ("?", 1.0))


def write_report(store: str | os.PathLike[str], *, success_bound: float | None = None) -> Path:
    """Write ``STORE/report/index.md`` (PNG figures beside it) and a self-contained ``report.html``.

    Figures: distribution of the worst-joint ``max_error`` per controller (with
    the success bound), success rate and status counts, and the worst cases
    with their sample parameters. Returns the Markdown page.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    store = Path(store)
    manifest = read_manifest(store)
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

    save(_error_figure(plt, table, summaries, n, bound), "max_error.png",
         "Distribution of the worst-joint tracking error (runs that did not diverge), the same bins for every "
         "controller.")
    save(_outcome_figure(plt, summaries), "outcomes.png", "Outcome of every run per controller.")
    lines = [*_summary_lines(manifest, summaries, bound), *_stepping_lines(table), *_percentile_lines(summaries),
             *_worst_case_lines(manifest, table, summaries, n), *_failure_lines(table), "", "## Figures", ""]
    for name, caption in figures:
        lines += [f"![{caption}]({name})", "", caption, ""]
    page = atomic_write_text(folder / "index.md", "\n".join(lines))
    atomic_write_text(folder / "report.html", render_html(lines, folder))
    return page


def _worst_error(table: dict[str, list[Any]], n: int, i: int) -> float:
    """Run ``i``'s worst-joint ``max_error`` [rad]."""
    return max(table[f"max_error_{j + 1}"][i] for j in range(n))


def _error_figure(plt: Any, table: dict[str, list[Any]], summaries: dict[str, Any], n: int, bound: float) -> Any:
    """Histogram of log10 of the worst-joint ``max_error`` [mrad] per controller (runs that did not diverge)."""
    from matplotlib.ticker import MaxNLocator

    worst_by_controller = {}
    for name in summaries:
        worst = [_worst_error(table, n, i) for i in range(len(table["sample"]))
                 if table["controller"][i] == name and table["status"][i] == "ok"]
        if worst:
            worst_by_controller[name] = np.log10(np.maximum(1e3 * np.asarray(worst), 1e-9))  # [mrad]
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    if worst_by_controller:  # one set of bins for every controller, so that the bars compare
        pooled = np.concatenate(list(worst_by_controller.values()))
        low, high = float(pooled.min()), float(pooled.max())
        pad = 0.05 if high > low else 0.5
        bins = np.linspace(low - pad, high + pad, 41).tolist()
        for name, logs in worst_by_controller.items():
            ax.hist(logs, bins=bins, alpha=0.6, label=name)
    ax.axvline(np.log10(1e3 * bound), color="k", linestyle="--", label=f"success bound {1e3 * bound:g} mrad")
    ax.set_xlabel(r"$\log_{10}$ of max$_j$ max$_t |e_j|$ over the tracking window [mrad]")
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts: no 0.5 runs
    fig.legend(loc="outside lower center", ncol=4, fontsize=8, frameon=False)  # off the data
    return fig


def _outcome_figure(plt: Any, summaries: dict[str, Any]) -> Any:
    """Stacked bars of the runs' outcomes (success, error above the bound, each failure status) per controller."""
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
    names = list(summaries)
    bottom = np.zeros(len(names))
    categories: list[tuple[str, np.ndarray]] = []
    for status in STATUSES:
        counts = np.array([summaries[c].statuses[status] for c in names], dtype=float)
        if status == "ok":
            succ = np.array([summaries[c].successes for c in names], dtype=float)
            categories += [("ok, success", succ), ("ok, error above bound", counts - succ)]
        else:
            categories.append((status.replace("_", " "), counts))
    for label, counts in categories:
        if counts.any():  # only the outcomes that occurred
            ax.bar(names, counts, bottom=bottom, label=label)
            bottom += counts
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    fig.legend(loc="outside right center", fontsize=8, frameon=False)
    return fig


def _summary_lines(manifest: dict[str, Any], summaries: dict[str, Any], bound: float) -> list[str]:
    """The title, the campaign's description and the table of outcomes per controller."""
    lines = [f"# Campaign report: {manifest['scenario']}", "",
             f"Seed {manifest['seed']}, {manifest['samples']} samples, "
             f"controllers {', '.join(manifest['controllers'])}; "
             f"tracking window {manifest['tracking_window']} s. A run **succeeds** when it does not diverge and "
             f"max_j max_t |e_j| over the window <= {1e3 * bound:g} mrad.", "",
             "| controller | runs [-] | success rate [%] | ok [-] | diverged [-] | invalid plant [-] | error [-] | "
             "p50 max e [mrad] | p95 max e [mrad] | max e [mrad] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in summaries.items():
        p = s.percentiles.get("max_error_worst", {})
        lines.append(f"| {name} | {s.runs} | {100 * s.success_rate:.1f} | {s.statuses['ok']} | "
                     f"{s.statuses['diverged']} | {s.statuses['invalid_plant']} | {s.statuses['error']} | "
                     f"{1e3 * p.get('p50', math.nan):.4g} | {1e3 * p.get('p95', math.nan):.4g} | "
                     f"{1e3 * p.get('max', math.nan):.4g} |")
    return lines


def _stepping_lines(table: dict[str, list[Any]]) -> list[str]:
    """How many runs were stepped together, and why the others ran one at a time."""
    unknown = [None] * len(table["sample"])  # a store of an earlier version has no such columns
    together, alone = stepping(table.get("stepped", unknown), table.get("alone_reason", unknown))
    lines = ["", "## How the runs were stepped", "",
             f"{together} runs were stepped together with others (`--vectorize`, "
             "`ffsr_pin.sim.batch.simulate_batch`), "
             f"{sum(alone.values())} ran one at a time."]
    if alone:
        lines += ["", "| runs one at a time | why |", "|---|---|"]
        lines += [f"| {count} | {reason.replace('|', '/')} |" for reason, count in
                  sorted(alone.items(), key=lambda kv: -kv[1])]
    return lines


def _percentile_lines(summaries: dict[str, Any]) -> list[str]:
    """The percentiles of every metric per controller, in the metrics' units."""
    lines = ["", "## Metric percentiles (runs that did not diverge)", ""]
    for name, s in summaries.items():
        lines += [f"### {name}", "", "| metric | unit | p5 | p50 | p95 | max |", "|---|---|---|---|---|---|"]
        for metric, p in s.percentiles.items():
            unit, scale = _metric_unit(metric)
            lines.append(f"| {metric} | {unit} | {scale * p['p5']:.4g} | {scale * p['p50']:.4g} | "
                         f"{scale * p['p95']:.4g} | {scale * p['max']:.4g} |")
        lines.append("")
    return lines


def _worst_case_lines(manifest: dict[str, Any], table: dict[str, list[Any]], summaries: dict[str, Any],
                      n: int) -> list[str]:
    """The worst runs of every controller with their drawn masses, disturbance and delay."""
    lines = ["## Worst cases", ""]
    param_cols = [c for c, _ in manifest["columns"] if c.startswith(("link_mass", "base_mass", "disturbance",
                                                                       "delay"))]
    lines += ["| controller | sample | worst max e [mrad] | " + " | ".join(param_cols) + " |",
              "|---|---|---|" + "---|" * len(param_cols)]
    where = {(table["sample"][i], table["controller"][i]): i for i in range(len(table["sample"]))}
    for name, s in summaries.items():
        for sample in s.worst:
            i = where[(sample, name)]
            values = " | ".join(f"{table[c][i]:.4g}" for c in param_cols)
            lines.append(f"| {name} | {sample} | {1e3 * _worst_error(table, n, i):.4g} | {values} |")
    return lines


def _failure_lines(table: dict[str, list[Any]]) -> list[str]:
    """The first 20 runs that did not end ``ok``, with their reasons (none: no lines)."""
    failed = [i for i in range(len(table["sample"])) if table["status"][i] != "ok"][:20]
    if not failed:
        return []
    lines = ["", "## Failed runs (first 20)", "", "| controller | sample | status | reason |", "|---|---|---|---|"]
    for i in failed:
        reason = (table["reason"][i] or "").replace("|", "/")
        lines.append(f"| {table['controller'][i]} | {table['sample'][i]} | {table['status'][i]} | {reason} |")
    return lines


def render_html(lines: list[str], folder: Path) -> str:
    """One self-contained HTML page from the report's Markdown ``lines`` (figures in ``folder``, inlined).

    Converted by Python-Markdown (with its ``tables`` extension). The text of
    the report (scenario names, failure reasons) is escaped first, so that a
    ``<`` in a reason is shown, not parsed; figures become ``data:`` URIs so
    the page needs no file beside it.
    """
    import markdown

    source = []
    for line in lines:
        if line.startswith("!["):
            caption, name = line[2:].split("](", 1)
            data = base64.b64encode((folder / name[:-1]).read_bytes()).decode()
            source.append(f"![{html.escape(caption)}](data:image/png;base64,{data})")
        else:
            source.append(html.escape(line, quote=False))
    body = markdown.markdown("\n".join(source), extensions=["tables"], output_format="html")
    return ("<!doctype html><meta charset=utf-8><title>campaign report</title>"
            "<style>body{font-family:sans-serif} table{border-collapse:collapse} "
            "td,th{border:1px solid #999;padding:3px 6px}</style><body>" + body + "</body>")
