"""Outputs in the task's terms, as a control researcher reads them: the terminal table in at most 100
columns with a unit under every header, task-space runs led by the end-effector error [mm] and the base
rotation [rad], the end-effector path on equal axes over its reference, the recommended preset drawn on top,
per-joint grids for any n."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from ffsr_pin.analysis import metrics, plots, tables
from ffsr_pin.control.task_space.metrics import task_summary
from ffsr_pin.results import SimulationResult
from test_plots_figures import Drawn, _renderer, synthetic_result


def task_result(radius: float = 0.1, wiggle: float = 1e-7, controller: str = "task") -> SimulationResult:
    """A 7-joint run whose hand follows a circle of ``radius`` [m] in the x-z plane, off by ``wiggle`` [m] along y,
    while the base turns about z by up to 0.01 rad."""
    result = synthetic_result(7, controller=controller)
    t = result["t"]
    angle = 2 * np.pi * t / t[-1]
    p_ref = np.column_stack([0.5 + radius * np.cos(angle), np.zeros_like(t), 1.0 + radius * np.sin(angle)])
    p = p_ref + np.column_stack([np.zeros_like(t), wiggle * np.sin(9 * angle), np.zeros_like(t)])
    yaw = 0.01 * np.sin(angle / 2) ** 2
    quaternion = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.sin(yaw / 2), np.cos(yaw / 2)])
    arrays = dict(result.arrays, ee_position=p, ee_position_ref=p_ref, base_quaternion=quaternion)
    return SimulationResult(arrays, {"controller": controller, "momentum_drift": 1e-12, "wall_time": 1.0})


def summary(result: SimulationResult) -> dict:
    out = metrics.summary(result)
    if "ee_position" in result:
        out["task"] = task_summary(result)
    return out


def test_terminal_table_fits_100_columns_with_a_unit_under_every_header() -> None:
    long_name = "a_controller_name_20"
    for summaries in ({long_name: summary(synthetic_result(7)), "pd": summary(synthetic_result(7, seed=1))},
                      {long_name: summary(task_result())}):
        text = tables.terminal_table(summaries)
        lines = text.splitlines()
        assert max(len(line) for line in lines) <= tables.TERMINAL_WIDTH, text
        names, units = re.split(r"\s{2,}", lines[0].strip()), re.split(r"\s{2,}", lines[1].strip())
        assert names[0] == "controller" and len(units) == len(names) - 1  # a unit under every figure
        assert all(u.startswith("[") and u.endswith("]") for u in units)


def test_terminal_table_shows_the_worst_joint_in_mrad() -> None:
    result = synthetic_result(7)
    text = tables.terminal_table({"fake": summary(result)})
    row = text.splitlines()[2].split()
    worst = 1e3 * max(metrics.max_error(result, metrics.TRACKING_WINDOW))
    assert row[0] == "fake" and float(row[2]) == pytest.approx(worst, rel=5e-3)  # max e [mrad], worst joint
    assert "[mrad]" in text.splitlines()[1]


def test_task_space_tables_lead_with_hand_error_in_mm_and_base_rotation_in_rad() -> None:
    result = task_result(wiggle=2e-4)
    text = tables.terminal_table({"task": summary(result)})
    names, units = (re.split(r"\s{2,}", line.strip()) for line in text.splitlines()[:2])
    row = text.splitlines()[2].split()
    assert names[1:4] == ["ee RMS", "ee max", "base rot"] and units[:3] == ["[mm]", "[mm]", "[rad]"]
    settled = result["t"] >= 0.3 * result["t"][-1]
    error = np.linalg.norm(result["ee_position_ref"] - result["ee_position"], axis=1)
    assert float(row[2]) == pytest.approx(1e3 * error[settled].max(), rel=5e-3)  # ee max [mm]
    assert float(row[3]) == pytest.approx(0.01, rel=5e-3)  # base rot [rad]: the yaw's peak
    long = tables.task_table({"task": summary(result)})
    assert long.splitlines()[0].split("|")[2].strip() == "ee error RMS, settled [mm]"


def test_end_effector_path_on_equal_axes_over_its_reference(tmp_path: Path) -> None:
    figures = Drawn()
    patch = figures.record()
    try:
        plots.plot_ee_path(task_result(), tmp_path / "ee_path.png")
    finally:
        patch.undo()
    fig = figures["ee_path.png"]
    (ax,) = fig.get_axes()
    spans = [np.diff(limits)[0] for limits in (ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d())]
    assert np.allclose(spans, spans[0]) and spans[0] >= 0.2  # the 10 cm circle and the 1e-7 m wiggle at one scale
    assert [line.get_label() for line in ax.get_lines()][:1] == ["reference $p_{ref}$"]
    fig.draw(_renderer(fig))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        assert axis.get_offset_text().get_text() == ""  # nothing to collide with the axis label


def test_recommended_preset_is_drawn_on_top(tmp_path: Path) -> None:
    figures = Drawn()
    patch = figures.record()
    try:
        plots.comparison_figures({"robust": synthetic_result(2, seed=1, controller="robust"),
                                  "paper": synthetic_result(2, seed=2, controller="paper")}, tmp_path)
    finally:
        patch.undo()
    for name in ("compare_torques.png", "compare_errors.png"):
        for ax in figures[name].get_axes():
            lines = {line.get_label(): line for line in ax.get_lines()}
            assert lines["robust"].get_zorder() > lines["paper"].get_zorder(), name


def test_grids_for_any_n_and_the_papers_figures_for_two_joints(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    def drop(fig: object, path: object) -> Path:  # which files, not their pixels: no rendering
        plots._pyplot().close(fig)
        return Path(str(path))

    monkeypatch.setattr(plots, "_save", drop)
    seven = {p.name for p in plots.paper_figures(synthetic_result(7), tmp_path / "n7")}
    assert not any(name.startswith(("fig2", "fig3", "fig4", "fig5")) for name in seven), seven
    assert {"tracking.png", "torques.png", "errors.png"} <= seven
    two = {p.name for p in plots.paper_figures(synthetic_result(2), tmp_path / "n2")}
    assert {"fig2_tracking_joint1.png", "fig5_torque_joint2.png"} <= two and "tracking.png" not in two
    task = {p.name for p in plots.paper_figures(task_result(), tmp_path / "task")}
    assert "errors.png" not in task and "tracking.png" not in task  # the law tracks the hand, not q_ref
