r"""Joint-space disturbances :math:`d(t, q, \dot q)` ``(n,)`` [N m].

They enter the plant as :math:`M^* \ddot q + C^* \dot q + d = \tau`, i.e. the
simulator applies :math:`\tau - d` at the joints. Every disturbance is a
deterministic function of ``(t, q, dq)`` and of its own parameters (random
ones are seeded and piecewise constant in time) so that all integrator stages
see one signal and a run does not depend on the runs before it. A disturbance
keeps no state that changes its value: a cache may only memoize values that
are a function of the constructor's arguments that do not change (see
:class:`BoundedRandom`). Campaigns still give every run its own deep copy
(:func:`ffsr_pin.scenario.perturbation.scaled_disturbance`,
:func:`ffsr_pin.campaign.run_batch`), so a user's disturbance that does keep
state cannot make one run depend on another.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .exceptions import ConfigurationError, ShapeError


class Disturbance(ABC):
    """A joint disturbance; instances can be added: ``d1 + d2``."""

    @abstractmethod
    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Disturbance torque ``(n,)`` [N m] at time ``t`` [s] and joint state ``q, dq``."""

    def __add__(self, other: Disturbance) -> Disturbance:
        return SumOfDisturbances([self, other])

    @classmethod
    def stack(cls, parts: Sequence[Any]) -> Any:
        """One disturbance evaluating ``parts`` (one per run, all of this class) on ``(B, n)`` arrays at once,
        row ``b`` equal to ``parts[b]``; ``None`` when the class has no array form (see :func:`stacked_load`)."""
        return None


class SumOfDisturbances(Disturbance):
    """The sum of several disturbances."""

    def __init__(self, parts: list[Disturbance]) -> None:
        self.parts = parts

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        total = self.parts[0](t, q, dq)
        for part in self.parts[1:]:
            total = total + part(t, q, dq)
        return total

    @classmethod
    def stack(cls, parts: Sequence[Any]) -> Any:
        if len({len(p.parts) for p in parts}) != 1:
            return None
        terms = [stacked_load([p.parts[i] for p in parts]) for i in range(len(parts[0].parts))]
        return None if any(isinstance(term, RowwiseLoad) for term in terms) else SumOfDisturbances(terms)


class PaperDisturbance(Disturbance):
    r"""The paper's ``d = [q1 dq1 0.1 sin t, q2 dq2 0.1 sin t]``.

    The OCR'd text juxtaposes the factors; readings (option ``reading``):

    * ``"product"`` (default): :math:`d_i = a\, q_i \dot q_i \sin t` -- the
      juxtaposition read as multiplication, as written in the paper's
      notation elsewhere; bounded along bounded motion, consistent with A2.
    * ``"sum"``: :math:`d_i = q_i + \dot q_i + a \sin t` (a much larger
      disturbance, offered to test robustness).

    Args:
        amplitude: the factor ``a`` (paper: 0.1).
    """

    def __init__(self, amplitude: float = 0.1, reading: str = "product") -> None:
        if reading not in ("product", "sum"):
            raise ConfigurationError(f"disturbance reading must be 'product' or 'sum', got {reading!r}")
        self.amplitude = float(amplitude)
        self.reading = reading

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        if self.reading == "product":
            return (self.amplitude * math.sin(t)) * q * dq  # math.sin: a scalar, no numpy call
        return q + dq + self.amplitude * np.sin(t)

    @classmethod
    def stack(cls, parts: Sequence[Any]) -> Any:
        if len({p.reading for p in parts}) != 1:
            return None
        stacked = cls(1.0, parts[0].reading)
        stacked.amplitude = np.array([[p.amplitude] for p in parts], dtype=float)  # type: ignore[assignment]  # (B, 1)
        return stacked


#: ``v_s`` [rad/s], the width of the smoothed sign of Coulomb friction by default (:class:`Friction`, a scenario
#: file's ``[disturbance] smoothing_velocity``).
COULOMB_SMOOTHING_VELOCITY = 1e-2


