"""Capture of a free-floating target (issue 14, items 3-4) against independent references.

References: the centroidal momentum of Pinocchio (``computeCentroidalMomentum``) of the robot plus the
target's ``I V`` transported to the world origin; an augmented model built here with ``pin.Inertia``
arithmetic (not the library's dynamic-parameter sum); the closed form of a rigid base capturing a point
mass, assembled by hand from the bodies' momenta; the torque-free motion of a body spinning about a
principal axis (a constant twist: ``exp``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ffsr_pin
from ffsr_pin import SpaceRobot, config, metrics, scenarios
from ffsr_pin.sim.capture import capture
from ffsr_pin.sim.events import Capture, PayloadChange, Release, TargetWithin
from ffsr_pin.sim.loop import INTEGRATORS, step_coefficients
from ffsr_pin.sim.target import Target, TargetMotion
from ffsr_pin.trajectories import QuinticPointToPoint

ROOT = Path(__file__).resolve().parents[1]


def world_momentum(model: pin.Model, q_full: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``[p; L]`` about the world origin from Pinocchio's centroidal momentum: ``L = L_G + c x p``."""
    data = model.createData()
    hg = pin.computeCentroidalMomentum(model, data, q_full, v).vector
    return np.concatenate((hg[:3], hg[3:] + np.cross(data.com[0], hg[:3])))


def target_momentum(inertia: pin.Inertia, pose: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """The target's ``I V`` (its frame) moved to the world origin, by the SE(3) action on forces."""
    return pin.XYZQUATToSE3(pose).act(pin.Force(inertia.matrix() @ twist)).vector


def augmented_model(robot: SpaceRobot, q_full: np.ndarray, frame: str, inertia: pin.Inertia,
                    pose: np.ndarray) -> pin.Model:
    """The robot with the target's inertia on the frame's joint, at the placement it has at ``q_full``."""
    model = pin.Model(robot.model)
    data = model.createData()
    pin.forwardKinematics(model, data, q_full)
    joint = model.frames[model.getFrameId(frame)].parentJoint
    jMt = data.oMi[joint].actInv(pin.XYZQUATToSE3(pose))
    model.inertias[joint] = model.inertias[joint] + jMt.act(inertia)
    return model


def random_capture(robot: SpaceRobot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, pin.Inertia,
                                                                          np.ndarray, np.ndarray]:
    orientation = pin.Quaternion(pin.SE3.Random().rotation).coeffs()
    q_full = robot.full_configuration(rng.uniform(-1, 1, robot.n), np.concatenate((rng.normal(size=3), orientation)))
    v = rng.normal(size=robot.model.nv)
    mass = rng.uniform(1.0, 50.0)
    sides = rng.uniform(0.1, 1.0, 3)  # a uniform box: physical moments
    moments = mass / 12.0 * ((sides ** 2).sum() - sides ** 2)
    rotation = pin.SE3.Random().rotation
    inertia = pin.Inertia(mass, rng.normal(scale=0.1, size=3), rotation @ np.diag(moments) @ rotation.T)
    pose = pin.SE3ToXYZQUAT(pin.SE3(pin.SE3.Random().rotation, rng.normal(size=3) * 2))
    return q_full, v, inertia, pose, rng.normal(size=6)


def test_capture_conserves_the_momentum_of_robot_plus_target(robot: SpaceRobot) -> None:
    rng = np.random.default_rng(14)
    frame = robot.end_effector_frame
    for _ in range(5):
        q_full, v, inertia, pose, twist = random_capture(robot, rng)
        out = capture(robot, q_full, v, frame, inertia, pose, twist)
        before = world_momentum(robot.model, q_full, v) + target_momentum(inertia, pose, twist)
        after = world_momentum(augmented_model(robot, q_full, frame, inertia, pose), q_full, out.v)
        assert np.linalg.norm(after - before) <= 1e-10 * np.linalg.norm(before)
        # the target moves with the grasp frame afterwards: the augmented model's momentum is robot + target
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, q_full, out.v)
        oMf = pin.updateFramePlacement(robot.model, data, robot.frame_id(frame))
        V_f = pin.getFrameVelocity(robot.model, data, robot.frame_id(frame), pin.LOCAL)
        fMt = oMf.actInv(pin.XYZQUATToSE3(pose))
        target_after = target_momentum(inertia, pose, fMt.actInv(V_f).vector)
        assert np.allclose(world_momentum(robot.model, q_full, out.v) + target_after, before,
                           rtol=0, atol=1e-10 * np.linalg.norm(before))
        # the impulse on the robot: J^T iota = H (v+ - v-), and iota is what the target lost
        J = pin.computeFrameJacobian(robot.model, data, q_full, robot.frame_id(frame), pin.LOCAL)
        assert np.allclose(J.T @ out.grasp_impulse, out.generalized_impulse,
                           rtol=0, atol=1e-9 * np.abs(out.generalized_impulse).max())
        assert out.details()["momentum_error"] <= 1e-10


