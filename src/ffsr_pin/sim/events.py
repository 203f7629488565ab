r"""Events during a run: a run is a sequence of phases separated by events.

An event fires at a given time (``at`` [s]: at the first control sample ``t_k >= at``) or when a
condition first holds (``when``: checked once per control period, at the samples). Events are armed
in the order given: only the next one is watched, and several may fire at the same sample. An event
fires at the sample time ``t_k`` before the controller is sampled; the result's row ``k`` holds the
state after it, and the event's record (:attr:`ffsr_pin.SimulationResult.events`: ``time``, ``kind``,
``details``) holds what it did.

Kinds:

* :class:`PayloadChange`: a payload's inertia is added to (or removed from) the body carrying a
  frame (:func:`ffsr_pin.model.scaling.with_payload`: a new :class:`~ffsr_pin.SpaceRobot` with the same
  topology). No impulse acts: the configuration and the joint rates are continuous and the spatial
  momentum of the robot is conserved, so the base twist is recomputed for the new inertia,
  :math:`v_b^+ = H_b^{+\,-1}(h_b - H_{bm}^+\dot q)` with the pre-event momentum
  (:func:`ffsr_pin.dynamics.reduction.full_velocity`). (A payload that appears with zero velocity relative
  to its body and no impulse cannot keep both ``v`` and the momentum: ffsr-pin keeps the momentum,
  the conserved quantity of a free-floating system, and the joint state.)
* :class:`Capture`: the scenario's :class:`~ffsr_pin.sim.target.Target` becomes rigidly attached to a
  robot frame through a perfectly inelastic impact (:mod:`ffsr_pin.sim.capture`: generalized momentum
  conserved; the impulse, the velocity jump and the kinetic energy lost are in the record). The
  target's grasp point must then be within the capture's ``reach`` (default
  :data:`DEFAULT_CAPTURE_REACH`) of the frame's origin: a capture that finds it farther stops the run
  with an :class:`~ffsr_pin.exceptions.EventError` (and the result so far) rather than weld a distant body.
* :class:`Release`: the captured target is let go, with no impulse: the robot's velocity ``v`` is
  unchanged (so the momentum of robot plus target is), the target leaves with the twist of the
  frame that held it and its inertia is taken off the body that held it (payload changes made
  since the capture stay).
* :class:`Switch`: another controller (same ``n``, ``dt`` and logged internals; reset when it takes
  over) or another reference trajectory from this sample on.

What cannot happen is said: an event triggered by the target's distance while the target is held
(it has no distance to close) is refused before the run; an event that never fired is listed in
``result.meta["events_not_fired"]`` with a :class:`~ffsr_pin.exceptions.ScheduleWarning` (for a
distance trigger: the closest the frame came to the target, and when).

The plant is rebuilt at each event that changes the robot (a :class:`~ffsr_pin.FreeFloatingPlant`
of the new robot, same integrator and options); the controller is never told (a model-based preset
keeps its nominal, pre-capture model).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..control.base import Controller
from ..dynamics.reduction import full_velocity
from ..exceptions import ConfigurationError, EventError, ScheduleWarning, ShapeError
from ..model.robot import SpaceRobot
from ..model.scaling import with_payload
from ..trajectories import Trajectory
from .capture import capture, release, robot_momentum
from .target import Target, TargetMotion


@dataclass(frozen=True)
class EventView:
    """What a condition sees at a control sample.

    Attributes:
        t: time [s]; robot: the current (true) robot; q_full ``(nq,)``, v ``(nv,)``: its state;
        target_pose: ``(7,)`` the target's pose, ``None`` without a target;
        target_grasp: ``(3,)`` [m] world position of the target's grasp point, ``None`` without a target.
    """

    t: float
    robot: SpaceRobot
    q_full: np.ndarray
    v: np.ndarray
    target_pose: np.ndarray | None
    target_grasp: np.ndarray | None


def frame_distance(robot: SpaceRobot, q_full: np.ndarray, frame: str, point: np.ndarray) -> float:
    """Distance [m] from the origin of ``frame`` at configuration ``q_full`` ``(nq,)`` to a world ``point`` ``(3,)``."""
    frame_id = robot.frame_id(frame)
    pin.forwardKinematics(robot.model, robot.data, q_full)
    position = pin.updateFramePlacement(robot.model, robot.data, frame_id).translation
    return float(np.linalg.norm(position - point))


@dataclass(frozen=True)
class TargetWithin:
    """Holds when the origin of the robot's ``frame`` is within ``distance`` [m] of the target's grasp point."""

    frame: str
    distance: float

    def __call__(self, view: EventView) -> bool:
        gap = self.gap(view)
        return gap is not None and gap <= self.distance

    def gap(self, view: EventView) -> float | None:
        """The distance [m] from the origin of ``frame`` to the free target's grasp point (``None``: no free target)."""
        if view.target_grasp is None:
            return None
        return frame_distance(view.robot, view.q_full, self.frame, view.target_grasp)

    def describe(self) -> dict[str, Any]:
        return {"condition": "target_within", "frame": self.frame, "distance": self.distance}


