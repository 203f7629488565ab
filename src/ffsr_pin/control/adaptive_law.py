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

Its presets (``paper``, ``robust``, ``model_free``, ``nn_nominal``) are built and registered in
:mod:`ffsr_pin.control.adaptive_nn`.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import field, make_dataclass, replace
from typing import Any, ClassVar

import numpy as np

from ..exceptions import ConfigurationError
from ..model.robot import SpaceRobot
from ..trajectories import Reference, Trajectory
from .adaptation import THETA_MODIFICATIONS, LambdaLaw, OmegaLaw, WeightLaw, batched_weights
from .base import Controller, gain, tracking_errors
from .batching import apply_gain, choose, is_scalar, max_abs, maximum
from .compiled_network import NETWORK_BACKENDS, compiled_network
from .feedforward import ModelFeedforward
from .parameters import GAIN_SHAPES, REQUIRED, TORQUE_LIMIT, Parameter, ParameterError, check_values
from .rbf import RBFNetwork
from .regressors import CENTRE_PLACEMENTS, RBFRegressor, StructuredRegressor, network_output
from .robust_terms import RobustTerm, SlidingTerm, rho
from .shaping import QuinticBlend, RecoveryBlend

#: The network inputs: the paper's three RBF readings (:class:`~ffsr_pin.control.regressors.RBFRegressor`)
#: and the dynamics-structured one (:class:`~ffsr_pin.control.regressors.StructuredRegressor`).
NN_INPUTS = ("per_joint", "shared", "desired", "structured")
#: The conditional integrations under a saturation (``windup_rule``; ``docs/control-law.md`` "Actuator limits").
WINDUP_RULES = ("pushing", "any")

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
    Parameter("weight_normalization", "number", 0.0, "", "nu of the normalized weight law eta / max(1, nu "
              "|phi|^2 / p) (0: the paper's gradient; per joint: (n,))", shapes=((), ("n",)), **_NONNEGATIVE),
    Parameter("blend_time", "number", 0.0, "s", "transient shaper: the law tracks a quintic blend from the "
              "initial state onto the desired path over this time (0: none)", **_NONNEGATIVE),
    Parameter("network_backend", "choice", "auto", "", "where the structured network of one run is evaluated and "
              "updated: compiled (the kernel, one call each), python (NumPy, the reference), auto (compiled when the "
              "kernel is available, as FFSR_PIN_KERNEL says); the law's network_path says which it took",
              choices=NETWORK_BACKENDS),
    Parameter("recovery_time", "number", 0.0, "s", "reference hedge under torque limits: after clipping the "
              "reference restarts at the measured state and rejoins the path over this time (0: none)",
              **_NONNEGATIVE),
    Parameter("windup_rule", "choice", "pushing", "", "conditional integration under a saturation: pushing "
              "freezes weight column i (and lambda-hat growth) while s_i pushes joint i past its limit; any freezes "
              "every column and lambda-hat in a period clipped on any joint and in the first one after",
              choices=WINDUP_RULES),
)



def _declared_field(parameter: Parameter) -> tuple[str, Any] | tuple[str, Any, Any]:
    """A dataclass field of a declared parameter: no default for a required one, else its declared default."""
    if parameter.default is REQUIRED:
        return (parameter.name, Any)
    return (parameter.name, Any, field(default=parameter.default))


#: The checked parameters of one :class:`AdaptiveNNRobustController`: a frozen dataclass GENERATED from
#: :data:`ADAPTIVE_NN_PARAMETERS` (one keyword-only field per declared parameter, in its order, with its declared
#: default; the required ones have none), so that the declaration is the only list of the law's parameters. Build
#: one with :func:`adaptive_nn_options` (which checks the values); the controller keeps its own as ``options``.
AdaptiveNNOptions: Any = make_dataclass("AdaptiveNNOptions", [_declared_field(p) for p in ADAPTIVE_NN_PARAMETERS],
                                        frozen=True, kw_only=True, eq=False)  # eq: fields hold arrays
AdaptiveNNOptions.__module__ = __name__  # (make_dataclass's module= needs Python 3.12)