def test_kinetic_energy_never_increases_and_the_loss_is_the_energy_of_the_jump(robot: SpaceRobot) -> None:
    """Random seeded captures: KE+ <= KE-, and KE- - KE+ = 1/2 |w- - w+|^2 in the mass metric of robot and
    target (the projection property of a perfectly inelastic impact), computed here from the two bodies."""
    rng = np.random.default_rng(7)
    frame = robot.end_effector_frame
    data = robot.model.createData()
    for _ in range(20):
        q_full, v, inertia, pose, twist = random_capture(robot, rng)
        out = capture(robot, q_full, v, frame, inertia, pose, twist)
        assert out.kinetic_energy_after <= out.kinetic_energy_before * (1 + 1e-12)
        H = pin.crba(robot.model, data, q_full)
        pin.forwardKinematics(robot.model, data, q_full, out.v)
        oMf = pin.updateFramePlacement(robot.model, data, robot.frame_id(frame))
        V_t_after = oMf.actInv(pin.XYZQUATToSE3(pose)).actInv(
            pin.getFrameVelocity(robot.model, data, robot.frame_id(frame), pin.LOCAL)).vector
        dv, dV = out.v - v, V_t_after - twist
        jump = 0.5 * dv @ H @ dv + 0.5 * dV @ inertia.matrix() @ dV
        ke_before = 0.5 * v @ H @ v + 0.5 * twist @ inertia.matrix() @ twist
        ke_after = 0.5 * out.v @ H @ out.v + 0.5 * V_t_after @ inertia.matrix() @ V_t_after
        assert abs(ke_before - out.kinetic_energy_before) <= 1e-10 * ke_before
        assert abs(ke_after - out.kinetic_energy_after) <= 1e-10 * ke_before
        assert abs(out.energy_lost - jump) <= 1e-9 * ke_before


def rotor_on_base(m_b: float, I_b: np.ndarray, m_r: float, I_r: float, grasp: np.ndarray) -> SpaceRobot:
    """A single rigid base carrying a balanced rotor (centre of mass on its axis, isotropic inertia) and a
    grasp frame at ``grasp`` (base frame): the base is one body for the translation; the rotor only adds
    ``I_r`` and its own spin."""
    model = pin.Model()
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(base, pin.Inertia(m_b, np.zeros(3), I_b), pin.SE3.Identity())
    model.addBodyFrame("base", base, pin.SE3.Identity(), 0)
    rotor = model.addJoint(base, pin.JointModelRZ(), pin.SE3.Identity(), "rotor")
    model.appendBodyToJoint(rotor, pin.Inertia(m_r, np.zeros(3), I_r * np.eye(3)), pin.SE3.Identity())
    model.addFrame(pin.Frame("grasp", base, 0, pin.SE3(np.eye(3), grasp), pin.FrameType.OP_FRAME))
    return SpaceRobot(model, name="rotor_on_base")


def skew(x: np.ndarray) -> np.ndarray:
    return pin.skew(np.asarray(x, dtype=float))


