r"""Figures of a closed-loop run, equivalent to the paper's Figures 1-5, written as PNG.

matplotlib is imported inside the functions with the headless ``Agg`` backend, so
``import ffsr_pin`` stays light. Every figure is written atomically (temporary
file, then rename) with :func:`ffsr_pin.results.atomic_write_bytes`.

* :func:`plot_model_estimate` -- Figure 1: true :math:`f` and the estimate :math:`\hat f` per joint [N m].
* :func:`plot_tracking` -- Figures 2-3: :math:`q_i` and :math:`q_{di}` for one joint [rad].
* :func:`plot_torque` -- Figures 4-5: :math:`\tau_i` for one joint [N m].
* :func:`plot_errors` -- tracking errors :math:`e = q_d - q` of every joint [rad] (log scale).
* :func:`plot_base` -- base position [m] and attitude (rotation vector) [rad].
* :func:`paper_figures` -- all of the above for one result into a directory.
* :func:`comparison_figures` -- several controllers overlaid: tracking errors and torques per joint.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import ConfigurationError
from .results import SimulationResult, atomic_write_bytes


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    _pyplot().close(fig)
    data = buffer.getvalue()
    return atomic_write_bytes(path, lambda handle: handle.write(data), suffix=".png")


def _save_single(fig: Any, ax: Any, path: str | os.PathLike[str], *, ylabel: str, title: str) -> Path:
    """Label, legend and grid of a one-panel time plot, then write it."""
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def _label(result: SimulationResult, label: str | None) -> str:
    return label if label is not None else str(result.meta.get("controller", "controller"))


def plot_model_estimate(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    r"""Figure 1: true :math:`f = M^*\ddot q_r + C^*\dot q_r` and :math:`\hat f` per joint.

    Raises:
        ConfigurationError: the result has no ``f`` (run with ``record_f=True``) or no ``f_hat``.
    """
    if "f" not in result or "f_hat" not in result:
        raise ConfigurationError("plot_model_estimate needs arrays 'f' (record_f=True) and 'f_hat'")
    plt = _pyplot()
    t, f, f_hat = result["t"], result["f"], result["f_hat"]
    fig, axes = plt.subplots(result.n, 1, sharex=True, figsize=(7, 2.2 * result.n), squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(t, f[:, i], "k-", lw=1.2, label=f"$f_{i + 1}$ (true)")
        ax.plot(t, f_hat[:, i], "r--", lw=1.0, label=rf"$\hat f_{i + 1}$ ({_label(result, label)})")
        ax.set_ylabel("N m")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("Model term f and its estimate")
    fig.tight_layout()
    return _save(fig, path)


def plot_tracking(result: SimulationResult, path: str | os.PathLike[str], joint: int, *,
                  label: str | None = None) -> Path:
    """Figures 2-3: position of ``joint`` (0-based) and its desired value [rad]."""
    _check_joint(result, joint)
    plt = _pyplot()
    t = result["t"]
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(t, result["q_ref"][:, joint], "k-", lw=1.2, label=f"$q_{{d{joint + 1}}}$")
    ax.plot(t, result["q"][:, joint], "r--", lw=1.0, label=f"$q_{joint + 1}$ ({_label(result, label)})")
    return _save_single(fig, ax, path, ylabel="rad", title=f"Tracking of joint {joint + 1}")


def plot_torque(result: SimulationResult, path: str | os.PathLike[str], joint: int, *,
                label: str | None = None) -> Path:
    """Figures 4-5: torque of ``joint`` (0-based) [N m]."""
    _check_joint(result, joint)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(result["t"], result["tau"][:, joint], "b-", lw=0.8, label=rf"$\tau_{joint + 1}$ ({_label(result, label)})")
    return _save_single(fig, ax, path, ylabel="N m", title=f"Control torque of joint {joint + 1}")


def plot_errors(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """Tracking errors ``|e_i|`` of every joint on a log scale [rad]."""
    plt = _pyplot()
    t = result["t"]
    e = np.abs(result["q_ref"] - result["q"])
    fig, ax = plt.subplots(figsize=(7, 3))
    for i in range(e.shape[1]):
        ax.semilogy(t, np.maximum(e[:, i], 1e-12), lw=0.9, label=f"$|e_{i + 1}|$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rad")
    ax.set_title(f"Tracking errors ({_label(result, label)})")
    ax.legend(loc="upper right", fontsize=8, ncol=min(4, e.shape[1]))
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return _save(fig, path)


def plot_base(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """Base position [m] and attitude as a rotation vector [rad] (reaction to the arm's motion)."""
    from scipy.spatial.transform import Rotation

    plt = _pyplot()
    t = result["t"]
    rotvec = Rotation.from_quat(result["base_quaternion"]).as_rotvec()  # scipy uses [x, y, z, w]
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 4.4))
    for k, axis in enumerate("xyz"):
        ax1.plot(t, result["base_position"][:, k], lw=1.0, label=axis)
        ax2.plot(t, rotvec[:, k], lw=1.0, label=axis)
    ax1.set_ylabel("position [m]")
    ax2.set_ylabel("rotation vector [rad]")
    ax2.set_xlabel("t [s]")
    ax1.set_title(f"Base motion ({_label(result, label)})")
    for ax in (ax1, ax2):
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def paper_figures(result: SimulationResult, directory: str | os.PathLike[str], *, prefix: str = "",
                  label: str | None = None) -> list[Path]:
    """Figures 1-5 (Figure 1 only if ``f`` and ``f_hat`` exist), errors and base motion for
    joints 1 and 2, as ``<prefix>fig1_model.png``, ``fig2_tracking_joint1.png``, ... in ``directory``."""
    out = Path(directory)
    paths = []
    if "f" in result and "f_hat" in result:
        paths.append(plot_model_estimate(result, out / f"{prefix}fig1_model.png", label=label))
    for j in range(min(2, result.n)):
        paths.append(plot_tracking(result, out / f"{prefix}fig{2 + j}_tracking_joint{j + 1}.png", j, label=label))
    for j in range(min(2, result.n)):
        paths.append(plot_torque(result, out / f"{prefix}fig{4 + j}_torque_joint{j + 1}.png", j, label=label))
    paths.append(plot_errors(result, out / f"{prefix}errors.png", label=label))
    paths.append(plot_base(result, out / f"{prefix}base.png", label=label))
    return paths


