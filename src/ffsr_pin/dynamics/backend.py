r"""The dynamics backend: one interface to the hot paths, a pure-Python and a compiled implementation.

A :class:`DynamicsBackend` computes, for one robot (a Pinocchio model with a
free-flyer root and zero gravity), the three things that run per control step
or per logged sample:

* the reduction :math:`M^*(q)` and :math:`(M^*, C^*)(q, \dot q)` at zero
  momentum (:meth:`~DynamicsBackend.inertia`,
  :meth:`~DynamicsBackend.inertia_and_coriolis`);
* the plant step (:meth:`~DynamicsBackend.stepper`): a :class:`Stepper` per
  plant, fed the step's coefficients (:class:`StepCoefficients`, computed once
  per integrator and step size by :func:`ffsr_pin.sim.plant.step_coefficients`
  from the integrator's Butcher tableau);
* the momentum log (:meth:`~DynamicsBackend.centroidal`);
* a task-space observation's terms at the full state (:meth:`~DynamicsBackend.observation`: :math:`M^*`,
  :math:`c^*`, :math:`J_b^*`, and per frame its placement, twist, :math:`J^*` and drift);
* ``B`` plants stepped together (:meth:`~DynamicsBackend.batch_stepper`, :class:`BatchStepper`).

:class:`PythonBackend` calls :mod:`ffsr_pin.dynamics.reduction` and Pinocchio's Python
bindings; :class:`ffsr_pin.dynamics.compiled.CompiledBackend` runs the same Pinocchio
algorithms in one C++ call each. A robot names its backend (``SpaceRobot(model, backend="auto" |
"compiled" | "python")``); :mod:`ffsr_pin.dynamics.registry` makes it, once per robot
(:attr:`ffsr_pin.SpaceRobot.backend`), and lists which are available here and why not.
The step's inputs are validated by the caller (:func:`ffsr_pin.simulate`) before dispatch; the reduction's ``q``,
``dq`` are checked once, by the backend, with the same Python checks on both
(:func:`~ffsr_pin.dynamics.configuration.coordinates`,
:func:`~ffsr_pin.validation.as_vector`: the same messages); the compiled one
reads an array that is already what they return (finite float64 ``(n,)``)
without calling them. Both backends raise the same errors for what only they
can see (a singular inertia: :class:`~ffsr_pin.exceptions.InvalidRobotError`;
a disturbance of the wrong shape: :class:`~ffsr_pin.exceptions.ShapeError`).

Arguments: the reduction takes joint coordinates ``q`` and rates ``dq``
``(n,)`` (the library's convention; it does not depend on the base pose); the
step and the log take Pinocchio's ``q_full`` ``(nq,)``, ``v`` ``(nv,)`` and
torques ``tau`` ``(n,)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from ..exceptions import ShapeError
from ..validation import as_vector, is_checked_vector
from . import configuration, reduction
from .wrenches import WrenchSet

#: A joint load ``d(t, q, dq)`` ``(n,)`` [N m] subtracted from the torque, or ``None``.
Load = Any
#: One frame of a task-space observation (:meth:`DynamicsBackend.observation`): its origin ``(3,)`` [m] and
#: rotation ``(3, 3)`` in the world, its twist ``(6,)``, :math:`J^*` ``(6, n)`` and drift ``(6,)`` (the classical
#: acceleration at :math:`\ddot q = 0`), ``[linear; angular]`` in ``LOCAL_WORLD_ALIGNED``.
FrameTerms = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
#: A task-space observation's terms: :math:`M^*` ``(n, n)``, :math:`c^*` ``(n,)`` [N m], :math:`J_b^*` ``(6, n)``
#: (LOCAL base frame), the base rotation ``(3, 3)`` in the world, and one :data:`FrameTerms` per frame.
ObservationTerms = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[FrameTerms]]


@dataclass(frozen=True)
class StepCoefficients:
    r"""One explicit step of the plant as linear combinations of the rows ``[v_k; a_1; ...; a_s]``.

    Attributes:
        tangent: ``(s, s + 1)``: row ``i`` gives stage ``i``'s configuration increment
            (row 0 unused: stage 0 is the state itself).
        velocity: ``(s, s + 1)``: row ``i`` gives stage ``i``'s velocity.
        offsets: ``(s,)`` [s]: stage ``i`` is evaluated at ``t + offsets[i]``.
        final: ``(3, s + 1)``: the two base exponents (early, late) and the new velocity.
    """

    tangent: np.ndarray
    velocity: np.ndarray
    offsets: np.ndarray
    final: np.ndarray


class Stepper(Protocol):
    """The plant step of one :class:`~ffsr_pin.FreeFloatingPlant` (its own buffers, its joint load)."""

    #: Which path the joint load takes: ``"native"`` (evaluated by the compiled step itself, a
    #: :class:`~ffsr_pin.disturbances.NativeLoad`), ``"callback"`` (the Python load called at every stage) or
    #: ``"none"`` (no load).
    joint_load: str

    def set_coefficients(self, coefficients: StepCoefficients) -> None:
        """Use ``coefficients`` (one integrator at one step size ``h``) from now on."""

    def step(self, t: float, q_full: np.ndarray, v: np.ndarray, tau: np.ndarray,
             max_joint_velocity: float) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(q_full', v', healthy)`` after one step with ``tau`` held (new arrays).

        ``healthy`` ``True`` guarantees a finite state with every ``|dq_i| <= max_joint_velocity``;
        ``False`` asks the caller to run its exact checks.
        """
        ...


