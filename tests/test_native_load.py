"""Known parametric disturbances evaluated in the compiled plant step (ffsr_pin.disturbances.NativeLoad).

The reference is the same disturbance called from Python at every stage (the callback path, forced by a
wrapper with no native form): the native path must give the same states to rounding (1e-14 of their scale)
on the two-link robot and the 7-joint Panda, single plants and batches, and a run must say which path its
load took. A patched ``__call__`` that raises proves that the native path calls no Python.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from conftest import build_robot, on_backend
from ffsr_pin import PDController, SpaceRobot, simulate
from ffsr_pin.disturbances import (
    BoundedRandom,
    Disturbance,
    Friction,
    NativeLoad,
    PaperDisturbance,
    native_load,
    stacked_load,
)
from ffsr_pin.sim.batch import simulate_batch
from ffsr_pin.sim.plant import FreeFloatingPlant, step_coefficients
from ffsr_pin.trajectories import paper_trajectory

pytestmark = pytest.mark.filterwarnings("ignore::ffsr_pin.sim.plant.JointDynamicsWarning")  # the Panda's damping

RTOL = 1e-14
ROBOTS = ["two_link", "panda_on_base"]


class AsCallback(Disturbance):
    """``inner`` with no native form: the compiled step calls it at every stage (the reference path)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return np.asarray(self.inner(t, q, dq), dtype=float)


def disturbances(n: int) -> dict[str, Disturbance]:
    return {
        "paper": PaperDisturbance(0.1),
        "paper_sum": PaperDisturbance(0.05, "sum"),
        "friction": Friction(np.linspace(0.1, 0.5, n), 0.2, 0.05),
        "sum": PaperDisturbance(0.1) + Friction(0.3, 0.2) + Friction(0.0, np.linspace(0.0, 0.1, n), 0.5),
    }


def start(robot: SpaceRobot, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A moving state (q_full, v) and a held torque, seeded; small enough for the Panda's fingers."""
    rng = np.random.default_rng(seed)
    q = pin.neutral(robot.model)
    q[7:] = rng.uniform(-0.5, 0.5, robot.n)
    v = np.zeros(robot.model.nv)
    v[6:] = rng.uniform(-0.5, 0.5, robot.n)
    return q, v, rng.uniform(-0.05, 0.05, robot.n)


def plant_run(plant: FreeFloatingPlant, seed: int, steps: int = 200, h: float = 1e-3) -> np.ndarray:
    """``steps`` plant steps from :func:`start` (t from 0.3 s, where sin t is not small): (steps, nq + nv)."""
    q, v, tau = start(plant.robot, seed)
    rows = []
    for k in range(steps):
        q, v = plant.step(0.3 + k * h, q, v, tau, h)
        rows.append(np.concatenate([q, v]))
    return np.array(rows)


def assert_close(got: np.ndarray, expected: np.ndarray) -> None:
    assert np.all(np.isfinite(expected))
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=RTOL * np.abs(expected).max())


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("kind", ["paper", "paper_sum", "friction", "sum"])
def test_native_step_equals_the_callback(name: str, kind: str, robot_files: Any) -> None:
    robot = on_backend(build_robot(name, robot_files), "compiled")
    disturbance = disturbances(robot.n)[kind]
    native = FreeFloatingPlant(robot, disturbance)
    callback = FreeFloatingPlant(robot, AsCallback(disturbance))
    assert (native.stepper.joint_load, callback.stepper.joint_load) == ("native", "callback")
    assert_close(plant_run(native, 1), plant_run(callback, 1))


def test_native_joint_friction_plus_disturbance_equals_the_callback(robot_files: Any) -> None:
    robot = on_backend(build_robot("panda_on_base", robot_files), "compiled")  # URDF damping 0.003 per joint
    disturbance = disturbances(robot.n)["sum"]
    native = FreeFloatingPlant(robot, disturbance, joint_friction=True)
    callback = FreeFloatingPlant(robot, AsCallback(disturbance), joint_friction=True)
    assert (native.stepper.joint_load, callback.stepper.joint_load) == ("native", "callback")
    assert_close(plant_run(native, 2), plant_run(callback, 2))


def batch_run(plants: list[FreeFloatingPlant], h: float = 1e-3, steps: int = 100) -> tuple[str, np.ndarray]:
    """The plants stepped together by their backend's batch stepper: (its joint_load, (steps, B, nq + nv))."""
    stepper = plants[0].backend.batch_stepper([p.backend for p in plants], [p.stepper for p in plants],
                                              stacked_load([p.load for p in plants]))
    stepper.set_coefficients(step_coefficients(plants[0].tableau, h))
    starts = [start(p.robot, seed) for seed, p in enumerate(plants)]
    Q, V = np.array([s[0] for s in starts]), np.array([s[1] for s in starts])
    TAU, active = np.array([s[2] for s in starts]), np.ones(len(plants))
    rows = []
    for k in range(steps):
        Q, V, _, _ = stepper.step(0.3 + k * h, Q, V, TAU, active, np.inf)
        rows.append(np.hstack([Q, V]))
    return stepper.joint_load, np.array(rows)


