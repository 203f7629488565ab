"""Hostile runs (issue 23, items 2, 4, 6 and 10): frames of the world, user code that edits its arguments or
raises, carried bodies that diverge.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ffsr_pin
from conftest import build_robot, on_backend
from ffsr_pin import PDController, SimulationResult, SpaceRobot, check, config, scenarios, simulate
from ffsr_pin.control.task_space.observation import Observation, ObservationRequest, ObservingController, observe
from ffsr_pin.control.task_space.paths import LinePath, TaskTrajectory
from ffsr_pin.dynamics.wrenches import ConstantWrench, FunctionWrench
from ffsr_pin.exceptions import ControllerError, SimulationDiverged, UnknownFrameError
from ffsr_pin.model.scaling import with_payload
from ffsr_pin.sim.batch import simulate_batch
from ffsr_pin.sim.capture import capture
from ffsr_pin.sim.events import Capture, EventView, PayloadChange, TargetWithin, When
from ffsr_pin.sim.target import Target
from ffsr_pin.trajectories import CallableTrajectory, QuinticPointToPoint, Reference, SumOfSines, Trajectory

ROOT = Path(__file__).resolve().parents[1]


def two_link(t_final: float = 0.2) -> scenarios.Scenario:
    scenario = scenarios.paper_two_link()
    scenario.t_final = t_final
    return scenario


# ---------------------------------------------------------------------------- item 4: frames of the world
def assert_world_frame_refused(info: pytest.ExceptionInfo[UnknownFrameError], robot: SpaceRobot) -> None:
    message = str(info.value)
    assert "'universe' is fixed in the world" in message, message
    assert "valid frames: " in message and "end_effector" in message
    assert "universe" not in info.value.valid and "base" in info.value.valid


def test_the_world_frame_is_refused_by_every_frame_argument_of_a_run() -> None:
    scenario = two_link()
    robot = scenario.robot
    box = Target.box(5.0, [0.2, 0.2, 0.2], pose=[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    heavy = pin.Inertia.FromBox(200.0, 0.1, 0.1, 0.1)
    runs = {
        "wrench": {"wrenches": [ConstantWrench("universe", [50.0, 0, 0, 0, 0, 0])]},
        "payload": {"events": [PayloadChange(at=0.1, frame="universe", payload=heavy)]},
        "capture": {"events": [Capture(at=0.1, frame="universe")], "target": box},
        "trigger": {"events": [Capture(when=TargetWithin("universe", 0.5))], "target": box},
    }
    for name, options in runs.items():
        with pytest.raises(UnknownFrameError) as info:
            scenario.run("pd", **options)
        assert_world_frame_refused(info, robot), name


def test_the_world_frame_is_refused_by_every_frame_argument_of_the_library() -> None:
    robot = two_link().robot
    q_full, v = robot.full_configuration(np.zeros(robot.n)), np.zeros(robot.model.nv)
    calls = {
        "frame_id": lambda: robot.frame_id("universe"),
        "frame_index_0": lambda: robot.frame_id(0),
        "jacobian": lambda: robot.generalized_jacobian(np.zeros(robot.n), "universe"),
        "with_payload": lambda: with_payload(robot, "universe", pin.Inertia.FromBox(200.0, 0.1, 0.1, 0.1)),
        "capture": lambda: capture(robot, q_full, v, "universe", pin.Inertia.FromBox(1.0, 0.1, 0.1, 0.1),
                                   np.array([1.0, 0, 0, 0, 0, 0, 1]), np.zeros(6)),
        "observe": lambda: observe(robot, q_full, v, ["universe"]),
        "task_trajectory": lambda: TaskTrajectory(robot, "universe", LinePath([0.0, 0, 0], [0.1, 0, 0], 1.0), None,
                                                  np.zeros(robot.n), t_final=1.0),
        "check": lambda: check.check_robot(robot, frame="universe", states=1),
    }
    for name, call in calls.items():
        with pytest.raises(UnknownFrameError) as info:
            call()
        if name != "frame_index_0":
            assert_world_frame_refused(info, robot), name
        else:
            assert "'0' is fixed in the world" in str(info.value)
    assert robot.frame_id("base") == robot.model.getFrameId("base")  # the base moves with the robot


@pytest.mark.parametrize(("table", "key"), [
    ('[[wrench]]\nframe = "universe"\nkind = "constant"\nvalue = [50, 0, 0, 0, 0, 0]\n', "wrench[0].frame"),
])
def test_the_world_frame_in_a_scenario_file_is_refused_naming_the_key(tmp_path: Path, table: str, key: str) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text('[robot]\nurdf = "two_link"\n[controller]\nname = "pd"\n[trajectory]\nkind = "paper"\n'
                    "[simulation]\nduration = 0.5\ncontrol_period = 0.001\n" + table)
    with pytest.raises(ffsr_pin.FfsrPinError) as info:
        config.load_scenario(path)
    assert f"{key}: frame 'universe' is fixed in the world" in str(info.value)


def test_the_world_frame_of_a_scenario_event_is_refused_naming_the_key(tmp_path: Path) -> None:
    base = (ROOT / "examples" / "capture_target.toml").read_text()
    head = base[:base.index("[[event]]")]
    path = tmp_path / "scenario.toml"
    path.write_text(head + '[[event]]\nkind = "capture"\nframe = "universe"\ntime = 0.5\n'
                    "\n[simulation]\nduration = 1.0\ncontrol_period = 0.001\n")
    with pytest.raises(ffsr_pin.FfsrPinError) as info:
        config.scenario_from_spec(config.load_spec(path), base_dir=ROOT / "examples", source=path)
    assert "event[0].frame: frame 'universe' is fixed in the world" in str(info.value)


# ---------------------------------------------------------------------------- item 2: arguments edited in place
class Vandal(PDController):
    """A PD law that computes its torque, then scribbles over the state it was handed (and, with ``edit_ref``,
    over the reference)."""

    batchable = True
    edit_ref = False

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        tau = super().compute(t, q, dq, ref)
        q -= 1.0
        dq *= -3.0
        if self.edit_ref:
            ref.q[...] += 2.0
            ref.dq[...] = 0.0
            ref.ddq[...] = 7.0
        return tau


class RefVandal(Vandal):
    edit_ref = True


class Setpoint(Trajectory):
    """A user's trajectory that hands out the (writeable) arrays it keeps, every sample."""

    def __init__(self, q: np.ndarray) -> None:
        self.n = len(q)
        self.q, self.zero = q, np.zeros(len(q))

    def sample(self, t: float) -> Reference:
        return Reference(self.q, self.zero, self.zero)