class BatchStepper(Protocol):
    """The plant step of ``B`` plants of one robot family (:meth:`DynamicsBackend.batch_stepper`)."""

    #: Which path the runs' joint loads take (see :attr:`Stepper.joint_load`).
    joint_load: str

    def set_coefficients(self, coefficients: StepCoefficients) -> None:
        """Use ``coefficients`` (one integrator at one step size ``h``) for every run from now on."""

    def step(self, t: float, Q: np.ndarray, V: np.ndarray, TAU: np.ndarray, active: np.ndarray,
             bound: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """``(Q', V', healthy (B,), all healthy)`` after one step of the states ``Q`` ``(B, nq)``, ``V``
        ``(B, nv)`` with torques ``TAU`` ``(B, n)`` (new arrays); runs with ``active[b] == 0`` are not stepped
        (their rows are returned unchanged). ``healthy``: see :meth:`Stepper.step`."""
        ...


class DynamicsBackend(Protocol):
    """The hot paths of one robot (see the module docstring)."""

    #: The backend's name in :mod:`ffsr_pin.dynamics.registry` (``"python"``, ``"compiled"``).
    name: str
    #: The model it computes for (free-flyer root, zero gravity).
    model: pin.Model

    def inertia(self, q: Any) -> np.ndarray:
        """:math:`M^*` ``(n, n)`` at joint coordinates ``q`` ``(n,)`` (checked: ``ShapeError``, ``NonFiniteError``)."""
        ...

    def inertia_and_coriolis(self, q: Any, dq: Any) -> tuple[np.ndarray, np.ndarray]:
        """:math:`(M^*, C^*)`, both ``(n, n)``, at zero momentum, at ``q``, ``dq`` ``(n,)`` (checked)."""
        ...

    def inertia_and_coriolis_batch(self, q_table: np.ndarray, dq_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:math:`(M^*, C^*)` per row of joint coordinates ``q_table`` and rates ``dq_table`` ``(B, n)`` (shapes
        checked by the caller): two ``(B, n, n)``."""
        ...

    def stepper(self, load: Load, wrenches: WrenchSet | None = None) -> Stepper:
        """A new :class:`Stepper` for a plant whose joints see ``tau - load(t, q, dq)`` and whose frames
        carry ``wrenches`` (:class:`ffsr_pin.dynamics.wrenches.WrenchSet`, bound to this backend's model, or
        ``None``)."""
        ...

    def observation(self, q_full: np.ndarray, v: np.ndarray, frame_ids: Sequence[int]) -> ObservationTerms:
        """The terms of a task-space observation (:func:`ffsr_pin.control.task_space.observation.observe`) at the
        full state ``q_full`` ``(nq,)`` (unit blocks normalized), ``v`` ``(nv,)`` (any momentum), for the frames
        ``frame_ids``, in one call: :func:`ffsr_pin.dynamics.reduction.task_space_terms` and each frame's placement
        and twist (new arrays; inputs checked by the caller)."""
        ...

    def centroidal(self, q_table: np.ndarray, v_table: np.ndarray) -> np.ndarray:
        """``(N, 9)``: per row of ``(N, nq)``, ``(N, nv)``, the centroidal momentum (linear, angular) and the
        centre of mass [m] in the world."""
        ...

    def batch_stepper(self, backends: Sequence[DynamicsBackend], steppers: Sequence[Stepper],
                      batched_load: Load) -> BatchStepper:
        """The plant step of ``B`` runs, run ``b`` on ``backends[b]`` (this backend is ``backends[0]``) with its
        own plant's stepper ``steppers[b]``; ``batched_load(t, q (B, n), dq (B, n)) -> (B, n)`` is their joint
        loads stacked (:func:`ffsr_pin.disturbances.stacked_load`, or ``None``). A backend that can step the
        runs together does; otherwise the runs' own steppers step in turn (the same numbers)."""
        ...


def combined_joint_load(paths: Sequence[str]) -> str:
    """The path of several steppers' loads (:attr:`Stepper.joint_load`): ``"callback"`` when one calls Python,
    else ``"native"`` when one is native, else ``"none"``."""
    return "callback" if "callback" in paths else "native" if "native" in paths else "none"


def checked_load(load: Load, t: float, q: np.ndarray, dq: np.ndarray) -> Any:
    """``load(t, q, dq)``, refused with a :class:`ShapeError` unless it is ``(n,)`` (no silent broadcast).

    The load gets copies: ``q`` and ``dq`` may be views of the plant's state or of the step's buffers, which a
    user's disturbance editing its arguments in place must not move.
    """
    d = load(t, q.copy(), dq.copy())
    if getattr(d, "shape", None) != dq.shape:
        d = np.asarray(d, dtype=float)
        if d.shape != dq.shape:
            raise ShapeError("disturbance", dq.shape, d.shape)
    return d


class PythonBackend:
    """:mod:`ffsr_pin.dynamics.reduction` and Pinocchio's Python bindings (the reference path; no compiler needed)."""

    name = "python"

    def __init__(self, model: pin.Model, data: pin.Data | None = None) -> None:
        self.model = model
        self.data = model.createData() if data is None else data
        self._n = model.nv - 6
        # The per-control-step path (flat joints): q written into a reused full configuration, base at the identity.
        self._flat = configuration.is_flat(model)
        self._q_full = pin.neutral(model)

    def _configuration(self, q: Any) -> np.ndarray:
        """The full configuration of checked ``q``; with flat joints and an already-checked ``q``, a buffer of
        this backend (overwritten by the next call, read only by the reduction)."""
        if self._flat and is_checked_vector(q, self._n):
            self._q_full[7:] = q
            return self._q_full
        return configuration.full_configuration(self.model, q)

    def inertia(self, q: Any) -> np.ndarray:
        return reduction.generalized_inertia(self.model, self.data, self._configuration(q))

    def inertia_and_coriolis(self, q: Any, dq: Any) -> tuple[np.ndarray, np.ndarray]:
        q_full = self._configuration(q)
        if not is_checked_vector(dq, self._n):
            dq = as_vector(dq, self._n, "dq")
        return reduction.generalized_inertia_and_coriolis(self.model, self.data, q_full, dq)

    def inertia_and_coriolis_batch(self, q_table: np.ndarray, dq_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pairs = [self.inertia_and_coriolis(q, dq) for q, dq in zip(q_table, dq_table, strict=True)]
        n = dq_table.shape[1]
        return (np.array([m for m, _ in pairs]).reshape(-1, n, n), np.array([c for _, c in pairs]).reshape(-1, n, n))

    def stepper(self, load: Load, wrenches: WrenchSet | None = None) -> PythonStepper:
        return PythonStepper(self.model, load, wrenches)

    def batch_stepper(self, backends: Sequence[DynamicsBackend], steppers: Sequence[Stepper],
                      batched_load: Load) -> BatchStepper:
        return PythonBatchStepper(list(steppers))  # each run's own step, in turn: nothing to gain in Python

    def observation(self, q_full: np.ndarray, v: np.ndarray, frame_ids: Sequence[int]) -> ObservationTerms:
        model, data = self.model, self.data
        terms = reduction.task_space_terms(model, data, q_full, v, list(frame_ids))
        frames: list[FrameTerms] = []
        for frame_id, J, drift in zip(frame_ids, terms.jacobians, terms.drifts, strict=True):
            placement = data.oMf[frame_id]  # updated by task_space_terms at q_full
            twist = pin.getFrameVelocity(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED).vector.copy()
            frames.append((placement.translation.copy(), placement.rotation.copy(), twist, J, drift))
        rotation = pin.Quaternion(q_full[3:7].copy()).toRotationMatrix()
        return terms.M, terms.bias, terms.base_jacobian, rotation, frames

    def centroidal(self, q_table: np.ndarray, v_table: np.ndarray) -> np.ndarray:
        model, data = self.model, self.data
        hg_rows, com_rows, com = [], [], data.com
        for q_, v_ in zip(q_table, v_table, strict=True):
            hg_rows.append(pin.computeCentroidalMomentum(model, data, q_, v_).vector)
            com_rows.append(com[0].copy())
        rows = len(q_table)
        return np.concatenate([np.array(hg_rows, dtype=float).reshape(rows, 6),
                               np.array(com_rows, dtype=float).reshape(rows, 3)], axis=1)


class PythonStepper:
    r"""The plant step in Python: per stage one product, one configuration update, the load and one ``aba``.

    Written for few Python-level calls (the cost of small systems): every buffer and view is prepared
    once. The stage configurations keep the base frozen at the identity (``aba`` does not see the base
    pose at zero gravity) and move the joints flat, or by ``pin.integrate`` with a continuous or
    multi-DOF joint.

    External ``wrenches`` (:class:`ffsr_pin.dynamics.wrenches.WrenchSet`) are evaluated per stage at the
    stage's time and velocity and at its TRUE configuration ``pin.integrate(q_k, increment_i)`` (the
    stage's increment including the base part: the base pose of the Runge-Kutta stage,
    :math:`g_i = g_k \exp(\Theta_i)`), which a world-expressed wrench depends on; ``aba`` takes
    them as one force per joint in the joint's local frame (invariant under the base pose). At a
    pulse edge a stage takes the value from inside its step (``side``: ``+1`` for a stage in the
    first half of the step, ``-1`` after).
    """

    def __init__(self, model: pin.Model, load: Load, wrenches: WrenchSet | None = None) -> None:
        self.model, self.data, self.load = model, model.createData(), load
        self.joint_load = "none" if load is None else "callback"
        self.wrenches = wrenches
        nv = model.nv
        self._u = np.zeros(nv)
        self._u_joints = self._u[6:]
        self._neutral = pin.neutral(model)
        self._flat = model.nq - 7 == nv - 6
        self._stage = np.zeros((2, nv))  # [tangent increment; velocity] of the current stage
        self._tangent, self._velocity = self._stage[0], self._stage[1]
        self._q_stage = self._neutral.copy()
        self._q_stage_joints, self._tangent_joints = self._q_stage[7:], self._tangent[6:]
        self._dq_stage = self._velocity[6:]
        self._rows = np.zeros((1, nv))
        self._stage_maps: list[tuple[np.ndarray, np.ndarray, int, float]] = []
        self._final = np.zeros((3, 1))

    def set_coefficients(self, coefficients: StepCoefficients) -> None:
        s = len(coefficients.offsets)
        self._rows = np.zeros((s + 1, self.model.nv))  # [v_k; a_1; ...; a_s] of the current step
        self._stage_maps = []
        for i in range(1, s):  # stage i reads v_k and a_1..a_i only
            G = np.ascontiguousarray(np.stack([coefficients.tangent[i, :i + 1], coefficients.velocity[i, :i + 1]]))
            self._stage_maps.append((G, self._rows[:i + 1], i + 1, float(coefficients.offsets[i])))
        self._final = np.ascontiguousarray(coefficients.final)
        h = float(coefficients.final[2, 1:].sum())  # the new velocity is v_k + h sum_j b_j a_j
        self._sides = [1.0 if 2.0 * offset <= h else -1.0 for _, _, _, offset in self._stage_maps]

    def _coordinates(self, q_full: np.ndarray) -> np.ndarray:
        return q_full[7:] if self._flat else pin.difference(self.model, self._neutral, q_full)[6:]

    def step(self, t: float, q_full: np.ndarray, v: np.ndarray, tau: np.ndarray,
             max_joint_velocity: float) -> tuple[np.ndarray, np.ndarray, bool]:
        model, data, rows, stage, velocity = self.model, self.data, self._rows, self._stage, self._velocity
        load, u, u_joints = self.load, self._u, self._u_joints
        if load is None:
            u_joints[:] = tau
        else:
            np.subtract(tau, checked_load(load, t, self._coordinates(q_full), v[6:]), out=u_joints)
        rows[0] = v
        wrenches = self.wrenches
        if wrenches is None:
            rows[1] = pin.aba(model, data, q_full, v, u)
        else:
            rows[1] = pin.aba(model, data, q_full, v, u, wrenches.joint_forces(t, 1.0, q_full, v.copy()))
        flat, q_stage, q_joints = self._flat, self._q_stage, q_full[7:]
        stage_joints, tangent_joints, dq_stage = self._q_stage_joints, self._tangent_joints, self._dq_stage
        for (G, known, row, offset), side in zip(self._stage_maps, self._sides, strict=True):
            np.dot(G, known, out=stage)  # [tangent increment; velocity] of this stage
            if flat:  # base frozen (aba does not see it), joints moved flat
                np.add(q_joints, tangent_joints, out=stage_joints)
            else:
                q_stage = pin.integrate(model, q_full, self._tangent)
            if load is not None:
                coords = stage_joints if flat else self._coordinates(q_stage)
                np.subtract(tau, checked_load(load, t + offset, coords, dq_stage), out=u_joints)
            if wrenches is None:
                rows[row] = pin.aba(model, data, q_stage, velocity, u)
            else:  # the stage's true configuration: its increment including the base part
                q_true = pin.integrate(model, q_full, self._tangent) if flat and wrenches.needs_pose else q_stage
                fext = wrenches.joint_forces(t + offset, side, q_true, velocity.copy())
                rows[row] = pin.aba(model, data, q_stage, velocity, u, fext)
        final = self._final @ rows  # [early exponent; late exponent; new velocity], a new array
        q_new = pin.integrate(model, pin.integrate(model, q_full, final[0]), final[1])
        v_new = final[2]
        # A cheap sufficient bound (|v| <= bound implies every |dq_i| <= bound); NaN compares False.
        healthy = math.isfinite(q_new @ q_new) and v_new @ v_new <= max_joint_velocity * max_joint_velocity
        return q_new, v_new, healthy



class PythonBatchStepper:
    """The plant step of ``B`` plants in Python: each run's own :class:`Stepper` (its load, its model), in turn.

    A :class:`BatchStepper` (:meth:`PythonBackend.batch_stepper`): states as
    ``(B, nq)``, ``(B, nv)`` tables, torques ``(B, n)``, and a per-run ``active`` flag (inactive runs are not
    stepped). The step of each run IS its single-run step: nothing of the scheme is repeated here.
    """

    def __init__(self, steppers: list[Stepper]) -> None:
        self.steppers = steppers
        self.joint_load = combined_joint_load([stepper.joint_load for stepper in steppers])

    def set_coefficients(self, coefficients: StepCoefficients) -> None:
        for stepper in self.steppers:
            stepper.set_coefficients(coefficients)

    def step(self, t: float, Q: np.ndarray, V: np.ndarray, TAU: np.ndarray, active: np.ndarray,
             bound: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """``(Q', V', healthy (B,), all healthy)`` after one step (new arrays; see :meth:`Stepper.step`)."""
        Q_new, V_new = Q.copy(), V.copy()
        healthy = np.ones(len(Q))
        for b, stepper in enumerate(self.steppers):
            if active[b]:
                Q_new[b], V_new[b], ok = stepper.step(t, Q[b], V[b], TAU[b], bound)
                healthy[b] = float(ok)
        return Q_new, V_new, healthy, bool(healthy.all())
