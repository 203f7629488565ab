r"""The comparison table of closed-loop runs: one formatter for ``ffsr-pin simulate/compare`` and the examples.

:func:`comparison_table` turns the summaries of :func:`ffsr_pin.analysis.metrics.summary`
(one per controller) into a Markdown table (readable as plain text too; no
``|`` inside a cell, so it renders as a table) with
the unit of every column in its header, per-joint values joined by ``/``
(joint 1 first), followed by one line naming the windows the figures are
taken over (from the summaries' ``"windows"``, i.e.
:class:`ffsr_pin.analysis.metrics.Window`).

Columns (:data:`TABLE_COLUMNS`): the tracking error :math:`e = q_d - q` in
mrad (RMS and max over the tracking window), IAE :math:`\int |e_i| dt` over
the run [rad s], torque peak [N m] and :math:`\int \lVert\tau\rVert^2 dt`
[N² m² s] over the run, total variation of :math:`\tau` over the tracking
window [N m], the network's relative model error over the learning window, the learning ratio
(:func:`ffsr_pin.analysis.metrics.learning_ratio`: f-hat's error over the nominal term's own, model-assisted laws),
the final :math:`\hat\lambda`, the relative momentum drift and the wall time
[s]. Joint units assume revolute joints (a prismatic joint's error is in mm
and its force in N).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["TABLE_COLUMNS", "comparison_table"]

#: (column header with unit, summary key, scale applied to the value) of :func:`comparison_table`.
TABLE_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("RMS e [mrad]", "rms_error", 1e3),
    ("max abs(e) [mrad]", "max_error", 1e3),
    ("IAE [rad s]", "iae", 1.0),
    ("max abs(tau) [N m]", "max_torque", 1.0),
    ("int tau^T tau dt [N^2 m^2 s]", "torque_energy", 1.0),
    ("TV(tau) [N m]", "torque_variation", 1.0),
    ("NN error [-]", "model_error", 1.0),
    ("f_hat err / nominal err [-]", "learning_ratio", 1.0),
    ("final lambda_hat [-]", "final_lambda_hat", 1.0),
    ("momentum drift [-]", "momentum_drift", 1.0),
    ("wall [s]", "wall_time", 1.0),
)


def _cell(value: Any, scale: float) -> str:
    if value is None:
        return "-"
    if isinstance(value, (list, tuple)):
        return "/".join(f"{scale * v:.3g}" for v in value)
    return f"{scale * value:.3g}"


def _window(summaries: Mapping[str, Mapping[str, Any]], name: str) -> str:
    spans = {tuple(s["windows"][name]) for s in summaries.values() if "windows" in s and name in s["windows"]}
    if not spans:
        return "?"
    return " or ".join(f"[{a:g}, {b:g}] s" for a, b in sorted(spans))


def comparison_table(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """The Markdown table of ``summaries`` (``controller -> metrics.summary(result)``), one row per controller,
    and a last line stating the windows.

    Missing figures (e.g. no network, no ``lambda_hat``) are ``-``.
    """
    header = ["controller"] + [title for title, _, _ in TABLE_COLUMNS]
    rows = [[name] + [_cell(summary.get(key), scale) for _, key, scale in TABLE_COLUMNS]
            for name, summary in summaries.items()]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    note = (f"e = q_d - q, per joint j1/j2/...; RMS e, max abs(e) and TV(tau) over the tracking window "
            f"{_window(summaries, 'tracking')}; NN error (relative RMS of f_hat vs f) over the learning window "
            f"{_window(summaries, 'learning')}; f_hat err / nominal err (< 1: the network learned beyond the nominal "
            f"model) over the learning window; IAE, max abs(tau) and int tau^T tau dt over the whole run.")
    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|", *map(line, rows), "",
                      note])