@pytest.mark.parametrize("offset", [0.0, 1.0])
def test_a_single_body_base_capturing_a_point_mass_matches_the_closed_form(offset: float) -> None:
    r"""Closed form of the merge (world axes, base origin = base centre of mass c_b):
    linear: (m_b + m_r) v_b + m_p v_p = (m_b + m_r) v' + m_p (v' + w' x d) (with the mass on the line of the
    base's motion, d = 0: m_b v_b + m_p v_p = (m_b + m_p) v');
    angular about the world origin: c_b x (m_b + m_r) v + R I_b R^T w + I_r (w + dq z) + r_p x m_p v_p
    is the same after, with the point mass moving as v' + w' x d; the rotor's spin z.w + dq is conserved
    (no impulse on its joint)."""
    rng = np.random.default_rng(3)
    m_b, m_r, I_r, m_p = 300.0, 5.0, 0.3, 20.0
    A = rng.normal(size=(3, 3))
    I_b = A @ A.T + 50 * np.eye(3)
    d_local = np.array([offset, 0.3 * offset, -0.2 * offset])
    robot = rotor_on_base(m_b, I_b, m_r, I_r, d_local)
    R = pin.SE3.Random().rotation
    c_b = rng.normal(size=3)
    q_full = robot.full_configuration([0.4], np.concatenate((c_b, pin.Quaternion(R).coeffs())))
    v_w, w_w, dq = rng.normal(size=3), rng.normal(size=3) * 0.2, 0.7
    v = np.concatenate((R.T @ v_w, R.T @ w_w, [dq]))  # Pinocchio: LOCAL base twist
    r_p = c_b + R @ d_local
    v_p = rng.normal(size=3)
    point = pin.Inertia(m_p, np.zeros(3), np.zeros((3, 3)))
    out = capture(robot, q_full, v, "grasp", point, np.concatenate((r_p, [0, 0, 0, 1])),
                  np.concatenate((v_p, [0, 0, 0])))

    z = R[:, 2]
    d = r_p - c_b
    P = (m_b + m_r) * v_w + m_p * v_p
    L = (np.cross(c_b, (m_b + m_r) * v_w) + R @ I_b @ R.T @ w_w + I_r * (w_w + dq * z) + np.cross(r_p, m_p * v_p))
    spin = z @ w_w + dq
    M = m_b + m_r + m_p
    system = np.zeros((6, 6))
    system[:3, :3], system[:3, 3:] = M * np.eye(3), -m_p * skew(d)
    system[3:, :3] = (m_b + m_r) * skew(c_b) + m_p * skew(r_p)
    system[3:, 3:] = R @ I_b @ R.T + I_r * (np.eye(3) - np.outer(z, z)) - m_p * skew(r_p) @ skew(d)
    solution = np.linalg.solve(system, np.concatenate((P, L - I_r * spin * z)))
    v_new, w_new = solution[:3], solution[3:]
    assert np.allclose(R @ out.v[:3], v_new, rtol=0, atol=1e-12 * np.linalg.norm(v_new))
    assert np.allclose(R @ out.v[3:6], w_new, rtol=0, atol=1e-12 * max(np.linalg.norm(w_new), 1e-3))
    assert abs(out.v[6] - (spin - z @ w_new)) <= 1e-12
    if offset == 0.0:  # the textbook line: m_b v_b + m_p v_p = (m_b + m_p) v'
        assert np.allclose((m_b + m_r) * v_w + m_p * v_p, M * R @ out.v[:3], rtol=1e-13, atol=0)


