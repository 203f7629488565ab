"""The parts of the adaptive law, each against its definition, and the generalizing presets in closed loop.

References are independent: closed forms written out here, naive loops, and the issue's floors for the
closed loop (stated bounds, seeded plants built here).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest
from acceptance import PAPER_RUN_LIMITS  # benchmarks/acceptance.py (conftest puts benchmarks/ on the path)

from ffsr_pin import metrics, scenarios
from ffsr_pin.control.adaptation import LambdaLaw, OmegaLaw, WeightLaw
from ffsr_pin.control.adaptive_nn import PAPER_INERTIA_BOUND, model_free_options
from ffsr_pin.control.regressors import StructuredRegressor, network_output
from ffsr_pin.control.robust_terms import RobustTerm, sampled_gain_bound
from ffsr_pin.control.shaping import QuinticBlend, RecoveryBlend
from ffsr_pin.exceptions import ConfigurationError
from ffsr_pin.model.robot import SpaceRobot
from ffsr_pin.results import SimulationResult
from ffsr_pin.trajectories import paper_trajectory


# ------------------------------------------------------------------ robust term
def test_robust_term_limits_and_no_blow_up() -> None:
    s_dir = np.array([0.6, -0.8])
    a, omega = 12.0, 0.3
    term = RobustTerm()
    # large s: magnitude -> a (the stated bound), direction s/|s|
    big = 1e6 * s_dir
    np.testing.assert_allclose(term(big, 1.0, a, omega), a * s_dir, rtol=1e-6)
    # small s: the linear gain (a / omega)^2
    small = 1e-9 * s_dir
    np.testing.assert_allclose(term(small, 1.0, a, omega) / small, (a / omega) ** 2, rtol=1e-6)
    # omega -> 0: the literal term's gain grows without bound; the capped one stays at k_max
    capped = RobustTerm(gain_max=50.0)
    for w in (1e-3, 1e-9, 0.0):
        gain = capped(small, 1.0, a, w)[0] / small[0]
        assert gain <= 50.0 * (1 + 1e-12) and gain == pytest.approx(50.0, rel=1e-6)
    assert RobustTerm().gain(1e-12, a, 1e-6) > 1e12  # the paper's blow-up, for contrast
    # rho scales the bound; no estimate, no action
    np.testing.assert_allclose(term(big, 3.0, a, omega), 3 * a * s_dir, rtol=1e-6)
    assert not term(big, 1.0, 0.0, omega).any()


def test_sampled_gain_bound_keeps_the_discrete_loop_stable() -> None:
    """The cap keeps the sampled scalar loop s+ = (1 - dt (kd + k) / m) s inside the unit circle."""
    m, kd, dt = 0.8, 15.0, 1e-3
    k = sampled_gain_bound(m, kd / m, 1.0, dt)
    assert abs(1 - dt * (kd + k) / m) < 1.0
    assert sampled_gain_bound(m, kd / m, 2.0, dt) > k  # fraction 2 is the stability limit itself
    with pytest.raises(ConfigurationError, match="Kd"):
        sampled_gain_bound(m, 2e3, 1.0, dt)


# ------------------------------------------------------------------ adaptation laws
def test_weight_law_direction_and_magnitude_over_one_period() -> None:
    rng = np.random.default_rng(3)
    F, n, dt, eta = 6, 3, 1e-3, 40.0
    theta, phi, s = rng.normal(size=(F, n)), rng.normal(size=(1, F)), rng.normal(size=n)
    new, norm = WeightLaw(eta).step(theta, phi, s, dt)
    np.testing.assert_allclose(new - theta, dt * eta * np.outer(phi[0], s), rtol=1e-12)
    assert norm == pytest.approx(np.linalg.norm(new))
    # the step lowers the Lyapunov term s^T f_net error: f_hat moves along s
    assert (network_output(phi, new) - network_output(phi, theta)) @ s > 0
    # normalized: same direction, magnitude divided by max(1, nu |phi|^2); small features untouched
    nu = 0.5
    assert nu * float(np.vdot(phi, phi)) > 1
    normed, _ = WeightLaw(eta, normalization=nu).step(theta, phi, s, dt)
    np.testing.assert_allclose(normed - theta, (new - theta) / (nu * float(np.vdot(phi, phi))), rtol=1e-12,
                               atol=1e-14)  # atol: the cancellation in new - theta
    untouched, _ = WeightLaw(eta, normalization=1e-6).step(theta, phi, s, dt)
    np.testing.assert_array_equal(untouched, new)
    # sigma-modification: pulls theta toward zero with s = 0
    shrunk, _ = WeightLaw(eta, "sigma", 2.0).step(theta, phi, np.zeros(n), dt)
    np.testing.assert_allclose(shrunk, theta * (1 - 2.0 * dt), rtol=1e-12)
    # per-joint networks: column i uses row i of phi
    phi_j = rng.normal(size=(n, F))
    per, _ = WeightLaw(eta).step(theta, phi_j, s, dt)
    for i in range(n):
        np.testing.assert_allclose(per[:, i] - theta[:, i], dt * eta * phi_j[i] * s[i], rtol=1e-12)


def test_projection_keeps_the_bound() -> None:
    rng = np.random.default_rng(4)
    law = WeightLaw(1e4, theta_max=2.5)
    theta = np.zeros((5, 2))
    for _ in range(200):
        theta, norm = law.step(theta, rng.normal(size=(1, 5)), rng.normal(size=2), 1e-2)
        assert np.linalg.norm(theta) <= 2.5 * (1 + 1e-12) and norm == pytest.approx(np.linalg.norm(theta))
    assert np.linalg.norm(theta) == pytest.approx(2.5)  # the bound is reached, not avoided
    with pytest.raises(ConfigurationError, match="theta_modification"):
        WeightLaw(1.0, "bogus")


def test_lambda_and_omega_laws() -> None:
    law = LambdaLaw(gamma1=8.0, dead_zone=0.05, lambda_max=40.0)
    s = np.array([0.3, 0.4])  # |s| = 0.5
    assert law.step(10.0, 2.0, s, 1e-3) == pytest.approx(10.0 + 1e-3 * 8.0 * 2.0 * 0.45)
    assert law.step(10.0, 2.0, 0.01 * s, 1e-3) == 10.0  # inside the dead zone
    assert law.step(39.9999, 2.0, 100 * s, 1.0) == 40.0
    assert OmegaLaw(0.1).step(1.0, 2.0) == pytest.approx(math.exp(-0.2))
    assert OmegaLaw(0.1, omega_min=0.5).step(0.6, 100.0) == 0.5


# ------------------------------------------------------------------ structured regressor
@pytest.mark.parametrize("n", [1, 2, 7])
def test_structured_regressor_shape_and_features(n: int) -> None:
    rng = np.random.default_rng(n)
    low, high = -np.ones(n), np.ones(n)
    reg = StructuredRegressor(n, low, high, points=3, max_nodes=64, acceleration_scale=2.0, velocity_scale=0.5)
    m = 3**n if 3**n <= 64 else 64
    assert reg.network.nodes == m
    assert reg.features == (m + 1) * (n + n * n + 1)
    q, dq, dq_r, ddq_r = (rng.normal(size=n) for _ in range(4))
    phi = reg(q, dq, None, None, dq_r, ddq_r, None)  # type: ignore[arg-type]
    assert phi.shape == (1, reg.features)
    # naive: psi_j(q) * slot_k, j-major
    c, w, scale = reg.network.centres[0], reg.network.widths[0], reg.network.scale[0]
    psi = [math.exp(-float(np.sum((q / scale - c[j]) ** 2)) / w[j] ** 2) for j in range(m)] + [1.0]
    slots = list(ddq_r / 2.0) + [dq[j] / 0.5 * dq_r[k] / 0.5 for j in range(n) for k in range(n)] + [1.0]
    expected = np.array([p * v for p in psi for v in slots])
    np.testing.assert_allclose(phi[0], expected, rtol=1e-12, atol=1e-300)


def test_structured_regressor_represents_the_dynamics_exactly_for_constant_inertia() -> None:
    """f = M ddq_r (constant M) lies in the span: the constant node times the ddq_r slots."""
    n = 2
    reg = StructuredRegressor(n, -np.ones(n), np.ones(n), points=2)
    M = np.array([[2.0, 0.3], [0.3, 0.7]])
    theta = np.zeros((reg.features, n))
    bias_row = reg.network.nodes * reg.slots  # the constant psi node's first slot
    theta[bias_row:bias_row + n] = M  # slots 0..n-1 are ddq_r (scale 1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, dq, dq_r, ddq_r = (rng.normal(size=n) for _ in range(4))
        phi = reg(q, dq, None, None, dq_r, ddq_r, None)  # type: ignore[arg-type]
        np.testing.assert_allclose(network_output(phi, theta), M @ ddq_r, rtol=1e-12)


# ------------------------------------------------------------------ transient shaper
def test_quintic_blend_starts_at_the_state_and_joins_the_path() -> None:
    traj = paper_trajectory()
    blend = QuinticBlend(1.5)
    q0, dq0 = np.array([0.1, -0.2]), np.array([0.05, 0.0])
    r0 = blend(0.0, q0, dq0, traj.sample(0.0))
    np.testing.assert_allclose(r0.q, q0, atol=1e-15)
    np.testing.assert_allclose(r0.dq, dq0, atol=1e-15)
    np.testing.assert_allclose(r0.ddq, 0.0, atol=1e-12)
    for t in (1.5 - 1e-7, 1.5, 3.0):  # continuous at the end of the blend, exact afterwards
        r, d = blend(t, q0, dq0, traj.sample(t)), traj.sample(t)
        for a, b in ((r.q, d.q), (r.dq, d.dq), (r.ddq, d.ddq)):
            np.testing.assert_allclose(a, b, atol=1e-5)
    # consistent derivatives: finite differences of q and dq
    h, t = 1e-5, 0.7
    mid, plus, minus = (blend(x, q0, dq0, traj.sample(x)) for x in (t, t + h, t - h))
    np.testing.assert_allclose((plus.q - minus.q) / (2 * h), mid.dq, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose((plus.dq - minus.dq) / (2 * h), mid.ddq, rtol=1e-6, atol=1e-7)
    assert QuinticBlend(0.0)(0.0, q0, dq0, traj.sample(0.0)).q is not None
    with pytest.raises(ConfigurationError, match="blend_time"):
        QuinticBlend(-1.0)


def test_the_recovery_blend_restarts_at_the_state_and_rejoins_the_reference() -> None:
    """No offset before a restart; at the restart the reference is the measured state (at the reference's
    acceleration); it is the reference again from t0 + T on; its derivatives are consistent (central
    differences); in a batch only the restarted runs move, each as alone."""
    traj = paper_trajectory()
    blend = RecoveryBlend(0.25)
    before = traj.sample(1.0)
    assert blend(1.0, before) is before
    q, dq = traj.sample(2.0).q + np.array([0.03, -0.01]), traj.sample(2.0).dq + np.array([-0.2, 0.1])
    blend.restart(2.0, q, dq, traj.sample(2.0))
    r0 = blend(2.0, traj.sample(2.0))
    np.testing.assert_allclose(r0.q, q, atol=1e-15)
    np.testing.assert_allclose(r0.dq, dq, atol=1e-14)
    np.testing.assert_allclose(r0.ddq, traj.sample(2.0).ddq, atol=1e-12)
    for t in (2.25, 2.5):
        r, d = blend(t, traj.sample(t)), traj.sample(t)
        for a, b in ((r.q, d.q), (r.dq, d.dq), (r.ddq, d.ddq)):
            np.testing.assert_allclose(a, b, atol=1e-12)
    h, t = 1e-5, 2.1
    mid, plus, minus = (blend(x, traj.sample(x)) for x in (t, t + h, t - h))
    np.testing.assert_allclose((plus.q - minus.q) / (2 * h), mid.dq, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose((plus.dq - minus.dq) / (2 * h), mid.ddq, rtol=1e-6, atol=1e-6)
    # a batch of three: runs 0 and 2 restarted at 2.0 s, run 1 never
    batch = RecoveryBlend(0.25)
    Q, dQ = np.stack([q, q + 0.01, q - 0.02]), np.stack([dq, dq, dq + 0.05])
    batch.restart(2.0, Q, dQ, traj.sample(2.0), np.array([True, False, True]))
    for b in (0, 2):
        alone = RecoveryBlend(0.25)
        alone.restart(2.0, Q[b], dQ[b], traj.sample(2.0))
        for x in (2.0, 2.1, 2.3):  # (at 2.3 s no run is recovering: the shared reference, (n,))
            mine, own = batch(x, traj.sample(x)), alone(x, traj.sample(x))
            np.testing.assert_allclose(np.broadcast_to(mine.q, Q.shape)[b], own.q, atol=1e-14)
            np.testing.assert_allclose(np.broadcast_to(mine.ddq, Q.shape)[b], own.ddq, atol=1e-10)
    np.testing.assert_array_equal(batch(2.1, traj.sample(2.1)).q[1], traj.sample(2.1).q)
    with pytest.raises(ConfigurationError, match="recovery_time"):
        RecoveryBlend(0.0)


# ------------------------------------------------------------------ learning metric
def test_learning_ratio_definition() -> None:
    t = np.linspace(0.0, 10.0, 101)
    f = np.stack([np.sin(t), np.cos(t)], axis=1)
    f_nom = 0.8 * f  # the nominal term misses 20 %
    f_hat = f_nom + 0.15 * f  # the network recovers 15 of the 20 points: ratio 0.25
    arrays = {"t": t, "q": np.zeros((101, 2)), "q_ref": np.zeros((101, 2)), "f": f, "f_hat": f_hat,
              "f_nominal": f_nom}
    result = SimulationResult(arrays, {})
    np.testing.assert_allclose(metrics.learning_ratio(result), 0.25, rtol=1e-12)
    del arrays["f_nominal"]
    assert metrics.learning_ratio(SimulationResult(arrays, {})) is None


# ------------------------------------------------------------------ closed loop
def scaled_plant(robot: SpaceRobot, mass: float, length: float) -> SpaceRobot:
    """Every arm link's mass and moments x ``mass``, its length (next joint's placement, CoM lever) x ``length``."""
    model = robot.model.copy()
    for j in range(2, model.njoints):
        body = model.inertias[j]
        model.inertias[j] = pin.Inertia(mass * body.mass, length * body.lever, mass * length**2 * body.inertia)
        if j + 1 < model.njoints:
            placement = model.jointPlacements[j + 1]
            model.jointPlacements[j + 1] = pin.SE3(placement.rotation, length * placement.translation)
    return SpaceRobot(model, name="scaled", source="test")


def _run(scenario: scenarios.Scenario, preset: str) -> SimulationResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return scenario.run(scenario.controller(preset), record_f=True, progress=False)


@pytest.fixture(scope="module")
def paper_pd() -> SimulationResult:
    scenario = scenarios.paper_two_link()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return scenario.run("pd", progress=False)


@pytest.mark.parametrize("preset", ["robust", "model_free"])
def test_generalizing_presets_meet_the_six_targets_on_the_paper_scenario(preset: str, paper_pd) -> None:
    scenario = scenarios.paper_two_link()
    result = _run(scenario, preset)
    desired = metrics.desired_torque(scenario.robot, scenario.trajectory, result["t"])
    report = metrics.within_limits(metrics.relative_figures(result, desired, paper_pd), PAPER_RUN_LIMITS)
    assert report["all"], report
    ratio = metrics.learning_ratio(result)
    if preset == "robust":
        assert ratio is not None and ratio.max() <= 0.5  # the network at least halves the nominal model's error
    else:
        assert ratio is None and scenario.controller(preset).nominal is None


def test_perturbed_plant_is_still_tracked() -> None:
    """+20 % masses and lengths on the TRUE plant, nominal unchanged: robust <= 5 mrad, model_free <= 10 mrad
    over [3, 10] s (the issue's floors for paths; the plant family's floor is the six targets)."""
    scenario = scenarios.paper_two_link()
    scenario.robot = scaled_plant(scenario.robot, 1.2, 1.2)
    for preset, bound in (("robust", 5e-3), ("model_free", 10e-3)):
        result = _run(scenario, preset)
        assert metrics.max_error(result).max() <= bound, preset


def test_robust_on_an_arm_with_continuous_joints() -> None:
    """Kinova (continuous joints: cos/sin in Pinocchio's configuration) on a base: the structured network works
    in joint coordinates q (n,), and the arm tracks within 1e-3 rad over [3, 10] s."""
    scenario = scenarios.arm_on_base("kinova")
    controller = scenario.controller("robust")
    assert controller.n == scenario.robot.n and scenario.robot.model.nq - 7 > scenario.robot.n
    result = _run(scenario, "robust")
    assert np.isfinite(result["tau"]).all() and metrics.max_error(result).max() <= 1e-3


def test_model_free_needs_no_model_but_a_stated_bound() -> None:
    scenario = scenarios.paper_two_link()
    controller = scenario.controller("model_free")
    assert controller.nominal is None and controller.feedforward is None
    assert "f_nominal" not in controller.log_names
    # eta and the robust cap follow the stated inertia bound (the paper scenario states one per joint)
    other = scenario.controller("model_free", inertia_min=1.0)
    assert other.eta == pytest.approx(model_free_options()["learning_rate"] * 1.0)
    np.testing.assert_allclose(controller.eta, model_free_options()["learning_rate"] * np.array(PAPER_INERTIA_BOUND))
