"""Motion planning (ffsr_pin.planning): the dependency guard, the planned trajectory, the plan against the plant.

The guard's tests need no Crocoddyl: a probe that crashes must become a clear error, whatever is installed.
The plan's tests need Crocoddyl (the plan extra, which the test extra includes): without it they skip
with the reason, except under ``CI`` (set by ``.ci/run``), where they fail, so CI always runs them.

Physical checks, each against a reference the planner does not share:
* the planned torques, replayed open loop by ffsr-pin's own plant (its integrator at 1 kHz, not
  Crocoddyl's), reproduce the plan's states;
* the planned motion conserves the momentum of a free-floating system (zero), RK4 plans to ~1e-10 of
  the base's momentum, Euler plans far worse (why RK4);
* the plan leaves the base turning far less than the joint-space quintic to the same configuration;
* Box-FDDP keeps the torques within the limits, and the replay too.
"""

from __future__ import annotations

import functools
import json
import os
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ffsr_pin
from ffsr_pin import cli
from ffsr_pin.control.task_space.metrics import base_rotation_angle
from ffsr_pin.exceptions import ConfigurationError, FeatureUnavailable, IncompatibleDependency, InvalidRobotError
from ffsr_pin.planning import dependency
from ffsr_pin.planning.trajectory import PlannedTrajectory
from ffsr_pin.scenario.files import reader as config

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


@functools.cache
def _unavailable() -> str | None:
    """Why planning cannot run here (Crocoddyl missing, or a pair the guard refuses), or ``None``."""
    try:
        dependency.require_crocoddyl()
    except FeatureUnavailable as error:  # IncompatibleDependency included
        return str(error)
    return None


def need_crocoddyl() -> None:
    """Skip with the reason when planning cannot run here; under CI, fail instead (CI must run these tests)."""
    reason = _unavailable()
    if reason is not None:
        if os.environ.get("CI"):
            pytest.fail(f"{reason}; CI is set, so the planning tests must run (the test extra installs crocoddyl)")
        pytest.skip(reason)


@pytest.fixture
def crocoddyl_installed() -> None:
    need_crocoddyl()


# ---------------------------------------------------------------------------- the dependency guard
def test_a_crashing_probe_is_a_clear_error_naming_the_versions_and_the_fix() -> None:
    crash = "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)"
    with pytest.raises(IncompatibleDependency) as caught:
        dependency.run_probe(crash)
    message = str(caught.value)
    versions = dependency.installed_versions()
    assert "SIGSEGV" in message
    assert f"crocoddyl {versions['crocoddyl']}" in message and f"pin {versions['pin']}" in message
    assert dependency.INSTALL_HINT in message
    assert caught.value.versions == versions
    assert isinstance(caught.value, FeatureUnavailable)  # the CLI's one-line error for a missing feature


def test_a_failing_probe_names_its_last_line_and_a_passing_one_is_silent() -> None:
    with pytest.raises(IncompatibleDependency, match=r"exited with status 3 \(boom\)"):
        dependency.run_probe("import sys; print('boom', file=sys.stderr); sys.exit(3)")
    dependency.run_probe("print('ok')")


def test_the_guard_runs_the_probe_once_per_process(monkeypatch: pytest.MonkeyPatch, crocoddyl_installed) -> None:
    calls = []
    monkeypatch.setattr(dependency, "_verdict", None)
    monkeypatch.setattr(dependency, "run_probe", lambda *a, **k: calls.append(1))
    assert dependency.require_crocoddyl() is dependency.require_crocoddyl()
    assert calls == [1]


