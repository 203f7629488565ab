"""The paper's two-link free-floating space robot (Zhang, Fang and Ye, Section 5).

Runs the paper scenario (10 s at 1 kHz, true plant, the paper's disturbance) in
closed loop on the full free-floating plant with five controllers:

  paper            the adaptive RBF-network robust law read literally, paper's gains
  robust           the recommended design (nominal feedforward + network + safeguards)
  nn_nominal       the paper's law plus the nominal feedforward
  pd               PD alone, same Kp, Kd
  computed_torque  computed torque on the nominal model (the paper's estimates)

and writes into --out DIR: <name>.npz for each (every simulation array, plus the
true f, f_hat and lambda_hat where the controller has them); PNG figures
equivalent to the paper's Figures 1-5 (f and f_hat; tracking of joints 1 and 2;
torques of joints 1 and 2) plus tracking errors and base motion, one set per
controller (<name>_fig1_model.png, ...); metrics.json (the comparison table and
the six targets for "robust"); playback.html (HTML playback of "robust", if
ffsr_pin.viz provides it). It prints the comparison table.

Headless (matplotlib Agg backend); about 20-30 s on one core.

Usage: python examples/two_link.py --out DIR [--no-html] [--quiet]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from ffsr_pin import metrics, plots, scenarios
from ffsr_pin.results import SimulationResult, atomic_write_text

CONTROLLERS = ["paper", "robust", "nn_nominal", "pd", "computed_torque"]


def table_rows(table: dict[str, dict[str, Any]]) -> list[str]:
    """The printed comparison table (per-joint values as j1/j2)."""

    def pair(values: Any, fmt: str) -> str:
        if values is None:
            return "-"
        return "/".join(format(v, fmt) for v in values)

    header = (f"{'controller':>16} | {'RMS e [mrad]':>13} | {'max e [mrad]':>13} | {'IAE [rad s]':>13} | "
              f"{'max tau [N m]':>13} | {'int tau^2':>9} | {'TV tau [N m]':>13} | {'NN err':>11} | "
              f"{'lambda':>7} | {'mom. drift':>9}")
    rows = [header, "-" * len(header)]
    for name, m in table.items():
        lam = m["final_lambda_hat"]
        rows.append(
            f"{name:>16} | {pair(np.multiply(m['rms_error'], 1e3), '6.2f'):>13} | "
            f"{pair(np.multiply(m['max_error'], 1e3), '6.2f'):>13} | {pair(m['iae'], '6.3f'):>13} | "
            f"{pair(m['max_torque'], '6.1f'):>13} | {m['torque_energy']:9.3g} | "
            f"{pair(m['torque_variation'], '6.0f'):>13} | {pair(m['model_error'], '5.3f'):>11} | "
            f"{'-' if lam is None else format(lam, '7.2f'):>7} | {m['momentum_drift']:9.1e}")
    return rows


def export_playback(result: SimulationResult, path: Path, robot: Any, quiet: bool) -> None:
    """Self-contained HTML playback (ffsr_pin.viz)."""
    from ffsr_pin import viz

    viz.export_html(result, path, robot=robot)
    if not quiet:
        print(f"wrote {path}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--html", action=argparse.BooleanOptionalAction, default=True,
                        help="write playback.html for 'robust' (default: on)")
    parser.add_argument("--quiet", action="store_true", help="print only the comparison table")
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    scenario = scenarios.paper_two_link()
    results: dict[str, SimulationResult] = {}
    table: dict[str, dict[str, Any]] = {}
    for name in CONTROLLERS:
        controller = scenario.controller(name)
        record_f = hasattr(controller, "Lambda")
        result = scenario.run(controller, record_f=record_f, progress=False)
        result.save(out / f"{name}.npz")
        plots.paper_figures(result, out, prefix=f"{name}_", label=name)
        results[name] = result
        table[name] = metrics.summary(result)
        if not args.quiet:
            print(f"ran {name:>16} in {result.meta['wall_time']:.1f} s")

    desired = metrics.desired_torque(scenario.robot, scenario.trajectory, results["robust"]["t"])
    robust_targets = metrics.targets(results["robust"], desired, results["pd"])
    report = {"controllers": table, "targets_robust": robust_targets,
              "desired_torque_peak": np.abs(desired).max(axis=0).tolist()}
    atomic_write_text(out / "metrics.json", json.dumps(report, indent=2))
    print("\n".join(table_rows(table)))
    tracking, learning = (table["robust"]["windows"][k] for k in ("tracking", "learning"))  # metrics' windows
    print(f"errors over [{tracking[0]:g}, {tracking[1]:g}] s; NN err = relative RMS of f_hat vs f over "
          f"[{learning[0]:g}, {learning[1]:g}] s; TV over [{tracking[0]:g}, {tracking[1]:g}] s")
    verdict = ", ".join(f"{k} {'ok' if v else 'FAIL'}" for k, v in robust_targets["pass"].items())
    print(f"robust targets: {verdict}")
    if args.html:
        export_playback(results["robust"], out / "playback.html", scenario.robot, args.quiet)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
