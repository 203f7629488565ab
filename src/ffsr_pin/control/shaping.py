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


class RecoveryBlend:
    r"""The reference re-joined to the desired path after the actuator's limits let go (the reference hedge).

    While the torque is clipped the plant falls behind by what the actuator could not deliver; that error is not
    the law's to learn (the weights are frozen meanwhile, conditional integration) and, tracked as it stands, it
    decays only at the sliding surface's rate :math:`\Lambda`. At the first period without clipping after a
    clipped one, :meth:`restart` moves the reference onto the measured state, :math:`q_r^\star = q_r - \delta`
    with :math:`\delta(0) = q_r - q`, :math:`\dot\delta(0) = \dot q_r - \dot q`, :math:`\ddot\delta(0) = 0`, and
    joins it back to :math:`q_r` along the quintic of :func:`quintic_to_rest` over ``duration`` [s]: the lag the
    actuator left is then removed on a stated time, not at :math:`\Lambda` (``docs/control-law.md``, "Actuator
    limits"). ``q_r`` is the reference handed in (the desired path, or the initial blend's). Per run for a batch.
    """

    def __init__(self, duration: float) -> None:
        if not duration > 0:
            raise ConfigurationError(f"recovery_time must be > 0 s, got {duration!r}")
        self.duration = float(duration)
        self.reset()

    def reset(self) -> None:
        """No offset (the reference handed in, unchanged, until the next :meth:`restart`)."""
        self.t0: float | np.ndarray = -np.inf
        self.coefficients: np.ndarray | None = None

    def restart(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference, runs: object = True) -> None:
        """Start the offset from the measured ``q, dq`` at ``t`` [s]; for a batch (``q`` ``(B, n)``) only in the
        runs where ``runs`` ``(B,)`` is true."""
        c = quintic_to_rest(np.asarray(ref.q - q, dtype=float), np.asarray(ref.dq - dq, dtype=float),
                            np.zeros(q.shape[-1]), self.duration)
        if q.ndim == 1:
            self.t0, self.coefficients = float(t), c
            return
        if self.coefficients is None:
            self.t0, self.coefficients = np.full(q.shape[0], -np.inf), np.zeros_like(c)
        which = np.asarray(runs, dtype=bool)
        self.coefficients[:, which] = c[:, which]
        np.asarray(self.t0)[which] = float(t)

    def __call__(self, t: float, ref: Reference) -> Reference:
        """The reference to track at ``t`` [s]: ``ref`` minus the offset while a recovery runs."""
        c = self.coefficients
        if c is None:
            return ref
        tau = float(t) - self.t0
        active = tau < self.duration
        if not np.any(active):
            return ref
        k = np.arange(6)
        if c.ndim == 2:
            powers = tau ** k
        else:  # a batch: one time since the restart per run (finished or never started runs: a zero offset)
            powers = (np.where(active, tau, 0.0)[None] ** k[:, None]) * active
        weights = k.reshape(-1, *([1] * (powers.ndim - 1)))  # k, broadcast against powers
        d = np.einsum("k...,k...n->...n", powers, c)
        v = np.einsum("k...,k...n->...n", weights[1:] * powers[:5], c[1:])
        a = np.einsum("k...,k...n->...n", weights[2:] * weights[1:5] * powers[:4], c[2:])
        return Reference(ref.q - d, ref.dq - v, ref.ddq - a)