def test_an_incompatible_pair_reaches_the_cli_as_one_line(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str],
                                                          crocoddyl_installed) -> None:
    def crash(*args: object, **kwargs: object) -> None:
        raise IncompatibleDependency("motion planning: crocoddyl 3.2.1 with pin 4.1.0 do not work together",
                                     versions={"pin": "4.1.0", "crocoddyl": "3.2.1"})

    monkeypatch.setattr(dependency, "_verdict", None)
    monkeypatch.setattr(dependency, "run_probe", crash)
    code = cli.main(["plan", str(write_scenario(tmp_path)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == cli.EXIT_ERROR
    assert err.strip().splitlines()[-1] == ("ffsr-pin: error: motion planning: crocoddyl 3.2.1 with pin 4.1.0 "
                                            "do not work together")
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_missing_crocoddyl_is_a_feature_unavailable_with_the_install_command(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "crocoddyl", None)  # import crocoddyl raises ImportError
    with pytest.raises(FeatureUnavailable, match=r"pip install 'ffsr-pin\[plan\]'"):
        dependency.require_crocoddyl()


def test_the_plan_extra_is_the_guard_s_working_pair_and_the_test_extra_includes_it() -> None:
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    pair = [f"{name}{bound}" for name, bound in dependency.COMPATIBLE.items()]
    assert sorted(extras["plan"]) == sorted(pair)
    assert set(pair) <= set(extras["test"])


def test_the_real_probe_passes_on_the_installed_pair() -> None:
    if os.environ.get("CI") is None and _unavailable() is not None:
        pytest.skip(_unavailable())
    dependency.run_probe()  # crocoddyl 3.2.1 with pin 4.1.0 fails here (SIGSEGV): the bound keeps them apart


# ---------------------------------------------------------------------------- the planned trajectory
def _random_trajectory(seed: int = 0) -> PlannedTrajectory:
    rng = np.random.default_rng(seed)
    count, n, h = 5, 3, 0.05
    return PlannedTrajectory(h, rng.normal(size=(count + 1, n)), rng.normal(size=(count + 1, n)),
                             rng.normal(size=(count, n)), rng.normal(size=(count, n)), rng.normal(size=(count, n)))


def test_the_planned_trajectory_interpolates_the_knots_with_exact_derivatives() -> None:
    traj = _random_trajectory()
    h = traj.step
    for k in range(len(traj.tau)):
        start, end = traj.sample(k * h), traj.sample((k + 1 - 1e-7) * h)  # just before the next knot
        assert np.allclose(start.q, traj.q[k], atol=1e-12) and np.allclose(start.dq, traj.dq[k], atol=1e-9)
        assert np.allclose(end.q, traj.q[k + 1], atol=1e-6) and np.allclose(end.dq, traj.dq[k + 1], atol=1e-5)
    for t in (0.013, 0.071, 0.2004):  # central differences of q and dq inside an interval (error O(eps^2))
        eps = 1e-6
        ref, before, after = traj.sample(t), traj.sample(t - eps), traj.sample(t + eps)
        assert np.allclose((after.q - before.q) / (2 * eps), ref.dq, rtol=1e-6, atol=1e-6)
        assert np.allclose((after.dq - before.dq) / (2 * eps), ref.ddq, rtol=1e-6, atol=1e-4)


def test_the_planned_torque_is_held_over_each_interval_and_zero_outside() -> None:
    traj = _random_trajectory()
    h = traj.step
    for k in range(len(traj.tau)):
        assert np.array_equal(traj.torque(k * h), traj.tau[k])  # on the knot: the new interval's torque
        assert np.array_equal(traj.torque((k + 0.999) * h), traj.tau[k])
    assert not traj.torque(-1e-3).any() and not traj.torque(traj.duration).any()
    end = traj.sample(traj.duration + 1.0)
    assert np.array_equal(end.q, traj.q[-1]) and not end.dq.any() and not end.ddq.any()


# ---------------------------------------------------------------------------- plans
PANDA_Q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
HAND = "panda_hand_tcp"


@pytest.fixture(scope="module")
def panda() -> ffsr_pin.SpaceRobot:
    return ffsr_pin.SpaceRobot.from_example_robot("panda", base_mass=120.0, base_inertia=[12.0, 14.0, 16.0],
                                                  mount=pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5])))


def hand_position(robot: ffsr_pin.SpaceRobot, q: np.ndarray) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.full_configuration(q))
    return data.oMf[robot.frame_id(HAND)].translation.copy()


@pytest.fixture(scope="module")
def panda_plan(panda: ffsr_pin.SpaceRobot):
    need_crocoddyl()
    from ffsr_pin.planning import plan_motion

    goal = hand_position(panda, PANDA_Q0) + np.array([0.05, 0.05, 0.05])
    return plan_motion(panda, goal, 1.0, frame=HAND, q0=PANDA_Q0)


