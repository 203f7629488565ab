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

The known parametric kinds (:class:`PaperDisturbance`, :class:`Friction` and their sums) also describe
themselves as a :class:`NativeLoad` (:meth:`Disturbance.native`): the compiled plant step then evaluates
them in C++ at every stage instead of calling Python four times per RK4 step; any other disturbance is
called back. A run says which path its load took (``result.meta["joint_load"]``: ``"native"``,
``"callback"`` or ``"none"``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .exceptions import ConfigurationError, ShapeError


@dataclass(frozen=True)
class NativeLoad:
    r"""A joint load of the one declared form that the compiled plant step evaluates itself, in C++, at
    every integrator stage (no Python call per stage):

    .. math:: d_i = \sin t\,(P_i q_i \dot q_i + S_i) + Q_i q_i + V_i \dot q_i
              + \sum_k C_{k,i} \tanh(\dot q_i / w_k)

    Attributes:
        coefficients: ``(4 + K, n)``, the rows ``[P; S; Q; V; C_1; ...; C_K]`` (units of ``d`` [N m] over
            those of their factors).
        widths: ``(K,)``, the ``w_k`` [rad/s] > 0 of the smoothed signs.
    """

    coefficients: np.ndarray
    widths: np.ndarray

    @classmethod
    def of(cls, n: int, *, product: Any = 0.0, sine: Any = 0.0, position: Any = 0.0, velocity: Any = 0.0,
           smoothed_sign: Sequence[tuple[Any, float]] = ()) -> NativeLoad | None:
        """The form with these coefficients (each a scalar or ``(n,)``; ``smoothed_sign``: ``(C_k, w_k)`` pairs),
        ``None`` when one does not broadcast to ``(n,)`` (the callback then reports it as it always did)."""
        try:
            rows = [np.broadcast_to(np.asarray(c, dtype=float), (n,))
                    for c in (product, sine, position, velocity, *(c for c, _ in smoothed_sign))]
        except ValueError:
            return None
        return cls(np.array(rows, dtype=float), np.array([w for _, w in smoothed_sign], dtype=float))

    def __add__(self, other: NativeLoad) -> NativeLoad:
        """The sum of two loads: the first four rows add, the smoothed signs are kept side by side."""
        head = self.coefficients[:4] + other.coefficients[:4]
        return NativeLoad(np.vstack([head, self.coefficients[4:], other.coefficients[4:]]),
                          np.concatenate([self.widths, other.widths]))


def native_load(load: Any, n: int) -> NativeLoad | None:
    """``load``'s :class:`NativeLoad` over ``n`` joints (its ``native(n)``), or ``None`` when it has none.

    Only a class that defines ``native`` together with its ``__call__`` is trusted: a subclass that overrides
    ``__call__`` alone (another formula) keeps the Python callback. The form is read once, when a plant is
    built: a disturbance's parameters are fixed during a run (module docstring).
    """
    if load is None:
        return None
    mro = type(load).__mro__
    owner_call = next((k for k in mro if "__call__" in vars(k)), None)
    owner_native = next((k for k in mro if "native" in vars(k)), None)
    if owner_native is None or owner_call is not owner_native:
        return None
    form: NativeLoad | None = load.native(n)
    return form


class Disturbance(ABC):
    """A joint disturbance; instances can be added: ``d1 + d2``."""

    @abstractmethod
    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Disturbance torque ``(n,)`` [N m] at time ``t`` [s] and joint state ``q, dq``."""

    def __add__(self, other: Disturbance) -> Disturbance:
        return SumOfDisturbances([self, other])

    def native(self, n: int) -> NativeLoad | None:
        """This disturbance over ``n`` joints as a :class:`NativeLoad` (evaluated by the compiled plant step
        without a Python call), or ``None``: no such form, the step calls ``self`` at every stage."""
        return None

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

    def native(self, n: int) -> NativeLoad | None:
        forms = [native_load(part, n) for part in self.parts]
        if any(form is None for form in forms):
            return None
        total = forms[0]
        for form in forms[1:]:
            total = total + form  # type: ignore[operator]  # None excluded above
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

    def native(self, n: int) -> NativeLoad | None:
        if self.reading == "product":
            return NativeLoad.of(n, product=self.amplitude)
        return NativeLoad.of(n, sine=self.amplitude, position=1.0, velocity=1.0)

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

    def native(self, n: int) -> NativeLoad | None:
        return NativeLoad.of(n, velocity=self.viscous, smoothed_sign=[(self.coulomb, self.smoothing_velocity)])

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