@dataclass(frozen=True)
class When:
    """Holds when ``predicate(view)`` (an :class:`EventView`) returns true; ``label`` names it in the record."""

    predicate: Callable[[EventView], bool]
    label: str = "condition"

    def __call__(self, view: EventView) -> bool:
        return bool(self.predicate(view))

    def describe(self) -> dict[str, Any]:
        return {"condition": self.label}


Condition = TargetWithin | When


@dataclass
class EventChecks:
    """What :func:`check_events` knows at an event of the sequence: the run's robot, controller, trajectory,
    target and duration [s], the event's place ``index`` and whether the target is held there (``holding``, since
    ``events[held_since]``)."""

    robot: SpaceRobot
    controller: Controller
    trajectory: Trajectory
    target: Target | None
    t_final: float
    index: int = 0
    holding: bool = False
    held_since: int = -1


@dataclass(frozen=True, kw_only=True)
class Event:
    """Base of the events: fires at ``at`` [s] or when ``when`` first holds (exactly one of them).

    Each kind checks itself before the run (:meth:`check`) and applies itself when it fires (:meth:`apply`).
    """

    at: float | None = None
    when: Condition | None = None
    kind = "event"

    def trigger(self) -> dict[str, Any]:
        """The trigger as a record (``{"at": t}`` or the condition's description)."""
        if self.when is not None:
            return self.when.describe()
        return {"at": self.at}

    def check(self, name: str, checks: EventChecks) -> None:
        """Refuse what this event cannot do at its place in the sequence (``name``: ``events[i]``), before the run."""

    def apply(self, phases: Phases, t: float, q_full: np.ndarray, v: np.ndarray, rows: int,
              index: int) -> tuple[np.ndarray, dict[str, Any]]:
        """Fire at the sample ``t`` [s] of state ``(q_full, v)`` (``rows`` logged so far; ``index``: ``events[i]``):
        the velocity after the event and what it did (the record's details). A new robot is a new phase
        (:meth:`Phases.new_phase`)."""
        raise NotImplementedError(f"{type(self).__name__} does not say what it does")


@dataclass(frozen=True, kw_only=True)
class PayloadChange(Event):
    """Add (or, with ``remove``, take away) ``payload`` (a ``pin.Inertia`` in ``frame``) on the body of ``frame``."""

    frame: str
    payload: pin.Inertia
    remove: bool = False
    kind = "payload"

    def check(self, name: str, checks: EventChecks) -> None:
        checks.robot.frame_id(self.frame)
        if not isinstance(self.payload, pin.Inertia):
            raise ConfigurationError(f"{name} (payload): 'payload' must be a pinocchio.Inertia")

    def apply(self, phases: Phases, t: float, q_full: np.ndarray, v: np.ndarray, rows: int,
              index: int) -> tuple[np.ndarray, dict[str, Any]]:
        """The momentum is kept: the base twist recomputed for the new inertia (module docstring)."""
        before = robot_momentum(phases.robot, q_full, v)
        robot = with_payload(phases.robot, self.frame, self.payload, remove=self.remove)
        v_new = full_velocity(robot.model, robot.data, q_full, v[6:].copy(), before)
        after = robot_momentum(robot, q_full, v_new)
        payload = self.payload
        phases.new_phase(robot, rows)
        return v_new, {"frame": self.frame, "remove": self.remove, "mass": float(payload.mass),
                       "com": np.array(payload.lever).tolist(), "inertia": np.array(payload.inertia).tolist(),
                       "velocity_before": v.tolist(), "velocity_after": v_new.tolist(),
                       "momentum_before": before.tolist(), "momentum_after": after.tolist(),
                       "momentum_error": _relative(before, after)}


