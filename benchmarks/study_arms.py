r"""Issue 20's families of the generalization study: the arms on bases and the stresses on the paper robot.

Run through ``benchmarks/study_generalization.py --families arms`` (or a comma-separated subset of
:data:`ARM_FAMILIES` and :data:`STRESS_FAMILIES`); writes ``OUT/raw/FAMILY.json`` and ``OUT/arms_table.md``.

* ``arm_NAME``: every 6-7 DOF arm of example-robot-data that loads, and a hand-written 3-DOF spatial arm, on a
  base (:func:`ffsr_pin.scenario.presets.arm_on_base`), the TRUE plant per link +/-30 %, the path's amplitudes
  and frequencies x U(0.5, 1.5), started in motion (floor for ``robust``: max|e| over [3, 10] s <= 1 mrad and the
  overall peak <= 2x required + 1 % of the largest joint's required peak).
* the stresses on the paper robot (floor: max|e| <= 5 mrad): one period of measurement delay, unmodeled joint
  friction, a spinning base, chirp paths, torque steps;
* torque limits at 0.9x / 1.3x the required peak, on the paper robot (case 0: the paper scenario; then per-link
  +/-30 % plants) and on the Panda. At 0.9x the floor reads the weights (<= 3x their size in the same case without
  limits) and max|e| at the samples of [3 s, end] with no clipped command in the previous 0.3 s (the quiet
  window); a run clipped within every 0.3 s has no such sample and does not meet the floor. Each row also records
  what the path itself asks beyond the limits (``path_over_limit``: the share of the run where the required torque
  exceeds the limit; ``path_quiet_fraction``: the share of [3 s, end] a law that produced exactly the required
  torque would leave quiet).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from ffsr_pin import metrics, scenarios
from ffsr_pin.control.base import Controller, ControllerWrapper
from ffsr_pin.disturbances import Disturbance, Friction
from ffsr_pin.exceptions import SimulationDiverged
from ffsr_pin.model.robot import SpaceRobot
from ffsr_pin.results import SimulationResult, atomic_write_text
from ffsr_pin.scenario.perturbation import Uncertainty, draw_sample, perturbed_robot
from ffsr_pin.trajectories import QuinticPointToPoint, Reference, SumOfSines, Trajectory

#: The plant families' uncertainty: +/-30 % on the link masses, second moments, CoM offsets and lengths only.
PLANT_UNCERTAINTY = dataclasses.replace(Uncertainty.none(), link_mass=0.3, link_inertia=0.3, link_com=0.3,
                                        link_length=0.3)


# ------------------------------------------------------------------- building blocks (shared with the older families)
class Shifted(Trajectory):
    """``inner`` read ``shift`` seconds later: ``q_d(t + shift)``."""

    def __init__(self, inner: Trajectory, shift: float) -> None:
        self.inner, self.shift, self.n = inner, float(shift), inner.n

    def sample(self, t: float) -> Reference:
        return self.inner.sample(t + self.shift)


class QuinticMoves(Trajectory):
    """Rest-to-rest quintic moves in sequence, each held at its goal until the next starts."""

    def __init__(self, moves: Sequence[QuinticPointToPoint]) -> None:
        self.moves = list(moves)
        self.n = self.moves[0].n
        self.starts = np.array([m.t0 for m in self.moves])

    def sample(self, t: float) -> Reference:
        k = max(int(np.searchsorted(self.starts, t, side="right")) - 1, 0)
        return self.moves[k].sample(t)


def quintic_moves(n: int, seed: int, t_final: float) -> QuinticMoves:
    """0.5 s at rest at 0, then moves to goals in [-1, 1] rad over 1.5-2.5 s with 0.5-1 s holds (to ``t_final``)."""
    rng = np.random.default_rng([seed, 77])
    scale = t_final / 10.0
    t, q, moves = 0.5 * scale, np.zeros(n), []
    for _ in range(3):
        goal = rng.uniform(-1.0, 1.0, n)
        duration = rng.uniform(1.5, 2.5) * scale
        moves.append(QuinticPointToPoint(q, goal, duration, t0=t))
        t += duration + rng.uniform(0.5, 1.0) * scale
        q = goal
    return QuinticMoves(moves)


# ---------------------------------------------------------------------------------------------- arms and stresses
#: Issue 20: every 6-7 DOF arm of example-robot-data that loads (the ``*_limited`` / ``*_gripper`` / ``ur3`` variants
#: load the same arms), and a hand-written 3-DOF spatial arm.
ARMS = ("panda", "kinova", "ur5", "ur10", "xarm7", "talos_arm", "bravo7_no_ee", "spatial3")
ARM_FAMILIES = tuple(f"arm_{name}" for name in ARMS)
#: Issue 20's stresses, on the paper robot (floor: max|e| <= 5 mrad) and the torque limits (paper robot and Panda).
STRESS_FAMILIES = ("delay1", "friction", "spin", "chirp", "torque_steps", "limits_0.9", "limits_1.3",
                   "panda_limits_0.9", "panda_limits_1.3")
ARM_PRESETS = ("robust", "model_free")
ARM_WINDOW = (3.0, 10.0)  # [s] of the floors' max|e|


def spatial_arm() -> SpaceRobot:
    """A hand-written 3-DOF spatial arm on a 200 kg base: yaw (z) at the shoulder, then two pitch (y) joints; links
    of 5, 4 and 3 kg, 0.3 / 0.5 / 0.4 m, effort limits 60 / 60 / 30 N m."""
    import pinocchio as pin

    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(root, pin.Inertia(200.0, np.zeros(3), np.diag([20.0, 20.0, 20.0])), pin.SE3.Identity())
    parent = root
    links = [(pin.JointModelRZ(), np.array([0.0, 0.0, 0.5]), 5.0, np.array([0.0, 0.0, 0.15]), 60.0),
             (pin.JointModelRY(), np.array([0.0, 0.0, 0.3]), 4.0, np.array([0.25, 0.0, 0.0]), 60.0),
             (pin.JointModelRY(), np.array([0.5, 0.0, 0.0]), 3.0, np.array([0.2, 0.0, 0.0]), 30.0)]
    for k, (joint, offset, mass, com, effort) in enumerate(links):
        parent = model.addJoint(parent, joint, pin.SE3(np.eye(3), offset), f"joint{k + 1}",
                                np.array([effort]), np.array([10.0]), np.array([-3.1]), np.array([3.1]))
        rod = mass * 0.4**2 / 12.0
        model.appendBodyToJoint(parent, pin.Inertia(mass, com, np.diag([0.01, rod + 0.01, rod + 0.01])),
                                pin.SE3.Identity())
    return SpaceRobot(model, name="spatial3", source="benchmarks/study_generalization.py (hand-written)")


def free_inertias(model: SpaceRobot, trajectory: Trajectory, horizon: float) -> np.ndarray:
    """``model``'s joint inertias along the path, :math:`\\min_t 1/(M^{*-1})_{ii}` ``(n,)`` [kg m^2]: the per-joint
    bound ``model_free`` is given on the arms (the nominal model's, stated; the law itself uses no model)."""
    inertias = [model.generalized_inertia(trajectory.sample(float(t)).q) for t in np.linspace(0.0, horizon, 41)]
    return np.min([1.0 / np.diag(np.linalg.inv(M)) for M in inertias], axis=0)


class MeasurementDelay(ControllerWrapper):
    """``inner`` fed the measurement of ``periods`` control periods before (the first one until then)."""

    def __init__(self, inner: Controller, periods: int = 1) -> None:
        super().__init__(inner)
        self.periods = int(periods)
        self.history: list[tuple[np.ndarray, np.ndarray]] = []

    def reset(self) -> None:
        self.inner.reset()
        self.history = []

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        self.history.append((np.array(q), np.array(dq)))
        if len(self.history) > self.periods + 1:
            self.history.pop(0)
        old_q, old_dq = self.history[0]
        return self.inner.compute(t, old_q, old_dq, ref)


class TorqueSteps(Disturbance):
    """Joint torque steps: ``values[k]`` [N m] ``(n,)`` act from ``times[k]`` [s] on (the last one started holds)."""

    def __init__(self, times: Sequence[float], values: np.ndarray) -> None:
        self.times, self.values = np.asarray(times, dtype=float), np.asarray(values, dtype=float)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        k = int(np.searchsorted(self.times, t, side="right"))
        return np.zeros(self.values.shape[1]) if k == 0 else self.values[k - 1]


class Chirp(Trajectory):
    """Per joint :math:`q_{d} = c + a\\sin\\phi`, :math:`\\phi = \\omega_0 t + k t^2/2` (frequency from
    :math:`\\omega_0` rising at :math:`k` [rad/s^2]); it starts in motion."""

    def __init__(self, centre: np.ndarray, amplitude: np.ndarray, omega0: np.ndarray, rate: np.ndarray) -> None:
        self.c, self.a, self.w0, self.k = (np.asarray(x, dtype=float) for x in (centre, amplitude, omega0, rate))
        self.n = len(self.c)

    def sample(self, t: float) -> Reference:
        phase, w = self.w0 * t + 0.5 * self.k * t * t, self.w0 + self.k * t
        sin, cos = np.sin(phase), np.cos(phase)
        return Reference(self.c + self.a * sin, self.a * cos * w, -self.a * sin * w * w + self.a * cos * self.k)


@dataclasses.dataclass
class ArmCase:
    """An issue-20 case: the scenario, how to wrap and run the law, and what the floor reads."""

    family: str
    index: int
    params: dict[str, Any]
    scenario: scenarios.Scenario
    delay: int = 0
    momentum0: np.ndarray | None = None
    limit_factor: float | None = None  # torque limits at this x the required peak (plant and law)


def _started_in_motion(scenario: scenarios.Scenario, trajectory: Trajectory) -> scenarios.Scenario:
    start = trajectory.sample(0.0)  # the robot on the path, moving with it
    return dataclasses.replace(scenario, trajectory=trajectory, q0=start.q.copy(), dq0=start.dq.copy())


def build_arm_case(family: str, index: int, seed: int) -> ArmCase:
    """Case ``index`` of an arm or stress family (deterministic in ``(family, index, seed)``)."""
    rng = np.random.default_rng([seed, 2000 + (ARM_FAMILIES + STRESS_FAMILIES).index(family), index])
    if family in ARM_FAMILIES or family.startswith("panda_limits"):
        arm = "panda" if family.startswith("panda_limits") else family.removeprefix("arm_")
        base = (scenarios.arm_on_base("spatial3", robot=spatial_arm(), mass_scale=1.0, seed=index) if arm == "spatial3"
                else scenarios.arm_on_base(arm, mass_scale=1.0, seed=index))
        path = base.trajectory
        assert isinstance(path, SumOfSines)
        a, f, shift = rng.uniform(0.5, 1.5), rng.uniform(0.5, 1.5), rng.uniform(1.0, 4.0)
        start = path.offset - path.amplitudes.sum(axis=1)  # q_0 of arm_on_base
        scaled = SumOfSines(path.amplitudes * a, path.frequencies * f, path.phases,
                            start + path.amplitudes.sum(axis=1) * a)
        sample = draw_sample(base.robot, PLANT_UNCERTAINTY, seed, 1000 * (ARM_FAMILIES + STRESS_FAMILIES).index(
            family) + index)
        true = perturbed_robot(base.robot, sample)  # per-link +/-30 %: masses, inertias, CoM offsets, lengths
        scenario = _started_in_motion(dataclasses.replace(base, robot=true), Shifted(scaled, shift))
        params = {"arm": arm, "amplitude_scale": float(a), "frequency_scale": float(f), "start_shift": float(shift),
                  "plant_sample": sample.index}
        factor = None if not family.startswith("panda_limits") else float(family.rsplit("_", 1)[1])
        return ArmCase(family, index, params, scenario, limit_factor=factor)
    paper = scenarios.paper_two_link()
    if family == "delay1":
        return ArmCase(family, index, {"delay_periods": 1, "path": ["paper", "quintic 0"][index % 2]},
                       paper if index % 2 == 0 else dataclasses.replace(paper, trajectory=quintic_moves(2, 0, 10.0)),
                       delay=1)
    if family == "friction":
        viscous, coulomb = rng.uniform(0.5, 2.0, 2), rng.uniform(1.0, 3.0, 2)  # unmodeled: ~2-5 % of the peaks
        params = {"viscous": viscous.tolist(), "coulomb": coulomb.tolist()}
        disturbance = Friction(viscous=viscous, coulomb=coulomb) + paper.disturbance
        return ArmCase(family, index, params, dataclasses.replace(paper, disturbance=disturbance))
    if family == "spin":
        rate = rng.uniform(0.05, 0.2) * (1 if index % 2 == 0 else -1)  # [rad/s] of the base about z
        momentum = np.zeros(6)
        momentum[5] = 70.0 * rate  # the base's I_zz omega_z (the arm at rest at q = 0 adds a little)
        return ArmCase(family, index, {"base_rate": float(rate)}, paper, momentum0=momentum)
    if family == "chirp":
        w0, w1 = rng.uniform(0.5, 1.0), rng.uniform(2.0, 3.0)
        chirp = Chirp(np.array([0.0, 0.5]), np.array([0.6, 0.5]), np.array([w0, w0]),
                      np.full(2, (w1 - w0) / 10.0))
        return ArmCase(family, index, {"omega0": float(w0), "omega1": float(w1)}, _started_in_motion(paper, chirp))
    if family == "torque_steps":
        values = rng.uniform(-1.0, 1.0, (2, 2)) * np.array([10.0, 4.0])  # ~10 % of each joint's required peak
        params = {"times": [4.0, 7.0], "steps": values.tolist()}
        return ArmCase(family, index, params,
                       dataclasses.replace(paper, disturbance=TorqueSteps([4.0, 7.0], values) + paper.disturbance))
    if family.startswith("limits_"):  # case 0: the paper scenario; then the per-link +/-30 % plants
        factor = float(family.split("_")[1])
        if index == 0:
            return ArmCase(family, index, {"limit_factor": factor}, paper, limit_factor=factor)
        sample = draw_sample(paper.robot, PLANT_UNCERTAINTY, seed, 1000 * (ARM_FAMILIES + STRESS_FAMILIES).index(
            family) + index)
        return ArmCase(family, index, {"limit_factor": factor, "plant_sample": sample.index},
                       dataclasses.replace(paper, robot=perturbed_robot(paper.robot, sample)), limit_factor=factor)
    raise ValueError(f"unknown family {family!r}")


def arm_case_count(family: str, cases: int) -> int:
    return cases


def quiet_samples(over: np.ndarray, t: np.ndarray, dt: float, window: float = 0.3) -> np.ndarray:
    """The samples of ``[3 s, end]`` with no ``over`` (a ``(T,)`` bool: clipped, or needed beyond the limit) in the
    previous ``window`` [s], the samples the quiet-window floor reads."""
    recent = np.convolve(over.astype(float), np.ones(int(round(window / dt)) + 1))[:len(over)] > 0
    return ~recent & (t >= ARM_WINDOW[0])


def _quiet_error(result: SimulationResult, limits: np.ndarray, dt: float) -> tuple[float, float]:
    """``(max|e| [rad], fraction of [3 s, end])`` at the samples with no clipped command in the previous 0.3 s
    (``nan`` and 0: no such sample, nothing to measure)."""
    quiet = quiet_samples((np.abs(result["tau_command"]) >= limits).any(axis=1), result["t"], dt)
    fraction = float(quiet.sum()) / max(int((result["t"] >= ARM_WINDOW[0]).sum()), 1)
    return (float(np.abs(result["q_ref"] - result["q"])[quiet].max()) if quiet.any() else math.nan), fraction


def run_arm_case(family: str, index: int, seed: int, presets: Sequence[str]) -> list[dict[str, Any]]:
    """Every preset of ``presets`` on one arm/stress case (a process-pool task): the floors' figures per run."""
    case = build_arm_case(family, index, seed)
    sc = case.scenario
    t = np.arange(int(round(sc.t_final / sc.dt)) + 1) * sc.dt
    desired = metrics.desired_torque(sc.robot, sc.trajectory, t)
    required = np.abs(desired).max(axis=0)
    bound = 2.0 * required + 0.01 * required.max()
    limits = None if case.limit_factor is None else case.limit_factor * required
    # what the path itself asks beyond the limits: the share of the run, and of [3 s, end] quiet for a perfect law
    feasibility = {} if limits is None else {
        "path_over_limit": float((np.abs(desired) > limits).any(axis=1).mean()),
        "path_quiet_fraction": float(quiet_samples((np.abs(desired) > limits).any(axis=1), t, sc.dt).sum())
        / max(int((t >= ARM_WINDOW[0]).sum()), 1)}
    rows = []
    for preset in presets:
        overrides: dict[str, Any] = {}
        if preset == "model_free" and sc.robot.n != 2:
            overrides["inertia_min"] = free_inertias(sc.nominal, sc.trajectory, sc.t_final)  # the stated bound
        row: dict[str, Any] = {"family": family, "case": index, "preset": preset, "params": case.params,
                               **feasibility}
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                options: dict[str, Any] = {"progress": False}
                if case.momentum0 is not None:
                    options["momentum0"] = case.momentum0
                reference_weights = None
                if limits is not None:  # the weights' unclipped size: the same case without limits
                    free = sc.run(sc.controller(preset, **overrides), **options)
                    reference_weights = float(free["weight_norm"].max())
                    overrides["torque_limit"] = limits
                    options["torque_limits"] = limits
                controller: Controller = sc.controller(preset, **overrides)
                if case.delay:
                    controller = MeasurementDelay(controller, case.delay)
                result, status = sc.run(controller, **options), "ok"
        except SimulationDiverged as error:
            result, status = error.partial, "diverged"
        row.update(status=status, wall_time=time.perf_counter() - start)
        end = float(result["t"][-1]) if len(result) else 0.0
        row["max_error"] = math.inf if status != "ok" or end < ARM_WINDOW[1] - 1e-9 else float(
            metrics.max_error(result, metrics.Window.seconds(*ARM_WINDOW)).max())
        peaks = np.abs(result["tau"]).max(axis=0) if len(result) else np.full(sc.robot.n, math.inf)
        row["peak_ratio"] = float((peaks / required).max()) if status == "ok" else math.inf
        row["peak_within_bound"] = bool(status == "ok" and (peaks <= bound).all())
        row["saturated_fraction"] = max(result.meta.get("saturated_fraction", [0.0]))
        if limits is not None and status == "ok":
            row["weight_ratio"] = float(result["weight_norm"].max()) / max(reference_weights or 0.0, 1e-300)
            row["quiet_error"], row["quiet_fraction"] = _quiet_error(result, limits, sc.dt)
        rows.append(row)
    return rows


def arm_success(row: dict[str, Any]) -> bool:
    """Issue 20's floor for the row's family and preset."""
    if row["status"] != "ok":
        return False
    family = row["family"]
    if family in ARM_FAMILIES:
        if row["preset"] == "robust":
            return row["max_error"] <= 1e-3 and row["peak_within_bound"]
        return row["max_error"] <= 5e-3
    if "limits_0.9" in family:
        # no quiet sample (clipped within every 0.3 s of [3 s, end]): nothing measured, not met
        return row.get("weight_ratio", math.inf) <= 3.0 and row.get("quiet_error", math.nan) <= 2e-3
    if "limits_1.3" in family:
        return row["max_error"] <= (1e-3 if family.startswith("panda") else 5e-3)
    return row["max_error"] <= 5e-3


def arm_table(rows: list[dict[str, Any]]) -> str:
    """Markdown: per arm/stress family x preset, the floor's success rate and the figures."""
    lines = ["| family | preset | runs | floor met [%] | max abs(e) [3,10] s median / worst [mrad] | "
             "peak ratio median / worst | peak <= 2x req + 1 % [%] | saturated fraction max | weights / unclipped "
             "| quiet-window max abs(e) [mrad] |", "|" + "---|" * 10]
    families = [f for f in ARM_FAMILIES + STRESS_FAMILIES if any(r["family"] == f for r in rows)]
    for family in families:
        for preset in ARM_PRESETS:
            group = [r for r in rows if r["family"] == family and r["preset"] == preset]
            if not group:
                continue
            errors = np.array([r["max_error"] for r in group]) * 1e3
            peaks = np.array([r["peak_ratio"] for r in group])
            diverged = sum(r["status"] != "ok" for r in group)
            worst = f"{errors.max():.3g}" if np.isfinite(errors).all() else f"div. ({diverged})"
            weights = [r["weight_ratio"] for r in group if "weight_ratio" in r]
            quiet = [1e3 * r["quiet_error"] for r in group if "quiet_error" in r]
            lines.append(
                f"| {family} | {preset} | {len(group)} | {100.0 * np.mean([arm_success(r) for r in group]):.0f} | "
                f"{np.median(errors):.3g} / {worst} | {np.median(peaks):.2f} / {peaks.max():.2f} | "
                f"{100.0 * np.mean([r['peak_within_bound'] for r in group]):.0f} | "
                f"{max(r['saturated_fraction'] for r in group):.3f} | "
                f"{'/'.join(f'{w:.2f}' for w in weights) or '-'} | {'/'.join(f'{q:.2f}' for q in quiet) or '-'} |")
    return "\n".join(lines) + "\n"


def run_in_pool(work: Callable[..., list[dict[str, Any]]], extra: tuple[Any, ...], tasks: Sequence[tuple[str, int]],
                workers: int, raw: Path, order: Callable[[dict[str, Any]], Any], start: float) -> None:
    """``work(family, index, *extra)`` (its rows) for every ``(family, index)`` of ``tasks`` in a process pool of
    ``workers``, a line per finished case (wall time since ``start`` [s]); then ``raw/<family>.json``, the rows of
    each family sorted by ``order``. The one runner of both studies' seeded cases."""
    by_family: dict[str, list[dict[str, Any]]] = {f: [] for f, _ in tasks}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(work, f, i, *extra): (f, i) for f, i in tasks}
        for done, future in enumerate(as_completed(futures), 1):
            family, index = futures[future]
            rows = future.result()
            by_family[family].extend(rows)
            summary = ", ".join(f"{r['preset']} {1e3 * r['max_error']:.3g}" for r in rows)
            print(f"[{done}/{len(tasks)} cases, {time.perf_counter() - start:.0f} s] {family} {index}: "
                  f"max|e| [mrad] {summary}", flush=True)
    for family, rows in by_family.items():
        rows.sort(key=order)
        atomic_write_text(raw / f"{family}.json", json.dumps(rows, indent=1, default=float))


def run_arm_study(out: Path, families: Sequence[str], cases: int, seed: int, presets: Sequence[str],
                  workers: int) -> str:
    """The arm and stress families (``OUT/raw/FAMILY.json`` each) and their table (``OUT/arms_table.md``)."""
    raw = out / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    tasks = [(f, i) for f in families for i in range(arm_case_count(f, cases))]
    run_in_pool(run_arm_case, (seed, presets), tasks, workers, raw, lambda r: (r["case"], r["preset"]),
                time.perf_counter())
    everything = [r for f in ARM_FAMILIES + STRESS_FAMILIES if (raw / f"{f}.json").exists()
                  for r in json.loads((raw / f"{f}.json").read_text())]
    text = arm_table(everything)
    atomic_write_text(out / "arms_table.md", text)
    return text


