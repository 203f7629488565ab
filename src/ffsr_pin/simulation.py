r"""Closed-loop simulation of the FULL free-floating plant under a sampled-data controller.

The plant is Pinocchio's ABA on the configuration manifold: state
``(q_full, v)`` with ``q_full = [base position, base quaternion, joints]``
and ``v = [base twist (LOCAL); joint rates]``. The generalized force is
``[0_6; tau - d(t, q, dq)]`` (no thruster: the base is free). The controller
is sampled once per control period ``dt`` and its torque held over the period
(zero-order hold), as on a digital controller.

Integrators are explicit Runge-Kutta-Munthe-Kaas schemes: stage
configurations are ``pin.integrate(q_k, xi)``, and the tangent increment
``xi`` of the base obeys ``xi_dot = dexp^{-1}_{-xi}(v_b)``, truncated after
the second commutator (enough for order 4). Joint spaces are abelian, so the
joint part is the classical scheme. Available: ``"euler"``, ``"rk2"``
(midpoint), ``"rk3"`` (Kutta), ``"rk4"`` (classical, default).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .controllers.base import Controller, tracking_errors
from .disturbances import Disturbance
from .exceptions import ConfigurationError, ShapeError, SimulationDiverged
from .reduction import full_velocity, generalized_inertia_and_coriolis
from .results import SimulationResult
from .robot import SpaceRobot
from .trajectories import Trajectory
from .validation import as_vector


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta scheme: nodes ``c``, strictly lower ``a``, weights ``b``, ``order``."""

    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    order: int


INTEGRATORS: dict[str, ButcherTableau] = {
    "euler": ButcherTableau((0.0,), ((),), (1.0,), 1),
    "rk2": ButcherTableau((0.0, 0.5), ((), (0.5,)), (0.0, 1.0), 2),
    "rk3": ButcherTableau((0.0, 0.5, 1.0), ((), (0.5,), (-1.0, 2.0)), (1 / 6, 2 / 3, 1 / 6), 3),
    "rk4": ButcherTableau((0.0, 0.5, 0.5, 1.0), ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
                          (1 / 6, 1 / 3, 1 / 3, 1 / 6), 4),
}