def comparison_figures(results: dict[str, SimulationResult], directory: str | os.PathLike[str]) -> list[Path]:
    """Overlay several runs of one scenario: ``compare_errors.png`` (``|e_i|`` [rad], log scale)
    and ``compare_torques.png`` (``tau_i`` [N m]), one panel per joint (at most 7)."""
    plt = _pyplot()
    out = Path(directory)
    n = min(7, next(iter(results.values())).n)
    paths = []
    for name, ylabel, log in (("errors", "|e| [rad]", True), ("torques", "tau [N m]", False)):
        fig, axes = plt.subplots(n, 1, sharex=True, figsize=(7, 1.9 * n + 0.6), squeeze=False)
        for label, result in results.items():
            values = np.abs(result["q_ref"] - result["q"]) if log else result["tau"]
            for i in range(n):
                ax = axes[i, 0]
                if log:
                    ax.semilogy(result["t"], np.maximum(values[:, i], 1e-12), lw=0.9, label=label)
                else:
                    ax.plot(result["t"], values[:, i], lw=0.9, label=label)
        for i in range(n):
            axes[i, 0].set_ylabel(f"joint {i + 1}\n{ylabel}")
            axes[i, 0].grid(alpha=0.3, which="both")
        axes[0, 0].legend(loc="upper right", fontsize=8, ncol=min(5, len(results)))
        axes[-1, 0].set_xlabel("t [s]")
        fig.tight_layout()
        paths.append(_save(fig, out / f"compare_{name}.png"))
    return paths


def _check_joint(result: SimulationResult, joint: int) -> None:
    if not 0 <= joint < result.n:
        raise ConfigurationError(f"joint must be in [0, {result.n}), got {joint}")


# ---------------------------------------------------------------------------- task space
def _base_angle(result: SimulationResult) -> np.ndarray:
    from .task_space.metrics import base_rotation_angle

    return base_rotation_angle(result)


def plot_ee_path(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """End-effector path in 3D [m] (world), with the reference path (arrays ``ee_position``, ``ee_position_ref``).

    Raises:
        ConfigurationError: the result has no end-effector arrays (not a task-space run).
    """
    _check_task(result)
    plt = _pyplot()
    p, p_ref = result["ee_position"], result["ee_position_ref"]
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(p_ref[:, 0], p_ref[:, 1], p_ref[:, 2], "k-", lw=1.2, label="reference")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "r--", lw=1.0, label=_label(result, label))
    ax.scatter(*p[0], color="g", s=20, label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("End-effector path")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def plot_ee_error(result: SimulationResult, path: str | os.PathLike[str], *, label: str | None = None) -> Path:
    """End-effector position error ``|p_ref - p|`` [m] (log scale), and the orientation error [rad] when controlled."""
    _check_task(result)
    plt = _pyplot()
    t = result["t"]
    error = np.linalg.norm(result["ee_position_ref"] - result["ee_position"], axis=1)
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.semilogy(t, np.maximum(error, 1e-12), "b-", lw=0.9, label="position error [m]")
    if "ee_rotation_ref" in result and np.isfinite(result["ee_rotation_ref"]).all():
        import pinocchio as pin

        angle = [np.linalg.norm(pin.log3(a @ b.T)) for a, b in zip(result["ee_rotation_ref"], result["ee_rotation"],
                                                                    strict=True)]
        ax.semilogy(t, np.maximum(angle, 1e-12), "m-", lw=0.9, label="orientation error [rad]")
    ax.set_xlabel("t [s]")
    ax.set_title(f"End-effector error ({_label(result, label)})")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return _save(fig, path)


def plot_base_attitude(results: dict[str, SimulationResult], path: str | os.PathLike[str]) -> Path:
    """Base attitude change ``|log(R_b(0)^T R_b(t))|`` [rad] over time, one curve per run (log scale)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3))
    for name, result in results.items():
        ax.semilogy(result["t"], np.maximum(_base_angle(result), 1e-12), lw=1.0, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rad")
    ax.set_title("Base attitude change")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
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
