"""Actuator limits end to end (issue 20): the plant saturates, the result records it, the laws do not wind up."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from ffsr_pin import ConfigurationError, metrics, scenarios
from ffsr_pin.control import AdaptiveNNRobustController
from ffsr_pin.control.base import Controller
from ffsr_pin.control.task_space.observation import Observation, observe
from ffsr_pin.exceptions import ShapeError
from ffsr_pin.model.robot import SpaceRobot
from ffsr_pin.results import SimulationResult
from ffsr_pin.scenario.files.reader import load_scenario, load_spec, run_options
from ffsr_pin.scenario.perturbation import Uncertainty, draw_sample, perturbed_robot
from ffsr_pin.sim.batch import simulate_batch
from ffsr_pin.sim.loop import simulate
from ffsr_pin.sim.plant import torque_limits
from ffsr_pin.trajectories import Reference, paper_trajectory
from scenario_factory import scenario_toml

LIMITS = np.array([10.0, 5.0])  # [N m], far below what PD asks on the paper path


def short(t_final: float = 0.3) -> scenarios.Scenario:
    return dataclasses.replace(scenarios.paper_two_link(), t_final=t_final)


class Replay(Controller):
    """Plays back recorded torques ``(T, n)``, one row per period (an open-loop controller)."""

    def __init__(self, torques: np.ndarray, dt: float) -> None:
        super().__init__(torques.shape[1], dt=dt)
        self.torques, self.k = torques, 0

    def reset(self) -> None:
        self.k = 0

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: object) -> np.ndarray:
        tau = self.torques[min(self.k, len(self.torques) - 1)]
        self.k += 1
        return tau


def test_the_plant_applies_the_clipped_command() -> None:
    """``tau`` is clip(tau_command), and the plant integrated exactly it: replaying ``tau`` open loop without limits
    reproduces the run (an independent check of what reached the plant)."""
    sc = short()
    r = sc.run("pd", torque_limits=LIMITS, progress=False)
    command = r["tau_command"]
    assert (np.abs(command) > LIMITS).any(axis=0).all()  # both joints really clipped
    np.testing.assert_array_equal(r["tau"], np.clip(command, -LIMITS, LIMITS))
    replay = simulate(sc.robot, Replay(r["tau"], sc.dt), sc.trajectory, t_final=sc.t_final, dt=sc.dt,
                      disturbance=sc.disturbance, progress=False)
    np.testing.assert_allclose(replay["q"], r["q"], rtol=0, atol=1e-12)
    free = sc.run("pd", progress=False)  # without limits the motion is another
    assert np.abs(free["q"] - r["q"]).max() > 1e-3
    assert "tau_command" not in free and "saturated_fraction" not in free.meta
    # the saturated fraction per joint: the share of samples whose command reached the limit
    np.testing.assert_array_equal(r["saturated"], (np.abs(command) >= LIMITS).astype(float))
    np.testing.assert_allclose(r.meta["saturated_fraction"], (np.abs(command) >= LIMITS).mean(axis=0))
    assert r.meta["torque_limits"] == LIMITS.tolist()


def test_batch_saturates_like_one_run(tmp_path: Path) -> None:
    sc = short()
    one = sc.run("pd", torque_limits=LIMITS, progress=False)
    runs = simulate_batch([sc.robot, sc.robot], sc.controller("pd").batched(2), sc.trajectory, t_final=sc.t_final,
                          dt=sc.dt, disturbances=[sc.disturbance] * 2, torque_limits=LIMITS)
    for run in runs:
        assert isinstance(run, SimulationResult)
        for key in ("q", "tau", "tau_command", "saturated"):
            np.testing.assert_allclose(run[key], one[key], rtol=0, atol=1e-12)
        assert run.meta["saturated_fraction"] == one.meta["saturated_fraction"]
    loaded = SimulationResult.load(one.save(tmp_path / "run.npz"))
    np.testing.assert_array_equal(loaded["tau_command"], one["tau_command"])
    assert loaded.meta["saturated_fraction"] == one.meta["saturated_fraction"]


def test_urdf_limits_and_bad_limits() -> None:
    sc = short()
    np.testing.assert_array_equal(torque_limits(sc.robot, "urdf"), [1000.0, 1000.0])  # two_link.urdf's effort
    assert torque_limits(sc.robot, None) is None
    with pytest.raises(ShapeError, match="torque_limits"):
        sc.run("pd", torque_limits=[1.0, 2.0, 3.0], progress=False)
    for bad, words in (([1.0, 0.0], "> 0"), ([1.0, -2.0], "> 0"), ([math.nan, 1.0], "> 0"), ("URDF", "'urdf'"),
                       (True, "'urdf'")):
        with pytest.raises(ConfigurationError, match=words):
            sc.run("pd", torque_limits=bad, progress=False)
    model = sc.robot.model.copy()
    model.effortLimit[7] = np.inf  # joint2 states no limit
    unlimited = SpaceRobot(model, name="no_effort")
    with pytest.raises(ConfigurationError, match="no effort limit for joint2"):
        torque_limits(unlimited, "urdf")


def test_scenario_file_torque_limits(tmp_path: Path) -> None:
    def write(line: str) -> Path:
        path = tmp_path / "s.toml"
        path.write_text(scenario_toml(duration=0.2, control_period=None) + f"{line}\n")
        return path

    sc = load_scenario(write('torque_limits = [10.0, 5.0]'))
    np.testing.assert_array_equal(sc.torque_limits, LIMITS)
    np.testing.assert_array_equal(sc.controller("pd").torque_limit, LIMITS)  # the law is told by default
    r = sc.run("pd", **run_options(load_spec(write('torque_limits = [10.0, 5.0]'))), progress=False)
    assert (np.abs(r["tau"]) <= LIMITS).all() and max(r.meta["saturated_fraction"]) > 0
    assert load_scenario(write('torque_limits = "urdf"')).controller_torque_limits.tolist() == [1000.0, 1000.0]
    for line, words in (('torque_limits = [1.0]', "simulation.torque_limits"),
                        ('torque_limits = [1.0, -1.0]', "simulation.torque_limits"),
                        ('torque_limits = "max"', "simulation.torque_limits")):
        with pytest.raises(ConfigurationError, match=words):
            load_scenario(write(line))


def test_every_joint_preset_takes_a_torque_limit() -> None:
    sc = short()
    ref = sc.trajectory.sample(0.0)
    q, dq = ref.q - 1.0, ref.dq - 2.0  # a large error: every law asks for more than 0.5 N m
    for name in ("pd", "computed_torque", "paper", "robust", "model_free", "nn_nominal"):
        unblended = {"blend_time": 0.0} if name in ("robust", "model_free") else {}  # the blend starts at the state
        free = sc.controller(name, **unblended).compute(0.0, q, dq, ref)
        limited = sc.controller(name, torque_limit=0.5, **unblended).compute(0.0, q, dq, ref)
        assert np.abs(free).max() > 0.5
        np.testing.assert_allclose(limited, np.clip(free, -0.5, 0.5), rtol=1e-12, err_msg=name)


def test_conditional_integration_freezes_the_pushing_joints() -> None:
    """Joint 0 saturated with s_0 pushing further out: its weight column and lambda-hat stay; joint 1 learns as
    without a limit."""
    traj = paper_trajectory()
    options = dict(Lambda=6.0, Kp=20.0, Kd=15.0, epsilon_M=0.9, eta=50.0, gamma1=8.0, gamma2=0.1, lambda0=1.0,
                   nn_input="desired", centres="trajectory", nodes=16, normalize=True, trajectory=traj, horizon=6.3,
                   initial_weights="zero")
    ref = traj.sample(0.4)
    q, dq = ref.q - np.array([0.3, 0.001]), ref.dq - np.array([1.0, 0.0005])  # s_0 > 0 large, s_1 > 0 small
    free = AdaptiveNNRobustController(2, dt=1e-3, **options)  # type: ignore[arg-type]
    tau = free.compute(0.4, q, dq, ref)
    assert tau[0] > 5.0 and abs(tau[1]) < 4.0
    limited = AdaptiveNNRobustController(2, dt=1e-3, torque_limit=[5.0, 50.0], **options)  # type: ignore[arg-type]
    assert limited.compute(0.4, q, dq, ref)[0] == 5.0
    assert np.abs(free.theta[:, 0]).max() > 0 and np.abs(limited.theta[:, 0]).max() == 0.0
    np.testing.assert_array_equal(limited.theta[:, 1], free.theta[:, 1])
    assert free.lambda_hat > 1.0 and limited.lambda_hat == 1.0
    # the opposite error (s_0 < 0 while clipped at the upper limit cannot happen here; at the lower limit it
    # would pull back inside): a command clipped at -5 with s_0 > 0 is not pushing, so it integrates
    back = AdaptiveNNRobustController(2, dt=1e-3, torque_limit=[5.0, 50.0], Kp=20.0, **{
        k: v for k, v in options.items() if k != "Kp"})  # type: ignore[arg-type]
    back._advance(np.ones((1, back.regressor.features)), np.array([1.0, 0.0]), None, 1.0,
                  excess=np.array([-3.0, 0.0]))
    assert np.abs(back.theta[:, 0]).max() > 0


def test_conditional_integration_freezes_every_column_while_any_joint_is_clipped() -> None:
    """windup_rule "any" (robust's): joint 0 saturated, no weight column (joint 1's, unclipped, included) and not
    lambda-hat integrates, neither in that period nor in the first one after it (inside the limits, its s still
    holding the lag); the next one learns as without a limit. The free law learns both columns from the same states."""
    traj = paper_trajectory()
    options = dict(Lambda=6.0, Kp=20.0, Kd=15.0, epsilon_M=0.9, eta=50.0, gamma1=8.0, gamma2=0.1, lambda0=1.0,
                   nn_input="desired", centres="trajectory", nodes=16, normalize=True, trajectory=traj, horizon=6.3,
                   initial_weights="zero", windup_rule="any")
    ref = traj.sample(0.4)
    q, dq = ref.q - np.array([0.3, 0.001]), ref.dq - np.array([1.0, 0.0005])  # s_0 > 0 large, s_1 > 0 small
    free = AdaptiveNNRobustController(2, dt=1e-3, **options)  # type: ignore[arg-type]
    tau = free.compute(0.4, q, dq, ref)
    assert tau[0] > 5.0 and abs(tau[1]) < 4.0
    assert (np.abs(free.theta).max(axis=0) > 0).all() and free.lambda_hat > 1.0
    limited = AdaptiveNNRobustController(2, dt=1e-3, torque_limit=[5.0, 50.0], **options)  # type: ignore[arg-type]
    assert limited.compute(0.4, q, dq, ref)[0] == 5.0
    assert np.abs(limited.theta).max() == 0.0 and limited.lambda_hat == 1.0
    # the first period inside the limits after a clipped one: still frozen; the one after: it learns
    near = ref.q - np.array([0.001, 0.001]), ref.dq - np.array([0.005, 0.0005])
    assert np.abs(limited.compute(0.401, *near, ref)).max() < 5.0
    assert np.abs(limited.theta).max() == 0.0 and limited.lambda_hat == 1.0
    limited.compute(0.402, *near, ref)
    assert (np.abs(limited.theta).max(axis=0) > 0).all()
    # an excess handed in directly (no period before it clipped): frozen whatever its sign against s
    back = AdaptiveNNRobustController(2, dt=1e-3, torque_limit=[5.0, 50.0], **options)  # type: ignore[arg-type]
    back._advance(np.ones((1, back.regressor.features)), np.array([1.0, 1.0]), None, 1.0,
                  excess=np.array([-3.0, 0.0]))
    assert np.abs(back.theta).max() == 0.0
    back._clipped_before = np.False_
    back._advance(np.ones((1, back.regressor.features)), np.array([1.0, 1.0]), None, 1.0, excess=np.zeros(2))
    assert (np.abs(back.theta).max(axis=0) > 0).all()


@pytest.mark.slow
def test_weights_stay_bounded_under_limits_below_the_required_peak() -> None:
    """Limits at 0.9x the required peak on the paper scenario: told the limits, robust's weights stay within 3x
    their size without limits; not told (the plant alone saturates) they wind up far beyond."""
    sc = scenarios.paper_two_link()
    t = np.arange(int(round(sc.t_final / sc.dt)) + 1) * sc.dt
    limits = 0.9 * np.abs(metrics.desired_torque(sc.robot, sc.trajectory, t)).max(axis=0)
    free = sc.run("robust", progress=False)
    told = sc.run(sc.controller("robust", torque_limit=limits), torque_limits=limits, progress=False)
    untold = sc.run(sc.controller("robust"), torque_limits=limits, progress=False)
    size = free["weight_norm"].max()
    assert told["weight_norm"].max() <= 3.0 * size
    assert untold["weight_norm"].max() > 10.0 * size
    assert (np.abs(told["tau"]) <= limits).all() and max(told.meta["saturated_fraction"]) > 0.01


@pytest.mark.slow
def test_panda_weights_stay_bounded_where_one_joint_clipping_moves_the_others() -> None:
    """Issue 20's Panda at 0.9x the required peak (study case panda_limits_0.9 #1, per-link +/-30 % plant): the
    weights stay within 3x their size without limits (0.59x) and the quiet window holds (<= 2 mrad). Freezing only
    the clipped joints' columns, the others learned the deficit the coupling spread and the release periods' lag:
    9.1x."""
    import study_arms

    sc = study_arms.build_arm_case("panda_limits_0.9", 1, 0).scenario
    t = np.arange(int(round(sc.t_final / sc.dt)) + 1) * sc.dt
    limits = 0.9 * np.abs(metrics.desired_torque(sc.robot, sc.trajectory, t)).max(axis=0)
    size = sc.run("robust", progress=False)["weight_norm"].max()
    told = sc.run(sc.controller("robust", torque_limit=limits), torque_limits=limits, progress=False)
    assert max(told.meta["saturated_fraction"]) > 0.2  # the clipping is real, on several joints
    assert (np.asarray(told.meta["saturated_fraction"]) > 0.01).sum() >= 2
    assert told["weight_norm"].max() <= 3.0 * size
    quiet = study_arms.quiet_samples((np.abs(told["tau_command"]) >= limits).any(axis=1), told["t"], sc.dt)
    assert quiet.sum() > 0.05 * (told["t"] >= 3.0).sum()
    assert np.abs(told["q_ref"] - told["q"])[quiet].max() <= 2e-3


def test_the_reference_restarts_at_the_first_period_after_clipping() -> None:
    """The hedge: while clipped the recovery waits; at the first period after the first unclipped one (the
    falling edge seen) the reference restarts at the measured state; without any saturation there is none."""
    traj = paper_trajectory()
    options = dict(Lambda=6.0, Kp=20.0, Kd=15.0, epsilon_M=0.9, eta=50.0, gamma1=8.0, gamma2=0.1,
                   nn_input="desired", centres="trajectory", nodes=16, normalize=True, trajectory=traj, horizon=6.3,
                   initial_weights="zero", recovery_time=0.25)
    assert AdaptiveNNRobustController(2, dt=1e-3, **options).recovery is None  # type: ignore[arg-type]
    law = AdaptiveNNRobustController(2, dt=1e-3, torque_limit=[5.0, 50.0], **options)  # type: ignore[arg-type]
    far = np.array([0.3, 0.001])  # joint 0 clipped
    for k, offset in enumerate((far, far, np.zeros(2))):
        t = 0.4 + k * 1e-3
        law.compute(t, traj.sample(t).q - offset, traj.sample(t).dq, traj.sample(t))
        assert law.recovery.coefficients is None  # type: ignore[union-attr]
    t = 0.403
    ref = traj.sample(t)
    q, dq = ref.q - np.array([0.02, 0.0]), ref.dq - np.array([0.1, 0.0])
    law.compute(t, q, dq, ref)
    assert law.recovery.t0 == t  # type: ignore[union-attr]
    np.testing.assert_allclose(law.recovery(t, ref).q, q, atol=1e-15)  # type: ignore[union-attr]
    np.testing.assert_allclose(law.recovery(t, ref).dq, dq, atol=1e-14)  # type: ignore[union-attr]


@pytest.mark.slow
def test_after_clipping_the_error_is_gone_within_the_quiet_window() -> None:
    """Limits at 0.9x the required peak on the paper scenario, with the reference hedge: max|e| <= 2 mrad at every
    sample from 3 s on with no clipping in the previous 0.3 s (0.39 mrad), under half of it without the hedge,
    where the lag left by the clipping (about 30 mrad) decays at Lambda = 6 1/s (4.4 mrad); the weights within 3x
    their size without limits (1.85x)."""
    sc = scenarios.paper_two_link()
    t = np.arange(int(round(sc.t_final / sc.dt)) + 1) * sc.dt
    limits = 0.9 * np.abs(metrics.desired_torque(sc.robot, sc.trajectory, t)).max(axis=0)

    def run(recovery_time: float) -> tuple[float, float]:
        r = sc.run(sc.controller("robust", torque_limit=limits, recovery_time=recovery_time), torque_limits=limits,
                   progress=False)
        clipped = (np.abs(r["tau_command"]) >= limits).any(axis=1).astype(float)
        recent = np.convolve(clipped, np.ones(int(round(0.3 / sc.dt)) + 1))[:len(clipped)] > 0
        quiet = ~recent & (r["t"] >= 3.0)
        assert quiet.sum() > 0.5 * (r["t"] >= 3.0).sum()
        return float(np.abs(r["q_ref"] - r["q"])[quiet].max()), float(r["weight_norm"].max())

    (hedged, weights), (plain, _) = run(0.25), run(0.0)
    assert hedged <= 2e-3 and hedged < 0.5 * plain
    assert weights <= 3.0 * sc.run("robust", progress=False)["weight_norm"].max()


def test_a_batch_hedges_each_run_as_alone() -> None:
    """robust under limits, two plants stepped together: each run is its run alone to rounding, the reference
    hedge included (its restarts per run); the limits make both runs clip and be released."""
    sc = short(1.5)
    sample = draw_sample(sc.robot, dataclasses.replace(Uncertainty.none(), link_mass=0.3, link_inertia=0.3), 0, 3)
    plants = [sc.robot, perturbed_robot(sc.robot, sample)]
    limits = np.array([60.0, 25.0])
    law = sc.controller("robust", torque_limit=limits)
    alone, restarts = [], []
    for plant in plants:
        alone.append(simulate(plant, law, sc.trajectory, t_final=sc.t_final, dt=sc.dt, disturbance=sc.disturbance,
                              q0=sc.q0, dq0=sc.dq0, torque_limits=limits, progress=False))
        assert 0.0 < max(alone[-1].meta["saturated_fraction"]) < 1.0
        restarts.append(law.recovery.t0)  # type: ignore[union-attr]
    assert np.isfinite(restarts).all() and restarts[0] != restarts[1]  # released, each at its own time
    runs = simulate_batch(plants, law.batched(2), sc.trajectory, t_final=sc.t_final, dt=sc.dt,
                          disturbances=[sc.disturbance] * 2, q0=sc.q0, dq0=sc.dq0, torque_limits=limits)
    for run, one in zip(runs, alone, strict=True):
        assert isinstance(run, SimulationResult)
        np.testing.assert_allclose(run["tau"], one["tau"], rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------------------- task-space presets
TASK_PRESETS = ("resolved_rate", "reaction_null_space", "jacobian_transpose", "operational_space")
_TASK: dict[str, scenarios.Scenario] = {}


def task_scenario() -> scenarios.Scenario:
    """examples/panda_task_space.toml (cached: building it runs the IK of its path)."""
    if "panda" not in _TASK:
        _TASK["panda"] = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "panda_task_space.toml")
    return _TASK["panda"]


def task_observation(sc: scenarios.Scenario, frame: str) -> tuple[Observation, Reference]:
    """The observation at the scenario's initial state, and the reference 2 s later (a large task error)."""
    robot = sc.robot
    q0 = sc.trajectory.sample(0.0).q
    obs = observe(robot, robot.full_configuration(q0), np.zeros(robot.model.nv), [frame], q=q0)
    return obs, sc.trajectory.sample(2.0)


