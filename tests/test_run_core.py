"""The one run core (issue 21, item 2): the options object both loops and every caller share, and the guard
written once (a torque checked every period or only after a step that failed tells the same divergence).
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ffsr_pin import PDController, SimulationResult, scenarios, simulate
from ffsr_pin.campaign import batches
from ffsr_pin.campaign.options import RunOptions
from ffsr_pin.dynamics.wrenches import ConstantWrench
from ffsr_pin.exceptions import ConfigurationError, SimulationDiverged
from ffsr_pin.scenario.files.reader import load_scenario, load_spec, run_options
from ffsr_pin.sim.batch import simulate_batch
from ffsr_pin.sim.core import Guard
from ffsr_pin.sim.options import BATCHED, NAMES, SimOptions
from ffsr_pin.trajectories import Reference

ROOT = Path(__file__).resolve().parents[1]


def two_link(t_final: float = 0.1) -> scenarios.Scenario:
    scenario = scenarios.paper_two_link()
    scenario.t_final = t_final
    return scenario


# ---------------------------------------------------------------------------------------------- the options
@pytest.mark.parametrize(("options", "named"), [
    ({"integrator": "rk5"}, "integrator"), ({"substeps": 0}, "substeps"), ({"substeps": 1.5}, "substeps"),
    ({"max_torque": -1.0}, "max_torque"), ({"max_joint_velocity": math.nan}, "max_joint_velocity"),
    ({"record_f": "yes"}, "record_f"), ({"progress": 2}, "progress"), ({"callback": 3}, "callback"),
    ({"wrenches": 7}, "wrenches"), ({"integrater": "rk4"}, "integrater"),
])
def test_a_bad_option_is_refused_once_naming_it(options: dict[str, Any], named: str) -> None:
    with pytest.raises(ConfigurationError, match=named):
        SimOptions.from_mapping(options)
    with pytest.raises(ConfigurationError, match=named):  # as a campaign's options too
        RunOptions(simulate_options=options)


def test_the_options_are_the_keywords_of_both_loops_and_the_batched_ones_are_declared() -> None:
    """Every option is a keyword of simulate; the batched loop takes exactly those declared batched; the campaign's
    list is that declaration (not typed again)."""
    single = set(inspect.signature(simulate).parameters)
    batch = set(inspect.signature(simulate_batch).parameters)
    assert set(NAMES) <= single
    assert BATCHED == set(NAMES) & batch and BATCHED < set(NAMES)
    assert batches.BATCH_OPTIONS is BATCHED


def test_given_options_are_those_named_or_changed() -> None:
    """What a campaign's manifest records: the options named (even at their default), and those changed."""
    named = SimOptions.from_mapping({"integrator": "rk4", "substeps": 2})
    assert named.given() == {"integrator": "rk4", "substeps": 2}
    assert SimOptions(max_torque=40.0).given() == {"max_torque": 40.0}
    assert SimOptions().given() == {}
    assert named.merged({"record_f": True}).given() == {"integrator": "rk4", "substeps": 2, "record_f": True}
    push = ConstantWrench("base", [1.0, 0, 0, 0, 0, 0])
    assert SimOptions(wrenches=[push]).not_batched() == ["wrenches"] and SimOptions(wrenches=[]).not_batched() == []


def test_an_options_object_runs_as_its_keywords() -> None:
    scenario = two_link()
    common = {"t_final": scenario.t_final, "dt": scenario.dt, "disturbance": scenario.disturbance}
    keywords = {"integrator": "rk2", "substeps": 2, "record_f": True, "max_torque": 1e4}
    by_keywords = simulate(scenario.robot, scenario.controller("robust"), scenario.trajectory, **common, **keywords)
    by_object = simulate(scenario.robot, scenario.controller("robust"), scenario.trajectory, **common,
                         options=SimOptions(**keywords))
    default = simulate(scenario.robot, scenario.controller("robust"), scenario.trajectory, **common)
    assert sorted(by_keywords.arrays) == sorted(by_object.arrays) and "f" in by_object.arrays
    for key, array in by_keywords.arrays.items():
        np.testing.assert_array_equal(by_object.arrays[key], array, err_msg=key)
    assert not np.array_equal(default.q, by_object.q)  # the options did change the run
    assert by_object.meta["integrator"] == "rk2" and by_object.meta["substeps"] == 2
    with pytest.raises(ConfigurationError, match="not both .*substeps"):
        simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, **common, substeps=2,
                 options=SimOptions())
    with pytest.raises(ConfigurationError, match="does not take .*wrenches"):
        simulate_batch([scenario.robot], scenario.controller("pd").batched(1), scenario.trajectory,
                       t_final=0.1, dt=scenario.dt,
                       options=SimOptions(wrenches=[ConstantWrench("base", [1.0, 0, 0, 0, 0, 0])]))


def test_a_scenario_files_options_travel_with_its_scenario(tmp_path: Path) -> None:
    """The file's [simulation] options and [[wrench]] tables are the scenario's own: Scenario.run applies them
    without the caller passing them again, and a campaign over a Python scenario carrying them runs alone."""
    text = (ROOT / "examples" / "paper_two_link.toml").read_text().replace("duration = 10.0", "duration = 0.1")
    text = text.replace('integrator = "rk4"', 'integrator = "rk2"')
    text += '\n[[wrench]]\nframe = "base"\nkind = "constant"\nvalue = [0.0, 0.0, 0.0, 0.0, 0.0, 50.0]\n'
    path = tmp_path / "pushed.toml"
    path.write_text(text)
    scenario = load_scenario(path)
    assert scenario.options.integrator == "rk2" and len(scenario.options.wrenches) == 1
    file_options = run_options(load_spec(path))
    assert list(scenario.options.given()) == [name for name in NAMES if name in file_options]
    own = scenario.run("pd")
    passed = scenario.run("pd", **run_options(load_spec(path)))
    plain = scenario.run("pd", integrator="rk4", wrenches=())
    np.testing.assert_array_equal(own.q, passed.q)
    assert own.meta["integrator"] == "rk2" and own.meta.get("external_wrenches") is True
    assert not np.allclose(own.q, plain.q, rtol=0, atol=1e-9)
    why = batches.alone_reason(scenario, RunOptions(), vectorize=8)
    assert why is not None and "wrenches" in why


