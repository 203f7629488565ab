r"""The adaptation laws (:mod:`ffsr_pin.control.adaptation`), every branch against an independent computation.

References, none of which calls the laws' own arithmetic:

* one explicit Euler step written element by element (loops over features ``f`` and joints ``i``) from the
  laws' formulas: :math:`\dot{\hat\theta}_{fi} = \eta_n \varphi_{r(i) f} s_i - \mu_{fi}` with
  :math:`\eta_n = \eta / \max(1, \nu_n \lVert\varphi\rVert_F^2 / p)` (``p`` feature rows), then the radial
  projection onto :math:`\lVert\hat\theta\rVert_F \le \theta_{max}`;
* exact flows of the linear parts (the e- and sigma-modifications with no features, the leakage with no
  growth, :math:`\omega`'s decay), approached by many Euler steps;
* a batch of runs against each run stepped alone, with batches built so that every batch-only branch changes
  the result: runs inside AND outside the projection ball, feature rows of different sizes on either side of
  the normalization's cap, gates open and closed with the error well outside the dead zone, runs clipped at
  0 and at :math:`\lambda_{max}`.

Tolerances: 1e-13 relative for one step against its element-wise form (a few roundings), 1e-12 relative for
the batch against single runs, and the Euler error bound ``O(dt)`` stated where a flow is approached.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ffsr_pin.control.adaptation import LambdaLaw, OmegaLaw, WeightLaw, batched_weights
from ffsr_pin.control.regressors import KroneckerFeatures
from ffsr_pin.exceptions import ConfigurationError

STEP = 1e-13


def reference_weight_step(law: WeightLaw, theta: np.ndarray, phi: np.ndarray, s: np.ndarray,
                          dt: float) -> tuple[np.ndarray, float]:
    """One step of the weight law from its formula, element by element (plain Python floats)."""
    features, joints = theta.shape
    rows = phi.shape[0]
    power = sum(float(phi[r, f]) ** 2 for r in range(rows) for f in range(features))
    etas = [float(x) for x in np.broadcast_to(law.eta, (joints,))]  # a number or one per joint
    nus = [float(x) for x in np.broadcast_to(law.normalization, (joints,))]  # likewise
    s_norm = math.sqrt(sum(float(x) ** 2 for x in s))
    new = np.empty_like(theta)
    for f in range(features):
        for i in range(joints):
            row = 0 if rows == 1 else i
            eta = etas[i] / max(1.0, nus[i] * power / rows)
            mu = {"none": 0.0, "sigma": law.gain * theta[f, i],
                  "e": etas[i] * law.gain * s_norm * theta[f, i]}[law.modification]
            new[f, i] = theta[f, i] + dt * (eta * phi[row, f] * s[i] - mu)
    size = math.sqrt(sum(float(x) ** 2 for x in new.ravel()))
    if size > law.theta_max:
        new, size = new * (law.theta_max / size), law.theta_max
    return new, size


def close(actual: np.ndarray, reference: np.ndarray, rtol: float = STEP) -> None:
    np.testing.assert_allclose(actual, reference, rtol=rtol, atol=rtol * np.abs(reference).max())


# ------------------------------------------------------------------ the weight law, one run
LAWS = {
    "gradient": WeightLaw(40.0),
    "sigma": WeightLaw(40.0, "sigma", 2.0),
    "e": WeightLaw(40.0, "e", 0.3),
    "e, normalized": WeightLaw(40.0, "e", 0.3, normalization=0.5),
    "normalized": WeightLaw(40.0, normalization=0.5),
    # per joint, nu_i times the features' power (about 7) on either side of 1: joint 0 untouched, 1 and 2 capped
    "normalized per joint": WeightLaw(40.0, normalization=np.array([0.02, 0.5, 5.0])),
    "normalized per joint, all capped": WeightLaw(40.0, normalization=np.array([0.5, 1.0, 5.0])),
    "e, normalized per joint": WeightLaw(np.array([40.0, 4.0, 400.0]), "e", 0.3,
                                         normalization=np.array([0.5, 0.02, 5.0])),
    "projected": WeightLaw(40.0, "e", 0.3, theta_max=1.0),
}


@pytest.mark.parametrize("rows", [1, 3], ids=["shared", "per joint"])
@pytest.mark.parametrize("name", list(LAWS))
def test_one_step_of_the_weight_law_is_its_formula(name: str, rows: int) -> None:
    """Every modification, with and without normalization and projection, shared and per-joint features."""
    rng = np.random.default_rng(11)
    law = LAWS[name]
    features, joints, dt = 7, 3, 2e-2
    theta, phi, s = rng.normal(size=(features, joints)), rng.normal(size=(rows, features)), rng.normal(size=joints)
    new, size = law.step(theta, phi, s, dt)
    expected, expected_size = reference_weight_step(law, theta, phi, s, dt)
    close(new, expected)
    assert size == pytest.approx(expected_size, rel=STEP)
    acting = np.asarray(law.normalization) * float(np.vdot(phi, phi)) / rows > 1.0
    if np.ndim(law.normalization):  # per joint: some joints normalized and some not, or all (the two branches)
        assert acting.all() if "all capped" in name else acting.any() and not acting.all()
    elif law.normalization:  # the case is one where the normalization acts (else it tests nothing)
        assert acting
    if law.theta_max < math.inf:
        assert np.linalg.norm(theta + dt * law.rate(theta, phi, s)) > law.theta_max  # projected, not inside


def test_the_e_modification_is_the_exact_decay_at_rate_eta_nu_norm_s() -> None:
    r"""No features: :math:`\dot{\hat\theta} = -\eta\nu\lVert s\rVert\hat\theta`, whose flow is
    :math:`\hat\theta_0 e^{-\eta\nu\lVert s\rVert t}`; Euler steps approach it to ``O(dt)``. Two values of
    :math:`\eta` (a law that dropped it would decay at the same rate for both)."""
    rng = np.random.default_rng(12)
    theta0, s = rng.normal(size=(5, 2)), np.array([0.3, -0.4])  # |s| = 0.5
    for eta in (2.0, 8.0):
        law, nu, t, steps = WeightLaw(eta, "e", 0.25), 0.25, 1.0, 4000
        theta = theta0
        for _ in range(steps):
            theta, _ = law.step(theta, np.zeros((1, 5)), s, t / steps)
        rate = eta * nu * 0.5
        flow = theta0 * math.exp(-rate * t)
        close(theta, flow, rtol=rate ** 2 * (t / steps) * t)  # Euler's global error <= (rate^2 dt t) |theta_0|


def test_the_sigma_modification_is_the_exact_decay_at_rate_sigma() -> None:
    theta0 = np.random.default_rng(13).normal(size=(4, 2))
    law, t, steps = WeightLaw(40.0, "sigma", 1.5), 1.0, 4000
    theta = theta0
    for _ in range(steps):
        theta, _ = law.step(theta, np.zeros((1, 4)), np.array([2.0, -1.0]), t / steps)
    close(theta, theta0 * math.exp(-1.5 * t), rtol=1.5 ** 2 * (t / steps) * t)


def test_the_normalization_caps_eta_times_the_mean_row_power() -> None:
    r"""With ``p`` feature rows the effective gain is :math:`\eta / \max(1, \nu_n \lVert\varphi\rVert_F^2 / p)`:
    the product of gain and mean row power is capped at :math:`\eta / \nu_n`, small features are untouched.
    Measured as the ratio of two steps (normalized / not), which is the effective gain over :math:`\eta`."""
    rng = np.random.default_rng(14)
    features, joints, eta, nu, dt = 6, 3, 10.0, 1.0, 1e-3
    theta, s = np.zeros((features, joints)), rng.normal(size=joints)
    direction = rng.normal(size=(joints, features))
    for mean_power in (0.5, 2.0, 4.0, 40.0):  # nu * mean row power 0.5 (untouched) .. 40 (capped)
        # three rows: nu * total power exceeds 1 in every case, nu * mean row power in the last three
        phi = direction * math.sqrt(mean_power * joints / float(np.vdot(direction, direction)))
        plain, _ = WeightLaw(eta).step(theta, phi, s, dt)
        normed, _ = WeightLaw(eta, normalization=nu).step(theta, phi, s, dt)
        gain = eta * float(np.vdot(normed, plain) / np.vdot(plain, plain))
        close(normed, plain * gain / eta)
        assert gain == pytest.approx(eta / max(1.0, nu * mean_power), rel=1e-12)
        assert gain * mean_power <= eta / nu * (1 + 1e-12) or nu * mean_power <= 1.0


def test_the_projection_keeps_a_step_inside_and_scales_one_outside_onto_the_ball() -> None:
    law = WeightLaw(1.0, theta_max=2.0)
    inside = np.full((2, 2), 0.5)  # norm 1
    kept, size = law.project(inside)
    np.testing.assert_array_equal(kept, inside)
    assert size == pytest.approx(1.0)
    outside = np.full((2, 2), 3.0)  # norm 6
    scaled, size = law.project(outside)
    close(scaled, outside / 3.0)
    assert size == 2.0


def test_the_weight_law_refuses_what_it_cannot_mean() -> None:
    for bad in ({"eta": -1.0}, {"eta": 1.0, "gain": -0.1}, {"eta": 1.0, "theta_max": 0.0},
                {"eta": 1.0, "normalization": -1.0}, {"eta": 1.0, "normalization": np.array([0.1, -1.0])},
                {"eta": 1.0, "modification": "bogus"}):
        with pytest.raises(ConfigurationError):
            WeightLaw(**bad)  # type: ignore[arg-type]


# ------------------------------------------------------------------ the weight law, a batch of runs
@pytest.mark.parametrize("nu", [0.1, (0.02, 0.1, 0.5)], ids=["one nu", "nu per joint"])
@pytest.mark.parametrize("rows", [1, 3], ids=["shared", "per joint"])
def test_a_batch_step_is_each_run_stepped_alone(rows: int, nu: float | tuple[float, ...]) -> None:
    """Runs chosen so that each batch branch matters: the normalization acts on some runs and not on others
    (per joint: on some joints of a run and not on others), the ball contains some runs and not others, the
    e-modification sees different errors."""
    rng = np.random.default_rng(15)
    runs, features, joints, dt = 6, 5, 3, 5e-2
    law = WeightLaw(20.0, "e", 0.3, theta_max=2.0, normalization=np.asarray(nu) if np.ndim(nu) else nu)
    phi = rng.normal(size=(runs, rows, features)) * np.array([0.3, 0.5, 3.0, 4.0, 0.4, 5.0])[:, None, None]
    theta = batched_weights(rng.normal(size=(features, joints)) * 0.3, runs)
    theta[3] *= 8.0  # starts outside the ball
    s = rng.normal(size=(runs, joints)) * np.array([0.1, 1.0, 0.2, 2.0, 0.05, 0.4])[:, None]
    stepped, norms = law.step(theta, phi, s, dt)
    alone = [law.step(np.ascontiguousarray(theta[b]), phi[b], s[b], dt) for b in range(runs)]
    for b in range(runs):
        close(stepped[b], alone[b][0], rtol=1e-12)
        assert norms[b] == pytest.approx(alone[b][1], rel=1e-12)
    capped = np.multiply.outer(np.einsum("bpf,bpf->b", phi, phi) / rows, law.normalization) > 1.0  # (B,) or (B, n)
    if np.ndim(nu):
        assert (capped.any(axis=1) & ~capped.all(axis=1)).any()  # a run with joints on either side of the cap
    projected = np.array([np.linalg.norm(theta[b] + dt * law.rate(theta[b], phi[b], s[b])) > law.theta_max
                          for b in range(runs)])
    assert capped.any() and not capped.all() and projected.any() and not projected.all()


def test_a_batch_of_unbounded_weights_is_not_projected() -> None:
    rng = np.random.default_rng(16)
    theta = batched_weights(rng.normal(size=(4, 2)) * 100.0, 3)
    new, norms = WeightLaw(1.0).project(theta)
    np.testing.assert_array_equal(new, theta)
    close(norms, np.linalg.norm(theta, axis=(1, 2)))


def test_batched_weights_are_copies_with_the_features_innermost() -> None:
    theta = np.arange(12.0).reshape(4, 3)
    batch = batched_weights(theta, 2)
    assert batch.shape == (2, 4, 3) and batch.strides[-2] == batch.itemsize
    for b in range(2):
        np.testing.assert_array_equal(batch[b], theta)
    batch[0, 0, 0] = -1.0
    assert batch[1, 0, 0] == 0.0 and theta[0, 0] == 0.0  # own storage per run


# ------------------------------------------------------------------ lambda-hat and omega
def test_one_step_of_the_lambda_law_is_its_formula() -> None:
    law = LambdaLaw(gamma1=8.0, dead_zone=0.05, leakage=0.5, lambda_max=40.0)
    s = np.array([0.3, 0.4])  # |s| = 0.5
    assert law.step(10.0, 2.0, s, 1e-3) == pytest.approx(10.0 + 1e-3 * (8.0 * 2.0 * 0.45 - 0.5 * 10.0), rel=STEP)
    assert law.step(10.0, 2.0, 0.01 * s, 1e-3) == pytest.approx(10.0 * (1 - 0.5e-3), rel=STEP)  # dead zone
    assert law.step(10.0, 2.0, s, 1e-3, grow=False) == pytest.approx(10.0 * (1 - 0.5e-3), rel=STEP)  # gate shut
    assert law.step(39.9999, 2.0, 100 * s, 1.0) == 40.0  # clipped at lambda_max
    assert law.step(1.0, 2.0, 0.0 * s, 3.0) == 0.0  # the leakage does not push it below 0


def test_the_leakage_is_the_exact_decay_at_rate_gamma_l() -> None:
    law, t, steps = LambdaLaw(gamma1=8.0, leakage=0.7), 2.0, 4000
    lam = 5.0
    for _ in range(steps):
        lam = law.step(lam, 1.0, np.array([3.0, 4.0]), t / steps, grow=False)
    assert lam == pytest.approx(5.0 * math.exp(-0.7 * t), rel=0.7 ** 2 * (t / steps) * t)


def test_a_batch_lambda_step_is_each_run_stepped_alone() -> None:
    """Gates open and closed, with errors well outside the dead zone (a closed gate changes the result);
    runs clipped at 0 and at lambda_max."""
    law = LambdaLaw(gamma1=8.0, dead_zone=0.5, leakage=0.1, lambda_max=40.0)
    lam = np.array([10.0, 10.0, 39.0, 0.01, 20.0])
    rho_ = np.array([1.0, 2.0, 3.0, 0.5, 1.5])
    s = np.array([[3.0, 4.0], [3.0, 4.0], [30.0, 40.0], [0.0, 0.0], [0.1, 0.1]])  # |s| 5, 5, 50, 0, 0.14
    grow = np.array([True, False, True, True, False])
    dt = 1.0
    stepped = law.step(lam, rho_, s, dt, grow=grow)
    for b in range(len(lam)):
        assert stepped[b] == pytest.approx(law.step(float(lam[b]), float(rho_[b]), s[b], dt, grow=bool(grow[b])),
                                           rel=1e-14)
    assert stepped[1] == pytest.approx(9.0) and stepped[0] > 10.0  # the gate matters here
    assert stepped[2] == 40.0 and stepped[3] == pytest.approx(0.01 * 0.9)
    assert np.all(law.step(lam, rho_, s, 20.0, grow=np.zeros(5, bool)) == 0.0)  # leakage clipped at 0


def test_omega_decays_exactly_and_stops_at_its_floor() -> None:
    assert OmegaLaw(0.1).step(1.0, 2.0) == pytest.approx(math.exp(-0.2), rel=1e-15)
    omega = 1.0
    for _ in range(10):
        omega = OmegaLaw(0.1).step(omega, 0.2)
    assert omega == pytest.approx(math.exp(-0.2), rel=1e-14)  # a flow: steps compose exactly
    assert OmegaLaw(0.1, omega_min=0.5).step(0.6, 100.0) == 0.5


# ------------------------------------------------------------------ factored (Kronecker) features, one run
@pytest.mark.parametrize("joints", [1, 2, 3, 7])
@pytest.mark.parametrize("name", list(LAWS))
def test_a_step_with_factored_features_is_the_formula_on_their_product(name: str, joints: int) -> None:
    r"""Features :math:`\varphi = \psi\otimes u` kept as their factors (``KroneckerFeatures``: the structured
    network of one run) step the weights as the element-wise formula on the product :math:`\varphi`, in place
    in the law's layout (``theta.T`` C-contiguous), and from any other layout into a copy."""
    rng = np.random.default_rng(joints)
    base = LAWS[name]
    psi, u, dt = rng.uniform(0.5, 1.0, size=5), 2.0 * rng.normal(size=joints + joints**2 + 1), 2e-2
    phi = np.multiply.outer(psi, u).reshape(1, -1)
    power = float(np.vdot(phi, phi))
    # per joint: nu_i |phi|^2 from 5 (capped) to 0.2 (untouched)
    normalization = base.normalization if np.ndim(base.normalization) == 0 else np.geomspace(5.0, 0.2, joints) / power
    law = WeightLaw(40.0 * rng.uniform(0.5, 2.0, size=joints), base.modification, base.gain, base.theta_max,
                    normalization)  # per-joint eta (the presets' inertia-aware scaling)
    theta, s = rng.normal(size=(phi.shape[1], joints)), rng.normal(size=joints)
    expected, expected_size = reference_weight_step(law, theta, phi, s, dt)
    stored = np.array(theta.T, order="C").T  # a copy in the law's layout: updated in place
    new, size = law.step(stored, KroneckerFeatures(psi, u), s, dt)
    close(new, expected)
    assert size == pytest.approx(expected_size, rel=STEP)
    assert np.shares_memory(new, stored) == (size < law.theta_max)  # projected: scaled into a new array
    if law.theta_max == math.inf:
        close(stored, expected)
    if joints > 1:  # another layout (one column is both): the step works on a copy, the argument is left alone
        c_ordered = np.array(theta, order="C")
        new, _ = law.step(c_ordered, KroneckerFeatures(psi, u), s, dt)
        close(new, expected)
        np.testing.assert_array_equal(c_ordered, theta)
    if np.any(law.normalization):  # the case is one where the normalization acts (else it tests nothing)
        assert np.any(np.asarray(law.normalization) * power > 1.0)
