"""Plots are written headless and atomically from a result's arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ffsr_pin import ConfigurationError, plots
from ffsr_pin.results import SimulationResult


def fake_result(n: int = 2, with_f: bool = True) -> SimulationResult:
    t = np.linspace(0.0, 1.0, 101)
    q_ref = np.sin(t)[:, None] * np.ones(n)
    arrays = {"t": t, "q": q_ref * 0.9, "q_ref": q_ref, "tau": np.cos(t)[:, None] * np.ones(n),
              "base_position": np.zeros((101, 3)), "base_quaternion": np.tile([0.0, 0.0, 0.0, 1.0], (101, 1))}
    if with_f:
        arrays["f"], arrays["f_hat"] = q_ref, 0.8 * q_ref
    return SimulationResult(arrays, {"controller": "fake"})


def test_paper_figures_written(tmp_path: Path) -> None:
    paths = plots.paper_figures(fake_result(), tmp_path, prefix="x_")
    names = sorted(p.name for p in paths)
    assert "x_fig1_model.png" in names and "x_fig5_torque_joint2.png" in names and "x_base.png" in names
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind


def test_missing_f_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="record_f"):
        plots.plot_model_estimate(fake_result(with_f=False), tmp_path / "f.png")
    assert len(plots.paper_figures(fake_result(with_f=False), tmp_path)) == 6
