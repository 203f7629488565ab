r"""External wrenches on named frames of the robot: contact forces, thruster forces and torques.

A wrench is a 6-vector :math:`w = [f; \tau]` (force [N], torque [N m]) applied on one named frame
``F`` of the robot (any frame of the Pinocchio model: a link, the base, an operational frame).
``frame_of_expression`` says in which axes it is written; the point of application is always the
origin of ``F``:

* ``"world"``: :math:`f` and :math:`\tau` in the WORLD axes, :math:`f` applied at the origin
  :math:`p_F` of ``F`` and :math:`\tau` a couple (Pinocchio's ``LOCAL_WORLD_ALIGNED`` at ``F``). A
  thruster fixed in space, a contact normal known in the world. Its value in the frame's axes moves
  with the robot's pose, so the plant evaluates it at the TRUE pose of every integrator stage.
* ``"local"``: :math:`f` and :math:`\tau` in the axes of ``F`` (Pinocchio's ``LOCAL``). A thruster
  bolted to the base, a tool force measured by a wrist sensor: it turns with the frame.

About the world origin, in world axes, the wrench is
:math:`W_O = [f_w;\ \tau_w + p_F \times f_w]` with :math:`(f_w, \tau_w) = (f, \tau)` for ``"world"``
and :math:`(R_F f, R_F \tau)` for ``"local"`` (:meth:`WrenchSet.world_wrench`): the rate of change
of the system's total momentum about the world origin (``result.arrays['momentum']``).

Kinds (the value, in the axes above, as a function of time ``t`` [s] and state):

* :class:`ConstantWrench`: :math:`w`;
* :class:`PulseWrench`: :math:`w` for :math:`t_0 < t < t_1`, zero outside;
* :class:`SineWrench`: :math:`\sum_k a_k \sin(2\pi \nu_k t + \varphi_k)`;
* :class:`FunctionWrench`: a Python callable ``f(t, q_full, v) -> (6,)`` of the time, the full
  configuration ``q_full`` ``(nq,)`` (base pose included) and velocity ``v`` ``(nv,)`` (base twist
  in the base frame, joint rates).

The plant (:class:`ffsr_pin.FreeFloatingPlant`, both backends) evaluates every wrench at every
Runge-Kutta stage, at the stage's time and its configuration and velocity, and hands Pinocchio's
``aba`` one force per joint in that joint's LOCAL frame (:meth:`WrenchSet.joint_forces`). A pulse
is discontinuous: a stage on an edge takes the value from inside its step (the step
``[t_1 - h, t_1]`` sees the pulse on at ``t_1``, the next step sees it off), so a pulse whose edges
lie on the plant's step grid is integrated to the integrator's order; an edge inside a step costs an
impulse error up to :math:`|w| h` (the plant warns).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import ConfigurationError, NonFiniteError, ScheduleWarning, ShapeError
from ..validation import as_vector
from ..validation import frame_index as frame_index  # re-exported: the one frame rule

#: The values of ``frame_of_expression``.
FRAMES_OF_EXPRESSION = ("world", "local")

#: A stage time within this relative distance of a pulse edge is on the edge (rounding of ``k dt + c h``).
EDGE_TOLERANCE = 1e-9


def _wrench_vector(value: Any, argument: str) -> np.ndarray:
    return as_vector(value, 6, argument)


def _time(value: Any, argument: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigurationError(f"{argument} must be a number of seconds, got {value!r}")
    if not math.isfinite(value):
        raise ConfigurationError(f"{argument} must be finite, got {value!r}")
    return float(value)


class FrameWrench:
    """A wrench :math:`[f; \\tau]` (N, N m) on the origin of frame ``frame`` (see the module docstring).

    Args:
        frame: the name of a frame of the robot's model.
        frame_of_expression: ``"world"`` (world axes) or ``"local"`` (the axes of ``frame``).

    Attributes:
        constant: the value depends on neither time nor state (the plant evaluates it once).
    """

    kind = "wrench"
    constant = False

    def __init__(self, frame: str, frame_of_expression: str = "world") -> None:
        if not isinstance(frame, str) or not frame:
            raise ConfigurationError(f"a wrench's frame must be a frame name, got {frame!r}")
        if frame_of_expression not in FRAMES_OF_EXPRESSION:
            raise ConfigurationError(f"frame_of_expression must be one of {', '.join(FRAMES_OF_EXPRESSION)}, "
                                     f"got {frame_of_expression!r}")
        self.frame = frame
        self.frame_of_expression = frame_of_expression

    def value(self, t: float, q_full: np.ndarray, v: np.ndarray, side: float = 1.0) -> np.ndarray:
        """The wrench ``(6,)`` at time ``t`` [s] and state ``(q_full, v)``, in the axes of
        ``frame_of_expression``. ``side`` (``+1``/``-1``): at a discontinuity in time, the limit from
        after / before ``t``."""
        raise NotImplementedError

    def edges(self) -> tuple[float, ...]:
        """The times [s] where the value jumps (none for a smooth wrench)."""
        return ()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(frame={self.frame!r}, frame_of_expression={self.frame_of_expression!r})"


class ConstantWrench(FrameWrench):
    """A constant wrench ``value`` ``(6,)`` [N, N m]."""

    kind = "constant"
    constant = True

    def __init__(self, frame: str, value: Any, frame_of_expression: str = "world") -> None:
        super().__init__(frame, frame_of_expression)
        self.wrench = _wrench_vector(value, f"wrench on {frame!r}")

    def value(self, t: float, q_full: np.ndarray, v: np.ndarray, side: float = 1.0) -> np.ndarray:
        return self.wrench


class PulseWrench(FrameWrench):
    """``value`` ``(6,)`` [N, N m] while :math:`t_0 < t < t_1` [s], zero outside (a thruster firing).

    At an edge the value is the limit from the side ``side`` (the plant passes the side of its step's
    interior): a pulse on the plant's step grid is integrated without an edge error.
    """

    kind = "pulse"

    def __init__(self, frame: str, value: Any, t0: float, t1: float, frame_of_expression: str = "world") -> None:
        super().__init__(frame, frame_of_expression)
        self.wrench = _wrench_vector(value, f"wrench on {frame!r}")
        self.t0, self.t1 = _time(t0, "t0"), _time(t1, "t1")
        if not self.t1 > self.t0:
            raise ConfigurationError(f"a pulse needs t0 < t1, got t0={t0!r}, t1={t1!r}")
        self._zero = np.zeros(6)

    def on(self, t: float, side: float = 1.0) -> bool:
        """Whether the pulse is on at ``t`` [s] (at an edge: just after it for ``side > 0``, before it else)."""
        for edge, inside in ((self.t0, side > 0), (self.t1, side < 0)):
            if abs(t - edge) <= EDGE_TOLERANCE * max(1.0, abs(edge)):
                return inside
        return self.t0 < t < self.t1

    def value(self, t: float, q_full: np.ndarray, v: np.ndarray, side: float = 1.0) -> np.ndarray:
        return self.wrench if self.on(t, side) else self._zero

    def edges(self) -> tuple[float, ...]:
        return (self.t0, self.t1)


class SineWrench(FrameWrench):
    r""":math:`\sum_k a_k \sin(2\pi \nu_k t + \varphi_k)`: amplitudes ``(K, 6)`` [N, N m],
    frequencies ``(K,)`` [Hz], phases ``(K,)`` [rad] (default zero)."""

    kind = "sines"

    def __init__(self, frame: str, amplitudes: Any, frequencies: Any, phases: Any = None,
                 frame_of_expression: str = "world") -> None:
        super().__init__(frame, frame_of_expression)
        a = np.asarray(amplitudes, dtype=float)
        if a.ndim == 1:
            a = a[None, :]
        if a.ndim != 2 or a.shape[1] != 6 or a.shape[0] < 1:
            raise ShapeError(f"amplitudes of the wrench on {frame!r}", (a.shape[0] if a.ndim == 2 else 1, 6),
                             tuple(np.shape(amplitudes)))
        if not np.isfinite(a).all():
            raise NonFiniteError(f"amplitudes of the wrench on {frame!r}", int(np.flatnonzero(~np.isfinite(a))[0]))
        k = a.shape[0]
        self.amplitudes = a
        self.frequencies = as_vector(np.atleast_1d(np.asarray(frequencies, dtype=float)), k,
                                     f"frequencies of the wrench on {frame!r}")
        self.phases = np.zeros(k) if phases is None else as_vector(
            np.atleast_1d(np.asarray(phases, dtype=float)), k, f"phases of the wrench on {frame!r}")
        self._omega = 2.0 * np.pi * self.frequencies

    def value(self, t: float, q_full: np.ndarray, v: np.ndarray, side: float = 1.0) -> np.ndarray:
        return np.sin(self._omega * t + self.phases) @ self.amplitudes


class FunctionWrench(FrameWrench):
    """``function(t, q_full, v) -> (6,)`` [N, N m]: any time- and state-dependent wrench (a contact model).

    ``q_full`` ``(nq,)`` is the full configuration (base position, base quaternion, joints) and ``v``
    ``(nv,)`` the velocity (base twist in the base frame, joint rates), of the integrator stage.
    """

    kind = "function"

    def __init__(self, frame: str, function: Callable[[float, np.ndarray, np.ndarray], Any],
                 frame_of_expression: str = "world") -> None:
        super().__init__(frame, frame_of_expression)
        if not callable(function):
            raise ConfigurationError(f"the wrench on {frame!r} needs a callable f(t, q_full, v), got {function!r}")
        self.function = function

    def value(self, t: float, q_full: np.ndarray, v: np.ndarray, side: float = 1.0) -> np.ndarray:
        w = np.asarray(self.function(t, q_full.copy(), v.copy()), dtype=float)  # copies: the state is not its to edit
        if w.shape != (6,):
            raise ShapeError(f"wrench returned by the function on {self.frame!r} at t = {t:.6g} s", (6,), w.shape)
        if not np.isfinite(w).all():
            raise NonFiniteError(f"wrench returned by the function on {self.frame!r} at t = {t:.6g} s",
                                 int(np.flatnonzero(~np.isfinite(w))[0]))
        return w


class WrenchSet:
    """Wrenches bound to one model: frame indices, parent joints and placements, checked once.

    Args:
        model: the robot's Pinocchio model (free-flyer root: joint 1 is the base).
        wrenches: :class:`FrameWrench` objects.

    Attributes:
        frames: ``(m,)`` frame indices; ``joints``: their parent joints; ``world``: ``(m,)`` bools,
            ``True`` for world-expressed wrenches.
        constant: every value is constant (the plant evaluates them once).
        needs_pose: some wrench needs the true stage configuration (world-expressed or a function).
    """

    def __init__(self, model: pin.Model, wrenches: Sequence[FrameWrench]) -> None:
        wrenches = list(wrenches)
        for w in wrenches:
            if not isinstance(w, FrameWrench):
                raise ConfigurationError(f"wrenches must be ffsr_pin.dynamics.wrenches.FrameWrench objects, got {w!r}")
        self.model, self.data = model, model.createData()
        self.wrenches = wrenches
        self.frames = [frame_index(model, w.frame) for w in wrenches]
        self.joints = [int(model.frames[f].parentJoint) for f in self.frames]
        self.world = [w.frame_of_expression == "world" for w in wrenches]
        self.placements = [model.frames[f].placement.copy() for f in self.frames]
        # local: the force in the parent joint's frame is jMf.act(w), a constant 6x6 map; world: the
        # force rotated into the joint's axes, then moved from the frame origin to the joint's
        self._dual = [p.toDualActionMatrix() for p in self.placements]
        self._shift = [pin.SE3(np.eye(3), p.translation).toDualActionMatrix() for p in self.placements]
        self.constant = all(w.constant for w in wrenches)
        self.needs_pose = any(self.world) or any(isinstance(w, FunctionWrench) for w in wrenches)
        self._values = np.zeros((len(wrenches), 6))
        self._fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            self._fext.append(pin.Force.Zero())
        self._loaded = sorted(set(self.joints))
        if self.constant:
            self._values[:] = [w.value(0.0, pin.neutral(model), np.zeros(model.nv)) for w in wrenches]

    def __len__(self) -> int:
        return len(self.wrenches)

    def edges(self) -> list[float]:
        """Every time [s] where some wrench jumps."""
        return sorted({e for w in self.wrenches for e in w.edges()})

    def values(self, t: float, side: float, q_full: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``(m, 6)``: each wrench's value at time ``t`` [s] (``side``: see :meth:`FrameWrench.value`)
        and state ``(q_full (nq,), v (nv,))``, in its own axes. A new array unless constant."""
        if self.constant:
            return self._values
        return np.array([w.value(t, q_full, v, side) for w in self.wrenches], dtype=float).reshape(len(self), 6)

    def joint_forces(self, t: float, side: float, q_full: np.ndarray, v: np.ndarray) -> Any:
        """Pinocchio's ``fext`` (``njoints`` ``pin.Force``, each in its joint's LOCAL frame) at the TRUE
        configuration ``q_full`` (base pose included: a world wrench depends on it)."""
        values = self.values(t, side, q_full, v)
        data = self.data
        if any(self.world):
            pin.forwardKinematics(self.model, data, q_full)
        total = np.zeros((self.model.njoints, 6))
        for i, j in enumerate(self.joints):
            if self.world[i]:  # [R_j^T f; R_j^T tau] at the frame origin, then moved to the joint origin
                rotated = (values[i].reshape(2, 3) @ data.oMi[j].rotation).reshape(6)
                total[j] += self._shift[i] @ rotated
            else:
                total[j] += self._dual[i] @ values[i]
        fext = self._fext
        for j in self._loaded:
            fext[j] = pin.Force(total[j])
        return fext

    def world_wrench(self, t: float, q_full: np.ndarray, v: np.ndarray, side: float = 1.0) -> np.ndarray:
        r"""The total wrench ``(6,)`` about the WORLD origin in world axes, :math:`\sum [f_w; \tau_w + p_F \times f_w]`:
        the rate of change of ``result.arrays['momentum']``."""
        values = self.values(t, side, q_full, v)
        data = self.data
        pin.forwardKinematics(self.model, data, q_full)
        total = np.zeros(6)
        for i, j in enumerate(self.joints):
            oMf = data.oMi[j] * self.placements[i]
            f, tau = values[i, :3], values[i, 3:]
            if not self.world[i]:
                f, tau = oMf.rotation @ f, oMf.rotation @ tau
            total += np.concatenate([f, tau + np.cross(oMf.translation, f)])
        return total


