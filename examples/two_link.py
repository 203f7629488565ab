"""The paper's two-link free-floating space robot (Zhang, Fang and Ye, Section 5).

Runs the paper scenario in closed loop on the full free-floating plant with
each controller and writes the results into --out DIR.

Usage: python examples/two_link.py --out DIR
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ffsr_pin import metrics, scenarios
from ffsr_pin.results import atomic_write_text

CONTROLLERS = ["pd", "computed_torque"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    args = parser.parse_args(argv)
    scenario = scenarios.paper_two_link()
    robot = scenario.robot
    q, dq = np.array([0.3, -0.5]), np.array([0.4, 1.0])
    M, C = robot.generalized_inertia_and_coriolis(q, dq)
    print(f"M*(q) =\n{M}\nC*(q, dq) =\n{C}")
    table = {}
    for name in CONTROLLERS:
        result = scenario.run(name)
        result.save(args.out / f"{name}.npz")
        table[name] = metrics.summary(result)
        print(f"{name:>16}: RMS e over [3, 10] s = {np.round(table[name]['rms_error'], 4)} rad")
    atomic_write_text(args.out / "metrics.json", json.dumps(table, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
