r"""Adaptation laws of the adaptive states: the weights (18), :math:`\hat\lambda` (10) and :math:`\omega` (11).

Each law is a small frozen object whose :meth:`step` maps the state at :math:`t_k` to the state at
:math:`t_k + dt` (explicit Euler on the right-hand side at :math:`t_k`; the exact flow for
:math:`\omega`). None is indexed by time or by position along a path: the right-hand sides depend
only on the regressor :math:`\varphi`, the sliding variable :math:`s` and the state itself. The math
works on arrays (a leading batch axis on ``phi``, ``s`` and ``theta`` broadcasts through the weight
law's rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import ConfigurationError
from .batching import is_scalar, norm, per_run
from .compiled_network import CompiledKronecker
from .regressors import KroneckerFeatures

THETA_MODIFICATIONS = ("none", "sigma", "e")


def batched_weights(theta: np.ndarray, runs: int) -> np.ndarray:
    """``runs`` copies of the weights ``theta`` ``(F, n)`` as ``(runs, F, n)``, stored with ``F`` innermost in memory.

    The weight law's products broadcast over the joints (``n``, a few) and run along the features (``F``,
    hundreds): with ``F`` innermost NumPy's loops are long and contiguous (4x faster than with ``n``).
    """
    return np.ascontiguousarray(np.broadcast_to(theta.T, (runs, *theta.T.shape))).swapaxes(-1, -2)


@dataclass(frozen=True)
class WeightLaw:
    r""":math:`\dot{\hat\theta} = \frac{\eta}{\max(1, \nu_n\lVert\varphi\rVert_F^2/p)}\varphi s^\top - \mu(\hat\theta)`
    (``p`` rows of features: :math:`\lVert\varphi\rVert_F^2 / p` is the mean squared norm of a row), then the
    radial projection :math:`\Pi` onto the Frobenius ball :math:`\lVert\hat\theta\rVert_F \le \theta_{max}`.

    Attributes:
        eta: :math:`\eta` [N m/(rad/s)/s per unit feature]: a number, or ``(n,)`` one per joint (column ``i`` of
            :math:`\hat\theta` learns at :math:`\eta_i`: the inertia-aware scaling, ``docs/control-law.md``).
        modification: ``"none"``; ``"sigma"``: :math:`\mu = \sigma\hat\theta`; ``"e"``:
            :math:`\mu = \eta\nu\lVert s\rVert\hat\theta` (``gain`` is :math:`\sigma` [1/s] or :math:`\nu` [s/rad]).
        gain: see ``modification``.
        theta_max: the projection radius (``inf``: none).
        normalization: :math:`\nu_n \ge 0` (``0``: the paper's gradient), a number or ``(n,)`` one per joint
            (column ``i`` divided by :math:`\max(1, \nu_{n,i}\lVert\varphi\rVert_F^2/p)`). The adaptation loop
            (:math:`\hat f` integrating :math:`s` through the plant's inertia :math:`m`) has the natural frequency
            :math:`\omega_a = (\eta\lVert\varphi\rVert^2/m)^{1/2}`; a sampled loop needs :math:`\omega_a dt`
            well below 1. The normalization caps :math:`\eta\lVert\varphi\rVert_F^2/p` at :math:`\eta/\nu_n`
            (with :math:`\eta = r\,m` and :math:`\nu_n = r\,dt^2/c^2`: :math:`\omega_a dt \le c`) and leaves
            smaller features alone. It depends on the features only, never on the size of the error. Per joint
            (coupled joints, ``docs/control-law.md`` "Inertia-aware scaling"): :math:`\nu_{n,i} = r\,\beta_i
            dt^2/c^2` with :math:`\mathrm{diag}(\beta) \succeq D^{1/2}M^{-1}D^{1/2}` holds the coupled loop at
            :math:`c`.
    """

    eta: Any
    modification: str = "none"
    gain: float = 0.0
    theta_max: float = math.inf
    normalization: Any = 0.0
    _nu_max: float = field(init=False, repr=False, compare=False)
    _nu_min: float = field(init=False, repr=False, compare=False)
    _eta_over_nu: np.ndarray | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.modification not in THETA_MODIFICATIONS:
            raise ConfigurationError(f"theta_modification must be one of {THETA_MODIFICATIONS}, "
                                     f"got {self.modification!r}")
        if (np.any(np.asarray(self.eta) < 0) or self.gain < 0 or not self.theta_max > 0
                or np.any(np.asarray(self.normalization) < 0)):
            raise ConfigurationError("weight law: eta, gain, normalization must be >= 0 and theta_max > 0")
        # per joint: eta_i / max(1, nu_i P) = min(eta_i, (eta_i / nu_i) / P); no joint is normalized while
        # max(nu) P <= 1 and every one while min(nu) P > 1 (scalar tests: one array operation at most, as one nu)
        nu = np.asarray(self.normalization, dtype=float)
        object.__setattr__(self, "_nu_max", float(nu.max()) if nu.size else 0.0)
        object.__setattr__(self, "_nu_min", float(nu.min()) if nu.size else 0.0)
        object.__setattr__(self, "_eta_over_nu", None if nu.ndim == 0 else np.divide(
            np.broadcast_to(np.asarray(self.eta, dtype=float), nu.shape), nu, out=np.full(nu.shape, np.inf),
            where=nu > 0))

    def normalized_eta(self, power: Any) -> Any:
        r""":math:`\eta / \max(1, \nu_n P)` for the mean squared row norm :math:`P = \lVert\varphi\rVert_F^2/p`: a
        number (the law's :math:`\eta`: a number or ``(n,)``), or ``(B,)`` per run (then ``(B, 1)`` for a number
        :math:`\eta` and :math:`\nu_n`, else ``(B, n)``)."""
        if self._eta_over_nu is None:  # one nu for every joint
            if is_scalar(power):
                return self.eta / max(1.0, self.normalization * power)
            divisor = np.maximum(1.0, self.normalization * power)  # (B,)
            return per_run(self.eta / divisor, 1) if np.ndim(self.eta) == 0 else self.eta / divisor[..., None]
        if is_scalar(power):
            if self._nu_min * power > 1.0:
                return self._eta_over_nu / power
            return self.eta if self._nu_max * power <= 1.0 else np.minimum(self.eta, self._eta_over_nu / power)
        return self.eta / np.maximum(1.0, np.multiply.outer(power, self.normalization))  # (B, n)

    def rate(self, theta: np.ndarray, phi: Any, s: np.ndarray) -> np.ndarray:
        r""":math:`\dot{\hat\theta}` ``(F, n)`` for ``theta`` ``(F, n)``, features ``phi`` ``(p, F)`` (``p = 1``:
        one network shared by the joints; ``p = n``: column ``i`` uses ``phi[i]``; or
        :class:`~ffsr_pin.control.regressors.KroneckerFeatures`) and ``s`` ``(n,)``; a batch of runs adds a
        leading axis ``B`` to all three."""
        if isinstance(phi, KroneckerFeatures):
            phi = phi.dense()
        eta: Any = self.eta  # a number or (n,)
        if self._nu_max:
            if phi.ndim == 2:
                eta = self.normalized_eta(float(np.vdot(phi, phi)) / phi.shape[0])
            else:
                eta = self.normalized_eta(np.einsum("...pf,...pf->...", phi, phi) / phi.shape[-2])
        # shared: outer(phi, s); per joint: column i = phi_i s_i. The gain scales the short s, not the (F, n) product.
        if phi.ndim == 2:  # computed as (n, F) and transposed: F innermost, loops F long (n long: 5-10x slower)
            rate = ((eta * s)[:, None] * phi).T
        else:  # a batch: the product laid out with F innermost in memory, as theta (see batched_weights)
            phi_t = np.swapaxes(phi, -1, -2)
            rate = np.multiply(phi_t, (eta * s)[..., None, :],
                               out=np.empty((*theta.shape[:-2], theta.shape[-1], theta.shape[-2])).swapaxes(-1, -2))
        if self.modification == "sigma":
            rate -= self.gain * theta
        elif self.modification == "e":
            rate -= self.eta * self.gain * per_run(norm(s), 2) * theta
        return rate

    def project(self, theta: np.ndarray) -> tuple[np.ndarray, Any]:
        """``(theta, norm)``: ``theta`` scaled onto the ball if outside, and its Frobenius norm (per run)."""
        if theta.ndim == 2:
            flat = theta.T if theta.T.flags.c_contiguous else theta  # vdot of a non-C-ordered array copies it
            return self.onto_ball(theta, math.sqrt(float(np.vdot(flat, flat))))
        size = np.sqrt(np.einsum("...fn,...fn->...", theta, theta))
        if self.theta_max < math.inf:
            factor = np.minimum(1.0, self.theta_max / np.maximum(size, 1e-300))
            theta = theta * per_run(factor, 2)
            size = np.minimum(size, self.theta_max)
        return theta, size

    def onto_ball(self, theta: np.ndarray, size: float) -> tuple[np.ndarray, float]:
        """:meth:`project` of one run's ``theta`` ``(F, n)`` whose Frobenius norm ``size`` is known."""
        if size > self.theta_max:
            return theta * (self.theta_max / size), self.theta_max
        return theta, size

    def step(self, theta: np.ndarray, phi: Any, s: np.ndarray, dt: float) -> tuple[np.ndarray, Any]:
        """``(theta_next, its norm)`` after one period ``dt`` [s].

        With :class:`~ffsr_pin.control.regressors.KroneckerFeatures` or
        :class:`~ffsr_pin.control.compiled_network.CompiledKronecker` (one run) ``theta`` is updated IN PLACE when
        ``theta.T`` is C-contiguous (the law's layout; else a copy in that layout is), by :meth:`step_kronecker`.
        """
        if isinstance(phi, (KroneckerFeatures, CompiledKronecker)):
            return self.step_kronecker(theta, phi, s, dt)
        step = self.rate(theta, phi, s)  # a new array: theta + dt * rate formed in it, one pass fewer
        step *= dt
        step += theta
        return self.project(step)

    def step_kronecker(self, theta: np.ndarray, phi: KroneckerFeatures | CompiledKronecker, s: np.ndarray,
                       dt: float) -> tuple[np.ndarray, Any]:
        r""":meth:`step` of one run with features :math:`\varphi = \psi\otimes u`, never forming :math:`\varphi`
        nor the ``(F, n)`` rate: the modification as a scaling of :math:`\hat\theta` (sigma: :math:`1 - dt\,\sigma`;
        e: column :math:`i` by :math:`1 - dt\,\eta_i\nu\lVert s\rVert`), then :math:`\hat\theta \mathrel{+}=
        \varphi\,(dt\,\eta' s)^\top` as one rank-one update of its blocks (``KroneckerFeatures.add_outer``), with
        :math:`\eta' = \eta / \max(1, \nu_n\lVert\psi\rVert^2\lVert u\rVert^2)`; the projection as in
        :meth:`project` (the compiled features sum the norm in the update's pass; for their own weight law they run the
        whole step, :meth:`~ffsr_pin.control.compiled_network.CompiledKronecker.step`). ``theta`` ``(F, n)`` is
        updated in place when ``theta.T`` is C-contiguous."""
        flags = theta.flags  # (F, n) with theta.T C-contiguous: theta Fortran-ordered
        if not (flags.f_contiguous and flags.writeable):
            theta = theta.T.copy(order="C").T  # the layout the rank-one update runs in, writeable (a copy)
        if isinstance(phi, CompiledKronecker) and phi.weight_law is self:
            return theta, phi.step(theta, s, dt)  # all of the below in one C++ call, operation by operation
        eta: Any = self.eta
        if self._nu_max:  # inline of normalized_eta for one run (the per-period path): p = 1, one row of features
            power = phi.squared_norm()
            if self._eta_over_nu is None:
                eta = eta / max(1.0, self.normalization * power)
            elif self._nu_min * power > 1.0:  # every joint normalized (the Panda: 97-99 % of its periods)
                eta = self._eta_over_nu / power
            elif self._nu_max * power > 1.0:
                eta = np.minimum(eta, self._eta_over_nu / power)
        if self.modification == "sigma":
            theta *= 1.0 - dt * self.gain
        elif self.modification == "e":
            theta *= 1.0 - dt * self.eta * self.gain * math.sqrt(float(s @ s))
        a = (dt * eta) * s
        if isinstance(phi, CompiledKronecker):
            return self.onto_ball(theta, math.sqrt(phi.add_outer(theta, a)))
        phi.add_outer(theta, a)
        return self.project(theta)


@dataclass(frozen=True)
class LambdaLaw:
    r""":math:`\dot{\hat\lambda} = \gamma_1\rho\max(0, \lVert s\rVert - \delta) - \gamma_\ell\hat\lambda`, clipped
    to :math:`[0, \lambda_{max}]` (10) with an optional dead zone :math:`\delta` [rad/s] and leakage
    :math:`\gamma_\ell` [1/s]."""

    gamma1: float
    dead_zone: float = 0.0
    leakage: float = 0.0
    lambda_max: float = math.inf

    def step(self, lambda_hat: Any, rho_: Any, s: np.ndarray, dt: float, grow: Any = True) -> Any:
        r""":math:`\hat\lambda` after one period ``dt`` [s]; ``grow=False`` keeps only the leakage (per run for a
        batch: ``lambda_hat``, ``rho_``, ``grow`` ``(B,)``, ``s`` ``(B, n)``)."""
        rate = -self.leakage * lambda_hat
        if is_scalar(lambda_hat):
            if grow:
                rate += self.gamma1 * rho_ * max(0.0, math.sqrt(float(s @ s)) - self.dead_zone)
            return min(self.lambda_max, max(0.0, lambda_hat + dt * rate))
        growth = self.gamma1 * rho_ * np.maximum(0.0, norm(s) - self.dead_zone)
        rate = rate + np.where(grow, growth, 0.0)
        return np.minimum(self.lambda_max, np.maximum(0.0, lambda_hat + dt * rate))


@dataclass(frozen=True)
class OmegaLaw:
    r""":math:`\dot\omega = -\gamma_2\omega` (11), exact over a period, floored at :math:`\omega_{min}`."""

    gamma2: float
    omega_min: float = 0.0

    def step(self, omega: float, dt: float) -> float:
        """:math:`\\omega` after one period ``dt`` [s]."""
        return max(self.omega_min, omega * math.exp(-self.gamma2 * dt))