def test_a_torque_free_target_spinning_about_a_principal_axis_follows_the_closed_form() -> None:
    """Body spinning about a principal axis through its centre of mass (its frame origin): the attitude is
    ``R(t) = R_0 exp(t w)``, the centre of mass moves uniformly in the world, ``p(t) = p_0 + R_0 v_0 t``, so
    the LOCAL linear velocity turns, ``v(t) = R(t)^T R_0 v_0``, and ``w`` is constant."""
    pose0 = pin.SE3(pin.utils.rpyToMatrix(0.3, -0.2, 0.5), np.array([1.0, 2.0, 3.0]))
    v0, w = np.array([0.1, -0.2, 0.05]), np.array([0.0, 0.0, 0.8])
    target = Target.box(8.0, [0.3, 0.5, 0.7], pose=pin.SE3ToXYZQUAT(pose0), twist=np.concatenate((v0, w)))
    motion = TargetMotion(target)
    h, steps = 1e-3, 2000
    motion.prepare(step_coefficients(INTEGRATORS["rk4"], h), h)
    for k in range(steps):
        motion.step(k * h)
    t = steps * h
    R = pose0.rotation @ pin.exp3(w * t)
    expected = pin.SE3(R, pose0.translation + pose0.rotation @ v0 * t)
    assert np.allclose(pin.XYZQUATToSE3(motion.pose).homogeneous, expected.homogeneous, rtol=0, atol=1e-10)
    assert np.allclose(motion.twist, np.concatenate((R.T @ pose0.rotation @ v0, w)), rtol=0, atol=1e-10)


def test_a_tumbling_target_keeps_its_momentum_and_energy() -> None:
    """About an intermediate axis with a perturbation: tumbling (no closed form used), but the world
    momentum and the kinetic energy of a free body are conserved."""
    target = Target.of(10.0, [0.5, 1.0, 1.5], com=[0.1, 0.0, -0.05], twist=[0.0, 0.0, 0.0, 0.05, 1.0, 0.05])
    motion = TargetMotion(target)
    h = 1e-3
    motion.prepare(step_coefficients(INTEGRATORS["rk4"], h), h)
    h0, e0 = motion.momentum(), 0.5 * target.twist @ target.inertia.matrix() @ target.twist
    for k in range(5000):
        motion.step(k * h)
    assert np.linalg.norm(motion.momentum() - h0) <= 1e-9 * np.linalg.norm(h0)
    assert abs(0.5 * motion.twist @ target.inertia.matrix() @ motion.twist - e0) <= 1e-9 * e0


def approach_scenario() -> tuple[scenarios.Scenario, Target]:
    scenario = scenarios.paper_two_link()
    scenario.trajectory = QuinticPointToPoint(np.zeros(2), np.array([0.6, -1.0]), 2.0, 0.0)
    target = Target.box(20.0, [0.4, 0.4, 0.4], pose=[2.349, -0.2094, 0.0, 0.0, 0.0, 0.0, 1.0],
                        twist=[0.0, 0.05, 0.0, 0.0, 0.0, 0.5])
    return scenario, target


def test_a_capture_in_a_run_fires_at_the_first_close_sample_and_conserves_momentum() -> None:
    scenario, target = approach_scenario()
    result = ffsr_pin.simulate(scenario.robot, scenario.controller("robust"), scenario.trajectory, t_final=3.5,
                               dt=1e-3, target=target, disturbance=scenario.disturbance,
                               events=[Capture(frame="end_effector", when=TargetWithin("end_effector", 0.02))])
    [event] = result.events
    assert event["kind"] == "capture"
    k = int(np.searchsorted(result.t, event["time"]))
    robot = scenario.robot
    frame = robot.frame_id("end_effector")
    data = robot.model.createData()

    def distance(row: int) -> float:
        q_full = robot.full_configuration(result.q[row], np.concatenate((result.base_position[row],
                                                                         result.base_quaternion[row])))
        pin.framesForwardKinematics(robot.model, data, q_full)
        return float(np.linalg.norm(data.oMf[frame].translation - result.target_pose[row, :3]))

    assert distance(k - 1) > 0.02 >= distance(k)
    assert result.target_attached[k - 1] == 0 and result.target_attached[k] == 1
    # independent momentum across the impact from the recorded states (pre: robot + target; post: merged)
    details = event["details"]
    q_full = robot.full_configuration(result.q[k], np.concatenate((result.base_position[k], result.base_quaternion[k])))
    before = (world_momentum(robot.model, q_full, np.array(details["velocity_before"]))
              + target_momentum(target.inertia, np.array(details["target_pose"]), np.array(details["target_twist"])))
    merged = augmented_model(robot, q_full, "end_effector", target.inertia, np.array(details["target_pose"]))
    after = world_momentum(merged, q_full, np.array(details["velocity_after"]))
    assert np.linalg.norm(after - before) <= 1e-10 * np.linalg.norm(before)
    # the result's momentum (robot plus target) is that momentum, constant over the whole run
    momentum = result.momentum
    assert np.abs(momentum - before).max() <= 1e-9 * np.linalg.norm(before)
    assert details["energy_lost"] > 0
    # the target rides with the end effector after the capture
    poses = result.target_pose[k:]
    assert np.isfinite(poses).all() and abs(np.linalg.norm(poses[:, 3:], axis=1) - 1).max() < 1e-12


