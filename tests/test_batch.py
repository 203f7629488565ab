"""Runs stepped together (ffsr_pin.sim.batch) against the same runs one at a time (ffsr_pin.sim.loop).

The reference is the single-run simulator: every run of a batch must equal its own single run to
rounding (rtol 1e-9), on both dynamics backends, for every batchable preset, with the campaign's
perturbations (plant, initial state, disturbance amplitude, sensor noise, delay); a run that
diverges stops alone with the single run's time, reason and partial result.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import on_backend
from ffsr_pin import SpaceRobot, simulate
from ffsr_pin.campaign import batches
from ffsr_pin.campaign.options import NONDETERMINISTIC_COLUMNS, RunOptions
from ffsr_pin.campaign.scenario import resolve_scenario_and_options
from ffsr_pin.campaign.statistics import stepping, stepping_text
from ffsr_pin.control import adaptation, rbf, regressors, robust_terms, shaping
from ffsr_pin.disturbances import BoundedRandom, Friction, PaperDisturbance, RowwiseLoad, stacked_load
from ffsr_pin.exceptions import ConfigurationError, FeatureUnavailable, SimulationDiverged
from ffsr_pin.scenario.perturbation import (
    NOISE_CHUNK,
    PerturbedController,
    Uncertainty,
    draw_sample,
    perturbed_batch_controller,
    perturbed_controller,
    perturbed_scenario,
)
from ffsr_pin.scenario.presets import Scenario, paper_two_link
from ffsr_pin.sim.batch import simulate_batch
from ffsr_pin.trajectories import Reference
from urdf_factory import random_chain_urdf

RTOL = 1e-9
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: Arrays whose values are rounding noise around zero (zero total momentum): compared absolutely [kg m/s, kg m^2/s].
ABSOLUTE = {"momentum": 1e-12}
BATCHABLE = ["paper", "robust", "model_free", "nn_nominal", "pd", "computed_torque"]


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return replace(paper_two_link(), t_final=0.3)


def assert_same_run(single: Any, batched: Any) -> None:
    assert sorted(single.arrays) == sorted(batched.arrays)
    for key, expected in single.arrays.items():
        got = batched.arrays[key]
        assert got.shape == expected.shape, key
        scale = max(float(np.abs(expected).max(initial=0.0)), 1e-300)
        atol = ABSOLUTE.get(key, RTOL * scale)
        np.testing.assert_allclose(got, expected, rtol=RTOL, atol=atol, err_msg=key)
    for key in ("steps", "dt", "t_final", "integrator", "controller", "robot"):
        assert single.meta[key] == batched.meta[key], key


def run_both(scenario: Scenario, name: str, count: int, backend: str, uncertainty: Uncertainty | None = None,
             **options: Any) -> tuple[list[Any], list[Any]]:
    uncertainty = Uncertainty() if uncertainty is None else uncertainty
    samples = [draw_sample(scenario.robot, uncertainty, 3, i) for i in range(count)]
    plants = [perturbed_scenario(scenario, s) for s in samples]
    robots = [on_backend(p.robot, backend) for p in plants]
    singles = []
    for robot, plant, sample in zip(robots, plants, samples, strict=True):
        controller = perturbed_controller(scenario.controller(name), sample)
        try:
            singles.append(simulate(robot, controller, scenario.trajectory, t_final=scenario.t_final, dt=scenario.dt,
                                    disturbance=copy.deepcopy(plant.disturbance), q0=plant.q0, dq0=plant.dq0,
                                    **options))
        except SimulationDiverged as error:
            singles.append(error)
    controller = perturbed_batch_controller(scenario.controller(name), samples)
    outcomes = simulate_batch(robots, controller, scenario.trajectory, t_final=scenario.t_final, dt=scenario.dt,
                              disturbances=[copy.deepcopy(p.disturbance) for p in plants],
                              q0=np.array([p.q0 for p in plants]), dq0=np.array([p.dq0 for p in plants]), **options)
    return singles, outcomes


@pytest.mark.parametrize("name", BATCHABLE)
def test_every_run_of_a_batch_equals_its_single_run(scenario: Scenario, name: str, backend: str) -> None:
    singles, outcomes = run_both(scenario, name, 3, backend)
    for single, batched in zip(singles, outcomes, strict=True):
        assert isinstance(single, type(batched))
        assert_same_run(single, batched)


def test_a_batch_of_one_is_the_single_run(scenario: Scenario) -> None:
    singles, outcomes = run_both(scenario, "robust", 1, "compiled")
    assert_same_run(singles[0], outcomes[0])


def test_substeps_and_another_integrator_match(scenario: Scenario, backend: str) -> None:
    singles, outcomes = run_both(scenario, "pd", 2, backend, integrator="rk3", substeps=2)
    for single, batched in zip(singles, outcomes, strict=True):
        assert_same_run(single, batched)


def test_a_run_that_diverges_stops_alone(scenario: Scenario, backend: str) -> None:
    # a huge disturbance amplitude on sample 1 only: that run diverges, the others must not notice
    samples = [draw_sample(scenario.robot, Uncertainty.none(), 0, i) for i in range(3)]
    plants = [perturbed_scenario(scenario, s) for s in samples]
    plants[1] = replace(plants[1], disturbance=PaperDisturbance(1e9, reading="sum"))
    robots = [on_backend(p.robot, backend) for p in plants]
    singles = []
    for robot, plant in zip(robots, plants, strict=True):
        try:
            singles.append(simulate(robot, scenario.controller("pd"), scenario.trajectory, t_final=scenario.t_final,
                                    dt=scenario.dt, disturbance=plant.disturbance, q0=plant.q0, dq0=plant.dq0))
        except SimulationDiverged as error:
            singles.append(error)
    assert isinstance(singles[1], SimulationDiverged) and not isinstance(singles[0], SimulationDiverged)
    outcomes = simulate_batch(robots, scenario.controller("pd").batched(3), scenario.trajectory,
                              t_final=scenario.t_final, dt=scenario.dt, disturbances=[p.disturbance for p in plants],
                              q0=np.array([p.q0 for p in plants]), dq0=np.array([p.dq0 for p in plants]))
    assert isinstance(outcomes[1], SimulationDiverged)
    assert (outcomes[1].time, outcomes[1].quantity, str(outcomes[1])) == \
        (singles[1].time, singles[1].quantity, str(singles[1]))
    assert_same_run(singles[1].partial, outcomes[1].partial)
    for b in (0, 2):
        assert_same_run(singles[b], outcomes[b])


def test_continuous_joints_are_unwrapped_per_run() -> None:
    # Kinova has continuous joints: coordinates are unwrapped per run along the run
    robot = SpaceRobot.from_example_robot("kinova")
    from ffsr_pin.control.baselines import PDController
    from ffsr_pin.trajectories import SumOfSines

    n = robot.n
    trajectory = SumOfSines(np.zeros((n, 1)), np.ones((n, 1)))  # rest at zero; the gains are weak
    twins = [SpaceRobot(robot.model.copy(), name=robot.name, validate=False) for _ in range(2)]
    q0, dq0 = np.array([np.full(n, 3.0), np.full(n, -3.0)]), np.array([np.full(n, 2.0), np.full(n, -1.5)])
    gains = {"Kp": 1e-4, "Kd": 1e-4}
    singles = [simulate(r, PDController(n, **gains), trajectory, t_final=0.2, dt=1e-3, q0=q, dq0=v)
               for r, q, v in zip(twins, q0, dq0, strict=True)]
    outcomes = simulate_batch(twins, PDController(n, **gains).batched(2), trajectory, t_final=0.2, dt=1e-3,
                              q0=q0, dq0=dq0)
    assert np.abs(singles[0].arrays["q"]).max() > np.pi  # the test reaches past the wrap
    for single, batched in zip(singles, outcomes, strict=True):
        assert_same_run(single, batched)


def test_robots_of_a_batch_must_share_a_topology(scenario: Scenario, tmp_path: Any) -> None:
    path = tmp_path / "chain.urdf"
    path.write_text(random_chain_urdf(3))
    chain = SpaceRobot.from_urdf(path)
    with pytest.raises(ConfigurationError, match="topology"):
        simulate_batch([scenario.robot, chain], scenario.controller("pd").batched(2), scenario.trajectory,
                       t_final=0.01, dt=1e-3)


def test_a_controller_must_be_a_batch_of_the_right_size(scenario: Scenario) -> None:
    with pytest.raises(ConfigurationError, match="batch of 2"):
        simulate_batch([scenario.robot] * 2, scenario.controller("pd"), scenario.trajectory, t_final=0.01, dt=1e-3)
    with pytest.raises(ConfigurationError, match="batch of 2"):
        simulate_batch([scenario.robot] * 2, scenario.controller("pd").batched(3), scenario.trajectory,
                       t_final=0.01, dt=1e-3)


def test_a_law_without_array_form_says_so() -> None:
    from ffsr_pin.control.base import Controller

    class Custom(Controller):
        def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
            return np.zeros(self.n)

    with pytest.raises(FeatureUnavailable, match="no batched form"):
        Custom(2).batched(4)


# ------------------------------------------------------------------ parts: row b of a batch equals one run
def test_noise_and_delay_of_each_run_match_across_a_noise_chunk(scenario: Scenario) -> None:
    n, runs, periods = 2, 3, NOISE_CHUNK + 20  # across a refill of the pre-drawn noise
    rng = np.random.default_rng(1)
    q, dq = rng.standard_normal((periods, runs, n)), rng.standard_normal((periods, runs, n))
    settings = [(1e-3, 0.0, 0), (0.0, 2e-3, 2), (1e-3, 1e-2, 1)]
    singles = [PerturbedController(scenario.controller("pd"), noise_q=a, noise_dq=b, delay=d, seed=[7, i])
               for i, (a, b, d) in enumerate(settings)]
    batch = PerturbedController(scenario.controller("pd").batched(runs), noise_q=[s[0] for s in settings],
                                noise_dq=[s[1] for s in settings], delay=[s[2] for s in settings],
                                seed=[[7, i] for i in range(runs)])
    ref = scenario.trajectory.sample(0.0)
    for k in range(periods):
        together = batch.compute(k * 1e-3, q[k], dq[k], ref)
        for b, single in enumerate(singles):
            np.testing.assert_array_equal(together[b], single.compute(k * 1e-3, q[k, b], dq[k, b], ref))


def test_the_old_per_period_noise_draws_are_reproduced(scenario: Scenario) -> None:
    # the reference: one draw of n normals for q, then n for dq, per period (the wrapper's definition)
    controller = PerturbedController(scenario.controller("pd"), noise_q=0.1, noise_dq=0.2, seed=[1, 2, 1])
    reference_rng = np.random.default_rng([1, 2, 1])
    ref = Reference(np.zeros(2), np.zeros(2), np.zeros(2))
    for k in range(NOISE_CHUNK + 5):
        nq, ndq = 0.1 * reference_rng.standard_normal(2), 0.2 * reference_rng.standard_normal(2)
        expected = -(controller.inner.Kp @ nq + controller.inner.Kd @ ndq)
        np.testing.assert_allclose(controller.compute(k * 1e-3, np.zeros(2), np.zeros(2), ref), expected, rtol=1e-14,
                                   atol=1e-15)


@pytest.mark.parametrize("parts", [
    [PaperDisturbance(0.1), PaperDisturbance(0.3), PaperDisturbance(0.0)],
    [PaperDisturbance(0.1, "sum"), PaperDisturbance(0.2, "sum")],
    [Friction([0.1, 0.2], 0.3), Friction(0.5, [0.0, 1.0])],
    [PaperDisturbance(0.1) + Friction(0.2), PaperDisturbance(0.4) + Friction(0.1, 0.2)],
    [BoundedRandom(0.5, 2, seed=1), BoundedRandom(0.2, 2, seed=2)],  # no array form: row by row
    [PaperDisturbance(0.1), None, Friction(0.1)],
])
def test_a_stacked_load_equals_each_runs_load(parts: list[Any]) -> None:
    rng = np.random.default_rng(0)
    q, dq = rng.standard_normal((len(parts), 2)), rng.standard_normal((len(parts), 2))
    load = stacked_load(parts)
    for t in (0.0, 0.37, 1.9):
        together = load(t, q, dq)
        assert together.shape == q.shape and together.flags.c_contiguous and together.dtype == float
        for b, part in enumerate(parts):
            expected = np.zeros(2) if part is None else part(t, q[b], dq[b])
            np.testing.assert_array_equal(together[b], expected)
    assert isinstance(stacked_load([BoundedRandom(0.5, 2, seed=1)] * 2), RowwiseLoad)
    assert stacked_load([None, None]) is None


def test_each_part_of_the_law_computes_per_run_what_it_computes_alone() -> None:
    rng = np.random.default_rng(5)
    runs, n = 4, 2
    network = rbf.RBFNetwork(rng.uniform(-1, 1, (n, 5, 3)), rng.uniform(0.5, 1.5, (n, 5)), scale=[1.0, 2.0, 3.0],
                             bias=True)
    x = rng.standard_normal((runs, n, 3))
    together = network(x)
    for b in range(runs):
        np.testing.assert_allclose(together[b], network(x[b]), rtol=1e-14)
    structured = regressors.StructuredRegressor(n, -np.ones(n), np.ones(n), points=3, acceleration_scale=2.0,
                                                velocity_scale=0.5)
    q, dq, dq_r, ddq_r = (rng.standard_normal((runs, n)) for _ in range(4))
    phi = structured(q, dq, None, None, dq_r, ddq_r, None)  # type: ignore[arg-type]
    theta = rng.standard_normal((runs, structured.features, n))
    s = rng.standard_normal((runs, n))
    for law in (adaptation.WeightLaw(3.0, "e", 0.2, theta_max=4.0, normalization=0.5),
                adaptation.WeightLaw(3.0, "sigma", 0.2), adaptation.WeightLaw(1.0)):
        stepped, norms = law.step(theta, phi, s, 1e-3)
        for b in range(runs):
            alone = structured(q[b], dq[b], None, None, dq_r[b], ddq_r[b], None)  # type: ignore[arg-type]
            np.testing.assert_allclose(phi[b], alone, rtol=1e-14)
            one, size = law.step(theta[b], alone, s[b], 1e-3)
            np.testing.assert_allclose(stepped[b], one, rtol=1e-13, atol=1e-15)
            assert norms[b] == pytest.approx(size, rel=1e-13)
    lambda_law = adaptation.LambdaLaw(8.0, dead_zone=0.5, leakage=0.1, lambda_max=40.0)
    lam, rho_ = rng.uniform(0, 50, runs), robust_terms.rho(q, dq)
    lam[2] = 0.0  # a = 0: no robust term
    grow = np.array([True, False, True, True])
    stepped_lambda = lambda_law.step(lam, rho_, s, 1e-2, grow=grow)
    term = robust_terms.RobustTerm(gain_max=30.0, omega_min=0.05)
    tau_rc = term(s, rho_, lam, 0.01)
    for b in range(runs):
        assert rho_[b] == pytest.approx(robust_terms.rho(q[b], dq[b]), rel=1e-15)
        alone = lambda_law.step(float(lam[b]), float(rho_[b]), s[b], 1e-2, grow=bool(grow[b]))
        assert stepped_lambda[b] == pytest.approx(alone, rel=1e-14)
        np.testing.assert_allclose(tau_rc[b], term(s[b], float(rho_[b]), float(lam[b]), 0.01), rtol=1e-14)
    assert not tau_rc[2].any()
    d0, v0 = rng.standard_normal((runs, n)), rng.standard_normal((runs, n))
    coefficients = shaping.quintic_to_rest(d0, v0, np.array([0.3, -0.2]), 1.5)
    for b in range(runs):
        np.testing.assert_allclose(coefficients[:, b], shaping.quintic_to_rest(d0[b], v0[b], np.array([0.3, -0.2]),
                                                                               1.5), rtol=1e-12, atol=1e-14)


# ------------------------------------------------------------------ campaigns: the same rows either way
def test_vectorized_campaign_rows_equal_one_at_a_time(scenario: Scenario) -> None:
    work = [(i, ["robust", "pd"]) for i in range(4)]
    options = RunOptions(tracking_window=(0.1, 0.3), learning_window=(0.1, 0.3))
    alone = batches.run_batch(scenario, Uncertainty(), 11, work, options, vectorize=1)
    together = batches.run_batch(scenario, Uncertainty(), 11, work, options, vectorize=3)
    assert [(r["sample"], r["controller"]) for r in alone] == [(r["sample"], r["controller"]) for r in together]
    for a, b in zip(alone, together, strict=True):
        assert a["status"] == b["status"] == "ok"
        # groups of 3 of 4 samples: the last one alone in its group (and saying so)
        assert a["stepped"] == 1 and b["stepped"] == (3 if b["sample"] < 3 else 1)
        assert b["alone_reason"] == (None if b["sample"] < 3 else batches.ONLY_RUN)
        for key, value in a.items():
            if key in NONDETERMINISTIC_COLUMNS:
                continue
            if isinstance(value, float):
                # momentum_drift is a relative drift at the rounding level: equal to rounding, absolutely
                atol = 1e-12 if key == "momentum_drift" else 0.0
                assert b[key] == pytest.approx(value, rel=RTOL, abs=atol), key
            else:
                assert b[key] == value, key


def test_a_campaign_with_an_unbatchable_law_runs_it_one_at_a_time(scenario: Scenario,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from ffsr_pin.control.baselines import PDController

    work = [(0, ["pd"]), (1, ["pd"])]
    options = RunOptions(tracking_window=(0.1, 0.3), learning_window=(0.1, 0.3))
    together = batches.run_batch(scenario, Uncertainty(), 0, work, options, vectorize=2)
    monkeypatch.setattr(PDController, "batchable", False)  # as a user's law with no array form
    with pytest.raises(FeatureUnavailable):
        scenario.controller("pd").batched(2)
    fallback = batches.run_batch(scenario, Uncertainty(), 0, work, options, vectorize=2)
    for a, b in zip(together, fallback, strict=True):
        assert a["status"] == b["status"] == "ok"
        assert b["rms_error_1"] == pytest.approx(a["rms_error_1"], rel=RTOL)
        assert (a["stepped"], a["alone_reason"]) == (2, None)
        assert b["stepped"] == 1 and "no batched form" in b["alone_reason"] and "'pd'" in b["alone_reason"]
    assert stepping([r["stepped"] for r in fallback], [r["alone_reason"] for r in fallback]) == (
        0, {fallback[0]["alone_reason"]: 2})


def test_record_f_of_a_batch_equals_each_single_run(scenario: Scenario, backend: str) -> None:
    singles, outcomes = run_both(scenario, "robust", 3, backend, record_f=True)
    for single, batched in zip(singles, outcomes, strict=True):
        assert "f" in batched.arrays
        assert_same_run(single, batched)
    with pytest.raises(ConfigurationError, match="record_f"):
        run_both(scenario, "pd", 1, backend, record_f=True)  # pd has no Lambda


def spy_on_batches(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The sizes of the batches campaign.run_batch hands to simulate_batch."""
    sizes: list[int] = []

    def spy(robots: Any, *args: Any, **kwargs: Any) -> Any:
        sizes.append(len(robots))
        return simulate_batch(robots, *args, **kwargs)

    monkeypatch.setattr(batches, "simulate_batch", spy)
    return sizes


