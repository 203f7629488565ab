r"""The planned joint motion as an ordinary :class:`~ffsr_pin.trajectories.Trajectory`, with its torques.

A plan is a sequence of knots :math:`t_k = k h` (``k = 0..N``) with the joint state
:math:`(q_k, \dot q_k)` and a torque :math:`\tau_k` held over :math:`[t_k, t_{k+1})`.
Between two knots the torque is constant, so the planned motion is smooth there and its
acceleration jumps only at the knots. :class:`PlannedTrajectory` is, on each interval, the
quintic Hermite polynomial matching :math:`q, \dot q` at both knots and the accelerations
the interval's torque gives at both ends, :math:`\ddot q_k^+ = a(x_k, \tau_k)` and
:math:`\ddot q_{k+1}^- = a(x_{k+1}, \tau_k)` (:math:`O(h^6)` from the planned motion; exact
derivatives, never differences). Before ``0`` and after ``T = N h`` it holds the end
configuration at rest.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import ConfigurationError, ShapeError
from ..trajectories import Reference, Trajectory

#: Rows: the quintic Hermite basis functions of ``(p_0, h v_0, h^2 a_0, p_1, h v_1, h^2 a_1)``;
#: columns: the coefficients of ``x^0 .. x^5`` on the unit interval.
_HERMITE = np.array([
    [1.0, 0.0, 0.0, -10.0, 15.0, -6.0],
    [0.0, 1.0, 0.0, -6.0, 8.0, -3.0],
    [0.0, 0.0, 0.5, -1.5, 1.5, -0.5],
    [0.0, 0.0, 0.0, 10.0, -15.0, 6.0],
    [0.0, 0.0, 0.0, -4.0, 7.0, -3.0],
    [0.0, 0.0, 0.0, 0.5, -1.0, 0.5],
])

#: A time within this fraction of a step of a knot counts as the knot (control samples land on knots).
_KNOT_SNAP = 1e-9


class PlannedTrajectory(Trajectory):
    r"""Piecewise quintic Hermite joint trajectory through a plan's knots, plus its held torques.

    Args:
        step: knot spacing ``h`` [s].
        q: joint coordinates at the knots ``(N + 1, n)`` [rad or m].
        dq: joint rates at the knots ``(N + 1, n)``.
        ddq_start: accelerations just after each knot ``k < N``, ``(N, n)`` (interval ``k``'s torque).
        ddq_end: accelerations just before each knot ``k + 1``, ``(N, n)`` (interval ``k``'s torque).
        tau: torques ``(N, n)`` [N m], ``tau[k]`` held over ``[t_k, t_{k+1})``.

    Attributes:
        n: joints.
        step: ``h`` [s].
        duration: ``T = N h`` [s].
        knots: ``t_k`` ``(N + 1,)`` [s].
        q: ``(N + 1, n)``, as given.
        dq: ``(N + 1, n)``, as given.
        tau: ``(N, n)``, as given.
        plan: the :class:`~ffsr_pin.planning.problem.Plan` this trajectory belongs to (set by
            :func:`~ffsr_pin.planning.problem.plan_motion`), or ``None``.
    """

    plan: Any = None

    def __init__(self, step: float, q: ArrayLike, dq: ArrayLike, ddq_start: ArrayLike, ddq_end: ArrayLike,
                 tau: ArrayLike) -> None:
        if not (math.isfinite(step) and step > 0):
            raise ConfigurationError(f"the plan's step must be positive, got {step}")
        self.q, self.dq = np.array(q, dtype=float), np.array(dq, dtype=float)
        if self.q.ndim != 2 or self.q.shape[0] < 2:
            raise ShapeError("planned q", (-1, -1), self.q.shape)
        count, self.n = self.q.shape[0] - 1, self.q.shape[1]
        arrays = {"planned dq": (self.dq, count + 1)}
        self.tau = np.array(tau, dtype=float)
        a0, a1 = np.asarray(ddq_start, dtype=float), np.asarray(ddq_end, dtype=float)
        arrays.update({"planned ddq_start": (a0, count), "planned ddq_end": (a1, count),
                       "planned tau": (self.tau, count)})
        for name, (array, rows) in arrays.items():
            if array.shape != (rows, self.n):
                raise ShapeError(name, (rows, self.n), array.shape)
        self.step = float(step)
        self.duration = count * self.step
        self.knots = self.step * np.arange(count + 1)
        h = self.step
        data = np.stack([self.q[:-1], h * self.dq[:-1], h * h * a0, self.q[1:], h * self.dq[1:], h * h * a1], axis=1)
        self._coefficients = np.einsum("bp,kbn->kpn", _HERMITE, data)  # (N, 6 powers, n)
        self._rest = np.zeros(self.n)

    def interval(self, t: float) -> int:
        """The index ``k`` of the interval ``[t_k, t_{k+1})`` holding ``t`` (a time on a knot belongs to the
        interval it starts), or ``-1`` before the plan and ``N`` from its end on."""
        x = t / self.step
        k = math.floor(x + _KNOT_SNAP)
        return -1 if k < 0 else min(k, len(self.tau))

    def sample(self, t: float) -> Reference:
        k = self.interval(t)
        if k < 0 or k >= len(self.tau):
            end = self.q[0] if k < 0 else self.q[-1]
            return Reference(q=end.copy(), dq=self._rest.copy(), ddq=self._rest.copy())
        x = t / self.step - k
        powers = np.array([1.0, x, x * x, x**3, x**4, x**5])
        slopes = np.array([0.0, 1.0, 2 * x, 3 * x * x, 4 * x**3, 5 * x**4])
        curvatures = np.array([0.0, 0.0, 2.0, 6 * x, 12 * x * x, 20 * x**3])
        c = self._coefficients[k]
        return Reference(q=powers @ c, dq=slopes @ c / self.step, ddq=curvatures @ c / self.step**2)

    def torque(self, t: float) -> np.ndarray:
        """The planned torque ``(n,)`` [N m] at ``t`` [s]: ``tau[k]`` on ``[t_k, t_{k+1})``, zero outside the plan."""
        k = self.interval(t)
        return self._rest.copy() if k < 0 or k >= len(self.tau) else self.tau[k].copy()
