"""benchmarks/study_generalization.py: a smoke test of ``--quick`` (default run) and checks of its parts (slow).

The splice of the payload family is checked against an unspliced run: with the
same plant on both sides, a memoryless controller must reproduce the straight
run (the second half starts from the first's final state), and an adaptive one
must carry its state over (no reset at the splice).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ffsr_pin import scenarios

PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "study_generalization.py"


@pytest.fixture(scope="module")
def study():  # noqa: ANN201 - the module object
    spec = importlib.util.spec_from_file_location("study_generalization", PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    if str(PATH.parent) not in sys.path:
        sys.path.insert(0, str(PATH.parent))  # its neighbour benchmarks/acceptance.py, as when run as a script
    sys.modules["study_generalization"] = module  # the process pool pickles its functions by module name
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def arms(study):  # noqa: ANN001, ANN201 - benchmarks/study_arms.py, imported by the study from beside it
    return sys.modules["study_arms"]


def test_quick_study_writes_its_table_and_raw_figures(study, tmp_path: Path) -> None:  # noqa: ANN001
    pytest.importorskip("distributed")
    pytest.importorskip("pyarrow")
    out = tmp_path / "study"
    assert study.main(["--quick", "--out", str(out), "--families", "paper,payload,plant", "--presets", "pd,robust",
                       "--workers", "1"]) == 0
    data = json.loads((out / "study.json").read_text())
    runs = data["runs"]
    assert data["meta"]["mode"] == "quick" and data["meta"]["plant_samples"] == 2
    counts = {f: sum(r["family"] == f for r in runs) for f in ("paper", "payload", "plant")}
    assert counts == {"paper": 2, "payload": 2, "plant": 4}  # cases x presets
    assert all(r["status"] == "ok" and set(r["passed"]) == set(study.TARGET_KEYS) for r in runs)
    plant = [r for r in runs if r["family"] == "plant"]
    assert {r["params"]["sample"] for r in plant} == {0, 1}
    assert all(r["params"]["link_length_scale_1"] != 1.0 for r in plant)  # lengths are part of the family
    text = (out / "table.md").read_text()
    for family in ("paper", "payload", "plant"):
        for preset in ("pd", "robust"):
            assert f"| {family} | {preset} |" in text
    assert (out / "raw" / "plant.json").exists()
    assert not list((out / "plant_store").glob("*/series"))  # the series are scored, then removed


@pytest.mark.slow
def test_splice_with_the_same_plant_reproduces_the_straight_run(study) -> None:  # noqa: ANN001
    scenario = dataclasses.replace(scenarios.paper_two_link(), t_final=0.4)
    options = {"record_f": False, "progress": False}
    straight = scenario.run(scenario.controller("pd"), **options)
    spliced, status, _ = study.payload_run(scenario, scenario.controller("pd"), 0.2, options, heavy=scenario.robot)
    assert status == "ok"
    np.testing.assert_allclose(spliced["t"], straight["t"], rtol=0, atol=1e-12)
    for key in ("q", "dq", "tau", "base_position"):
        np.testing.assert_allclose(spliced[key], straight[key], rtol=0, atol=1e-9, err_msg=key)


@pytest.mark.slow
def test_splice_carries_the_adaptive_state_over(study) -> None:  # noqa: ANN001
    scenario = dataclasses.replace(scenarios.paper_two_link(), t_final=0.4)
    options = {"record_f": True, "progress": False}
    # "paper": its lambda-hat moves from the start ("robust"'s stays in its dead zone on this scenario)
    straight = scenario.run(scenario.controller("paper"), **options)
    spliced, _, _ = study.payload_run(scenario, scenario.controller("paper"), 0.2, options, heavy=scenario.robot)
    lam, lam_spliced = straight["lambda_hat"], spliced["lambda_hat"]
    k = int(round(0.2 / scenario.dt))
    step = np.abs(np.diff(lam[k - 5:k + 5])).max()  # the largest one-period change of lambda-hat near the splice
    # one extra adaptation step at the splice (compute is called twice at t = 0.2 s), never a reset to lambda0
    assert abs(lam_spliced[k] - lam[k]) <= 2.0 * step + 1e-12
    assert abs(lam_spliced[k] - lam[0]) > 10.0 * step


@pytest.mark.slow
def test_quintic_moves_rest_at_each_goal_and_have_exact_derivatives(study) -> None:  # noqa: ANN001
    path = study.quintic_moves(2, 3, 10.0)
    h = 1e-6
    for t in np.linspace(0.0, 10.0, 401):
        ref, before, after = path.sample(t), path.sample(t - h), path.sample(t + h)
        np.testing.assert_allclose(ref.dq, (after.q - before.q) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(ref.ddq, (after.dq - before.dq) / (2 * h), atol=1e-4)
    for move in path.moves:  # at rest at both ends of every move
        for t in (move.t0, move.t0 + move.duration):
            assert np.abs(path.sample(t).dq).max() < 1e-12
    assert np.allclose(path.sample(0.0).q, 0.0) and path.moves[-1].t0 + path.moves[-1].duration < 10.0


def test_issue20_parts(arms) -> None:  # noqa: ANN001
    """The chirp's derivatives (central differences), the torque steps, the one-period measurement delay, the
    hand-written spatial arm, and that every arm/stress case builds."""
    chirp = arms.Chirp(np.array([0.0, 0.5]), np.array([0.6, 0.5]), np.array([0.7, 0.7]), np.array([0.2, 0.2]))
    h = 1e-5
    for t in (0.0, 3.3, 9.0):
        r, up, down = chirp.sample(t), chirp.sample(t + h), chirp.sample(t - h)
        np.testing.assert_allclose(r.dq, (up.q - down.q) / (2 * h), rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(r.ddq, (up.dq - down.dq) / (2 * h), rtol=1e-7, atol=1e-7)
    steps = arms.TorqueSteps([4.0, 7.0], np.array([[1.0, 2.0], [3.0, 4.0]]))
    assert steps(3.9, None, None).tolist() == [0.0, 0.0] and steps(4.0, None, None).tolist() == [1.0, 2.0]
    assert steps(9.0, None, None).tolist() == [3.0, 4.0]

    class Echo(arms.Controller):
        def compute(self, t, q, dq, ref):  # noqa: ANN001, ANN202
            return np.concatenate([q, dq])[:2]

    delayed = arms.MeasurementDelay(Echo(2, dt=1e-3), 1)
    seen = [delayed.compute(0.0, np.array([k, 0.0]), np.zeros(2), None)[0] for k in range(4)]
    assert seen == [0.0, 0.0, 1.0, 2.0]  # the first sample until one has passed, then one period late
    arm = arms.spatial_arm()
    assert arm.n == 3 and np.array(arm.model.effortLimit[6:]).tolist() == [60.0, 60.0, 30.0]
    for family in ("arm_spatial3", "delay1", "friction", "spin", "chirp", "torque_steps", "limits_0.9"):
        case = arms.build_arm_case(family, 0, 0)
        start = case.scenario.trajectory.sample(0.0)
        if family in ("arm_spatial3", "chirp"):  # paths that start in motion, the robot on them
            assert np.abs(start.dq).max() > 0.05
            np.testing.assert_array_equal(case.scenario.dq0, start.dq)


def test_the_quiet_window_and_the_limits_cases(arms) -> None:  # noqa: ANN001
    """The quiet window counts only samples of [3 s, end] with nothing over the limit in the previous 0.3 s; the
    limits families' cases past the first are seeded +/-30 % plants (the first is the paper scenario)."""
    dt = 0.01
    t = np.arange(0.0, 5.0 + dt / 2, dt)
    over = np.zeros(len(t), dtype=bool)
    over[int(round(3.5 / dt))] = True  # one clipped sample at 3.5 s
    quiet = arms.quiet_samples(over, t, dt)
    assert not quiet[t < 3.0 - 1e-9].any()
    assert quiet[(t >= 3.0 - 1e-9) & (t < 3.5 - 1e-9)].all()  # before the clip
    assert not quiet[(t >= 3.5 - 1e-9) & (t <= 3.8 + 1e-9)].any()  # the clip and the 0.3 s after it
    assert quiet[t > 3.8 + 1e-9].all()
    paper, second, again = (arms.build_arm_case("limits_0.9", k, 0) for k in (0, 1, 1))
    assert paper.scenario.robot.total_mass == scenarios.paper_two_link().robot.total_mass
    assert second.scenario.robot.total_mass != paper.scenario.robot.total_mass and second.limit_factor == 0.9
    assert again.scenario.robot.total_mass == second.scenario.robot.total_mass  # seeded
    # a run clipped all the time measures nothing and does not meet the floor
    row = {"status": "ok", "family": "limits_0.9", "preset": "robust", "weight_ratio": 1.0,
           "quiet_error": float("nan")}
    assert not arms.arm_success(row) and arms.arm_success({**row, "quiet_error": 1e-3})