@pytest.mark.parametrize("record_f", [False, True])
def test_a_campaign_of_a_scenario_file_steps_its_runs_together(monkeypatch: pytest.MonkeyPatch,
                                                              record_f: bool) -> None:
    """A file always states its [simulation] options (record_f among them): they must not send the runs one at a
    time (the batched path is asserted, not only equal rows), and f is recorded when the file asks for it."""
    path = EXAMPLES / "paper_two_link.toml"
    scenario, file_options = resolve_scenario_and_options(path)
    assert file_options["record_f"] is False and file_options["integrator"] == "rk4"
    scenario = replace(scenario, t_final=0.3)
    options = RunOptions(tracking_window=(0.1, 0.3), learning_window=(0.1, 0.3),
                         simulate_options={**file_options, "record_f": record_f})
    work = [(i, ["robust", "pd"] if not record_f else ["robust"]) for i in range(3)]
    sizes = spy_on_batches(monkeypatch)
    together = batches.run_batch(scenario, Uncertainty(), 5, work, options, vectorize=3)
    assert sizes == [3] * len(work[0][1])
    assert [(r["stepped"], r["alone_reason"]) for r in together] == [(3, None)] * len(together)
    alone = batches.run_batch(scenario, Uncertainty(), 5, work, options, vectorize=1)
    assert sizes == [3] * len(work[0][1])  # --vectorize 1: simulate, run by run
    assert {r["alone_reason"] for r in alone} == {batches.alone_reason(scenario, options, 1)}
    for a, b in zip(alone, together, strict=True):
        assert a["status"] == b["status"] == "ok"
        assert (a["model_error_1"] is not None) == (record_f and a["controller"] == "robust")
        for key, value in a.items():
            if isinstance(value, float) and key not in NONDETERMINISTIC_COLUMNS:
                atol = 1e-12 if key == "momentum_drift" else 0.0
                assert b[key] == pytest.approx(value, rel=RTOL, abs=atol), key


