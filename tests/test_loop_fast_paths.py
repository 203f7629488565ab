"""The closed loop's per-period short paths (issue 22, task-space loop) compute what the checked, general paths
compute, bitwise: the task reference sampled into one read-only buffer, the observation built from the plant's
state without re-checking it, the controller's internals recorded attribute by attribute."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from ffsr_pin import scenarios, simulate
from ffsr_pin.control.task_space import OperationalSpaceController
from ffsr_pin.control.task_space.observation import FrameObservation, Observation, observe
from ffsr_pin.control.task_space.paths import CirclePath, LinePath, SlerpOrientation, TaskReference, TaskTrajectory
from ffsr_pin.scenario.files.reader import load_scenario
from ffsr_pin.sim.record import RunLog
from ffsr_pin.trajectories import Reference

ROOT = Path(__file__).resolve().parents[1]


def two_link_task(t_final: float = 0.1) -> tuple[Any, TaskTrajectory, np.ndarray]:
    """The paper's two-link robot and a short position-only line of its end effector (reachable by the IK)."""
    robot = scenarios.paper_two_link().robot
    q0 = np.array([0.4, 0.3])
    start = robot.joint_coordinates(robot.full_configuration(q0))
    pin.forwardKinematics(robot.model, robot.data, robot.full_configuration(q0))
    p0 = pin.updateFramePlacement(robot.model, robot.data, robot.frame_id("end_effector")).translation.copy()
    path = LinePath(p0, p0 + [0.002, 0.001, 0.0], 0.1)
    return robot, TaskTrajectory(robot, "end_effector", path, None, start, t_final=t_final), q0


@pytest.mark.parametrize("posed", [False, True])
def test_a_task_sample_holds_the_paths_own_values_read_only_and_leaves_the_paths_arrays_alone(posed: bool) -> None:
    if posed:  # the Panda's pose task: a circle and a held orientation
        trajectory = load_scenario(ROOT / "examples" / "panda_task_space.toml").trajectory
        assert isinstance(trajectory.position, CirclePath)
        assert isinstance(trajectory.orientation, SlerpOrientation)
    else:
        _, trajectory, _ = two_link_task()
    for t in (0.0, 0.037, 0.1, 0.5):
        ref = trajectory.sample(t)
        p, dp, ddp = trajectory.position.sample(t)
        if posed:
            R, w, dw = trajectory.orientation.sample(t)
            assert ref.rotation is not None and np.array_equal(ref.rotation, R)
        else:
            R, w, dw = None, np.zeros(3), np.zeros(3)
            assert ref.rotation is None
        for got, want in ((ref.position, p), (ref.velocity, dp), (ref.acceleration, ddp),
                          (ref.angular_velocity, w), (ref.angular_acceleration, dw)):
            assert got.shape == want.shape and np.array_equal(got, want)  # bitwise: copied, not recomputed
        # [linear; angular]: the cached views of the sample's buffer are the concatenations (the properties'
        # definition); a position task's are its linear parts themselves
        if posed:
            assert np.array_equal(ref.twist, np.concatenate([dp, w]))
            assert np.array_equal(ref.task_acceleration, np.concatenate([ddp, dw]))
        else:
            assert ref.twist is ref.velocity and ref.task_acceleration is ref.acceleration
        # built field by field at once (not through __init__): every field of the dataclass, and nothing else but
        # the two cached properties
        assert set(vars(ref)) - {"twist", "task_acceleration"} == {f.name for f in dataclasses.fields(TaskReference)}
        arrays = [ref.q, ref.dq, ref.ddq, ref.position, ref.velocity, ref.acceleration, ref.angular_velocity,
                  ref.angular_acceleration, ref.twist, ref.task_acceleration] + (
                      [] if ref.rotation is None else [ref.rotation])
        for array in arrays:
            assert not array.flags.writeable
            with pytest.raises(ValueError, match="read-only"):
                array[0] = 1.0
        again = trajectory.sample(t)  # a new buffer per sample: nothing shared between two samples
        assert not np.shares_memory(again.position, ref.position)
    if not posed:  # the path's own arrays stay writeable (only the sample's copy is read-only)
        assert trajectory.position.start.flags.writeable and trajectory.position.goal.flags.writeable


