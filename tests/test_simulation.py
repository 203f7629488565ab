"""The closed-loop simulator against independent references.

References: the energy identity of computed torque (P2), conservation of
momentum and of the centre of mass, a joint-space integration of the reduced
dynamics (M*, C* from CRBA/Coriolis, not ABA) by ``solve_ivp`` at tight
tolerance, and the convergence order of the Runge-Kutta schemes.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

import ffsr_pin
from conftest import on_backend
from ffsr_pin import (
    ComputedTorqueController,
    ConfigurationError,
    Controller,
    PDController,
    Reference,
    ShapeError,
    SimulationDiverged,
    SimulationResult,
    SpaceRobot,
    simulate,
)
from ffsr_pin.disturbances import PaperDisturbance
from ffsr_pin.trajectories import SumOfSines, paper_trajectory


@pytest.fixture(scope="module")
def two_link_robot() -> SpaceRobot:
    return SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)


@pytest.fixture
def two_link(two_link_robot: SpaceRobot, backend: str) -> SpaceRobot:
    """The paper's robot on every dynamics backend."""
    return on_backend(two_link_robot, backend)


@pytest.fixture
def robot(robot: SpaceRobot, backend: str) -> SpaceRobot:
    """Every robot on every dynamics backend."""
    return on_backend(robot, backend)


class OpenLoop(Controller):
    """Torque depending on the sample time only: tau_i = A_i sin(w_i t) (identical across runs)."""

    name = "open_loop"

    def __init__(self, n: int, amplitude: float = 2.0) -> None:
        super().__init__(n)
        self.amplitude = amplitude * (1.0 + np.arange(n) / n)
        self.omega = 1.0 + np.arange(n)

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        return self.amplitude * np.sin(self.omega * t)


def energy_balance(result: SimulationResult, robot: SpaceRobot, Lambda: float, Kv: float) -> float:
    """max_t |V(t) - V(0) + int_0^t s^T Kv s| / V(0) with V = 1/2 s^T M* s."""
    e = result.q_ref - result.q
    s = (result.dq_ref - result.dq) + Lambda * e
    V = np.array([0.5 * si @ robot.generalized_inertia(qi) @ si for si, qi in zip(s, result.q, strict=True)])
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * Kv * ((s[1:] ** 2).sum(1) + (s[:-1] ** 2).sum(1))
                                                  * np.diff(result.t))])
    return float(np.abs(V - V[0] + dissipated).max() / V[0])


def test_exact_computed_torque_obeys_the_closed_loop_energy_law(two_link: SpaceRobot) -> None:
    # With the exact model, M* s' + C* s + Kv s = 0, hence d/dt(1/2 s^T M* s) = -s^T Kv s (by P2).
    # The zero-order hold perturbs this by O(dt): 10x smaller dt must give ~10x smaller residual.
    Lambda, Kv = 6.0, 15.0
    residuals = []
    for dt in (1e-3, 1e-4):
        controller = ComputedTorqueController(two_link, Lambda=Lambda, Kv=Kv)
        result = simulate(two_link, controller, paper_trajectory(), t_final=1.0, dt=dt)
        residuals.append(energy_balance(result, two_link, Lambda, Kv))
    assert residuals[1] < 2e-3
    assert residuals[0] / residuals[1] > 5.0  # first order in dt: the law is exact in the limit


def test_exact_computed_torque_decays_like_the_scalar_law(tmp_path, backend: str) -> None:
    # One joint with a huge base: M* is nearly constant, so s(t) = s(0) exp(-Kv t / M*).
    from urdf_factory import planar_one_link_urdf

    path = tmp_path / "one.urdf"
    path.write_text(planar_one_link_urdf(1e6, 1e6, 0.5, 2.0, 0.5, 0.4))
    robot = on_backend(SpaceRobot.from_urdf(path), backend)
    traj = SumOfSines([[0.0]], [[1.0]], offset=[0.3])  # constant desired q = 0.3
    Kv = 2.0
    controller = ComputedTorqueController(robot, Lambda=1e-9, Kv=Kv)
    result = simulate(robot, controller, traj, t_final=2.0, dt=1e-4, q0=[0.0], dq0=[0.5])
    s = (result.dq_ref - result.dq)[:, 0] + 1e-9 * (result.q_ref - result.q)[:, 0]
    M = robot.generalized_inertia(np.array([0.0]))[0, 0]
    expected = s[0] * np.exp(-Kv * result.t / M)
    np.testing.assert_allclose(s, expected, rtol=0, atol=2e-3 * abs(s[0]))


