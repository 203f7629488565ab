"""Sensitivity of the "robust" preset: fraction of points meeting all six targets, on two PLANTS.

A full grid over the learning rate, the width factor of psi(q) and the robust-gain rate
(3 x 3 x 3), plus one-at-a-time variations of lambda0, omega0, the grid points per joint, the
blend time and the lambda dead zone around the preset's values. Each point runs on the paper
scenario's true plant and on that plant with every link's mass and length x1.2 (nominal model
unchanged): two 10 s simulations; the run prints a Markdown table.

Usage: python benchmarks/robust_sensitivity.py [--out FILE.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
from acceptance import PAPER_RUN_LIMITS  # benchmarks/acceptance.py, beside this script

from ffsr_pin import metrics, scenarios
from ffsr_pin.exceptions import SimulationDiverged
from ffsr_pin.results import atomic_write_text

GRID = {"learning_rate": [1000.0, 2000.0, 4000.0], "width_factor": [1.0, 1.5, 3.0],
        "robust_gain_rate": [30.0, 60.0, 120.0]}
ONE_AT_A_TIME = {"lambda0": [15.0, 60.0], "omega0": [0.05, 0.2], "structure_points": [3, 7],
                 "blend_time": [1.0, 2.5], "lambda_dead_zone": [0.02, 0.1]}


def points() -> list[dict[str, Any]]:
    out = [dict(zip(GRID, values, strict=True)) for values in itertools.product(*GRID.values())]
    out += [{key: value} for key, values in ONE_AT_A_TIME.items() for value in values]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=None, help="also write the rows as JSON")
    args = parser.parse_args(argv)
    from controller_floors import scaled_plant  # this directory

    plants = {"paper": scenarios.paper_two_link()}
    heavy = scenarios.paper_two_link()
    x12, ones = np.full(2, 1.2), np.ones(2)
    heavy.robot = scaled_plant(heavy.robot, x12, x12 ** 3, ones, x12)  # moments ~ m l^2
    plants["x1.2"] = heavy
    references = {}
    for key, scenario in plants.items():
        pd = scenario.run("pd", progress=False)
        references[key] = (pd, metrics.desired_torque(scenario.robot, scenario.trajectory, pd["t"]))
    rows = []
    print("| overrides | plant | max e over [3, 10] s [mrad] | NN error | result |\n| --- | --- | --- | --- | --- |")
    for overrides in points():
        for key, scenario in plants.items():
            pd, desired = references[key]
            try:
                result = scenario.run(scenario.controller("robust", **overrides), record_f=True, progress=False)
                report = metrics.within_limits(metrics.relative_figures(result, desired, pd), PAPER_RUN_LIMITS)
                failed = [k for k, ok in report["pass"].items() if not ok]
                max_e = float(np.max(report["values"]["max_error"]))
                nn = float(np.max(report["values"]["model_error"]))
            except SimulationDiverged:
                failed, max_e, nn = ["diverged"], float("nan"), float("nan")
            rows.append({"overrides": overrides, "plant": key, "failed": failed, "max_error": max_e,
                         "model_error": nn})
            verdict = "all six" if not failed else ", ".join(failed)
            print(f"| {json.dumps(overrides)} | {key} | {max_e * 1e3:.2f} | {nn:.3f} | {verdict} |", flush=True)
    passed = sum(not r["failed"] for r in rows)
    print(f"\n{passed} of {len(rows)} points meet all six targets ({passed / len(rows):.0%})")
    if args.out is not None:
        atomic_write_text(args.out, json.dumps({"rows": rows, "passed": passed, "total": len(rows)}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
