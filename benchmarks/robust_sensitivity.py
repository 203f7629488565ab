"""Sensitivity of the "robust" preset on the paper scenario: fraction of points meeting all six targets.

A full grid over the learning gain eta, the width factor and the adaptation gate
(3 x 3 x 3), plus one-at-a-time variations of lambda0, omega0, the node count, the
adaptation error bound and the lambda dead zone around the preset's values. Each
point is one 10 s simulation (about 2.5 s); the run prints a Markdown table.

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

GRID = {"eta": [300.0, 1000.0, 3000.0], "width_factor": [1.0, 2.0, 4.0], "adaptation_gate": [0.1, 0.2, 0.5]}
ONE_AT_A_TIME = {"lambda0": [15.0, 60.0], "omega0": [0.05, 0.2], "nodes": [64, 256],
                 "adaptation_error_bound": [0.02, 0.1], "lambda_dead_zone": [0.02, 0.1]}


def points() -> list[dict[str, Any]]:
    out = [dict(zip(GRID, values, strict=True)) for values in itertools.product(*GRID.values())]
    out += [{key: value} for key, values in ONE_AT_A_TIME.items() for value in values]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=None, help="also write the rows as JSON")
    args = parser.parse_args(argv)
    scenario = scenarios.paper_two_link()
    pd = scenario.run("pd", progress=False)
    desired = metrics.desired_torque(scenario.robot, scenario.trajectory, pd["t"])
    rows = []
    print("| overrides | max e over [3, 10] s [mrad] | NN error | result |\n| --- | --- | --- | --- |")
    for overrides in points():
        try:
            result = scenario.run(scenario.controller("robust", **overrides), record_f=True, progress=False)
            report = metrics.within_limits(metrics.relative_figures(result, desired, pd), PAPER_RUN_LIMITS)
            failed = [k for k, ok in report["pass"].items() if not ok]
            max_e = float(np.max(report["values"]["max_error"]))
            nn = float(np.max(report["values"]["model_error"]))
        except SimulationDiverged:
            failed, max_e, nn = ["diverged"], float("nan"), float("nan")
        rows.append({"overrides": overrides, "failed": failed, "max_error": max_e, "model_error": nn})
        verdict = "all six" if not failed else ", ".join(failed)
        print(f"| {json.dumps(overrides)} | {max_e * 1e3:.2f} | {nn:.3f} | {verdict} |", flush=True)
    passed = sum(not r["failed"] for r in rows)
    print(f"\n{passed} of {len(rows)} points meet all six targets ({passed / len(rows):.0%})")
    if args.out is not None:
        atomic_write_text(args.out, json.dumps({"rows": rows, "passed": passed, "total": len(rows)}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
