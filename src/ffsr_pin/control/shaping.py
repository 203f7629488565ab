r"""A transient shaper: the reference the law tracks, steered from the initial state onto the desired path.

With a large initial error (the paper's :math:`q_d(0) = (0, 1)` rad while :math:`q(0) = 0`) every term
of the law driven by :math:`s(0)` saturates the torque budget. :class:`QuinticBlend` tracks instead
:math:`q_r^\star(t) = q_d(t) - \delta(t)`, where the offset :math:`\delta` ``(n,)`` is the quintic
with :math:`\delta(0) = q_d(0) - q(0)`, :math:`\dot\delta(0) = \dot q_d(0) - \dot q(0)`,
:math:`\ddot\delta(0) = \ddot q_d(0)` (the robot starts at zero acceleration) and
:math:`\delta = \dot\delta = \ddot\delta = 0` at :math:`t_0 + T`; from then on the reference IS the
desired path. The offset is fixed at the first call after :meth:`reset` (the measured initial state).
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ConfigurationError
from ..trajectories import Reference

# d/dtau of sum_k c_k tau^k: the exponents and the factors of the rate and the acceleration (made once, not per call)
_EXPONENTS = np.arange(6.0)
_RATE_FACTORS = np.arange(1.0, 6.0)
_ACCELERATION_FACTORS = np.arange(2.0, 6.0) * np.arange(1.0, 5.0)


def quintic_to_rest(d0: np.ndarray, v0: np.ndarray, a0: np.ndarray, T: float) -> np.ndarray:
    r"""Coefficients ``(6, n)`` of :math:`\delta(\tau) = \sum_k c_k\tau^k` with :math:`\delta(0) = d_0`,
    :math:`\dot\delta(0) = v_0`, :math:`\ddot\delta(0) = a_0` and zero value, rate and acceleration at ``T``
    (a batch of runs: ``d0, v0`` ``(B, n)`` give ``(6, B, n)``)."""
    A = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    a0 = np.broadcast_to(a0, d0.shape)
    rhs = -np.stack([d0 + v0 * T + 0.5 * a0 * T**2, v0 + a0 * T, a0])
    if d0.ndim == 1:
        return np.vstack([d0, v0, 0.5 * a0, np.linalg.solve(A, rhs)])
    high = np.linalg.solve(A, rhs.reshape(3, -1)).reshape(rhs.shape)  # a batch: (3, B, n)
    return np.concatenate([d0[None], v0[None], 0.5 * a0[None], high])


class QuinticBlend:
    """The shaped reference (module doc) over a blend of ``duration`` [s] (``0``: the desired path itself)."""

    def __init__(self, duration: float) -> None:
        if not duration >= 0:
            raise ConfigurationError(f"blend_time must be >= 0 s, got {duration!r}")
        self.duration = float(duration)
        self.reset()

    def reset(self) -> None:
        """Forget the initial state (the next call fixes the offset anew)."""
        self.t0: float | None = None
        self.coefficients: np.ndarray | None = None

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> Reference:
        """The reference to track at ``t`` [s], given the measured ``q, dq`` ``(n,)`` and the desired ``ref``."""
        if self.duration == 0.0:
            return ref
        if self.t0 is None:
            self.t0 = float(t)
            self.coefficients = quintic_to_rest(ref.q - q, ref.dq - dq, np.asarray(ref.ddq, dtype=float),
                                                self.duration)
        tau = float(t) - self.t0
        if tau >= self.duration:
            return ref
        c = self.coefficients
        assert c is not None
        powers = tau ** _EXPONENTS
        if c.ndim == 2:
            d = powers @ c
            v = (_RATE_FACTORS * powers[:5]) @ c[1:]
            a = (_ACCELERATION_FACTORS * powers[:4]) @ c[2:]
        else:  # a batch: coefficients (6, B, n)
            d = np.tensordot(powers, c, axes=1)
            v = np.tensordot(_RATE_FACTORS * powers[:5], c[1:], axes=1)
            a = np.tensordot(_ACCELERATION_FACTORS * powers[:4], c[2:], axes=1)
        return Reference(ref.q - d, ref.dq - v, ref.ddq - a)
