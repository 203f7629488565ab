r"""The adaptive law's presets: what each sets, and the factory that builds them for a scenario.

Presets registered in :data:`ffsr_pin.control.registry.CONTROLLERS` (the law itself is
:class:`~ffsr_pin.control.adaptive_law.AdaptiveNNRobustController`, eqs. (8)-(18), re-exported here):

* ``"paper"`` -- the literal reading with the paper's gains (no safeguard).
* ``"robust"`` -- the recommended design (see :func:`robust_options`). It USES the nominal model
  (feedforward and an inertia bound).
* ``"model_free"`` -- ``robust`` without any model (see :func:`model_free_options`): no feedforward,
  the network learns all of :math:`f`; one stated number, a lower bound of :math:`M^*`'s eigenvalues
  (``inertia_min``).
* ``"nn_nominal"`` -- the paper's law and gains plus the nominal feedforward, the network
  learning the residual (see :func:`nn_nominal_options`).

``docs/controllers.md`` reports what each does on the paper scenario.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..exceptions import ConfigurationError
from ..model.robot import SpaceRobot
from ..trajectories import Trajectory
from .adaptive_law import ADAPTIVE_NN_PARAMETERS as ADAPTIVE_NN_PARAMETERS
from .adaptive_law import NN_INPUTS as NN_INPUTS
from .adaptive_law import AdaptiveNNRobustController as AdaptiveNNRobustController
from .base import Controller, gain
from .parameters import PAPER_GAINS, FromScenario, Parameter
from .registry import register_controller
from .robust_terms import sampled_gain_bound

_POSITIVE: dict[str, Any] = {"low": 0.0, "strict": True}


#: The presets' robust-gain cap is at most this x each joint's K_d (issue 11's 49 / 15 on the paper robot).
ROBUST_TO_DAMPING = 3.3

#: ``model_free``'s stated per-joint bound for the paper robot [kg m^2] (the paper scenario states it:
#: :func:`~ffsr_pin.scenario.presets.paper_two_link`): lower bounds of its joints' inertias (7.2 and 0.86 kg m^2
#: with the other joint free along the paper path), so that the heavy joint learns at 3x the light one's gain
#: instead of the same gain. Joint 1's is not its free inertia: the light joint's adaptation loop and the sensor
#: noise bound it (``docs/control-law.md``, "model_free: what limits its tracking").
PAPER_INERTIA_BOUND = (1.5, 0.5)


# ------------------------------------------------------------------- presets
def paper_options() -> dict[str, Any]:
    """The literal reading: shared input ``[q, dq, dq_r, ddq_r]``, 64 nodes with centres, widths
    and initial weights random in (0, 0.01), raw units, no safeguard, ``lambda0 = 0``, ``omega0 = 1``."""
    return {"nn_input": "shared", "centres": "random", "nodes": 64, "width": None, "normalize": False,
            "initial_weights": "random", "random_range": (0.0, 0.01)}


def _generalizing_options() -> dict[str, Any]:
    """What ``robust`` and ``model_free`` share (see :func:`robust_options`)."""
    return {
        "nn_input": "structured", "nodes": 64, "structure_points": 5, "structure_margin": 0.3, "width_factor": 1.5,
        "initial_weights": "zero", "eta": None, "learning_rate": 2000.0,
        "weight_normalization": None, "adaptation_step": 0.2,
        "lambda0": 30.0, "lambda_dead_zone": 0.05, "omega0": 0.1,
        "robust_gain_rate": 60.0, "blend_time": 1.5, "recovery_time": 0.25,
    }


def robust_options() -> dict[str, Any]:
    r"""The recommended design; every change from the paper is justified in docs/controllers.md.

    Kept from the paper: :math:`\Lambda, K_p, K_d, \varepsilon_M, \gamma_1, \gamma_2` (from the
    scenario's gains). Changed or added:

    * the nominal feedforward :math:`M^*_{nom}\ddot q_r + C^*_{nom}\dot q_r` (``nominal`` set by the factory);
    * the network structured like the dynamics, on the ACTUAL state
      (:class:`~ffsr_pin.control.regressors.StructuredRegressor`: RBFs of :math:`q` on a 5-per-joint
      grid, at most 64 centres, over the range of :math:`q_d` widened by 0.3 rad, times
      :math:`[\ddot q_r, \dot q\otimes\dot q_r, 1]`), zero initial weights;
    * learning never gated or bounded by the error: :math:`\eta_i = 2000\,d_i` per joint with :math:`d_i` the
      inertia joint :math:`i` shows along the path (:func:`_inertia_bounds`: a rate of 2000 1/s per unit feature on
      every joint, whatever the robot), normalized only where the features are large, per joint:
      ``weight_normalization`` :math:`\nu_i = r\,\beta_i\,dt^2/c^2` (:func:`_normalization_metric`: column
      :math:`i` of the loop's matrix :math:`M^{*-1}D`) with ``adaptation_step`` :math:`c = 0.2`, so the sampled
      adaptation loop's frequency times dt stays below 0.2 at EVERY control rate (0.05 at 1 kHz, 1.25 at 200 Hz;
      on the paper robot at 1 kHz it acts on joint 1 in 81 % of the periods, on joint 2 in 8 %; on the Panda's 57
      slots per node in nearly all, see :class:`~ffsr_pin.control.adaptation.WeightLaw`);
    * the robust term with :math:`\hat\lambda(0) = 30` N m, a 0.05 rad/s dead zone, :math:`\omega(0) = 0.1`
      and its small-``s`` gain capped per joint at :math:`\min(60\,d_i, 3.3\,K_{d,ii})` [N m s/rad] (50 and 45
      N m s/rad on the paper robot; never beyond the sampled-data bound, ``docs/control-law.md`` "Inertia-aware
      scaling"): the margin comes from the learned model, not from gain;
    * the PD gains kept within the sampled-data condition (``feedback_gain_fraction``, see
      :func:`_sampled_feedback_gains`; the paper's robot is untouched);
    * a transient shaper (:class:`~ffsr_pin.control.shaping.QuinticBlend` over 1.5 s): the law tracks a
      reference steered from the initial state onto the desired path.
    * under torque limits, the reference hedge (:class:`~ffsr_pin.control.shaping.RecoveryBlend` over 0.25 s):
      after a clipped period the reference restarts at the measured state and rejoins the path, so the lag the
      actuator left is removed in 0.25 s instead of decaying at :math:`\Lambda`;
    * under torque limits, no adaptation at all in a period clipped on any joint and in the first one after
      (``windup_rule = "any"``): with the nominal model carrying :math:`f`, what the joints meet while one is
      clipped is the actuator's deficit, not the residual the network learns. ``model_free`` keeps ``"pushing"``
      (per joint): its network IS its model, and frozen whenever a joint clips it never learns one (on the
      paper robot at 0.9x, max abs(e) 34 -> 914 mrad).
    """
    return {**_generalizing_options(), "feedback_gain_fraction": 0.5, "use_nominal": True, "windup_rule": "any"}


def model_free_options() -> dict[str, Any]:
    r"""``robust`` without any model: no feedforward, the network learns all of :math:`f`. The inertia bound
    that sets :math:`\eta` and the robust-gain cap is a stated number, ``inertia_min`` = 0.5 kg m^2 (a rough
    lower bound for the paper robot, whose :math:`M^*` has eigenvalues from about 0.8 kg m^2): give the
    robot's own for another robot, a number or one per joint (the paper scenario states
    :data:`PAPER_INERTIA_BOUND` per joint, so that its heavy joint learns at 3x the light one's gain). The
    learning rate is 4000 1/s (``robust``: 2000): the network learns all of :math:`f`, not a residual. Not more
    (a scalar bound): under sensor noise (1e-4 rad, 1e-3 rad/s) the torque's total variation is 2.5x the required
    torque's at 4000, 2.9x at 5000 and 8.3x at 6000 (the sampled adaptation loop amplifies the noise near its
    limit; 12000 chatters without noise); ``adaptation_step`` 0.35."""
    return {**_generalizing_options(), "inertia_min": 0.5, "learning_rate": 4000.0, "adaptation_step": 0.35,
            "use_nominal": False}


def nn_nominal_options() -> dict[str, Any]:
    r"""The paper's law and gains (no safeguard, :math:`\omega` decays, :math:`\hat\lambda` free) with the
    nominal feedforward and a network on desired states (64 centres along the path, zero initial
    weights) learning the residual: what the nominal model alone adds to the literal law."""
    return {"nn_input": "desired", "centres": "trajectory", "nodes": 64, "width": None, "width_factor": 2.0,
            "bias": False, "normalize": True, "initial_weights": "zero", "use_nominal": True}


def _path_inertias(robot: SpaceRobot, trajectory: Trajectory, horizon: float) -> list[np.ndarray]:
    """:math:`M^*(q_d(t))` ``(n, n)`` at 41 samples of the desired path over ``[0, horizon]``."""
    return [robot.generalized_inertia(trajectory.sample(float(t)).q) for t in np.linspace(0.0, horizon, 41)]


def _sampled_feedback_gains(robot: SpaceRobot, trajectory: Trajectory, horizon: float, Kp: np.ndarray,
                            Kd: np.ndarray, fraction: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    r"""``(Kp, Kd)`` scaled down where the control period cannot hold them: :math:`dt\,\lambda_{max}(M^{*-1}K_d)
    \le` ``fraction`` along the desired path (the damping part of the sampled-data condition of
    :func:`~ffsr_pin.control.robust_terms.sampled_gain_bound`).

    Joint :math:`i` is first scaled by :math:`\mu_i = \min(1, \text{fraction}\,\min_t M^*_{ii} / (dt\,K_{d,ii}))`
    (:math:`K_p` and :math:`K_d` alike, so the PD's corner frequency :math:`K_p/K_d` is kept), then all joints
    by one factor if the coupled bound still fails. Gains inside the bound are returned unchanged (the
    paper's robot: :math:`dt\,\lambda_{max}(M^{*-1}K_d) \approx 0.02`).
    """
    from scipy.linalg import eigh

    inertias = _path_inertias(robot, trajectory, horizon)
    m_diag = np.min([np.diag(M) for M in inertias], axis=0)
    mu = np.minimum(1.0, fraction * m_diag / (dt * np.maximum(np.diag(Kd), 1e-300)))
    scale = np.sqrt(np.outer(mu, mu))  # symmetric scaling keeps a SPD gain SPD
    Kp, Kd = Kp * scale, Kd * scale
    rate = max(float(eigh(Kd, M, eigvals_only=True)[-1]) for M in inertias) * dt
    if rate > fraction:
        Kp, Kd = Kp * (fraction / rate), Kd * (fraction / rate)
    return Kp, Kd


def _normalization_metric(d: np.ndarray, inertias: list[np.ndarray]) -> np.ndarray:
    r""":math:`\beta` ``(n,)`` [-] with :math:`\mathrm{diag}(\beta) \succeq G(t) = D^{1/2}M^{*-1}(q_d(t))D^{1/2}`
    at every sample of ``inertias`` (``docs/control-law.md``, "Inertia-aware scaling"): the largest column sums
    :math:`\gamma_j = \max_t d_j\sum_i\lvert(M^{*-1})_{ij}\rvert` of the adaptation loop's matrix :math:`M^{*-1}D`
    (Gershgorin on its columns: column :math:`j` is what joint :math:`j`'s learned torque does to every joint),
    scaled by :math:`\max_t\lambda_{max}(\Gamma^{-1/2}G\,\Gamma^{-1/2}) \le 1` so the certificate is tight at the
    worst sample."""
    columns = np.max([d * np.abs(np.linalg.inv(M)).sum(axis=0) for M in inertias], axis=0)
    root = np.sqrt(d / columns)
    return columns * max(float(np.linalg.eigvalsh(np.outer(root, root) * np.linalg.inv(M))[-1]) for M in inertias)


def _inertia_bounds(robot: SpaceRobot | None, inertia_min: Any, trajectory: Trajectory, horizon: float,
                    Kd: np.ndarray) -> tuple[Any, float, Any, float]:
    r"""``(d, kappa, beta, kd_rate)``: the joints' inertias :math:`d` [kg m^2] (a number or ``(n,)``), the metric's
    :math:`\kappa = \max\lambda_{max}(M^{*-1}D)`, the weight normalization's per-joint metric :math:`\beta`
    (:func:`_normalization_metric`; a number or ``(n,)``) and :math:`r_{K_d} = \max\lambda_{max}(M^{*-1}K_d)` [1/s]
    (``docs/control-law.md``, "Inertia-aware scaling").

    From the model ``robot`` along the desired path (41 samples over ``[0, horizon]``): :math:`d_i = \min_t
    1/(M^{*-1})_{ii}`, the inertia joint :math:`i` shows with the other joints free (at most :math:`M^*_{ii}`, at
    least :math:`\lambda_{min}(M^*)`), and :math:`\kappa`, :math:`\beta`, :math:`r_{K_d}` their values along the
    path (about 2 on the arms tried, whose :math:`M^*` spans four decades). From a stated ``inertia_min`` (no
    model): :math:`d` as given, :math:`\kappa = \beta = 1` (the statement is the metric) and :math:`r_{K_d} =
    \lambda_{max}(D^{-1/2}K_d D^{-1/2})` (for a number: :math:`\lambda_{max}(K_d)/d`; per joint with a diagonal
    :math:`K_d`: :math:`\max_i K_{d,ii}/d_i`)."""
    from scipy.linalg import eigh

    if inertia_min is not None:
        if np.ndim(inertia_min) == 0:
            return float(inertia_min), 1.0, 1.0, float(np.linalg.eigvalsh(Kd)[-1]) / float(inertia_min)
        d = np.asarray(inertia_min, dtype=float)
        root = 1.0 / np.sqrt(d)
        return d.copy(), 1.0, 1.0, float(np.linalg.eigvalsh(Kd * np.outer(root, root))[-1])
    if robot is None:
        raise ConfigurationError("inertia_min: a model-free preset needs a stated lower bound of M*'s inertias")
    inertias = _path_inertias(robot, trajectory, horizon)
    d = np.min([1.0 / np.diag(np.linalg.inv(M)) for M in inertias], axis=0)
    kappa = max(float(eigh(np.diag(d), M, eigvals_only=True)[-1]) for M in inertias)
    kd_rate = max(float(eigh(Kd, M, eigvals_only=True)[-1]) for M in inertias)
    return d, kappa, _normalization_metric(d, inertias), kd_rate


#: Parameters of the presets' factories beyond the constructor's (see :func:`robust_options`).
_FACTORY_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("use_nominal", "boolean", False, "", "set nominal to scenario.nominal (the nominal feedforward)"),
    Parameter("feedback_gain_fraction", "number", None, "", "scale Kp, Kd down to dt lambda_max(M*_nom^-1 Kd) <= "
              "this along the path (none: keep them)", optional=True, **_POSITIVE),
    Parameter("robust_gain_fraction", "number", None, "", "robust_gain_max from the sampled-data bound with this "
              "fraction (none: no bound)", optional=True, **_POSITIVE),
    Parameter("robust_gain_rate", "number", None, "1/s", "robust_gain_max = this x the joints' inertias, at most "
              "the sampled-data bound (fraction 1); epsilon_M is capped at the same value", optional=True,
              **_POSITIVE),
    Parameter("inertia_min", "number", None, "kg m^2", "a stated bound of M*: a lower bound of its eigenvalues, or "
              "per joint (n,) the joints' inertias (none: from the nominal model along the path, per joint)",
              shapes=((), ("n",)), optional=True, **_POSITIVE),
    Parameter("learning_rate", "number", None, "1/s", "eta = learning_rate x the joints' inertias when eta is none",
              optional=True, **_POSITIVE),
    Parameter("adaptation_step", "number", None, "", "c: weight_normalization = learning_rate beta dt^2 / c^2 "
              "per joint when weight_normalization is none, so the sampled adaptation loop's omega_a dt <= c at any "
              "control rate", optional=True, **_POSITIVE),
)


def preset_parameters(options: dict[str, Any]) -> tuple[Parameter, ...]:
    """The declared parameters of an adaptive preset whose own defaults are ``options``.

    The constructor's parameters (:data:`ADAPTIVE_NN_PARAMETERS`) with the preset's defaults; the
    paper's gains (:data:`~ffsr_pin.control.parameters.PAPER_GAINS`) the preset does not set are
    shared (from ``scenario.gains``); ``trajectory`` and ``horizon`` default to the scenario's
    trajectory and duration; ``robust_gain_max`` defaults to none (derived from
    ``robust_gain_fraction``, else no cap); plus the factory's ``use_nominal``,
    ``feedback_gain_fraction`` and ``robust_gain_fraction``.
    """
    scenario_defaults = {"trajectory": FromScenario("trajectory"), "horizon": FromScenario("t_final"),
                         "torque_limit": FromScenario("controller_torque_limits")}
    declared = []
    for p in ADAPTIVE_NN_PARAMETERS + _FACTORY_PARAMETERS:
        if p.name in options:
            p = replace(p, default=options[p.name], optional=p.optional or options[p.name] is None)
        elif p.name in PAPER_GAINS:
            p = replace(p, default=PAPER_GAINS[p.name], shared=True)
        elif p.name in scenario_defaults:
            p = replace(p, default=scenario_defaults[p.name])
        elif p.name == "robust_gain_max":
            p = replace(p, default=None, optional=True,
                        description=p.description + "; none: from robust_gain_fraction if set, else no cap")
        declared.append(p)
    unknown = set(options) - {p.name for p in declared}
    if unknown:
        raise ValueError(f"preset options {sorted(unknown)} are not declared parameters")
    return tuple(declared)


def _build(scenario: Any, params: dict[str, Any], *, name: str) -> AdaptiveNNRobustController:
    """The controller from the resolved parameters of a preset (:func:`preset_parameters`)."""
    options = dict(params)
    if options.pop("use_nominal") and options["nominal"] is None:
        options["nominal"] = scenario.nominal
    n = scenario.robot.n
    feedback_fraction = options.pop("feedback_gain_fraction")
    inertia_min = options.pop("inertia_min")
    learning_rate = options.pop("learning_rate")
    adaptation_step = options.pop("adaptation_step")
    if options["weight_normalization"] is None and (adaptation_step is None or learning_rate is None):
        raise ConfigurationError("weight_normalization: give it, or adaptation_step with learning_rate")
    model = options["nominal"]
    if feedback_fraction is not None:
        if model is None:
            raise ConfigurationError("feedback_gain_fraction: needs the nominal model (use_nominal = true)")
        options["Kp"], options["Kd"] = _sampled_feedback_gains(
            model, scenario.trajectory, scenario.t_final, gain(options["Kp"], n, "Kp"),
            gain(options["Kd"], n, "Kd"), float(feedback_fraction), scenario.dt)
    fraction = options.pop("robust_gain_fraction")
    robust_rate = options.pop("robust_gain_rate")
    needs_bounds = (options["eta"] is None and learning_rate is not None) or robust_rate is not None or (
        options["robust_gain_max"] is None and fraction is not None)
    kappa, beta = 1.0, 1.0
    if needs_bounds:
        # Per joint, in the metric of the joints' inertias d (docs/control-law.md, "Inertia-aware scaling"): from the
        # NOMINAL model the controller uses along the path, or from the stated bound (model-free).
        d, kappa, beta, kd_rate = _inertia_bounds(model, inertia_min, scenario.trajectory, scenario.t_final,
                                                  gain(options["Kd"], n, "Kd"))
    if options["weight_normalization"] is None:
        # nu_i = r beta_i dt^2 / c^2 caps omega_a dt at c (WeightLaw): the loop's matrix r |phi|^2 M^-1 D N^-1 has
        # eigenvalues at most c^2 / dt^2 once diag(beta) >= D^1/2 M^-1 D^1/2; per joint, so a light joint weakly
        # coupled to the heavy ones is not slowed to the coupled mode's kappa. One margin at every control rate.
        options["weight_normalization"] = (float(learning_rate) * scenario.dt ** 2 / float(adaptation_step) ** 2
                                           * beta)
    if options["eta"] is None:  # an explicit eta wins over the learning rate
        if learning_rate is None:
            raise ConfigurationError("eta: give eta or learning_rate")
        options["eta"] = float(learning_rate) * d  # every joint learns at the same rate [1/s]
    if options["robust_gain_max"] is None:
        options["robust_gain_max"] = np.inf
        if fraction is not None:  # sampled-data bound, docs/control-law.md (i)
            options["robust_gain_max"] = sampled_gain_bound(d, kd_rate, float(fraction), scenario.dt, kappa)
        if robust_rate is not None:  # a stated bandwidth per joint, never beyond the sampled-data bound, and at most
            # ROBUST_TO_DAMPING x the joint's K_d: the term multiplies the same noisy s as K_d (60 d_i alone is 400
            # N m s/rad on the paper robot's heavy joint: sensor noise then moves the torque 6.6x the required's)
            options["robust_gain_max"] = np.minimum(
                np.minimum(float(robust_rate) * d, sampled_gain_bound(d, kd_rate, 1.0, scenario.dt, kappa)),
                ROBUST_TO_DAMPING * np.diag(gain(options["Kd"], n, "Kd")))
    if robust_rate is not None:
        # The sliding term's small-s gain epsilon_M [N m s/rad] counts against the same bandwidth: on a light
        # joint (Kinova's wrist, lambda_min(M*) ~ 1e-4 kg m^2) epsilon_M = 0.9 alone breaks the 1 kHz loop.
        options["epsilon_M"] = np.minimum(options["epsilon_M"], options["robust_gain_max"])
    return AdaptiveNNRobustController(n, dt=scenario.dt, name=name, **options)


@register_controller("paper", preset_parameters(paper_options()))
def _paper(scenario: Any, **params: Any) -> Controller:
    return _build(scenario, params, name="paper")


@register_controller("robust", preset_parameters(robust_options()))
def _robust(scenario: Any, **params: Any) -> Controller:
    return _build(scenario, params, name="robust")


@register_controller("model_free", preset_parameters(model_free_options()))
def _model_free(scenario: Any, **params: Any) -> Controller:
    return _build(scenario, params, name="model_free")


@register_controller("nn_nominal", preset_parameters(nn_nominal_options()))
def _nn_nominal(scenario: Any, **params: Any) -> Controller:
    return _build(scenario, params, name="nn_nominal")