@pytest.mark.parametrize("preset", TASK_PRESETS)
def test_every_task_space_preset_takes_a_torque_limit(preset: str) -> None:
    """As the joint presets: the command is the unlimited law's clipped at the limit, given by name or by default
    the scenario's (``controller_torque_limits``: the nominal model's URDF limits for ``"urdf"``)."""
    sc = task_scenario()
    free = sc.controller(preset)
    assert free.torque_limit is None  # the file sets no limit
    obs, ref = task_observation(sc, free.frame)
    tau = free.compute_observed(0.0, obs, ref)
    limit = 0.5 * np.abs(tau).max()  # the largest torques clipped, not all
    limited = sc.controller(preset, torque_limit=limit)
    clipped = limited.compute_observed(0.0, obs, ref)
    assert (np.abs(tau) > limit).any() and (np.abs(tau) < limit).any()
    np.testing.assert_allclose(clipped, np.clip(tau, -limit, limit), rtol=1e-12, atol=1e-12, err_msg=preset)
    urdf = dataclasses.replace(sc, torque_limits="urdf")
    told = urdf.controller(preset)
    np.testing.assert_array_equal(told.torque_limit, urdf.controller_torque_limits)
    assert np.isfinite(told.torque_limit).all()
    per_joint = np.linspace(1.0, 2.0, sc.robot.n)
    np.testing.assert_array_equal(dataclasses.replace(sc, torque_limits=per_joint).controller(preset).torque_limit,
                                  per_joint)


