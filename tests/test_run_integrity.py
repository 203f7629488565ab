"""Hostile runs (issue 23, items 2, 4, 6 and 10): frames of the world, user code that edits its arguments or
raises, carried bodies that diverge.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ffsr_pin
from ffsr_pin import SpaceRobot, check, config, scenarios
from ffsr_pin.control.task_space.observation import observe
from ffsr_pin.control.task_space.paths import LinePath, TaskTrajectory
from ffsr_pin.dynamics.wrenches import ConstantWrench
from ffsr_pin.exceptions import UnknownFrameError
from ffsr_pin.model.scaling import with_payload
from ffsr_pin.sim.capture import capture
from ffsr_pin.sim.events import Capture, PayloadChange, TargetWithin
from ffsr_pin.sim.target import Target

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