class Recording(OperationalSpaceController):
    """The operational-space law (regularized: the planar two-link arm moves in a plane), keeping every
    observation the loop hands it."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.seen: list[Observation] = []

    def compute_observed(self, t: float, obs: Observation, ref: Reference) -> np.ndarray:
        self.seen.append(obs)
        return super().compute_observed(t, obs, ref)


class OwnInternals(Recording):
    """The same law with an ``internals`` of its own (the general path of the record: one dict per period)."""

    def internals(self) -> dict[str, np.ndarray]:
        return {name: np.asarray(getattr(self, name), dtype=float) for name in self.log_names}


def test_the_loops_observation_is_observe_of_the_recorded_state() -> None:
    robot, trajectory, q0 = two_link_task()
    law = Recording(2, "end_effector", Kp_task=100.0, Kd_task=20.0, regularization=1e-3)
    result = simulate(robot, law, trajectory, t_final=0.05, dt=1e-3, q0=q0)
    assert len(law.seen) == len(result.t) == 51
    q_full = np.concatenate([result.base_position, result.base_quaternion, result.q], axis=1)
    for k in (0, 1, 25, 50):
        seen = law.seen[k]
        velocity = np.concatenate([seen.base_twist, seen.dq])
        want = observe(robot, q_full[k], velocity, ("end_effector",), t=result.t[k], q=result.q[k])
        assert np.array_equal(seen.dq, result.dq[k])  # (its base pose: the recorded one normalized, as observe's)
        assert set(vars(seen)) == {f.name for f in dataclasses.fields(Observation)}  # built field by field at once
        assert set(vars(seen.frame("end_effector"))) == {f.name for f in dataclasses.fields(FrameObservation)}
        for name in ("q", "dq", "base_pose", "base_rotation", "base_twist", "base_jacobian", "M", "bias"):
            assert np.array_equal(getattr(seen, name), getattr(want, name)), name
        for name in ("position", "rotation", "twist", "jacobian", "drift"):
            assert np.array_equal(getattr(seen.frame("end_effector"), name),
                                  getattr(want.frame("end_effector"), name)), name


def test_internals_recorded_attribute_by_attribute_equal_those_of_internals(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = {"attributes": 0}
    original = RunLog.record_attributes

    def counted(self: RunLog, *args: Any) -> None:
        calls["attributes"] += 1
        original(self, *args)

    monkeypatch.setattr(RunLog, "record_attributes", counted)
    robot, trajectory, q0 = two_link_task()
    runs = {}
    for cls in (Recording, OwnInternals):
        before = calls["attributes"]
        law = cls(2, "end_effector", Kp_task=100.0, Kd_task=20.0, regularization=1e-3)
        runs[cls] = simulate(robot, law, trajectory, t_final=0.05, dt=1e-3, q0=q0)
        taken = calls["attributes"] - before
        assert taken == (51 if cls is Recording else 0), (cls.__name__, taken)  # each path taken where it applies
    fast, general = runs[Recording], runs[OwnInternals]
    for name in OperationalSpaceController.log_names:
        a, b = getattr(fast, name), getattr(general, name)
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name
    assert np.isnan(fast.ee_rotation_ref).all()  # a position task: NaN rotations, recorded as such
    assert math.isfinite(float(fast.task_error[-1]))
    assert np.array_equal(fast.q, general.q) and np.array_equal(fast.tau, general.tau)


def test_the_loops_normalized_state_is_a_new_array_and_leaves_the_plants_state_alone() -> None:
    """normalized_plant_state (the loop's per-period path) is bitwise normalized_configuration (the checked one) and
    neither writes into the plant's state nor shares memory with it (it relies on Pinocchio's normalize returning a
    new vector)."""
    from ffsr_pin.dynamics.configuration import normalized_configuration, normalized_plant_state

    robot = load_scenario(ROOT / "examples" / "panda_task_space.toml").robot
    rng = np.random.default_rng(22)
    quaternion = pin.Quaternion(pin.exp3(rng.standard_normal(3))).coeffs()  # [x, y, z, w]
    q_full = robot.full_configuration(rng.uniform(-1.0, 1.0, robot.n),
                                      np.concatenate([rng.standard_normal(3), quaternion]))
    q_full[3:7] *= 1.0 + 3e-9  # a unit block off by rounding, as integration leaves it
    state = q_full.copy()
    normalized = normalized_plant_state(robot.model, q_full)
    assert np.array_equal(q_full, state) and not np.shares_memory(normalized, q_full)
    assert np.array_equal(normalized, normalized_configuration(robot.model, q_full))
    assert not np.array_equal(normalized, q_full)  # it did normalize
