r"""Figures of merit computed from a :class:`~ffsr_pin.results.SimulationResult`'s arrays.

Errors are :math:`e = q_{ref} - q` [rad]. Per-joint figures are arrays (or,
in :func:`summary`, lists) of length ``n``.

**Windows.** Every windowed figure is taken over a `Window` of the run, resolved against the run's sample times `t_0
.. t_N` (duration `T = t_N - t_0`) by one rule. A window given as fractions, `Window.fraction(a, b)` with `0 <= a <
b <= 1`, is `[t_0 + a T, t_0 + b T]`. A window given in seconds, `Window.seconds(t_s, t_e)` (or a plain tuple `(t_s,
t_e)`), is clipped to the run: `[t_s, min(t_e, t_N)]`. A window holds the samples `t_k` inside it, both ends
included (to `1e-9 max(1, |t_N|)` s), and must hold at least `MIN_WINDOW_SAMPLES` = 10 of them: a window with fewer
(a short run, or a window in seconds that starts after the run ends) is refused with a `ConfigurationError` naming
it, never summarized. The default windows are fractions, so that they exist for any duration, and they are the
paper's windows on its 10 s run: tracking `TRACKING_WINDOW` = `[0.3 T, T]` (the paper's `[3, 10]` s), learning
`LEARNING_WINDOW` = `[0.2 T, T]` (`[2, 10]` s), the torque peak after the transient `PEAK_WINDOW` = `[0.1 T, T]`
(`[1, 10]` s) and the change of lambda-hat `LAMBDA_WINDOW` = `[0.5 T, T]` (`[5, 10]` s). The IAE, the overall torque
peak and the torque energy are taken over the whole run, `FULL_RUN` = `[0, T]`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..exceptions import ConfigurationError
from ..results import SimulationResult

#: The fewest samples a window may hold (below it a figure like an RMS is not meaningful).
MIN_WINDOW_SAMPLES = 10


@dataclass(frozen=True)
class Window:
    """A time window of a run: ``[start, end]`` as fractions of the run (``unit="fraction"``) or in seconds (``"s"``).

    Build it with :meth:`fraction` or :meth:`seconds`; the rule that turns it
    into sample times is in the module docstring (section *Windows*).

    Attributes:
        start, end: the bounds, fractions of the duration ``T`` in ``[0, 1]`` or times [s] (``end`` may be ``inf``).
        unit: ``"fraction"`` or ``"s"``.
    """

    start: float
    end: float
    unit: Literal["fraction", "s"] = "fraction"

    def __post_init__(self) -> None:
        start, end = float(self.start), float(self.end)
        if self.unit == "fraction":
            if not (0.0 <= start < end <= 1.0):
                raise ConfigurationError(f"a window as fractions of the run needs 0 <= start < end <= 1, "
                                         f"got ({self.start!r}, {self.end!r})")
        elif self.unit == "s":
            if not (math.isfinite(start) and 0.0 <= start < end):
                raise ConfigurationError(f"a window in seconds needs 0 <= start < end (start finite), "
                                         f"got ({self.start!r}, {self.end!r})")
        else:
            raise ConfigurationError(f"window unit must be 'fraction' or 's', got {self.unit!r}")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)

    @classmethod
    def fraction(cls, start: float, end: float = 1.0) -> Window:
        """``[t_0 + start T, t_0 + end T]`` for a run of duration ``T``."""
        return cls(start, end, "fraction")

    @classmethod
    def seconds(cls, start: float, end: float = math.inf) -> Window:
        """``[start, min(end, t_N)]`` [s]."""
        return cls(start, end, "s")

    def bounds(self, t_first: float, t_last: float) -> tuple[float, float]:
        """``(start, end)`` [s] of this window on a run sampled from ``t_first`` to ``t_last`` [s]."""
        if self.unit == "fraction":
            span = t_last - t_first
            return (t_first + self.start * span, t_first + self.end * span)
        return (self.start, min(self.end, t_last))

    def mask(self, t: np.ndarray, name: str = "window") -> np.ndarray:
        """Boolean mask ``(N,)`` of the samples of ``t`` ``(N,)`` [s] inside the window.

        Raises:
            ConfigurationError: the window holds fewer than :data:`MIN_WINDOW_SAMPLES` samples.
        """
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or len(t) == 0:
            raise ConfigurationError(f"{name} {self}: the run has no samples")
        lo, hi = self.bounds(float(t[0]), float(t[-1]))
        tol = 1e-9 * max(1.0, abs(float(t[-1])))
        inside = (t >= lo - tol) & (t <= hi + tol)
        count = int(inside.sum())
        if count < MIN_WINDOW_SAMPLES:
            raise ConfigurationError(
                f"{name} {self} is [{lo:.6g}, {hi:.6g}] s on this run (t = {t[0]:.6g} .. {t[-1]:.6g} s, "
                f"{len(t)} samples) and holds {count} samples, fewer than MIN_WINDOW_SAMPLES = {MIN_WINDOW_SAMPLES}: "
                "use a longer run, a finer dt or a wider window")
        return inside

    def __str__(self) -> str:
        if self.unit == "fraction":
            return f"[{self.start:g} T, {self.end:g} T]"
        return f"[{self.start:g}, {self.end:g}] s"


#: The tracking window: the last 70 % of the run (the paper's [3, 10] s: tracking within about 3 s).
TRACKING_WINDOW = Window.fraction(0.3, 1.0)
#: The learning window: the last 80 % of the run (the paper's [2, 10] s: f learned in under 2 s).
LEARNING_WINDOW = Window.fraction(0.2, 1.0)
#: The torque peak after the initial transient: the last 90 % of the run (the paper's t >= 1 s).
PEAK_WINDOW = Window.fraction(0.1, 1.0)
#: The change of lambda-hat: the second half of the run (the paper's [5, 10] s).
LAMBDA_WINDOW = Window.fraction(0.5, 1.0)
#: The whole run.
FULL_RUN = Window.fraction(0.0, 1.0)


def as_window(window: Window | tuple[float, float]) -> Window:
    """``window`` as a :class:`Window` (a tuple ``(t_start, t_end)`` is in seconds)."""
    if isinstance(window, Window):
        return window
    try:
        start, end = window
    except (TypeError, ValueError):
        raise ConfigurationError(f"a window is a Window or (t_start, t_end) [s], got {window!r}") from None
    return Window.seconds(start, end)


def window_mask(result: SimulationResult, window: Window | tuple[float, float], name: str = "window") -> np.ndarray:
    """Mask ``(N,)`` of the samples of ``result`` in ``window`` (the rule of the module docstring).

    Raises:
        ConfigurationError: the window holds fewer than :data:`MIN_WINDOW_SAMPLES` samples.
    """
    return as_window(window).mask(result["t"], name)


def window_bounds(result: SimulationResult, window: Window | tuple[float, float]) -> tuple[float, float]:
    """``(start, end)`` [s] of ``window`` on ``result``'s run."""
    t = result["t"]
    return as_window(window).bounds(float(t[0]), float(t[-1]))


