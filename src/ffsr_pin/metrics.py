r"""Figures of merit computed from a :class:`~ffsr_pin.results.SimulationResult`'s arrays.

All windows are closed intervals ``[t_start, t_end]`` [s]. Errors are
:math:`e = q_{ref} - q` [rad]. Per-joint figures are lists of length ``n``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .results import SimulationResult

#: The tracking window of the paper's claims (tracking within about 3 s).
TRACKING_WINDOW = (3.0, 10.0)
#: The learning window (f learned in under 2 s).
LEARNING_WINDOW = (2.0, 10.0)


def tracking_error(result: SimulationResult) -> np.ndarray:
    """``e = q_ref - q`` ``(N, n)`` [rad]."""
    return result["q_ref"] - result["q"]


def rms_error(result: SimulationResult, window: tuple[float, float] = TRACKING_WINDOW) -> np.ndarray:
    """RMS of ``e`` per joint over ``window`` ``(n,)`` [rad]."""
    e = tracking_error(result)[result.window(*window)]
    return np.sqrt((e**2).mean(axis=0))


def max_error(result: SimulationResult, window: tuple[float, float] = TRACKING_WINDOW) -> np.ndarray:
    """``max |e_i|`` over ``window`` ``(n,)`` [rad]."""
    return np.abs(tracking_error(result)[result.window(*window)]).max(axis=0)


def iae(result: SimulationResult) -> np.ndarray:
    r"""Integral of absolute error :math:`\int_0^T |e_i| dt` ``(n,)`` [rad s] (trapezoid)."""
    return np.trapezoid(np.abs(tracking_error(result)), result["t"], axis=0)


def torque_peak(result: SimulationResult, t_start: float = 0.0) -> np.ndarray:
    """``max |tau_i|`` for ``t >= t_start`` ``(n,)`` [N m]."""
    return np.abs(result["tau"][result.window(t_start)]).max(axis=0)


def torque_energy(result: SimulationResult) -> float:
    r""":math:`\int \|\tau\|^2 dt` [N^2 m^2 s], torque held over each period."""
    tau = result["tau"][:-1]
    return float((tau**2).sum() * result.meta.get("dt", np.diff(result["t"]).mean()))


def total_variation(signal: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    r"""Total variation :math:`\sum_k |x_{k+1} - x_k|` per column ``(n,)``."""
    x = signal if mask is None else signal[mask]
    return np.abs(np.diff(x, axis=0)).sum(axis=0)


def torque_variation(result: SimulationResult, window: tuple[float, float] = TRACKING_WINDOW) -> np.ndarray:
    """Total variation of ``tau`` over ``window`` ``(n,)`` [N m] (a chattering measure)."""
    return total_variation(result["tau"], result.window(*window))


def model_error(result: SimulationResult, window: tuple[float, float] = LEARNING_WINDOW) -> np.ndarray | None:
    r"""Relative RMS error of ``f_hat`` against the true ``f`` per joint, ``(n,)``:
    :math:`\sqrt{\sum (f - \hat f)^2 / \sum f^2}` over ``window``; ``None`` if not recorded."""
    if "f" not in result or "f_hat" not in result:
        return None
    mask = result.window(*window)
    f, f_hat = result["f"][mask], result["f_hat"][mask]
    return np.sqrt(((f - f_hat) ** 2).sum(axis=0) / (f**2).sum(axis=0))


def summary(result: SimulationResult) -> dict[str, Any]:
    """Every figure of the comparison table, JSON-serializable."""
    out: dict[str, Any] = {
        "rms_error": rms_error(result).tolist(),
        "max_error": max_error(result).tolist(),
        "iae": iae(result).tolist(),
        "max_torque": torque_peak(result).tolist(),
        "torque_energy": torque_energy(result),
        "torque_variation": torque_variation(result).tolist(),
        "momentum_drift": result.meta.get("momentum_drift"),
        "wall_time": result.meta.get("wall_time"),
    }
    nn = model_error(result)
    out["model_error"] = None if nn is None else nn.tolist()
    out["final_lambda_hat"] = float(result["lambda_hat"][-1]) if "lambda_hat" in result else None
    return out
