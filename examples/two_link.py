"""The paper's two-link free-floating space robot (Zhang, Fang and Ye, Section 5).

Runs the paper scenario (10 s at 1 kHz, true plant, the paper's disturbance) in
closed loop on the full free-floating plant with six controllers:

  paper            the adaptive RBF-network robust law read literally, paper's gains
  robust           the recommended design (nominal feedforward + a network structured like the
                   dynamics on the actual state + a bounded robust term + a transient shaper)
  model_free       the same without any model (a stated inertia bound only)
  nn_nominal       the paper's law plus the nominal feedforward
  pd               PD alone, same Kp, Kd
  computed_torque  computed torque on the nominal model (the paper's estimates)

and writes into --out DIR: <name>.npz for each (every simulation array, plus the
true f, f_hat and lambda_hat where the controller has them); PNG figures
equivalent to the paper's Figures 1-5 (f and f_hat; tracking of joints 1 and 2;
torques of joints 1 and 2) plus tracking errors and base motion, one set per
controller (<name>_fig1_model.png, ...); compare_errors.png and
compare_torques.png (all controllers overlaid, one panel per joint); metrics.json (the comparison table with the
learning ratio of the model-assisted laws, and the six targets for "robust" and "model_free");
playback.html (HTML playback of "robust", if
ffsr_pin.viz provides it); comparison.md, the comparison table (every figure per joint). It prints
the table's short form (ffsr_pin.analysis.tables.terminal_table, as `ffsr-pin compare` does).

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
from ffsr_pin.analysis.tables import comparison_table, terminal_table
from ffsr_pin.results import SimulationResult, atomic_write_text

CONTROLLERS = ["paper", "robust", "model_free", "nn_nominal", "pd", "computed_torque"]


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
    robust_figures = metrics.relative_figures(results["robust"], desired, results["pd"])
    model_free_figures = metrics.relative_figures(results["model_free"], desired, results["pd"])
    report = {"controllers": table, "figures_robust": robust_figures, "figures_model_free": model_free_figures,
              "desired_torque_peak": np.abs(desired).max(axis=0).tolist()}
    atomic_write_text(out / "metrics.json", json.dumps(report, indent=2))
    plots.comparison_figures(results, out)  # every controller overlaid: compare_errors.png, compare_torques.png
    # the tables of `ffsr-pin compare`: the long form (every figure per joint) in a file, the short one printed
    atomic_write_text(out / "comparison.md", f"# {scenario.name}\n\n{comparison_table(table)}\n")
    print(terminal_table(table))
    for name, figures in (("robust", robust_figures), ("model_free", model_free_figures)):
        shown = ", ".join(f"{k} {np.max(v):.3g}" for k, v in figures.items() if v is not None)
        print(f"{name}, relative to the reference's torque and to PD (worst joint): {shown}")
    if args.html:
        export_playback(results["robust"], out / "playback.html", scenario.robot, args.quiet)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