def test_momentum_and_centre_of_mass_are_conserved_and_the_base_moves(two_link: SpaceRobot) -> None:
    controller = PDController(2, Kp=20.0, Kd=15.0)
    result = simulate(two_link, controller, paper_trajectory(), t_final=5.0, dt=1e-3,
                      disturbance=PaperDisturbance())
    assert result.meta["momentum_drift"] <= 1e-10
    assert np.abs(result.momentum).max() < 1e-9  # zero initial momentum stays zero [kg m/s, kg m^2/s]
    com_motion = np.abs(result.center_of_mass - result.center_of_mass[0]).max()
    assert com_motion < 1e-10  # [m]
    assert np.abs(result.base_position - result.base_position[0]).max() > 1e-3  # the base drifts [m]
    yaw = 2 * np.arctan2(result.base_quaternion[:, 2], result.base_quaternion[:, 3])
    assert np.abs(yaw).max() > 1e-3  # and spins [rad]
    np.testing.assert_allclose(np.linalg.norm(result.base_quaternion, axis=1), 1.0, atol=1e-12)


def test_nonzero_initial_momentum_is_kept(robot: SpaceRobot) -> None:
    rng = np.random.default_rng(3)
    momentum0 = rng.standard_normal(6) * 0.05 * robot.total_mass
    traj = SumOfSines(0.2 * np.ones((robot.n, 1)), np.ones((robot.n, 1)))
    result = simulate(robot, OpenLoop(robot.n, 0.5), traj, t_final=0.2, dt=1e-3, momentum0=momentum0)
    np.testing.assert_allclose(result.momentum, np.tile(momentum0, (len(result), 1)),
                               rtol=0, atol=1e-9 * np.abs(momentum0).max())


