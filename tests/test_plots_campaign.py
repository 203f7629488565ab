"""The campaign report's histograms count runs: integer tick labels only."""

from __future__ import annotations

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
    campaign._open_store(store, campaign._manifest(scenario, Uncertainty(), 3, 2, ["pd"], options, schema), False)
    campaign._write_part(store, [row, failed], schema)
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
