r"""Figures of a closed-loop run, equivalent to the paper's Figures 1-5, written as PNG.

matplotlib is imported inside the functions with the headless ``Agg`` backend, so
``import ffsr_pin`` stays light. Every figure is written atomically (temporary
file, then rename) with :func:`ffsr_pin.results.atomic_write_bytes`.

* :func:`plot_model_estimate` -- Figure 1: true :math:`f` and the estimate :math:`\hat f` per joint [N m].
* :func:`plot_tracking` -- Figures 2-3: :math:`q_i` and :math:`q_{di}` for one joint [rad];
  :func:`plot_tracking_all` every joint.
* :func:`plot_torque` -- Figures 4-5: :math:`\tau_i` for one joint [N m]; :func:`plot_torques_all` every joint.
* :func:`plot_errors` -- tracking errors :math:`|e_i| = |q_{di} - q_i|` of every joint [mrad] (log scale), the
  unit of every table.
* :func:`plot_base` -- base position [m] and attitude (rotation vector) [rad].
* :func:`paper_figures` -- all of the above for one result into a directory.
* :func:`comparison_figures` -- several controllers overlaid: tracking errors and torques per joint.

How they are drawn, as a control paper prints them:

* every axis is labelled with its quantity and unit, ``time t [s]`` below;
* legends sit outside the axes (below them), never on the data;
* one panel per joint, every joint, in a grid (two columns beyond three
  joints); joint units assume revolute joints ([rad], [N m]);
* error plots use a log axis whose range comes from the tracking window
  (:data:`ffsr_pin.analysis.metrics.TRACKING_WINDOW` of the run): from half the 5th percentile of
  :math:`|e|` over that window to twice the largest :math:`|e|` of the run.
  So the plot spends its height on the error after the transient; the start,
  where :math:`e(0) = 0`, and zero crossings run off the bottom edge;
* a run with events (:attr:`ffsr_pin.SimulationResult.events`: payload change, capture, release,
  switch) has a dotted vertical line at each, labelled ``event: KIND`` in the legend.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..control.task_space.metrics import SETTLE_FRACTION
from ..exceptions import ConfigurationError
from ..results import SimulationResult
from . import metrics
from .figure_style import TIME_LABEL as TIME_LABEL  # re-exported: the time axis of every figure

# The figure helpers under this module's own names: its figures save through `_save` (the figure tests wrap it to
# see every figure a public function draws).
from .figure_style import outside_legend as _legend
from .figure_style import panel_figure as _figure
from .figure_style import pyplot as _pyplot
from .figure_style import save_png as _save

#: The recommended preset: drawn on top of the others, in black, in the comparison figures.
RECOMMENDED = "robust"
#: Percentile of |e| over the tracking window that sets the bottom of an error axis (see the module doc).
ERROR_FLOOR_PERCENTILE = 5.0


def _label(result: SimulationResult, label: str | None) -> str:
    return label if label is not None else str(result.meta.get("controller", "controller"))


def _mark_events(results: Sequence[SimulationResult], axes: Sequence[Any]) -> None:
    """A dotted vertical line at every event of ``results`` (``result.events``) on each axis, labelled by kind."""
    seen: set[tuple[float, str]] = set()
    for result in results:
        for event in getattr(result, "events", []):
            seen.add((float(event["time"]), str(event["kind"])))
    for t_event, kind in sorted(seen):
        for ax in axes:
            ax.axvline(t_event, color="0.35", ls=":", lw=1.0, label=f"event: {kind}")


def _error_limits(results: Sequence[SimulationResult], errors: Sequence[np.ndarray]) -> tuple[float, float]:
    """``(bottom, top)`` of a log error axis, in the unit of ``errors``: see the module doc."""
    after, peak = [], 0.0
    for result, e in zip(results, errors, strict=True):
        t = np.asarray(result["t"], dtype=float)
        values = e[metrics.TRACKING_WINDOW.mask(t, "tracking window")].ravel()
        after.append(values[values > 0])
        peak = max(peak, float(np.max(e)) if e.size else 0.0)
    positive = np.concatenate(after) if after else np.empty(0)
    if peak <= 0 or not positive.size:
        return 1e-12, 1.0
    bottom = 0.5 * float(np.percentile(positive, ERROR_FLOOR_PERCENTILE))
    return bottom, max(2.0 * peak, 10.0 * bottom)


def _check_joint(result: SimulationResult, joint: int) -> None:
    if not 0 <= joint < result.n:
        raise ConfigurationError(f"joint must be in [0, {result.n}), got {joint}")


# ---------------------------------------------------------------------------- one run
def plot_model_estimate(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    r"""Figure 1: true :math:`f = M^*\ddot q_r + C^*\dot q_r` and :math:`\hat f` per joint [N m], every joint.

    Raises:
        ConfigurationError: the result has no ``f`` (run with ``record_f=True``) or no ``f_hat``.
    """
    if "f" not in result or "f_hat" not in result:
        raise ConfigurationError("plot_model_estimate needs arrays 'f' (record_f=True) and 'f_hat'")
    t, f, f_hat = result["t"], result["f"], result["f_hat"]
    fig, axes = _figure(result.n, title=f"Model term f and its estimate ({_label(result, label)})")
    for i, ax in enumerate(axes):
        ax.plot(t, f[:, i], "k-", lw=1.2, label="f (true)")
        ax.plot(t, f_hat[:, i], "r--", lw=1.0, label=rf"$\hat f$ ({_label(result, label)})")
        ax.set_ylabel(f"model term $f_{{{i + 1}}}$ [N m]")
    _mark_events([result], axes)
    _legend(fig, axes)
    return _save(fig, path)


def plot_tracking(result: SimulationResult, path: str | os.PathLike[str], joint: int, *,
                  label: str | None = None) -> Path:
    """Figures 2-3: position of ``joint`` (0-based) and its desired value [rad]."""
    _check_joint(result, joint)
    t = result["t"]
    fig, (ax,) = _figure(1, panel_height=2.6, title=f"Tracking of joint {joint + 1}")
    ax.plot(t, result["q_ref"][:, joint], "k-", lw=1.2, label="desired $q_d$")
    ax.plot(t, result["q"][:, joint], "r--", lw=1.0, label=f"actual $q$ ({_label(result, label)})")
    ax.set_ylabel(f"joint position $q_{{{joint + 1}}}$ [rad]")
    _mark_events([result], [ax])
    _legend(fig, [ax])
    return _save(fig, path)


def plot_tracking_all(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """Position and desired position of every joint [rad], one panel per joint."""
    t = result["t"]
    fig, axes = _figure(result.n, title=f"Tracking ({_label(result, label)})")
    for i, ax in enumerate(axes):
        ax.plot(t, result["q_ref"][:, i], "k-", lw=1.2, label="desired $q_d$")
        ax.plot(t, result["q"][:, i], "r--", lw=1.0, label=f"actual $q$ ({_label(result, label)})")
        ax.set_ylabel(f"$q_{{{i + 1}}}$ [rad]")
    _mark_events([result], axes)
    _legend(fig, axes)
    return _save(fig, path)


def plot_torque(result: SimulationResult, path: str | os.PathLike[str], joint: int, *,
                label: str | None = None) -> Path:
    """Figures 4-5: torque of ``joint`` (0-based) [N m]."""
    _check_joint(result, joint)
    fig, (ax,) = _figure(1, panel_height=2.6, title=f"Control torque of joint {joint + 1}")
    ax.plot(result["t"], result["tau"][:, joint], "b-", lw=0.8, label=rf"$\tau$ ({_label(result, label)})")
    ax.set_ylabel(rf"joint torque $\tau_{{{joint + 1}}}$ [N m]")
    _mark_events([result], [ax])
    _legend(fig, [ax])
    return _save(fig, path)


def plot_torques_all(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """Torque of every joint [N m], one panel per joint."""
    fig, axes = _figure(result.n, title=f"Control torques ({_label(result, label)})")
    for i, ax in enumerate(axes):
        ax.plot(result["t"], result["tau"][:, i], "b-", lw=0.8, label=rf"$\tau$ ({_label(result, label)})")
        ax.set_ylabel(rf"$\tau_{{{i + 1}}}$ [N m]")
    _mark_events([result], axes)
    _legend(fig, axes)
    return _save(fig, path)


def plot_errors(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """Tracking errors ``|e_i|`` [mrad] of every joint, one log panel per joint (range: see the module doc)."""
    return _error_figure({_label(result, label): result}, path,
                         title=f"Tracking errors ({_label(result, label)})")


def plot_base(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """Base position [m] and attitude as a rotation vector [rad] (reaction to the arm's motion)."""
    from scipy.spatial.transform import Rotation

    t = result["t"]
    rotvec = Rotation.from_quat(result["base_quaternion"]).as_rotvec()  # scipy uses [x, y, z, w]
    fig, (ax1, ax2) = _figure(2, title=f"Base motion ({_label(result, label)})")
    for k, axis in enumerate("xyz"):
        ax1.plot(t, result["base_position"][:, k], lw=1.0, label=f"{axis} component")
        ax2.plot(t, rotvec[:, k], lw=1.0, label=f"{axis} component")
    ax1.set_ylabel("base position $p$ [m]")
    ax2.set_ylabel(r"base attitude $\theta$ [rad]" "\n(rotation vector)")
    _mark_events([result], [ax1, ax2])
    _legend(fig, [ax1, ax2])
    return _save(fig, path)


def paper_figures(result: SimulationResult, directory: str | os.PathLike[str], *, prefix: str = "",
                  label: str | None = None) -> list[Path]:
    """Figure 1 (only if ``f`` and ``f_hat`` exist), the tracking and torque figures, errors and base motion in
    ``directory``: for two joints the paper's ``<prefix>fig1_model.png``, ``fig2_tracking_joint1.png``,
    ``fig3_tracking_joint2.png``, ``fig4_torque_joint1.png``, ``fig5_torque_joint2.png``; for any other
    number of joints ``tracking.png`` and ``torques.png`` (every joint, one panel each); then ``errors.png``
    and ``base.png``. A task-space run (``ee_position`` recorded) gets only Figure 1, ``torques.png`` and
    ``base.png``: its law tracks the end effector, not ``q_ref`` (see :func:`task_space_figures`)."""
    out = Path(directory)
    paths = []
    if "f" in result and "f_hat" in result:
        paths.append(plot_model_estimate(result, out / f"{prefix}fig1_model.png", label=label))
    task = "ee_position" in result  # a task-space law tracks the hand, not q_ref: no joint-tracking figures
    if result.n == 2 and not task:  # the paper's Figures 2-5, one joint each
        for j in range(2):
            paths.append(plot_tracking(result, out / f"{prefix}fig{2 + j}_tracking_joint{j + 1}.png", j, label=label))
        for j in range(2):
            paths.append(plot_torque(result, out / f"{prefix}fig{4 + j}_torque_joint{j + 1}.png", j, label=label))
    else:  # any other n: every joint in one grid
        if not task:
            paths.append(plot_tracking_all(result, out / f"{prefix}tracking.png", label=label))
        paths.append(plot_torques_all(result, out / f"{prefix}torques.png", label=label))
    if not task:
        paths.append(plot_errors(result, out / f"{prefix}errors.png", label=label))
    paths.append(plot_base(result, out / f"{prefix}base.png", label=label))
    return paths


# ---------------------------------------------------------------------------- several runs
def _error_figure(results: Mapping[str, SimulationResult], path: str | os.PathLike[str], *, title: str) -> Path:
    runs = list(results.values())
    n = runs[0].n
    errors = [1e3 * np.abs(np.asarray(r["q_ref"]) - np.asarray(r["q"])) for r in runs]  # [mrad], as every table
    bottom, top = _error_limits(runs, errors)
    fig, axes = _figure(n, title=title)
    for (name, result), e in zip(results.items(), errors, strict=True):
        style = {"color": "k", "zorder": 3, "lw": 1.1} if name == RECOMMENDED else {"lw": 0.9}
        for i, ax in enumerate(axes):
            ax.semilogy(result["t"], np.maximum(e[:, i], 0.1 * bottom), label=name, **style)
    for i, ax in enumerate(axes):
        ax.set_ylim(bottom, top)
        ax.set_ylabel(f"$|e_{{{i + 1}}}|$ [mrad]")
    _mark_events(runs, axes)
    _legend(fig, axes)
    return _save(fig, path)


def comparison_figures(results: dict[str, SimulationResult], directory: str | os.PathLike[str]) -> list[Path]:
    """Overlay several runs of one scenario (``label -> result``): ``compare_errors.png`` (``|e_i|`` [mrad],
    log scale, range as :func:`plot_errors`) and ``compare_torques.png`` (``tau_i`` [N m]), one panel per
    joint, every joint; the :data:`RECOMMENDED` preset drawn on top, in black. Runs of task-space laws get
    ``compare_ee_error.png`` (:func:`plot_ee_errors`) instead of ``compare_errors.png``."""
    if not results:
        raise ConfigurationError("comparison_figures needs at least one result")
    out = Path(directory)
    if all("ee_position" in r and "ee_position_ref" in r for r in results.values()):  # task-space laws: the hand
        paths = [plot_ee_errors(results, out / "compare_ee_error.png")]
    else:
        paths = [_error_figure(results, out / "compare_errors.png", title="Tracking errors")]
    n = next(iter(results.values())).n
    fig, axes = _figure(n, title="Control torques")
    for name, result in results.items():
        on_top = name == RECOMMENDED  # drawn above the others, black: the others' chatter does not hide it
        for i, ax in enumerate(axes):
            ax.plot(result["t"], result["tau"][:, i], lw=1.1 if on_top else 0.8, label=name,
                    **({"color": "k", "zorder": 3} if on_top else {"alpha": 0.8}))
    for i, ax in enumerate(axes):
        ax.set_ylabel(rf"$\tau_{{{i + 1}}}$ [N m]")
    _mark_events(list(results.values()), axes)
    _legend(fig, axes)
    paths.append(_save(fig, out / "compare_torques.png"))
    return paths



# ---------------------------------------------------------------------------- task space
def _base_angle(result: SimulationResult) -> np.ndarray:
    from ..control.task_space.metrics import base_rotation_angle

    return base_rotation_angle(result)


def _equal_limits(points: np.ndarray, floor: float) -> tuple[np.ndarray, float]:
    """Centre ``(3,)`` and half-width [m] of a cube holding ``points`` ``(N, 3)``, at least ``floor`` wide."""
    low, high = points.min(axis=0), points.max(axis=0)
    return (low + high) / 2, max(float((high - low).max()) / 2 * 1.08, floor)


def plot_ee_path(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """End-effector path in 3D [m] (world) over the reference path (arrays ``ee_position``, ``ee_position_ref``),
    on equal axes: a circle looks like a circle, and a deviation looks as small as it is (its size is in the
    title; ``ee_error.png`` draws it over time).

    Raises:
        ConfigurationError: the result has no end-effector arrays (not a task-space run).
    """
    _check_task(result)
    plt = _pyplot()
    p, p_ref = np.asarray(result["ee_position"]), np.asarray(result["ee_position_ref"])
    deviation = float(np.linalg.norm(p_ref - p, axis=1).max())
    fig = plt.figure(figsize=(6.4, 5.6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.plot(p_ref[:, 0], p_ref[:, 1], p_ref[:, 2], "-", color="0.6", lw=4.0, label="reference $p_{ref}$")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "r-", lw=1.2, label=f"actual $p$ ({_label(result, label)})")
    ax.scatter(*p[0], color="g", s=25, depthshade=False, label="start", zorder=5)
    centre, half = _equal_limits(np.vstack([p, p_ref]), floor=0.01)  # at least a 2 cm cube: a still hand
    for axis, setter, c in zip("xyz", (ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - half, c + half)
        getattr(ax, f"{axis}axis").get_major_formatter().set_useOffset(False)  # no offset text to collide with
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("world x [m]", labelpad=8)
    ax.set_ylabel("world y [m]", labelpad=8)
    ax.set_zlabel("world z [m]", labelpad=8)
    ax.set_title(f"End-effector path (largest deviation {1e3 * deviation:.3g} mm)")
    fig.legend(loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    return _save(fig, path)


def plot_ee_error(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """End-effector position error ``|p_ref - p|`` [mm] (log scale), the orientation error [rad] below it when
    controlled (log scale), and the base rotation angle [rad] (``|log(R_b(0)^T R_b(t))|``, linear) at the bottom.
    A log axis's bottom: half the 5th percentile of the positive values over the settled part of the run."""
    _check_task(result)
    t = np.asarray(result["t"])
    error = 1e3 * np.linalg.norm(result["ee_position_ref"] - result["ee_position"], axis=1)
    panels: list[tuple[str, np.ndarray, str]] = [("end-effector error $|p_{ref} - p|$ [mm]", error, "b")]
    if "ee_rotation_ref" in result and np.isfinite(result["ee_rotation_ref"]).all():
        import pinocchio as pin

        angle = np.array([np.linalg.norm(pin.log3(a @ b.T)) for a, b in zip(result["ee_rotation_ref"],
                                                                             result["ee_rotation"], strict=True)])
        panels.append(("orientation error [rad]", angle, "m"))
    fig, axes = _figure(len(panels) + 1, title=f"End-effector error and base rotation ({_label(result, label)})")
    axes[-1].plot(t, _base_angle(result), "k-", lw=0.9)  # linear: an attitude, not an error
    axes[-1].set_ylabel(r"base rotation $|\log(R_b(0)^T R_b)|$ [rad]")
    for ax, (ylabel, values, color) in zip(axes[:-1], panels, strict=True):
        settled = values[(t >= t[0] + SETTLE_FRACTION * (t[-1] - t[0])) & (values > 0)]
        floor = 0.5 * float(np.percentile(settled, ERROR_FLOOR_PERCENTILE)) if settled.size else 1e-12
        ax.semilogy(t, np.maximum(values, 0.1 * floor), "-", color=color, lw=0.9)
        ax.set_ylim(bottom=floor)
        ax.set_ylabel(ylabel)
    _mark_events([result], axes)
    _legend(fig, axes)
    return _save(fig, path)


def plot_ee_errors(results: Mapping[str, SimulationResult], path: str | os.PathLike[str]) -> Path:
    """End-effector position error ``|p_ref - p|`` [mm] of several task-space runs over time, one curve each (log
    scale; the bottom from the settled part of the runs, as :func:`plot_ee_error`)."""
    runs = list(results.values())
    for result in runs:
        _check_task(result)
    errors = [1e3 * np.linalg.norm(r["ee_position_ref"] - r["ee_position"], axis=1) for r in runs]
    settled = [e[(np.asarray(r["t"]) >= r["t"][0] + SETTLE_FRACTION * (r["t"][-1] - r["t"][0])) & (e > 0)]
               for r, e in zip(runs, errors, strict=True)]
    positive = np.concatenate(settled) if settled else np.empty(0)
    floor = 0.5 * float(np.percentile(positive, ERROR_FLOOR_PERCENTILE)) if positive.size else 1e-12
    fig, (ax,) = _figure(1, panel_height=3.0, title="End-effector error")
    for (name, result), e in zip(results.items(), errors, strict=True):
        style = {"color": "k", "zorder": 3, "lw": 1.1} if name == RECOMMENDED else {"lw": 0.9}
        ax.semilogy(result["t"], np.maximum(e, 0.1 * floor), label=name, **style)
    ax.set_ylim(bottom=floor)
    ax.set_ylabel("end-effector error $|p_{ref} - p|$ [mm]")
    _mark_events(runs, [ax])
    _legend(fig, [ax])
    return _save(fig, path)


def plot_base_attitude(results: dict[str, SimulationResult], path: str | os.PathLike[str]) -> Path:
    """Base attitude change ``|log(R_b(0)^T R_b(t))|`` [rad] over time, one curve per run (log scale)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.4), layout="constrained")
    for name, result in results.items():
        ax.semilogy(result["t"], np.maximum(_base_angle(result), 1e-12), lw=1.0, label=name)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("base rotation angle [rad]")
    ax.set_title("Base attitude change")
    _mark_events(list(results.values()), [ax])
    _legend(fig, [ax])
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def task_space_figures(result: SimulationResult, directory: str | os.PathLike[str], *, prefix: str = "",
                       label: str | None = None) -> list[Path]:
    """``<prefix>ee_path.png``, ``ee_error.png`` and ``base_attitude.png`` of a task-space run."""
    out = Path(directory)
    return [plot_ee_path(result, out / f"{prefix}ee_path.png", label=label),
            plot_ee_error(result, out / f"{prefix}ee_error.png", label=label),
            plot_base_attitude({_label(result, label): result}, out / f"{prefix}base_attitude.png")]


def _check_task(result: SimulationResult) -> None:
    if "ee_position" not in result or "ee_position_ref" not in result:
        raise ConfigurationError("needs arrays 'ee_position' and 'ee_position_ref' (a task-space controller's run)")
