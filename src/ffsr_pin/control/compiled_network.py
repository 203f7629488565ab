r"""The structured network of ONE run on the compiled kernel: features, output and weight update in two calls.

Per control period the structured network (:class:`~ffsr_pin.control.regressors.StructuredRegressor` read through
:class:`~ffsr_pin.control.regressors.KroneckerFeatures`) is some twenty NumPy and BLAS calls in Python: the RBFs
:math:`\psi(q)`, the slots :math:`u`, :math:`\hat\theta^\top\varphi`, the rank-one update of :math:`\hat\theta` and
its norm for the projection. :class:`CompiledKronecker` does the same numbers in C++
(``dynamics/_kernel/kronecker.hpp``): :meth:`~CompiledKronecker.evaluate` (features and output, one call) and
:meth:`~CompiledKronecker.add_outer` (the update in place and :math:`\lVert\hat\theta\rVert_F^2` in the same pass).
What the weight law does with them (the normalized gain, a modification, the projection) stays in
:class:`~ffsr_pin.control.adaptation.WeightLaw`, one home for both paths; the Python path stays the reference and
the fall-back (``network_backend``; the law's ``network_path`` says which it took).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..dynamics import kernel_build, registry
from ..exceptions import KernelUnavailableError
from .regressors import StructuredRegressor

#: The weight-law modifications in the kernel's codes (``KroneckerNetwork.set_weight_law``).
MODIFICATION_CODES = {"none": 0, "sigma": 1, "e": 2}

#: The choices of ``network_backend``: ``"auto"`` follows ``FFSR_PIN_KERNEL`` as a robot's ``backend="auto"``
#: does (:mod:`ffsr_pin.dynamics.registry`).
NETWORK_BACKENDS = ("auto", "compiled", "python")


class CompiledKronecker:
    r"""The features :math:`\varphi = \psi(q)\otimes u` of one run held in C++, with the two operations the law needs.

    Built from the constants of ``regressor`` (its centres, input scale and widths, signal scales: the same numbers
    the Python path uses) and of ``weight_law`` (the law :meth:`step` runs). Between :meth:`evaluate` and
    :meth:`add_outer` / :meth:`step` the C++ object holds this period's :math:`\psi` and :math:`u`; a copy or a
    pickle builds its own (a fresh C++ object from the constants).

    Methods (the C++ ones, no Python frame):
        evaluate(theta, q, dq, dq_r, ddq_r) -> ``(n,)``: :math:`\hat\theta^\top\varphi` for weights ``theta``
            ``(F, n)`` (``theta.T`` C-contiguous, the law's layout) at ``(n,)`` arrays.
        add_outer(theta, a) -> float: :math:`\hat\theta \mathrel{+}= \varphi a^\top` in place, ``a`` ``(n,)``;
            returns :math:`\lVert\hat\theta\rVert_F^2` after it.
        step(theta, s, dt) -> float: ``weight_law.step_kronecker(theta, self, s, dt)`` in place, in the same
            operations (the normalized gain, the modification, the update, the projection); returns
            :math:`\lVert\hat\theta\rVert_F` after it.
        squared_norm() -> float: :math:`\lVert\varphi\rVert^2 = \lVert\psi\rVert^2\lVert u\rVert^2`.
        psi(), slots(): copies of the last :math:`\psi` ``(M,)`` and :math:`u` ``(S,)``.
    """

    def __init__(self, regressor: StructuredRegressor, weight_law: Any, module: Any) -> None:
        # weight_law: a control.adaptation.WeightLaw (not imported: adaptation imports this module)
        self.weight_law = weight_law
        network = regressor.network
        # the constants exactly as RBFNetwork and StructuredRegressor form theirs (the same divisions)
        self._constants = (np.ascontiguousarray(network.centres[0]), np.ascontiguousarray(1.0 / network.scale[0]),
                           -(1.0 / network.widths[0] ** 2), 1.0 / regressor.acceleration_scale,
                           1.0 / regressor.velocity_scale)
        self._bind(module)

    def _bind(self, module: Any) -> None:
        native = module.KroneckerNetwork(*self._constants)
        law = self.weight_law
        n = len(self._constants[1])
        nu = np.asarray(law.normalization, dtype=float)  # a number, or (n,) one per joint
        native.set_weight_law(np.broadcast_to(np.asarray(law.eta, dtype=float), (n,)).copy(),
                              np.broadcast_to(nu, (n,)).copy(), nu.ndim == 1, MODIFICATION_CODES[law.modification],
                              float(law.gain), float(law.theta_max))
        self._native = native
        self.evaluate, self.add_outer, self.step = native.output, native.add_outer, native.step
        self.squared_norm, self.psi, self.slots = native.squared_norm, native.psi, native.slots

    @property
    def wide(self) -> bool:
        """Whether the two passes over the weights run 4 doubles wide (AVX2, the default where the CPU has it;
        else Eigen's). Settable (true is kept only where the CPU has AVX2): the two give the same numbers to
        rounding (the order of the sums)."""
        return bool(self._native.wide)

    @wide.setter
    def wide(self, value: bool) -> None:
        self._native.wide = bool(value)

    def __getstate__(self) -> dict[str, Any]:
        return {"constants": self._constants, "weight_law": self.weight_law}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._constants, self.weight_law = state["constants"], state["weight_law"]
        self._bind(kernel_build.load_module())


def compiled_network(regressor: object, weight_law: Any, choice: str) -> tuple[CompiledKronecker | None, str]:
    """``(network, reason)``: the compiled network for ``regressor`` and ``weight_law`` under ``network_backend =
    choice``, or ``None``
    and why the law runs its network in Python (a structured regressor only: the RBF readings have no compiled
    form). A reason is also returned when the network is compiled (``"compiled"``).

    Raises:
        KernelUnavailableError: ``choice == "compiled"`` (or ``"auto"`` with ``FFSR_PIN_KERNEL=require``) and the
            kernel cannot be built or loaded here; the message says why.
    """
    if not isinstance(regressor, StructuredRegressor):
        return None, "the network input has no compiled form (only nn_input='structured' has)"
    if choice == "python":
        return None, "network_backend='python'"
    wanted = "compiled" if choice == "compiled" else registry.MODES[registry.mode()] or "auto"
    if wanted == "python":
        return None, "FFSR_PIN_KERNEL=off"
    try:
        return CompiledKronecker(regressor, weight_law, kernel_build.load_module()), "compiled"
    except KernelUnavailableError as error:
        if wanted == "compiled":
            what = "network_backend='compiled'" if choice == "compiled" else "FFSR_PIN_KERNEL=require"
            raise KernelUnavailableError(f"the compiled network was asked for ({what}) but {error}") from None
        return None, f"the compiled kernel is unavailable: {error}"
