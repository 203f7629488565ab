"""Solve time of the planning example (examples/plan_min_base_rotation.toml): floor 30 s on a 2-core machine.

Builds the example's plan problem from the file (robot, goal, objective, limits) and solves it
``--repeat`` times in this process (the dependency probe runs once, before the first solve, and
is not counted). Reports per solve the wall-clock time (what the floor is about), the CPU time of
this process (what a loaded machine does not inflate), and the Box-FDDP iterations; the best of
the repeats is the figure to read. The floors of the replayed plan (goal, base rotation, torque
limits, momentum drift) are measured by ``ffsr-pin plan`` and written to its ``metrics.json``.

Usage::

    python benchmarks/bench_planning.py [--repeat N] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from ffsr_pin.planning import Objective, plan_motion, require_crocoddyl
from ffsr_pin.scenario.files import reader as config

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "plan_min_base_rotation.toml"
FLOOR_SECONDS = 30.0


def measure(repeat: int) -> dict[str, Any]:
    spec = config.load_spec(EXAMPLE)
    robot = config.robot_from_spec(spec["robot"], base_dir=EXAMPLE.parent)
    plan_spec = spec["plan"]
    require_crocoddyl()  # the probe (a subprocess, once per process): not part of a solve
    runs = []
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        plan = plan_motion(robot, plan_spec["goal_position"], plan_spec["duration"], frame=plan_spec["frame"],
                           q0=np.array(spec["initial"]["q"]), objective=Objective(**plan_spec["objective"]),
                           step=plan_spec["step"], max_iterations=plan_spec["max_iterations"])
        runs.append({"wall": time.perf_counter() - wall, "cpu": time.process_time() - cpu,
                     "solver_time": plan.solve_time, "iterations": plan.iterations, "converged": plan.converged})
    best = min(runs, key=lambda r: r["wall"])
    return {"example": str(EXAMPLE.name), "runs": runs, "best_wall": best["wall"],
            "best_cpu": min(r["cpu"] for r in runs), "iterations": best["iterations"],
            "floor": FLOOR_SECONDS, "within_floor": best["wall"] <= FLOOR_SECONDS,
            "machine": {"cpus": os.cpu_count(), "load_average": os.getloadavg(), "python": platform.python_version()}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3, help="solves (default 3); the best is reported")
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    args = parser.parse_args(argv)
    figures = measure(args.repeat)
    for i, run in enumerate(figures["runs"]):
        print(f"solve {i + 1}: {run['wall']:.2f} s wall, {run['cpu']:.2f} s CPU, {run['iterations']} iterations"
              f"{'' if run['converged'] else ' (NOT converged)'}")
    print(f"best {figures['best_wall']:.2f} s wall ({figures['best_cpu']:.2f} s CPU) against the floor "
          f"{FLOOR_SECONDS:g} s: {'met' if figures['within_floor'] else 'NOT met'}; load average "
          f"{figures['machine']['load_average'][0]:.1f} on {figures['machine']['cpus']} CPUs")
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0 if figures["within_floor"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