def bind(model: pin.Model, wrenches: Sequence[FrameWrench] | None) -> WrenchSet | None:
    """A :class:`WrenchSet` for ``wrenches`` on ``model``, or ``None`` for none."""
    if wrenches is None:
        return None
    if isinstance(wrenches, FrameWrench):
        wrenches = [wrenches]
    wrenches = list(wrenches)
    return WrenchSet(model, wrenches) if wrenches else None


def check_pulse_schedule(wrenches: Sequence[FrameWrench] | FrameWrench | None, t_final: float) -> None:
    """Refuse a pulse wrench that never acts during a run over ``[0, t_final]`` [s]; warn about one partly outside.

    Raises:
        ConfigurationError: a pulse entirely outside the run (``t1 <= 0`` or ``t0 >= t_final``), named
            ``wrenches[i]`` with its times.

    Warns:
        ScheduleWarning: a pulse that starts before the run or ends after it: the part of it that acts.
    """
    listed = [wrenches] if isinstance(wrenches, FrameWrench) else list(wrenches or ())
    for i, wrench in enumerate(listed):
        if not isinstance(wrench, PulseWrench):
            continue
        name = f"wrenches[{i}] (pulse on {wrench.frame!r}, on for {wrench.t0:g} < t < {wrench.t1:g} s)"
        start, end = max(wrench.t0, 0.0), min(wrench.t1, t_final)
        if end <= start:
            raise ConfigurationError(f"{name} is outside the run (0 to {t_final:g} s): it never acts")
        if (start, end) != (wrench.t0, wrench.t1):
            warnings.warn(f"ffsr_pin: {name}: only {end - start:g} s of its {wrench.t1 - wrench.t0:g} s lie in the "
                          f"run (0 to {t_final:g} s): it acts for {start:g} < t < {end:g} s", ScheduleWarning,
                          stacklevel=3)


def pulse_edge_problems(wrench_set: WrenchSet | None, h: float, t_final: float = math.inf) -> list[float]:
    """The pulse edges [s] that are not on the step grid ``k h`` (each costs an impulse error up to ``|w| h``)."""
    if wrench_set is None:
        return []
    off = []
    for edge in wrench_set.edges():
        if edge <= 0.0 or edge >= t_final:
            continue
        k = round(edge / h)
        if abs(k * h - edge) > EDGE_TOLERANCE * max(1.0, abs(edge)):
            off.append(edge)
    return off
