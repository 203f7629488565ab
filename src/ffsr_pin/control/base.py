r"""The controller interface shared by every control law.

A controller sees only time, the measured joint state and the reference:
``compute(t, q, dq, ref) -> tau``, called once per control period ``dt``
[s]; the torque is held over the period by whoever runs it (the simulator, a
campaign, a hardware loop). Adaptive states are explicit attributes, advanced
by the controller's own discretization over one period; the values listed in
``log_names`` are returned by :meth:`Controller.internals` for logging.

A law whose math is written on arrays (:mod:`ffsr_pin.control.batching`) declares
``batchable = True``: :meth:`Controller.batched` then gives a copy that advances ``B`` runs
together, ``compute(t, q (B, n), dq (B, n), ref) -> (B, n)``, every internal state with a
leading axis ``B`` -- the SAME code as the single run, on arrays one axis longer.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from ..exceptions import ConfigurationError, FeatureUnavailable
from ..trajectories import Reference
from ..validation import as_matrix_gain
from .batching import apply_gain


class Controller(ABC):
    """Base class of joint-torque controllers for ``n`` joints.

    Attributes:
        n: number of controlled joints.
        dt: the control period [s] the controller's discretization assumes,
            or ``None`` for a memoryless law that works at any rate.
        log_names: names of internals exposed by :meth:`internals`.
        name: a short name used in tables and files.
        batch_size: ``None`` for one run; ``B`` for a copy made by :meth:`batched`.
        batchable: the law's math works on a leading batch axis (class attribute).
    """

    log_names: ClassVar[tuple[str, ...]] = ()
    name: str = "controller"
    batchable: ClassVar[bool] = False
    batch_size: int | None = None

    def __init__(self, n: int, *, dt: float | None = None) -> None:
        if n < 1:
            raise ConfigurationError(f"a controller needs n >= 1 joints, got {n}")
        if dt is not None and not dt > 0:
            raise ConfigurationError(f"control period dt must be positive, got {dt}")
        self.n = int(n)
        self.dt = None if dt is None else float(dt)

    def reset(self) -> None:  # noqa: B027 - memoryless controllers have nothing to reset
        """Return every internal state to its initial value."""

    @abstractmethod
    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        """Joint torques ``(n,)`` [N m] for the period starting at ``t`` [s]."""

    def internals(self) -> dict[str, np.ndarray]:
        """Current values of the internals named in ``log_names`` (for a batch: each with a leading axis ``B``)."""
        values = {name: np.asarray(getattr(self, name), dtype=float) for name in self.log_names}
        if self.batch_size is not None:  # a per-run scalar that all runs share (e.g. omega): one per run
            values = {k: np.broadcast_to(v, (self.batch_size,)) if v.ndim == 0 else v for k, v in values.items()}
        return values

    def paths(self) -> dict[str, str]:
        """Which implementation each part of the law took, where a part has several (the adaptive law's network:
        ``{"network": "compiled", ...}``); a result's ``meta["controller_paths"]``. None here: ``{}``."""
        return {}

    def batched(self, size: int) -> Controller:
        """A fresh copy of this law (same parameters, initial state) that advances ``size`` runs together.

        ``compute(t, q, dq, ref)`` of the copy takes ``q, dq`` ``(size, n)`` (row ``b``: run ``b``) and a
        reference whose arrays are ``(n,)`` (shared) or ``(size, n)``, and returns ``(size, n)``. Run ``b``
        of the copy computes what this law computes alone, to rounding.

        Raises:
            FeatureUnavailable: the law has no array form (``batchable`` is false); run it one at a time.
            ConfigurationError: ``size < 1``.
        """
        if not type(self).batchable:
            raise FeatureUnavailable(f"controller {self.name!r} ({type(self).__name__}) has no batched form; "
                                     "its runs are stepped one at a time")
        if isinstance(size, bool) or int(size) != size or size < 1:
            raise ConfigurationError(f"a batch needs size >= 1 runs, got {size!r}")
        if self.batch_size is not None:
            raise ConfigurationError(f"controller {self.name!r} is already a batch of {self.batch_size}")
        clone = copy.copy(self)
        clone.batch_size = int(size)
        clone._own_parts()
        clone.reset()
        return clone

    def _own_parts(self) -> None:  # noqa: B027 - stateless laws share every part with the original
        """Give a :meth:`batched` copy its own copy of every part that holds state (the copy is shallow)."""



class ControllerWrapper(Controller):
    """A controller that wraps another (``inner``): its ``n``, ``dt``, ``name``, ``log_names`` and
    internals, and read-only attributes such as ``Lambda`` (for ``record_f``), are the inner law's.

    Subclasses override :meth:`compute` (and :meth:`reset`, which by default resets ``inner``).
    """

    def __init__(self, inner: Controller) -> None:
        super().__init__(inner.n, dt=inner.dt)
        self.inner = inner
        self.name = getattr(inner, "name", type(inner).__name__)
        self.log_names = inner.log_names  # type: ignore[misc]

    def reset(self) -> None:
        self.inner.reset()

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        return self.inner.compute(t, q, dq, ref)

    def internals(self) -> dict[str, np.ndarray]:
        return self.inner.internals()

    def paths(self) -> dict[str, str]:
        return self.inner.paths()

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or "inner" not in self.__dict__:
            raise AttributeError(name)
        return getattr(self.__dict__["inner"], name)

def tracking_errors(
    q: np.ndarray, dq: np.ndarray, ref: Reference, Lambda: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""The paper's error signals, all ``(n,)`` (or ``(B, n)`` for a batch of runs).

    :math:`e = q_d - q`, :math:`\dot e = \dot q_d - \dot q`, :math:`s = \dot e + \Lambda e`,
    :math:`\dot q_r = \dot q_d + \Lambda e`, :math:`\ddot q_r = \ddot q_d + \Lambda \dot e`.

    Returns:
        ``(e, de, s, dq_r, ddq_r)``.
    """
    e = ref.q - q
    de = ref.dq - dq
    Le = apply_gain(Lambda, e)
    return e, de, de + Le, ref.dq + Le, ref.ddq + apply_gain(Lambda, de)


def gain(value: object, n: int, name: str) -> np.ndarray:
    """A gain as an ``(n, n)`` SPD matrix from a scalar, a diagonal or a matrix."""
    return as_matrix_gain(value, n, name)