@pytest.mark.parametrize("name", ROBOTS)
def test_native_batch_step_equals_the_callback(name: str, robot_files: Any) -> None:
    robot = on_backend(build_robot(name, robot_files), "compiled")
    loads: list[Disturbance | None] = [PaperDisturbance(0.1), None, PaperDisturbance(0.3) + Friction(0.2, 0.1)]
    native = [FreeFloatingPlant(robot, d) for d in loads]
    callback = [FreeFloatingPlant(robot, None if d is None else AsCallback(d)) for d in loads]
    path, got = batch_run(native)
    reference_path, expected = batch_run(callback)
    assert (path, reference_path) == ("native", "callback")
    assert_close(got, expected)


@pytest.fixture
def calls_raise(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every call of the paper disturbance or of friction from Python raises."""
    def refuse(self: Any, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        raise AssertionError("the disturbance was called from Python")
    monkeypatch.setattr(PaperDisturbance, "__call__", refuse)
    monkeypatch.setattr(Friction, "__call__", refuse)


def test_compiled_runs_call_no_python_load(calls_raise: None, robot_files: Any) -> None:
    robot = on_backend(build_robot("two_link", robot_files), "compiled")
    disturbance = PaperDisturbance(0.1) + Friction(0.1, 0.05)
    kwargs: dict[str, Any] = {"t_final": 0.05, "dt": 1e-3}
    result = simulate(robot, PDController(2, Kp=20.0, Kd=15.0), paper_trajectory(), disturbance=disturbance, **kwargs)
    assert result.meta["joint_load"] == "native"
    outcomes = simulate_batch([robot, robot], PDController(2, Kp=20.0, Kd=15.0).batched(2), paper_trajectory(),
                              disturbances=[disturbance, PaperDisturbance(0.2)], **kwargs)
    assert [o.meta["joint_load"] for o in outcomes] == ["native", "native"]
    python = on_backend(build_robot("two_link", robot_files), "python")
    with pytest.raises(AssertionError, match="called from Python"):  # the patch does reach a Python run
        simulate(python, PDController(2, Kp=20.0, Kd=15.0), paper_trajectory(), disturbance=disturbance, **kwargs)


def test_python_backend_calls_the_load_and_agrees(robot_files: Any) -> None:
    two_link = build_robot("two_link", robot_files)
    disturbance = PaperDisturbance(0.1) + Friction(0.1, 0.05)
    runs = {}
    for backend in ("python", "compiled"):
        runs[backend] = simulate(on_backend(two_link, backend), PDController(2, Kp=20.0, Kd=15.0), paper_trajectory(),
                                 disturbance=disturbance, t_final=0.2, dt=1e-3)
    assert (runs["python"].meta["joint_load"], runs["compiled"].meta["joint_load"]) == ("callback", "native")
    for key in ("q", "dq"):  # the backends' agreement elsewhere (tests/test_kernel.py): to rounding
        np.testing.assert_allclose(runs["compiled"].arrays[key], runs["python"].arrays[key], rtol=0.0, atol=1e-12)


def test_other_loads_keep_the_callback_and_say_so(robot_files: Any) -> None:
    robot = on_backend(build_robot("two_link", robot_files), "compiled")

    class Doubled(PaperDisturbance):  # another formula under a known class: not its native form
        def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
            return 2.0 * super().__call__(t, q, dq)

    for load in (BoundedRandom(0.1, 2, seed=3), Doubled(0.1), PaperDisturbance(0.1) + BoundedRandom(0.1, 2)):
        assert native_load(load, 2) is None
        assert FreeFloatingPlant(robot, load).stepper.joint_load == "callback"
    result = simulate(robot, PDController(2, Kp=20.0, Kd=15.0), paper_trajectory(), disturbance=Doubled(0.1),
                      t_final=0.02, dt=1e-3)
    assert result.meta["joint_load"] == "callback"
    assert simulate(robot, PDController(2, Kp=20.0, Kd=15.0), paper_trajectory(), t_final=0.02,
                    dt=1e-3).meta["joint_load"] == "none"


def test_a_load_of_the_wrong_size_keeps_the_callback_and_its_error(robot_files: Any) -> None:
    robot = on_backend(build_robot("two_link", robot_files), "compiled")
    friction = Friction(np.ones(3))  # three joints' coefficients on a two-joint robot
    assert native_load(friction, 2) is None and NativeLoad.of(2, velocity=np.ones(3)) is None
    plant = FreeFloatingPlant(robot, friction)
    assert plant.stepper.joint_load == "callback"
    q, v, tau = start(robot, 0)
    with pytest.raises(ValueError, match="broadcast"):  # NumPy's, from the callback, as without a native path
        plant.step(0.0, q, v, tau, 1e-3)