def tracking_error(result: SimulationResult) -> np.ndarray:
    """``e = q_ref - q`` ``(N, n)`` [rad]."""
    return result["q_ref"] - result["q"]


def rms_error(result: SimulationResult, window: Window | tuple[float, float] = TRACKING_WINDOW) -> np.ndarray:
    r""":math:`\sqrt{\frac{1}{K}\sum_{k \in W} e_{k,i}^2}` per joint over the ``K`` samples of ``window``
    ``(n,)`` [rad]."""
    e = tracking_error(result)[window_mask(result, window, "tracking window")]
    return np.sqrt((e**2).mean(axis=0))


def max_error(result: SimulationResult, window: Window | tuple[float, float] = TRACKING_WINDOW) -> np.ndarray:
    """``max |e_i|`` over the samples of ``window`` ``(n,)`` [rad]."""
    return np.abs(tracking_error(result)[window_mask(result, window, "tracking window")]).max(axis=0)


def iae(result: SimulationResult) -> np.ndarray:
    r"""Integral of absolute error :math:`\int_0^T |e_i| dt` over the whole run ``(n,)`` [rad s] (trapezoid)."""
    return np.trapezoid(np.abs(tracking_error(result)), result["t"], axis=0)


def torque_peak(result: SimulationResult, window: Window | tuple[float, float] = FULL_RUN) -> np.ndarray:
    """``max |tau_i|`` over the samples of ``window`` ``(n,)`` [N m]."""
    return np.abs(result["tau"][window_mask(result, window, "torque window")]).max(axis=0)


def torque_energy(result: SimulationResult) -> float:
    r""":math:`\int_0^T \|\tau\|^2 dt` [N^2 m^2 s] over the whole run, ``tau[k]`` held over ``[t_k, t_{k+1})``:
    :math:`\sum_{k < N} \|\tau_k\|^2 (t_{k+1} - t_k)`."""
    return float(((result["tau"][:-1] ** 2).sum(axis=1) * np.diff(result["t"])).sum())