def test_the_planned_torques_replayed_by_the_plant_reproduce_the_plan(panda_plan) -> None:
    from ffsr_pin.planning import plan_figures_of_merit, replay

    plan = panda_plan
    assert plan.converged
    replayed = replay(plan, dt=1e-3)  # open loop: the planned torques alone, ffsr-pin's RK4 plant at 1 kHz
    merit = plan_figures_of_merit(plan, replayed)
    knots = np.searchsorted(replayed["t"], plan.t - 1e-9)
    # Crocoddyl's RK4 over 25 ms against the plant's over 1 ms: the plan's truncation error, measured 3e-7 rad
    assert np.abs(replayed["q"][knots] - plan.trajectory.q).max() < 1e-6
    assert merit["plan_vs_replay_attitude"] < 1e-6 and merit["plan_vs_replay_frame"] < 1e-6
    assert merit["goal_error"] < 1e-4  # measured 5e-7 m; the example's floor is 1 mm
    assert np.array_equal(replayed["tau"], replayed["tau_plan"])  # what ran is the plan's torque


def test_the_planned_motion_conserves_momentum(panda_plan) -> None:
    plan = panda_plan
    robot = plan.robot
    # the momentum the joint motion alone carries (base held still): what the base has to balance
    arm = np.array([robot.momentum(q, np.concatenate([np.zeros(6), v[6:]]))
                    for q, v in zip(plan.q_full, plan.v, strict=True)])
    for part in (slice(0, 3), slice(3, 6)):
        scale = np.linalg.norm(arm[:, part], axis=1).max()
        assert scale > 1e-3  # the arm moves: the check is not vacuous
        # total momentum: zero, up to RK4's truncation error over 25 ms steps (measured 4e-5 of the arm's)
        assert np.linalg.norm(plan.momentum[:, part], axis=1).max() < 1e-4 * scale
    assert plan.momentum_drift < 1e-4 and not plan.exploits_discretization


def test_rk4_plans_conserve_momentum_where_euler_plans_do_not() -> None:
    """Why RK4: on the same problem an Euler plan's momentum error is orders of magnitude larger."""
    need_crocoddyl()
    from ffsr_pin.planning import Objective, plan_motion

    robot = ffsr_pin.SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    q0 = np.array([0.3, 0.6])
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.full_configuration(q0))
    goal = data.oMf[robot.frame_id("end_effector")].translation + np.array([-0.3, 0.3, 0.0])
    drift = {}
    for integrator in ("rk4", "euler"):
        plan = plan_motion(robot, goal, 2.0, q0=q0, step=0.02, objective=Objective(base_attitude=0.0),
                           integrator=integrator)
        assert plan.integrator == integrator and plan.goal_error < 1e-4
        drift[integrator] = plan.momentum_drift
    assert drift["rk4"] < 1e-8  # measured 2e-10
    assert drift["euler"] > 1e4 * drift["rk4"]  # measured 4e-3


def test_the_plan_leaves_the_base_far_stiller_than_the_joint_space_quintic(panda_plan) -> None:
    from ffsr_pin.planning import joint_space_baseline, replay

    plan = panda_plan
    replayed, quintic = replay(plan, dt=1e-3), joint_space_baseline(plan, dt=1e-3)
    assert np.allclose(quintic["q"][-1], plan.trajectory.q[-1], atol=1e-6)  # the same final configuration
    planned, plain = base_rotation_angle(replayed).max(), base_rotation_angle(quintic).max()
    assert plain > 1e-4  # the quintic does turn the base (measured 3e-4 rad)
    assert planned < plain / 10  # measured 1/100


