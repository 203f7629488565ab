"""Named, validated set-ups: robot, nominal model, trajectory, disturbance, timing, gains.

:func:`paper_two_link` is the paper's Section 5. ``scenario.controller(name)``
builds a fresh controller from the preset registry
(:mod:`ffsr_pin.control.registry`, re-exported here as :data:`CONTROLLERS`
and :func:`register_controller`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..control.adaptive_nn import PAPER_INERTIA_BOUND
from ..control.base import Controller
from ..control.parameters import PAPER_GAINS
from ..control.registry import (
    CONTROLLERS,
    available_controllers,
    build_controller,
    register_controller,
    resolve_controller,
)
from ..disturbances import Disturbance, PaperDisturbance
from ..model.robot import DEFAULT_BASE_MASS, TWO_LINK_NOMINAL_URDF, TWO_LINK_URDF, SpaceRobot
from ..model.scaling import scaled_arm
from ..results import SimulationResult
from ..sim.events import Event, Switch
from ..sim.options import NAMES as OPTION_NAMES
from ..sim.options import SimOptions
from ..sim.target import Target
from ..trajectories import SumOfSines, Trajectory, paper_trajectory

__all__ = [
    "CONTROLLERS",
    "PAPER_GAINS",
    "Scenario",
    "arm_on_base",
    "available_controllers",
    "paper_two_link",
    "perturbed_copy",
    "register_controller",
]

@dataclass
class Scenario:
    """A closed-loop set-up.

    Attributes:
        robot: the TRUE plant.
        nominal: the model a model-based controller may use (may equal ``robot``).
        trajectory, disturbance: the desired motion and the joint disturbance.
        t_final, dt: duration and control period [s].
        q0, dq0: initial joint coordinates and rates ``(n,)``.
        gains: named controller parameters shared by the presets.
        name: a label.
        target: a free-floating :class:`~ffsr_pin.sim.target.Target`, or ``None``.
        events: the run's :mod:`ffsr_pin.sim.events`, in order (default none).
        controller_options: declared parameters of named controllers, ``{name: {parameter: value}}`` (a scenario
            file's ``[controller.options]``, for the controller the file names): :meth:`controller` builds that
            controller with them, its ``overrides`` over them.
        torque_limits: the actuators' limits: ``None``, ``"urdf"`` or ``(n,)`` [N m]
            (:func:`~ffsr_pin.sim.plant.torque_limits`): :meth:`run` saturates the plant's torque at them
            (the TRUE robot's for ``"urdf"``), and the presets' ``torque_limit`` defaults to
            :attr:`controller_torque_limits` (the NOMINAL model's for ``"urdf"``).
        options: how its runs are stepped (:class:`~ffsr_pin.sim.options.SimOptions`: a scenario file's
            ``[simulation]`` and ``[[wrench]]`` options); :meth:`run_options` adds the torque limits and the
            caller's own.
    """

    robot: SpaceRobot
    nominal: SpaceRobot
    trajectory: Trajectory
    disturbance: Disturbance | None
    t_final: float
    dt: float
    q0: np.ndarray
    dq0: np.ndarray
    gains: dict[str, Any] = field(default_factory=lambda: dict(PAPER_GAINS))
    name: str = "scenario"
    target: Target | None = None
    events: list[Event] = field(default_factory=list)
    controller_options: dict[str, dict[str, Any]] = field(default_factory=dict)
    torque_limits: Any = None
    options: SimOptions = field(default_factory=SimOptions)

    @property
    def controller_torque_limits(self) -> np.ndarray | None:
        """The limits ``(n,)`` [N m] a controller is told (:attr:`torque_limits` read on the nominal model: its
        URDF effort limits for ``"urdf"``), or ``None``."""
        from ..sim.plant import torque_limits

        return torque_limits(self.nominal, self.torque_limits)

    def controller(self, name: str, **overrides: Any) -> Controller:
        """A fresh controller built by the factory registered as ``name``.

        ``overrides`` are the preset's declared parameters (``docs/controllers.md``), over the scenario's own
        :attr:`controller_options` of ``name``; the shared gains default to :attr:`gains`.

        Raises:
            ConfigurationError: unknown name; an override the preset does not declare (the
                message lists the declared ones) or a bad value (named).
        """
        if self.controller_options:  # keyed by the registered name (a module:Class reference resolves to it)
            overrides = {**self.controller_options.get(resolve_controller(name), {}), **overrides}
        return build_controller(name, self, **overrides)

    def run_options(self, options: SimOptions | Mapping[str, Any] | None = None, **keywords: Any) -> SimOptions:
        """The options of a run of this scenario: its :attr:`torque_limits` (when set), its own :attr:`options`,
        then ``options`` and ``keywords`` over them (names of :class:`~ffsr_pin.sim.options.SimOptions`); a planned
        trajectory with base thrusters (``[plan] thrusters``) adds their planned wrench to ``wrenches``.

        Raises:
            ConfigurationError: an unknown option name or a bad value (named).
        """
        merged = SimOptions() if self.torque_limits is None else SimOptions.from_mapping(
            {"torque_limits": self.torque_limits})
        merged = merged.merged(self.options).merged(SimOptions.from_mapping(options)).merged(keywords)
        plan = getattr(self.trajectory, "plan", None)  # a planned motion with base thrusters: they act on the plant
        if plan is not None and plan.base_wrench is not None:
            from ..planning.replay import thruster_wrench

            thrusters = thruster_wrench(plan)
            assert thrusters is not None  # the plan has a base wrench
            merged = merged.merged({"wrenches": (*merged.wrenches, thrusters)})
        return merged

    def run(self, controller: Controller | str, options: SimOptions | Mapping[str, Any] | None = None,
            **keywords: Any) -> SimulationResult:
        """Simulate this scenario with ``controller`` (an object or a registered name), with :meth:`run_options`
        of ``options`` and the option ``keywords``; the other keywords (``events``, ``target``) go to
        :func:`~ffsr_pin.sim.loop.simulate` over the scenario's own."""
        from ..sim.loop import simulate

        if isinstance(controller, str):
            controller = self.controller(controller)
        rest = {key: value for key, value in keywords.items() if key not in OPTION_NAMES}
        if self.target is not None:
            rest.setdefault("target", self.target)
        if self.events:
            rest.setdefault("events", self._resolved(self.events, controller))
        run_options = self.run_options(options, **{k: v for k, v in keywords.items() if k in OPTION_NAMES})
        return simulate(self.robot, controller, self.trajectory, t_final=self.t_final, dt=self.dt,
                        disturbance=self.disturbance, q0=self.q0, dq0=self.dq0, options=run_options, **rest)

    def _resolved(self, events: list[Event], controller: Controller) -> list[Event]:
        """``events`` with each switch of gains given the running preset rebuilt with those gains."""
        out: list[Event] = []
        for event in events:
            if isinstance(event, Switch) and event.gains is not None and event.controller is None:
                event = replace(event, controller=self.controller(controller.name, **dict(event.gains)))
            out.append(event)
        return out


def paper_two_link(*, disturbance_reading: str = "product") -> Scenario:
    """The paper's Section 5: two-link robot on a 300 kg base, 10 s at 1 kHz.

    True plant :data:`~ffsr_pin.TWO_LINK_URDF`, nominal model
    :data:`~ffsr_pin.TWO_LINK_NOMINAL_URDF` (the paper's estimates), the
    paper's trajectory and disturbance, ``q(0) = dq(0) = 0`` and the paper's
    gains :data:`PAPER_GAINS`. ``Kv`` of computed torque defaults to ``Kd``.
    """
    return Scenario(
        robot=SpaceRobot.from_urdf(TWO_LINK_URDF),
        nominal=SpaceRobot.from_urdf(TWO_LINK_NOMINAL_URDF),
        trajectory=paper_trajectory(),
        disturbance=PaperDisturbance(0.1, reading=disturbance_reading),
        t_final=10.0,
        dt=1e-3,
        q0=np.zeros(2),
        dq0=np.zeros(2),
        name="paper_two_link",
        controller_options={"model_free": {"inertia_min": np.array(PAPER_INERTIA_BOUND)}},  # its robot's, per joint
    )


def perturbed_copy(robot: SpaceRobot, *, mass_scale: float = 1.1, name: str | None = None) -> SpaceRobot:
    """A nominal model: ``robot`` with every manipulator body's mass and rotational inertia scaled
    by ``mass_scale`` (centres of mass kept); the base is unchanged (:func:`ffsr_pin.model.scaling.scaled_arm`).

    Raises:
        ConfigurationError: ``mass_scale <= 0``.
    """
    return scaled_arm(robot, mass_scale, name=name or f"{robot.name}_nominal",
                      source=f"{robot.source} (x{mass_scale} arm)")


#: A comfortable starting configuration of the Panda arm [rad].
PANDA_Q0 = (0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8)


def arm_on_base(name: str = "panda", *, base_mass: float = DEFAULT_BASE_MASS, amplitude: float = 0.3,
                mass_scale: float = 1.1, q0: Any = None, t_final: float = 10.0, dt: float = 1e-3,
                seed: int = 0, robot: SpaceRobot | None = None) -> Scenario:
    r"""An ``example-robot-data`` arm on a free-floating base tracking smooth sums of sines.

    Per joint, :math:`q_{d,i}(t) = q_{0,i} + \sum_{k=1}^{2} a_{ik}(1 - \cos\omega_{ik} t)` with
    :math:`a_{ik} = amplitude / 4` (so :math:`0 \le q_d - q_0 \le amplitude`) and seeded
    frequencies in [0.5, 1.5] rad/s: it starts at the initial state, :math:`q_d(0) = q_0`,
    :math:`\dot q_d(0) = 0`. No disturbance. Nominal model: :func:`perturbed_copy` of the true
    robot (arm masses and inertias x ``mass_scale``).

    Gains: the paper's :math:`\Lambda, \varepsilon_M, \eta, \gamma_1, \gamma_2`; :math:`K_p, K_d`
    per joint, the paper's values scaled by :math:`\mu_i = M^*_{nom,ii}(q_0) / \bar m` with
    :math:`\bar m = 2` kg m^2 (about the paper robot's mean diagonal inertia), because the paper's
    :math:`K_d = 15` N m s/rad is unstable at 1 kHz on a 0.005 kg m^2 wrist
    (:math:`K_d\,dt/\lambda_{min}(M^*) = 3 > 2`).

    ``robot``: an arm already on its base (e.g. one built in Python) instead of ``example-robot-data``'s
    ``name`` (then ``name`` only labels the scenario and ``base_mass`` is not used).
    """
    if robot is None:
        robot = SpaceRobot.from_example_robot(name, base_mass=base_mass)
    n = robot.n
    if q0 is None:
        q0 = np.array(PANDA_Q0) if name == "panda" and n == len(PANDA_Q0) else np.zeros(n)
    q0 = np.asarray(q0, dtype=float)
    rng = np.random.default_rng(seed)
    freqs = rng.uniform(0.5, 1.5, size=(n, 2))
    amps = np.full((n, 2), amplitude / 4.0)
    half_pi = 0.5 * np.pi
    # a (1 - cos w t) = a + a sin(w t - pi/2)
    trajectory = SumOfSines(amps, freqs, phases=np.full((n, 2), -half_pi), offset=q0 + amps.sum(axis=1))
    nominal = perturbed_copy(robot, mass_scale=mass_scale)
    mu = np.diag(nominal.generalized_inertia(q0)) / 2.0
    gains: dict[str, Any] = dict(PAPER_GAINS)
    gains["Kp"] = PAPER_GAINS["Kp"] * mu
    gains["Kd"] = PAPER_GAINS["Kd"] * mu
    return Scenario(robot=robot, nominal=nominal, trajectory=trajectory, disturbance=None, t_final=t_final,
                    dt=dt, q0=q0, dq0=np.zeros(n), gains=gains, name=f"{name}_on_base")