def test_release_lets_the_target_go_with_the_frame_twist_and_keeps_the_momentum() -> None:
    scenario, target = approach_scenario()
    result = ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=2.0,
                               dt=1e-3, target=target,
                               events=[Capture(at=0.5, frame="end_effector"), Release(at=1.2)])
    capture_event, release = result.events
    assert [e["kind"] for e in result.events] == ["capture", "release"]
    assert abs(release["time"] - 1.2) < 1e-9
    assert release["details"]["momentum_error"] <= 1e-10
    h0 = result.momentum[0]
    assert np.abs(result.momentum - h0).max() <= 1e-9 * np.linalg.norm(h0)
    k = int(np.searchsorted(result.t, release["time"]))
    assert result.target_attached[k] == 0 and result.target_attached[k - 1] == 1
    # after the release the target drifts: its pose moves by exp of its (constant, principal-axis-free) twist
    assert not np.allclose(result.target_pose[-1], result.target_pose[k])


def test_capture_target_example_recovers_under_5_mrad_within_3_s(tmp_path: Path) -> None:
    """examples/capture_target.toml with the CLI: the .npz holds the momentum of robot plus target and the
    events; after the capture `robust` (on its nominal, pre-capture model) is back under 5 mrad within 3 s."""
    example = ROOT / "examples" / "capture_target.toml"
    completed = subprocess.run([sys.executable, "-m", "ffsr_pin.cli", "simulate", str(example), "--out", str(tmp_path),
                                "--quiet", "--no-figures"], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    result = ffsr_pin.SimulationResult.load(tmp_path / "robust.npz")
    assert result.momentum.shape == (len(result.t), 6)
    assert [e["kind"] for e in result.events] == ["capture"]
    spec = config.load_spec(ROOT / "examples" / "capture_target.toml")
    target = config.scenario_from_spec(spec, base_dir=ROOT / "examples").target
    before = target_momentum(target.inertia, target.pose, target.twist)  # the robot starts at rest
    assert np.abs(result.momentum - before).max() <= 1e-9 * np.linalg.norm(before)
    t_capture = result.events[0]["time"]
    error = np.abs(result.q_ref - result.q).max(axis=1)
    after = result.t >= t_capture
    late = result.t >= t_capture + 3.0
    assert error[after].max() > 5e-3  # the impact does disturb the arm
    assert error[late].max() < 5e-3
    recovery = metrics.recovery_time(result, "capture")
    assert recovery is not None and recovery <= 3.0
    written = json.loads((tmp_path / "metrics.json").read_text())["metrics"]["capture"]
    assert written["recovery_time"] == recovery and written["time"] == t_capture
    assert written["energy_lost"] == result.events[0]["details"]["energy_lost"] > 0


def test_the_playback_draws_the_target_as_its_box(tmp_path: Path) -> None:
    """The box drawn is the uniform box of the target's mass and moments: a box target gives back its sides."""
    from ffsr_pin import viz
    from ffsr_pin.viz.sampling import sample_result

    scenario, target = approach_scenario()
    result = ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=1.0,
                               dt=1e-3, target=target, events=[Capture(at=0.5)])
    loaded = ffsr_pin.SimulationResult.load(result.save(tmp_path / "run.npz"))
    playback = sample_result(scenario.robot, loaded)
    assert playback.target is not None and playback.target.shape == (len(playback.times), 7)
    assert np.allclose(playback.target_sides, [0.4, 0.4, 0.4], rtol=1e-12)
    frames = np.round(playback.times * 1000).astype(int)
    assert np.array_equal(playback.target, loaded.target_pose[frames])
    assert viz.export_html(loaded, tmp_path / "play.html", robot=scenario.robot).stat().st_size > 100_000


