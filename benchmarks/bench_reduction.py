"""Cost of the momentum-reduced dynamics M* and (M*, C*) against the bare Pinocchio calls they need.

For the paper's two-link robot and a 7-DOF Panda on a base, at a random
configuration: microseconds per call of

* the public ``SpaceRobot.generalized_inertia`` (M*, input checks included)
  against ``pin.crba`` alone,
* the public ``SpaceRobot.generalized_inertia_and_coriolis`` (M*, C*) against
  ``pin.crba`` + ``pin.computeCoriolisMatrix`` (the bare Pinocchio calls the
  reduction needs, called from Python),
* the same two through the pure-Python path (``ffsr_pin.dynamics.reduction``), which
  the public methods use when the compiled kernel is unavailable.

All calls are interleaved round-robin in one process and the best of many
repeats is kept, so a loaded machine slows every variant alike; the ratios are
the figures to read (target <= 3, goal 2).

Usage::

    python benchmarks/bench_reduction.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import timeit
from typing import Any

import numpy as np
import pinocchio as pin

import ffsr_pin
from ffsr_pin import SpaceRobot, reduction


def measure(robot: SpaceRobot, repeats: int, number: int, seed: int = 0) -> dict[str, float]:
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(seed)
    q_m, dq = robot.random_state(rng)
    q = robot.full_configuration(q_m)
    v = np.concatenate([robot.base_twist(q_m, dq), dq])
    if robot.kernel is None:
        raise SystemExit("bench_reduction: the compiled kernel is unavailable (see the KernelUnavailableWarning)")
    calls = {
        "crba": lambda: pin.crba(model, data, q),
        "crba+coriolis": lambda: (pin.crba(model, data, q), pin.computeCoriolisMatrix(model, data, q, v)),
        "M*": lambda: robot.generalized_inertia(q_m),
        "M*+C*": lambda: robot.generalized_inertia_and_coriolis(q_m, dq),
        "python M*": lambda: reduction.generalized_inertia(model, data, q),
        "python M*+C*": lambda: reduction.generalized_inertia_and_coriolis(model, data, q, dq),
    }
    best = {name: np.inf for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            best[name] = min(best[name], timeit.timeit(call, number=number) / number)
    us = {name: 1e6 * t for name, t in best.items()}
    return {
        **{f"{name}_us": value for name, value in us.items()},
        "ratio_M": us["M*"] / us["crba"],
        "ratio_MC": us["M*+C*"] / us["crba+coriolis"],
        "ratio_python_M": us["python M*"] / us["crba"],
        "ratio_python_MC": us["python M*+C*"] / us["crba+coriolis"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="few repeats (smoke test)")
    parser.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    args = parser.parse_args(argv)
    repeats, number = (5, 200) if args.quick else (40, 2000)

    robots = {"two_link": SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF),
              "panda (7-DOF)": SpaceRobot.from_example_robot("panda")}
    load = list(os.getloadavg()) if hasattr(os, "getloadavg") else []
    print(f"{os.cpu_count()} cores, load average {load}; python {platform.python_version()}, "
          f"pinocchio {pin.__version__}, numpy {np.__version__}; best of {repeats} x {number} calls, interleaved")
    results: dict[str, Any] = {}
    header = (f"{'robot':<15}{'n':>3}{'crba':>8}{'M*':>8}{'ratio':>7}{'crba+C':>9}{'M*+C*':>8}{'ratio':>7}"
              f"   | pure Python: {'M*':>6}{'ratio':>7}{'M*+C*':>8}{'ratio':>7}   [us per call]")
    print(header)
    for name, robot in robots.items():
        r = measure(robot, repeats, number)
        results[name] = {"n": robot.n, **r}
        print(f"{name:<15}{robot.n:>3}{r['crba_us']:>8.2f}{r['M*_us']:>8.2f}{r['ratio_M']:>7.2f}"
              f"{r['crba+coriolis_us']:>9.2f}{r['M*+C*_us']:>8.2f}{r['ratio_MC']:>7.2f}"
              f"   |              {r['python M*_us']:>6.2f}{r['ratio_python_M']:>7.2f}"
              f"{r['python M*+C*_us']:>8.2f}{r['ratio_python_MC']:>7.2f}")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"load_average": load, "quick": args.quick, "results": results}, handle, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