#: Default largest distance [m] from the grasp frame's origin to the target's grasp point at a capture: a rigid
#: grasp of a body up to about a metre across (the grasp point is often its centre). Set ``Capture(reach=...)``
#: (a scenario file's ``reach``) for your gripper and target.
DEFAULT_CAPTURE_REACH = 0.5


@dataclass(frozen=True, kw_only=True)
class Capture(Event):
    """Attach the scenario's target to ``frame`` (default: the robot's end-effector frame).

    ``reach`` [m]: the target's grasp point must be within it of the frame's origin when the capture fires
    (default :data:`DEFAULT_CAPTURE_REACH`), else the run stops with an :class:`~ffsr_pin.exceptions.EventError`.
    """

    frame: str | None = None
    reach: float = DEFAULT_CAPTURE_REACH
    kind = "capture"

    def check(self, name: str, checks: EventChecks) -> None:
        if checks.target is None:
            raise ConfigurationError(f"{name} (capture): a capture needs a target (target=...)")
        if checks.holding:
            raise ConfigurationError(f"{name} (capture): the target is already captured (release it first)")
        frame = self.frame or checks.robot.end_effector_frame
        checks.robot.frame_id(frame)
        if not (isinstance(self.reach, (int, float)) and math.isfinite(self.reach) and self.reach > 0):
            raise ConfigurationError(f"{name} (capture): 'reach' must be > 0 [m], got {self.reach!r}")
        if isinstance(self.when, TargetWithin) and self.when.frame == frame and self.when.distance > self.reach:
            raise ConfigurationError(
                f"{name} (capture): its trigger fires with the target up to {self.when.distance:g} m from "
                f"{frame!r}, beyond the capture's reach of {self.reach:g} m; lower the distance or raise 'reach'")
        checks.holding, checks.held_since = True, checks.index

    def apply(self, phases: Phases, t: float, q_full: np.ndarray, v: np.ndarray, rows: int,
              index: int) -> tuple[np.ndarray, dict[str, Any]]:
        """A perfectly inelastic impact (:func:`ffsr_pin.sim.capture.capture`); refused beyond ``reach``."""
        motion = phases.motion
        assert motion is not None  # checked before the run
        frame = self.frame or phases.robot.end_effector_frame
        gap = frame_distance(phases.robot, q_full, frame, motion.grasp_position())
        if gap > self.reach:
            raise EventError(f"events[{index}] (capture) at t = {t:.6g} s: the target's grasp point is {gap:.4g} m "
                             f"from {frame!r}, beyond the capture's reach of {self.reach:g} m: nothing to grasp; "
                             "trigger the capture by distance, or raise 'reach'", time=t, event=index)
        outcome = capture(phases.robot, q_full, v, frame, motion.target.inertia, motion.pose, motion.twist)
        details = {"frame": frame, "target_pose": motion.pose.tolist(), "target_twist": motion.twist.tolist(),
                   **outcome.details()}
        phases.held = (frame, outcome.placement)
        phases.new_phase(outcome.robot, rows)
        return outcome.v, details


@dataclass(frozen=True, kw_only=True)
class Release(Event):
    """Let go of the captured target (no impulse)."""

    kind = "release"

    def check(self, name: str, checks: EventChecks) -> None:
        if not checks.holding:
            raise ConfigurationError(f"{name} (release): nothing is captured at this point of the sequence")
        checks.holding = False

    def apply(self, phases: Phases, t: float, q_full: np.ndarray, v: np.ndarray, rows: int,
              index: int) -> tuple[np.ndarray, dict[str, Any]]:
        """No impulse (:func:`ffsr_pin.sim.capture.release`): the target leaves with the frame's motion."""
        motion, held = phases.motion, phases.held
        assert motion is not None and held is not None  # checked before the run
        frame, placement = held
        outcome = release(phases.robot, q_full, v, frame, placement, motion.target.inertia)
        motion.pose, motion.twist = outcome.pose, outcome.twist
        phases.held = None
        phases.new_phase(outcome.robot, rows)
        return v, {"frame": frame, "velocity": v.tolist(), **outcome.details()}


