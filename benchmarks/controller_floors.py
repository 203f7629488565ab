"""Seeded families of cases for the adaptive presets (issue 11's floors): success rates, not one run.

Families (all on the paper's two-link robot unless said; required torque from the TRUE plant):

  paper      the paper scenario
  plant      the true plant's link masses, inertias, CoM offsets and link lengths each x U(0.7, 1.3) per
             link (nominal model unchanged), seeded
  paths      the paper's sums of sines with every frequency and amplitude x U(1, 1.5) per joint, seeded
  noise      sensor noise 1e-4 rad on q, 1e-3 rad/s on dq (seeded sequences)
  payload    end-link mass (and inertia) x1.5 from t = 5 s: two runs spliced, the controller's state carried over
  panda      the Panda on a 500 kg base (scenarios.arm_on_base("panda"))

Usage: python benchmarks/controller_floors.py [--samples N] [--presets robust,model_free] [--families ...]
Prints one row per (family, preset) with the success rate of the six targets and of the family's floor,
the median and worst max abs(e), the torque ratios and the learning ratio.
"""

from __future__ import annotations

import argparse
import warnings
import zlib
from typing import Any

import numpy as np
import pinocchio as pin
from acceptance import PAPER_RUN_LIMITS  # benchmarks/acceptance.py, beside this script

from ffsr_pin import metrics, scenarios
from ffsr_pin.control.base import Controller
from ffsr_pin.model.robot import SpaceRobot
from ffsr_pin.results import SimulationResult
from ffsr_pin.scenario.perturbation import PerturbedController
from ffsr_pin.sim.loop import simulate
from ffsr_pin.trajectories import CallableTrajectory, SumOfSines, paper_trajectory


def scaled_plant(robot: SpaceRobot, mass: np.ndarray, inertia: np.ndarray, com: np.ndarray,
                 length: np.ndarray) -> SpaceRobot:
    """``robot`` with arm link k's mass, rotational inertia, CoM offset and length (the placement of the next
    joint and the CoM lever) scaled by the k-th factors ``(n,)``."""
    model = robot.model.copy()
    n = robot.n
    for k in range(n):
        j = 2 + k  # joint 1 is the free flyer
        body = model.inertias[j]
        model.inertias[j] = pin.Inertia(mass[k] * body.mass, body.lever * com[k] * length[k],
                                        inertia[k] * body.inertia)
        if j + 1 < model.njoints:
            placement = model.jointPlacements[j + 1]
            model.jointPlacements[j + 1] = pin.SE3(placement.rotation, placement.translation * length[k])
    return SpaceRobot(model, name=f"{robot.name}_scaled", source=f"{robot.source} (scaled)")


class _Shifted(Controller):
    """``inner`` seeing ``t + offset``, its state never reset (the second half of a spliced run)."""

    def __init__(self, inner: Any, offset: float) -> None:
        super().__init__(inner.n, dt=inner.dt)
        self.inner, self.offset = inner, offset
        self.log_names = inner.log_names  # type: ignore[misc]
        self.Lambda = inner.Lambda

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Any) -> np.ndarray:
        return self.inner.compute(t + self.offset, q, dq, ref)

    def internals(self) -> dict[str, np.ndarray]:
        return self.inner.internals()


def payload_run(scenario: scenarios.Scenario, preset: str, switch: float = 5.0, factor: float = 1.5
                ) -> SimulationResult:
    """Two runs spliced at ``switch`` [s]: the plant's last link x ``factor`` (mass and inertia) afterwards."""
    controller = scenario.controller(preset)
    first = simulate(scenario.robot, controller, scenario.trajectory, t_final=switch, dt=scenario.dt,
                     disturbance=scenario.disturbance, q0=scenario.q0, dq0=scenario.dq0, record_f=True,
                     progress=False)
    n = scenario.robot.n
    ones = np.ones(n)
    heavy = ones.copy()
    heavy[-1] = factor
    plant = scaled_plant(scenario.robot, heavy, heavy, ones, ones)
    traj = scenario.trajectory
    shifted = CallableTrajectory(lambda t: (lambda r: (r.q, r.dq, r.ddq))(traj.sample(t + switch)), n)
    dist = scenario.disturbance
    shifted_dist = None if dist is None else (lambda t, q, dq: dist(t + switch, q, dq))
    pose = np.concatenate([first["base_position"][-1], first["base_quaternion"][-1]])
    second = simulate(plant, _Shifted(controller, switch), shifted, t_final=scenario.t_final - switch,
                      dt=scenario.dt, disturbance=shifted_dist, q0=first["q"][-1], dq0=first["dq"][-1],
                      base_pose0=pose, momentum0=first["momentum"][-1], record_f=True, progress=False)
    arrays = {k: np.concatenate([first[k][:-1], second[k]]) for k in first.arrays if k in second.arrays}
    arrays["t"] = np.concatenate([first["t"][:-1], second["t"] + switch])
    return SimulationResult(arrays, dict(first.meta))


