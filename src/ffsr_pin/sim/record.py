r"""What a closed loop records and the result it makes of it: the tables of a run or a batch (:class:`RunLog`,
written in place once per control period, the same for one run and ``B``), the result of one run
(:func:`assemble_result`: momentum, centre of mass and drift derived in one pass at the end) and the word
about URDF limits a run left (:func:`warn_limit_violations`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..analysis.metrics import momentum_drift
from ..control.base import tracking_errors
from ..model.description import describe_robot
from ..model.robot import SpaceRobot
from ..results import SimulationResult
from ..trajectories import Reference
from .plant import FreeFloatingPlant, warn_once
from .target import Target


def warn_limit_violations(robot: SpaceRobot, t: np.ndarray, q: np.ndarray, dq: np.ndarray,
                           tau: np.ndarray) -> None:
    """Warn (once per robot and message) when a run leaves the URDF's position, velocity or effort limits.

    The plant enforces no position or velocity limit (a free-floating manipulator in a study, not a joint
    driver) and no effort limit unless ``simulate(torque_limits=...)`` asks; a run that stays inside them
    needs no word, one that leaves them is told which joint, which limit
    and when first. ``t`` ``(T,)`` [s], ``q``, ``dq``, ``tau`` ``(T, n)``.
    """
    model = robot.model
    left = []
    for name, j in zip(robot.joint_names, range(2, model.njoints), strict=True):
        joint = model.joints[j]
        if joint.nv != 1:
            continue  # multi-DOF joints: Pinocchio's bounds are on the configuration, not on coordinates
        i, iq = joint.idx_v - 6, joint.idx_q
        checks = [("effort", np.abs(tau[:, i]) > model.effortLimit[joint.idx_v] * (1 + 1e-12)),
                  ("velocity", np.abs(dq[:, i]) > model.velocityLimit[joint.idx_v] * (1 + 1e-12))]
        if joint.nq == 1:  # a continuous joint's (cos, sin) bounds are not limits
            checks.append(("position", (q[:, i] < model.lowerPositionLimit[iq] - 1e-12)
                           | (q[:, i] > model.upperPositionLimit[iq] + 1e-12)))
        for kind, outside in checks:
            if outside.any():
                left.append(f"{name} {kind} (first at t = {t[np.argmax(outside)]:.4g} s)")
    if left:
        hint = "; torque_limits='urdf' saturates the torques at the effort limits" if any(
            "effort" in x for x in left) else ""
        warn_once(robot, f"the run left the URDF joint limits, which the simulation does not enforce: "
                          f"{', '.join(left)}{hint}")



def assemble_result(robot: SpaceRobot, *, segments: Sequence[tuple[int, FreeFloatingPlant]], t: np.ndarray,
                    q_table: np.ndarray, v_table: np.ndarray, tau: np.ndarray, coordinates: np.ndarray,
                    reference: np.ndarray, logged: dict[str, np.ndarray], f: np.ndarray | None, meta: dict[str, Any],
                    target: Target | None = None, target_table: np.ndarray | None = None,
                    events: list[dict[str, Any]] | None = None, external_wrenches: bool = False,
                    tau_command: np.ndarray | None = None, torque_limits: np.ndarray | None = None
                    ) -> SimulationResult:
    """The :class:`~ffsr_pin.results.SimulationResult` of one run from its logged tables (the one place that
    derives the momentum, centre of mass and drift; :func:`~ffsr_pin.sim.loop.simulate` and
    :func:`~ffsr_pin.sim.batch.simulate_batch`).

    Args:
        robot: the TRUE plant at the start of the run.
        segments: ``(first row, plant)`` per phase of the run (one: ``[(0, plant)]``); each phase's momentum
            log is one call of its plant's backend.
        t: ``(T,)`` [s]; ``q_table`` ``(T, nq)``, ``v_table`` ``(T, nv)``: the plant's states;
        tau: ``(T, n)`` [N m]; ``coordinates``: joint coordinates ``(T, n)`` (continuous angles unwrapped);
        reference: ``(T, 3, n)``: ``q_ref, dq_ref, ddq_ref``; logged: the controller's internals ``(T, ...)``;
        f: the recorded true ``f`` ``(T, n)`` or ``None``; meta: the run's options (``dt``, ``t_final``, ...).
        target, target_table: a free target and its ``(T, 17)`` log (:class:`ffsr_pin.sim.events.Phases`): pose,
            momentum at the world origin, centre of mass, attached flag; momentum and centre of mass are then
            those of robot plus target.
        events: the run's event records.
        external_wrenches: wrenches acted on the robot: its momentum is not conserved, so there is no
            drift figure (``momentum_drift`` and ``momentum_drift_abs`` are ``None``; the impulse-momentum
            theorem is the check then, ``tests/test_wrenches.py``).
        tau_command, torque_limits: with actuator limits, the controller's commands ``(T, n)`` [N m] (``tau`` is
            then the applied, saturated torque) and the limits ``(n,)``: the result gets the arrays
            ``tau_command`` and ``saturated`` ``(T, n)`` (1 where the command reached its limit: the actuator is
            saturated, whether the plant or the law clipped it) and
            ``meta["saturated_fraction"]`` ``(n,)`` (its mean per joint) and ``meta["torque_limits"]``.
    """
    rows = len(t)
    centroidal = np.empty((rows, 9))
    base_momentum = np.empty((rows, 6))
    masses = np.empty(rows)
    for i, (first, phase_plant) in enumerate(segments):  # one call per phase for its table
        last = segments[i + 1][0] if i + 1 < len(segments) else rows
        if last > first:
            centroidal[first:last] = phase_plant.backend.centroidal(q_table[first:last], v_table[first:last])
            # base momentum I_b v_b (base frame), the scale of the drift figure
            base_momentum[first:last] = v_table[first:last, :6] @ phase_plant.model.inertias[1].matrix().T
            masses[first:last] = phase_plant.robot.total_mass
    linear, com = centroidal[:, :3], centroidal[:, 6:]
    # world momentum about the world origin from the centroidal one: [p; L_G + c x p]
    momentum = np.concatenate([linear, centroidal[:, 3:6] + np.cross(com, linear)], axis=1)
    extra: dict[str, np.ndarray] = {}
    if target is not None and target_table is not None:  # robot plus the target while it is free
        free = target_table[:, 16] == 0.0
        momentum = momentum + target_table[:, 7:13]
        m_t = float(target.inertia.mass)
        com = np.where(free[:, None], (masses[:, None] * com + m_t * target_table[:, 13:16]) / (masses[:, None] + m_t),
                       com)
        extra = {"target_pose": target_table[:, :7], "target_attached": target_table[:, 16]}
    arrays = {
        "t": t, "q": coordinates, "dq": v_table[:, 6:],
        "q_ref": reference[:, 0], "dq_ref": reference[:, 1], "ddq_ref": reference[:, 2], "tau": tau,
        "base_position": q_table[:, :3], "base_quaternion": q_table[:, 3:7],
        "momentum": momentum, "center_of_mass": com, **extra,
    }
    arrays = {k: np.ascontiguousarray(a) for k, a in arrays.items()}
    arrays.update(logged)
    if f is not None:
        arrays["f"] = f
    meta = dict(meta)
    if tau_command is not None and torque_limits is not None:
        saturated = (np.abs(tau_command) >= torque_limits).astype(float)  # the command reached the limit
        arrays.update(tau_command=np.ascontiguousarray(tau_command), saturated=saturated)
        fraction = saturated.mean(axis=0) if rows else np.zeros(len(torque_limits))
        meta.update(torque_limits=[float(x) for x in torque_limits], saturated_fraction=[float(x) for x in fraction])
    meta = {**meta, "robot": robot.name, "robot_source": robot.source, "nq_joints": robot.nq_joints}
    if external_wrenches:
        meta.update(momentum_drift=None, momentum_drift_abs=None, external_wrenches=True)
    else:
        meta.update(momentum_drift(arrays["momentum"], base_momentum))
    if target is not None:
        meta["target"] = target.describe()
    warn_limit_violations(robot, arrays["t"], arrays["q"], arrays["dq"], arrays["tau"])
    return SimulationResult(arrays, meta, robot_description=describe_robot(robot),  # save() embeds it
                            events=events)


class RunLog:
    """The logged tables of ``runs`` runs over ``rows`` control samples, preallocated: ``q`` ``(runs, rows, nq)``,
    ``v`` ``(runs, rows, nv)``, ``tau`` (applied) ``(runs, rows, n)`` [N m], ``coords`` (joint coordinates, continuous
    angles unwrapped; ``None`` when they are ``q[..., 7:]``), ``command`` (the controller's torques, with actuator
    limits; else ``None``), ``f`` (the TRUE ``f``, with ``record_f``; else ``None``), ``ref`` ``(rows, 3, n)`` (shared)
    and the controller's ``internals`` ``name -> (runs, rows, ...)``. A run's rows are contiguous: its result is
    built without gathering. ``recorded``: the rows written so far; ``internals`` (names): those a result has even
    before the first row (empty).

    A loop of one run (``runs = 1``) writes ``(n,)`` rows, a ``batch`` ``(runs, n)`` ones, through the same
    :meth:`record`.
    """

    def __init__(self, runs: int, rows: int, nq: int, nv: int, n: int, *, coordinates: bool, commands: bool,
                 f: bool, internals: Sequence[str] = (), batch: bool = False) -> None:
        self.runs, self.n, self.recorded, self.names, self.batch = runs, n, 0, tuple(internals), batch
        self.q, self.v, self.tau = np.empty((runs, rows, nq)), np.empty((runs, rows, nv)), np.empty((runs, rows, n))
        self.coords = np.empty((runs, rows, n)) if coordinates else None
        self.command = np.empty((runs, rows, n)) if commands else None
        self.f = np.empty((runs, rows, n)) if f else None
        self.ref = np.empty((rows, 3, n))
        self.internals: dict[str, np.ndarray] = {}
        self._rows = rows
        # by row: (rows, ...) for one run, (rows, runs, ...) for a batch, so that row k is one assignment
        self._q, self._v, self._tau = self._by_row(self.q), self._by_row(self.v), self._by_row(self.tau)
        self._coords, self._command = self._by_row(self.coords), self._by_row(self.command)
        self._ref_q, self._ref_dq, self._ref_ddq = self.ref[:, 0], self.ref[:, 1], self.ref[:, 2]
        self._internals: dict[str, np.ndarray] = {}
        self._attribute_names: tuple[str, ...] | None = None  # record_attributes: the names and their row tables
        self._attribute_tables: list[tuple[np.ndarray, str]] = []

    def _by_row(self, table: np.ndarray | None) -> Any:
        return None if table is None else table.swapaxes(0, 1) if self.batch else table[0]

    def record(self, k: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray, ref: Reference, coords: np.ndarray,
               command: np.ndarray | None = None) -> None:
        """Write row ``k``: the states ``q``, ``v``, the applied ``tau``, the reference, the joint coordinates and,
        with limits, the ``command``."""
        self._q[k] = q
        self._v[k] = v
        self._tau[k] = tau
        self._ref_q[k] = ref.q
        self._ref_dq[k] = ref.dq
        self._ref_ddq[k] = ref.ddq
        if self._coords is not None:
            self._coords[k] = coords
        if self._command is not None:
            self._command[k] = command
        self.recorded = k + 1

    def record_internals(self, k: int, values: Mapping[str, Any]) -> None:
        """Write row ``k`` of the controller's internals (``name -> (...)``; a batch: ``(runs, ...)``)."""
        for name, value in values.items():
            table = self._internals.get(name)
            if table is None:
                shape = np.shape(value)[1:] if self.batch else np.shape(value)
                self.internals[name] = np.empty((self.runs, self._rows, *shape))
                table = self._internals[name] = self._by_row(self.internals[name])
            table[k] = value

    def record_attributes(self, k: int, source: Any, names: tuple[str, ...]) -> None:
        """Write row ``k`` of the internals ``names`` of one run, each the attribute of that name of ``source`` (the
        controller): what :meth:`record_internals` writes of ``{name: np.asarray(getattr(source, name), float)}``,
        without building that dict each period (each value is converted to float by the assignment)."""
        if names != self._attribute_names:  # the first row (or a new controller's names): the tables made
            self.record_internals(k, {name: np.asarray(getattr(source, name), dtype=float) for name in names})
            self._attribute_names = names
            self._attribute_tables = [(self._internals[name], name) for name in names]
            return
        for table, name in self._attribute_tables:
            table[k] = getattr(source, name)

    def record_f(self, k: int, backends: Sequence[Any], coords: np.ndarray, dq: np.ndarray, ref: Reference,
                 Lambda: Any, running: Sequence[int]) -> None:
        r"""Write row ``k`` of the TRUE :math:`f = M^*\ddot q_r + C^*\dot q_r` of the ``running`` runs, each from its
        own plant's backend (``backends[b]``); ``coords``, ``dq`` ``(n,)`` or ``(runs, n)``."""
        _, _, _, dq_r, ddq_r = tracking_errors(coords, dq, ref, Lambda)
        n = self.n
        coords, dq, dq_r, ddq_r = (np.reshape(a, (-1, n)) for a in (coords, dq, dq_r, ddq_r))
        assert self.f is not None
        for b in running:
            M, C = backends[b].inertia_and_coriolis(coords[b], dq[b])
            self.f[b, k] = M @ ddq_r[b] + C @ dq_r[b]

    def columns(self, b: int, rows: int) -> dict[str, Any]:
        """Run ``b``'s first ``rows`` rows, as the keywords of :func:`assemble_result` they fill."""
        q = self.q[b, :rows]
        return {"q_table": q, "v_table": self.v[b, :rows], "tau": self.tau[b, :rows],
                "coordinates": q[:, 7:] if self.coords is None else self.coords[b, :rows],
                "reference": self.ref[:rows],
                "logged": {**{name: np.empty(0) for name in self.names},
                           **{name: table[b, :rows] for name, table in self.internals.items()}},
                "f": None if self.f is None else self.f[b, :rows],
                "tau_command": None if self.command is None else self.command[b, :rows]}


__all__ = ["RunLog", "assemble_result", "warn_limit_violations"]
