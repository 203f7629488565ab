"""The adaptive RBF-network robust controller: each term against its definition, n-DOF runs, closed loop.

References are independent: closed forms written out here (not the controller's own helpers),
naive loops for the RBF features, and the issue's targets for the closed loop.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from ffsr_pin import ConfigurationError, metrics, scenarios
from ffsr_pin.control import AdaptiveNNRobustController, RBFNetwork
from ffsr_pin.control.rbf import grid_centres, spacing_widths
from ffsr_pin.trajectories import Reference, paper_trajectory

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from acceptance import PAPER_RUN_LIMITS  # noqa: E402  (our acceptance criteria, not the library's)

GAINS = {"Lambda": 6.0, "Kp": 20.0, "Kd": 15.0, "epsilon_M": 0.9, "eta": 20.0, "gamma1": 8.0, "gamma2": 0.1}


def make(n: int = 2, **options: object) -> AdaptiveNNRobustController:
    return AdaptiveNNRobustController(n, dt=1e-3, **{**GAINS, **options})  # type: ignore[arg-type]


# ------------------------------------------------------------------ the RBF network
@pytest.mark.parametrize("groups", [1, 3])
def test_rbf_features_match_naive_loop(groups: int) -> None:
    rng = np.random.default_rng(1)
    m, d = 7, 4
    c = rng.normal(size=(groups, m, d))
    w = rng.uniform(0.5, 2.0, size=(groups, m))
    scale = rng.uniform(0.5, 3.0, size=d)
    net = RBFNetwork(c, w, scale=scale, bias=True)
    x = rng.normal(size=(groups, d))
    phi = net(x)
    assert phi.shape == (groups, m + 1)
    for p in range(groups):
        for j in range(m):
            expected = np.exp(-np.sum((x[p] / scale - c[p, j]) ** 2) / w[p, j] ** 2)
            assert phi[p, j] == pytest.approx(expected, rel=1e-13, abs=1e-300)
        assert phi[p, m] == 1.0


def test_rbf_helpers() -> None:
    g = grid_centres([-1, -1], [1, 1], 3)
    assert g.shape == (9, 2) and {tuple(r) for r in g} >= {(-1.0, -1.0), (0.0, 0.0), (1.0, 1.0)}
    widths = spacing_widths(g[None], 2.0)
    np.testing.assert_allclose(widths, 2.0, rtol=1e-12)  # grid spacing is 1
    with pytest.raises(ConfigurationError, match="exceeds"):
        grid_centres(np.zeros(12), np.ones(12), 3)
    with pytest.raises(ConfigurationError, match="widths"):
        RBFNetwork(np.zeros((2, 1)), 0.0)


# ------------------------------------------------------------------ terms of the law
def test_rho_definition() -> None:
    rho = AdaptiveNNRobustController.rho
    assert rho(np.array([0.1, 0.2]), np.array([0.3, 0.0])) == 1.0
    assert rho(np.array([3.0, 4.0]), np.array([1.0, 0.0])) == pytest.approx(5.0)
    assert rho(np.array([0.0, 0.0]), np.array([0.0, 2.0])) == pytest.approx(2.0)


def test_robust_term_limits() -> None:
    c = make()
    c.lambda_hat = 3.0
    s = np.array([0.4, -0.3])  # ||s|| = 0.5
    rho = 1.7
    a = rho * c.lambda_hat
    # omega -> 0: the unit-vector term rho lambda s / ||s||
    for omega in (1e-3, 1e-5):
        c.omega = omega
        np.testing.assert_allclose(c.robust_term(s, rho), a * s / 0.5, rtol=omega**2 * 10)
    # ||s|| -> 0: the linear gain (rho lambda / omega)^2 s
    c.omega = 0.7
    for scale in (1e-4, 1e-7):
        small = s * scale
        k = (a / 0.7) ** 2
        np.testing.assert_allclose(c.robust_term(small, rho), k * small, rtol=a * 0.5 * scale / 0.49 * 2)
    # exact formula at a generic point
    c.omega = 0.9
    expected = a**2 / (a * 0.5 + 0.81) * s
    np.testing.assert_allclose(c.robust_term(s, rho), expected, rtol=1e-14)
    # zero estimate: no robust action
    c.lambda_hat = 0.0
    assert not c.robust_term(s, rho).any()


def test_robust_gain_cap_and_omega_floor() -> None:
    c = make(robust_gain_max=50.0, omega_min=0.2)
    c.lambda_hat, c.omega = 10.0, 1e-6
    s = np.array([1e-8, 0.0])
    # omega floor alone would give (10 / 0.2)^2 = 2500; the cap limits the small-s gain to 50:
    # omega^2 is replaced by max(omega^2, omega_min^2, a^2 / k_max) = 100 / 50
    a, ns = 10.0, 1e-8
    np.testing.assert_allclose(c.robust_term(s, 1.0), a**2 / (a * ns + a**2 / 50.0) * s, rtol=1e-14)
    assert c.robust_term(s, 1.0)[0] / s[0] <= 50.0
    c2 = make(omega_min=0.2)
    c2.lambda_hat, c2.omega = 10.0, 1e-6
    np.testing.assert_allclose(c2.robust_term(s, 1.0), a**2 / (a * ns + 0.04) * s, rtol=1e-14)
    assert c2.robust_term(s, 1.0)[0] / s[0] == pytest.approx(2500.0, rel=1e-5)


def test_sliding_term_is_bounded_tanh() -> None:
    c = make()
    s = np.array([50.0, -50.0])
    np.testing.assert_allclose(c.sliding_term(s), [0.9, -0.9], rtol=1e-12)
    tiny = np.array([1e-6, -2e-6])
    np.testing.assert_allclose(c.sliding_term(tiny), 0.9 * tiny, rtol=1e-9)
    s = np.random.default_rng(0).normal(scale=3, size=50)
    assert np.all(np.abs(make(n=50).sliding_term(s)) <= 0.9)


@pytest.mark.parametrize("nn_input", ["shared", "per_joint", "desired"])
def test_weight_update_over_one_period(nn_input: str) -> None:
    """theta_{k+1} - theta_k = dt eta phi(x_k) s_k^T (explicit Euler), and it raises f_hat along s."""
    traj = paper_trajectory()
    c = make(nn_input=nn_input, centres="trajectory", nodes=16, normalize=True, trajectory=traj, horizon=6.3,
             initial_weights="zero", eta=50.0)
    ref = traj.sample(0.4)
    q, dq = ref.q - np.array([0.02, -0.01]), ref.dq - np.array([0.1, 0.05])
    e, de = ref.q - q, ref.dq - dq
    s = de + 6.0 * e
    # the features the network should see, rebuilt from the definition
    if nn_input == "shared":
        x = np.concatenate([q, dq, ref.dq + 6 * e, ref.ddq + 6 * de])[None]
    elif nn_input == "desired":
        x = np.concatenate([ref.q, ref.dq, ref.ddq])[None]
    else:
        x = np.stack([e, de, ref.q, ref.dq, ref.ddq], axis=1)
    net = c.network
    phi = np.exp(-(((x[:, None, :] / net.scale[:, None, :] - net.centres) ** 2).sum(-1)) / net.widths**2)
    theta0 = c.theta.copy()
    c.compute(0.4, q, dq, ref)
    if nn_input == "per_joint":
        expected = 1e-3 * 50.0 * phi.T * s
    else:
        expected = 1e-3 * 50.0 * np.outer(phi[0], s)
    np.testing.assert_allclose(c.theta - theta0, expected, rtol=1e-12, atol=1e-300)
    # at the same input, the update changes f_hat by dt eta |phi|^2 s: along s, magnitude |phi|^2
    delta = c.theta - theta0
    df = (phi.T * delta).sum(axis=0) if nn_input == "per_joint" else phi[0] @ delta
    np.testing.assert_allclose(df, 1e-3 * 50.0 * (phi**2).sum(axis=1) * s, rtol=1e-12)
    assert np.all(df * s >= 0)


def test_lambda_and_omega_over_one_period() -> None:
    c = make(lambda0=2.0, omega0=0.5)
    ref = Reference(q=np.array([0.3, 0.1]), dq=np.array([0.0, 0.2]), ddq=np.zeros(2))
    q, dq = np.zeros(2), np.zeros(2)
    e, de = ref.q - q, ref.dq - dq
    s = de + 6 * e
    rho = max(1.0, np.linalg.norm(e), np.linalg.norm(de))
    c.compute(0.0, q, dq, ref)
    assert c.lambda_hat == pytest.approx(2.0 + 1e-3 * 8.0 * rho * np.linalg.norm(s), rel=1e-14)
    assert c.omega == pytest.approx(0.5 * np.exp(-0.1e-3), rel=1e-14)


def test_torque_is_the_sum_of_terms() -> None:
    c = make(initial_weights="zero", lambda0=4.0, omega0=0.8)
    ref = Reference(q=np.array([0.3, -0.2]), dq=np.array([0.1, 0.2]), ddq=np.array([1.0, -1.0]))
    q, dq = np.array([0.25, -0.1]), np.array([0.0, 0.3])
    e, de = ref.q - q, ref.dq - dq
    s = de + 6 * e
    rho = max(1.0, np.linalg.norm(e), np.linalg.norm(de))
    a = rho * 4.0
    expected = 0.9 * np.tanh(s) + 20 * e + 15 * de + a**2 / (a * np.linalg.norm(s) + 0.64) * s
    np.testing.assert_allclose(c.compute(0.0, q, dq, ref), expected, rtol=1e-13)


def test_bad_options_name_the_option() -> None:
    with pytest.raises(ConfigurationError, match="nn_input"):
        make(nn_input="everything")
    with pytest.raises(ConfigurationError, match="eta"):
        make(eta=-1.0)
    with pytest.raises(ConfigurationError, match="trajectory"):
        make(centres="trajectory")
    with pytest.raises(ConfigurationError, match="theta_modification"):
        make(theta_modification="bogus")


def test_safeguards_bound_the_states() -> None:
    c = make(theta_max=0.5, lambda_max=1.0, initial_weights="zero", centres="grid", nodes=3,
             nn_input="per_joint", width=1.0, eta=1e4)
    ref = Reference(q=np.array([0.3, -0.2]), dq=np.zeros(2), ddq=np.zeros(2))
    for k in range(200):
        c.compute(k * 1e-3, np.zeros(2), np.zeros(2), ref)
    assert np.linalg.norm(c.theta) <= 0.5 + 1e-12
    assert c.lambda_hat <= 1.0


# ------------------------------------------------------------------ reproducibility
def test_seed_reproducibility() -> None:
    scenario = scenarios.paper_two_link()
    a, b, other = (scenario.controller("paper", seed=s) for s in (7, 7, 8))
    np.testing.assert_array_equal(a.network.centres, b.network.centres)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert not np.array_equal(a.network.centres, other.network.centres)
    short = scenarios.Scenario(**{**scenario.__dict__, "t_final": 0.3})
    r1, r2 = short.run(a), short.run(b)
    np.testing.assert_array_equal(r1["tau"], r2["tau"])
    np.testing.assert_array_equal(r1["f_hat"], r2["f_hat"])


# ------------------------------------------------------------------ n-DOF and closed loop
def test_seven_dof_arm_tracks() -> None:
    """The same "robust" preset on a Panda on a base: generic n, tracking within the issue's floor of 1e-3 rad
    on [3, 10] s, and the overall torque peak <= 2x the required one + 1 % of the largest joint's required peak."""
    scenario = scenarios.arm_on_base("panda")
    controller = scenario.controller("robust")
    assert controller.n == 7 and controller.theta.shape == (controller.regressor.features, 7)
    result = scenario.run(controller)
    assert np.isfinite(result["tau"]).all()
    assert metrics.max_error(result).max() <= 1e-3
    required = np.abs(metrics.desired_torque(scenario.robot, scenario.trajectory, result["t"])).max(axis=0)
    assert (metrics.torque_peak(result) <= 2 * required + 0.01 * required.max()).all()


