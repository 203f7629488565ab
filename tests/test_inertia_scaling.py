"""The inertia-aware scaling of the adaptive presets (issue 20): per-joint gains in the joints' inertia metric."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import eigh

from ffsr_pin import ConfigurationError, scenarios
from ffsr_pin.control import AdaptiveNNRobustController
from ffsr_pin.control.adaptation import WeightLaw
from ffsr_pin.control.adaptive_nn import model_free_options
from ffsr_pin.control.robust_terms import RobustTerm

GAINS = {"Lambda": 6.0, "Kp": 20.0, "Kd": 15.0, "epsilon_M": 0.9, "eta": 20.0, "gamma1": 8.0, "gamma2": 0.1}


def test_per_joint_robust_caps() -> None:
    """Joint i's small-s gain of (9) is a^2 / (a |s| + max(omega^2, omega_min^2, a^2 / k_max,i)): at most k_max,i."""
    caps = np.array([5.0, 500.0])
    term = RobustTerm(caps, omega_min=0.0)
    a, s = 30.0, np.array([1e-9, -2e-9])
    w2 = np.maximum(1e-12, a * a / caps)
    np.testing.assert_allclose(term(s, 1.0, a, 1e-6), a * a / (a * np.linalg.norm(s) + w2) * s, rtol=1e-14)
    np.testing.assert_allclose(term(s, 1.0, a, 1e-6) / s, caps, rtol=1e-6)
    # the batch form agrees run by run
    S = np.array([s, 10 * s, [0.3, 0.1]])
    lam = np.array([a, 0.0, 2.0])
    batch = term(S, np.ones(3), lam, 1e-6)
    for b in range(3):
        np.testing.assert_allclose(batch[b], term(S[b], 1.0, float(lam[b]), 1e-6), rtol=1e-14)


def test_per_joint_learning_rate() -> None:
    """Column i of theta learns at eta_i: theta_{k+1} - theta_k = dt phi (eta * s)^T, also in a batch."""
    law = WeightLaw(np.array([2.0, 300.0]), normalization=0.5)
    phi = np.linspace(0.1, 1.0, 6)[None]
    s = np.array([0.3, -0.2])
    scale = 1.0 / max(1.0, 0.5 * float((phi**2).sum()))
    np.testing.assert_allclose(law.rate(np.zeros((6, 2)), phi, s), np.outer(phi[0], scale * law.eta * s), rtol=1e-14)
    batch = law.rate(np.zeros((2, 6, 2)), np.stack([phi, 2 * phi]), np.stack([s, s]))
    np.testing.assert_allclose(batch[1], law.rate(np.zeros((6, 2)), 2 * phi, s), rtol=1e-14)
    with pytest.raises(ConfigurationError):
        WeightLaw(np.array([1.0, -1.0]))


def test_robust_sizes_every_gain_per_joint() -> None:
    """robust's eta is 2000 d per joint, with d_i = min over the path of 1 / (M*_nom^-1)_ii; its robust-gain cap
    min(60 d_i, sampled bound d_i (1/dt - r_Kd) / kappa, 3.3 K_d,ii) and eps_M min(0.9, that cap) per joint; the
    sampled-data bound uses kappa = max lambda_max(M*^-1 D)."""
    sc = scenarios.paper_two_link()
    c = sc.controller("robust")
    inertias = [sc.nominal.generalized_inertia(sc.trajectory.sample(t).q) for t in np.linspace(0, sc.t_final, 41)]
    d = np.min([1.0 / np.diag(np.linalg.inv(M)) for M in inertias], axis=0)
    kappa = max(float(eigh(np.diag(d), M, eigvals_only=True)[-1]) for M in inertias)
    kd_rate = max(float(eigh(c.Kd, M, eigvals_only=True)[-1]) for M in inertias)
    np.testing.assert_allclose(c.eta, 2000.0 * d, rtol=1e-12)
    cap = np.minimum(np.minimum(60.0 * d, d * (1.0 / sc.dt - kd_rate) / kappa), 3.3 * np.diag(c.Kd))
    np.testing.assert_allclose(c.robust_gain_max, cap, rtol=1e-12)
    assert cap[0] == pytest.approx(3.3 * 15.0) and cap[1] == pytest.approx(60.0 * d[1])  # each bound binds once
    np.testing.assert_allclose(c.epsilon_M, np.minimum(0.9, cap), rtol=1e-12)
    assert 1.0 < kappa < 2.5 and d[0] / d[1] > 5  # the paper robot: joint 1 is about 9x heavier than joint 2


