"""The campaign report's histograms count runs: integer tick labels only."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ffsr_pin import campaign
from ffsr_pin.scenarios import paper_two_link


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