COMPARED = ("q", "dq", "q_ref", "dq_ref", "ddq_ref", "tau", "base_position", "base_quaternion", "momentum")


def assert_same_run(result: SimulationResult, reference: SimulationResult) -> None:
    for name in COMPARED:
        np.testing.assert_array_equal(result[name], reference[name], err_msg=name)


@pytest.mark.parametrize("robot_name", ["two_link", "dual_arm"])  # flat joints (views of the state), continuous
def test_a_controller_that_edits_its_arguments_in_place_changes_neither_plant_nor_record(
        robot_files: dict[str, Path], robot_name: str) -> None:
    robot = build_robot(robot_name, robot_files)
    n = robot.n
    trajectory = SumOfSines(np.full((n, 1), 0.3), np.full((n, 1), 2.0))
    options = {"t_final": 0.2, "dt": 1e-3, "q0": np.full(n, 0.1)}
    honest = simulate(robot, PDController(n, Kp=20.0, Kd=5.0), trajectory, **options)
    vandal = simulate(robot, Vandal(n, Kp=20.0, Kd=5.0), trajectory, **options)
    assert_same_run(vandal, honest)
    assert vandal.meta["momentum_drift"] <= 1e-8


def test_a_controller_that_edits_its_reference_in_place_is_told_or_gets_a_copy() -> None:
    scenario = two_link()
    robot = scenario.robot
    # the library's trajectories hand out read-only samples: the edit is refused, saying why
    for trajectory in (scenario.trajectory, QuinticPointToPoint(np.zeros(2), np.ones(2), 0.1),
                       CallableTrajectory(lambda t: (np.ones(2), np.zeros(2), np.zeros(2)), 2)):
        with pytest.raises(ControllerError, match=r"raised ValueError at t = 0 s .*read-only.*ref\.q\.copy\(\)"):
            simulate(robot, RefVandal(2, Kp=20.0, Kd=5.0), trajectory, t_final=0.1, dt=1e-3)
    # a trajectory handing out arrays it keeps: the controller edits a copy, the setpoint and the record stay
    setpoint = np.array([0.3, -0.2])
    honest = simulate(robot, PDController(2, Kp=20.0, Kd=5.0), Setpoint(setpoint.copy()), t_final=0.1, dt=1e-3)
    user = Setpoint(setpoint.copy())
    vandal = simulate(robot, RefVandal(2, Kp=20.0, Kd=5.0), user, t_final=0.1, dt=1e-3)
    assert_same_run(vandal, honest)
    assert np.array_equal(user.q, setpoint) and not user.zero.any()


