r"""What both closed loops share (:func:`~ffsr_pin.sim.loop.simulate`, :func:`~ffsr_pin.sim.batch.simulate_batch`):
the timing checks, the controller as a loop samples it, the divergence guard and its classification, the
progress bar.

Shapes: a loop of ``B`` runs hands the controller ``(B, n)`` arrays, one run ``(n,)``; the guard takes either.
The guard (:class:`Guard`) is at most two cheap tests per period (the torque's sum of squares, the plant
step's own flag); the classification (:func:`torque_divergence`, :func:`state_divergence`) runs only when one
fails, and names what diverged, when, and by how much, in the same words for one run and for a batch.
"""

from __future__ import annotations

import math
import os
import sys
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from ..control.base import Controller
from ..control.task_space.observation import ObservingController, observed_state
from ..dynamics.configuration import normalized_plant_state
from ..exceptions import ConfigurationError, ControllerError, ShapeError
from ..model.robot import SpaceRobot
from ..trajectories import Reference, Trajectory, guarded
from .threads import single_threaded

#: What stopped a run: ``(message, time [s], quantity)``, the fields of a
#: :class:`~ffsr_pin.exceptions.SimulationDiverged`.
Divergence = tuple[str, float, str]


def control_periods(t_final: Any, dt: Any) -> int:
    """The number of control periods ``t_final / dt``, refused unless both are finite positive numbers [s]
    and ``t_final`` is a whole number (at least one) of periods ``dt`` (to ``1e-9`` relative).

    Raises:
        ConfigurationError: naming ``t_final`` or ``dt`` and the value given.
    """
    for name, value in (("dt", dt), ("t_final", t_final)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ConfigurationError(f"{name} must be a number of seconds, got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise ConfigurationError(f"{name} must be a finite positive duration [s], got {name}={value!r}")
    periods = t_final / dt
    steps = int(round(periods)) if math.isfinite(periods) else 0
    if steps < 1 or abs(steps * dt - t_final) > 1e-9 * max(1.0, t_final):
        nearest = max(1, steps) * dt
        raise ConfigurationError(f"t_final={t_final!r} is not a whole number of control periods dt={dt!r} "
                                 f"(t_final / dt = {periods:.6g}; e.g. t_final={nearest:.6g})")
    return steps


def checked_timing(n: int, controller: Controller, trajectory: Trajectory, t_final: Any, dt: Any,
                   substeps: Any) -> int:
    """The number of control periods of a run of ``n`` joints, after refusing a controller or trajectory of
    another size, bad timing (:func:`control_periods`), a controller built for another ``dt`` or a bad
    ``substeps`` (the checks of both loops).

    Raises:
        ShapeError, ConfigurationError: naming the argument.
    """
    if trajectory.n != n:
        raise ShapeError("trajectory", (n,), (trajectory.n,))
    if controller.n != n:
        raise ShapeError("controller", (n,), (controller.n,))
    steps = control_periods(t_final, dt)
    if controller.dt is not None and abs(controller.dt - dt) > 1e-12 * dt:
        raise ConfigurationError(f"controller was built for dt={controller.dt}, simulation uses dt={dt}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ConfigurationError(f"substeps must be an integer >= 1, got {substeps!r}")
    return steps


def controller_failure(controller: str, t: float, error: Exception, partial: Any) -> ControllerError:
    """The :class:`~ffsr_pin.exceptions.ControllerError` of ``error``, raised by controller ``controller`` at the
    control sample ``t`` [s]: its message names the controller, the time, the exception and the line that raised
    it; ``partial`` is the result so far (the loops fill it in when it is ``None``)."""
    frames = traceback.extract_tb(error.__traceback__)[1:]  # [0] is the caller's own frame; [1] the controller's
    where = f" ({os.path.basename(frames[0].filename)}:{frames[0].lineno}, in {frames[0].name})" if frames else ""
    reason = " ".join(str(error).split()) or "(no message)"
    if isinstance(error, ValueError) and "read-only" in reason:
        reason += " (the reference's arrays are read-only: copy one to edit it, e.g. ref.q.copy())"
    return ControllerError(f"controller {controller!r} raised {type(error).__name__} at t = {t:.6g} s{where}: "
                           f"{reason}; the result up to then is in error.partial", controller=controller, time=t,
                           error=error, partial=partial)


class Law:
    """A controller as a loop samples it: its own copies of the state, a fresh observation of the TRUE plant for
    an :class:`~ffsr_pin.control.task_space.observation.ObservingController` (one run), the reference read-only
    or a copy (:func:`~ffsr_pin.trajectories.guarded`); editing them in place moves neither the plant, the
    trajectory nor the record. Its errors become a :class:`~ffsr_pin.exceptions.ControllerError` (``partial``
    ``None``: the loop fills it in).

    ``robot``: the TRUE robot an observation is made of (``None``: a batch, whose laws take ``(q, dq)``).
    ``quiet``: floating-point warnings silenced (a batch with stopped runs, whose frozen states the law still sees).
    """

    def __init__(self, controller: Controller, robot: SpaceRobot | None = None) -> None:
        self.controller = controller
        self.name: str = getattr(controller, "name", type(controller).__name__)
        self.robot = robot  # the TRUE robot of the phase (an observing controller's observation; None: a batch)
        self.observing = controller if robot is not None and isinstance(controller, ObservingController) else None
        self.quiet = False
        self.frames: tuple[str, ...] | None = None  # the observed frames and their indices (self.observation)
        self.ids: list[int] = []

    def __call__(self, t: float, q_full: np.ndarray, v: np.ndarray, coords: np.ndarray, dq: np.ndarray,
                 ref: Reference) -> np.ndarray:
        """The torque ``(n,)`` or ``(B, n)`` [N m] at the sample ``t`` [s] of state ``q_full, v`` (``coords``: the
        joint coordinates, continuous angles unwrapped; ``dq`` the joint rates)."""
        observing = self.observing
        if observing is not None:  # (its errors are the library's: outside the guard of the user's code)
            obs = self.observation(observing, t, q_full, v, coords)
        try:
            if observing is not None:
                return np.asarray(observing.compute_observed(t, obs, guarded(ref)), dtype=float)
            if self.quiet:
                with np.errstate(all="ignore"):
                    return np.asarray(self.controller.compute(t, coords.copy(), dq.copy(), guarded(ref)), dtype=float)
            return np.asarray(self.controller.compute(t, coords.copy(), dq.copy(), guarded(ref)), dtype=float)
        except Exception as error:  # noqa: BLE001 - user code: stop with what was simulated, say who and when
            raise controller_failure(self.name, t, error, None) from error

    def paths(self) -> dict[str, str]:
        """Which implementation each part of the controller took (:meth:`~ffsr_pin.control.base.Controller.paths`;
        ``{}`` for a law without the method)."""
        paths = getattr(self.controller, "paths", None)
        return dict(paths()) if paths is not None else {}

    def observation(self, observing: ObservingController, t: float, q_full: np.ndarray, v: np.ndarray,
                    coords: np.ndarray) -> Any:
        """The observation of the plant's state (checked by the plant's guard: the checks of
        :func:`~ffsr_pin.control.task_space.observation.observe` are not repeated; its frames are resolved once),
        made of new arrays (the normalized configuration and the coordinates: copies the observation owns)."""
        frames, robot = observing.observes.frames, self.robot
        assert robot is not None
        if frames != self.frames:  # the first period (or a law that changed its request)
            self.frames, self.ids = tuple(frames), [robot.frame_id(name) for name in frames]
        return observed_state(robot, normalized_plant_state(robot.model, q_full), v, self.frames, self.ids, t=t,
                              q=coords.copy())


def torque_divergence(t: float, tau: np.ndarray) -> Divergence:
    """The divergence of a run whose torque ``tau`` ``(n,)`` failed the guard at ``t`` [s]."""
    return f"controller torque diverged at t = {t:.6g} s (tau = {tau})", t, "tau"


def state_divergence(t: float, q_full: np.ndarray, v: np.ndarray, max_joint_velocity: float) -> Divergence:
    """The divergence of a run whose state ``(q_full, v)`` failed the plant's guard at ``t`` [s]: non-finite, or a
    joint rate beyond ``max_joint_velocity`` [rad/s]."""
    if not (np.isfinite(v).all() and np.isfinite(q_full).all()):
        return f"state became non-finite at t = {t:.6g} s", t, "state"
    return (f"joint velocity |dq| = {np.abs(v[6:]).max():.3g} exceeded {max_joint_velocity:g} rad/s "
            f"at t = {t:.6g} s", t, "dq")


def target_divergence(t: float) -> Divergence:
    """The divergence of a run whose free target's state became non-finite at ``t`` [s]."""
    return f"the target's state became non-finite at t = {t:.6g} s", t, "target"


class Guard:
    """The divergence guard of a run or a batch (the one rule of both loops).

    The torque: of ``shape`` (``(n,)`` or ``(B, n)``; else a ShapeError naming the controller ``name``), finite and
    ``|tau| <= max_torque`` [N m]. The state: the plant step's own flag (finite, ``|dq| <= max_joint_velocity``).
    With no torque bound (``max_torque = inf``) and no actuator limits the torque is checked only when the step
    that followed it failed (a non-finite torque makes a non-finite state) and at the last sample: the feature a run
    does not use costs nothing per period. Either way a torque that diverged is told as the torque's, at its sample.

    Attributes:
        every_period: the loops call :meth:`torque_failures` every period (a finite bound, or limits that would
            clip a non-finite command into a finite one).
    """

    def __init__(self, shape: tuple[int, ...], max_torque: float, max_joint_velocity: float, name: str, *,
                 limits: bool) -> None:
        self.shape, self.bound, self.vmax, self.name = shape, float(max_torque), float(max_joint_velocity), name
        self.bound_sq = self.bound * self.bound
        self.every_period = limits or math.isfinite(self.bound)

    def torque_failures(self, t: float, tau: np.ndarray) -> list[int]:
        """The runs (rows of ``tau``; ``[0]`` for one run) whose torque diverged at ``t`` [s]; ``[]`` almost always,
        after one sum of squares (the cheap test: finite and within ``bound`` when every run is).

        Raises:
            ShapeError: ``tau`` is not of ``shape`` (a programming error of the controller, not a divergence).
        """
        if tau.shape == self.shape:
            flat = tau.reshape(-1)
            total = float(np.dot(flat, flat))
            if total <= self.bound_sq and math.isfinite(total):
                return []
        else:
            raise ShapeError(f"tau returned by controller {self.name}.compute at t = {t:.6g} s", self.shape, tau.shape)
        rows = tau.reshape(-1, self.shape[-1])
        with np.errstate(invalid="ignore"):
            bad = ~(np.isfinite(rows).all(axis=1) & (np.abs(rows).max(axis=1) <= self.bound))
        return np.flatnonzero(bad).tolist()

    def step_failure(self, t: float, dt: float, tau: np.ndarray, q_full: np.ndarray,
                     v: np.ndarray) -> tuple[Divergence, int]:
        """What stopped a run whose step from the sample ``t`` [s] failed (one run's ``tau`` ``(n,)``, new state
        ``q_full, v``): its torque's divergence at ``t`` (when not checked every period) or its state's at ``t + dt``,
        with the rows its result keeps (``0``: up to the sample before ``t``; ``1``: up to ``t``)."""
        if not self.every_period and not np.isfinite(tau).all():
            return torque_divergence(t, tau), 0
        return state_divergence(t + dt, q_full, v, self.vmax), 1


def progress_bar(total: int, enabled: bool | None) -> Any:
    """A ``tqdm`` bar of ``total`` control periods (``enabled`` ``None``: for long runs on a terminal), or ``None``."""
    if enabled is None:
        enabled = total >= 2000 and sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", desc="simulate", leave=False, mininterval=0.5)


@contextmanager
def running(controller: Controller, steps: int, progress: bool | None) -> Iterator[Any]:
    """What both loops hold around their control periods: the controller reset, the progress bar of ``steps``
    periods (:func:`progress_bar`, yielded, or ``None``), every BLAS/OpenMP pool at one thread (small arrays: a
    thread pool only fights other processes, :mod:`ffsr_pin.sim.threads`); the pools given back and the bar closed
    however the periods end."""
    controller.reset()
    bar = progress_bar(steps, progress)
    pools = single_threaded()
    try:
        yield bar
    finally:
        pools.restore_original_limits()
        if bar is not None:
            bar.close()


__all__ = ["Divergence", "Guard", "Law", "checked_timing", "control_periods", "controller_failure",
           "progress_bar", "running", "state_divergence", "target_divergence", "torque_divergence"]