def path_metric(sc: scenarios.Scenario) -> tuple[np.ndarray, list[np.ndarray]]:
    """``(d, M*_nom(q_d(t)) at 41 samples)``: the joints' inertias and the nominal inertias along the path."""
    inertias = [sc.nominal.generalized_inertia(sc.trajectory.sample(t).q) for t in np.linspace(0, sc.t_final, 41)]
    return np.min([1.0 / np.diag(np.linalg.inv(M)) for M in inertias], axis=0), inertias


def test_robust_normalizes_each_joint_by_its_column_of_the_adaptation_loop() -> None:
    """nu_i = r beta_i dt^2 / c^2 per joint, beta proportional to the largest column sums max_t d_j sum_i
    |(M*^-1)_ij| of the adaptation loop's matrix M*^-1 D, scaled so that diag(beta) >= D^1/2 M*^-1 D^1/2 at every
    sample of the path, with equality at the worst one (the certificate, computed here from its definition)."""
    sc = scenarios.paper_two_link()
    c = sc.controller("robust")
    d, inertias = path_metric(sc)
    beta = np.asarray(c.weight_law.normalization) * 0.2**2 / (2000.0 * sc.dt**2)
    columns = np.max([d * np.abs(np.linalg.inv(M)).sum(axis=0) for M in inertias], axis=0)
    np.testing.assert_allclose(beta / columns, (beta / columns)[0], rtol=1e-12)  # a multiple of the column sums
    margins = [np.linalg.eigvalsh(np.diag(beta) - np.sqrt(np.outer(d, d)) * np.linalg.inv(M))[0] for M in inertias]
    assert min(margins) >= -1e-12 and min(margins) <= 1e-9  # a certificate, tight at the worst sample
    assert beta[0] > 1.5 * beta[1]  # the heavy joint's learned torque moves the light one: it is normalized more


def test_the_sampled_adaptation_loop_stays_at_c_and_the_light_joints_learn_faster() -> None:
    """On the Panda (M* over four decades): for every feature power P the adaptation loop's matrix
    P M*^-1 diag(eta / max(1, nu P)) [1/s^2] along the path has its largest eigenvalue times dt^2 at most c^2 (c =
    adaptation_step = 0.2), reached at large P; and the wrist's divisor is well under the one a single kappa gives
    (one divisor for all joints halved the wrist's learning: 4.21 instead of about 2 mrad on
    examples/panda_on_base.toml)."""
    sc = scenarios.arm_on_base("panda")
    c = sc.controller("robust")
    _, inertias = path_metric(sc)
    worst = 0.0
    for power in np.geomspace(1e-2, 1e8, 21):
        gains = np.broadcast_to(c.weight_law.normalized_eta(float(power)), (sc.robot.n,)) * power
        rate = max(float(eigh(np.diag(gains), M, eigvals_only=True)[-1]) for M in inertias)  # of M^-1 diag(gains)
        worst = max(worst, rate * sc.dt**2 / 0.2**2)
    assert 0.999 < worst <= 1.0 + 1e-9
    d = np.min([1.0 / np.diag(np.linalg.inv(M)) for M in inertias], axis=0)
    kappa = max(float(eigh(np.diag(d), M, eigvals_only=True)[-1]) for M in inertias)
    nu = np.asarray(c.weight_law.normalization)
    wrist = int(np.argmin(d))
    assert nu[wrist] < 0.6 * 2000.0 * kappa * sc.dt**2 / 0.2**2


def test_model_free_per_joint_bound_and_its_sampled_data_check() -> None:
    """model_free with a stated per-joint bound: eta = learning_rate x d; the construction check uses
    lambda_max(D^-1/2 Kd D^-1/2) (per joint K_d,ii / d_i), not lambda_max(Kd) / min(d), which refuses a valid
    bound."""
    sc = scenarios.paper_two_link()
    d = np.array([4.0, 0.5])
    c = sc.controller("model_free", inertia_min=d)
    rate = model_free_options()["learning_rate"]
    np.testing.assert_allclose(c.eta, rate * d, rtol=1e-12)
    np.testing.assert_allclose(c.robust_gain_max, np.minimum(60.0 * d, 3.3 * 15.0), rtol=1e-12)
    Kd = np.array([2000.0, 200.0])  # K_d,ii dt / d_i = 0.5 and 0.4: room left; lambda_max(Kd) dt / min(d) = 4
    c = sc.controller("model_free", inertia_min=d, Kd=Kd, Kp=Kd)
    assert np.all(np.isfinite(c.robust_gain_max))
    with pytest.raises(ConfigurationError, match="leaves no room"):
        sc.controller("model_free", inertia_min=float(d.min()), Kd=Kd, Kp=Kd, robust_gain_fraction=1.0)
    scalar = sc.controller("model_free", inertia_min=0.5)  # a stated number: unchanged (the preset's default)
    assert scalar.eta == rate * 0.5 and scalar.robust_gain_max == 60.0 * 0.5  # 30 < 3.3 Kd = 49.5