def test_a_batched_controller_that_edits_its_arguments_in_place_changes_no_plant() -> None:
    scenario = two_link()
    robots = [scenario.robot, with_payload(scenario.robot, "link2", pin.Inertia.FromBox(2.0, 0.1, 0.1, 0.1))]
    options = {"t_final": scenario.t_final, "dt": scenario.dt, "q0": np.array([[0.1, -0.2], [0.3, 0.0]])}
    honest = simulate_batch(robots, PDController(2, Kp=20.0, Kd=5.0).batched(2), scenario.trajectory, **options)
    vandal = simulate_batch(robots, Vandal(2, Kp=20.0, Kd=5.0).batched(2), scenario.trajectory, **options)
    for mine, theirs in zip(vandal, honest, strict=True):
        assert isinstance(mine, SimulationResult)
        assert_same_run(mine, theirs)  # type: ignore[arg-type]


class ObservingVandal(ObservingController):
    """A task-space-style law on the observation, then it scribbles over the observation (and, with
    ``edit_ref``, over the reference)."""

    observes = ObservationRequest(frames=("end_effector",))
    edit_ref = False

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        tau = 20.0 * (ref.q - obs.q) + 5.0 * (ref.dq - obs.dq) - 0.1 * obs.frame("end_effector").twist[:2]
        for array in (obs.q, obs.dq, obs.base_pose, obs.base_twist, obs.M, obs.bias,
                      obs.frame("end_effector").position, obs.frame("end_effector").twist):
            array[...] = np.nan
        for value in vars(ref).values() if self.edit_ref else ():
            if isinstance(value, np.ndarray):
                value[...] = 1e3
        return tau


def test_an_observing_controller_that_edits_its_observation_and_reference_changes_nothing() -> None:
    robot = two_link().robot
    q0 = np.array([0.4, 0.3])
    start = robot.joint_coordinates(robot.full_configuration(q0))
    pin.forwardKinematics(robot.model, robot.data, robot.full_configuration(q0))
    p0 = pin.updateFramePlacement(robot.model, robot.data, robot.frame_id("end_effector")).translation.copy()
    # a task reference whose joint reference is held after t = 0.1 s (its dq and ddq then share one array);
    # a short line, so that the IK follows it (a faster one is refused as unreachable)
    trajectory = TaskTrajectory(robot, "end_effector", LinePath(p0, p0 + [0.002, 0.001, 0.0], 0.1), None, start,
                                t_final=0.1)

    class Honest(ObservingVandal):
        def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
            return 20.0 * (ref.q - obs.q) + 5.0 * (ref.dq - obs.dq) - 0.1 * obs.frame("end_effector").twist[:2]

    options = {"t_final": 0.2, "dt": 1e-3, "q0": q0}
    honest = simulate(robot, Honest(2), trajectory, **options)
    vandal = simulate(robot, ObservingVandal(2), trajectory, **options)
    assert_same_run(vandal, honest)
    assert np.all(np.isfinite(vandal.q))
    # a task trajectory hands out read-only samples, as the library's joint trajectories: the edit is refused
    ref_vandal = ObservingVandal(2)
    ref_vandal.edit_ref = True
    with pytest.raises(ControllerError, match=r"raised ValueError at t = 0 s .*read-only.*ref\.q\.copy\(\)"):
        simulate(robot, ref_vandal, trajectory, **options)


def test_an_event_condition_that_edits_what_it_sees_changes_nothing() -> None:
    scenario = two_link()

    def vandal(view: EventView) -> bool:
        view.q_full[...] = 0.0
        view.v[...] = 1e3
        return False

    honest = scenario.run("pd")
    result = scenario.run("pd", events=[PayloadChange(when=When(vandal), frame="link2",
                                                      payload=pin.Inertia.FromBox(1.0, 0.1, 0.1, 0.1))])
    assert_same_run(result, honest)


# ---------------------------------------------------------------------------- item 10: a controller that raises
class FailsAt(PDController):
    """A PD law that raises at ``t >= when`` [s] (a user's bug halfway through a run)."""

    name = "fails_at"
    batchable = True

    def __init__(self, n: int, when: float) -> None:
        super().__init__(n, Kp=20.0, Kd=5.0)
        self.when = when

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        if t >= self.when - 1e-12:
            return np.linalg.inv(np.zeros((2, 2))) @ q  # raises LinAlgError
        return super().compute(t, q, dq, ref)


