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

__all__ = ["JOINT_COLUMNS", "TABLE_COLUMNS", "TASK_COLUMNS", "TERMINAL_WIDTH", "comparison_table", "task_table",
           "terminal_table"]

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


def comparison_table(summaries: Mapping[str, Mapping[str, Any]], *, exclude: tuple[str, ...] = ()) -> str:
    """The Markdown table of ``summaries`` (``controller -> metrics.summary(result)``), one row per controller,
    and a last line stating the windows.

    Missing figures (e.g. no network, no ``lambda_hat``) are ``-``. ``exclude``: summary keys whose columns are
    left out (e.g. ``("wall_time",)`` for a table that must not change from run to run).
    """
    columns = [column for column in TABLE_COLUMNS if column[1] not in exclude]
    header = ["controller"] + [title for title, _, _ in columns]
    rows = [[name] + [_cell(summary.get(key), scale) for _, key, scale in columns]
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


# ---------------------------------------------------------------------------- the terminal's short form
#: The width the terminal table and its note keep to.
TERMINAL_WIDTH = 100
#: (name, unit, summary key, scale) of :func:`terminal_table` for joint-space runs: each figure the worst joint's.
JOINT_COLUMNS: tuple[tuple[str, str, str, float], ...] = (
    ("RMS e", "mrad", "rms_error", 1e3),
    ("max e", "mrad", "max_error", 1e3),
    ("IAE", "rad s", "iae", 1.0),
    ("max tau", "N m", "max_torque", 1.0),
    ("TV tau", "N m", "torque_variation", 1.0),
    ("NN err", "-", "model_error", 1.0),
    ("drift", "-", "momentum_drift", 1.0),
    ("wall", "s", "wall_time", 1.0),
)
#: (name, unit, summary key (``task.KEY``: of the summary's ``"task"`` entry,
#: :func:`ffsr_pin.control.task_space.metrics.task_summary`), scale) of :func:`terminal_table` for task-space runs.
TASK_COLUMNS: tuple[tuple[str, str, str, float], ...] = (
    ("ee RMS", "mm", "task.ee_error_rms_settled", 1e3),
    ("ee max", "mm", "task.ee_error_max_settled", 1e3),
    ("base rot", "rad", "task.base_rotation", 1.0),
    ("base shift", "mm", "task.base_translation", 1e3),
    ("ee travel", "mm", "task.ee_travel", 1e3),
    ("max tau", "N m", "max_torque", 1.0),
    ("drift", "-", "momentum_drift", 1.0),
    ("wall", "s", "wall_time", 1.0),
)


def _lookup(summary: Mapping[str, Any], key: str) -> Any:
    value: Any = summary
    for part in key.split("."):
        value = value.get(part) if isinstance(value, Mapping) else None
    return value


def _worst(value: Any, scale: float) -> str:
    if value is None:
        return "-"
    if isinstance(value, (list, tuple)):
        value = max(abs(v) for v in value) if value else None
        if value is None:
            return "-"
    return f"{scale * value:.3g}"


def terminal_table(summaries: Mapping[str, Mapping[str, Any]], *, exclude: tuple[str, ...] = ()) -> str:
    """The short form of :func:`comparison_table` for a terminal (at most :data:`TERMINAL_WIDTH` columns for
    controller names up to 20 characters): plain text, a row of names over a row of ``[units]``, each per-joint
    figure the worst joint's (largest over the joints), and a last line saying where the figures come from.

    Task-space runs (every summary with a ``"task"`` entry) lead with the end-effector error [mm] over the
    settled part of the run and the base rotation [rad] (:data:`TASK_COLUMNS`); joint-space runs show the
    joint tracking error [mrad] (:data:`JOINT_COLUMNS`). The per-joint long form is
    :func:`comparison_table` (``comparison.md``). ``exclude``: summary keys whose columns are left out.
    """
    task = bool(summaries) and all("task" in s for s in summaries.values())
    columns = [c for c in (TASK_COLUMNS if task else JOINT_COLUMNS) if c[2] not in exclude]
    names = ["controller", *(c[0] for c in columns)]
    units = ["", *(f"[{c[1]}]" for c in columns)]
    rows = [[name, *(_worst(_lookup(s, key), scale) for _, _, key, scale in columns)]
            for name, s in summaries.items()]
    widths = [max(len(r[i]) for r in [names, units, *rows]) for i in range(len(names))]

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths,
                                                                                          strict=True))).rstrip()

    if task:
        first = next(iter(summaries.values()))["task"]
        note = (f"ee = end-effector position error |p_ref - p| over the last {1 - first['settle_fraction']:.0%} of "
                "the run; base rot / shift = largest base rotation angle / translation from the start; "
                "max tau = largest joint torque.")
    else:
        note = (f"Worst joint of each figure (per joint: the long table); e = q_d - q over the tracking window "
                f"{_window(summaries, 'tracking')}, NN err over the learning window {_window(summaries, 'learning')}, "
                "IAE and max tau over the whole run.")
    return "\n".join([line(names), line(units), *map(line, rows), "", *_wrap(note)])


def _wrap(text: str) -> list[str]:
    """``text`` in lines of at most :data:`TERMINAL_WIDTH`, never broken inside a window ``[a, b]``."""
    import re
    import textwrap

    glued = re.sub(r"\[([^\]]*?), ([^\]]*?)\]", "[\\1,\0\\2]", text)  # NUL: not a space, so no break there
    return [line.replace("\0", " ") for line in textwrap.wrap(glued, TERMINAL_WIDTH)]


#: (column header with unit, key of the summary's ``"task"`` entry, scale) of :func:`task_table`.
TASK_TABLE_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("ee error RMS, settled [mm]", "ee_error_rms_settled", 1e3),
    ("ee error max, settled [mm]", "ee_error_max_settled", 1e3),
    ("ee error max [mm]", "ee_error_max", 1e3),
    ("ee orientation error max, settled [mrad]", "ee_orientation_error_max_settled", 1e3),
    ("base rotation max [rad]", "base_rotation", 1.0),
    ("base translation max [mm]", "base_translation", 1e3),
    ("ee travel [mm]", "ee_travel", 1e3),
    ("max abs(tau) [N m]", "max_torque", 1.0),
)


def task_table(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """The Markdown table of the task-space figures (the ``"task"`` entry of each summary), one row per controller,
    and a line saying over what they are taken. Rows without a ``"task"`` entry are left out."""
    task = {name: s["task"] for name, s in summaries.items() if "task" in s}
    header = ["controller"] + [title for title, _, _ in TASK_TABLE_COLUMNS]
    rows = [[name] + [_cell(figures.get(key), scale) for _, key, scale in TASK_TABLE_COLUMNS]
            for name, figures in task.items()]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    fraction = float(next(iter(task.values()))["settle_fraction"]) if task else 0.3
    note = (f"ee error = |p_ref - p| of the end effector; settled: over the last {1 - fraction:.0%} of the run; "
            "base rotation and translation: largest change from the start; ee travel: largest distance of the "
            "hand from its start.")
    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|", *map(line, rows), "", note])
