"""What every run of a campaign computes: the options, the figures of one run, the success rule, the columns."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from ..analysis import metrics
from ..results import SimulationResult
from ..sim.options import SimOptions

#: Default success bound on ``max_j max_t |e_j|`` over the tracking window [rad].
DEFAULT_SUCCESS_BOUND = 0.1
#: Metric columns given per joint (suffix ``_1 .. _n``), in :func:`ffsr_pin.analysis.metrics.summary`'s naming.
PER_JOINT_METRICS = ("rms_error", "max_error", "iae", "max_torque", "torque_variation", "model_error")
#: Scalar metric columns.
SCALAR_METRICS = ("torque_energy", "momentum_drift", "final_lambda_hat")
#: Columns that vary between campaigns of identical results (excluded when comparing stores): the times, the
#: worker, and how the run was stepped (``stepped``, ``alone_reason``: they depend on ``--vectorize``, the results do
#: not).
NONDETERMINISTIC_COLUMNS = ("wall_time", "cpu_time", "worker", "stepped", "alone_reason")
#: The statuses a run can end with.
STATUSES = ("ok", "diverged", "invalid_plant", "error")
# ---------------------------------------------------------------------------------------------- options
@dataclass(frozen=True)
class RunOptions:
    """What every run of a campaign computes (identical on all workers).

    Attributes:
        tracking_window: the window of the error metrics and the success rule, a
            :class:`~ffsr_pin.analysis.metrics.Window` or ``(t_start, t_end)`` [s] (clipped to
            the run); ``None``: :data:`ffsr_pin.analysis.metrics.TRACKING_WINDOW`. The rule
            that resolves a window is in :mod:`ffsr_pin.analysis.metrics` (section *Windows*).
        learning_window: the same for ``model_error`` (default :data:`~ffsr_pin.analysis.metrics.LEARNING_WINDOW`).
        success_bound: a run succeeds when it does not diverge and
            ``max_j max_{t in window} |e_j(t)| <= success_bound`` [rad] (:func:`run_succeeded`).
        save_series: also store each run's full time series (``.npz``).
        simulate_options: how every run is stepped, a :class:`~ffsr_pin.sim.options.SimOptions` (over the
            scenario's own, :meth:`~ffsr_pin.scenario.presets.Scenario.run_options`); a mapping of its option
            names is made one (checked: an unknown name or a bad value is refused, named).
    """

    tracking_window: metrics.Window | tuple[float, float] | None = None
    learning_window: metrics.Window | tuple[float, float] | None = None
    success_bound: float = DEFAULT_SUCCESS_BOUND
    save_series: bool = False
    simulate_options: SimOptions = field(default_factory=SimOptions)

    def __post_init__(self) -> None:
        if not isinstance(self.simulate_options, SimOptions):
            object.__setattr__(self, "simulate_options",
                               SimOptions.from_mapping(self.simulate_options, where="simulate_options"))

    @property
    def tracking(self) -> metrics.Window:
        """The tracking window as a :class:`~ffsr_pin.analysis.metrics.Window`."""
        return metrics.as_window(self.tracking_window or metrics.TRACKING_WINDOW)

    @property
    def learning(self) -> metrics.Window:
        """The learning window as a :class:`~ffsr_pin.analysis.metrics.Window`."""
        return metrics.as_window(self.learning_window or metrics.LEARNING_WINDOW)

    def windows(self, t_final: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """The tracking and learning windows ``(start, end)`` [s] on a run from 0 to ``t_final`` [s]."""
        return self.tracking.bounds(0.0, t_final), self.learning.bounds(0.0, t_final)

    def check(self, t_final: float, dt: float) -> None:
        """Refuse windows that hold too few samples of a run of ``t_final`` [s] sampled every ``dt`` [s].

        Raises:
            ConfigurationError: naming the window (see :meth:`ffsr_pin.analysis.metrics.Window.mask`).
        """
        t = np.arange(int(round(t_final / dt)) + 1) * dt
        self.tracking.mask(t, "tracking window")
        self.learning.mask(t, "learning window")


# ---------------------------------------------------------------------------------------------- one run
def run_metrics(result: SimulationResult, tracking_window: metrics.Window | tuple[float, float],
                learning_window: metrics.Window | tuple[float, float]) -> dict[str, float | None]:
    """The figures of :func:`ffsr_pin.analysis.metrics.summary`, flattened per joint (``name_1 .. name_n``).

    Errors [rad] and torque variation over ``tracking_window``; ``model_error``
    over ``learning_window`` (``None`` if the controller exposes no ``f_hat``
    or ``f`` was not recorded); ``iae`` [rad s], torque peak [N m] and
    ``torque_energy`` [N^2 m^2 s] over the whole run.
    """
    summary = metrics.summary(result, tracking_window=tracking_window, learning_window=learning_window)
    out: dict[str, float | None] = {}
    for name in PER_JOINT_METRICS:
        values = summary[name]
        for j in range(result.n):
            out[f"{name}_{j + 1}"] = None if values is None else float(values[j])
    for name in ("torque_energy", "momentum_drift", "final_lambda_hat"):
        out[name] = None if summary[name] is None else float(summary[name])
    return out


def run_succeeded(status: str, max_errors: Iterable[float | None], success_bound: float) -> bool:
    """The success rule: ``status == "ok"`` and ``max_j max_error_j <= success_bound`` [rad].

    Args:
        status: the run's status (:data:`STATUSES`).
        max_errors: the run's ``max_error_1 .. max_error_n`` over the tracking window [rad]
            (``None``: not computed, which fails).
        success_bound: the bound [rad]; a run exactly at the bound succeeds.
    """
    errors = [math.nan if e is None else float(e) for e in max_errors]
    if status != "ok" or not errors or not all(math.isfinite(e) for e in errors):
        return False
    return max(errors) <= success_bound
