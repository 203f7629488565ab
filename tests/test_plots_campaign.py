"""The campaign report's histograms count runs: integer tick labels only."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ffsr_pin import campaign
from ffsr_pin.scenario.presets import paper_two_link


def test_campaign_histograms_have_integer_counts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib.pyplot as plt

    scenario = dataclasses.replace(paper_two_link(), t_final=0.2)
    store = tmp_path / "store"
    campaign.run_campaign(scenario, samples=3, seed=4, controllers=["pd"], store=store, workers=1, progress=False)
    figures: list[Any] = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (figures.append(fig), close(fig)))
    campaign.write_report(store)
    axes = [ax for fig in figures if fig is not None for ax in fig.get_axes() if ax.get_ylabel() == "runs"]
    assert len(axes) == 2  # the error histogram and the outcome bars
    for ax in axes:
        low, high = ax.get_ylim()
        ticks = [v for v in ax.get_yticks() if low - 1e-9 <= v <= high + 1e-9]
        assert len(ticks) >= 2 and np.allclose(ticks, np.round(ticks)), ticks  # 3 runs: 0, 1, 2, 3; never 0.5


def test_campaign_report_page_is_rendered_markdown(tmp_path: Path) -> None:
    """report.html is the Markdown of index.md rendered: header cells, emphasis, escaped reasons, inline figures."""
    pytest.importorskip("pyarrow")
    from ffsr_pin.scenario.perturbation import Uncertainty

    scenario = dataclasses.replace(paper_two_link(), t_final=0.2)
    options = campaign.RunOptions()
    (row,) = campaign.run_batch(scenario, Uncertainty(), 3, [(0, ["pd"])], options)
    failed = dict(row, sample=1, status="error", success=False, reason="ValueError: a < b & c | d")
    schema = campaign.store_schema(scenario, Uncertainty())
    store = tmp_path / "store"
    campaign.open_store(store, campaign.make_manifest(scenario, Uncertainty(), 3, 2, ["pd"], options, schema), False)
    campaign.write_part(store, [row, failed], schema)
    campaign.write_report(store)
    page = (store / "report" / "report.html").read_text()
    markdown_text = (store / "report" / "index.md").read_text()
    assert "**succeeds**" in markdown_text and "<strong>succeeds</strong>" in page and "**" not in page
    # the tables: summary, how the runs were stepped (both one at a time), percentiles of pd, worst cases, failed runs
    assert page.count("<table>") == markdown_text.count("\n|---") == 5
    assert "0 runs were stepped together with others" in markdown_text
    assert "| 2 | --vectorize 1 (one at a time, as asked) |" in markdown_text
    assert "<th>controller</th>" in page and "<td>pd</td>" in page
    assert "a &lt; b &amp; c / d" in page and "a < b" not in page
    assert page.count('src="data:image/png;base64,') == 2 and 'src="max_error.png"' not in page


def test_campaign_report_speaks_in_mrad_with_shared_bins_and_only_the_outcomes_that_occurred(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("pyarrow")
    import matplotlib.pyplot as plt

    from ffsr_pin.campaign.statistics import CampaignSummary
    from ffsr_pin.scenario.perturbation import Uncertainty

    scenario = dataclasses.replace(paper_two_link(), t_final=0.2)
    options = campaign.RunOptions()
    (row,) = campaign.run_batch(scenario, Uncertainty(), 3, [(0, ["pd"])], options)
    rows = [dict(row, sample=i, controller=name, max_error_1=error, max_error_2=error / 2, success=error < 0.1)
            for name, errors in (("pd", [0.3, 0.5, 0.9]), ("robust", [0.002, 0.004, 0.05]))
            for i, error in enumerate(errors)]
    schema = campaign.store_schema(scenario, Uncertainty())
    store = tmp_path / "store"
    campaign.open_store(store, campaign.make_manifest(scenario, Uncertainty(), 3, 3, ["pd", "robust"], options, schema),
                         False)
    campaign.write_part(store, rows, schema)
    figures: list[Any] = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (figures.append(fig), close(fig)))
    campaign.write_report(store)
    histogram, outcomes = (fig for fig in figures if fig is not None)
    (ax,) = histogram.get_axes()
    edges = {tuple(np.round([p.get_x() for p in container.patches], 12)) for container in ax.containers}
    assert len(ax.containers) == 2 and len(edges) == 1  # one set of bins for both controllers
    assert "[mrad]" in ax.get_xlabel() and not ax.get_legend() and histogram.legends  # the legend off the axes
    labels = {text.get_text() for legend in outcomes.legends for text in legend.get_texts()}
    assert labels == {"ok, success", "ok, error above bound"}  # no diverged / invalid plant / error: none occurred
    page = (store / "report" / "index.md").read_text()
    assert "p50 max e [mrad]" in page and "| max_error_1 | mrad | " in page and "[rad]" not in page
    summaries = campaign.summarize_store(store)
    text = CampaignSummary.table(argparse.Namespace(per_controller=summaries))  # type: ignore[arg-type]
    assert "{" not in text and "[mrad]" in text.splitlines()[1]
    pd_row = text.splitlines()[2].split()
    assert pd_row[0] == "pd" and float(pd_row[3]) == pytest.approx(500.0)  # p50 of 0.3, 0.5, 0.9 rad in mrad
