r"""The structured network's features of one run kept as their factors (``KroneckerFeatures``), against the dense
product.

The reference is the straightforward formula: :math:`\varphi = \psi\otimes u` formed as an ``(1, F)`` array, then
:math:`\hat\theta^\top\varphi`, :math:`\lVert\varphi\rVert^2` and :math:`\hat\theta + \varphi a^\top` by NumPy on
it; and, for the whole law, the same law advanced as a batch of one run (the batched path forms :math:`\varphi`
densely).
Random inputs, seeded, several ``n``; tolerances 1e-12 relative (a few roundings of sums of a few thousand terms).
"""

from __future__ import annotations

import numpy as np
import pytest

from ffsr_pin.control import regressors
from ffsr_pin.control.adaptive_law import AdaptiveNNRobustController
from ffsr_pin.control.regressors import KroneckerFeatures, StructuredRegressor
from ffsr_pin.dynamics import registry
from ffsr_pin.exceptions import KernelUnavailableError
from ffsr_pin.trajectories import SumOfSines

GAINS = {"Lambda": 6.0, "Kp": 20.0, "Kd": 15.0, "epsilon_M": 0.9, "gamma1": 8.0, "gamma2": 0.1}


@pytest.mark.parametrize("n", [1, 2, 3, 7])
def test_factored_features_are_their_dense_product(n: int) -> None:
    rng = np.random.default_rng(n)
    psi, u = rng.uniform(0.0, 1.0, size=9), rng.normal(size=n + n * n + 1)
    phi = np.multiply.outer(psi, u).reshape(1, -1)
    theta = np.array(rng.normal(size=(n, phi.shape[1])), order="C").T  # (F, n), the law's layout
    features = KroneckerFeatures(psi, u)
    np.testing.assert_array_equal(features.dense(), phi)
    np.testing.assert_allclose(features.output(theta), phi[0] @ theta, rtol=1e-12)
    np.testing.assert_allclose(regressors.network_output(features, theta), phi[0] @ theta, rtol=1e-12)
    assert features.squared_norm() == pytest.approx(float(np.vdot(phi, phi)), rel=1e-12)
    a = rng.normal(size=n)
    expected = theta + np.outer(phi[0], a)
    stored = theta
    features.add_outer(theta, a)
    assert theta is stored  # in place
    np.testing.assert_allclose(theta, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    if n > 1:  # a layout it cannot update in place is refused, not silently copied
        with pytest.raises(ValueError, match="C-contiguous"):
            features.add_outer(np.ascontiguousarray(theta), a)


@pytest.mark.parametrize("n", [1, 3, 7])
def test_the_structured_regressor_of_one_run_factors_its_features(n: int) -> None:
    rng = np.random.default_rng(10 + n)
    reg = StructuredRegressor(n, -np.ones(n), np.ones(n), points=2, max_nodes=16, acceleration_scale=2.0,
                              velocity_scale=0.5)
    q, dq, dq_r, ddq_r = (rng.normal(size=n) for _ in range(4))
    factored = reg.kronecker(q, dq, dq_r, ddq_r)
    psi = reg.network(q)[0]
    u = np.concatenate([ddq_r / 2.0, np.outer(dq / 0.5, dq_r / 0.5).ravel(), [1.0]])
    np.testing.assert_allclose(factored.psi, psi, rtol=1e-14)
    np.testing.assert_allclose(factored.slots, u, rtol=1e-14)
    np.testing.assert_allclose(reg(q, dq, None, None, dq_r, ddq_r, None),  # type: ignore[arg-type]
                               np.multiply.outer(psi, u).reshape(1, -1), rtol=1e-14)


def _law(n: int, **options: object) -> AdaptiveNNRobustController:
    rng = np.random.default_rng(n)
    trajectory = SumOfSines(rng.uniform(0.2, 0.5, (n, 2)), rng.uniform(0.5, 2.0, (n, 2)))
    return AdaptiveNNRobustController(n, dt=1e-3, **GAINS, eta=rng.uniform(5.0, 50.0, n), nn_input="structured",
                                      nodes=16, structure_points=2, trajectory=trajectory, horizon=5.0,
                                      initial_weights="random", lambda0=3.0, omega0=0.5, blend_time=0.2, **options)


@pytest.mark.parametrize("options", [{"weight_normalization": 0.05},
                                     {"theta_modification": "e", "modification_gain": 0.5, "theta_max": 0.3},
                                     {"theta_modification": "sigma", "modification_gain": 2.0}],
                         ids=["normalized", "e, projected", "sigma"])
@pytest.mark.parametrize("n", [2, 3, 5])
@pytest.mark.parametrize("network_backend", ["python", "compiled"])
def test_the_law_with_factored_features_computes_what_the_dense_batch_of_one_computes(
        n: int, options: dict, network_backend: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Thirty periods on random states: torques, weights and their norm of the one-run law (factored features,
    weights updated in place; in NumPy or in the compiled kernel, tests/test_compiled_network.py) equal those of the
    same law as a batch of one run (dense features)."""
    updates = []
    try:
        alone, batch = _law(n, network_backend=network_backend, **options), _law(n, **options).batched(1)
    except KernelUnavailableError as error:  # no kernel here: a skip (a failure with FFSR_PIN_KERNEL=require)
        if registry.mode() == "require":
            raise
        pytest.skip(f"the compiled kernel cannot be built on this machine: {error}")
    if network_backend == "python":
        original = KroneckerFeatures.add_outer
        monkeypatch.setattr(KroneckerFeatures, "add_outer", lambda self, theta, a: updates.append(1) or
                            original(self, theta, a))
    else:  # the compiled network's weight step (the whole of it in C++), spied on this law's own object
        compiled = alone.compiled_network.step
        alone.compiled_network.step = lambda theta, s, dt: updates.append(1) or compiled(theta, s, dt)
    rng = np.random.default_rng(100 + n)
    desired = SumOfSines(np.full((n, 1), 0.3), np.full((n, 1), 1.0))
    for k in range(30):
        t = k * 1e-3
        q, dq = rng.normal(scale=0.3, size=n), rng.normal(scale=0.5, size=n)
        ref = desired.sample(t)
        tau = alone.compute(t, q, dq, ref)
        tau_batch = batch.compute(t, q[None], dq[None], ref)[0]
        np.testing.assert_allclose(tau, tau_batch, rtol=1e-12, atol=1e-12 * np.abs(tau_batch).max())
        np.testing.assert_allclose(alone.theta, batch.theta[0], rtol=1e-12, atol=1e-12 * np.abs(batch.theta).max())
        assert alone.weight_norm == pytest.approx(float(batch.weight_norm[0]), rel=1e-12)
    assert len(updates) == 30  # the factored path was taken every period (the batch never takes it)
    if options.get("theta_max", np.inf) < np.inf:
        assert alone.weight_norm == pytest.approx(options["theta_max"], rel=1e-12)  # the projection acted