# ---------------------------------------------------------------------------------------------- the guard
class NaNAt(PDController):
    """A PD law whose torque becomes NaN at ``t >= when`` [s] (of run ``row`` only, in a batch)."""

    name = "nan_at"
    batchable = True

    def __init__(self, n: int, when: float, row: int = 0) -> None:
        super().__init__(n, Kp=20.0, Kd=5.0)
        self.when, self.row = when, row

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        tau = np.array(super().compute(t, q, dq, ref), dtype=float)
        if t >= self.when - 1e-12:
            if tau.ndim == 2:
                tau[self.row] = math.nan
            else:
                tau[:] = math.nan
        return tau


@pytest.mark.parametrize("when", [0.05, 0.1])  # within the run, and at its last sample (no step follows it)
def test_a_nan_torque_is_the_torques_divergence_whether_checked_every_period_or_after_the_step(when: float) -> None:
    scenario = two_link(0.1)
    assert not Guard((2,), math.inf, 1e3, "x", limits=False).every_period  # the two paths below are both taken
    assert Guard((2,), 1e300, 1e3, "x", limits=False).every_period
    errors = []
    for bound in (math.inf, 1e300):
        with pytest.raises(SimulationDiverged) as info:
            scenario.run(NaNAt(2, when), max_torque=bound)
        errors.append(info.value)
    rows = int(round(when / scenario.dt))
    for error in errors:
        assert error.quantity == "tau" and error.time == pytest.approx(when), str(error)
        assert isinstance(error.partial, SimulationResult) and len(error.partial.t) == rows
    for key, array in errors[0].partial.arrays.items():
        np.testing.assert_array_equal(errors[1].partial.arrays[key], array, err_msg=key)
    # a batch: the run whose torque is NaN stops alone, told as the torque's, with the same partial result
    outcomes = {}
    for bound in (math.inf, 1e300):
        outcomes[bound] = simulate_batch([scenario.robot] * 3, NaNAt(2, when, row=1).batched(3), scenario.trajectory,
                                         t_final=scenario.t_final, dt=scenario.dt, max_torque=bound)
    for bound, (first, stopped, third) in outcomes.items():
        assert isinstance(stopped, SimulationDiverged) and stopped.quantity == "tau", bound
        assert stopped.time == pytest.approx(when) and len(stopped.partial.t) == rows
        assert isinstance(first, SimulationResult) and isinstance(third, SimulationResult)
    lazy, checked = outcomes[math.inf][1].partial, outcomes[1e300][1].partial  # type: ignore[union-attr]
    for key, array in lazy.arrays.items():
        np.testing.assert_array_equal(checked.arrays[key], array, err_msg=key)


# ---------------------------------------------------------------------------------------------- release beside capture
def test_a_release_undoes_a_capture_of_a_target_moving_with_the_frame() -> None:
    """A target that already moves rigidly with the grasp frame is captured with no impulse; releasing it at the same
    instant gives back its pose and twist, the robot's inertia and velocity, and keeps the momentum."""
    import pinocchio as pin

    from ffsr_pin.sim.capture import capture, release

    robot = scenarios.paper_two_link().robot
    rng = np.random.default_rng(4)
    q_full = pin.integrate(robot.model, pin.neutral(robot.model), rng.normal(size=robot.model.nv))
    v = rng.normal(size=robot.model.nv)
    frame = robot.end_effector_frame
    frame_id = robot.frame_id(frame)
    pin.forwardKinematics(robot.model, robot.data, q_full)
    oMf = pin.SE3(pin.updateFramePlacement(robot.model, robot.data, frame_id))
    fMt = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.05, 0.1, -0.02]))
    inertia = pin.Inertia.FromBox(5.0, 0.2, 0.3, 0.4)
    frame_twist = pin.Motion(pin.computeFrameJacobian(robot.model, robot.data, q_full, frame_id, pin.LOCAL) @ v)
    pose, twist = pin.SE3ToXYZQUAT(oMf * fMt), fMt.actInv(frame_twist).vector
    held = capture(robot, q_full, v, frame, inertia, pose, twist)
    np.testing.assert_allclose(held.velocity_jump, 0.0, atol=1e-10)
    assert abs(held.energy_lost) < 1e-10
    let_go = release(held.robot, q_full, held.v, frame, held.placement, inertia)
    np.testing.assert_allclose(let_go.pose, pose, atol=1e-12)
    np.testing.assert_allclose(let_go.twist, twist, atol=1e-10)
    np.testing.assert_allclose(let_go.momentum_after, let_go.momentum_before, atol=1e-10)
    assert let_go.robot.total_mass == pytest.approx(robot.total_mass, rel=1e-12)
    np.testing.assert_allclose(pin.crba(let_go.robot.model, let_go.robot.data, q_full),
                               pin.crba(robot.model, robot.data, q_full), atol=1e-10)