def adaptive_nn_options(n: int, values: Mapping[str, Any]) -> Any:
    """The :data:`AdaptiveNNOptions` of a law of ``n`` joints: ``values`` and the declared defaults of the parameters
    not in it, each checked (and normalized: floats, arrays) by its declaration in :data:`ADAPTIVE_NN_PARAMETERS`.

    Raises:
        ParameterError: a name that is not declared (the message lists the declared ones, with a close match), a
            value outside its declaration, or a required parameter missing (the message names each).
    """
    missing = [p.name for p in ADAPTIVE_NN_PARAMETERS if p.default is REQUIRED and p.name not in values]
    if missing:
        raise ParameterError(", ".join(missing), "must be given (required parameters of the adaptive controller)")
    defaults = {p.name: p.default for p in ADAPTIVE_NN_PARAMETERS if p.default is not REQUIRED}
    return AdaptiveNNOptions(**check_values(ADAPTIVE_NN_PARAMETERS, {**defaults, **values}, n,
                                            what="parameter of the adaptive controller"))


def _number_or_joints(value: Any, n: int) -> Any:
    """A float, or ``(n,)`` floats when ``value`` has one entry per joint (entries all equal: their float)."""
    array = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    return float(array[0]) if (array == array[0]).all() else array.copy()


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
            wind up (conditional integration, ``docs/control-law.md`` "Actuator limits", see ``windup_rule``).
        windup_rule: with the excess :math:`x = \tau_c - \mathrm{sat}(\tau_c)` of the unsaturated command
            :math:`\tau_c`: ``"pushing"``, column :math:`i` of :math:`\hat\theta` is frozen while :math:`s_i x_i > 0`
            (its update would push joint :math:`i` further past its limit) and :math:`\hat\lambda` does not grow
            while that holds for any joint; ``"any"``, :math:`\hat\theta` (every column) and the growth of
            :math:`\hat\lambda` are frozen in a period with :math:`x \ne 0` on any joint and in the first period
            after one (through :math:`M^{*-1}` the deficit of one joint moves every joint's :math:`s`; the release
            period's :math:`s` still holds the lag the reference hedge removes next). ``robust``: ``"any"``.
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
        weight_normalization: :math:`\nu_n` of :class:`~ffsr_pin.control.adaptation.WeightLaw` (a number or
            ``(n,)``, one per joint).
        blend_time: duration [s] of the transient shaper
            (:class:`~ffsr_pin.control.shaping.QuinticBlend`; ``0``: none).
        recovery_time: under a saturation (``tau_max`` or ``torque_limit``), duration [s] of the reference hedge
            (:class:`~ffsr_pin.control.shaping.RecoveryBlend`): at the first period without clipping after a
            clipped one the reference restarts at the measured state and rejoins the path over this time
            (``0``: none; without a saturation it never acts).

    Speed (issue 22; the numbers are the same to rounding):

    Args:
        network_backend: where one run's structured network runs: ``"compiled"``
            (:class:`~ffsr_pin.control.compiled_network.CompiledKronecker`: features, output, weight update and its
            norm in two C++ calls), ``"python"`` (NumPy, the reference) or ``"auto"`` (compiled where the kernel
            loads, as ``FFSR_PIN_KERNEL`` says). :attr:`network_path` and :meth:`paths` say which it took (a batch
            of runs and the RBF readings: always Python).

    Discretization over one period :math:`[t_k, t_k + dt)`: the torque uses the states at
    :math:`t_k`; then, with every right-hand side evaluated at :math:`t_k` (explicit Euler),
    :math:`\hat\theta_{k+1} = \Pi(\hat\theta_k + dt\,\dot{\hat\theta}_k)`,
    :math:`\hat\lambda_{k+1} = \min(\lambda_{max}, \max(0, \hat\lambda_k + dt\,\dot{\hat\lambda}_k))`,
    and :math:`\omega_{k+1} = \max(\omega_{min}, \omega_k e^{-\gamma_2 dt})` (the exact flow of (11)).

    The keyword arguments beyond ``n``, ``dt`` and ``name`` are exactly the parameters declared in
    :data:`ADAPTIVE_NN_PARAMETERS` (their defaults are the declared ones); they are checked into an
    :data:`AdaptiveNNOptions`, kept as ``options``.

    Raises:
        ConfigurationError: an argument outside its declaration in :data:`ADAPTIVE_NN_PARAMETERS`
            (an unknown name, type, shape, bounds, a required one missing; the message names it), or an
            inconsistent combination.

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

    def __init__(self, n: int, *, dt: float, name: str | None = None, **parameters: Any) -> None:
        super().__init__(n, dt=dt)
        if dt is None:
            raise ConfigurationError("dt: the adaptive controller needs its control period")
        #: The checked parameters (:data:`AdaptiveNNOptions`), read below and kept for inspection.
        self.options = o = adaptive_nn_options(n, parameters)
        self.Lambda = gain(o.Lambda, n, "Lambda")
        self.Kp = gain(o.Kp, n, "Kp")
        self.Kd = gain(o.Kd, n, "Kd")
        tau_cap = np.broadcast_to(np.asarray(o.tau_max, dtype=float), (n,)).copy()
        if o.torque_limit is not None:  # the actuator: the law saturates at the smaller of the two
            tau_cap = np.minimum(tau_cap, np.broadcast_to(np.asarray(o.torque_limit, dtype=float), (n,)))
        self.torque_limit = None if o.torque_limit is None else np.broadcast_to(
            np.asarray(o.torque_limit, dtype=float), (n,)).copy()
        if name is not None:
            self.name = name
        # eta, epsilon_M (and robust_gain_max): a number, or one per joint (the inertia-aware scaling)
        self.epsilon_M, self.eta = _number_or_joints(o.epsilon_M, n), _number_or_joints(o.eta, n)
        self.gamma1, self.gamma2 = float(o.gamma1), float(o.gamma2)
        self.lambda0, self.omega0 = float(o.lambda0), float(o.omega0)
        self.nn_input = o.nn_input
        self.tau_max = tau_cap
        self._tau_min = -tau_cap
        self._saturated = bool(np.isfinite(tau_cap).any())
        self.adaptation_gate, self.gate_lambda = float(o.adaptation_gate), bool(o.gate_lambda)
        self.gate_on_error = bool(o.gate_on_error)
        self.windup_rule = o.windup_rule
        self.adaptation_error_bound = float(o.adaptation_error_bound)
        self.initial_weights, self.seed = o.initial_weights, int(o.seed)
        self.random_range = (float(o.random_range[0]), float(o.random_range[1]))
        # The parts (each its own tested object; see the modules they come from).
        self.nominal = o.nominal
        self.feedforward = None if o.nominal is None else ModelFeedforward(o.nominal, n)
        if o.nominal is not None:
            self.log_names = (*type(self).log_names, "f_nominal")  # type: ignore[misc]
        self.regressor: RBFRegressor | StructuredRegressor
        if o.nn_input == "structured":
            if o.trajectory is None:
                raise ConfigurationError("trajectory: needed for nn_input='structured' (the box of q it covers)")
            self.regressor = StructuredRegressor.for_trajectory(
                n, o.trajectory, o.horizon, margin=float(o.structure_margin), points=int(o.structure_points),
                max_nodes=int(o.nodes), width_factor=float(o.width_factor), seed=int(o.seed))
        else:
            self.regressor = RBFRegressor(n, o.nn_input, o.centres, o.nodes, o.width, o.width_factor, o.bias,
                                          o.normalize, o.error_scale, o.trajectory, o.horizon, int(o.seed),
                                          self.random_range)
        self.weight_law = WeightLaw(self.eta, o.theta_modification, float(o.modification_gain), float(o.theta_max),
                                    _number_or_joints(o.weight_normalization, n))
        #: The structured network of one run and its weight step in C++ (None: NumPy) and why (``paths()``).
        self.compiled_network, self._network_reason = compiled_network(self.regressor, self.weight_law,
                                                                       o.network_backend)
        self.lambda_law = LambdaLaw(float(o.gamma1), float(o.lambda_dead_zone), float(o.lambda_leakage),
                                    float(o.lambda_max))
        self.omega_law = OmegaLaw(float(o.gamma2), float(o.omega_min))
        self.robust = RobustTerm(_number_or_joints(o.robust_gain_max, n), float(o.omega_min))
        self.sliding = SlidingTerm(self.epsilon_M)
        self.shaper = QuinticBlend(float(o.blend_time))
        # the reference hedge exists only where the command can be clipped (no cost otherwise)
        self.recovery = RecoveryBlend(float(o.recovery_time)) if o.recovery_time > 0 and self._saturated else None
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
    def network_path(self) -> str:
        """Where the network runs: ``"compiled"`` (one run of a structured network with the kernel) or ``"python"``."""
        return "compiled" if self.compiled_network is not None and self.batch_size is None else "python"

    def paths(self) -> dict[str, str]:
        """``{"network": network_path, "network_reason": why}`` (a result's ``meta["controller_paths"]``)."""
        reason = "a batch of runs (the batched law is NumPy's)" if self.batch_size is not None and \
            self.compiled_network is not None else self._network_reason
        return {"network": self.network_path, "network_reason": reason}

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
        if self.recovery is not None:
            self.recovery.reset()
        # clipped in the last period and in the one before (per run): a falling edge restarts the recovery
        self._clipped = self._clipped_before = np.zeros(batch, dtype=bool) if batch else np.False_

    def _own_parts(self) -> None:
        self.shaper = copy.copy(self.shaper)  # its offset is per run (fixed at the first call)
        self.recovery = copy.copy(self.recovery)

    def state(self) -> dict[str, Any]:
        """The adaptive state (copies): ``theta`` ``(F, n)``, ``lambda_hat``, ``omega``, and ``network_path``."""
        return {"theta": self.theta.copy(), "lambda_hat": self.lambda_hat, "omega": self.omega,
                "network_path": self.network_path}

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
        if self.recovery is not None:
            released = self._clipped_before & ~self._clipped  # clipped two periods ago, not in the last one
            if np.any(released):
                self.recovery.restart(t, q, dq, ref, released)
            ref = self.recovery(t, ref)
        e, de, s, dq_r, ddq_r = tracking_errors(q, dq, ref, self.Lambda)
        if q.ndim == 1 and self.compiled_network is not None:
            phi: Any = self.compiled_network  # this period's psi(q) x u, held in C++ until the weight step
            f_hat = phi.evaluate(self.theta, q, dq, dq_r, ddq_r)
        else:
            if q.ndim == 1 and isinstance(self.regressor, StructuredRegressor):
                phi = self.regressor.kronecker(q, dq, dq_r, ddq_r)  # psi(q) x u kept factored (KroneckerFeatures)
            else:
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
            self._clipped_before, self._clipped = self._clipped, (excess != 0.0).any(axis=-1)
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
        s_w, frozen, stalled = s_a, None, None
        if excess is not None and self.windup_rule == "any":
            # No weight and no lambda-hat growth in a period clipped on ANY joint (through the coupling of M* every
            # joint's s then carries the actuator's deficit, not a model error), nor in the first period after one
            # (its s still holds the lag; the reference hedge restarts only next).
            frozen = (excess != 0.0).any(axis=-1) | self._clipped_before
            open_gate = (open_gate and not frozen) if is_scalar(frozen) else open_gate & ~frozen
        elif excess is not None:
            # Column i of theta moves f_hat_i by eta |phi|^2 s_i dt, lambda-hat raises the robust term k s along s:
            # neither integrates while that pushes a saturated joint further out.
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
        held = frozen if frozen is not None else stalled  # lambda-hat does not grow (None: no saturation)
        if held is not None:
            grow = (grow and not held) if is_scalar(held) else grow & ~held
        self.lambda_hat = self.lambda_law.step(self.lambda_hat, rho, s_a, dt, grow=grow)
        self.omega = self.omega_law.step(self.omega, dt)
