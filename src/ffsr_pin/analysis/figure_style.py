"""How every figure of the package is drawn and written: matplotlib's headless backend, a grid of panels sharing
the time axis, one legend outside the axes, PNG written atomically (:mod:`ffsr_pin.analysis.plots`,
:mod:`ffsr_pin.planning.figures`)."""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..results import atomic_write_bytes

TIME_LABEL = "time t [s]"


def pyplot() -> Any:
    """matplotlib.pyplot with the headless ``Agg`` backend (imported on first use: ``import ffsr_pin`` stays light)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_png(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as PNG (110 dpi) at ``path`` atomically, close it in pyplot, return the path."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    pyplot().close(fig)
    data = buffer.getvalue()
    return atomic_write_bytes(path, lambda handle: handle.write(data), suffix=".png")


def panel_figure(panels: int, *, width: float = 7.0, panel_height: float = 2.1,
                 title: str | None = None) -> tuple[Any, list[Any]]:
    """A figure with ``panels`` axes in a grid (one column up to three, else two), constrained layout.

    Returns the figure and the ``panels`` axes in reading order (unused grid cells removed).
    """
    plt = pyplot()
    cols = 1 if panels <= 3 else 2
    rows = math.ceil(panels / cols)
    fig, grid = plt.subplots(rows, cols, sharex=True, squeeze=False, layout="constrained",
                             figsize=(width if cols == 1 else 1.6 * width, panel_height * rows + 0.9))
    axes = list(grid.ravel())
    for ax in axes[panels:]:
        ax.remove()
    axes = axes[:panels]
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    for ax in axes[-cols:]:
        ax.set_xlabel(TIME_LABEL)
        ax.xaxis.set_tick_params(labelbottom=True)
    if cols == 2 and panels % 2 == 1 and panels > 1:  # the last row is half empty: label the panel above it too
        axes[-2].set_xlabel(TIME_LABEL)
        axes[-2].xaxis.set_tick_params(labelbottom=True)
    if title:
        fig.suptitle(title)
    return fig, axes


def outside_legend(fig: Any, axes: Sequence[Any]) -> None:
    """One legend for the figure, outside (below) the axes, with the labelled lines of all panels."""
    seen: dict[str, Any] = {}
    for ax in axes:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(text, handle)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncol=min(len(seen), 5), fontsize=8,
                   frameon=False)
