"""The examples run headless (smoke tests): the README's main job writes everything it promises."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

import ffsr_pin
from ffsr_pin import metrics

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from acceptance import PAPER_RUN_LIMITS  # noqa: E402  (our acceptance criteria, not the library's)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load_example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_two_link_example_writes_results_figures_metrics_and_playback(tmp_path: Path, capsys) -> None:
    example = load_example("two_link")
    assert example.main(["--out", str(tmp_path), "--quiet"]) == 0
    printed = capsys.readouterr().out
    controllers = ["paper", "robust", "model_free", "nn_nominal", "pd", "computed_torque"]
    for name in controllers:
        result = ffsr_pin.SimulationResult.load(tmp_path / f"{name}.npz")
        assert result["t"][-1] == 10.0 and np.isfinite(result["tau"]).all()
        model_based = name != "pd"  # PD has no model term and no Lambda to define f
        assert ("f" in result) == model_based and ("f_hat" in result) == model_based
    for figure in ("fig1_model", "fig2_tracking_joint1", "fig3_tracking_joint2", "fig4_torque_joint1",
                   "fig5_torque_joint2", "errors", "base"):
        assert (tmp_path / f"robust_{figure}.png").stat().st_size > 1000
    table = json.loads((tmp_path / "metrics.json").read_text())
    assert set(controllers) <= set(table["controllers"])
    # the acceptance criteria (benchmarks/acceptance.py) on the figures the example saved
    assert metrics.within_limits(table["figures_robust"], PAPER_RUN_LIMITS)["all"]
    assert metrics.within_limits(table["figures_model_free"], PAPER_RUN_LIMITS)["all"]  # without any model
    assert (tmp_path / "playback.html").stat().st_size > 100_000
    # every controller overlaid in one figure per quantity
    assert (tmp_path / "compare_errors.png").stat().st_size > 1000
    assert (tmp_path / "compare_torques.png").stat().st_size > 1000
    # the tables `ffsr-pin compare` prints and writes (ffsr_pin.analysis.tables), from the saved runs
    from ffsr_pin.analysis.tables import comparison_table, terminal_table

    summaries = {name: metrics.summary(ffsr_pin.SimulationResult.load(tmp_path / f"{name}.npz"))
                 for name in controllers}
    assert terminal_table(summaries) in printed
    assert comparison_table(summaries) in (tmp_path / "comparison.md").read_text()
