r""":class:`TaskSpaceAdaptiveNN` -- the paper's adaptive NN law (any registered preset, e.g.
``"robust"``) on the task error mapped to the joints: it is given the joint reference
:math:`q_d = q + J^\# e`, :math:`\dot q_d = J^\#\dot x_d + N k_0(q_0 - q)`,
:math:`\ddot q_d = J^\#(\ddot x_d - \dot J\dot q)`, so its :math:`e = J^\# e_x` and
:math:`s = J^\#(\dot x_d - J\dot q + \Lambda e_x) - N\dot q + \dots` are built from the task error.
* :class:`ReactionNullSpaceController` -- RMRC whose rate command also drives the base angular

On the reduced (zero-momentum) dynamics :math:`M^*\ddot q + c^* = \tau`, with the task error :math:`e`, the
rows :math:`J = J^*` of the task and the shared part of the laws in :mod:`.law` (:math:`J^\#` the damped
least-squares inverse, :func:`~ffsr_pin.control.task_space.paths.damped_pseudo_inverse`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ...exceptions import ConfigurationError
from ...trajectories import Reference
from ..base import Controller
from ..parameters import FromPreset, Parameter, check_values
from ..registry import PARAMETERS, build_controller, register_controller
from .law import TaskSpaceController
from .observation import Observation, ObservingController
from .paths import damped_pseudo_inverse
from .task_parameters import DAMPING, POSTURE, POSTURE_GAIN, THRESHOLD, task_frame


class TaskSpaceAdaptiveNN(TaskSpaceController):
    r"""A joint-space law (the adaptive NN law) driven by the task error mapped to the joints (module doc).

    Args:
        inner: the joint-space controller, e.g. an
            :class:`~ffsr_pin.control.adaptive_law.AdaptiveNNRobustController` (not modified).
        frame: the controlled frame.
        damping, threshold: of :math:`J^\#`.
        posture_gain: :math:`k_0` [1/s].
    """

    name = "task_adaptive_nn"

    def __init__(self, inner: Controller, frame: str, *, damping: float = 0.05, threshold: float = 0.05,
                 posture: Any = None, posture_gain: float = 1.0) -> None:
        if isinstance(inner, ObservingController):
            raise ConfigurationError("TaskSpaceAdaptiveNN wraps a joint-space controller")
        check_values(TASK_ADAPTIVE_NN_PARAMETERS, {"damping": damping, "threshold": threshold, "posture": posture,
                                                   "posture_gain": posture_gain}, inner.n)
        self.inner = inner
        self.damping, self.threshold = float(damping), float(threshold)
        super().__init__(inner.n, frame, dt=inner.dt, posture=posture, posture_gain=posture_gain)
        self.log_names = TaskSpaceController.log_names + tuple(inner.log_names)  # type: ignore[misc]

    def reset(self) -> None:
        super().reset()
        if hasattr(self, "inner"):
            self.inner.reset()

    def internals(self) -> dict[str, np.ndarray]:
        values = {name: np.asarray(getattr(self, name), dtype=float) for name in TaskSpaceController.log_names}
        values.update(self.inner.internals())
        return values

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        task_ref, frame, J, e, _ = self._task(obs, ref)
        Jinv = damped_pseudo_inverse(J, self.damping, self.threshold)
        z = self._posture_rate(obs)
        joint_ref = Reference(q=obs.q + Jinv @ e, dq=Jinv @ task_ref.twist + z - Jinv @ (J @ z),
                              ddq=Jinv @ (task_ref.task_acceleration - frame.drift[:len(e)]))
        return self.inner.compute(t, obs.q, obs.dq, joint_ref)



#: The joint presets ``task_adaptive_nn`` can wrap: those declaring the parameters of ``robust`` (the adaptive
#: NN presets), whose parameters it passes on (below).
_INNER_TEMPLATE = "robust"
_INNER_NAMES = [p.name for p in PARAMETERS[_INNER_TEMPLATE] or ()]
INNER_PRESETS: tuple[str, ...] = tuple(name for name, declared in PARAMETERS.items()
                                       if declared is not None and [p.name for p in declared] == _INNER_NAMES)

#: ``task_adaptive_nn``: :class:`TaskSpaceAdaptiveNN` around a joint preset ``inner``. Its own parameters, then
#: the inner preset's, each passed on only when given (checked again by the inner preset's declaration, which
#: resolves the rest: its defaults and the shared joint gains Kp, Kd, Lambda, ... of ``scenario.gains``).
TASK_ADAPTIVE_NN_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("inner", "choice", _INNER_TEMPLATE, "", "the joint-space adaptive preset driven by the task error",
              choices=INNER_PRESETS),
    DAMPING, THRESHOLD, POSTURE, POSTURE_GAIN,
    *(replace(p, default=FromPreset("inner"), shared=False, description=f"inner preset: {p.description}")
      for p in PARAMETERS[_INNER_TEMPLATE] or ()),
)



@register_controller("task_adaptive_nn", TASK_ADAPTIVE_NN_PARAMETERS)
def _task_adaptive_nn(scenario: Any, *, inner: str, damping: float, threshold: float, posture: Any,
                      posture_gain: float, **inner_params: Any) -> Controller:
    frame = task_frame(scenario, "task_adaptive_nn")
    given = {key: value for key, value in inner_params.items() if not isinstance(value, FromPreset)}
    return TaskSpaceAdaptiveNN(build_controller(inner, scenario, **given), frame, damping=damping,
                               threshold=threshold, posture=posture, posture_gain=posture_gain)