def reduced_reference(robot: SpaceRobot, result: SimulationResult, disturbance=None) -> np.ndarray:
    """Integrate M* qdd + C* qd + d = tau in joint space (CRBA/Coriolis route), tau held per period."""

    def rhs(t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        q, dq = x[: robot.n], x[robot.n:]
        M, C = robot.generalized_inertia_and_coriolis(q, dq)
        d = 0.0 if disturbance is None else disturbance(t, q, dq)
        return np.concatenate([dq, np.linalg.solve(M, tau - C @ dq - d)])

    x = np.concatenate([result.q[0], result.dq[0]])
    out = [x]
    for k in range(len(result) - 1):
        sol = solve_ivp(rhs, (result.t[k], result.t[k + 1]), x, args=(result.tau[k],), rtol=1e-12, atol=1e-12,
                        method="DOP853")
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


def test_full_plant_matches_reduced_joint_space_dynamics(two_link: SpaceRobot) -> None:
    disturbance = PaperDisturbance()
    controller = PDController(2, Kp=20.0, Kd=15.0)
    result = simulate(two_link, controller, paper_trajectory(), t_final=1.0, dt=1e-2, substeps=4,
                      disturbance=disturbance)
    ref = reduced_reference(two_link, result, disturbance)
    np.testing.assert_allclose(result.q, ref[:, :2], rtol=0, atol=1e-8)
    np.testing.assert_allclose(result.dq, ref[:, 2:], rtol=0, atol=1e-7)


def base_pose_reference(robot: SpaceRobot, result: SimulationResult) -> np.ndarray:
    """Integrate joints AND the base pose (position, quaternion) as an ODE in R^(2n+7) with solve_ivp."""
    n = robot.n

    def rhs(t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        q, dq, pose = x[:n], x[n:2 * n], x[2 * n:]
        ddq = robot.reduced_forward_dynamics(q, dq, tau)
        vb = robot.base_twist(q, dq)  # LOCAL frame [linear; angular]
        quat = pin.Quaternion(pose[3:] / np.linalg.norm(pose[3:]))
        R = quat.matrix()
        w = vb[3:]
        x_, y_, z_, w_ = pose[3:]
        # quaternion kinematics qdot = 1/2 q (x) [w, 0] (body angular velocity)
        dquat = 0.5 * np.array([
            w_ * w[0] + y_ * w[2] - z_ * w[1],
            w_ * w[1] + z_ * w[0] - x_ * w[2],
            w_ * w[2] + x_ * w[1] - y_ * w[0],
            -x_ * w[0] - y_ * w[1] - z_ * w[2],
        ])
        return np.concatenate([dq, ddq, R @ vb[:3], dquat])

    x = np.concatenate([result.q[0], result.dq[0], result.base_position[0], result.base_quaternion[0]])
    for k in range(len(result) - 1):
        x = solve_ivp(rhs, (result.t[k], result.t[k + 1]), x, args=(result.tau[k],), rtol=1e-12, atol=1e-13,
                      method="DOP853").y[:, -1]
    return x


@pytest.mark.parametrize("integrator, order", [("rk4", 4), ("rk3", 3), ("rk2", 2)])
def test_runge_kutta_order(robot_files, integrator: str, order: int, backend: str) -> None:
    # A spatial chain so the base really rotates in 3-D (non-commuting rotations).
    from conftest import build_robot

    robot = on_backend(build_robot("random_chain12", robot_files), backend)
    controller = OpenLoop(robot.n, 3.0)
    traj = SumOfSines(np.zeros((robot.n, 1)), np.ones((robot.n, 1)))
    period, t_final = 0.05, 0.2
    dq0 = 0.8 * np.ones(robot.n)
    steps = [2, 4, 8]
    first = simulate(robot, controller, traj, t_final=t_final, dt=period, substeps=steps[0],
                     integrator=integrator, dq0=dq0)
    reference = base_pose_reference(robot, first)
    errors_joint, errors_base = [], []
    for substeps in steps:
        result = simulate(robot, controller, traj, t_final=t_final, dt=period, substeps=substeps,
                          integrator=integrator, dq0=dq0)
        n = robot.n
        errors_joint.append(np.abs(np.concatenate([result.q[-1], result.dq[-1]]) - reference[:2 * n]).max())
        quat = result.base_quaternion[-1] * np.sign(result.base_quaternion[-1] @ reference[2 * n + 3:])
        errors_base.append(np.abs(np.concatenate([result.base_position[-1], quat]) - reference[2 * n:]).max())
    h = period / np.array(steps)
    slope_joint = np.polyfit(np.log(h), np.log(errors_joint), 1)[0]
    slope_base = np.polyfit(np.log(h), np.log(errors_base), 1)[0]
    assert abs(slope_joint - order) < 0.4, errors_joint
    assert abs(slope_base - order) < 0.4, errors_base


def test_divergence_is_caught_with_the_partial_result(two_link: SpaceRobot) -> None:
    unstable = PDController(2, Kp=1e7, Kd=1e5)  # far beyond what a 1 kHz sampled loop can hold
    with pytest.raises(SimulationDiverged) as info:
        simulate(two_link, unstable, paper_trajectory(), t_final=2.0, dt=1e-3)
    error = info.value
    assert 0.0 < error.time < 2.0
    assert error.quantity in ("dq", "state", "tau")
    assert f"{error.time:.6g}" in str(error)
    partial = error.partial
    assert isinstance(partial, SimulationResult)
    assert 0 < len(partial) <= int(round(error.time / 1e-3)) + 1
    assert np.isfinite(partial.q).all() and np.isfinite(partial.tau).all()


def test_result_keys_save_and_load_roundtrip(two_link: SpaceRobot, tmp_path) -> None:
    result = simulate(two_link, PDController(2, Kp=20.0, Kd=15.0), paper_trajectory(), t_final=0.05, dt=1e-3)
    N = 51
    shapes = {"t": (N,), "q": (N, 2), "dq": (N, 2), "q_ref": (N, 2), "dq_ref": (N, 2), "ddq_ref": (N, 2),
              "tau": (N, 2), "base_position": (N, 3), "base_quaternion": (N, 4), "momentum": (N, 6)}
    for key, shape in shapes.items():
        assert result[key].shape == shape, key
    for key in ("momentum_drift", "wall_time", "steps"):
        assert key in result.meta
    path = result.save(tmp_path / "sub" / "run.npz")
    assert sorted(p.name for p in path.parent.iterdir()) == ["run.npz"]  # no temporary left behind
    loaded = SimulationResult.load(path)
    assert sorted(loaded.arrays) == sorted(result.arrays)
    for key in result:
        np.testing.assert_array_equal(loaded[key], result[key])
    assert loaded.meta == result.meta
    with pytest.raises(ffsr_pin.FfsrPinError, match="cannot read"):
        SimulationResult.load(tmp_path / "missing.npz")


def test_failed_save_keeps_the_previous_file(two_link: SpaceRobot, tmp_path, monkeypatch) -> None:
    result = simulate(two_link, PDController(2, Kp=20.0, Kd=15.0), paper_trajectory(), t_final=0.01, dt=1e-3)
    path = result.save(tmp_path / "run.npz")
    before = path.read_bytes()

    def explode(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", explode)
    with pytest.raises(OSError, match="disk full"):
        result.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


def test_zero_order_hold_samples_once_per_period(two_link: SpaceRobot) -> None:
    calls = []

    class Recording(PDController):
        def compute(self, t, q, dq, ref):
            calls.append(t)
            return super().compute(t, q, dq, ref)

    result = simulate(two_link, Recording(2, Kp=20.0, Kd=15.0), paper_trajectory(), t_final=0.02, dt=1e-3,
                      substeps=5)
    np.testing.assert_allclose(calls, result.t)
    assert len(calls) == 21


def test_bad_setups_are_refused(two_link: SpaceRobot) -> None:
    pd = PDController(2, Kp=1.0, Kd=1.0)
    with pytest.raises(ConfigurationError, match="whole number"):
        simulate(two_link, pd, paper_trajectory(), t_final=0.0105, dt=1e-3)
    with pytest.raises(ShapeError, match="trajectory"):
        simulate(two_link, pd, SumOfSines(np.ones((3, 1)), np.ones((3, 1))), t_final=0.01, dt=1e-3)
    with pytest.raises(ShapeError, match="controller"):
        simulate(two_link, PDController(3, Kp=1.0, Kd=1.0), paper_trajectory(), t_final=0.01, dt=1e-3)
    with pytest.raises(ConfigurationError, match="integrator"):
        simulate(two_link, pd, paper_trajectory(), t_final=0.01, dt=1e-3, integrator="rk45")
    with pytest.raises(ffsr_pin.NonFiniteError, match="q0"):
        simulate(two_link, pd, paper_trajectory(), t_final=0.01, dt=1e-3, q0=[np.nan, 0.0])
    with pytest.raises(ConfigurationError, match="positive definite"):
        PDController(2, Kp=[[1.0, 2.0], [2.0, 1.0]], Kd=1.0)


def test_paper_scenario_object() -> None:
    scenario = ffsr_pin.scenario.presets.paper_two_link()
    assert scenario.t_final == 10.0 and scenario.dt == 1e-3
    np.testing.assert_array_equal(scenario.q0, 0.0)
    assert scenario.gains["Kp"] == 20.0 and scenario.gains["Kd"] == 15.0 and scenario.gains["Lambda"] == 6.0
    assert scenario.robot.model.inertias[1].mass == 300.0 and scenario.nominal.model.inertias[1].mass == 280.0
    pd, ct = scenario.controller("pd"), scenario.controller("computed_torque")
    assert isinstance(pd, PDController) and isinstance(ct, ComputedTorqueController)
    assert scenario.controller("pd") is not pd  # fresh each time
    with pytest.raises(ConfigurationError, match="unknown controller 'nope'.*pd"):
        scenario.controller("nope")


@pytest.mark.parametrize(("t_final", "dt", "named"), [
    (np.inf, 1e-3, "t_final"), (np.nan, 1e-3, "t_final"), (-1.0, 1e-3, "t_final"), (0.0, 1e-3, "t_final"),
    (0.01, 0.0, "dt"), (0.01, -1e-3, "dt"), (0.01, np.nan, "dt"), (0.01, np.inf, "dt"),
    (0.0004, 1e-3, "t_final"),  # shorter than one period
    ("1.0", 1e-3, "t_final"),
])
def test_bad_timing_is_refused_naming_the_parameter(two_link: SpaceRobot, t_final, dt, named: str) -> None:
    pd = PDController(2, Kp=1.0, Kd=1.0)
    with pytest.raises(ConfigurationError, match=rf"\b{named}\b") as info:
        simulate(two_link, pd, paper_trajectory(), t_final=t_final, dt=dt)
    assert not isinstance(info.value, OverflowError)


def test_bad_substeps_are_refused(two_link: SpaceRobot) -> None:
    pd = PDController(2, Kp=1.0, Kd=1.0)
    for substeps in (0, 1.5, -2):
        with pytest.raises(ConfigurationError, match="substeps"):
            simulate(two_link, pd, paper_trajectory(), t_final=0.01, dt=1e-3, substeps=substeps)


class WrongCount(Controller):
    """Returns ``count`` torques whatever the robot."""

    name = "wrong_count"

    def __init__(self, n: int, count: int | None) -> None:
        super().__init__(n)
        self.count = count
        self.calls = 0

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        self.calls += 1
        return np.array(0.0) if self.count is None else np.zeros(self.count)


@pytest.mark.parametrize("count", [3, 1, None])
def test_a_controller_returning_the_wrong_number_of_torques_is_a_shape_error(two_link: SpaceRobot,
                                                                             count: int | None) -> None:
    controller = WrongCount(2, count)
    with pytest.raises(ShapeError, match="wrong_count") as info:
        simulate(two_link, controller, paper_trajectory(), t_final=0.1, dt=1e-3)
    assert not isinstance(info.value, SimulationDiverged)
    assert info.value.expected == (2,) and info.value.got == ((count,) if count is not None else ())
    assert controller.calls == 1  # reported at the first step


# ---------------------------------------------------------------------------------------------- URDF joint friction
def rotor_urdf(damping: float = 0.0, friction: float = 0.0, limit: str = "") -> str:
    """A base (I_zz = 4 kg m^2) with a wheel spinning about its own symmetry axis z (I_zz = 0.5) through the
    base's centre of mass: the reduced inertia is the constant M* = I_w I_b / (I_w + I_b) = 4/9 kg m^2."""
    dynamics = f'<dynamics damping="{damping}" friction="{friction}"/>' if damping or friction else ""
    kind = "revolute" if limit else "continuous"
    return f"""<?xml version="1.0"?>
<robot name="rotor">
  <link name="base"><inertial><origin xyz="0 0 0"/><mass value="50"/>
    <inertia ixx="10" ixy="0" ixz="0" iyy="10" iyz="0" izz="4"/></inertial></link>
  <joint name="spin" type="{kind}"><parent link="base"/><child link="wheel"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 0 1"/>{dynamics}{limit}</joint>
  <link name="wheel"><inertial><origin xyz="0 0 0"/><mass value="5"/>
    <inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.5"/></inertial></link>
</robot>
"""


class ZeroTorque(Controller):
    name = "zero"

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        return np.zeros(self.n)


M_STAR = 0.5 * 4.0 / 4.5


def rotor(tmp_path, backend: str, **urdf) -> SpaceRobot:
    path = tmp_path / "rotor.urdf"
    path.write_text(rotor_urdf(**urdf))
    robot = on_backend(SpaceRobot.from_urdf(path), backend)
    for angle in (0.0, 1.0, 2.5):  # the premise of the closed forms: M* is constant
        assert robot.generalized_inertia([angle])[0, 0] == pytest.approx(M_STAR, rel=1e-12)
    return robot


def test_urdf_damping_decays_a_spinning_rotor_exponentially(tmp_path, backend: str) -> None:
    b, dq0 = 0.7, 2.0
    robot = rotor(tmp_path, backend, damping=b)
    rest = SumOfSines(np.zeros((1, 1)), np.ones((1, 1)))
    result = simulate(robot, ZeroTorque(1), rest, t_final=2.0, dt=1e-3, dq0=[dq0], joint_friction=True)
    np.testing.assert_allclose(result.dq[:, 0], dq0 * np.exp(-b * result.t / M_STAR), rtol=1e-9)
    # default: the damping is left out (and said so), the rotor spins on
    free = simulate(robot, ZeroTorque(1), rest, t_final=0.1, dt=1e-3, dq0=[dq0])
    np.testing.assert_allclose(free.dq[:, 0], dq0, rtol=1e-12)


def test_urdf_coulomb_friction_stops_a_rotor_linearly(tmp_path, backend: str) -> None:
    from ffsr_pin.sim.loop import COULOMB_SMOOTHING_VELOCITY as v_s

    f, dq0 = 0.2, 1.0
    robot = rotor(tmp_path, backend, friction=f)
    rest = SumOfSines(np.zeros((1, 1)), np.ones((1, 1)))
    result = simulate(robot, ZeroTorque(1), rest, t_final=3.0, dt=1e-3, dq0=[dq0], joint_friction=True)
    t, dq = result.t, result.dq[:, 0]
    t_stop = M_STAR * dq0 / f  # 2.22 s
    sliding = dq > 20 * v_s  # tanh(dq / v_s) = 1 to 1e-17 there
    assert t[sliding].max() == pytest.approx(t_stop - 20 * v_s * M_STAR / f, abs=2e-3)  # slid until dq = 20 v_s
    # constant deceleration f / M* while sliding (1 - tanh(20) = 8e-18: rounding and RK4 error only)
    np.testing.assert_allclose(dq[sliding], dq0 - f / M_STAR * t[sliding], rtol=0, atol=1e-10)
    late = t >= t_stop + 0.2
    assert np.all(np.abs(dq[late]) < 1e-3 * v_s)  # at rest (the smoothed sign: exponential decay near zero)
    assert dq.min() > -1e-3 * v_s  # never reverses


def test_joint_friction_composes_with_a_disturbance_on_both_paths(tmp_path) -> None:
    b = 0.7
    results = []
    for backend in ("python", "compiled"):
        try:
            robot = rotor(tmp_path, backend, damping=b)
        except pytest.skip.Exception:
            continue
        push = ffsr_pin.disturbances.Friction(viscous=-b)  # cancels the damping exactly: d = -b dq
        rest = SumOfSines(np.zeros((1, 1)), np.ones((1, 1)))
        results.append(simulate(robot, ZeroTorque(1), rest, t_final=0.5, dt=1e-3, dq0=[1.0], disturbance=push,
                                joint_friction=True))
        np.testing.assert_allclose(results[-1].dq[:, 0], 1.0, rtol=1e-12)
    if len(results) == 2:
        np.testing.assert_allclose(results[0].q, results[1].q, rtol=0, atol=1e-12)


def test_a_bad_disturbance_shape_is_still_refused_with_joint_friction(tmp_path, backend: str) -> None:
    """A scalar for a one-joint robot too: no silent broadcast on either backend."""
    robot = rotor(tmp_path, backend, damping=0.5)
    rest = SumOfSines(np.zeros((1, 1)), np.ones((1, 1)))
    with pytest.raises(ShapeError, match="disturbance"):
        simulate(robot, ZeroTorque(1), rest, t_final=0.01, dt=1e-3, joint_friction=True,
                 disturbance=lambda t, q, dq: 1.0)


def test_unsimulated_urdf_dynamics_and_limits_are_warned_once(tmp_path, monkeypatch) -> None:
    from ffsr_pin import plant, simulation

    monkeypatch.setattr(plant, "_warned", set())
    rest = SumOfSines(np.zeros((1, 1)), np.ones((1, 1)))
    robot = rotor(tmp_path, "python", damping=0.7, friction=0.2,
                  limit='<limit lower="-1" upper="1" effort="5" velocity="3"/>')
    with pytest.warns(simulation.JointDynamicsWarning) as caught:
        simulate(robot, ZeroTorque(1), rest, t_final=0.01, dt=1e-3)
    messages = [str(w.message) for w in caught]
    assert any("spin (damping 0.7, friction 0.2)" in m and "joint_friction=True" in m for m in messages)
    assert not any("limits" in m for m in messages)  # the run stayed inside them
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", simulation.JointDynamicsWarning)  # once: the second plant is silent
        simulate(robot, ZeroTorque(1), rest, t_final=0.01, dt=1e-3)
    monkeypatch.setattr(plant, "_warned", set())
    with warnings.catch_warnings():  # honoured, and inside the limits: nothing to say
        warnings.simplefilter("error", simulation.JointDynamicsWarning)
        simulate(robot, ZeroTorque(1), rest, t_final=0.01, dt=1e-3, joint_friction=True)
    monkeypatch.setattr(plant, "_warned", set())
    with warnings.catch_warnings():  # a continuous joint without dynamics: nothing to say
        warnings.simplefilter("error", simulation.JointDynamicsWarning)
        simulate(rotor(tmp_path, "python"), ZeroTorque(1), rest, t_final=0.01, dt=1e-3)

    monkeypatch.setattr(plant, "_warned", set())
    with pytest.warns(simulation.JointDynamicsWarning) as caught:  # 4 rad/s from 0.9 rad: leaves both limits
        simulate(robot, ZeroTorque(1), rest, t_final=0.1, dt=1e-3, q0=[0.9], dq0=[4.0], joint_friction=True)
    messages = [str(w.message) for w in caught if "limits" in str(w.message)]
    assert len(messages) == 1 and "spin velocity (first at t = 0 s)" in messages[0]
    first = 0.1 / 4.0  # q = 0.9 + 4 t (damping slows it a little) crosses 1 rad at t >= 0.025 s
    found = float(messages[0].split("spin position (first at t = ")[1].split(" s)")[0])
    assert first <= found < first + 0.005