@dataclass(frozen=True, kw_only=True)
class Switch(Event):
    """From this sample on, run ``controller`` and/or track ``trajectory``.

    ``gains`` (a scenario file's ``gains = {...}``): the running preset rebuilt with these shared gains
    overriding the scenario's (:meth:`ffsr_pin.scenario.presets.Scenario.run` builds it, as
    ``scenario.controller(name, **gains)``: a fresh controller, its adaptive estimates start again).
    """

    controller: Controller | None = None
    trajectory: Trajectory | None = None
    gains: Mapping[str, Any] | None = None
    kind = "switch"

    def check(self, name: str, checks: EventChecks) -> None:
        if self.gains is not None and self.controller is None:
            raise ConfigurationError(f"{name} (switch): a switch of gains is built by Scenario.run (the preset "
                                     "rebuilt with them); with simulate, give the new controller")
        if self.controller is None and self.trajectory is None:
            raise ConfigurationError(f"{name} (switch): give a controller, a trajectory or both")
        new, first = self.controller, checks.controller
        if new is not None:
            if new.n != first.n:
                raise ShapeError(f"{name}.controller", (first.n,), (new.n,))
            if new.dt is not None and first.dt is not None and abs(new.dt - first.dt) > 1e-12:
                raise ConfigurationError(f"{name}: the controller was built for dt={new.dt}, the run uses "
                                         f"dt={first.dt}")
            if tuple(new.log_names) != tuple(first.log_names):
                raise ConfigurationError(f"{name}: the new controller logs {list(new.log_names)}, the first "
                                         f"{list(first.log_names)}: a result has one set of arrays")
        if self.trajectory is not None and self.trajectory.n != checks.trajectory.n:
            raise ShapeError(f"{name}.trajectory", (checks.trajectory.n,), (self.trajectory.n,))

    def apply(self, phases: Phases, t: float, q_full: np.ndarray, v: np.ndarray, rows: int,
              index: int) -> tuple[np.ndarray, dict[str, Any]]:
        """The new controller (reset) and/or trajectory; the state is unchanged."""
        details: dict[str, Any] = {}
        if self.controller is not None:
            phases.controller = self.controller
            phases.controller.reset()
            details["controller"] = getattr(self.controller, "name", type(self.controller).__name__)
        if self.gains is not None:
            details["gains"] = {key: np.asarray(value).tolist() for key, value in self.gains.items()}
        if self.trajectory is not None:
            phases.trajectory = self.trajectory
            details["trajectory"] = type(self.trajectory).__name__
        return v, details


def check_events(events: Sequence[Event], robot: SpaceRobot, controller: Controller, trajectory: Trajectory,
                  target: Target | None, t_final: float) -> list[Event]:
    """The events of a run, checked: what can be refused before the run is (each problem names ``events[i]``):
    the trigger (:func:`check_trigger`), then what the kind can do there (:meth:`Event.check`).

    Raises:
        ConfigurationError, ShapeError, UnknownFrameError: naming the event.
    """
    checked = list(events)
    checks = EventChecks(robot, controller, trajectory, target, t_final)
    for i, event in enumerate(checked):
        name = f"events[{i}]"
        if not isinstance(event, Event):
            raise ConfigurationError(f"{name}: expected an ffsr_pin.sim.events event, got {type(event).__name__}")
        checks.index = i
        check_trigger(event, name, checks)
        event.check(name, checks)
    return checked