def test_a_controller_that_raises_stops_the_run_with_its_partial_result_name_and_time() -> None:
    scenario = two_link(1.0)
    with pytest.raises(ControllerError) as info:
        scenario.run(FailsAt(2, 0.5))
    error = info.value
    assert isinstance(error, SimulationDiverged) and error.quantity == "controller"
    assert error.time == pytest.approx(0.5) and error.controller == "fails_at"
    assert isinstance(error.error, np.linalg.LinAlgError) and error.__cause__ is error.error
    message = str(error)
    assert "controller 'fails_at' raised LinAlgError at t = 0.5 s (test_run_integrity.py:" in message
    assert ", in compute): Singular matrix" in message
    assert "Singular matrix" in message and "\n" not in message
    partial = error.partial
    rows = int(round(0.5 / scenario.dt))  # every sample before the one whose call raised
    assert isinstance(partial, SimulationResult) and len(partial.t) == rows
    reference = scenario.run(PDController(2, Kp=20.0, Kd=5.0))  # the same law, which does not raise
    for name in ("q", "dq", "tau", "momentum"):
        np.testing.assert_array_equal(partial[name], reference[name][:rows], err_msg=name)


def test_a_batched_controller_that_raises_carries_every_runs_partial_result() -> None:
    scenario = two_link(0.3)
    robots = [scenario.robot, scenario.robot]
    with pytest.raises(ControllerError) as info:
        simulate_batch(robots, FailsAt(2, 0.1).batched(2), scenario.trajectory, t_final=0.3, dt=scenario.dt)
    partial = info.value.partial
    rows = int(round(0.1 / scenario.dt))
    assert info.value.time == pytest.approx(0.1) and len(partial) == 2
    assert all(isinstance(p, SimulationResult) and len(p.t) == rows for p in partial)


# ---------------------------------------------------------------------------- item 6: a carried body diverges
def test_a_target_whose_motion_diverges_stops_the_run_with_the_partial_result() -> None:
    scenario = two_link(1.0)
    scenario.dt = 0.01  # 30 rad per step about two axes: the target's Runge-Kutta steps blow up within 0.1 s
    spinning = Target.of(10.0, [0.5, 1.0, 1.5], pose=[3.0, 0, 0, 0, 0, 0, 1.0], twist=[0, 0, 0, 3e3, 3e3, 1.0])
    with pytest.raises(SimulationDiverged) as info:
        scenario.run("pd", target=spinning)
    error = info.value
    assert error.quantity == "target" and "target" in str(error) and 0.0 < error.time < 1.0
    partial = error.partial
    assert isinstance(partial, SimulationResult)
    assert len(partial.t) == int(round(error.time / scenario.dt))  # every sample before the divergence
    assert np.isfinite(partial["target_pose"]).all() and np.isfinite(partial["momentum"]).all()


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_a_disturbance_or_wrench_function_that_edits_its_arguments_changes_no_plant(backend: str) -> None:
    scenario = two_link()
    robot = on_backend(scenario.robot, backend)

    def load(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return 0.1 * np.cos(t) * np.ones(2)

    def vandal_load(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        out = load(t, q, dq)
        q -= 1.0
        dq *= 2.0
        return out

    def push(t: float, q_full: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.2])

    def vandal_push(t: float, q_full: np.ndarray, v: np.ndarray) -> np.ndarray:
        out = push(t, q_full, v)
        q_full[:3] += 1.0
        v *= 2.0
        return out

    def run(disturbance: object, wrench: object) -> SimulationResult:
        return simulate(robot, PDController(2, Kp=20.0, Kd=5.0), scenario.trajectory, t_final=0.1, dt=1e-3,
                        disturbance=disturbance, wrenches=[FunctionWrench("link2", wrench)])

    assert_same_run(run(vandal_load, vandal_push), run(load, push))


def test_a_campaign_row_of_a_controller_that_raised_is_an_error_with_its_series() -> None:
    from ffsr_pin.campaign.batches import _finish_row, _new_row
    from ffsr_pin.campaign.options import RunOptions

    scenario = two_link(0.3)
    with pytest.raises(ControllerError) as info:
        scenario.run(FailsAt(2, 0.1))
    row = _finish_row(_new_row(0, "fails_at", 0, {}, "here"), info.value, RunOptions(save_series=True), 2, 0.0, 0.0)
    assert row["status"] == "error" and "controller 'fails_at' raised LinAlgError at t = 0.1 s" in row["reason"]
    assert row["_series"] is info.value.partial and not row["success"]
