r"""The paper's adaptive RBF neural-network robust controller, eqs. (8)-(18), for any ``n``.

With :math:`e = q_d - q`, :math:`s = \dot e + \Lambda e`, :math:`\dot q_r = \dot q_d + \Lambda e`,
:math:`\ddot q_r = \ddot q_d + \Lambda \dot e` (all ``(n,)``):

.. math::

    \tau = \hat f + \tau_{SL} + K_p e + K_d \dot e + \tau_{rc}                \quad (17)

    \hat f = \hat\theta^\top \varphi(x)\ [+\ M^*_{nom}(q)\ddot q_r + C^*_{nom}(q,\dot q)\dot q_r]  \quad (14)

    \tau_{SL} = \varepsilon_M \tanh(s)                                        \quad (16)

    \tau_{rc} = \frac{(\rho\hat\lambda)^2}{\rho\hat\lambda\lVert s\rVert + \omega^2}\, s,
    \quad \rho = \max(1, \lVert e\rVert, \lVert\dot e\rVert)                  \quad (9)

    \dot{\hat\theta} = \eta\, \varphi\, s^\top,\quad \dot{\hat\lambda} = \gamma_1\rho\lVert s\rVert,
    \quad \dot\omega = -\gamma_2\omega                                        \quad (18), (10), (11)

Presets registered in :data:`ffsr_pin.control.registry.CONTROLLERS`:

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

import copy
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np

from ..exceptions import ConfigurationError
from ..model.robot import SpaceRobot
from ..trajectories import Reference, Trajectory
from .adaptation import THETA_MODIFICATIONS, LambdaLaw, OmegaLaw, WeightLaw, batched_weights
from .base import Controller, gain, tracking_errors
from .batching import apply_gain, choose, is_scalar, max_abs, maximum
from .feedforward import ModelFeedforward
from .parameters import GAIN_SHAPES, PAPER_GAINS, REQUIRED, TORQUE_LIMIT, FromScenario, Parameter, check_values
from .rbf import RBFNetwork
from .registry import register_controller
from .regressors import CENTRE_PLACEMENTS, RBFRegressor, StructuredRegressor, network_output
from .robust_terms import RobustTerm, SlidingTerm, rho, sampled_gain_bound
from .shaping import QuinticBlend

#: The network inputs: the paper's three RBF readings (:class:`~ffsr_pin.control.regressors.RBFRegressor`)
#: and the dynamics-structured one (:class:`~ffsr_pin.control.regressors.StructuredRegressor`).
NN_INPUTS = ("per_joint", "shared", "desired", "structured")

_POSITIVE: dict[str, Any] = {"low": 0.0, "strict": True}
_NONNEGATIVE: dict[str, Any] = {"low": 0.0}
_CAP: dict[str, Any] = {"low": 0.0, "strict": True, "finite": False}  # > 0, inf = no cap

#: The parameters of :class:`AdaptiveNNRobustController` (its keyword arguments beyond ``n``, ``dt``,
#: ``name``), checked by the constructor; the presets add theirs (:func:`preset_parameters`).
ADAPTIVE_NN_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("Lambda", "gain", REQUIRED, "1/s", "sliding-surface gain Lambda of s = de + Lambda e",
              shapes=GAIN_SHAPES),
    Parameter("Kp", "gain", REQUIRED, "N m/rad", "proportional gain K_p", shapes=GAIN_SHAPES),
    Parameter("Kd", "gain", REQUIRED, "N m s/rad", "derivative gain K_d", shapes=GAIN_SHAPES),
    Parameter("epsilon_M", "number", REQUIRED, "N m", "gain of the sliding term epsilon_M tanh(s) (16) (per joint: "
              "(n,))", shapes=((), ("n",)), **_NONNEGATIVE),
    Parameter("eta", "number", REQUIRED, "N m/(rad/s)/s", "learning gain of the weights (18), per unit feature (per "
              "joint: (n,))", shapes=((), ("n",)), **_NONNEGATIVE),
    Parameter("gamma1", "number", REQUIRED, "N m/(rad/s)/s", "adaptation gain of lambda-hat (10)", **_NONNEGATIVE),
    Parameter("gamma2", "number", REQUIRED, "1/s", "decay rate of omega (11)", **_NONNEGATIVE),
    Parameter("lambda0", "number", 0.0, "N m", "lambda-hat(0)", **_NONNEGATIVE),
    Parameter("omega0", "number", 1.0, "(N m rad/s)^(1/2)", "omega(0)", **_POSITIVE),
    Parameter("nn_input", "choice", "shared", "", "network input x: per_joint [e_i, de_i, q_di, dq_di, ddq_di] "
              "per joint; shared [q, dq, dq_r, ddq_r]; desired [q_d, dq_d, ddq_d]; structured "
              "psi(q) x [ddq_r, dq x dq_r, 1] "
              "(the dynamics' structure on the actual state)", choices=NN_INPUTS),
    Parameter("centres", "choice", "random", "", "centre placement (random in random_range, grid over [-1, 1], "
              "along the desired path), or explicit centres in scaled units", choices=CENTRE_PLACEMENTS,
              shapes=(("m", "d"), ("p", "m", "d"))),
    Parameter("nodes", "integer", 64, "", "node count m (points per input dimension for grid centres)", low=1),
    Parameter("width", "number", None, "", "RBF width sigma in scaled units; none: random in random_range (random "
              "centres) or width_factor x the nearest-centre distance", optional=True, **_POSITIVE),
    Parameter("width_factor", "number", 2.0, "", "widths = width_factor x nearest-centre distance (see width)",
              **_POSITIVE),
    Parameter("bias", "boolean", False, "", "append a constant node phi = 1"),
    Parameter("normalize", "boolean", False, "", "divide each input by its largest magnitude on the desired path "
              "(or by an explicit positive scale)", shapes=(("d",), ("p", "d")), **_POSITIVE),
    Parameter("error_scale", "number", (0.1, 1.0), "rad, rad/s", "scales of the error inputs (e, de) of per_joint",
              shapes=((2,),), **_POSITIVE),
    Parameter("trajectory", "object", None, "", "the desired trajectory (for path centres and normalization)",
              cls=Trajectory, optional=True),
    Parameter("horizon", "number", 10.0, "s", "time span sampled for path centres and scales", **_POSITIVE),
    Parameter("initial_weights", "choice", "random", "", "initial theta-hat: zero, or uniform in random_range",
              choices=("zero", "random")),
    Parameter("random_range", "number", (0.0, 0.01), "", "(low, high) of random centres, widths and weights",
              shapes=((2,),), increasing=True),
    Parameter("seed", "integer", 0, "", "seed of every random choice", low=0),
    Parameter("theta_modification", "choice", "none", "", "weight-law modification: sigma adds -sigma theta-hat, "
              "e adds -eta nu ||s|| theta-hat", choices=THETA_MODIFICATIONS),
    Parameter("modification_gain", "number", 0.0, "1/s or s/rad", "sigma (sigma-modification) or nu "
              "(e-modification)", **_NONNEGATIVE),
    Parameter("theta_max", "number", np.inf, "N m", "radius of the Frobenius ball theta-hat is projected onto",
              **_CAP),
    Parameter("lambda_leakage", "number", 0.0, "1/s", "leakage gamma_l of lambda-hat", **_NONNEGATIVE),
    Parameter("lambda_max", "number", np.inf, "N m", "cap on lambda-hat", **_CAP),
    Parameter("lambda_dead_zone", "number", 0.0, "rad/s", "dead zone delta of (10): lambda-hat grows only while "
              "||s|| > delta", **_NONNEGATIVE),
    Parameter("omega_min", "number", 0.0, "(N m rad/s)^(1/2)", "floor on omega", **_NONNEGATIVE),
    Parameter("robust_gain_max", "number", np.inf, "N m s/rad", "cap k_max on the small-s robust gain "
              "(rho lambda-hat / omega)^2 (per joint: (n,))", shapes=((), ("n",)), **_CAP),
    Parameter("tau_max", "number", np.inf, "N m", "symmetric saturation of each torque", shapes=((), ("n",)),
              **_CAP),
    replace(TORQUE_LIMIT, default=None),
    Parameter("adaptation_gate", "number", np.inf, "rad/s", "adapt only while max(|s|_inf, |Lambda e|_inf) <= this",
              **_CAP),
    Parameter("gate_lambda", "boolean", False, "", "the gate also freezes lambda-hat"),
    Parameter("gate_on_error", "boolean", True, "", "include |Lambda e|_inf in the gate variable"),
    Parameter("adaptation_error_bound", "number", np.inf, "rad/s", "the adaptation laws use s clipped to this "
              "bound", **_CAP),
    Parameter("nominal", "object", None, "", "a nominal model: adds the feedforward M*_nom ddq_r + C*_nom dq_r",
              cls=SpaceRobot, optional=True),
    Parameter("structure_points", "integer", 5, "", "structured: centres of psi(q) per joint on a grid (if "
              "points^n <= nodes, else nodes random centres in the box)", low=1),
    Parameter("structure_margin", "number", 0.3, "rad", "structured: the box of psi(q) is the range of q_d "
              "widened by this each side", **_NONNEGATIVE),
    Parameter("weight_normalization", "number", 0.0, "", "nu of the normalized weight law eta / (1 + nu "
              "|phi|^2 / p) (0: the paper's gradient)", **_NONNEGATIVE),
    Parameter("blend_time", "number", 0.0, "s", "transient shaper: the law tracks a quintic blend from the "
              "initial state onto the desired path over this time (0: none)", **_NONNEGATIVE),
)


class AdaptiveNNRobustController(Controller):
    r"""Adaptive RBF-network robust control law (17) for ``n`` joints, sampled at period ``dt``.

    Gains (scalar, ``(n,)`` diagonal or ``(n, n)``, as in the paper):

    Args:
        n: number of joints.
        dt: control period [s]; the adaptive states are advanced over one period (below).
        Lambda: :math:`\Lambda` [1/s].
        Kp: :math:`K_p` [N m/rad].
        Kd: :math:`K_d` [N m s/rad].
        epsilon_M: :math:`\varepsilon_M` [N m], gain of :math:`\tau_{SL} = \varepsilon_M\tanh(s)`
            (``s`` in rad/s, so the boundary layer is 1 rad/s).
        eta: :math:`\eta` [N m / (rad/s) / s per unit feature], learning gain of (18).
        gamma1: :math:`\gamma_1` [N m / (rad/s) / s], adaptation gain of :math:`\hat\lambda` (10).
        gamma2: :math:`\gamma_2` [1/s], decay rate of :math:`\omega` (11).
        lambda0: :math:`\hat\lambda(0)` [N m] (default 0).
        omega0: :math:`\omega(0)` [(N m rad/s)^{1/2}] (default 1).

    Network (the paper leaves ``x`` open; ``docs/control-law.md`` reading (e)):

    Args:
        nn_input: the input :math:`x`:
            ``"per_joint"`` -- one network per joint, :math:`x_i = [e_i, \dot e_i, q_{di}, \dot q_{di},
            \ddot q_{di}]` ``(5,)``, :math:`\hat f_i = \hat\theta_{:,i}^\top\varphi(x_i)`,
            :math:`\dot{\hat\theta}_{:,i} = \eta\varphi(x_i)s_i`;
            ``"shared"`` -- one network, :math:`x = [q, \dot q, \dot q_r, \ddot q_r]` ``(4n,)``
            (the arguments of :math:`f` in (7));
            ``"desired"`` -- one network, :math:`x = [q_d, \dot q_d, \ddot q_d]` ``(3n,)``
            (learns :math:`f` along the desired path; the input is known in advance).
        centres: placement of the ``nodes`` centres :math:`c_j`:
            ``"random"`` -- uniform in ``random_range`` (the paper's "(0, 0.01)", seeded);
            ``"grid"`` -- a tensor grid of ``nodes`` points per input dimension over ``[-1, 1]``
            in scaled units (``nodes**d`` centres; refused beyond 20000);
            ``"trajectory"`` -- the network input along the desired path (with zero
            tracking error) at ``nodes`` instants evenly spread over ``[0, horizon]``;
            or an explicit array ``(m, d)`` / ``(p, m, d)`` in scaled units.
        nodes: node count ``m`` (points per dimension for ``"grid"``).
        width: :math:`\sigma_j` in scaled input units: a positive number (all nodes),
            or ``None``: random in ``random_range`` for ``"random"`` centres (the paper),
            else ``width_factor`` times each centre's nearest-neighbour distance.
        width_factor: see ``width``.
        bias: append a constant node :math:`\varphi_{m+1} = 1` (learns a constant offset).
        normalize: divide each input component by a scale before the Gaussian: the
            largest :math:`|x_k|` along the desired path over ``[0, horizon]`` (for the
            error components of ``"per_joint"``: ``error_scale``). Needs ``trajectory``.
            ``False``: raw SI units (the paper). An explicit ``(d,)`` or ``(p, d)`` array is
            also accepted.
        error_scale: ``(e, de)`` scales [rad, rad/s] of the error inputs of ``"per_joint"``.
        trajectory: the desired trajectory (for ``"trajectory"`` centres and normalization).
        horizon: time span [s] sampled for centres and scales.
        initial_weights: ``"zero"`` or ``"random"`` (uniform in ``random_range``, the paper).
        random_range: the ``(low, high)`` range of random centres, widths and weights.
        seed: seed of every random choice (reproducible).

    Safeguards (all off by default, i.e. the literal law):

    Args:
        theta_modification: ``"none"``; ``"sigma"``: :math:`\dot{\hat\theta} = \eta\varphi s^\top -
            \sigma\hat\theta`; ``"e"``: :math:`\dot{\hat\theta} = \eta(\varphi s^\top - \nu\lVert s\rVert
            \hat\theta)`; the gain (:math:`\sigma` [1/s] or :math:`\nu` [s/rad]) is ``modification_gain``.
        theta_max: projection of :math:`\hat\theta` onto the Frobenius ball of this radius after each
            update (``inf``: none).
        lambda_leakage: :math:`\gamma_\ell` [1/s] in :math:`\dot{\hat\lambda} = \gamma_1\rho\lVert s\rVert
            - \gamma_\ell\hat\lambda`.
        lambda_max: cap on :math:`\hat\lambda` [N m].
        lambda_dead_zone: :math:`\delta` [rad/s]: (10) becomes
            :math:`\dot{\hat\lambda} = \gamma_1\rho\max(0, \lVert s\rVert - \delta)`, so that the residual
            :math:`\lVert s\rVert` left by the approximation error does not drive :math:`\hat\lambda` up forever.
        omega_min: floor on :math:`\omega`.
        robust_gain_max: cap :math:`k_{max}` [N m s/rad] on the small-``s`` gain of (9),
            :math:`k = (\rho\hat\lambda)^2/\omega^2`: :math:`\omega^2` is replaced by
            :math:`\max(\omega^2, \omega_{min}^2, (\rho\hat\lambda)^2/k_{max})`. A sampled loop
            needs :math:`(K_d + k)\,dt / \lambda_{min}(M^*) < 2` (docs/control-law.md (i)).
        tau_max: symmetric saturation of each :math:`\tau_i` [N m] (scalar or ``(n,)``).
        torque_limit: the actuator limits :math:`\bar\tau` [N m] (scalar or ``(n,)``; ``None``: none): the command is
            saturated at :math:`\min(\tau_{max}, \bar\tau)`. Under any saturation the adaptation does not
            wind up (conditional integration, ``docs/control-law.md`` "Actuator limits"): with the excess
            :math:`x = \tau_c - \mathrm{sat}(\tau_c)` of the unsaturated command :math:`\tau_c`, column :math:`i` of
            :math:`\hat\theta` is frozen while :math:`s_i x_i > 0` (its update would push joint :math:`i` further
            past its limit), and :math:`\hat\lambda` does not grow while that holds for any joint.
        adaptation_gate: :math:`\hat\theta` (and :math:`\hat\lambda` if ``gate_lambda``) adapt only
            while :math:`z = \max(\lVert s\rVert_\infty, \lVert\Lambda e\rVert_\infty) \le` this value
            [rad/s] (``inf``: always). Including :math:`\Lambda e` keeps the network from learning
            while the state is far from the path even when :math:`s` is small (on the sliding surface).
        gate_on_error: include :math:`\lVert\Lambda e\rVert_\infty` in the gate variable (default ``True``;
            ``False``: :math:`z = \lVert s\rVert_\infty`).
        gate_lambda: whether the gate also freezes :math:`\hat\lambda` (default ``False``).
        adaptation_error_bound: the adaptation laws use :math:`\mathrm{sat}(s)` clipped element-wise
            to this bound [rad/s] instead of ``s`` (``inf``: none).
        nominal: a nominal model; if given, :math:`\hat f` includes the feedforward
            :math:`M^*_{nom}(q)\ddot q_r + C^*_{nom}(q,\dot q)\dot q_r` and the network learns the residual.

    Parts added by issue 11 (off by default):

    Args:
        structure_points, structure_margin: for ``nn_input = "structured"``
            (:class:`~ffsr_pin.control.regressors.StructuredRegressor`): grid points per joint of
            :math:`\psi(q)` (``nodes`` random centres when ``points**n > nodes``) and the margin [rad]
            around the range of :math:`q_d`.
        weight_normalization: :math:`\nu_n` of :class:`~ffsr_pin.control.adaptation.WeightLaw`.
        blend_time: duration [s] of the transient shaper
            (:class:`~ffsr_pin.control.shaping.QuinticBlend`; ``0``: none).

    Discretization over one period :math:`[t_k, t_k + dt)`: the torque uses the states at
    :math:`t_k`; then, with every right-hand side evaluated at :math:`t_k` (explicit Euler),
    :math:`\hat\theta_{k+1} = \Pi(\hat\theta_k + dt\,\dot{\hat\theta}_k)`,
    :math:`\hat\lambda_{k+1} = \min(\lambda_{max}, \max(0, \hat\lambda_k + dt\,\dot{\hat\lambda}_k))`,
    and :math:`\omega_{k+1} = \max(\omega_{min}, \omega_k e^{-\gamma_2 dt})` (the exact flow of (11)).

    Raises:
        ConfigurationError: an argument outside its declaration in :data:`ADAPTIVE_NN_PARAMETERS`
            (type, shape, bounds; the message names it), or an inconsistent combination.

    Attributes (inspectable state, logged through ``log_names``):
        theta: :math:`\hat\theta` ``(F, n)`` with ``F = m (+1)`` features.
        lambda_hat, omega: scalars.
        f_hat: the whole model-based estimate of :math:`f` at the last call ``(n,)`` [N m].
        weight_norm: :math:`\lVert\hat\theta\rVert_F`.
        network: the :class:`~ffsr_pin.control.rbf.RBFNetwork`.
    """

    name = "adaptive_nn"
    log_names: ClassVar[tuple[str, ...]] = ("f_hat", "lambda_hat", "omega", "weight_norm")
    batchable = True

    def __init__(
        self,
        n: int,
        *,
        dt: float,
        Lambda: object,
        Kp: object,
        Kd: object,
        epsilon_M: float,
        eta: float,
        gamma1: float,
        gamma2: float,
        lambda0: float = 0.0,
        omega0: float = 1.0,
        nn_input: str = "shared",
        centres: str | np.ndarray = "random",
        nodes: int = 64,
        width: float | None = None,
        width_factor: float = 2.0,
        bias: bool = False,
        normalize: bool | np.ndarray = False,
        error_scale: tuple[float, float] = (0.1, 1.0),
        trajectory: Trajectory | None = None,
        horizon: float = 10.0,
        initial_weights: str = "random",
        random_range: tuple[float, float] = (0.0, 0.01),
        seed: int = 0,
        theta_modification: str = "none",
        modification_gain: float = 0.0,
        theta_max: float = np.inf,
        lambda_leakage: float = 0.0,
        lambda_max: float = np.inf,
        lambda_dead_zone: float = 0.0,
        omega_min: float = 0.0,
        robust_gain_max: float = np.inf,
        tau_max: float | np.ndarray = np.inf,
        torque_limit: float | np.ndarray | None = None,
        adaptation_gate: float = np.inf,
        gate_lambda: bool = False,
        gate_on_error: bool = True,
        adaptation_error_bound: float = np.inf,
        nominal: SpaceRobot | None = None,
        structure_points: int = 5,
        structure_margin: float = 0.3,
        weight_normalization: float = 0.0,
        blend_time: float = 0.0,
        name: str | None = None,
    ) -> None:
        arguments = dict(locals())  # the keyword arguments, checked against ADAPTIVE_NN_PARAMETERS
        super().__init__(n, dt=dt)
        if dt is None:
            raise ConfigurationError("dt: the adaptive controller needs its control period")
        check_values(ADAPTIVE_NN_PARAMETERS, {p.name: arguments[p.name] for p in ADAPTIVE_NN_PARAMETERS}, n,
                     what="parameter of the adaptive controller")
        self.Lambda = gain(Lambda, n, "Lambda")
        self.Kp = gain(Kp, n, "Kp")
        self.Kd = gain(Kd, n, "Kd")
        tau_cap = np.broadcast_to(np.asarray(tau_max, dtype=float), (n,)).copy()
        if torque_limit is not None:  # the actuator: the law saturates at the smaller of the two
            tau_cap = np.minimum(tau_cap, np.broadcast_to(np.asarray(torque_limit, dtype=float), (n,)))
        self.torque_limit = None if torque_limit is None else np.broadcast_to(
            np.asarray(torque_limit, dtype=float), (n,)).copy()
        if name is not None:
            self.name = name
        # eta, epsilon_M (and robust_gain_max): a number, or one per joint (the inertia-aware scaling)
        self.epsilon_M, self.eta = _number_or_joints(epsilon_M, n), _number_or_joints(eta, n)
        self.gamma1, self.gamma2 = float(gamma1), float(gamma2)
        self.lambda0, self.omega0 = float(lambda0), float(omega0)
        self.nn_input = nn_input
        self.tau_max = tau_cap
        self._tau_min = -tau_cap
        self._saturated = bool(np.isfinite(tau_cap).any())
        self.adaptation_gate, self.gate_lambda = float(adaptation_gate), bool(gate_lambda)
        self.gate_on_error = bool(gate_on_error)
        self.adaptation_error_bound = float(adaptation_error_bound)
        self.initial_weights, self.seed = initial_weights, int(seed)
        self.random_range = (float(random_range[0]), float(random_range[1]))
        # The parts (each its own tested object; see the modules they come from).
        self.nominal = nominal
        self.feedforward = None if nominal is None else ModelFeedforward(nominal, n)
        if nominal is not None:
            self.log_names = (*type(self).log_names, "f_nominal")  # type: ignore[misc]
        self.regressor: RBFRegressor | StructuredRegressor
        if nn_input == "structured":
            if trajectory is None:
                raise ConfigurationError("trajectory: needed for nn_input='structured' (the box of q it covers)")
            self.regressor = StructuredRegressor.for_trajectory(
                n, trajectory, horizon, margin=float(structure_margin), points=int(structure_points),
                max_nodes=int(nodes), width_factor=float(width_factor), seed=int(seed))
        else:
            self.regressor = RBFRegressor(n, nn_input, centres, nodes, width, width_factor, bias, normalize,
                                          error_scale, trajectory, horizon, int(seed), self.random_range)
        self.weight_law = WeightLaw(self.eta, theta_modification, float(modification_gain), float(theta_max),
                                    float(weight_normalization))
        self.lambda_law = LambdaLaw(float(gamma1), float(lambda_dead_zone), float(lambda_leakage), float(lambda_max))
        self.omega_law = OmegaLaw(float(gamma2), float(omega_min))
        self.robust = RobustTerm(_number_or_joints(robust_gain_max, n), float(omega_min))
        self.sliding = SlidingTerm(self.epsilon_M)
        self.shaper = QuinticBlend(float(blend_time))
        self.reset()

    # ------------------------------------------------------------------ parts
    # The safeguards' values, read from the parts that own them (one home each).
    robust_gain_max = property(lambda self: self.robust.gain_max, doc="k_max of the robust term [N m s/rad]")
    omega_min = property(lambda self: self.omega_law.omega_min, doc="floor on omega")
    theta_max = property(lambda self: self.weight_law.theta_max, doc="projection radius of theta-hat")
    theta_modification = property(lambda self: self.weight_law.modification, doc="weight-law modification")
    modification_gain = property(lambda self: self.weight_law.gain, doc="sigma or nu of the modification")
    lambda_max = property(lambda self: self.lambda_law.lambda_max, doc="cap on lambda-hat [N m]")
    lambda_leakage = property(lambda self: self.lambda_law.leakage, doc="leakage of lambda-hat [1/s]")
    lambda_dead_zone = property(lambda self: self.lambda_law.dead_zone, doc="dead zone of (10) [rad/s]")

    @property
    def network(self) -> RBFNetwork:
        """The RBF network of the regressor (for a structured regressor: :math:`\\psi(q)`)."""
        return self.regressor.network

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Initial weights (zero or seeded random), :math:`\\hat\\lambda(0)`, :math:`\\omega(0)`, the shaper
        (for a batch: the same initial state for every run)."""
        F = self.regressor.features
        if self.initial_weights == "random":
            rng = np.random.default_rng([self.seed, 1])
            low, high = self.random_range
            theta = rng.uniform(low, high, size=(F, self.n))
        else:
            theta = np.zeros((F, self.n))
        batch = () if self.batch_size is None else (self.batch_size,)
        # F innermost in memory, for one run as for a batch: the weight law's loops then run along F (WeightLaw.rate)
        self.theta = batched_weights(theta, self.batch_size) if self.batch_size is not None else \
            np.ascontiguousarray(theta.T).T
        self.lambda_hat = np.full(batch, self.lambda0) if batch else self.lambda0
        self.omega = self.omega0  # the same for every run: its law sees no signal
        self.f_hat = np.zeros((*batch, self.n))
        self.f_nominal = np.zeros((*batch, self.n))
        norm = float(np.linalg.norm(theta))
        self.weight_norm = np.full(batch, norm) if batch else norm
        self.shaper.reset()

    def _own_parts(self) -> None:
        self.shaper = copy.copy(self.shaper)  # its offset is per run (fixed at the first call)

    def state(self) -> dict[str, Any]:
        """The adaptive state (copies): ``theta`` ``(F, n)``, ``lambda_hat``, ``omega``."""
        return {"theta": self.theta.copy(), "lambda_hat": self.lambda_hat, "omega": self.omega}

    # ------------------------------------------------------------------ terms
    rho = staticmethod(rho)

    def robust_term(self, s: np.ndarray, rho: float) -> np.ndarray:
        r""":math:`\tau_{rc}` (9) at the current :math:`\hat\lambda, \omega` ``(n,)`` [N m]
        (:class:`~ffsr_pin.control.robust_terms.RobustTerm`)."""
        return self.robust(s, rho, self.lambda_hat, self.omega)

    def sliding_term(self, s: np.ndarray) -> np.ndarray:
        r""":math:`\tau_{SL} = \varepsilon_M \tanh(s)` (16) ``(n,)`` [N m]."""
        return self.sliding(s)

    def network_output(self, phi: np.ndarray) -> np.ndarray:
        r""":math:`\hat\theta^\top\varphi` ``(n,)`` [N m] for features ``phi`` ``(p, F)``."""
        return network_output(phi, self.theta)

    def weight_rate(self, phi: np.ndarray, s: np.ndarray) -> np.ndarray:
        r""":math:`\dot{\hat\theta}` ``(F, n)`` from (18) with the chosen modification (``s`` as used by the law)."""
        return self.weight_law.rate(self.theta, phi, s)

    # ---------------------------------------------------------------- control
    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        # One implementation for one run (q, dq (n,)) and a batch (B, n): see controllers.batching.
        ref = self.shaper(t, q, dq, ref)
        e, de, s, dq_r, ddq_r = tracking_errors(q, dq, ref, self.Lambda)
        phi = self.regressor(q, dq, e, de, dq_r, ddq_r, ref)
        f_hat = self.network_output(phi)
        if self.feedforward is not None:
            self.f_nominal = self.feedforward(q, dq, dq_r, ddq_r)
            f_hat = f_hat + self.f_nominal
        rho_ = rho(e, de)
        tau = (f_hat + self.sliding(s) + apply_gain(self.Kp, e) + apply_gain(self.Kd, de)
               + self.robust(s, rho_, self.lambda_hat, self.omega))
        excess = None
        if self._saturated:  # two ufuncs: np.clip's Python-level wrapper costs several times more
            command = tau
            tau = np.minimum(np.maximum(tau, self._tau_min), self.tau_max)
            excess = command - tau  # what the actuator cannot deliver (0 where unsaturated)
        self.f_hat = f_hat
        z: Any = None  # the gate variable, only when there is a gate
        if self.adaptation_gate != np.inf:
            z = max_abs(s)
            if self.gate_on_error:
                z = maximum(z, max_abs(apply_gain(self.Lambda, e)))
        self._advance(phi, s, z, rho_, excess)
        return tau

    def _advance(self, phi: np.ndarray, s: np.ndarray, z: Any, rho: Any, excess: np.ndarray | None = None) -> None:
        """Advance theta, lambda_hat, omega over one period (explicit Euler; exact flow for omega).

        ``z`` is the gate variable ``max(|s|_inf, |Lambda e|_inf)`` (per run for a batch; ``None``: no gate);
        ``excess`` ``(n,)`` (a batch: ``(B, n)``) the command beyond the saturation (``None``: none), for the
        conditional integration (class docstring, ``torque_limit``)."""
        dt = float(self.dt)  # type: ignore[arg-type]
        open_gate = True if z is None else z <= self.adaptation_gate
        bound = self.adaptation_error_bound
        s_a = s if bound == np.inf else np.minimum(np.maximum(s, -bound), bound)
        s_w, stalled = s_a, None
        if excess is not None:
            # Conditional integration: theta's column i moves f_hat_i by eta |phi|^2 s_i dt, lambda-hat raises the
            # robust term k s along s. Neither integrates while that pushes a saturated joint further out.
            pushing = s_a * excess > 0.0
            s_w = np.where(pushing, 0.0, s_a)
            stalled = pushing.any(axis=-1)
        if is_scalar(open_gate):
            if open_gate:
                self.theta, self.weight_norm = self.weight_law.step(self.theta, phi, s_w, dt)
        else:  # a batch: the closed gates keep their runs' weights
            theta, weight_norm = self.weight_law.step(self.theta, phi, s_w, dt)
            self.theta = choose(open_gate, theta, self.theta)
            self.weight_norm = np.where(open_gate, weight_norm, self.weight_norm)
        grow = (open_gate or not self.gate_lambda) if is_scalar(open_gate) else open_gate | (not self.gate_lambda)
        if stalled is not None:
            grow = (grow and not bool(stalled)) if np.ndim(stalled) == 0 else grow & ~stalled
        self.lambda_hat = self.lambda_law.step(self.lambda_hat, rho, s_a, dt, grow=grow)
        self.omega = self.omega_law.step(self.omega, dt)


#: The presets' robust-gain cap is at most this x each joint's K_d (issue 11's 49 / 15 on the paper robot).
ROBUST_TO_DAMPING = 3.3


def _number_or_joints(value: Any, n: int) -> Any:
    """A float, or ``(n,)`` floats when ``value`` has one entry per joint (entries all equal: their float)."""
    array = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    return float(array[0]) if (array == array[0]).all() else array.copy()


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
        "robust_gain_rate": 60.0, "blend_time": 1.5,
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
      every joint, whatever the robot), normalized only where the features are large:
      ``weight_normalization`` :math:`= r\,\kappa\,dt^2/c^2`
      with ``adaptation_step`` :math:`c = 0.2`, so the sampled adaptation loop's frequency times dt stays
      below 0.2 at EVERY control rate (0.05 at 1 kHz, 1.25 at 200 Hz; on the paper robot at 1 kHz it never
      acts, on the Panda's 57 slots per node it does, see :class:`~ffsr_pin.control.adaptation.WeightLaw`);
    * the robust term with :math:`\hat\lambda(0) = 30` N m, a 0.05 rad/s dead zone, :math:`\omega(0) = 0.1`
      and its small-``s`` gain capped per joint at :math:`\min(60\,d_i, 3.3\,K_{d,ii})` [N m s/rad] (50 and 45
      N m s/rad on the paper robot; never beyond the sampled-data bound, ``docs/control-law.md`` "Inertia-aware
      scaling"): the margin comes from the learned model, not from gain;
    * the PD gains kept within the sampled-data condition (``feedback_gain_fraction``, see
      :func:`_sampled_feedback_gains`; the paper's robot is untouched);
    * a transient shaper (:class:`~ffsr_pin.control.shaping.QuinticBlend` over 1.5 s): the law tracks a
      reference steered from the initial state onto the desired path.
    """
    return {**_generalizing_options(), "feedback_gain_fraction": 0.5, "use_nominal": True}


def model_free_options() -> dict[str, Any]:
    r"""``robust`` without any model: no feedforward, the network learns all of :math:`f`. The inertia bound
    that sets :math:`\eta` and the robust-gain cap is a stated number, ``inertia_min`` = 0.5 kg m^2 (a rough
    lower bound for the paper robot, whose :math:`M^*` has eigenvalues from about 0.8 kg m^2): give the
    robot's own for another robot. The learning rate is 6000 1/s (``robust``: 2000): the network learns all
    of :math:`f`, not a residual (12000 chatters on the paper robot at 1 kHz: the sampled adaptation loop's
    limit); ``adaptation_step`` 0.35 keeps its normalization at 1 kHz where it was tuned (0.049)."""
    return {**_generalizing_options(), "inertia_min": 0.5, "learning_rate": 6000.0, "adaptation_step": 0.35,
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


def _inertia_bounds(robot: SpaceRobot | None, inertia_min: Any, trajectory: Trajectory, horizon: float,
                    Kd: np.ndarray) -> tuple[Any, float, float]:
    r"""``(d, kappa, kd_rate)``: the joints' inertias :math:`d` [kg m^2] (a number or ``(n,)``), the metric's
    :math:`\kappa = \max\lambda_{max}(M^{*-1}D)` and :math:`r_{K_d} = \max\lambda_{max}(M^{*-1}K_d)` [1/s]
    (``docs/control-law.md``, "Inertia-aware scaling").

    From the model ``robot`` along the desired path (41 samples over ``[0, horizon]``): :math:`d_i = \min_t
    1/(M^{*-1})_{ii}`, the inertia joint :math:`i` shows with the other joints free (at most :math:`M^*_{ii}`, at
    least :math:`\lambda_{min}(M^*)`), and :math:`\kappa`, :math:`r_{K_d}` their values along the path (about 2 on
    the arms tried, whose :math:`M^*` spans four decades). From a stated ``inertia_min`` (no model): :math:`d`
    as given, :math:`\kappa = 1` (the statement is the metric) and :math:`r_{K_d} = \lambda_{max}(D^{-1/2}K_d
    D^{-1/2})` (for a number: :math:`\lambda_{max}(K_d)/d`; per joint with a diagonal :math:`K_d`:
    :math:`\max_i K_{d,ii}/d_i`)."""
    from scipy.linalg import eigh

    if inertia_min is not None:
        if np.ndim(inertia_min) == 0:
            return float(inertia_min), 1.0, float(np.linalg.eigvalsh(Kd)[-1]) / float(inertia_min)
        d = np.asarray(inertia_min, dtype=float)
        root = 1.0 / np.sqrt(d)
        return d.copy(), 1.0, float(np.linalg.eigvalsh(Kd * np.outer(root, root))[-1])
    if robot is None:
        raise ConfigurationError("inertia_min: a model-free preset needs a stated lower bound of M*'s inertias")
    inertias = _path_inertias(robot, trajectory, horizon)
    d = np.min([1.0 / np.diag(np.linalg.inv(M)) for M in inertias], axis=0)
    kappa = max(float(eigh(np.diag(d), M, eigvals_only=True)[-1]) for M in inertias)
    kd_rate = max(float(eigh(Kd, M, eigvals_only=True)[-1]) for M in inertias)
    return d, kappa, kd_rate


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
    Parameter("adaptation_step", "number", None, "", "c: weight_normalization = learning_rate dt^2 / c^2 when "
              "weight_normalization is none, so the sampled adaptation loop's omega_a dt <= c at any control "
              "rate", optional=True, **_POSITIVE),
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
    kappa = 1.0
    if needs_bounds:
        # Per joint, in the metric of the joints' inertias d (docs/control-law.md, "Inertia-aware scaling"): from the
        # NOMINAL model the controller uses along the path, or from the stated bound (model-free).
        d, kappa, kd_rate = _inertia_bounds(model, inertia_min, scenario.trajectory, scenario.t_final,
                                            gain(options["Kd"], n, "Kd"))
    if options["weight_normalization"] is None:
        # nu = r kappa dt^2 / c^2 caps omega_a dt at c (WeightLaw; the loop's matrix r |phi|^2 M^-1 D has its largest
        # eigenvalue r |phi|^2 kappa): one sampled-data margin at every control rate.
        options["weight_normalization"] = float(learning_rate) * kappa * scenario.dt ** 2 / float(adaptation_step) ** 2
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
