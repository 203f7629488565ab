r"""What a controller may observe beyond ``(q, dq)``: one typed, frozen :class:`Observation`.

Joint-space laws keep ``compute(t, q, dq, ref)``. A law that needs the base
pose and twist, a frame's pose and twist, :math:`J^*`, :math:`M^*` or
:math:`c^*` subclasses :class:`ObservingController`: it declares what it
observes in :attr:`ObservingController.observes` (an
:class:`ObservationRequest`: the frames) and implements
``compute_observed(t, obs, ref)``. Whoever runs the loop builds the
observation with :func:`observe` from the plant's full state ``(q_full, v)``
and calls :func:`control`:

* :func:`ffsr_pin.simulate` does so each control period from the TRUE plant
  (so the model terms in the observation are exact: a law that must not know
  the plant computes its own from a nominal model);
* a MuJoCo or hardware loop does the same with its measured (or estimated)
  base pose, base twist and joint state:
  ``tau = control(controller, robot, t, q_full, v, ref)``.

Nothing else about the simulator reaches a controller. Conventions: world
quantities in world axes; frame twists and :math:`J^*` in
``LOCAL_WORLD_ALIGNED`` (frame origin, world axes) ``[linear; angular]``; the
base twist in the LOCAL base frame (Pinocchio's free-flyer velocity).
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...dynamics import configuration
from ...exceptions import ConfigurationError, UnknownFrameError
from ...model.robot import SpaceRobot
from ...trajectories import Reference
from ...validation import as_vector, is_checked_vector
from ..base import Controller


@dataclass(frozen=True)
class ObservationRequest:
    """What an :class:`ObservingController` observes: the frames whose pose, twist and :math:`J^*` it needs."""

    frames: tuple[str, ...] = ()


@dataclass(frozen=True)
class FrameObservation:
    r"""One frame at one instant.

    Attributes:
        name: the frame.
        position: origin in the world ``(3,)`` [m].
        rotation: orientation in the world ``(3, 3)``.
        twist: ``[linear; angular]`` ``(6,)`` [m/s, rad/s] of the origin, world axes.
        jacobian: :math:`J^*` ``(6, n)`` (zero-momentum generalized Jacobian, world axes).
        drift: the frame's classical acceleration at :math:`\ddot q = 0` ``(6,)`` [m/s^2, rad/s^2]:
            :math:`\ddot x = J^*\ddot q + \text{drift}`.
    """

    name: str
    position: np.ndarray
    rotation: np.ndarray
    twist: np.ndarray
    jacobian: np.ndarray
    drift: np.ndarray


@dataclass(frozen=True)
class Observation:
    r"""The plant at one control instant, as a task-space law sees it (all arrays are copies).

    Attributes:
        t: time [s].
        q, dq: joint coordinates and rates ``(n,)`` (continuous joints as angles).
        base_pose: ``(7,)`` ``[x, y, z, qx, qy, qz, qw]`` in the world.
        base_rotation: ``(3, 3)`` base orientation in the world.
        base_twist: ``(6,)`` ``[linear; angular]`` in the LOCAL base frame.
        base_jacobian: :math:`J_b^* = -H_b^{-1}H_{bm}` ``(6, n)``: the base twist of zero-momentum
            motion is :math:`J_b^*\dot q` (LOCAL base frame).
        M: :math:`M^*` ``(n, n)``.
        bias: :math:`c^*` ``(n,)`` [N m] at the observed velocity: :math:`M^*\ddot q + c^* = \tau`.
        frames: name -> :class:`FrameObservation` of every requested frame.
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    base_pose: np.ndarray
    base_rotation: np.ndarray
    base_twist: np.ndarray
    base_jacobian: np.ndarray
    M: np.ndarray
    bias: np.ndarray
    frames: Mapping[str, FrameObservation] = field(default_factory=dict)

    def frame(self, name: str) -> FrameObservation:
        """The observation of ``name``.

        Raises:
            UnknownFrameError: the frame was not requested (the message lists the observed ones).
        """
        if name not in self.frames:
            raise UnknownFrameError(name, list(self.frames))
        return self.frames[name]


