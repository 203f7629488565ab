"""External wrenches on frames (ffsr_pin.dynamics.wrenches) against independent references.

* Pinocchio's ``fext`` built by the plant equals the Jacobian-transpose route ``aba(tau + J^T w)``.
* Impulse-momentum theorem: the change of the total momentum about the world origin over a run equals
  the integrated wrench transported to the world origin, computed here from the logged states with
  the test's own kinematics and the wrench laws written out here (composite Simpson on each smooth
  piece between pulse edges), to <= 1e-9 relative, both backends.
* A constant local wrench on a free body (a base with a decoupled wheel): closed form.
* A constant world force: the centre of mass moves as c0 + c0' t + f t^2 / (2 m).
* The compiled and Python plant paths agree to rounding with every kind, a state-dependent one included.
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import simpson

import ffsr_pin
from conftest import build_robot, on_backend
from ffsr_pin import SpaceRobot, configuration, simulate
from ffsr_pin.control.base import Controller
from ffsr_pin.dynamics.wrenches import ConstantWrench, FunctionWrench, PulseWrench, SineWrench, WrenchSet
from ffsr_pin.exceptions import ConfigurationError, NonFiniteError, ScheduleWarning, ShapeError, UnknownFrameError
from ffsr_pin.sim.loop import FreeFloatingPlant, WrenchEdgeWarning
from ffsr_pin.trajectories import Reference, paper_trajectory
from scenario_factory import PD_GAINS, scenario_toml
from test_simulation import rotor_urdf

pytestmark = pytest.mark.filterwarnings("ignore::ffsr_pin.sim.loop.JointDynamicsWarning")  # URDF damping, limits

IMPULSE_MOMENTUM = 1e-9  # the floor (relative)
BACKEND_AGREEMENT = 1e-12  # relative to the size of the compared array


class ZeroTorque(Controller):
    """No joint torque: the motion is smooth, so the logged wrench is integrated to quadrature accuracy."""

    name = "zero"

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        return np.zeros(self.n)


@pytest.fixture
def two_link_robot(robot_files) -> SpaceRobot:
    return build_robot("two_link", robot_files)


@pytest.fixture(params=["two_link", "panda_on_base"])
def robot_name(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def base_frame(robot: SpaceRobot) -> str:
    """The frame of the base body (a BODY frame on the free flyer, joint 1)."""
    return next(f.name for f in robot.model.frames if f.parentJoint == 1 and f.type == pin.FrameType.BODY)


def start_state(robot: SpaceRobot, seed: int) -> dict[str, np.ndarray]:
    """A moving, rotated start: joint rates, a non-identity base pose and a non-zero momentum."""
    rng = np.random.default_rng(seed)
    quat = rng.standard_normal(4)
    return {"q0": 0.3 * rng.standard_normal(robot.n), "dq0": 0.4 * rng.standard_normal(robot.n),
            "base_pose0": np.concatenate([rng.standard_normal(3), quat / np.linalg.norm(quat)]),
            "momentum0": rng.standard_normal(6)}


# The wrench laws written out independently of ffsr_pin.dynamics.wrenches: (kind, frame role, expression, parameters).
CASES = {
    "pulse_world_on_base+sines_local_on_ee": [
        ("pulse", "base", "world", {"w": [30.0, -10.0, 20.0, 4.0, -6.0, 5.0], "t0": 0.2, "t1": 0.6}),
        ("sines", "ee", "local", {"a": [[2.0, -1.0, 3.0, 0.3, 0.2, -0.4], [0.5, 1.5, -1.0, 0.0, 0.1, 0.2]],
                                  "nu": [1.3, 4.0], "phi": [0.4, -1.0]})],
    "pulse_local_on_ee+sines_world_on_base": [
        ("pulse", "ee", "local", {"w": [-3.0, 2.0, 1.0, 0.2, -0.5, 0.3], "t0": 0.1, "t1": 0.7}),
        ("sines", "base", "world", {"a": [[20.0, 5.0, -10.0, 3.0, 2.0, -4.0]], "nu": [2.0], "phi": [0.3]})],
    "constant_world_on_ee+constant_local_on_base": [
        ("constant", "ee", "world", {"w": [1.0, -2.0, 0.5, 0.1, 0.2, -0.3]}),
        ("constant", "base", "local", {"w": [10.0, 0.0, -5.0, 0.0, 3.0, 1.0]})],
    # a state-dependent callable: a spring pulling the end effector to a point fixed in the world; the
    # plant must hand it the stage's TRUE configuration (base pose included)
    "function_world_on_ee": [("function", "ee", "world", {"k": 30.0, "anchor": [1.0, 0.5, -0.3]})],
}


def spring(robot: SpaceRobot, k: float, anchor: list[float]):
    """f = -k (p_ee - anchor) in the world, no torque: f(t, q_full, v) -> (6,)."""
    model, data, frame = robot.model, robot.model.createData(), robot.model.getFrameId(robot.end_effector_frame)
    target = np.asarray(anchor, float)

    def f(t: float, q_full: np.ndarray, v: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(model, data, q_full)
        return np.concatenate([-k * (data.oMf[frame].translation - target), np.zeros(3)])

    return f


def make_wrenches(robot: SpaceRobot, case: list) -> list:
    frames = {"base": base_frame(robot), "ee": robot.end_effector_frame}
    out = []
    for kind, role, expressed, p in case:
        frame = frames[role]
        if kind == "pulse":
            out.append(PulseWrench(frame, p["w"], p["t0"], p["t1"], frame_of_expression=expressed))
        elif kind == "sines":
            out.append(SineWrench(frame, p["a"], p["nu"], p["phi"], frame_of_expression=expressed))
        elif kind == "function":
            out.append(FunctionWrench(frame, spring(robot, p["k"], p["anchor"]), frame_of_expression=expressed))
        else:
            out.append(ConstantWrench(frame, p["w"], frame_of_expression=expressed))
    return out


def law(kind: str, p: dict, t: float, inside_after: bool, position: np.ndarray) -> np.ndarray:
    """The wrench's value at ``t``; at a pulse edge the limit from after (``inside_after``) or before;
    the spring's at the frame's world ``position``."""
    if kind == "function":
        return np.concatenate([-p["k"] * (position - np.asarray(p["anchor"], float)), np.zeros(3)])
    if kind == "constant":
        return np.asarray(p["w"], float)
    if kind == "pulse":
        lo, hi = p["t0"], p["t1"]
        on = lo < t < hi or (np.isclose(t, lo, atol=1e-12) and inside_after) or \
            (np.isclose(t, hi, atol=1e-12) and not inside_after)
        return np.asarray(p["w"], float) * on
    a, nu, phi = (np.asarray(p[k], float) for k in ("a", "nu", "phi"))
    return np.sin(2 * np.pi * nu * t + phi) @ a


def world_origin_wrench(robot: SpaceRobot, case: list, t: float, q_full: np.ndarray, after: bool) -> np.ndarray:
    """sum of [f_w; tau_w + p x f_w] in world axes, from the frame placements of pin.framesForwardKinematics."""
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, q_full)
    frames = {"base": base_frame(robot), "ee": robot.end_effector_frame}
    total = np.zeros(6)
    for kind, role, expressed, p in case:
        oMf = data.oMf[model.getFrameId(frames[role])]
        w = law(kind, p, t, after, oMf.translation)
        f, tau = w[:3], w[3:]
        if expressed == "local":
            f, tau = oMf.rotation @ f, oMf.rotation @ tau
        total += np.concatenate([f, tau + np.cross(oMf.translation, f)])
    return total


def integrated_wrench(robot: SpaceRobot, case: list, t: np.ndarray, q_table: np.ndarray) -> np.ndarray:
    """Composite Simpson of the world-origin wrench over each smooth piece between pulse edges."""
    dt = t[1] - t[0]
    edges = sorted({0.0, float(t[-1])} | {p[k] for kind, _, _, p in case if kind == "pulse" for k in ("t0", "t1")})
    total = np.zeros(6)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        i0, i1 = round(lo / dt), round(hi / dt)
        assert (i1 - i0) % 2 == 0, "Simpson needs an even number of intervals per piece"
        rows = [world_origin_wrench(robot, case, t[i], q_table[i], after=(i < i1)) for i in range(i0, i1 + 1)]
        total += simpson(np.array(rows), x=t[i0:i1 + 1], axis=0)
    return total


def full_configurations(result) -> np.ndarray:
    a = result.arrays
    return np.concatenate([a["base_position"], a["base_quaternion"], a["q"]], axis=1)


@pytest.mark.parametrize("case", list(CASES))
def test_impulse_momentum_theorem(robot_name: str, case: str, backend: str, robot_files) -> None:
    robot = on_backend(build_robot(robot_name, robot_files), backend)
    spec = CASES[case]
    dt = 5e-4  # the arm of the panda whips to ~30 rad/s: RK4 and Simpson at 5e-4 s are both well inside 1e-9
    result = simulate(robot, ZeroTorque(robot.n), paper_trajectory() if robot.n == 2 else _rest(robot.n),
                      t_final=1.0, dt=dt, wrenches=make_wrenches(robot, spec), **start_state(robot, seed=3))
    momentum = result.arrays["momentum"]
    change = momentum[-1] - momentum[0]
    impulse = integrated_wrench(robot, spec, result.t, full_configurations(result))
    assert np.linalg.norm(impulse) > 1.0  # a run in which the wrench matters
    error = np.linalg.norm(change - impulse) / np.linalg.norm(impulse)
    assert error <= IMPULSE_MOMENTUM, f"relative impulse-momentum error {error:.3g}"
    for part in (slice(0, 3), slice(3, 6)):  # linear and angular each, against its own size
        assert np.linalg.norm(change[part] - impulse[part]) <= IMPULSE_MOMENTUM * np.linalg.norm(impulse[part])


def _rest(n: int):
    from ffsr_pin.trajectories import SumOfSines

    return SumOfSines(np.zeros((n, 1)), np.ones((n, 1)))


@pytest.mark.parametrize("case", ["pulse_local_on_ee+sines_world_on_base", "function_world_on_ee"])
def test_the_frozen_base_pose_would_break_the_theorem(case: str, robot_files, monkeypatch: pytest.MonkeyPatch) -> None:
    """The theorem test can fail: wrenches evaluated at the identity base pose (the stages' frozen base)
    instead of the true one miss it by far."""
    robot = on_backend(build_robot("two_link", robot_files), "python")
    spec = CASES[case]
    original = WrenchSet.joint_forces

    def frozen(self, t, side, q_full, v):  # the stage configuration with the base at the identity
        q = q_full.copy()
        q[:7] = [0, 0, 0, 0, 0, 0, 1]
        return original(self, t, side, q, v)

    monkeypatch.setattr(WrenchSet, "joint_forces", frozen)
    result = simulate(robot, ZeroTorque(2), _rest(2), t_final=1.0, dt=2e-3, wrenches=make_wrenches(robot, spec),
                      **start_state(robot, seed=3))
    momentum = result.arrays["momentum"]
    impulse = integrated_wrench(robot, spec, result.t, full_configurations(result))
    assert np.linalg.norm(momentum[-1] - momentum[0] - impulse) > 1e-3 * np.linalg.norm(impulse)


@pytest.mark.parametrize("expressed", ["world", "local"])
@pytest.mark.parametrize("role", ["base", "ee"])
def test_joint_forces_are_the_jacobian_transpose(robot_name: str, role: str, expressed: str, robot_files) -> None:
    """aba(q, v, tau, fext) == aba(q, v, tau + J^T w) with the frame Jacobian of the expression
    (LOCAL_WORLD_ALIGNED: force at the frame origin in world axes; LOCAL), at a rotated base."""
    robot = build_robot(robot_name, robot_files)
    model = robot.model
    state = start_state(robot, seed=5)
    q_full = configuration.full_configuration(model, state["q0"], state["base_pose0"])
    rng = np.random.default_rng(1)
    v, tau, w = rng.standard_normal(model.nv), rng.standard_normal(model.nv), rng.standard_normal(6)
    frame = base_frame(robot) if role == "base" else robot.end_effector_frame
    wrenches = WrenchSet(model, [ConstantWrench(frame, w, frame_of_expression=expressed)])
    data = model.createData()
    ours = pin.aba(model, data, q_full, v, tau, wrenches.joint_forces(0.0, 1.0, q_full, v)).copy()
    reference_frame = pin.LOCAL_WORLD_ALIGNED if expressed == "world" else pin.LOCAL
    J = pin.computeFrameJacobian(model, data, q_full, model.getFrameId(frame), reference_frame)
    reference = pin.aba(model, data, q_full, v, tau + J.T @ w)
    np.testing.assert_allclose(ours, reference, rtol=0, atol=1e-11 * max(1.0, np.abs(reference).max()))


@pytest.mark.parametrize("case", list(CASES))
def test_world_wrench_is_the_wrench_about_the_origin_and_the_rate_of_the_momentum(robot_name: str, case: str,
                                                                                  robot_files) -> None:
    """WrenchSet.world_wrench against two independent computations at a rotated, moving state: Pinocchio's
    dual action of each frame placement on its wrench (``oMf.act`` for a local wrench, the world-aligned
    frame at ``p_F`` for a world one), and the rate of change of the total momentum about the world origin
    along the plant with zero torque (central difference over +-delta of the plant's own step, O(delta^2))."""
    robot = build_robot(robot_name, robot_files)
    model, data = robot.model, robot.model.createData()
    spec = CASES[case]
    wrenches = make_wrenches(robot, spec)
    bound = WrenchSet(model, wrenches)
    state = start_state(robot, seed=9)
    q_full = configuration.full_configuration(model, state["q0"], state["base_pose0"])
    v = np.concatenate([0.3 * np.random.default_rng(2).standard_normal(6), state["dq0"]])
    t = 0.35  # inside every pulse, away from its edges
    ours = bound.world_wrench(t, q_full, v)
    pin.framesForwardKinematics(model, data, q_full)
    reference = pin.Force.Zero()
    for w, value in zip(wrenches, bound.values(t, 1.0, q_full, v), strict=True):
        oMf = data.oMf[model.getFrameId(w.frame)]
        placement = oMf if w.frame_of_expression == "local" else pin.SE3(np.eye(3), oMf.translation)
        reference += placement.act(pin.Force(value))
    np.testing.assert_allclose(ours, reference.vector, rtol=0, atol=1e-12 * np.abs(reference.vector).max())
    delta = 1e-4
    plant = FreeFloatingPlant(robot, wrenches=wrenches)
    q_back, v_back = plant.step(t, q_full, v, np.zeros(robot.n), -delta)  # an explicit step runs backward too
    q_fore, v_fore = plant.step(t, q_full, v, np.zeros(robot.n), delta)
    rate = (robot.momentum(q_fore, v_fore) - robot.momentum(q_back, v_back)) / (2 * delta)
    np.testing.assert_allclose(rate, ours, rtol=0, atol=1e-6 * np.abs(ours).max())


def test_a_constant_local_wrench_on_a_free_body_matches_the_closed_form(tmp_path, backend: str) -> None:
    """A base (m = 50 kg, I_zz = 4) carrying a wheel (5 kg, axisymmetric about z through the base's centre
    of mass) on a frictionless joint: a local [0, 0, f, 0, 0, tau] on the base spins the base alone,
    theta = tau t^2 / (2 I_zz), the wheel stays still in space (dq = -tau t / I_zz), and the whole system
    rises z = f t^2 / (2 m_total)."""
    path = tmp_path / "rotor.urdf"
    path.write_text(rotor_urdf())
    robot = on_backend(SpaceRobot.from_urdf(path), backend)
    f, tau, I_zz, mass = 11.0, 0.8, 4.0, 55.0
    wrench = ConstantWrench("base", [0.0, 0.0, f, 0.0, 0.0, tau], frame_of_expression="local")
    result = simulate(robot, ZeroTorque(1), _rest(1), t_final=2.0, dt=1e-2, wrenches=[wrench])
    t = result.t
    theta = tau * t**2 / (2 * I_zz)
    quaternion = np.stack([0 * t, 0 * t, np.sin(theta / 2), np.cos(theta / 2)], axis=1)  # (x, y, z, w)
    np.testing.assert_allclose(result.arrays["base_quaternion"], quaternion, rtol=0, atol=1e-12)
    position = np.stack([0 * t, 0 * t, f * t**2 / (2 * mass)], axis=1)
    np.testing.assert_allclose(result.arrays["base_position"], position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.dq[:, 0], -tau * t / I_zz, rtol=0, atol=1e-12)


def test_a_constant_world_force_accelerates_the_centre_of_mass_uniformly(robot_name: str, backend: str,
                                                                          robot_files) -> None:
    """c(t) = c0 + c0' t + f t^2 / (2 m), whatever the arm does (a world force on the end effector)."""
    robot = on_backend(build_robot(robot_name, robot_files), backend)
    force = np.array([3.0, -1.0, 2.0])
    state = start_state(robot, seed=7)
    result = simulate(robot, ZeroTorque(robot.n), _rest(robot.n), t_final=1.0, dt=2e-3,
                      wrenches=[ConstantWrench(robot.end_effector_frame, [*force, 0.0, 0.0, 0.0])], **state)
    mass = robot.total_mass
    com, t = result.arrays["center_of_mass"], result.t[:, None]
    expected = com[0] + state["momentum0"][:3] / mass * t + force / mass * t**2 / 2
    np.testing.assert_allclose(com, expected, rtol=0, atol=1e-10 * np.abs(expected).max())


def test_a_run_with_wrenches_reports_no_momentum_drift(two_link_robot: SpaceRobot) -> None:
    """Momentum is not conserved under an external wrench: no drift figure (None, shown as '-'), and the flag."""
    n = two_link_robot.n
    pushed = simulate(two_link_robot, ZeroTorque(n), _rest(n), t_final=0.1, dt=1e-3,
                      wrenches=[ConstantWrench(two_link_robot.end_effector_frame, [1.0, 0, 0, 0, 0, 0])])
    assert pushed.meta["momentum_drift"] is None and pushed.meta["external_wrenches"] is True
    assert abs(pushed.arrays["momentum"][-1, 0] - pushed.arrays["momentum"][0, 0] - 0.1) < 1e-9  # 1 N for 0.1 s
    free = simulate(two_link_robot, ZeroTorque(n), _rest(n), t_final=0.1, dt=1e-3)
    assert free.meta["momentum_drift"] < 1e-12 and "external_wrenches" not in free.meta


def test_compiled_and_python_paths_agree(robot_name: str, robot_files) -> None:
    robot = build_robot(robot_name, robot_files)
    compiled = on_backend(robot, "compiled")
    python = on_backend(robot, "python")
    ee, base = robot.end_effector_frame, base_frame(robot)
    model, data = robot.model, robot.model.createData()
    anchor = np.array([0.5, 0.2, -0.1])

    def spring(t: float, q_full: np.ndarray, v: np.ndarray) -> np.ndarray:  # a contact spring on the ee
        pin.framesForwardKinematics(model, data, q_full)
        return np.concatenate([-40.0 * (data.oMf[model.getFrameId(ee)].translation - anchor), 0.1 * v[3:6]])

    wrenches = make_wrenches(robot, CASES["pulse_world_on_base+sines_local_on_ee"]) + [
        FunctionWrench(ee, spring), ConstantWrench(base, [1, 2, 3, 0.1, 0.2, 0.3], frame_of_expression="local")]
    runs = [simulate(r, ZeroTorque(robot.n), _rest(robot.n), t_final=0.5, dt=2e-3, wrenches=wrenches,
                     **start_state(robot, seed=9)) for r in (compiled, python)]
    for name in ("q", "dq", "base_position", "base_quaternion", "momentum"):
        a, b = (r.arrays[name] for r in runs)
        np.testing.assert_allclose(a, b, rtol=0, atol=BACKEND_AGREEMENT * max(1.0, np.abs(b).max()), err_msg=name)


# ------------------------------------------------------------------------------------------------ bad input
def test_an_unknown_frame_names_the_close_matches(two_link_robot: SpaceRobot) -> None:
    with pytest.raises(UnknownFrameError, match="did you mean 'end_effector'") as info:
        FreeFloatingPlant(two_link_robot, wrenches=[ConstantWrench("end_efector", np.zeros(6))])
    assert info.value.name == "end_efector" and "end_effector" in info.value.close


@pytest.mark.parametrize("make, error", [
    (lambda: ConstantWrench("base", np.zeros(3)), ShapeError),
    (lambda: ConstantWrench("base", [0, 0, np.nan, 0, 0, 0]), NonFiniteError),
    (lambda: ConstantWrench("base", np.zeros(6), frame_of_expression="body"), ConfigurationError),
    (lambda: PulseWrench("base", np.ones(6), 0.5, 0.2), ConfigurationError),
    (lambda: SineWrench("base", np.ones((2, 6)), [1.0]), ShapeError),
    (lambda: SineWrench("base", np.ones((1, 5)), [1.0]), ShapeError),
    (lambda: FunctionWrench("base", "not callable"), ConfigurationError),
])
def test_bad_wrenches_are_refused_by_name(make, error) -> None:
    with pytest.raises(error):
        make()


@pytest.mark.parametrize("returned, error", [(np.zeros(3), ShapeError), (np.full(6, np.inf), NonFiniteError)])
def test_a_function_returning_a_bad_wrench_is_refused_on_both_backends(two_link_robot: SpaceRobot, backend: str,
                                                                        returned, error) -> None:
    robot = on_backend(two_link_robot, backend)
    wrench = FunctionWrench("end_effector", lambda t, q, v: returned)
    with pytest.raises(error, match="end_effector"):
        simulate(robot, ZeroTorque(2), _rest(2), t_final=0.01, dt=1e-3, wrenches=[wrench])


def test_a_pulse_edge_inside_a_step_is_warned_about(two_link_robot: SpaceRobot) -> None:
    wrench = PulseWrench("base", np.ones(6), 0.0105, 0.02)
    with pytest.warns(WrenchEdgeWarning, match="0.0105"):
        simulate(two_link_robot, ZeroTorque(2), _rest(2), t_final=0.03, dt=1e-3, wrenches=[wrench])


# ------------------------------------------------------------------------------------------------ scenario files
SCENARIO = scenario_toml(controller_lines=PD_GAINS, duration=0.5)

WRENCH_TABLES = """
[[wrench]]
frame = "base"
frame_of_expression = "world"
kind = "pulse"
value = [40.0, -20.0, 10.0, 0.0, 0.0, 5.0]
t0 = 0.1
t1 = 0.3
[[wrench]]
frame = "end_effector"
frame_of_expression = "local"
kind = "sines"
amplitudes = [[1.0, 0.0, 0.5, 0.0, 0.1, 0.0]]
frequencies = [2.0]
"""


def test_wrench_tables_of_a_scenario_file_reach_the_plant(tmp_path) -> None:
    """The file's wrenches give exactly the run of the API with the same wrenches."""
    from ffsr_pin import config

    path = tmp_path / "scenario.toml"
    path.write_text(SCENARIO + WRENCH_TABLES)
    spec = config.load_spec(path)
    assert config.validate_spec(spec) == spec  # a validated spec validates again to itself
    scenario = config.load_scenario(path)
    options = config.run_options(spec)
    from_file = scenario.run("pd", **options)
    api = [PulseWrench("base", [40.0, -20.0, 10.0, 0.0, 0.0, 5.0], 0.1, 0.3),
           SineWrench("end_effector", [1.0, 0.0, 0.5, 0.0, 0.1, 0.0], [2.0], frame_of_expression="local")]
    by_hand = scenario.run("pd", **{**options, "wrenches": api})
    for name in ("q", "dq", "momentum", "base_position"):
        np.testing.assert_array_equal(from_file.arrays[name], by_hand.arrays[name])
    without = scenario.run("pd", **{**options, "wrenches": ()})
    assert np.abs(from_file.arrays["momentum"][-1] - without.arrays["momentum"][-1]).max() > 1.0  # they act


@pytest.mark.parametrize("table, key, phrase", [
    ('frame = "base"\nkind = "pulse"\nvalue = [1, 0, 0, 0, 0, 0]\nt0 = 0.1\nt1 = 0.2\namplitude = 3.0',
     "wrench[0].amplitude", "unknown key"),
    ('frame = "base"\nkind = "constant"\nvalue = [1, 0, 0]', "wrench[0]", "shape"),
    ('frame = "base"\nkind = "thrust"', "wrench[0].kind", "not one of"),
    ('frame = "base"\nkind = "constant"\nvalue = [1, 0, 0, 0, 0, 0]\nframe_of_expression = "body"',
     "wrench[0].frame_of_expression", "not one of"),
    ('frame = "bsae"\nkind = "constant"\nvalue = [1, 0, 0, 0, 0, 0]', "wrench[0].frame", "did you mean 'base'"),
    ('frame = "base"\nkind = "pulse"\nvalue = [1, 0, 0, 0, 0, 0]\nt0 = 0.3\nt1 = 0.2', "wrench[0]", "t0 < t1"),
])
def test_a_bad_wrench_table_names_the_file_and_the_key(tmp_path, table: str, key: str, phrase: str) -> None:
    from ffsr_pin import config

    path = tmp_path / "scenario.toml"
    path.write_text(SCENARIO + "[[wrench]]\n" + table + "\n")
    with pytest.raises(ConfigurationError) as info:
        config.load_scenario(path)
    assert str(info.value).startswith(f"{path}: {key}: ") and phrase in str(info.value)


# ------------------------------------------------------------------------------------------------ MuJoCo
def test_mujoco_xfrc_applied_agrees(backend: str) -> None:
    """benchmarks/bench_wrench_mujoco.py, shortened: accelerations at random states (no integrator) and a
    0.05 s trajectory with MuJoCo setting xfrc_applied at every RK4 stage (the full 1 s run is the benchmark)."""
    if not os.environ.get("CI"):  # in CI (the test extra installs it) a missing MuJoCo fails the test
        pytest.importorskip("mujoco")
    import bench_wrench_mujoco as bench

    robot = on_backend(SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF), backend)
    assert bench.acceleration_comparison(robot, 5) <= 1e-12
    figures = bench.trajectory_comparison(robot, 0.05, 1e-4)
    assert max(figures[k] for k in ("joint_angle_rad", "joint_rate_rad_s", "base_position_m",
                                    "base_quaternion")) <= 1e-10


def test_a_pulse_outside_the_run_is_refused_and_one_partly_outside_is_warned() -> None:
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    run = {"t_final": 0.2, "dt": 1e-3}
    with pytest.raises(ConfigurationError, match=r"wrenches\[1\] \(pulse on 'base', on for 5 < t < 6 s\) is outside "
                                                 r"the run \(0 to 0\.2 s\): it never acts"):
        simulate(robot, ZeroTorque(2), _rest(2), **run,
                 wrenches=[ConstantWrench("base", np.ones(6)), PulseWrench("base", np.ones(6), 5.0, 6.0)])
    with pytest.raises(ConfigurationError, match="never acts"):
        simulate(robot, ZeroTorque(2), _rest(2), **run,
                 wrenches=[PulseWrench("base", np.ones(6), -2.0, -1.0)])
    with pytest.warns(ScheduleWarning, match=r"only 0\.1 s of its 1 s lie in the run .* acts for 0\.1 < t < 0\.2 s"):
        simulate(robot, ZeroTorque(2), _rest(2), **run,
                 wrenches=[PulseWrench("base", np.ones(6), 0.1, 1.1)])