def _learning_ratio(r: SimulationResult) -> float | None:
    value = metrics.learning_ratio(r)
    return None if value is None else float(np.max(value))


def evaluate(scenario: scenarios.Scenario, r: SimulationResult, pd: SimulationResult | None,
             window: tuple[float, float], plant: SpaceRobot | None = None) -> dict[str, Any]:
    desired = metrics.desired_torque(plant or scenario.robot, scenario.trajectory, r["t"])
    T = metrics.within_limits(metrics.relative_figures(r, desired, pd), PAPER_RUN_LIMITS)
    peak = np.abs(desired).max(axis=0)
    return {"all": T["all"], "max_e": float(metrics.max_error(r, window).max()),
            "peak": float(np.max(T["values"]["peak_overall"])), "tv": float(np.max(T["values"]["variation"])),
            "panda_peak_ok": bool((metrics.torque_peak(r) <= 2 * peak + 0.01 * peak.max()).all()),
            "lr": _learning_ratio(r)}


def cases(family: str, samples: int, seed: int) -> list[tuple[scenarios.Scenario, dict[str, Any]]]:
    base = scenarios.paper_two_link()
    if family == "paper":
        return [(base, {})]
    rng = np.random.default_rng([seed, zlib.crc32(family.encode()) % 1000])  # not hash(): salted per process
    out = []
    for _ in range(samples if family in ("plant", "paths", "noise") else 1):
        sc = scenarios.paper_two_link()
        info: dict[str, Any] = {}
        if family == "plant":
            f = rng.uniform(0.7, 1.3, size=(4, 2))
            sc.robot = scaled_plant(sc.robot, *f)
        elif family == "paths":
            p = paper_trajectory()
            fa, ff = rng.uniform(1.0, 1.5, size=(2, 1)), rng.uniform(1.0, 1.5, size=(2, 1))
            sc.trajectory = SumOfSines(p.amplitudes * fa, p.frequencies * ff, phases=p.phases)
        elif family == "noise":
            info["noise_seed"] = int(rng.integers(1 << 30))
        elif family == "panda":
            sc = scenarios.arm_on_base("panda")
        out.append((sc, info))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=10)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--presets", default="robust,model_free,nn_nominal")
    parser.add_argument("--families", default="paper,plant,paths,noise,payload,panda")
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    floors = {"paper": 5e-3, "plant": 5e-3, "paths": 5e-3, "noise": 5e-3, "payload": 5e-3, "panda": 1e-3}
    print("| family | preset | runs | six targets | floor | median max abs(e) [mrad] | worst [mrad] | "
          "worst peak/req | worst TV/req | worst learning ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for family in args.families.split(","):
        for preset in args.presets.split(","):
            if family == "panda" and preset == "model_free":
                continue  # its inertia bound is the paper robot's; see docs/controllers.md
            rows = []
            for sc, info in cases(family, args.samples, args.seed):
                pd = sc.run("pd", progress=False) if sc.robot.n == 2 else None
                window = (6.0, 10.0) if family == "payload" else (3.0, 10.0)
                plant = None
                if family == "payload":
                    r = payload_run(sc, preset)
                elif family == "noise":
                    c = PerturbedController(sc.controller(preset), noise_q=1e-4, noise_dq=1e-3,
                                            seed=info["noise_seed"])
                    r = sc.run(c, record_f=True, progress=False)
                else:
                    r = sc.run(sc.controller(preset), record_f=True, progress=False)
                row = evaluate(sc, r, pd, window, plant)
                limit = 10e-3 if (preset == "model_free" and family == "paths") else floors[family]
                ok = row["max_e"] <= limit
                if family == "noise":
                    ok = ok and row["tv"] <= 3.0
                if family == "panda":
                    ok = ok and row["panda_peak_ok"]
                row["floor"] = ok
                rows.append(row)
            e = np.array([r["max_e"] for r in rows]) * 1e3
            lrs = [r["lr"] for r in rows if r["lr"] is not None]
            lr = f"{max(lrs):.3g}" if lrs else "-"
            print(f"| {family} | {preset} | {len(rows)} | {np.mean([r['all'] for r in rows]):.0%} | "
                  f"{np.mean([r['floor'] for r in rows]):.0%} | {np.median(e):.3g} | {e.max():.3g} | "
                  f"{max(r['peak'] for r in rows):.3g} | {max(r['tv'] for r in rows):.3g} | "
                  f"{lr} |", flush=True)


if __name__ == "__main__":
    main()
