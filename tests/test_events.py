"""Events during a run (issue 14, item 2): payload change, switch, the events record, scenario files.

References: a robot with the payload added here by ``pin.Inertia`` arithmetic and its centroidal momentum
(``pin.computeCentroidalMomentum``); the joint-space inertia identity ``H' = H + J^T I_p J``; the sample
rule stated in :mod:`ffsr_pin.sim.events`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ffsr_pin
from ffsr_pin import SpaceRobot, config, metrics, plots, scenarios
from ffsr_pin.exceptions import ConfigurationError, ShapeError, UnknownFrameError
from ffsr_pin.model.scaling import with_payload
from ffsr_pin.sim.events import Capture, PayloadChange, Release, Switch, TargetWithin, When
from ffsr_pin.sim.target import Target
from ffsr_pin.trajectories import QuinticPointToPoint, SumOfSines

ROOT = Path(__file__).resolve().parents[1]


def world_momentum(model: pin.Model, q_full: np.ndarray, v: np.ndarray) -> np.ndarray:
    data = model.createData()
    hg = pin.computeCentroidalMomentum(model, data, q_full, v).vector
    return np.concatenate((hg[:3], hg[3:] + np.cross(data.com[0], hg[:3])))


def payload_inertia() -> pin.Inertia:
    return pin.Inertia(3.0, np.array([0.1, 0.05, 0.0]), np.diag([0.02, 0.03, 0.04]))


def test_with_payload_adds_the_payload_inertia_seen_through_the_frame_jacobian(robot: SpaceRobot) -> None:
    rng = np.random.default_rng(1)
    frame = robot.end_effector_frame
    heavier = with_payload(robot, frame, payload_inertia())
    assert (heavier.model.nq, heavier.model.nv, heavier.model.nframes) == (robot.model.nq, robot.model.nv,
                                                                          robot.model.nframes)
    q_full = robot.full_configuration(rng.uniform(-1, 1, robot.n))
    data = robot.model.createData()
    J = pin.computeFrameJacobian(robot.model, data, q_full, robot.frame_id(frame), pin.LOCAL)
    H = pin.crba(robot.model, data, q_full)
    H_new = pin.crba(heavier.model, heavier.model.createData(), q_full)
    assert np.allclose(H_new, H + J.T @ payload_inertia().matrix() @ J, rtol=0, atol=1e-10 * np.abs(H).max())
    back = with_payload(heavier, frame, payload_inertia(), remove=True)
    joint = robot.model.frames[robot.frame_id(frame)].parentJoint
    assert np.allclose(back.model.inertias[joint].matrix(), robot.model.inertias[joint].matrix(), atol=1e-12)
    assert robot.model.inertias[joint].mass != heavier.model.inertias[joint].mass  # the original is untouched


def test_removing_more_than_the_body_has_is_refused_naming_it() -> None:
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    with pytest.raises(ffsr_pin.InvalidRobotError, match="joint2 with the payload removed"):
        with_payload(robot, "end_effector", pin.Inertia(50.0, np.zeros(3), np.eye(3)), remove=True)


def test_a_payload_change_keeps_the_joint_state_and_the_momentum(robot: SpaceRobot) -> None:
    """Across a payload change with no impulse: q and dq continuous, momentum conserved to 1e-10 (checked
    with the centroidal momenta of the two robots, the second built here), the base twist recomputed."""
    n = robot.n
    rng = np.random.default_rng(5)
    momentum0 = rng.normal(size=6) * 0.5
    frame = robot.end_effector_frame
    dt = 1e-3
    at = 0.05
    result = ffsr_pin.simulate(robot, ffsr_pin.PDController(n, Kp=1.0, Kd=0.5), SumOfSines(
        0.05 * np.ones((n, 1)), np.ones((n, 1))), t_final=0.1, dt=dt, q0=0.1 * np.ones(n), dq0=0.2 * np.ones(n),
        momentum0=momentum0, events=[PayloadChange(at=at, frame=frame, payload=payload_inertia())])
    [event] = result.events
    assert event["kind"] == "payload" and abs(event["time"] - at) < 1e-12
    k = int(round(at / dt))
    details = event["details"]
    v_before, v_after = np.array(details["velocity_before"]), np.array(details["velocity_after"])
    assert np.array_equal(v_before[6:], v_after[6:])  # joint rates continuous
    assert np.array_equal(result.dq[k], v_after[6:])
    assert not np.allclose(v_before[:6], v_after[:6])  # the base twist took the change
    q_full = robot.full_configuration(result.q[k], np.concatenate((result.base_position[k], result.base_quaternion[k])))
    heavier = pin.Model(robot.model)
    joint = heavier.frames[heavier.getFrameId(frame)].parentJoint
    heavier.inertias[joint] = heavier.inertias[joint] + heavier.frames[heavier.getFrameId(frame)].placement.act(
        payload_inertia())
    before, after = world_momentum(robot.model, q_full, v_before), world_momentum(heavier, q_full, v_after)
    assert np.linalg.norm(after - before) <= 1e-10 * np.linalg.norm(before)
    assert np.linalg.norm(before - momentum0) <= 1e-9 * np.linalg.norm(momentum0)
    assert np.abs(result.momentum - momentum0).max() <= 1e-9 * np.linalg.norm(momentum0)
    # the joint coordinates run on continuously (one step across the event, like the steps around it)
    steps = np.abs(np.diff(result.q, axis=0)).max(axis=1)
    assert steps[k - 1] <= 2 * max(steps[k - 2], steps[k])


def two_link() -> scenarios.Scenario:
    scenario = scenarios.paper_two_link()
    scenario.t_final = 1.0
    return scenario


def test_time_events_fire_at_the_first_sample_at_or_after_their_time_in_order() -> None:
    scenario = two_link()
    events = [PayloadChange(at=0.2504, frame="link1", payload=payload_inertia()),
              PayloadChange(at=0.1, frame="link2", payload=payload_inertia()),  # armed late: fires at once
              Switch(at=0.6, trajectory=QuinticPointToPoint(np.zeros(2), np.array([0.3, 0.2]), 0.3, 0.6))]
    result = scenario.run("pd", events=events)
    times = [e["time"] for e in result.events]
    assert times == pytest.approx([0.251, 0.251, 0.6], abs=1e-12)
    assert result.events[2]["details"]["trajectory"] == "QuinticPointToPoint"
    k = int(round(0.6 / scenario.dt))
    assert np.allclose(result.q_ref[k - 1], scenario.trajectory.sample(0.599).q)
    assert np.allclose(result.q_ref[-1], [0.3, 0.2])


def test_a_switched_controller_takes_over_and_a_condition_fires_once() -> None:
    scenario = two_link()
    pd = scenario.controller("pd")
    stiff = ffsr_pin.PDController(2, Kp=200.0, Kd=40.0)
    seen: list[float] = []

    def late(view) -> bool:
        seen.append(view.t)
        return view.t >= 0.3

    result = scenario.run(pd, events=[Switch(when=When(late, "late"), controller=stiff)])
    assert [e["time"] for e in result.events] == pytest.approx([0.3])
    assert result.events[0]["details"]["trigger"] == {"condition": "late"}
    assert max(seen) == pytest.approx(0.3)  # checked once per control period until it held
    k = int(round(0.3 / scenario.dt))
    e, de = result.q_ref[k] - result.q[k], result.dq_ref[k] - result.dq[k]
    assert np.allclose(result.tau[k], 200.0 * e + 40.0 * de)


def test_events_survive_save_and_load_and_old_files_load_without_them(tmp_path: Path) -> None:
    scenario = two_link()
    result = scenario.run("pd", events=[PayloadChange(at=0.5, frame="link2", payload=payload_inertia())])
    loaded = ffsr_pin.SimulationResult.load(result.save(tmp_path / "run.npz"))
    assert loaded.events == result.events and loaded.events[0]["kind"] == "payload"
    plain = ffsr_pin.SimulationResult(dict(result.arrays), dict(result.meta))  # as a file from before events
    assert ffsr_pin.SimulationResult.load(plain.save(tmp_path / "old.npz")).events == []
    np.savez(tmp_path / "bare.npz", **{k: v for k, v in result.arrays.items()})
    assert ffsr_pin.SimulationResult.load(tmp_path / "bare.npz").events == []
    assert result.truncated(100).events == []  # an event after the last kept sample is dropped
    assert scenario.run("pd").events == []


def test_metrics_windows_start_at_events_and_the_recovery_time_is_read_from_the_error() -> None:
    t = np.linspace(0.0, 4.0, 401)
    error = np.where((t > 1.0) & (t < 2.5), 0.01, 0.001)  # above 5 mrad from 1.01 s to 2.49 s
    arrays = {"t": t, "q": np.zeros((len(t), 1)), "q_ref": error[:, None], "tau": np.zeros((len(t), 1))}
    result = ffsr_pin.SimulationResult(arrays, {}, events=[{"time": 1.0, "kind": "capture", "details": {}}])
    assert metrics.recovery_time(result) == pytest.approx(1.5)
    window = metrics.event_window(result, "capture", duration=1.0)
    assert metrics.window_bounds(result, window) == (1.0, 2.0)
    # 101 samples in [1, 2] s: t = 1.00 at 1 mrad, then 100 at 10 mrad
    assert metrics.rms_error(result, window)[0] == pytest.approx(math.sqrt((100 * 0.01**2 + 0.001**2) / 101), rel=1e-12)
    never = ffsr_pin.SimulationResult({**arrays, "q_ref": np.full((len(t), 1), 0.01)}, {}, events=result.events)
    assert metrics.recovery_time(never) is None
    with pytest.raises(ConfigurationError, match="no event number 0"):
        metrics.event_window(result, "release")


def test_figures_mark_the_events(tmp_path: Path, monkeypatch) -> None:
    scenario = two_link()
    result = scenario.run("pd", events=[PayloadChange(at=0.5, frame="link2", payload=payload_inertia())])
    marked: list[float] = []
    import matplotlib.axes

    original = matplotlib.axes.Axes.axvline

    def spy(self, x=0, *args, **kwargs):
        marked.append(x)
        return original(self, x, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "axvline", spy)
    plots.plot_errors(result, tmp_path / "errors.png")
    assert marked == [0.5, 0.5]  # one line per joint panel


def test_events_that_cannot_run_are_refused_before_the_run_naming_the_event() -> None:
    scenario = two_link()
    target = Target.box(5.0, [0.2, 0.2, 0.2], pose=[3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    cases = [
        ([Release(at=0.1)], None, ConfigurationError, r"events\[0\] \(release\): nothing is captured"),
        ([Capture(at=0.1)], None, ConfigurationError, r"events\[0\] \(capture\): a capture needs a target"),
        ([Capture(at=0.1), Capture(at=0.2)], target, ConfigurationError, r"events\[1\] \(capture\): .*already"),
        ([Capture()], target, ConfigurationError, r"events\[0\] \(capture\): give exactly one of"),
        ([Capture(at=2.0)], target, ConfigurationError, r"events\[0\] \(capture\): 'at' must be a time in"),
        ([Capture(frame="nope", at=0.1)], target, UnknownFrameError, "nope"),
        ([PayloadChange(at=0.1, frame="link2", payload=payload_inertia()),
          Capture(when=TargetWithin("end_effector", 0.1))], None, ConfigurationError,
         r"events\[1\] \(capture\): the condition 'target_within' needs a target"),
        ([Switch(at=0.1)], None, ConfigurationError, r"events\[0\] \(switch\): give a controller"),
        ([Switch(at=0.1, controller=ffsr_pin.PDController(3, Kp=1.0, Kd=1.0))], None, ShapeError, r"events\[0\]"),
        ([Switch(at=0.1, controller=scenario.controller("robust"))], None, ConfigurationError, r"events\[0\]: .* logs"),
    ]
    for events, tgt, error, message in cases:
        with pytest.raises(error, match=message):
            scenario.run("pd", events=events, target=tgt)


def scenario_text(extra: str) -> str:
    base = (ROOT / "examples" / "capture_target.toml").read_text()
    head = base[:base.index("[[event]]")]
    return head + extra + '\n[simulation]\nduration = 1.0\ncontrol_period = 0.001\n'


@pytest.mark.parametrize(("extra", "message"), [
    ('[[event]]\nkind = "grab"\ntime = 1.0\n', r"event\[0\]\.kind: 'grab' is not one of"),
    ('[[event]]\nkind = "capture"\ntime = 1.0\ndistance = 0.1\n', r"event\[0\]: give exactly one trigger"),
    ('[[event]]\nkind = "capture"\n', r"event\[0\]: give exactly one trigger"),
    ('[[event]]\nkind = "payload"\ntime = 0.5\nmass = 1.0\n', r"event\[0\]\.frame: missing"),
    ('[[event]]\nkind = "payload"\nframe = "link2"\ntime = 0.5\nmass = -1.0\n', r"event\[0\]\.mass: must be positive"),
    ('[[event]]\nkind = "payload"\nframe = "link2"\ntime = 0.5\nmass = 1.0\ninertia = [1.0, 1.0, 5.0]\n',
     r"event\[0\]\.inertia: the payload has principal moments"),
    ('[[event]]\nkind = "capture"\nframe = "wrist"\ntime = 0.5\n', r"event\[0\]\.frame: unknown frame 'wrist'"),
    ('[[event]]\nkind = "release"\ntime = 0.5\ncolour = 1\n', r"event\[0\]\.colour: unknown key"),
    ('[[event]]\nkind = "switch"\ntime = 0.5\n', r"event\[0\]: give 'trajectory' .* 'gains'"),
    ('[[event]]\nkind = "switch"\ntime = 0.5\ngains = { Kq = 1.0 }\n', r"event\[0\]\.gains\.Kq: unknown shared gain"),
    ('[[event]]\nkind = "switch"\ntime = 0.5\ngains = { Kp = -1.0 }\n', r"event\[0\]\.gains\.Kp: "),
    ('[[event]]\nkind = "switch"\ntime = 0.5\ntrajectory = { kind = "quintic", goal = [1.0] , duration = 1.0 }\n',
     r"event\[0\]\.trajectory\.goal: has 1 entries"),
    ('[[event]]\nkind = "release"\ntime = 0.5\n', r"events\[0\] \(release\): nothing is captured"),
    ('[[event]]\nkind = "capture"\ntime = 0.5\nreach = 0.0\n', r"event\[0\]\.reach: must be positive"),
    ('[[event]]\nkind = "capture"\ndistance = 0.8\n', r"events\[0\] \(capture\): its trigger fires .* beyond the "
                                                    r"capture's reach of 0\.5 m"),
    ('[[event]]\nkind = "capture"\ntime = 0.1\n[[event]]\nkind = "release"\ndistance = 0.1\n',
     r"events\[1\] \(release\): its trigger .* can never hold"),
    ('[[event]]\nkind = "capture"\ntime = 0.1\nreach = 0.01\n', r"events\[0\] \(capture\) at t = 0\.1 s: the "
                                                                  r"target's grasp point is .* beyond the capture's "
                                                                  r"reach of 0\.01 m"),
])
def test_scenario_event_tables_are_checked_naming_the_key(tmp_path: Path, extra: str, message: str) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(scenario_text(extra))
    with pytest.raises(ffsr_pin.FfsrPinError, match=message):
        spec = config.load_spec(path)
        scenario = config.scenario_from_spec(spec, base_dir=ROOT / "examples", source=path)
        scenario.run("pd", **config.run_options(spec))


@pytest.mark.parametrize(("target", "message"), [
    ('mass = 5.0\nposition = [1.0, 0.0, 0.0]\n', r"target: give exactly one of 'inertia'"),
    ('mass = 5.0\nbox = [0.1, 0.1, 0.1]\ninertia = [1.0, 1.0, 1.0]\nposition = [1.0, 0.0, 0.0]\n',
     r"target: give exactly one of"),
    ('mass = 5.0\nbox = [0.1, 0.1]\nposition = [1.0, 0.0, 0.0]\n', r"target\.box: expected 3 numbers"),
    ('mass = 5.0\nbox = [0.1, 0.1, 0.1]\n', r"target\.position: missing"),
    ('mass = 5.0\nbox = [0.1, 0.1, 0.1]\nposition = [1.0, 0.0, 0.0]\nspin = 1.0\n', r"target\.spin: unknown key"),
    ('urdf = "two_link"\nmass = 5.0\nposition = [1.0, 0.0, 0.0]\n', r"target\.mass: the inertia comes from 'urdf'"),
    ('urdf = "two_link"\nposition = [1.0, 0.0, 0.0]\n', r"target: .* moving joint"),
])
def test_scenario_target_tables_are_checked_naming_the_key(tmp_path: Path, target: str, message: str) -> None:
    text = scenario_text('[[event]]\nkind = "capture"\ndistance = 0.02\n')
    start = text.index("[target]")
    end = text.index("[[event]]")
    path = tmp_path / "scenario.toml"
    path.write_text(text[:start] + "[target]\n" + target + "\n" + text[end:])
    with pytest.raises(ffsr_pin.FfsrPinError, match=message):
        config.scenario_from_spec(config.load_spec(path), base_dir=ROOT / "examples", source=path)


def test_a_capture_without_a_target_table_is_refused(tmp_path: Path) -> None:
    text = scenario_text('[[event]]\nkind = "capture"\ntime = 0.5\n')
    start, end = text.index("[target]"), text.index("[[event]]")
    path = tmp_path / "scenario.toml"
    path.write_text(text[:start] + text[end:])
    with pytest.raises(ConfigurationError, match=r"event: a capture or a 'distance' trigger needs a \[target\]"):
        config.scenario_from_spec(config.load_spec(path), base_dir=ROOT / "examples", source=path)


def test_a_validated_spec_validates_again_and_builds_the_same_events() -> None:
    spec = config.load_spec(ROOT / "examples" / "capture_target.toml")
    again = config.validate_spec(spec)
    assert again["target"] == spec["target"] and again["event"] == spec["event"]
    scenario = config.scenario_from_spec(spec, base_dir=ROOT / "examples")
    [event] = scenario.events
    assert isinstance(event, Capture) and event.when == TargetWithin("end_effector", 0.02)
    # world velocities of the file are the target's LOCAL twist (the identity orientation here)
    assert np.allclose(scenario.target.twist, [0.0, 0.10, 0.0, 0.0, 0.0, 1.0])


def test_a_gains_switch_in_a_file_rebuilds_the_running_preset_with_those_gains(tmp_path: Path) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(scenario_text('[[event]]\nkind = "switch"\ntime = 0.4\ngains = { Kp = 200.0, Kd = 40.0 }\n'))
    spec = config.load_spec(path)
    assert config.validate_spec(spec)["event"] == spec["event"]
    scenario = config.scenario_from_spec(spec, base_dir=ROOT / "examples", source=path)
    result = scenario.run("pd", **config.run_options(spec))
    [event] = result.events
    assert event["details"]["controller"] == "pd" and event["details"]["gains"] == {"Kp": 200.0, "Kd": 40.0}
    for k in (399, 400, 700):
        e, de = result.q_ref[k] - result.q[k], result.dq_ref[k] - result.dq[k]
        Kp, Kd = (200.0, 40.0) if k >= 400 else (scenario.gains["Kp"], scenario.gains["Kd"])
        assert np.allclose(result.tau[k], Kp * e + Kd * de, rtol=1e-12, atol=1e-12)
    with pytest.raises(ConfigurationError, match=r"events\[0\] \(switch\): a switch of gains is built by"):
        ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=1.0, dt=1e-3,
                          events=scenario.events, target=scenario.target)