def final_frame_state(plan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The goal frame's world position, rotation and linear velocity at the plan's last knot (Pinocchio)."""
    model = plan.robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, plan.q_full[-1], plan.v[-1])
    pin.updateFramePlacements(model, data)
    frame = model.getFrameId(plan.frame)
    velocity = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
    return data.oMf[frame].translation.copy(), data.oMf[frame].rotation.copy(), np.array(velocity)


def test_a_goal_velocity_is_met_at_the_final_time(panda: ffsr_pin.SpaceRobot, crocoddyl_installed) -> None:
    from ffsr_pin.planning import plan_motion

    goal = hand_position(panda, PANDA_Q0) + 0.05
    target = np.array([0.0, 0.0, 0.05])  # [m/s], world
    plan = plan_motion(panda, goal, 1.0, frame=HAND, q0=PANDA_Q0, goal_velocity=target)
    position, _, velocity = final_frame_state(plan)
    assert np.linalg.norm(velocity - target) < 1e-5  # [m/s], measured 3.5e-7 (the target: 5e-2)
    assert np.linalg.norm(position - goal) < 1e-5


@pytest.mark.slow
def test_a_goal_orientation_is_met(panda: ffsr_pin.SpaceRobot, crocoddyl_installed) -> None:
    """Slow (about 140 iterations): a 0.2 rad turn of the hand about the world z axis, position +5 cm."""
    from ffsr_pin.planning import plan_motion

    data = panda.model.createData()
    pin.framesForwardKinematics(panda.model, data, panda.full_configuration(PANDA_Q0))
    start = data.oMf[panda.frame_id(HAND)]
    goal_rotation = pin.exp3(np.array([0.0, 0.0, 0.2])) @ start.rotation
    plan = plan_motion(panda, start.translation + 0.05, 1.0, frame=HAND, q0=PANDA_Q0, goal_orientation=goal_rotation)
    position, rotation, _ = final_frame_state(plan)
    assert np.linalg.norm(pin.log3(goal_rotation.T @ rotation)) < 1e-3  # measured 2.2e-4 rad
    assert np.linalg.norm(position - start.translation - 0.05) < 1e-4


def test_box_fddp_keeps_the_torques_within_given_limits(panda: ffsr_pin.SpaceRobot, panda_plan) -> None:
    from ffsr_pin.planning import plan_figures_of_merit, plan_motion, replay

    peak = np.abs(panda_plan.tau).max(axis=0)
    limits = 0.6 * peak  # tighter than the unconstrained plan needs: the bounds must act
    plan = plan_motion(panda, panda_plan.goal_position, 1.0, frame=HAND, q0=PANDA_Q0, torque_limits=limits)
    assert np.allclose(plan.torque_limits, limits)
    ratio = np.abs(plan.tau) / limits
    assert ratio.max() <= 1.0 + 1e-9 and ratio.max() > 0.99  # active, and respected
    merit = plan_figures_of_merit(plan, replay(plan, dt=1e-3))
    assert merit["within_torque_limits"] and merit["goal_error"] < 1e-3


def test_the_free_flyer_is_given_to_crocoddyl_as_root_joint(panda: ffsr_pin.SpaceRobot, crocoddyl_installed) -> None:
    """Crocoddyl finds the base only by the name root_joint; with another name it would actuate the base."""
    import crocoddyl

    from ffsr_pin.planning.problem import ROOT_JOINT, crocoddyl_model, plan_motion

    model = pin.Model(panda.model)
    model.names[1] = "spacecraft_joint"
    renamed = ffsr_pin.SpaceRobot(model, name="renamed")
    unguarded = crocoddyl.ActuationModelFloatingBase(crocoddyl.StateMultibody(renamed.model))
    assert unguarded.nu != renamed.n  # what the guard prevents: Crocoddyl does not find the base (nu = 12 here)
    guarded = crocoddyl_model(renamed)
    assert guarded.names[1] == ROOT_JOINT and renamed.model.names[1] == "spacecraft_joint"  # a copy renamed
    assert crocoddyl.ActuationModelFloatingBase(crocoddyl.StateMultibody(guarded)).nu == renamed.n
    plan = plan_motion(renamed, hand_position(panda, PANDA_Q0) + 0.02, 0.5, frame=HAND, q0=PANDA_Q0)
    assert plan.tau.shape == (20, 7) and plan.goal_error < 1e-4

    clash = pin.Model(model)
    clash.names[2] = ROOT_JOINT  # an arm joint with the base's name: refused, not guessed
    with pytest.raises(InvalidRobotError, match="not the free flyer"):
        crocoddyl_model(ffsr_pin.SpaceRobot(clash, name="clash"))


# ---------------------------------------------------------------------------- the [plan] table and the command
PLAN_FILE = """
name = "two_link_plan"
[robot]
urdf = "two_link"
[controller]
name = "pd"
Kp = 400.0
Kd = 40.0
[plan]
goal_position = {goal}
duration = 1.0
step = 0.02
compare = {compare}
[plan.objective]
base_attitude = 0.0
[initial]
q = [0.3, 0.6]
[simulation]
duration = 1.2
control_period = 0.001
"""


def write_scenario(tmp_path: Path, compare: str = '["quintic"]', **edits: str) -> Path:
    text = PLAN_FILE.format(goal="[1.9, 1.4, 0.0]", compare=compare)
    for old, new in edits.items():
        text = text.replace(old, new)
    path = tmp_path / "plan.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("old", "new", "message"), [
    ("goal_position = [1.9, 1.4, 0.0]", "", "plan.goal_position: missing"),
    ("goal_position = [1.9, 1.4, 0.0]", "goal_position = [1.9, 1.4]", "plan.goal_position: expected 3 numbers"),
    ("step = 0.02", "step = 0.03", "plan.duration: 1 s is not a whole number of steps"),
    ("step = 0.02", "step = 0.02\ngoal_orientation = [0.0, 0.0, 0.0, 2.0]", "plan.goal_orientation: a unit"),
    ("step = 0.02", "step = 0.02\nthrusters = 2", "plan.thrusters"),
    ("step = 0.02", "step = 0.02\ntorque_limits = [1.0, -1.0]", "plan.torque_limits: every limit must be > 0"),
    ('compare = ["quintic"]', 'compare = ["rrt"]', "plan.compare: unknown baseline 'rrt'"),
    ("base_attitude = 0.0", "base_attitude = -1.0", "plan.objective.base_attitude"),
    ("[plan]", '[trajectory]\nkind = "paper"\n[plan]', "give either [plan]"),
])
def test_the_plan_table_is_validated(tmp_path: Path, old: str, new: str, message: str) -> None:
    with pytest.raises(ConfigurationError, match=message.replace("[", r"\[").replace("]", r"\]")):
        config.load_spec(write_scenario(tmp_path, **{old: new}))


def test_a_plan_starts_at_rest_and_fits_in_the_run(tmp_path: Path, crocoddyl_installed) -> None:
    with pytest.raises(ConfigurationError, match="initial.dq: a \\[plan\\] starts at rest"):
        config.load_scenario(write_scenario(tmp_path, **{"q = [0.3, 0.6]": "q = [0.3, 0.6]\ndq = [0.1, 0.0]"}))
    with pytest.raises(ConfigurationError, match="simulation.duration: 0.5 s is shorter than the plan"):
        config.load_scenario(write_scenario(tmp_path, **{"duration = 1.2": "duration = 0.5"}))


def test_plan_command_writes_the_replay_figures_metrics_and_playback(tmp_path: Path, capsys,
                                                                    crocoddyl_installed) -> None:
    out = tmp_path / "out"
    code = cli.main(["plan", str(write_scenario(tmp_path)), "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0
    result = ffsr_pin.SimulationResult.load(out / "plan.npz")
    for name in ("t", "q", "base_quaternion", "ee_position", "momentum", "q_plan", "tau_plan", "tau_ff"):
        assert name in result and len(result[name]) == len(result["t"])
    report = json.loads((out / "metrics.json").read_text())
    assert report["feedforward"] is True and report["plan"]["converged"] is True
    assert report["replay"]["goal_error"] < 1e-3 and report["replay"]["momentum_drift"] < 1e-8
    assert "quintic_base_rotation_max" in report["replay"]
    assert "reaction_null_space_base_rotation_max" not in report["replay"]  # not in [plan].compare
    assert np.allclose(result["tau_ff"], result["tau_plan"])  # PD got the planned torques as feed-forward
    for figure in ("plan_base_attitude", "plan_hand", "plan_torques"):
        assert (out / f"{figure}.png").stat().st_size > 1000
    assert (out / "playback.html").stat().st_size > 10_000
    assert "Box-FDDP iterations (converged)" in printed and "quintic:" in printed


def test_plan_command_refuses_a_file_without_a_plan(tmp_path: Path, capsys) -> None:
    path = tmp_path / "no_plan.toml"
    path.write_text((ROOT / "examples" / "paper_two_link.toml").read_text())
    assert cli.main(["plan", str(path), "--out", str(tmp_path / "out")]) == cli.EXIT_ERROR
    assert "no [plan] table" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_example_plan_file_is_valid() -> None:
    spec = config.load_spec(ROOT / "examples" / "plan_min_base_rotation.toml")
    assert spec["plan"]["frame"] == HAND and spec["plan"]["duration"] == 3.0
    assert spec["simulation"]["duration"] >= spec["plan"]["duration"]




# ---------------------------------------------------------------------------- capture approach
def test_the_target_prediction_is_the_target_s_motion_in_a_run() -> None:
    """``predict_grasp`` (the plan's goal) against the grasp point of a run's free target, sample by sample."""
    from ffsr_pin.sim.target import Target, predict_grasp

    target = Target.box(20.0, [0.3, 0.4, 0.5], pose=[0.7, 0.2, 1.1, 0.0, 0.0, 0.0, 1.0],
                        twist=[-0.02, -0.05, 0.01, 0.1, 0.3, 0.2], grasp_point=[-0.15, 0.05, 0.0])
    scenario = config.load_scenario(ROOT / "examples" / "capture_target.toml")
    result = ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=0.5, dt=1e-3,
                               target=target)  # no events: the target stays free
    rows = result["target_pose"]
    grasp = np.array([pin.XYZQUATToSE3(pose).act(target.grasp_point) for pose in rows[:, :7]])
    assert abs(result["t"][-2] - 0.499) < 1e-12
    position, velocity = predict_grasp(target, 0.499, h=1e-3)
    assert np.allclose(position, grasp[-2], atol=1e-12)
    assert np.allclose(velocity, (grasp[-1] - grasp[-3]) / 2e-3, atol=1e-6)  # central difference, O(h^2)
    with pytest.raises(ConfigurationError, match="not a whole number of steps"):
        predict_grasp(target, 0.5005, h=1e-3)


def test_a_capture_approach_meets_the_target_with_matched_velocity_and_conserves_momentum(
        tmp_path: Path, capsys, crocoddyl_installed) -> None:
    """The example replayed: relative velocity at contact from finite differences of the hand's and the grasp
    point's paths (not the planner's or the record's numbers), momentum of robot + target through the capture,
    and the record's impulse is the one that changed the robot's velocity, J_f^T iota = H (v+ - v-)."""
    example = ROOT / "examples" / "plan_capture_approach.toml"
    out = tmp_path / "out"
    assert cli.main(["plan", str(example), "--out", str(out), "--quiet", "--no-html"]) == 0
    printed = capsys.readouterr().out
    result = ffsr_pin.SimulationResult.load(out / "plan.npz")
    report = json.loads((out / "metrics.json").read_text())["replay"]["capture"]
    [record] = [r for r in result.events if r["kind"] == "capture"]
    t, dt = result["t"], 1e-3
    k = int(np.searchsorted(t, record["time"] - 1e-9))
    assert abs(t[k] - 2.0) < 1e-9 and result["target_attached"][k - 1] == 0.0 and result["target_attached"][k] == 1.0
    grasp_point = np.array(result.meta["target"]["grasp_point"])
    grasp = np.array([pin.XYZQUATToSE3(pose).act(grasp_point) for pose in result["target_pose"][k - 2:k + 1]])
    hand = result["ee_position"][k - 2:k + 1]
    # velocities at t_k just before the impact (positions are continuous through it): second-order backward
    # differences, v_k = (3 p_k - 4 p_{k-1} + p_{k-2}) / (2 dt) + O(dt^2) (the approach decelerates to the end:
    # a central difference at t_{k-1} would be off by the acceleration times dt)
    def rate(p: np.ndarray) -> np.ndarray:
        return (3 * p[2] - 4 * p[1] + p[0]) / (2 * dt)

    target_speed = np.linalg.norm(rate(grasp))
    relative = np.linalg.norm(rate(hand) - rate(grasp))
    assert target_speed > 0.05  # the target does move
    assert relative <= 0.01 * target_speed
    assert abs(report["target_velocity"] - target_speed) < 1e-5 and abs(report["relative_velocity"] - relative) < 1e-5
    assert np.linalg.norm(hand[2] - grasp[2]) < 1e-3
    momentum = result["momentum"]
    scale = np.linalg.norm(momentum[0])
    assert scale > 0.5  # the target's momentum (20 kg at ~5 cm/s): the robot starts at rest
    assert np.linalg.norm(momentum[k] - momentum[k - 1]) <= 1e-9 * scale
    assert np.abs(momentum - momentum[0]).max() <= 1e-9 * scale
    robot = config.load_scenario(example).robot  # the robot before the capture
    q_full = robot.full_configuration(result["q"][k], np.concatenate([result["base_position"][k],
                                                                      result["base_quaternion"][k]]))
    details = record["details"]
    iota = np.array(details["grasp_impulse"])
    assert np.allclose(report["grasp_impulse"], iota) and np.linalg.norm(iota) > 0
    J = pin.computeFrameJacobian(robot.model, robot.model.createData(), q_full, robot.frame_id(details["frame"]),
                                 pin.LOCAL)
    H = pin.crba(robot.model, robot.model.createData(), q_full)
    jump = np.array(details["velocity_after"]) - np.array(details["velocity_before"])
    assert np.allclose(J.T @ iota, H @ jump, atol=1e-9 * np.linalg.norm(H @ jump))
    assert (out / "plan_capture_momentum.png").stat().st_size > 1000
    assert "relative velocity" in printed and "impulse on the hand" in printed


def test_a_target_goal_is_validated(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, **{"goal_position = [1.9, 1.4, 0.0]": 'goal = "target"'})
    with pytest.raises(ConfigurationError, match="plan.goal: goal = 'target' needs a \\[target\\] table"):
        config.load_scenario(path)
    path = write_scenario(tmp_path, **{"goal_position = [1.9, 1.4, 0.0]": 'goal = "target"\ngoal_position = [1, 1, 0]'})
    with pytest.raises(ConfigurationError, match="plan.goal_position: goal = 'target' sets it"):
        config.load_spec(path)
    path = write_scenario(tmp_path, **{"goal_position = [1.9, 1.4, 0.0]": 'goal = "moon"'})
    with pytest.raises(ConfigurationError, match="plan.goal: 'moon'"):
        config.load_spec(path)


# ---------------------------------------------------------------------------- base thrusters
def test_base_thrusters_are_bounded_and_their_impulse_is_the_plant_s_momentum_change(
        panda: ffsr_pin.SpaceRobot, crocoddyl_installed) -> None:
    """The planned base wrench (bounded per component) applied on the plant: the plant's momentum change equals the
    integral of that wrench moved to the world origin with the PLANT's own base poses (trapezoid at 1 kHz), and the
    plan's own impulse; the replay reproduces the plan (a replay without the wrench would miss both)."""
    from ffsr_pin.planning import Objective, plan_figures_of_merit, plan_motion, replay

    goal = hand_position(panda, PANDA_Q0) + np.array([0.0, 0.0, 0.1])
    force, torque = 5.0, 2.0
    plan = plan_motion(panda, goal, 1.0, frame=HAND, q0=PANDA_Q0, thrusters=(force, torque),
                       objective=Objective(thrust=1e-3))
    wrench = plan.base_wrench
    assert wrench is not None and wrench.shape == (len(plan.t) - 1, 6) and plan.converged
    assert np.abs(wrench[:, :3]).max() <= force * (1 + 1e-9) and np.abs(wrench[:, 3:]).max() <= torque * (1 + 1e-9)
    assert np.abs(wrench[:, 3:]).max() > 0.5 * torque  # the thrusters are used (here up to the torque bound)
    result = replay(plan)
    t, dt = result["t"], 1e-3
    poses = np.column_stack([result["base_position"], result["base_quaternion"]])
    held = wrench[np.minimum(((t[:-1] + 1e-9) // plan.step).astype(int), len(wrench) - 1)]  # interval k's value
    world = [(pin.XYZQUATToSE3(poses[i]).act(pin.Force(held[i])).vector,
              pin.XYZQUATToSE3(poses[i + 1]).act(pin.Force(held[i])).vector) for i in range(len(t) - 1)
             if t[i] < plan.duration - 1e-9]
    impulse = sum(0.5 * dt * (a + b) for a, b in world)
    change = result["momentum"][-1] - result["momentum"][0]
    scale = np.linalg.norm(impulse)
    assert scale > 0.5  # N s / N m s: far above the tolerances below
    assert np.linalg.norm(change - impulse) <= 1e-6 * scale
    assert np.linalg.norm(plan.thrust_impulse[-1] - impulse) <= 1e-5 * scale
    assert plan.momentum_drift < 1e-4
    merit = plan_figures_of_merit(plan, result)
    assert merit["goal_error"] < 1e-3 and merit["plan_vs_replay_attitude"] < 1e-6


def test_thruster_bounds_are_checked(panda: ffsr_pin.SpaceRobot, crocoddyl_installed) -> None:
    from ffsr_pin.planning import plan_motion

    for bad in ((0.0, 1.0), (1.0, float("nan")), (1.0,), "strong"):
        with pytest.raises(ConfigurationError, match="thruster"):
            plan_motion(panda, [0.5, 0.0, 1.1], 0.5, frame=HAND, q0=PANDA_Q0, thrusters=bad)  # type: ignore[arg-type]


def test_plan_command_applies_the_file_s_thrusters_on_the_plant(tmp_path: Path, capsys, crocoddyl_installed) -> None:
    """``[plan] thrusters``: bounded, recorded (``thrust_plan``), and the replay's momentum changes by exactly their
    impulse, integrated here from the recorded wrench and the plant's own base poses."""
    path = write_scenario(tmp_path, compare="[]", **{
        "step = 0.02": "step = 0.02\nthrusters = { force = 3.0, torque = 1.5 }",
        "base_attitude = 0.0": "base_attitude = 1e4\nthrust = 1e-3"})
    out = tmp_path / "out"
    assert cli.main(["plan", str(path), "--out", str(out), "--quiet", "--no-html", "--no-figures"]) == 0
    assert "n/a (external wrenches)" in capsys.readouterr().out
    report = json.loads((out / "metrics.json").read_text())
    assert report["plan"]["thrusters"] == {"force": 3.0, "torque": 1.5}
    result = ffsr_pin.SimulationResult.load(out / "plan.npz")
    thrust, t = result["thrust_plan"], result["t"]
    assert np.abs(thrust[:, :3]).max() <= 3.0 * (1 + 1e-9) and np.abs(thrust[:, 3:]).max() <= 1.5 * (1 + 1e-9)
    poses = np.column_stack([result["base_position"], result["base_quaternion"]])
    impulse = sum(0.5 * (t[i + 1] - t[i]) * (pin.XYZQUATToSE3(poses[i]).act(pin.Force(thrust[i])).vector
                                             + pin.XYZQUATToSE3(poses[i + 1]).act(pin.Force(thrust[i])).vector)
                  for i in range(len(t) - 1))
    change = result["momentum"][-1] - result["momentum"][0]
    assert np.linalg.norm(impulse) > 0.05
    assert np.linalg.norm(change - impulse) <= 1e-6 * np.linalg.norm(impulse)
    assert report["replay"]["goal_error"] < 1e-3


def test_the_thrusters_table_is_validated(tmp_path: Path) -> None:
    for table, message in (("{ force = 3.0 }", "plan.thrusters.torque: missing"),
                           ("{ force = -1.0, torque = 1.0 }", "plan.thrusters.force"),
                           ("{ force = 1.0, torque = 1.0, thrust = 2 }", "plan.thrusters.thrust")):
        path = write_scenario(tmp_path, **{"step = 0.02": f"step = 0.02\nthrusters = {table}"})
        with pytest.raises(ConfigurationError, match=message):
            config.load_spec(path)