def test_a_campaign_says_why_its_runs_were_not_stepped_together(scenario: Scenario,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from ffsr_pin.wrenches import ConstantWrench

    sizes = spy_on_batches(monkeypatch)
    push = ConstantWrench("base", [0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    options = RunOptions(tracking_window=(0.1, 0.3), learning_window=(0.1, 0.3),
                         simulate_options={"wrenches": [push], "integrator": "rk4"})
    rows = batches.run_batch(scenario, Uncertainty(), 0, [(0, ["pd"]), (1, ["pd"])], options, vectorize=2)
    assert sizes == [] and [r["stepped"] for r in rows] == [1, 1]
    why = "simulate option wrenches not taken by the batched loop"
    assert rows[0]["alone_reason"] == rows[1]["alone_reason"] == why
    together, alone = stepping([r["stepped"] for r in rows], [r["alone_reason"] for r in rows])
    assert stepping_text(together, alone) == (
        "0 stepped together, 2 one at a time (2: simulate option wrenches not taken by the batched loop)")
    # three runs in groups of two: the last one is alone in its group, and says so
    rows = batches.run_batch(scenario, Uncertainty(), 0, [(i, ["pd"]) for i in range(3)], RunOptions(), vectorize=2)
    assert sizes == [2, 1] and [r["stepped"] for r in rows] == [2, 2, 1]
    assert rows[2]["alone_reason"] == batches.ONLY_RUN
    assert stepping_text(*stepping([r["stepped"] for r in rows], [r["alone_reason"] for r in rows])) == (
        f"2 stepped together, 1 one at a time (1: {batches.ONLY_RUN})")