def test_a_release_after_a_payload_change_takes_off_the_target_only() -> None:
    """Capture, a payload on link1, release: after the release the robot is the initial one plus the payload
    (built here), and its momentum plus the released target's is the run's momentum."""
    scenario, target = approach_scenario()
    payload = pin.Inertia(4.0, np.array([0.2, 0.0, 0.0]), np.diag([0.05, 0.06, 0.07]))
    result = ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=1.2,
                               dt=1e-3, target=target,
                               events=[Capture(at=0.3), PayloadChange(at=0.6, frame="link1", payload=payload),
                                       Release(at=0.9)])
    assert [e["kind"] for e in result.events] == ["capture", "payload", "release"]
    release = result.events[2]["details"]
    k = int(np.searchsorted(result.t, result.events[2]["time"]))
    robot = scenario.robot
    model = pin.Model(robot.model)
    link1 = model.getFrameId("link1")
    joint = model.frames[link1].parentJoint
    model.inertias[joint] = model.inertias[joint] + model.frames[link1].placement.act(payload)
    q_full = robot.full_configuration(result.q[k], np.concatenate((result.base_position[k], result.base_quaternion[k])))
    total = (world_momentum(model, q_full, np.array(release["velocity"]))
             + target_momentum(target.inertia, np.array(release["target_pose"]), np.array(release["target_twist"])))
    h0 = result.momentum[0]
    assert np.linalg.norm(total - h0) <= 1e-9 * np.linalg.norm(h0)
    assert np.abs(result.momentum - h0).max() <= 1e-9 * np.linalg.norm(h0)


# ---------------------------------------------------------------------------- what cannot happen is said
def _ee_distance(robot: SpaceRobot, result: ffsr_pin.SimulationResult, row: int, point: np.ndarray) -> float:
    """Distance [m] of the end effector from ``point`` at a recorded row (FK of the recorded base pose and q)."""
    q_full = robot.full_configuration(result.q[row], np.concatenate((result.base_position[row],
                                                                     result.base_quaternion[row])))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q_full)
    return float(np.linalg.norm(data.oMf[robot.frame_id("end_effector")].translation - point))


def test_a_capture_by_time_of_a_target_out_of_reach_stops_the_run_keeping_the_result() -> None:
    """A target 100 m away, captured "at t = 0.3 s": refused with the distance (it used to be welded on rigidly,
    97 m from the grasp frame); the exception carries the run up to the event."""
    scenario, _ = approach_scenario()
    far = Target.box(20.0, [0.4, 0.4, 0.4], pose=[100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    with pytest.raises(ffsr_pin.ConfigurationError, match=r"events\[0\] \(capture\) at t = 0\.3 s: the target's "
                                                          r"grasp point is .* m from 'end_effector', beyond the "
                                                          r"capture's reach of 0\.5 m") as info:
        ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=1.0, dt=1e-3,
                          target=far, events=[Capture(at=0.3)])
    error = info.value
    assert isinstance(error, ffsr_pin.exceptions.EventError) and error.time == pytest.approx(0.3) and error.event == 0
    partial = error.partial
    assert partial is not None and len(partial) == 300 and partial.t[-1] == pytest.approx(0.299)
    reported = float(str(error).split("grasp point is ")[1].split(" m")[0])
    # the end effector moves well under a millimetre in the last period: the figure is the FK distance to the box
    assert abs(reported - _ee_distance(scenario.robot, partial, 299, np.array([100.0, 0.0, 0.0]))) < 1e-3


def test_the_capture_reach_is_a_stated_parameter() -> None:
    """At t = 0.5 s the approach scenario's grasp point is 0.29 m from the end effector: inside the default reach
    (0.5 m), refused with reach = 0.2 m, accepted with reach = 0.3 m; a distance trigger beyond the reach is
    refused before the run."""
    scenario, target = approach_scenario()
    run = {"t_final": 0.6, "dt": 1e-3, "target": target}
    with pytest.raises(ffsr_pin.exceptions.EventError, match=r"0\.2897 m from 'end_effector', beyond the capture's "
                                                             r"reach of 0\.2 m"):
        ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, **run,
                          events=[Capture(at=0.5, reach=0.2)])
    for events in ([Capture(at=0.5, reach=0.3)], [Capture(at=0.5)]):
        result = ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, **run,
                                   events=events)
        assert [e["kind"] for e in result.events] == ["capture"]
    calls: list[int] = []
    with pytest.raises(ffsr_pin.ConfigurationError, match=r"events\[0\] \(capture\): its trigger fires with the "
                                                          r"target up to 1 m .* beyond the capture's reach of 0\.5 m"):
        ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, **run,
                          callback=lambda k, t: calls.append(k),
                          events=[Capture(when=TargetWithin("end_effector", 1.0))])
    assert calls == []  # refused before the run
    with pytest.raises(ffsr_pin.ConfigurationError, match=r"'reach' must be > 0"):
        ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, **run,
                          events=[Capture(at=0.5, reach=-1.0)])