def observe(robot: SpaceRobot, q_full: Any, v: Any, frames: Sequence[str] = (), *, t: float = 0.0,
            q: Any = None) -> Observation:
    """Build the :class:`Observation` of the full state ``(q_full (nq,), v (nv,))`` of ``robot``.

    Args:
        robot: the model the terms are computed with (the TRUE plant in :func:`ffsr_pin.simulate`).
        q_full: Pinocchio's configuration (unit blocks normalized by the usual rule).
        v: Pinocchio's velocity ``[base twist (LOCAL); dq]`` ``(nv,)``.
        frames: names of the frames to observe.
        t: time [s], passed through.
        q: the joint coordinates ``(n,)`` if the caller tracks them (continuous angles unwrapped
            along the run); default: from ``q_full``, in :math:`(-\\pi, \\pi]`.

    Raises:
        ShapeError, ConfigurationError, UnknownFrameError: bad input.
    """
    model = robot.model
    q_full = configuration.normalized_configuration(model, q_full)
    if not is_checked_vector(v, model.nv):
        v = as_vector(v, model.nv, "v")
    if q is None:
        coords = robot.joint_coordinates(q_full)
    else:
        coords = (q if is_checked_vector(q, robot.n) else as_vector(q, robot.n, "q")).copy()
    return observed_state(robot, q_full, v, tuple(frames), [robot.frame_id(name) for name in frames], t=t, q=coords)


def observed_state(robot: SpaceRobot, q_full: np.ndarray, v: np.ndarray, frames: tuple[str, ...],
                   ids: Sequence[int], *, t: float, q: np.ndarray) -> Observation:
    """The :class:`Observation` of a state already checked: what :func:`observe` builds once it has checked its
    input, and what a loop builds each period from its plant's state (whose guard has checked it: finite, of the
    model's sizes, unit blocks normalized).

    Args:
        q_full: ``(nq,)`` normalized, the observation's own (its base pose is a view of it: not copied here); v:
            ``(nv,)``; q: the joint coordinates ``(n,)``, the observation's own (not copied here); frames, ids: the
            observed frames and their indices (:meth:`SpaceRobot.frame_id`).
    """
    # one call of the robot's dynamics backend (the compiled one: one C++ call; the Python one: Pinocchio's
    # bindings through reduction.task_space_terms)
    M, bias, base_jacobian, base_rotation, terms = robot.backend.observation(q_full, v, ids)
    # The frozen dataclasses' fields set at once (their __init__ sets them one by one through object.__setattr__, a
    # tenth of a period's Python), as trajectories.own_copy sets a reference's; the joint rates and the base twist
    # are the two parts of one copy of v.
    observed = {}
    for name, (position, rotation, twist, jacobian, drift) in zip(frames, terms, strict=True):
        observed[name] = frame = object.__new__(FrameObservation)
        frame.__dict__.update(name=name, position=position, rotation=rotation, twist=twist, jacobian=jacobian,
                              drift=drift)
    velocity = v.copy()
    observation = object.__new__(Observation)
    observation.__dict__.update(t=float(t), q=q, dq=velocity[6:], base_pose=q_full[:7],
                                base_rotation=base_rotation, base_twist=velocity[:6], base_jacobian=base_jacobian,
                                M=M, bias=bias, frames=observed)
    return observation


class ObservingController(Controller):
    """A controller that needs more than ``(q, dq)``: it declares :attr:`observes` and implements
    :meth:`compute_observed`. Run it with :func:`control` (as :func:`ffsr_pin.simulate` does).

    Attributes:
        observes: the :class:`ObservationRequest` (set by the subclass).
    """

    observes: ObservationRequest = ObservationRequest()

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        raise ConfigurationError(
            f"controller {self.name!r} observes more than (q, dq): call compute_observed(t, observe(robot, "
            "q_full, v, controller.observes.frames), ref), or ffsr_pin.control.task_space.control(...)")

    @abstractmethod
    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        """Joint torques ``(n,)`` [N m] for the period starting at ``t`` [s] from the observation."""


def control(controller: Controller, robot: SpaceRobot, t: float, q_full: Any, v: Any, ref: Reference, *,
            q: Any = None) -> np.ndarray:
    """One control call of any controller from the plant's full state: the one entry point of every loop.

    A joint-space controller gets ``compute(t, q, dq, ref)``; an :class:`ObservingController` gets
    ``compute_observed(t, observe(robot, q_full, v, its frames), ref)``.

    Args:
        q: joint coordinates ``(n,)`` if the loop tracks them (see :func:`observe`).
    """
    if isinstance(controller, ObservingController):
        obs = observe(robot, q_full, v, controller.observes.frames, t=t, q=q)
        return np.asarray(controller.compute_observed(t, obs, ref), dtype=float)
    coords = robot.joint_coordinates(q_full) if q is None else as_vector(q, robot.n, "q")
    v = as_vector(v, robot.model.nv, "v")
    return np.asarray(controller.compute(t, coords, v[6:], ref), dtype=float)
