r"""The robust terms of the law (17): the bounded sliding term (16) and the robust compensator (9).

:class:`RobustTerm` is eq. (9) with two sampled-data safeguards:

.. math::

    \tau_{rc} = \frac{a^2}{a\lVert s\rVert + w^2}\, s,\qquad a = \rho\hat\lambda,\qquad
    w^2 = \max(\omega^2,\ \omega_{min}^2,\ a^2 / k_{max}).

For large :math:`\lVert s\rVert` it tends to :math:`a\, s/\lVert s\rVert` (magnitude :math:`a` [N m],
the stated bound on what the model leaves); for small :math:`s` it is the linear gain
:math:`a^2/w^2 \le k_{max}` [N m s/rad]. With :math:`k_{max} < \infty` the gain stays finite
however small :math:`\omega` gets, so the sampled loop keeps :math:`(K_d + k)\,dt/\lambda_{min}(M^*) < 2`
(``docs/control-law.md`` (i)). ``k_max = inf`` and ``omega_min = 0`` are the paper's literal term.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ConfigurationError
from .batching import is_scalar, norm, per_run, squared_norm


def rho(e: np.ndarray, de: np.ndarray) -> Any:
    r""":math:`\rho = \max(1, \lVert e\rVert, \lVert\dot e\rVert)` (Euclidean norms), ``e, de`` ``(n,)``
    (a float), or ``(B, n)`` (``(B,)``)."""
    if e.ndim == 1:
        return math.sqrt(max(1.0, float(e @ e), float(de @ de)))  # sqrt of dots: 2 calls, not 2 norms
    return np.sqrt(np.maximum(1.0, np.maximum(squared_norm(e), squared_norm(de))))


@dataclass(frozen=True)
class SlidingTerm:
    r""":math:`\tau_{SL} = \varepsilon_M\tanh(s)` (16), bounded by :math:`\varepsilon_M` [N m] per joint."""

    epsilon_M: float

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """``(n,)`` [N m] for ``s`` ``(n,)`` [rad/s]."""
        return self.epsilon_M * np.tanh(s)


@dataclass(frozen=True)
class RobustTerm:
    r"""Eq. (9) with a floor on :math:`\omega` and a cap :math:`k_{max}` on the small-``s`` gain (module doc).

    Attributes:
        gain_max: :math:`k_{max}` [N m s/rad] (``inf``: no cap): a number, or ``(n,)`` one cap per joint (the
            inertia-aware scaling, ``docs/control-law.md``): then :math:`w_i^2 = \max(\omega^2, \omega_{min}^2,
            a^2/k_{max,i})` and joint ``i``'s small-``s`` gain is at most :math:`k_{max,i}`.
        omega_min: floor on :math:`\omega` [(N m rad/s)^{1/2}].
    """

    gain_max: Any = math.inf
    omega_min: float = 0.0

    def __post_init__(self) -> None:
        if not np.all(np.asarray(self.gain_max) > 0) or self.omega_min < 0:
            raise ConfigurationError(f"robust term: gain_max must be > 0 and omega_min >= 0, got "
                                     f"{self.gain_max!r}, {self.omega_min!r}")
        per_joint = np.ndim(self.gain_max) > 0
        object.__setattr__(self, "_inverse_caps", 1.0 / np.asarray(self.gain_max, dtype=float) if per_joint else None)

    def gain(self, s_norm: Any, a: Any, omega: float) -> Any:
        """The scalar gain :math:`a^2 / (a\\lVert s\\rVert + w^2)` [N m s/rad] (0 when ``a = 0``); per run for
        ``(B,)`` arrays ``s_norm``, ``a``; with per-joint caps one per joint, ``(n,)`` (a batch: ``(B, n)``)."""
        inverse_caps = self._inverse_caps  # type: ignore[attr-defined]
        if inverse_caps is not None:
            floor = max(omega * omega, self.omega_min * self.omega_min)
            if is_scalar(a):
                if a == 0.0:
                    return 0.0
                return (a * a) / (a * s_norm + np.maximum(floor, (a * a) * inverse_caps))
            a2 = (a * a)[..., None]
            with np.errstate(divide="ignore", invalid="ignore"):
                k = a2 / ((a * s_norm)[..., None] + np.maximum(floor, a2 * inverse_caps))
            return np.where(a2 == 0.0, 0.0, k)
        if is_scalar(a):
            if a == 0.0:
                return 0.0
            w2 = max(omega * omega, self.omega_min * self.omega_min, a * a / self.gain_max)
            return a * a / (a * s_norm + w2)
        w2 = np.maximum(max(omega * omega, self.omega_min * self.omega_min), a * a / self.gain_max)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(a == 0.0, 0.0, a * a / (a * s_norm + w2))

    def __call__(self, s: np.ndarray, rho_: Any, lambda_hat: Any, omega: float) -> np.ndarray:
        r""":math:`\tau_{rc}` ``(n,)`` [N m] for ``s`` ``(n,)``, :math:`\rho`, :math:`\hat\lambda` and
        :math:`\omega` (a batch: ``s`` ``(B, n)``, :math:`\rho, \hat\lambda` ``(B,)``)."""
        k = self.gain(norm(s), rho_ * lambda_hat, omega)
        return k * s if self._inverse_caps is not None else per_run(k, 1) * s  # type: ignore[attr-defined]


def sampled_gain_bound(inertia_min: Any, kd_rate: float, fraction: float, dt: float, kappa: float = 1.0) -> Any:
    r"""Cap on the small-``s`` robust gain [N m s/rad] from the sampled-data condition.

    Over one held period the fast loop is :math:`s_{j+1} \approx (I - dt\,M^{*-1}(K_d + K))s_j`, stable when
    :math:`dt\,\lambda_{max}(M^{*-1}(K_d + K)) < 2`. In the metric :math:`D = \mathrm{diag}(d_i)` of the joints'
    inertias, a gain :math:`K = c\,D` has :math:`\lambda_{max}(M^{-1}K) = c\,\kappa` with
    :math:`\kappa = \max\lambda_{max}(M^{-1}D)`, and :math:`\lambda_{max}(M^{-1}(K_d + K)) \le r_{K_d} + c\kappa`:
    :math:`k_{max,i} = d_i(\text{fraction}/dt - r_{K_d})/\kappa`; ``fraction = 1`` keeps a factor-2 margin. A
    scalar :math:`d = m_{min} \le \lambda_{min}(M)` with :math:`\kappa = 1` is the bound with one scalar.

    Args:
        inertia_min: :math:`d`: a number (a lower bound of the eigenvalues of :math:`M^*` [kg m^2]) or ``(n,)``
            per-joint inertias.
        kd_rate: :math:`r_{K_d} = \max\lambda_{max}(M^{*-1}K_d)` [1/s] along the path.
        fraction, dt: as above; dt [s].
        kappa: :math:`\kappa` (1 for a scalar lower bound of the eigenvalues).

    Raises:
        ConfigurationError: ``K_d`` alone exceeds the bound.
    """
    k_max = inertia_min * ((fraction / dt - kd_rate) / kappa)
    if kd_rate * dt >= fraction:
        raise ConfigurationError(f"Kd: dt * lambda_max(M^-1 Kd) = {kd_rate * dt:.3g} leaves no room for the robust "
                                 f"gain under robust_gain_fraction = {fraction}; lower Kd or dt")
    return k_max
