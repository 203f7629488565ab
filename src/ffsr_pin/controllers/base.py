r"""The controller interface shared by every control law.

A controller sees only time, the measured joint state and the reference:
``compute(t, q, dq, ref) -> tau``, called once per control period ``dt``
[s]; the torque is held over the period by whoever runs it (the simulator, a
campaign, a hardware loop). Adaptive states are explicit attributes, advanced
by the controller's own discretization over one period; the values listed in
``log_names`` are returned by :meth:`Controller.internals` for logging.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from ..exceptions import ConfigurationError
from ..trajectories import Reference
from ..validation import as_matrix_gain


class Controller(ABC):
    """Base class of joint-torque controllers for ``n`` joints.

    Attributes:
        n: number of controlled joints.
        dt: the control period [s] the controller's discretization assumes,
            or ``None`` for a memoryless law that works at any rate.
        log_names: names of internals exposed by :meth:`internals`.
        name: a short name used in tables and files.
    """

    log_names: ClassVar[tuple[str, ...]] = ()
    name: str = "controller"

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
        """Current values of the internals named in ``log_names``."""
        return {name: np.asarray(getattr(self, name), dtype=float) for name in self.log_names}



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

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or "inner" not in self.__dict__:
            raise AttributeError(name)
        return getattr(self.__dict__["inner"], name)

def tracking_errors(
    q: np.ndarray, dq: np.ndarray, ref: Reference, Lambda: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""The paper's error signals, all ``(n,)``.

    :math:`e = q_d - q`, :math:`\dot e = \dot q_d - \dot q`, :math:`s = \dot e + \Lambda e`,
    :math:`\dot q_r = \dot q_d + \Lambda e`, :math:`\ddot q_r = \ddot q_d + \Lambda \dot e`.

    Returns:
        ``(e, de, s, dq_r, ddq_r)``.
    """
    e = ref.q - q
    de = ref.dq - dq
    Le = Lambda @ e
    return e, de, de + Le, ref.dq + Le, ref.ddq + Lambda @ de


def gain(value: object, n: int, name: str) -> np.ndarray:
    """A gain as an ``(n, n)`` SPD matrix from a scalar, a diagonal or a matrix."""
    return as_matrix_gain(value, n, name)