def check_trigger(event: Event, name: str, checks: EventChecks) -> None:
    """Refuse the trigger of ``event`` (``name``: ``events[i]``): not exactly one of ``at`` and ``when``, a time
    outside the run, a distance trigger without a target, with a bad distance, or while the target is held."""
    if (event.at is None) == (event.when is None):
        raise ConfigurationError(f"{name} ({event.kind}): give exactly one of 'at' (a time) or 'when' "
                                 "(a condition)")
    if event.at is not None and not (isinstance(event.at, (int, float)) and math.isfinite(event.at)
                                     and 0.0 <= event.at <= checks.t_final):
        raise ConfigurationError(f"{name} ({event.kind}): 'at' must be a time in [0, t_final={checks.t_final:g}] s, "
                                 f"got {event.at!r}")
    if isinstance(event.when, TargetWithin):
        if checks.target is None:
            raise ConfigurationError(f"{name} ({event.kind}): the condition 'target_within' needs a target")
        checks.robot.frame_id(event.when.frame)
        if not (math.isfinite(event.when.distance) and event.when.distance > 0):
            raise ConfigurationError(f"{name}: the distance must be > 0 [m], got {event.when.distance!r}")
        if checks.holding:
            raise ConfigurationError(
                f"{name} ({event.kind}): its trigger (the target within {event.when.distance:g} m) can never "
                f"hold: the target is held from events[{checks.held_since}] (capture) on, and a held target has no "
                "distance to close; trigger it by time ('at')")
    elif event.when is not None and not isinstance(event.when, When):
        raise ConfigurationError(f"{name}: 'when' must be a TargetWithin or When, got {type(event.when).__name__}")


def _relative(before: np.ndarray, after: np.ndarray) -> float:
    return float(np.linalg.norm(after - before)) / max(float(np.linalg.norm(before)), 1e-300)


