"""The comparison table: one formatter (ffsr_pin.analysis.tables) for `ffsr-pin simulate/compare` and the examples.

The table states the unit of every column and the windows its figures come
from; its numbers are the summaries' (errors scaled to mrad), checked
against the metrics computed directly; the CLI prints exactly that table.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

import ffsr_pin
from ffsr_pin import cli, metrics, tables
from test_cli import SHORT, run
from test_plots_figures import synthetic_result

UNIT = re.compile(r"\[[^\]]+\]$")


def cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def test_table_states_units_windows_and_values() -> None:
    result = synthetic_result(3)
    text = tables.comparison_table({"fake": metrics.summary(result)})
    lines = text.splitlines()
    header = cells(lines[0])
    assert header[0] == "controller" and all(UNIT.search(title) for title in header[1:]), header
    table_lines = [line for line in lines if line.startswith("|")]
    assert all(line.count("|") == len(header) + 1 for line in table_lines), "a '|' inside a cell breaks the table"
    row = dict(zip(header, cells(table_lines[2]), strict=True))
    window = metrics.TRACKING_WINDOW
    start, end = metrics.window_bounds(result, window)
    rms = [float(v) for v in row["RMS e [mrad]"].split("/")]
    assert np.allclose(rms, 1e3 * metrics.rms_error(result, window), rtol=5e-3)  # 3 significant digits, in mrad
    peak = [float(v) for v in row["max abs(e) [mrad]"].split("/")]
    assert np.allclose(peak, 1e3 * metrics.max_error(result, window), rtol=5e-3)
    assert row["final lambda_hat [-]"] == "-"  # not logged
    assert f"tracking window [{start:g}, {end:g}] s" in lines[-1]
    assert "learning window [2, 10] s" in lines[-1]


def test_cli_prints_the_shared_table(tmp_path: Path, capsys) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    code, out, _ = run(capsys, "--quiet", "compare", str(scenario), "--controllers", "pd,computed_torque",
                       "--out", str(tmp_path / "cmp"))
    assert code == 0
    summaries = {name: metrics.summary(ffsr_pin.SimulationResult.load(tmp_path / "cmp" / f"{name}.npz"))
                 for name in ("pd", "computed_torque")}
    assert tables.terminal_table(summaries) in out  # the short form on the terminal
    assert tables.comparison_table(summaries) in (tmp_path / "cmp" / "comparison.md").read_text()  # the long form
    assert not hasattr(cli, "TABLE_COLUMNS")  # one formatter, in the library
