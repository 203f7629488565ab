"""Figures as a control paper prints them, checked on the matplotlib figures before they are written.

``plots._save`` is wrapped to keep every figure a public function draws; the
checks read the axes: labels with a unit in brackets, one panel per joint
(n = 7 gives 7), legends whose boxes overlap no axes (so they cannot cover
data), error axes whose range comes from the error after the transient.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ffsr_pin import metrics, plots
from ffsr_pin.results import SimulationResult

UNIT = re.compile(r"\[[^\]]+\]")


def synthetic_result(n: int, *, duration: float = 10.0, seed: int = 0, controller: str = "fake") -> SimulationResult:
    """A run whose error is zero at t = 0, large during a 1 s transient, then 1e-3..3e-3 rad."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, int(duration * 100) + 1)
    q_ref = np.sin(np.outer(t, 1.0 + np.arange(n)) + rng.uniform(0, 1, n))
    transient = np.where(t < 1.0, 0.5 * np.sin(np.pi * t), 0.0)  # e(0) = 0, up to 0.5 rad
    steady = np.where(t >= 1.0, 1e-3 * (2.0 + np.sin(7.0 * t)), 0.0)  # in [1e-3, 3e-3] rad
    e = (transient + steady)[:, None] * np.ones(n)
    arrays = {"t": t, "q": q_ref - e, "q_ref": q_ref, "tau": np.cos(np.outer(t, np.ones(n))) * (1 + np.arange(n)),
              "base_position": 0.01 * np.outer(t, [1.0, 0.5, 0.0]),
              "base_quaternion": np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1)),
              "f": q_ref, "f_hat": 0.9 * q_ref}
    return SimulationResult(arrays, {"controller": controller})


class Drawn(dict):
    """``file name -> matplotlib Figure`` of every figure written inside :meth:`record` (laid out by savefig)."""

    def record(self) -> Any:
        save = plots._save

        def keep(fig: Any, path: Any) -> Path:
            self[Path(path).name] = fig
            return save(fig, path)  # closing it in pyplot leaves the Figure usable (see _renderer)

        patch = pytest.MonkeyPatch()
        patch.setattr(plots, "_save", keep)
        return patch


def _renderer(fig: Any) -> Any:
    """A renderer for ``fig`` laid out as written (pyplot's close left it without its canvas)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


@pytest.fixture
def drawn() -> Any:
    figures = Drawn()
    patch = figures.record()
    yield figures
    patch.undo()


@pytest.fixture(scope="module", params=[2, 7], ids=["n2", "n7"])
def every_figure(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Drawn:
    """Every figure of :func:`plots.paper_figures` and :func:`plots.comparison_figures` for n joints."""
    n = request.param
    figures = Drawn()
    patch = figures.record()
    try:
        folder = tmp_path_factory.mktemp(f"figures{n}")
        plots.paper_figures(synthetic_result(n), folder, prefix="one_")
        plots.comparison_figures({"a": synthetic_result(n, seed=1, controller="a"),
                                  "b": synthetic_result(n, seed=2, controller="b")}, folder)
    finally:
        patch.undo()
    return figures


def test_every_axis_names_its_quantity_and_unit(every_figure: Drawn) -> None:
    for name, fig in every_figure.items():
        axes = fig.get_axes()
        assert axes, name
        for ax in axes:
            ylabel = ax.get_ylabel()
            assert UNIT.search(ylabel) and re.search(r"[A-Za-z$]", ylabel.split("[")[0]), (name, ylabel)
        # the bottom panel of every column says time and its unit
        columns: dict[float, Any] = {}
        for ax in axes:
            box = ax.get_position()
            if box.x0 not in columns or box.y0 < columns[box.x0].get_position().y0:
                columns[box.x0] = ax
        for ax in columns.values():
            assert ax.get_xlabel() == "time t [s]", (name, ax.get_xlabel())


def test_legends_cover_no_axes(every_figure: Drawn) -> None:
    for name, fig in every_figure.items():
        renderer = _renderer(fig)
        legends = list(fig.legends) + [ax.get_legend() for ax in fig.get_axes() if ax.get_legend() is not None]
        assert legends, f"{name} has no legend"
        for legend in legends:
            box = legend.get_window_extent(renderer)
            for ax in fig.get_axes():
                assert not box.overlaps(ax.get_window_extent(renderer)), f"{name}: the legend covers an axes"


def test_joint_panels(every_figure: Drawn, tmp_path: Path) -> None:
    n = len(every_figure["compare_torques.png"].get_axes())
    if n == 2:  # two joints: Figures 2-5 cover them, no grids of every joint
        assert "one_tracking.png" not in every_figure and "one_torques.png" not in every_figure
        return
    assert n == 7
    figures = every_figure
    for name in ("one_fig1_model.png", "one_tracking.png", "one_torques.png", "one_errors.png",
                 "compare_errors.png", "compare_torques.png"):
        axes = figures[name].get_axes()
        assert len(axes) == 7, (name, len(axes))
        assert [ax.get_ylabel().split("[")[0].count(str(j + 1)) > 0 for j, ax in enumerate(axes)] == [True] * 7
        assert all(len(ax.get_lines()) >= 1 for ax in axes)


def test_error_axes_span_the_error_after_the_transient(tmp_path: Path, drawn: Drawn) -> None:
    result = synthetic_result(3)
    plots.plot_errors(result, tmp_path / "e.png")
    e = 1e3 * np.abs(result["q_ref"] - result["q"])  # [mrad], the unit of the error axes
    assert np.all(e[0] == 0.0)  # the run starts on the reference
    window = metrics.TRACKING_WINDOW.mask(np.asarray(result["t"]))
    for ax in drawn["e.png"].get_axes():
        assert ax.get_yscale() == "log"
        bottom, top = ax.get_ylim()
        # the bottom sits just below the error after the transient (not at the e(0) = 0 floor), the top above the peak
        assert 0.1 * e[window].min() <= bottom <= e[window].min(), (bottom, e[window].min())
        assert top >= e.max()
        assert np.log10(top / bottom) < 4.0  # about three decades: 1 to 500 mrad, no more
