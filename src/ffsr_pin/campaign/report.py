"""The report of a store: ``index.md`` with PNG figures beside it, and a self-contained ``report.html``."""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..results import atomic_write_bytes, atomic_write_text
from .options import STATUSES
from .statistics import stepping, summarize_store
from .store import load_store


def write_report(store: str | os.PathLike[str], *, success_bound: float | None = None) -> Path:
    """Write ``STORE/report/index.md`` (PNG figures beside it) and a self-contained ``report.html``.

    Figures: distribution of the worst-joint ``max_error`` per controller (with
    the success bound), success rate and status counts, and the worst cases
    with their sample parameters. Returns the Markdown page.
    """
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
    unknown = [None] * len(table["sample"])  # a store of an earlier version has no such columns
    together, alone = stepping(table.get("stepped", unknown), table.get("alone_reason", unknown))
    lines += ["", "## How the runs were stepped", "",
              f"{together} runs were stepped together with others (`--vectorize`, "
              "`ffsr_pin.sim.batch.simulate_batch`), "
              f"{sum(alone.values())} ran one at a time."]
    if alone:
        lines += ["", "| runs one at a time | why |", "|---|---|"]
        lines += [f"| {count} | {reason.replace('|', '/')} |" for reason, count in
                  sorted(alone.items(), key=lambda kv: -kv[1])]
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
    text = "\n".join(lines)
    page = atomic_write_text(folder / "index.md", text)
    atomic_write_text(folder / "report.html", render_html(lines, folder))
    return page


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
