"""The task-space observation on both dynamics backends: the compiled one (one C++ call) against the Python one
(Pinocchio's bindings through ``reduction.task_space_terms``), and no silent fall-back to the Python one.

The Python path itself is checked against independent references in tests/test_task_space.py (finite differences of
the frame pose along zero-momentum motion, the task acceleration of the true plant).
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import build_robot, on_backend
from ffsr_pin import SpaceRobot
from ffsr_pin.control.task_space import LinePath, OperationalSpaceController, SlerpOrientation, TaskTrajectory
from ffsr_pin.control.task_space.observation import Observation, observe
from ffsr_pin.dynamics import backend as backends
from ffsr_pin.dynamics import reduction
from ffsr_pin.sim.loop import simulate

ROBOTS = ["two_link", "panda_on_base", "dual_arm", "random_chain12", "kinova"]
_ARMS: dict[str, SpaceRobot] = {}


def robot_named(name: str, robot_files) -> SpaceRobot:
    if name == "kinova":  # continuous joints: (cos, sin) blocks in the configuration
        if name not in _ARMS:
            _ARMS[name] = SpaceRobot.from_example_robot("kinova", base_mass=100.0, base_inertia=(10.0, 12.0, 14.0))
        return _ARMS[name]
    return build_robot(name, robot_files)


def random_state(robot: SpaceRobot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A full state with a random base pose and a random full velocity (the base twist too: any momentum)."""
    quat = rng.standard_normal(4)
    pose = np.concatenate([rng.standard_normal(3), quat / np.linalg.norm(quat)])
    q_full = robot.full_configuration(rng.uniform(-1.5, 1.5, robot.n), pose)
    return q_full, rng.standard_normal(robot.model.nv)


def frames_of(robot: SpaceRobot, rng: np.random.Generator) -> list[str]:
    """The end effector and two other frames of the robot (body and joint frames alike)."""
    names = [f.name for f in robot.model.frames][1:]  # not the universe
    others = [str(n) for n in rng.choice(names, size=2, replace=False)]
    return [robot.end_effector_frame, *others]


def fields(obs: Observation) -> dict[str, np.ndarray]:
    out = {k: np.asarray(getattr(obs, k)) for k in ("q", "dq", "base_pose", "base_rotation", "base_twist",
                                                   "base_jacobian", "M", "bias")}
    for name, frame in obs.frames.items():
        for k in ("position", "rotation", "twist", "jacobian", "drift"):
            out[f"{name}.{k}"] = getattr(frame, k)
    return out


@pytest.mark.parametrize("name", ROBOTS)
def test_the_compiled_observation_is_the_python_one(name: str, robot_files) -> None:
    """Every field of the observation, on random states (random base pose and twist, random frames), agrees to
    1e-12 of its size between the backends."""
    robot = robot_named(name, robot_files)
    compiled, python = on_backend(robot, "compiled"), on_backend(robot, "python")
    rng = np.random.default_rng(7)
    for _ in range(4):
        q_full, v = random_state(robot, rng)
        frames = frames_of(robot, rng)
        fast = fields(observe(compiled, q_full, v, frames, t=0.5))
        reference = fields(observe(python, q_full, v, frames, t=0.5))
        assert fast.keys() == reference.keys()
        for key, expected in reference.items():
            assert fast[key].shape == expected.shape, key
            scale = max(1.0, float(np.abs(expected).max()))
            np.testing.assert_allclose(fast[key], expected, rtol=0, atol=1e-12 * scale, err_msg=f"{name}: {key}")
        assert np.abs(reference[f"{frames[0]}.drift"]).max() > 1e-3  # the drift terms are not trivially zero


@pytest.mark.filterwarnings("ignore::ffsr_pin.sim.plant.JointDynamicsWarning")  # the URDF's velocity limits
def test_the_compiled_robot_never_takes_the_python_path(monkeypatch: pytest.MonkeyPatch, robot_files) -> None:
    """With the compiled backend, ``observe`` and a closed loop of a task-space law run with the Python path's
    terms disabled (they raise): no silent fall-back. The same calls on the Python backend do reach them."""
    robot = robot_named("kinova", robot_files)
    compiled, python = on_backend(robot, "compiled"), on_backend(robot, "python")
    assert compiled.backend.name == "compiled"

    def disabled(*args: object, **kwargs: object) -> None:
        raise AssertionError("the Python path of the observation was taken")

    frame = robot.end_effector_frame
    q0 = np.array([0.3, 2.9, 1.3, -2.07, 1.4, 3.0])
    start = observe(python, compiled.full_configuration(q0), np.zeros(robot.model.nv), [frame]).frame(frame)
    path = LinePath(start.position, start.position + [0.0, 0.01, 0.0], duration=0.04, t0=0.0)
    trajectory = TaskTrajectory(compiled, frame, path, SlerpOrientation(start.rotation, start.rotation, 1.0), q0,
                                t_final=0.05)
    monkeypatch.setattr(reduction, "task_space_terms", disabled)
    monkeypatch.setattr(backends.PythonBackend, "observation", disabled)
    q_full, v = random_state(robot, np.random.default_rng(3))
    obs = observe(compiled, q_full, v, [frame])
    assert obs.frame(frame).jacobian.shape == (6, robot.n)
    result = simulate(compiled, OperationalSpaceController(robot.n, frame), trajectory, t_final=0.05, dt=1e-3,
                      q0=q0, progress=False)
    assert np.isfinite(result["tau"]).all() and len(result["t"]) == 51
    with pytest.raises(AssertionError, match="Python path"):
        observe(python, q_full, v, [frame])
