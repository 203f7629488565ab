r"""Desired joint trajectories with exact derivatives.

A :class:`Trajectory` maps time ``t`` [s] to a :class:`Reference` holding
:math:`q_d, \dot q_d, \ddot q_d`, each ``(n,)``, computed in closed form
(never by differencing).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .exceptions import ConfigurationError, ShapeError
from .validation import as_vector


@dataclass(frozen=True)
class Reference:
    """Desired state at one instant: ``q``, ``dq``, ``ddq``, each ``(n,)``.

    The library's trajectories return read-only arrays (a controller that edits its reference in place is
    told so, rather than changing the trajectory or the record); copy one to edit it.
    """

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray


def own_copy(ref: Reference) -> Reference:
    """A copy of ``ref`` (of its type, e.g. a task-space reference) whose array fields are copies."""
    copy = object.__new__(type(ref))
    copy.__dict__.update({key: value.copy() if type(value) is np.ndarray else value
                          for key, value in ref.__dict__.items()})
    return copy


def guarded(ref: Reference) -> Reference:
    """``ref`` as a loop hands it to a controller: as it is when its ``q``, ``dq`` and ``ddq`` are read-only (the
    library's trajectories make their samples so, at the cost of one flag), else :func:`own_copy`, so that a
    controller editing its reference in place changes neither the trajectory (which may return arrays it
    keeps) nor the run's record of the reference."""
    if ref.q.flags.writeable or ref.dq.flags.writeable or ref.ddq.flags.writeable:
        return own_copy(ref)
    return ref


def _read_only(array: np.ndarray) -> np.ndarray:
    """A read-only view of ``array`` (the caller's array itself is left writeable)."""
    view = array.view()
    view.flags.writeable = False
    return view


class Trajectory(ABC):
    """A desired joint motion for ``n`` joints."""

    n: int

    @abstractmethod
    def sample(self, t: float) -> Reference:
        """Desired position, velocity and acceleration at time ``t`` [s]."""


class SumOfSines(Trajectory):
    r"""Per joint, :math:`q_{d,i}(t) = o_i + \sum_k A_{ik} \sin(\omega_{ik} t + \phi_{ik})`.

    Args:
        amplitudes: ``(n, K)`` [rad or m].
        frequencies: ``(n, K)`` angular frequencies [rad/s].
        phases: ``(n, K)`` [rad] (default zeros).
        offset: ``(n,)`` (default zeros).
    """

    def __init__(self, amplitudes: ArrayLike, frequencies: ArrayLike, phases: ArrayLike | None = None,
                 offset: ArrayLike | None = None) -> None:
        self.amplitudes = np.atleast_2d(np.asarray(amplitudes, dtype=float))
        self.frequencies = np.atleast_2d(np.asarray(frequencies, dtype=float))
        shape = self.amplitudes.shape
        self.phases = np.zeros(shape) if phases is None else np.atleast_2d(np.asarray(phases, dtype=float))
        for name, array in (("frequencies", self.frequencies), ("phases", self.phases)):
            if array.shape != shape:
                raise ShapeError(name, shape, array.shape)
        self.n = shape[0]
        self.offset = np.zeros(self.n) if offset is None else as_vector(offset, self.n, "offset")
        # q, dq, ddq as one weighted sum of sines (cos x = sin(x + pi/2)), evaluated by five NumPy calls:
        # rows r = 0, 1, 2 of the (3, n, K) tables give q - offset, dq and ddq.
        A, w, phi = self.amplitudes, self.frequencies, self.phases
        self._rates = np.stack([w, w, w])
        self._phases = np.stack([phi, phi + 0.5 * np.pi, phi])
        self._weights = np.stack([A, A * w, -A * w * w])

    def sample(self, t: float) -> Reference:
        values = np.einsum("rnk,rnk->rn", self._weights, np.sin(self._rates * t + self._phases))
        values[0] += self.offset
        values.flags.writeable = False  # the rows below are read-only views (Reference)
        return Reference(q=values[0], dq=values[1], ddq=values[2])


def paper_trajectory() -> SumOfSines:
    r"""The paper's Section 5 trajectory: :math:`q_{1d} = 0.5(\sin t + \sin 2t)`,
    :math:`q_{2d} = 0.5(\cos 3t + \cos 4t)` [rad]."""
    half_pi = 0.5 * np.pi
    return SumOfSines(
        amplitudes=[[0.5, 0.5], [0.5, 0.5]],
        frequencies=[[1.0, 2.0], [3.0, 4.0]],
        phases=[[0.0, 0.0], [half_pi, half_pi]],
    )


class QuinticPointToPoint(Trajectory):
    r"""Rest-to-rest quintic from ``q_start`` to ``q_goal`` over ``duration`` [s], starting at ``t0``.

    :math:`q_d = q_0 + (q_1 - q_0)(10\tau^3 - 15\tau^4 + 6\tau^5)`, :math:`\tau = (t - t_0)/T`,
    held at the ends (zero velocity and acceleration at both).
    """

    def __init__(self, q_start: ArrayLike, q_goal: ArrayLike, duration: float, t0: float = 0.0) -> None:
        self.q_start = np.asarray(q_start, dtype=float)
        self.n = self.q_start.size
        self.q_goal = as_vector(q_goal, self.n, "q_goal")
        if not duration > 0:
            raise ConfigurationError(f"duration must be positive, got {duration}")
        self.duration, self.t0 = float(duration), float(t0)

    def sample(self, t: float) -> Reference:
        T = self.duration
        x = min(max((t - self.t0) / T, 0.0), 1.0)
        inside = 0.0 < (t - self.t0) < T
        delta = self.q_goal - self.q_start
        s = 10 * x**3 - 15 * x**4 + 6 * x**5
        ds = (30 * x**2 - 60 * x**3 + 30 * x**4) / T if inside else 0.0
        dds = (60 * x - 180 * x**2 + 120 * x**3) / T**2 if inside else 0.0
        values = np.multiply.outer([s, ds, dds], delta)
        values[0] += self.q_start
        values.flags.writeable = False  # the rows below are read-only views (Reference)
        return Reference(q=values[0], dq=values[1], ddq=values[2])


class CallableTrajectory(Trajectory):
    """A user function ``fn(t) -> (q, dq, ddq)`` as a trajectory for ``n`` joints."""

    def __init__(self, fn: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]], n: int) -> None:
        self.fn = fn
        self.n = int(n)

    def sample(self, t: float) -> Reference:
        q, dq, ddq = self.fn(t)
        return Reference(q=_read_only(as_vector(q, self.n, "trajectory q")),
                         dq=_read_only(as_vector(dq, self.n, "trajectory dq")),
                         ddq=_read_only(as_vector(ddq, self.n, "trajectory ddq")))