def total_variation(signal: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    r"""Total variation :math:`\sum_k |x_{k+1} - x_k|` per column ``(n,)`` (of the rows in ``mask``)."""
    x = signal if mask is None else signal[mask]
    return np.abs(np.diff(x, axis=0)).sum(axis=0)


def torque_variation(result: SimulationResult, window: Window | tuple[float, float] = TRACKING_WINDOW) -> np.ndarray:
    """Total variation of ``tau`` over the samples of ``window`` ``(n,)`` [N m] (a chattering measure)."""
    return total_variation(result["tau"], window_mask(result, window, "tracking window"))


def model_error(result: SimulationResult,
                window: Window | tuple[float, float] = LEARNING_WINDOW) -> np.ndarray | None:
    r"""Relative RMS error of ``f_hat`` against the true ``f`` per joint, ``(n,)``:
    :math:`\sqrt{\sum (f - \hat f)^2 / \sum f^2}` over the samples of ``window``; ``None`` if not recorded."""
    if "f" not in result or "f_hat" not in result:
        return None
    mask = window_mask(result, window, "learning window")
    f, f_hat = result["f"][mask], result["f_hat"][mask]
    return np.sqrt(((f - f_hat) ** 2).sum(axis=0) / (f**2).sum(axis=0))


def learning_ratio(result: SimulationResult,
                   window: Window | tuple[float, float] = LEARNING_WINDOW) -> np.ndarray | None:
    r"""What the network learned beyond the nominal model, per joint ``(n,)``:
    :math:`\sqrt{\sum (f - \hat f)^2 / \sum (f - f_{nom})^2}` over the samples of ``window``, with the true
    ``f``, the whole estimate ``f_hat`` (nominal term plus network) and the nominal term ``f_nominal`` alone
    logged along the SAME run. Below 1 the network removed part of the model error; 1: nothing.
    ``None`` unless the run has ``f``, ``f_hat`` and ``f_nominal`` (a model-assisted adaptive law run with
    ``record_f``)."""
    if "f" not in result or "f_hat" not in result or "f_nominal" not in result:
        return None
    mask = window_mask(result, window, "learning window")
    f, f_hat, f_nom = result["f"][mask], result["f_hat"][mask], result["f_nominal"][mask]
    return np.sqrt(((f - f_hat) ** 2).sum(axis=0) / np.maximum(((f - f_nom) ** 2).sum(axis=0), 1e-300))


def momentum_drift(momentum: np.ndarray, base_momentum: np.ndarray) -> dict[str, float]:
    r"""Largest change of the world momentum over a run, absolute and relative.

    Args:
        momentum: world momentum ``[p; L]`` ``(N, 6)`` [kg m/s, kg m^2/s] per sample.
        base_momentum: the base's own momentum :math:`I_b v_b` ``(N, 6)`` (base frame) per sample.

    Returns:
        ``{"momentum_drift_abs": max_{k, i} |h_{k,i} - h_{0,i}|, "momentum_drift": max over the linear
        and the angular part of max_k |h_k - h_0| / s}`` with the scale
        ``s = max(|h_0|, max_k |base momentum_k|)`` of that part (the momentum exchanged between
        base and arm, so that a zero-momentum run has a meaningful scale); a part with ``s = 0`` counts 0.
    """
    if len(momentum) == 0:
        return {"momentum_drift": 0.0, "momentum_drift_abs": 0.0}
    change = np.abs(momentum - momentum[0])
    drift = []
    for part in (slice(0, 3), slice(3, 6)):
        scale = max(np.linalg.norm(momentum[0, part]), np.linalg.norm(base_momentum[:, part], axis=1).max())
        drift.append(np.linalg.norm(change[:, part], axis=1).max() / scale if scale > 0 else 0.0)
    return {"momentum_drift": float(max(drift)), "momentum_drift_abs": float(change.max())}


def summary(result: SimulationResult, *, tracking_window: Window | tuple[float, float] = TRACKING_WINDOW,
            learning_window: Window | tuple[float, float] = LEARNING_WINDOW) -> dict[str, Any]:
    """Every figure of the comparison table, JSON-serializable.

    Windows follow the rule of the module docstring; the windows used, in
    seconds, are returned under ``"windows"``.

    Raises:
        ConfigurationError: a window holds fewer than :data:`MIN_WINDOW_SAMPLES` samples.
    """
    out: dict[str, Any] = {
        "rms_error": rms_error(result, tracking_window).tolist(),
        "max_error": max_error(result, tracking_window).tolist(),
        "iae": iae(result).tolist(),
        "max_torque": torque_peak(result).tolist(),
        "torque_energy": torque_energy(result),
        "torque_variation": torque_variation(result, tracking_window).tolist(),
        "momentum_drift": result.meta.get("momentum_drift"),
        "wall_time": result.meta.get("wall_time"),
    }
    nn = model_error(result, learning_window)
    out["model_error"] = None if nn is None else nn.tolist()
    ratio = learning_ratio(result, learning_window)
    out["learning_ratio"] = None if ratio is None else ratio.tolist()
    out["final_lambda_hat"] = float(result["lambda_hat"][-1]) if "lambda_hat" in result else None
    out["windows"] = {"tracking": list(window_bounds(result, tracking_window)),
                      "learning": list(window_bounds(result, learning_window))}
    if result.events:  # a run with events: when and what, and the capture's figures
        out["events"] = [{"time": e["time"], "kind": e["kind"]} for e in result.events]
        captured = capture_summary(result)
        if captured is not None:
            out["capture"] = captured
    return out


#: The error bound of the recovery time after a capture [rad] (issue 14: back under 5 mrad).
RECOVERY_THRESHOLD = 5e-3


def event_time(result: SimulationResult, kind: str | None = None, index: int = 0) -> float:
    """The time [s] of the ``index``-th event (of ``kind``, when given) of ``result`` (``result.events``).

    Raises:
        ConfigurationError: the run has no such event.
    """
    times = result.event_times(kind)
    if not -len(times) <= index < len(times):
        what = "events" if kind is None else f"{kind!r} events"
        raise ConfigurationError(f"the run has {len(times)} {what}, no event number {index}")
    return times[index]


def event_window(result: SimulationResult, kind: str | None = None, index: int = 0, *, offset: float = 0.0,
                 duration: float = math.inf) -> Window:
    """The window :meth:`Window.seconds` ``[t_e + offset, t_e + offset + duration]`` from an event at ``t_e``
    (:func:`event_time`), e.g. the run after a capture: ``event_window(result, "capture")``."""
    start = max(0.0, event_time(result, kind, index) + offset)
    return Window.seconds(start, start + duration)


def recovery_time(result: SimulationResult, kind: str = "capture", index: int = 0, *,
                  threshold: float = RECOVERY_THRESHOLD) -> float | None:
    r"""Time [s] from an event (:func:`event_time`) until :math:`\max_i |e_i| \le` ``threshold`` [rad] for good.

    ``0`` when the error never exceeds ``threshold`` after the event; ``None`` when it exceeds it at
    the last sample (not recovered within the run).
    """
    t_event = event_time(result, kind, index)
    t = np.asarray(result["t"], dtype=float)
    error = np.abs(tracking_error(result)).max(axis=1)
    after = t >= t_event - 1e-12
    above = np.nonzero(after & (error > threshold))[0]
    if not len(above):
        return 0.0
    if above[-1] == len(t) - 1:
        return None
    return float(t[above[-1] + 1] - t_event)


def capture_summary(result: SimulationResult, *, threshold: float = RECOVERY_THRESHOLD) -> dict[str, Any] | None:
    """The figures of the first capture of a run (``None`` without one): time [s], the 6-D impulse at the
    grasp ``(6,)`` and its linear and angular norms [N s, N m s], the kinetic energy lost [J], the relative
    momentum error across the impact, and the :func:`recovery_time` [s] to ``threshold``."""
    captures = [e for e in result.events if e["kind"] == "capture"]
    if not captures:
        return None
    details = captures[0]["details"]
    impulse = np.asarray(details["grasp_impulse"], dtype=float)
    return {"time": float(captures[0]["time"]), "grasp_impulse": impulse.tolist(),
            "impulse_linear": float(np.linalg.norm(impulse[:3])), "impulse_angular": float(np.linalg.norm(impulse[3:])),
            "energy_lost": float(details["energy_lost"]), "momentum_error": float(details["momentum_error"]),
            "recovery_threshold": threshold, "recovery_time": recovery_time(result, "capture", threshold=threshold)}


def desired_torque(robot: Any, trajectory: Any, times: np.ndarray) -> np.ndarray:
    r"""Inverse-dynamics torque along the desired path, :math:`M^*(q_d)\ddot q_d + C^*(q_d, \dot q_d)\dot q_d`
    ``(N, n)`` [N m] at ``times`` ``(N,)`` [s], at zero momentum (the torque an exact model needs)."""
    rows = []
    for t in np.asarray(times, dtype=float):
        ref = trajectory.sample(float(t))
        M, C = robot.generalized_inertia_and_coriolis(ref.q, ref.dq)
        rows.append(M @ ref.ddq + C @ ref.dq)
    return np.asarray(rows)


def lambda_change(result: SimulationResult, window: Window | tuple[float, float] = LAMBDA_WINDOW) -> float | None:
    r"""Relative change of :math:`\hat\lambda` over ``window``: :math:`|\hat\lambda(t_1) - \hat\lambda(t_0)|
    / \max(|\hat\lambda(t_0)|, \epsilon)` with ``t_0, t_1`` its first and last samples; ``None`` if
    ``lambda_hat`` was not logged."""
    if "lambda_hat" not in result:
        return None
    lam = result["lambda_hat"][window_mask(result, window, "lambda window")]
    return float(abs(lam[-1] - lam[0]) / max(abs(lam[0]), 1e-12))


#: Figures of :func:`relative_figures` that a limit bounds from BELOW (the others are bounded from above).
LOWER_BOUNDED = frozenset({"pd_ratio"})


def relative_figures(result: SimulationResult, desired: np.ndarray,
                     pd: SimulationResult | None = None) -> dict[str, Any]:
    """How a run compares with the ideal torque of its reference and with a PD run, from saved arrays.

    Args:
        result: a run with ``f`` and ``f_hat`` recorded and ``lambda_hat`` logged.
        desired: :func:`desired_torque` at ``result["t"]`` ``(N, n)`` [N m], the inverse-dynamics
            torque of the reference.
        pd: the PD run on the same scenario (same Kp, Kd), for ``pd_ratio``.

    Returns:
        ``{figure: value}``, per-joint values as lists; ratios are value / reference:
        ``max_error`` [rad] (max ``|e_j|`` over :data:`TRACKING_WINDOW`), ``model_error``
        (relative RMS of ``f_hat`` vs ``f`` over :data:`LEARNING_WINDOW`; ``None`` without them),
        ``peak_after_1s`` and ``peak_overall`` (peak ``|tau_j|`` over :data:`PEAK_WINDOW` and over
        the run, per peak ``|desired_j|``), ``variation`` (total variation of ``tau_j`` over the
        tracking window, per that of ``desired_j``), ``lambda_change`` (relative change of
        ``lambda_hat`` over :data:`LAMBDA_WINDOW`; ``None`` if not logged) and ``pd_ratio``
        (PD's RMS error per this run's, per joint; ``None`` without ``pd``).
    """
    track = window_mask(result, TRACKING_WINDOW, "tracking window")
    ref_peak = np.abs(desired).max(axis=0)
    ref_tv = total_variation(desired, track)
    nn = model_error(result)
    return {
        "max_error": max_error(result).tolist(),
        "model_error": None if nn is None else nn.tolist(),
        "peak_after_1s": (torque_peak(result, PEAK_WINDOW) / ref_peak).tolist(),
        "peak_overall": (torque_peak(result) / ref_peak).tolist(),
        "variation": (total_variation(result["tau"], track) / ref_tv).tolist(),
        "lambda_change": lambda_change(result),
        "pd_ratio": None if pd is None else (rms_error(pd) / rms_error(result)).tolist(),
    }


def within_limits(figures: dict[str, Any], limits: dict[str, float]) -> dict[str, Any]:
    """Compare :func:`relative_figures` with ``limits``: every joint's value at most its limit
    (at least, for the figures in :data:`LOWER_BOUNDED`); a missing (``None``) figure fails.

    Returns:
        ``{"values": figures, "limits": limits, "pass": {figure: bool}, "all": bool}``.

    Raises:
        ConfigurationError: a limit names a figure that ``figures`` does not hold.
    """
    unknown = sorted(set(limits) - set(figures))
    if unknown:
        raise ConfigurationError(f"limits for unknown figure(s) {unknown}; figures: {', '.join(figures)}")
    ok: dict[str, bool] = {}
    for key, limit in limits.items():
        value = figures[key]
        if value is None:
            ok[key] = False
        elif key in LOWER_BOUNDED:
            ok[key] = bool(np.min(value) >= limit)
        else:
            ok[key] = bool(np.max(value) <= limit)
    return {"values": figures, "limits": dict(limits), "pass": ok, "all": all(ok.values())}
