"""Figures of a plan and its replay (PNG, written atomically like every figure of :mod:`ffsr_pin.analysis.plots`).

* :func:`plot_plan_base_attitude` -- base rotation [rad] over time: planned (knots), replayed, and each baseline;
* :func:`plot_plan_hand` -- the goal frame's distance to the goal [m] over time, the same runs;
* :func:`plot_plan_torques` -- replayed and planned torques per joint [N m] against the limits;
* :func:`plot_capture_momentum` -- a capture approach: the momentum of robot plus target through the capture.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..analysis.figure_style import outside_legend, panel_figure, pyplot, save_png
from ..control.task_space.metrics import base_rotation_angle
from ..results import SimulationResult
from .problem import Plan

_FLOOR = 1e-12  # log axes: exact zeros drawn at this value
_BASELINE_COLORS = ("tab:orange", "tab:green", "tab:red", "tab:purple")  # the plan itself is blue


def plot_plan_base_attitude(plan: Plan, replayed: SimulationResult, baselines: Mapping[str, SimulationResult],
                            path: str | os.PathLike[str]) -> Path:
    """Base rotation ``|log(R_b(0)^T R_b(t))|`` [rad] (log scale): the plan's knots, its replay, the baselines."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
    ax.semilogy(replayed["t"], np.maximum(base_rotation_angle(replayed), _FLOOR), "b-", lw=1.2, label="plan, replayed")
    ax.semilogy(plan.t, np.maximum(plan.base_rotation, _FLOOR), "k.", ms=3, label="plan, predicted (knots)")
    for (name, result), color in zip(baselines.items(), _BASELINE_COLORS, strict=False):
        ax.semilogy(result["t"], np.maximum(base_rotation_angle(result), _FLOOR), color=color, lw=1.0, label=name)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("base rotation angle [rad]")
    ax.set_title("Base attitude change: plan vs baselines")
    ax.grid(alpha=0.3, which="both")
    outside_legend(fig, [ax])
    return save_png(fig, path)


def plot_plan_hand(plan: Plan, replayed: SimulationResult, baselines: Mapping[str, SimulationResult],
                   path: str | os.PathLike[str]) -> Path:
    """The goal frame: world position [m] (replayed, planned knots) and distance to the goal [m] (log scale)."""
    fig, (ax1, ax2) = panel_figure(2, title=f"Frame {plan.frame!r}: path and distance to the goal")
    for k, axis in enumerate("xyz"):
        ax1.plot(replayed["t"], replayed["ee_position"][:, k], lw=1.0, label=f"{axis} replayed")
        ax1.plot(plan.t, plan.frame_position[:, k], "k.", ms=2)
    ax1.plot([], [], "k.", label="planned (knots)")
    ax1.set_ylabel("position [m]")

    def distance(p: np.ndarray) -> np.ndarray:
        return np.maximum(np.linalg.norm(p - plan.goal_position, axis=1), _FLOOR)

    ax2.semilogy(replayed["t"], distance(replayed["ee_position"]), "b-", lw=1.2, label="plan, replayed")
    for (name, result), color in zip(baselines.items(), _BASELINE_COLORS, strict=False):
        if "ee_position" in result:
            ax2.semilogy(result["t"], distance(result["ee_position"]), color=color, lw=1.0, label=name)
    ax2.set_ylabel("distance to goal [m]")
    outside_legend(fig, [ax1, ax2])
    return save_png(fig, path)


def plot_plan_torques(plan: Plan, replayed: SimulationResult, path: str | os.PathLike[str]) -> Path:
    """Torque of every joint [N m]: replayed, planned (held over each interval), and the limits (dashed; a limit
    more than three times the largest torque is written in the panel instead)."""
    n = plan.trajectory.n
    fig, axes = panel_figure(n, title="Joint torques against the limits")
    edges = np.append(plan.t[:-1], plan.t[-1])
    for i, ax in enumerate(axes):
        ax.plot(replayed["t"], replayed["tau"][:, i], "b-", lw=0.8, label="replayed")
        ax.stairs(plan.tau[:, i], edges, color="k", lw=0.8, label="planned")
        limit = plan.torque_limits[i]
        peak = max(float(np.abs(replayed["tau"][:, i]).max()), float(np.abs(plan.tau[:, i]).max()))
        if np.isfinite(limit) and limit <= 3.0 * peak:
            for sign in (-1.0, 1.0):
                ax.axhline(sign * limit, color="r", ls="--", lw=0.8, label="limit")
        elif np.isfinite(limit):  # far off the data's scale: stated, not drawn (it would flatten the curves)
            ax.text(0.99, 0.95, f"limit ±{limit:g} N m (off scale)", transform=ax.transAxes, ha="right", va="top",
                    fontsize=7, color="r")
        ax.set_ylabel(rf"$\tau_{{{i + 1}}}$ [N m]")
    outside_legend(fig, axes)
    return save_png(fig, path)


def plan_figures(plan: Plan, replayed: SimulationResult, baselines: Mapping[str, SimulationResult],
                 directory: str | os.PathLike[str]) -> list[Path]:
    """``plan_base_attitude.png``, ``plan_hand.png`` and ``plan_torques.png`` in ``directory`` (and
    ``plan_capture_momentum.png`` when the replay captured a target)."""
    out = Path(directory)
    paths = [plot_plan_base_attitude(plan, replayed, baselines, out / "plan_base_attitude.png"),
             plot_plan_hand(plan, replayed, baselines, out / "plan_hand.png"),
             plot_plan_torques(plan, replayed, out / "plan_torques.png")]
    captures = [r for r in replayed.events if r["kind"] == "capture"]
    if captures:
        paths.append(plot_capture_momentum(replayed, float(captures[0]["time"]), out / "plan_capture_momentum.png"))
    return paths


def plot_capture_momentum(replayed: SimulationResult, capture_time: float, path: str | os.PathLike[str]) -> Path:
    """Momentum of robot plus target ``[p; L]`` (world, about the origin) minus its first row, over time, with the
    capture instant marked: what the impact must leave unchanged."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
    change = replayed["momentum"] - replayed["momentum"][0]
    for i, label in enumerate(("p_x", "p_y", "p_z", "L_x", "L_y", "L_z")):
        ax.plot(replayed["t"], change[:, i], lw=1.0, ls="-" if i < 3 else "--", label=label)
    ax.axvline(capture_time, color="k", lw=0.8, ls=":", label="capture")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("momentum change [N s], [N m s]")
    ax.set_title("Robot + target momentum through the capture (change from t = 0)")
    ax.grid(alpha=0.3)
    outside_legend(fig, [ax])
    return save_png(fig, path)