def test_the_paper_scenario_states_model_free_per_joint_bound() -> None:
    """paper_two_link states model_free's inertia_min per joint (PAPER_INERTIA_BOUND): eta = learning_rate x d, the
    robust cap min(60 d_i, 3.3 K_d), each d_i a lower bound of joint i's inertia with the other joint free, 1 /
    (M*^-1)_ii of the nominal model along the path (Pinocchio's M*, inverted here), and of the TRUE robot's. It
    survives dataclasses.replace (the study's plants), an override wins, and the preset's own default is unchanged."""
    import dataclasses

    from ffsr_pin.control.adaptive_nn import PAPER_INERTIA_BOUND

    sc = scenarios.paper_two_link()
    d = np.array(PAPER_INERTIA_BOUND)
    rate = model_free_options()["learning_rate"]
    c = sc.controller("model_free")
    np.testing.assert_allclose(c.eta, rate * d, rtol=1e-12)
    np.testing.assert_allclose(c.robust_gain_max, np.minimum(60.0 * d, 3.3 * 15.0), rtol=1e-12)
    assert c.eta[0] == pytest.approx(3.0 * c.eta[1])  # the heavy joint learns at 3x the light one's gain
    for robot in (sc.nominal, sc.robot):
        free = np.min([1.0 / np.diag(np.linalg.inv(robot.generalized_inertia(sc.trajectory.sample(t).q)))
                       for t in np.linspace(0.0, sc.t_final, 201)], axis=0)
        assert np.all(d < free), (robot.name, free)
    np.testing.assert_allclose(dataclasses.replace(sc, t_final=1.0).controller("model_free").eta, rate * d)
    assert sc.controller("model_free", inertia_min=0.5).eta == rate * 0.5
    assert model_free_options()["inertia_min"] == 0.5


def test_vector_gains_run_in_a_batch_as_alone() -> None:
    sc = scenarios.paper_two_link()
    law = AdaptiveNNRobustController(2, dt=1e-3, **{**GAINS, "eta": np.array([50.0, 5.0]),
                                                    "epsilon_M": np.array([0.9, 0.1]),
                                                    "robust_gain_max": np.array([100.0, 10.0])}, lambda0=5.0,
                                     omega0=0.1, nn_input="desired", centres="trajectory", nodes=8, normalize=True,
                                     trajectory=sc.trajectory, horizon=6.3, initial_weights="zero")
    batch = law.batched(2)
    ref = sc.trajectory.sample(0.2)
    Q = np.array([ref.q - 0.01, ref.q + 0.02])
    dQ = np.array([ref.dq, ref.dq - 0.1])
    tau = batch.compute(0.2, Q, dQ, ref)
    for b in range(2):
        alone = AdaptiveNNRobustController(2, dt=1e-3, **{**GAINS, "eta": np.array([50.0, 5.0]),
                                                          "epsilon_M": np.array([0.9, 0.1]),
                                                          "robust_gain_max": np.array([100.0, 10.0])}, lambda0=5.0,
                                           omega0=0.1, nn_input="desired", centres="trajectory", nodes=8,
                                           normalize=True, trajectory=sc.trajectory, horizon=6.3,
                                           initial_weights="zero")
        np.testing.assert_allclose(tau[b], alone.compute(0.2, Q[b], dQ[b], ref), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch.theta[b], alone.theta, rtol=1e-12, atol=1e-15)


@pytest.mark.slow
def test_the_per_joint_bound_lets_the_heavy_joint_learn() -> None:
    """model_free on the paper scenario, max|e| over [3, 10] s: with the scalar bound 0.5 kg m^2 the heavy joint 1
    learns at the light joint's gain and is the worst (measured 2.1 mrad); with the scenario's per-joint bound both
    joints are within 1 mrad (measured 0.72 / 0.75)."""
    import warnings

    from ffsr_pin import metrics

    sc = scenarios.paper_two_link()
    errors = {}
    for label, overrides in (("scalar", {"inertia_min": 0.5}), ("per joint", {})):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = sc.run(sc.controller("model_free", **overrides), progress=False)
        errors[label] = metrics.max_error(result, metrics.Window.seconds(3.0, 10.0))
    assert errors["scalar"][0] > 1.5e-3 and errors["scalar"][0] > errors["scalar"][1]
    assert errors["per joint"].max() <= 1e-3