@pytest.fixture(scope="module")
def paper_runs() -> dict[str, object]:
    scenario = scenarios.paper_two_link()
    robust = scenario.run("robust", record_f=True)
    pd = scenario.run("pd")
    desired = metrics.desired_torque(scenario.robot, scenario.trajectory, robust["t"])
    return {"robust": robust, "pd": pd, "desired": desired}


def test_robust_tracks_the_paper_scenario(paper_runs: dict) -> None:
    """Target 1 of the issue: max |e_i| over [3, 10] s <= 5e-3 rad."""
    assert metrics.max_error(paper_runs["robust"]).max() <= 5e-3


def test_robust_meets_the_six_targets(paper_runs: dict) -> None:
    figures = metrics.relative_figures(paper_runs["robust"], paper_runs["desired"], paper_runs["pd"])
    report = metrics.within_limits(figures, PAPER_RUN_LIMITS)
    assert report["all"], report


def test_robust_with_the_papers_gains_unchanged_on_a_seven_dof_arm() -> None:
    """Only robot and trajectory swapped: the paper's Kp = 20, Kd = 15 (unstable as such at 1 kHz on
    the Panda's 0.005 kg m^2 wrist) are capped by the preset's sampled-data condition, and it tracks."""
    from scipy.linalg import eigh

    scenario = scenarios.arm_on_base("panda")
    scenario.gains = dict(scenarios.PAPER_GAINS)
    controller = scenario.controller("robust")
    rates = [eigh(controller.Kd, scenario.nominal.generalized_inertia(scenario.trajectory.sample(t).q),
                  eigvals_only=True)[-1] * scenario.dt for t in np.linspace(0.0, scenario.t_final, 11)]
    assert max(rates) <= 0.5 + 1e-12  # the feedback_gain_fraction of the preset
    result = scenario.run(controller)
    assert metrics.max_error(result).max() <= 1e-2


def test_feedback_gain_cap_leaves_the_paper_robot_alone() -> None:
    controller = scenarios.paper_two_link().controller("robust")
    np.testing.assert_array_equal(controller.Kp, 20.0 * np.eye(2))
    np.testing.assert_array_equal(controller.Kd, 15.0 * np.eye(2))