class Friction(Disturbance):
    r"""Smooth viscous plus Coulomb friction :math:`d = b \dot q + f_c \tanh(\dot q / v_s)`.

    Args:
        viscous: ``b`` [N m s/rad], scalar or ``(n,)``.
        coulomb: ``f_c`` [N m], scalar or ``(n,)``.
        smoothing_velocity: ``v_s`` [rad/s] > 0, the width of the smoothed sign.
    """

    def __init__(self, viscous: float | np.ndarray = 0.0, coulomb: float | np.ndarray = 0.0,
                 smoothing_velocity: float = COULOMB_SMOOTHING_VELOCITY) -> None:
        if smoothing_velocity <= 0:
            raise ConfigurationError("friction smoothing_velocity must be positive")
        self.viscous = np.asarray(viscous, dtype=float)
        self.coulomb = np.asarray(coulomb, dtype=float)
        self.smoothing_velocity = float(smoothing_velocity)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return self.viscous * dq + self.coulomb * np.tanh(dq / self.smoothing_velocity)

    @classmethod
    def stack(cls, parts: Sequence[Any]) -> Any:
        if len({p.smoothing_velocity for p in parts}) != 1:
            return None
        n = max(max(np.size(p.viscous), np.size(p.coulomb)) for p in parts)
        stacked = cls(0.0, 0.0, parts[0].smoothing_velocity)
        stacked.viscous = np.array([np.broadcast_to(p.viscous, (n,)) for p in parts])  # (B, n)
        stacked.coulomb = np.array([np.broadcast_to(p.coulomb, (n,)) for p in parts])
        return stacked


class BoundedRandom(Disturbance):
    r"""Seeded random torques, uniform in :math:`[-a, a]` per joint, held over periods of ``hold`` [s].

    The value on period ``k`` is ``amplitude * u_k`` with ``u_k`` uniform in
    :math:`[-1, 1]^n` drawn from ``np.random.default_rng([seed, k])``: it depends
    only on ``(seed, k)`` and the current ``amplitude``, reproducible and
    identical for every integrator stage inside the period. Only the unit draws
    ``u_k`` (a function of ``seed``, ``k`` and ``n``) are memoized, so copies
    that share the memo, e.g. with a rescaled ``amplitude``, stay correct.
    """

    def __init__(self, amplitude: float | np.ndarray, n: int, *, seed: int = 0, hold: float = 0.05) -> None:
        if hold <= 0:
            raise ConfigurationError("random disturbance hold must be positive")
        self.amplitude = np.asarray(amplitude, dtype=float)
        self.n, self.seed, self.hold = int(n), int(seed), float(hold)
        self._unit: dict[tuple[int, int, int], np.ndarray] = {}  # (seed, n, k) -> u_k, read-only

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        k = int(np.floor(t / self.hold))
        key = (self.seed, self.n, k)  # the memo is keyed by everything u_k depends on
        unit = self._unit.get(key)
        if unit is None:
            if len(self._unit) > 4096:
                self._unit.clear()
            unit = np.random.default_rng([self.seed, k]).uniform(-1.0, 1.0, self.n)
            unit.flags.writeable = False
            self._unit[key] = unit
        return self.amplitude * unit


class RowwiseLoad:
    """``B`` per-run loads evaluated row by row (the fall-back of :func:`stacked_load` for loads with no array
    form): ``(t, q (B, n), dq (B, n)) -> (B, n)``."""

    def __init__(self, parts: Sequence[Callable[..., Any] | None]) -> None:
        self.parts = list(parts)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        out = np.zeros(q.shape)
        for b, part in enumerate(self.parts):
            if part is not None:
                value = np.asarray(part(t, q[b], dq[b]), dtype=float)
                if value.shape != (q.shape[1],):
                    raise ShapeError(f"disturbance of run {b}", (q.shape[1],), value.shape)
                out[b] = value
        return out


class _Contiguous:
    """A stacked load whose result is handed to the compiled step as a C-contiguous float64 ``(B, n)`` array."""

    def __init__(self, load: Callable[..., Any]) -> None:
        self.load = load

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        value = self.load(t, q, dq)
        if getattr(value, "shape", None) == q.shape and value.dtype == float and value.flags.c_contiguous:
            return value
        return np.ascontiguousarray(np.broadcast_to(value, q.shape), dtype=float)


def stacked_load(parts: Sequence[Any]) -> Any:
    """One load ``(t, q (B, n), dq (B, n)) -> (B, n)`` for ``B`` per-run loads (``None``: no load for that run).

    When every part is of one class whose :meth:`Disturbance.stack` gives an array form (the paper's
    disturbance with per-run amplitudes, friction, sums of those), it is evaluated once for the batch, as
    the same formula on arrays; otherwise row by row (:class:`RowwiseLoad`). ``None`` when no run has a load.
    """
    if all(part is None for part in parts):
        return None
    kinds = {type(part) for part in parts}
    if len(kinds) == 1:
        stack = getattr(kinds.pop(), "stack", None)
        stacked = stack(list(parts)) if stack is not None else None
        if stacked is not None:
            return _Contiguous(stacked)
    return RowwiseLoad(parts)