def test_task_adaptive_nn_tells_its_inner_law_the_limit_and_the_inner_law_does_not_wind_up() -> None:
    """task_adaptive_nn passes ``torque_limit`` (by name, or the scenario's by default) to its inner joint law,
    which saturates and, clipped, freezes its weights (its default inner law, robust: every column)."""
    sc = task_scenario()
    urdf = dataclasses.replace(sc, torque_limits="urdf")
    np.testing.assert_array_equal(urdf.controller("task_adaptive_nn").inner.torque_limit,
                                  urdf.controller_torque_limits)
    free = sc.controller("task_adaptive_nn", blend_time=0.0)
    obs, ref = task_observation(sc, free.frame)
    theta0 = free.inner.theta.copy()
    tau = free.compute_observed(0.0, obs, ref)
    limit = 0.5 * np.abs(tau).max()
    limited = sc.controller("task_adaptive_nn", blend_time=0.0, torque_limit=limit)
    clipped = limited.compute_observed(0.0, obs, ref)
    np.testing.assert_allclose(clipped, np.clip(tau, -limit, limit), rtol=1e-12, atol=1e-12)
    over = np.abs(tau) > limit
    moved_free = np.abs(free.inner.theta - theta0).max(axis=0) > 0
    moved_limited = np.abs(limited.inner.theta - theta0).max(axis=0) > 0
    assert limited.inner.windup_rule == "any"
    assert over.any() and (~over).any() and moved_free.any() and not moved_limited.any()
