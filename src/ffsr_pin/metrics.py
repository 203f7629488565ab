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


def fit_window(window: tuple[float, float], t_end: float) -> tuple[float, float]:
    """``window`` if the run reaches its start, else the run's second half ``[t_end / 2, t_end]``.

    The paper's windows start at 2-3 s; shorter runs (tests, campaigns with
    short horizons) are summarized over their second half instead.
    """
    if t_end >= window[0]:
        return (float(window[0]), float(min(window[1], t_end)))
    return (0.5 * t_end, t_end)


def summary(result: SimulationResult, *, tracking_window: tuple[float, float] = TRACKING_WINDOW,
            learning_window: tuple[float, float] = LEARNING_WINDOW) -> dict[str, Any]:
    """Every figure of the comparison table, JSON-serializable.

    Windows are fitted to the run with :func:`fit_window`; the windows used
    are returned under ``"windows"``.
    """
    t_end = float(result["t"][-1])
    tracking = fit_window(tracking_window, t_end)
    learning = fit_window(learning_window, t_end)
    out: dict[str, Any] = {
        "rms_error": rms_error(result, tracking).tolist(),
        "max_error": max_error(result, tracking).tolist(),
        "iae": iae(result).tolist(),
        "max_torque": torque_peak(result).tolist(),
        "torque_energy": torque_energy(result),
        "torque_variation": torque_variation(result, tracking).tolist(),
        "momentum_drift": result.meta.get("momentum_drift"),
        "wall_time": result.meta.get("wall_time"),
    }
    nn = model_error(result, learning)
    out["model_error"] = None if nn is None else nn.tolist()
    out["final_lambda_hat"] = float(result["lambda_hat"][-1]) if "lambda_hat" in result else None
    out["windows"] = {"tracking": list(tracking), "learning": list(learning)}
    return out


def desired_torque(robot: Any, trajectory: Any, times: np.ndarray) -> np.ndarray:
    r"""Inverse-dynamics torque along the desired path, :math:`M^*(q_d)\ddot q_d + C^*(q_d, \dot q_d)\dot q_d`
    ``(N, n)`` [N m] at ``times`` ``(N,)`` [s], at zero momentum (the torque an exact model needs)."""
    rows = []
    for t in np.asarray(times, dtype=float):
        ref = trajectory.sample(float(t))
        M, C = robot.generalized_inertia_and_coriolis(ref.q, ref.dq)
        rows.append(M @ ref.ddq + C @ ref.dq)
    return np.asarray(rows)


def lambda_change(result: SimulationResult, window: tuple[float, float] = (5.0, 10.0)) -> float | None:
    r"""Relative change of :math:`\hat\lambda` over ``window``: :math:`|\hat\lambda(t_1) - \hat\lambda(t_0)|
    / \max(|\hat\lambda(t_0)|, \epsilon)`; ``None`` if ``lambda_hat`` was not logged."""
    if "lambda_hat" not in result:
        return None
    lam = result["lambda_hat"][result.window(*window)]
    return float(abs(lam[-1] - lam[0]) / max(abs(lam[0]), 1e-12))


#: The six targets of the controller issue for the paper scenario (see :func:`targets`).
TARGETS = {
    "max_error": 5e-3,  # [rad] max |e_i| over [3, 10] s
    "model_error": 0.2,  # relative RMS of f_hat vs f over [2, 10] s
    "peak_after_1s": 1.25,  # x peak inverse-dynamics torque, t >= 1 s
    "peak_overall": 2.0,  # x peak inverse-dynamics torque, whole run
    "variation": 2.0,  # x total variation of the inverse-dynamics torque over [3, 10] s
    "lambda_change": 0.05,  # relative change of lambda_hat over [5, 10] s
    "pd_ratio": 10.0,  # PD RMS error / this RMS error over [3, 10] s, at least
}


def targets(result: SimulationResult, desired: np.ndarray, pd: SimulationResult | None = None) -> dict[str, Any]:
    """The six targets of the controller issue, computed from saved arrays.

    Args:
        result: a run with ``f`` and ``f_hat`` recorded and ``lambda_hat`` logged.
        desired: :func:`desired_torque` at ``result["t"]`` ``(N, n)`` [N m].
        pd: the PD run on the same scenario (same Kp, Kd), for target 6.

    Returns:
        ``{"values": {...}, "limits": {...}, "pass": {...}, "all": bool}``; per-joint values are
        lists; ratios are value / reference (so each limit applies directly).
    """
    t = result["t"]
    track = result.window(*TRACKING_WINDOW)
    ref_peak = np.abs(desired).max(axis=0)
    ref_tv = total_variation(desired, (t >= TRACKING_WINDOW[0] - 1e-12) & (t <= TRACKING_WINDOW[1] + 1e-12))
    nn = model_error(result)
    values: dict[str, Any] = {
        "max_error": max_error(result).tolist(),
        "model_error": None if nn is None else nn.tolist(),
        "peak_after_1s": (torque_peak(result, 1.0) / ref_peak).tolist(),
        "peak_overall": (torque_peak(result) / ref_peak).tolist(),
        "variation": (total_variation(result["tau"], track) / ref_tv).tolist(),
        "lambda_change": lambda_change(result),
        "pd_ratio": None if pd is None else (rms_error(pd) / rms_error(result)).tolist(),
    }
    ok: dict[str, bool] = {}
    for key, limit in TARGETS.items():
        value = values[key]
        if value is None:
            ok[key] = False
        elif key == "pd_ratio":
            ok[key] = bool(np.min(value) >= limit)
        else:
            ok[key] = bool(np.max(value) <= limit)
    return {"values": values, "limits": dict(TARGETS), "pass": ok, "all": all(ok.values())}