@dataclass
class Phases:
    """The event machinery of one run of :func:`ffsr_pin.simulate` (not a public API).

    ``make_plant(robot)`` builds the plant of a new phase. Attributes the loop reads after
    :meth:`check` returns ``True``: ``robot``, ``plant``, ``q_full``, ``v``, ``controller``, ``trajectory``.
    """

    events: list[Event]
    target: Target | None
    robot: SpaceRobot
    plant: Any
    controller: Controller
    trajectory: Trajectory
    make_plant: Callable[[SpaceRobot], Any]
    q_full: np.ndarray = field(default_factory=lambda: np.zeros(0))
    v: np.ndarray = field(default_factory=lambda: np.zeros(0))
    records: list[dict[str, Any]] = field(default_factory=list)
    segments: list[tuple[int, Any]] = field(default_factory=list)  # (first row, plant) per phase
    target_rows: list[np.ndarray] = field(default_factory=list)  # per sample (17,): [pose 7; momentum 6; com 3; held 1]
    _next: int = 0
    motion: TargetMotion | None = None  # the free target's motion (None: no target)
    held: tuple[str, pin.SE3] | None = None  # (grasp frame, target placement fMt) while captured
    _closest: dict[int, tuple[float, float]] = field(default_factory=dict)  # distance trigger: (gap [m], t [s])

    def __post_init__(self) -> None:
        self.segments.append((0, self.plant))
        if self.target is not None:
            self.motion = TargetMotion(self.target)

    def prepare(self, coefficients: Any, h: float) -> None:
        """The plant's step coefficients, for the target's motion."""
        if self.motion is not None:
            self.motion.prepare(coefficients, h)

    def _view(self, t: float, q_full: np.ndarray, v: np.ndarray) -> EventView:
        motion = self.motion
        free = motion is not None and self.held is None
        # copies: a condition that edits what it sees must not move the plant or the target
        return EventView(t, self.robot, q_full.copy(), v.copy(),
                         None if not free else motion.pose.copy(),  # type: ignore[union-attr]
                         None if not free else motion.grasp_position())  # type: ignore[union-attr]

    def check(self, k: int, t: float, dt: float, q_full: np.ndarray, v: np.ndarray, rows: int) -> bool:
        """Fire every due event at sample ``k`` (time ``t`` [s]); ``True`` when one fired (state in ``q_full, v``)."""
        fired = False
        while self._next < len(self.events):
            event = self.events[self._next]
            if event.at is not None:
                due = t >= event.at - 1e-9 * dt
            elif isinstance(event.when, TargetWithin):  # the gap is kept: how close a trigger that never fires came
                gap = event.when.gap(self._view(t, q_full, v))
                due = gap is not None and gap <= event.when.distance
                if gap is not None and gap < self._closest.get(self._next, (math.inf, t))[0]:
                    self._closest[self._next] = (gap, t)
            else:
                due = event.when(self._view(t, q_full, v))  # type: ignore[misc]
            if not due:
                break
            self._next += 1
            q_full, v = self._fire(event, t, q_full, v, rows, self._next - 1)
            fired = True
        if fired:
            self.q_full, self.v = q_full, v
        return fired

    def new_phase(self, robot: SpaceRobot, rows: int) -> None:
        """From row ``rows`` on, the plant of ``robot`` (an event that changed the robot)."""
        self.robot = robot
        self.plant = self.make_plant(robot)
        if self.segments and self.segments[-1][0] == rows:
            self.segments[-1] = (rows, self.plant)
        else:
            self.segments.append((rows, self.plant))

    def not_fired(self) -> list[dict[str, Any]]:
        """The events that did not fire, in order: ``{"event": i, "kind", "trigger", "armed", "why"}`` (``armed``:
        the next one watched when the run ended; a distance trigger adds ``closest_distance`` [m], ``closest_time``
        [s]: the smallest gap seen between its frame and the free target's grasp point)."""
        out = []
        for i in range(self._next, len(self.events)):
            event = self.events[i]
            record: dict[str, Any] = {"event": i, "kind": event.kind, "trigger": event.trigger(),
                                      "armed": i == self._next}
            if i > self._next:
                record["why"] = f"not armed: events[{self._next}] before it never fired"
            elif isinstance(event.when, TargetWithin) and i in self._closest:
                gap, when = self._closest[i]
                record.update(closest_distance=gap, closest_time=when,
                              why=f"the frame {event.when.frame!r} came no closer than {gap:.4g} m to the target's "
                                  f"grasp point (at t = {when:.4g} s; trigger {event.when.distance:g} m)")
            else:
                record["why"] = f"its condition {event.trigger()} never held"
            out.append(record)
        return out

    def warn_not_fired(self, meta: dict[str, Any]) -> None:
        """Record :meth:`not_fired` in a result's ``meta["events_not_fired"]`` and warn once per run about them."""
        missed = self.not_fired()
        if not missed:
            return
        meta["events_not_fired"] = missed
        text = "; ".join(f"events[{m['event']}] ({m['kind']}): {m['why']}" for m in missed)
        warnings.warn(f"ffsr_pin: {len(missed)} event(s) never fired: {text}", ScheduleWarning, stacklevel=3)

    def _fire(self, event: Event, t: float, q_full: np.ndarray, v: np.ndarray,
              rows: int, index: int) -> tuple[np.ndarray, np.ndarray]:
        v, details = event.apply(self, t, q_full, v, rows, index)  # each kind applies itself
        self.records.append({"time": t, "kind": event.kind, "details": {"trigger": event.trigger(), **details}})
        return q_full, v

    def step_target(self, t: float, h: float, substeps: int) -> None:
        """Advance a free target over one control period (``substeps`` steps of ``h`` [s] from ``t``)."""
        if self.motion is not None and self.held is None:
            for sub in range(substeps):
                self.motion.step(t + sub * h)

    def target_finite(self) -> bool:
        """``False`` when the free target's pose or twist is no longer finite (its motion diverged)."""
        motion = self.motion
        if motion is None or self.held is not None:
            return True
        pose, twist = motion.pose, motion.twist
        return bool(np.isfinite(pose).all() and np.isfinite(twist).all())

    def record(self, q_full: np.ndarray) -> None:
        """Log the target at this sample, one row ``(17,)``: pose ``(7,)``, momentum while free ``(6,)`` (zero while
        held), world centre of mass ``(3,)`` [m], and ``1.0`` while held by the robot (else ``0.0``)."""
        motion = self.motion
        if motion is None:
            return
        if self.held is None:
            pose, momentum = motion.pose, motion.momentum()
        else:  # attached: the pose follows the frame; its momentum is in the (augmented) robot's
            frame, fMt = self.held
            robot = self.robot
            pin.forwardKinematics(robot.model, robot.data, q_full)
            pose = pin.SE3ToXYZQUAT(pin.updateFramePlacement(robot.model, robot.data, robot.frame_id(frame)) * fMt)
            momentum = np.zeros(6)
        com = pin.XYZQUATToSE3(pose).act(np.array(motion.target.inertia.lever))
        self.target_rows.append(np.concatenate((pose, momentum, com, [0.0 if self.held is None else 1.0])))

