"""Per-period cost of the closed loop on real arms: how each preset grows with n, and which term dominates.

For each robot (the paper's two-link arm, spatial chains of 3, 12 and 24 revolute joints, the Kinova
and the Panda on a base: :func:`ffsr_pin.scenario.presets.arm_on_base`) and each preset, the closed
loop's cost per control period (``Scenario.run`` over ``--t-final`` s at 1 kHz, RK4) and its terms,
each timed alone on the same state:

* ``plant``: one compiled RK4 step of the true plant (``FreeFloatingPlant.step``);
* ``law``: one ``controller.compute`` (after a short run, so adaptive states are not zero);
* ``observation``: for a task-space law, one ``observe`` of the plant (frames, J*, drift terms);
* ``reference``: one ``trajectory.sample``;
* ``rest``: the loop around them (guards, logging, the result's assembly per period).

Runs are interleaved (every robot and preset once per round), best of ``--repeat`` rounds; every BLAS
pool is at one thread (the library's loops do that themselves; the terms are timed inside
``threadpool_limits(1)`` alike). Ratios to ``pd`` on the same robot are the figures to read.

With ``--task-space`` it also times ``operational_space`` on ``examples/panda_task_space.toml`` and on its
Kinova version against joint-space ``pd`` on the same arm (the file's robot, ``arm_on_base``'s path and gains).

    python benchmarks/bench_arms.py [--t-final 0.5] [--repeat 3] [--robots two_link,chain3,...] [--task-space]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import timeit
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from ffsr_pin import SpaceRobot
from ffsr_pin.control.task_space.observation import ObservingController, observe
from ffsr_pin.dynamics import configuration
from ffsr_pin.scenario.presets import Scenario, arm_on_base, paper_two_link
from ffsr_pin.sim.plant import FreeFloatingPlant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from urdf_factory import random_chain_urdf  # noqa: E402  (the tests' spatial chain on a 200 kg base)

ROBOTS = ("two_link", "chain3", "kinova", "panda", "chain12", "chain24")
PRESETS = ("pd", "computed_torque", "robust")


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load {one:.2f}/{five:.2f} (1/5 min) on {os.cpu_count()} cores"


def scenario(name: str, t_final: float) -> Scenario:
    if name == "two_link":
        return replace(paper_two_link(), t_final=t_final)
    if name.startswith("chain"):
        folder = Path(tempfile.mkdtemp(prefix="bench_arms_"))
        path = folder / f"{name}.urdf"
        path.write_text(random_chain_urdf(int(name[5:])))
        robot = SpaceRobot.from_urdf(path)
        return arm_on_base(robot.name, robot=robot, t_final=t_final)
    return arm_on_base(name, t_final=t_final)


#: The clock of every figure: CPU time of this process (``--clock wall``: wall time). On a machine shared with other
#: jobs the wall clock also counts the time the process waits for a core; its CPU time does not.
CLOCK = time.process_time


def best(f: Any, number: int) -> float:
    """Best time of one call [s] over 5 repeats of ``number`` calls."""
    return min(timeit.repeat(f, number=number, repeat=5, timer=CLOCK)) / number


def terms(sc: Scenario, preset: str) -> dict[str, float]:
    """Each term of a period alone [s], on the state after a short run of ``preset``."""
    law = sc.controller(preset)
    warm = replace(sc, t_final=min(sc.t_final, 0.1)).run(law, progress=False)
    q, dq, t = warm["q"][-1], warm["dq"][-1], float(warm["t"][-1])
    ref = sc.trajectory.sample(t)
    plant = FreeFloatingPlant(sc.robot, sc.disturbance, "rk4")
    plant.prepare(sc.dt)
    pose = np.concatenate([warm["base_position"][-1], warm["base_quaternion"][-1]])
    q_full = configuration.full_configuration(sc.robot.model, q, pose)  # continuous joints: (cos, sin)
    v = np.zeros(sc.robot.model.nv)
    v[6:] = dq
    tau = warm["tau"][-1]
    step = plant.stepper.step
    with threadpool_limits(1):
        out = {"plant": best(lambda: step(t, q_full, v, tau, 1e3), 500),
               "reference": best(lambda: sc.trajectory.sample(t), 500), "observation": 0.0}
        if isinstance(law, ObservingController):  # a task-space law: the observation of the plant, then the law
            frames = law.observes.frames
            out["observation"] = best(lambda: observe(sc.robot, q_full, v, frames, t=t, q=q), 200)
            obs = observe(sc.robot, q_full, v, frames, t=t, q=q)
            out["law"] = best(lambda: law.compute_observed(t, obs, ref), 200)
        else:
            out["law"] = best(lambda: law.compute(t, q, dq, ref), 200)
        return out


#: The Kinova's version of examples/panda_task_space.toml: its start posture (continuous joints beyond pi) and a
#: circle it reaches from there.
KINOVA_TASK = {'example = "panda"': 'example = "kinova"', "q = [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8]":
               "q = [0.3, 2.9, 1.3, -2.07, 1.4, 3.0]", "radius = 0.1 ": "radius = 0.03 "}


def task_space_cases(t_final: float) -> dict[tuple[str, str], tuple[Scenario, Any]]:
    """``operational_space`` on examples/panda_task_space.toml and on its Kinova version, each with joint-space
    ``pd`` on the same arm (the file's robot and base: ``arm_on_base``'s path and gains, scaled to the arm)."""
    from ffsr_pin.campaign import resolve_scenario_and_options

    text = (Path(__file__).resolve().parents[1] / "examples" / "panda_task_space.toml").read_text()
    kinova = text
    for old, new in KINOVA_TASK.items():
        assert old in kinova, old
        kinova = kinova.replace(old, new)
    robot = SpaceRobot.from_example_robot("kinova")
    kinova = kinova.replace('frame = "panda_hand_tcp"', f'frame = "{robot.end_effector_frame}"')
    folder = Path(tempfile.mkdtemp(prefix="bench_arms_"))
    cases: dict[tuple[str, str], tuple[Scenario, Any]] = {}
    for name, body in (("panda_task_space", text), ("kinova_task_space", kinova)):
        path = folder / f"{name}.toml"
        path.write_text(body)
        task, _ = resolve_scenario_and_options(path)
        task = replace(task, t_final=t_final)
        joint = arm_on_base(task.robot.name, robot=task.robot, t_final=t_final)
        cases[(name, "pd")] = (joint, joint.controller("pd"))
        cases[(name, "operational_space")] = (task, task.controller("operational_space"))
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--t-final", type=float, default=0.5)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--presets", default=",".join(PRESETS))
    parser.add_argument("--task-space", action="store_true", help="operational_space vs pd, panda_task_space.toml")
    parser.add_argument("--clock", choices=["cpu", "wall"], default="cpu", help="process CPU time or wall time")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    global CLOCK
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    warnings.simplefilter("ignore")  # the arms' URDF friction and limit notices, once per robot
    robots, presets = args.robots.split(","), args.presets.split(",")
    cases: dict[tuple[str, str], tuple[Scenario, Any]] = {}
    for name in robots:
        sc = scenario(name, args.t_final)
        for preset in presets:
            cases[(name, preset)] = (sc, sc.controller(preset))
    if args.task_space:
        cases.update(task_space_cases(args.t_final))
    print(f"per-period cost ({args.clock} time), {args.t_final} s runs, best of {args.repeat} interleaved rounds; "
          f"{load()}")
    period: dict[tuple[str, str], float] = {}
    for r in range(args.repeat):
        for key, (sc, law) in cases.items():
            start = CLOCK()
            sc.run(law, progress=False)
            seconds = (CLOCK() - start) / round(sc.t_final / sc.dt)
            period[key] = min(period.get(key, np.inf), seconds)
        print(f"  round {r} done; {load()}")
    rows = []
    print("\n| robot | n | preset | us/period | / pd | plant | law | observation | reference | rest | dominant |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (name, preset), (sc, _) in cases.items():
        parts = terms(sc, preset)
        total = period[(name, preset)]
        parts["rest"] = max(0.0, total - sum(parts.values()))
        dominant = max(parts, key=lambda k: parts[k])
        ratio = total / period[(name, "pd")] if (name, "pd") in period else float("nan")
        rows.append({"robot": name, "n": sc.robot.n, "preset": preset, "period": total, "ratio_to_pd": ratio,
                     **parts, "dominant": dominant})
        print(f"| {name} | {sc.robot.n} | {preset} | {1e6 * total:.1f} | {ratio:.2f} | "
              + " | ".join(f"{1e6 * parts[k]:.1f}" for k in ("plant", "law", "observation", "reference", "rest"))
              + f" | {dominant} |")
    print(f"\n{load()}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