class FreeFloatingPlant:
    """The full free-floating dynamics of a :class:`SpaceRobot` with a joint disturbance.

    Args:
        robot: the TRUE robot.
        disturbance: ``d(t, q, dq)`` ``(n,)`` [N m] or ``None``.
        integrator: a name of :data:`INTEGRATORS`.
    """

    def __init__(self, robot: SpaceRobot, disturbance: Disturbance | None = None,
                 integrator: str = "rk4") -> None:
        if integrator not in INTEGRATORS:
            raise ConfigurationError(f"unknown integrator {integrator!r}; choose from {', '.join(INTEGRATORS)}")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.disturbance = disturbance
        self.tableau = INTEGRATORS[integrator]
        self.integrator = integrator
        self._u = np.zeros(self.model.nv)
        self._neutral = pin.neutral(self.model)
        self._flat_joints = robot.nq_joints == robot.n  # no continuous joint: coordinates are q itself

    def joint_coordinates(self, q_full: np.ndarray) -> np.ndarray:
        """Joint coordinates ``(n,)``: angles/positions (continuous joints unwrapped from cos, sin)."""
        if self._flat_joints:
            return q_full[7:]
        return pin.difference(self.model, self._neutral, q_full)[6:]

    def configuration(self, coordinates: np.ndarray, base_pose: np.ndarray) -> np.ndarray:
        """Full configuration ``(nq,)`` from joint coordinates ``(n,)`` and a base pose ``(7,)``."""
        q = pin.integrate(self.model, self._neutral, np.concatenate([np.zeros(6), coordinates]))
        q[:7] = base_pose
        return q

    def acceleration(self, t: float, q_full: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``pin.aba`` with generalized force ``[0; tau - d]``: ``(nv,)``."""
        u = self._u
        if self.disturbance is None:
            u[6:] = tau
        else:
            u[6:] = tau - self.disturbance(t, self.joint_coordinates(q_full), v[6:])
        return pin.aba(self.model, self.data, q_full, v, u)

    def _tangent_rate(self, xi: np.ndarray | None, v: np.ndarray) -> np.ndarray:
        """``d xi / dt`` for ``q = integrate(q_k, xi)``: base part ``dexp^{-1}_{-xi}(v_b)``."""
        if xi is None:
            return v
        rate = v.copy()
        x, vb = pin.Motion(xi[:6]), pin.Motion(v[:6])
        ad = x.cross(vb)
        rate[:6] += 0.5 * ad.vector + (1.0 / 12.0) * x.cross(ad).vector
        return rate

    def step(self, t: float, q_full: np.ndarray, v: np.ndarray, tau: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance ``(q_full, v)`` by ``h`` [s] with ``tau`` held; returns the new state."""
        tab = self.tableau
        rates: list[np.ndarray] = []
        accels: list[np.ndarray] = []
        xi: Any
        for i, c in enumerate(tab.c):
            if i == 0:
                qi, vi, xi = q_full, v, None
            else:
                xi = h * sum(a * k for a, k in zip(tab.a[i], rates, strict=False) if a)
                vi = v + h * sum(a * k for a, k in zip(tab.a[i], accels, strict=False) if a)
                qi = pin.integrate(self.model, q_full, xi)
            accels.append(self.acceleration(t + c * h, qi, vi, tau))
            rates.append(self._tangent_rate(xi, vi))
        xi = h * sum(b * k for b, k in zip(tab.b, rates, strict=True) if b)
        v_new = v + h * sum(b * k for b, k in zip(tab.b, accels, strict=True) if b)
        return pin.integrate(self.model, q_full, xi), v_new


def _progress_bar(total: int, enabled: bool | None) -> Any:
    if enabled is None:
        enabled = total >= 2000 and sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", desc="simulate", leave=False, mininterval=0.5)


def simulate(
    robot: SpaceRobot,
    controller: Controller,
    trajectory: Trajectory,
    *,
    t_final: float,
    dt: float,
    disturbance: Disturbance | None = None,
    q0: np.ndarray | None = None,
    dq0: np.ndarray | None = None,
    base_pose0: np.ndarray | None = None,
    momentum0: np.ndarray | None = None,
    integrator: str = "rk4",
    substeps: int = 1,
    max_joint_velocity: float = 1e3,
    max_torque: float = np.inf,
    record_f: bool = False,
    progress: bool | None = None,
    callback: Callable[[int, float], None] | None = None,
) -> SimulationResult:
    r"""Run ``controller`` on the full free-floating plant of ``robot`` along ``trajectory``.

    Args:
        robot: the TRUE plant.
        controller: sampled once per period ``dt``; its torque is held.
        trajectory: gives ``ref`` (``.q, .dq, .ddq``) at each sample time.
        t_final: duration [s] (a whole number of periods).
        dt: control period [s].
        disturbance: ``d(t, q, dq)`` acting at the joints.
        q0, dq0: initial joint coordinates and rates ``(n,)`` (default zero).
        base_pose0: initial base pose ``(7,)`` (default origin, identity).
        momentum0: initial world-frame momentum ``(6,)`` (default zero: the
            base twist follows from the joint rates).
        integrator: ``"rk4"`` (default), ``"rk3"``, ``"rk2"`` or ``"euler"``.
        substeps: plant steps per control period.
        max_joint_velocity: divergence bound on ``|dq|`` [rad/s].
        max_torque: divergence bound on ``|tau|`` [N m].
        record_f: also record the TRUE :math:`f = M^*\ddot q_r + C^*\dot q_r`
            (needs ``controller.Lambda``) as array ``f``.
        progress: a progress bar (default: on for long runs on a terminal).
        callback: called as ``callback(k, t)`` after each control period.

    Returns:
        A :class:`~ffsr_pin.results.SimulationResult`.

    Raises:
        SimulationDiverged: a non-finite or out-of-bound state or torque;
            ``error.partial`` holds the result up to the last good sample.
        ConfigurationError, ShapeError: inconsistent set-up.
    """
    n = robot.n
    if trajectory.n != n:
        raise ShapeError("trajectory", (n,), (trajectory.n,))
    if controller.n != n:
        raise ShapeError("controller", (n,), (controller.n,))
    if not (dt > 0 and t_final > 0):
        raise ConfigurationError(f"dt and t_final must be positive (got dt={dt}, t_final={t_final})")
    steps = int(round(t_final / dt))
    if abs(steps * dt - t_final) > 1e-9 * max(1.0, t_final):
        raise ConfigurationError(f"t_final={t_final} is not a whole number of control periods dt={dt}")
    if controller.dt is not None and abs(controller.dt - dt) > 1e-12 * dt:
        raise ConfigurationError(f"controller was built for dt={controller.dt}, simulation uses dt={dt}")
    if substeps < 1:
        raise ConfigurationError(f"substeps must be >= 1, got {substeps}")
    Lambda = getattr(controller, "Lambda", None) if record_f else None
    if record_f and Lambda is None:
        raise ConfigurationError("record_f needs a controller with a 'Lambda' attribute")

    plant = FreeFloatingPlant(robot, disturbance, integrator)
    model, data = plant.model, plant.data
    coords0 = np.zeros(n) if q0 is None else as_vector(q0, n, "q0")
    dq = np.zeros(n) if dq0 is None else as_vector(dq0, n, "dq0")
    pose = robot.full_configuration(robot.neutral(), base_pose0)[:7]
    q_full = plant.configuration(coords0, pose)
    momentum = None if momentum0 is None else as_vector(momentum0, 6, "momentum0")
    v = full_velocity(model, robot.data, q_full, dq, momentum)
    base_inertia = model.inertias[1]

    rows: dict[str, list[Any]] = {k: [] for k in (
        "t", "q", "dq", "q_ref", "dq_ref", "ddq_ref", "tau", "base_position", "base_quaternion",
        "momentum", "center_of_mass", "base_momentum")}
    logged: dict[str, list[np.ndarray]] = {name: [] for name in controller.log_names}
    f_rows: list[np.ndarray] = []

    def finish(count: int, wall: float) -> SimulationResult:
        arrays = {k: np.asarray(v_, dtype=float) for k, v_ in rows.items()}
        arrays.update({k: np.asarray(v_, dtype=float) for k, v_ in logged.items()})
        if record_f:
            arrays["f"] = np.asarray(f_rows, dtype=float)
        base_momentum = arrays.pop("base_momentum")
        meta = {
            "dt": dt, "t_final": t_final, "integrator": integrator, "substeps": substeps,
            "steps": count, "wall_time": wall, "controller": getattr(controller, "name", type(controller).__name__),
            "robot": robot.name, "robot_source": robot.source, "nq_joints": robot.nq_joints,
        }
        meta.update(_momentum_drift(arrays["momentum"], base_momentum))
        return SimulationResult(arrays, meta)

    def record(t: float, coords: np.ndarray, dq_: np.ndarray, ref: Any, tau: np.ndarray) -> None:
        rows["t"].append(t)
        rows["q"].append(coords.copy())
        rows["dq"].append(dq_.copy())
        rows["q_ref"].append(ref.q)
        rows["dq_ref"].append(ref.dq)
        rows["ddq_ref"].append(ref.ddq)
        rows["tau"].append(tau.copy())
        rows["base_position"].append(q_full[:3].copy())
        rows["base_quaternion"].append(q_full[3:7].copy())
        hg = pin.computeCentroidalMomentum(model, data, q_full, v)
        com = data.com[0].copy()
        rows["center_of_mass"].append(com)
        linear = hg.linear.copy()
        rows["momentum"].append(np.concatenate([linear, hg.angular + np.cross(com, linear)]))
        rows["base_momentum"].append((base_inertia * pin.Motion(v[:6])).vector)
        for name, value in controller.internals().items():
            logged[name].append(value.copy())
        if Lambda is not None:
            _, _, _, dq_r, ddq_r = tracking_errors(coords, dq_, ref, Lambda)
            M, C = generalized_inertia_and_coriolis(model, robot.data, q_full, dq_)
            f_rows.append(M @ ddq_r + C @ dq_r)

    controller.reset()
    bar = _progress_bar(steps, progress)
    h = dt / substeps
    start = time.perf_counter()
    try:
        for k in range(steps + 1):
            t = k * dt
            coords = plant.joint_coordinates(q_full)
            dq = v[6:]
            ref = trajectory.sample(t)
            tau = np.asarray(controller.compute(t, coords, dq, ref), dtype=float)
            bad = tau.shape != (n,) or not np.isfinite(tau).all() or np.abs(tau).max() > max_torque
            if bad:
                raise SimulationDiverged(
                    f"controller torque diverged at t = {t:.6g} s (tau = {tau})", time=t, quantity="tau",
                    partial=finish(k, time.perf_counter() - start))
            record(t, coords, dq, ref, tau)
            if k == steps:
                break
            for sub in range(substeps):
                q_full, v = plant.step(t + sub * h, q_full, v, tau, h)
            if not (np.isfinite(v).all() and np.isfinite(q_full).all()):
                raise SimulationDiverged(f"state became non-finite at t = {t + dt:.6g} s", time=t + dt,
                                         quantity="state", partial=finish(k + 1, time.perf_counter() - start))
            if np.abs(v[6:]).max() > max_joint_velocity:
                raise SimulationDiverged(
                    f"joint velocity |dq| = {np.abs(v[6:]).max():.3g} exceeded {max_joint_velocity:g} rad/s "
                    f"at t = {t + dt:.6g} s", time=t + dt, quantity="dq",
                    partial=finish(k + 1, time.perf_counter() - start))
            if bar is not None:
                bar.update(1)
            if callback is not None:
                callback(k, t)
    finally:
        if bar is not None:
            bar.close()
    return finish(steps + 1, time.perf_counter() - start)


def _momentum_drift(momentum: np.ndarray, base_momentum: np.ndarray) -> dict[str, float]:
    """Largest change of the world momentum, absolute and relative.

    Relative to the momentum exchanged between base and arm (the base's own
    momentum, largest over the run), separately for the linear and angular
    parts, so that a zero-momentum run has a meaningful scale.
    """
    if len(momentum) == 0:
        return {"momentum_drift": 0.0, "momentum_drift_abs": 0.0}
    change = np.abs(momentum - momentum[0])
    drift = []
    for part in (slice(0, 3), slice(3, 6)):
        scale = max(np.linalg.norm(momentum[0, part]), np.linalg.norm(base_momentum[:, part], axis=1).max())
        drift.append(np.linalg.norm(change[:, part], axis=1).max() / scale if scale > 0 else 0.0)
    return {"momentum_drift": float(max(drift)), "momentum_drift_abs": float(change.max())}