def test_events_that_can_never_fire_are_refused_before_the_run() -> None:
    """A distance trigger while the target is held (a release, a payload change) can never hold."""
    scenario, target = approach_scenario()
    payload = pin.Inertia(1.0, np.zeros(3), np.diag([0.01, 0.01, 0.01]))
    for events, kind in (([Capture(at=0.3), Release(when=TargetWithin("end_effector", 0.05))], "release"),
                         ([Capture(at=0.3), PayloadChange(when=TargetWithin("link1", 0.05), frame="link1",
                                                          payload=payload)], "payload")):
        with pytest.raises(ffsr_pin.ConfigurationError, match=rf"events\[1\] \({kind}\): its trigger .* can never "
                                                              r"hold: the target is held from events\[0\]"):
            ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=0.6, dt=1e-3,
                              target=target, events=events)


def test_an_event_that_never_fired_is_said_with_the_closest_distance() -> None:
    """A capture by distance of a target that stays 3 m away: the run ends, a ScheduleWarning and
    meta["events_not_fired"] give the closest the end effector came (the FK minimum over the recorded rows)."""
    scenario, _ = approach_scenario()
    still = Target.box(20.0, [0.4, 0.4, 0.4], pose=[4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    with pytest.warns(ffsr_pin.exceptions.ScheduleWarning, match=r"2 event\(s\) never fired: events\[0\] \(capture\): "
                                                                 r"the frame 'end_effector' came no closer than"):
        result = ffsr_pin.simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=0.5,
                                   dt=1e-3, target=still,
                                   events=[Capture(when=TargetWithin("end_effector", 0.02)), Release(at=0.4)])
    assert result.events == []
    capture_record, release_record = result.meta["events_not_fired"]
    gaps = [_ee_distance(scenario.robot, result, k, np.array([4.0, 1.0, 0.0])) for k in range(len(result))]
    assert capture_record["armed"] and capture_record["closest_distance"] == pytest.approx(min(gaps), abs=1e-12)
    assert capture_record["closest_time"] == pytest.approx(result.t[int(np.argmin(gaps))])
    assert not release_record["armed"] and "not armed" in release_record["why"]


def test_the_command_line_keeps_the_run_before_a_refused_capture(tmp_path: Path, capsys) -> None:
    from ffsr_pin import cli

    text = (ROOT / "examples" / "capture_target.toml").read_text()
    text = text.replace("position = [2.349, -0.3594, 0.0]", "position = [100.0, 0.0, 0.0]")
    text = text.replace("distance = 0.02 ", "time = 0.2 ").replace("duration = 8.0 ", "duration = 0.5 ")
    path = tmp_path / "far.toml"
    path.write_text(text)
    assert cli.main(["simulate", str(path), "--out", str(tmp_path / "out"), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "ffsr-pin: error: " in err and "beyond the capture's reach" in err and "Traceback" not in err
    partial = ffsr_pin.SimulationResult.load(tmp_path / "out" / "robust.partial.npz")
    assert len(partial) == 200 and f"written to {tmp_path / 'out' / 'robust.partial.npz'}" in err
