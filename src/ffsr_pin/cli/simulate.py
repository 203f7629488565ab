"""``ffsr-pin simulate`` and ``ffsr-pin compare``: run a scenario file with one controller or several, write the
results, metrics, tables and figures."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..analysis import metrics
from ..analysis.tables import comparison_table, task_table, terminal_table
from ..control.registry import resolve_controller
from ..exceptions import ConfigurationError, EventError, FfsrPinError, SimulationDiverged, UsageError
from .common import (
    EXIT_OK,
    Command,
    Output,
    add_package_dir,
    notice_paths,
    output_folder,
    package_dir_option,
    progress_option,
    write_json,
)


def load_scenario(path: Path, args: argparse.Namespace) -> tuple[dict[str, Any], Any]:
    """The scenario file ``path``: its checked spec and the :class:`~ffsr_pin.scenario.presets.Scenario` it builds
    (its robot's meshes looked for in ``--package-dir`` first)."""
    from ..scenario.files import reader as config

    spec = config.load_spec(path)
    scenario = config.scenario_from_spec(spec, base_dir=path.resolve().parent, source=path,
                                         package_dirs=package_dir_option(args))
    return spec, scenario


def run_scenario(spec: dict[str, Any], scenario: Any, name: str | None, path: Path, out_dir: Path,
                 args: argparse.Namespace, out: Output) -> tuple[str, Any]:
    """Run ``scenario`` with the controller ``name`` (``None``: the file's); returns its label and the result. A run
    that stops (divergence, a refused event) writes what it computed to ``out_dir/<label>.partial.npz`` first."""
    from ..scenario.files import reader as config

    controller = config.controller_from_spec(spec, scenario, name, source=path)
    label = spec["controller"]["name"] if name is None else resolve_controller(name)  # module:Class -> its name
    out.notice(f"simulating {scenario.name} with {label!r}: {scenario.t_final:g} s at dt = {scenario.dt:g} s")
    try:
        result = scenario.run(controller, progress=progress_option(args), **config.run_options(spec))
    except (SimulationDiverged, EventError) as error:  # the run stopped: what was computed is kept
        if error.partial is not None:
            saved = error.partial.save(out_dir / f"{label}.partial.npz")
            out.notice(f"partial result up to t = {error.time:g} s written to {saved}")
        raise
    return label, result


def write_tables(directory: Path, title: str, summaries: dict[str, dict[str, Any]]) -> Path:
    """``DIR/comparison.md``: the long forms of the tables (every figure, per joint; task-space figures first for a
    task-space run), which the terminal shows in short (:func:`~ffsr_pin.analysis.tables.terminal_table`)."""
    from ..results import atomic_write_text

    parts = [f"# {title}", ""]
    if any("task" in s for s in summaries.values()):
        parts += ["## End effector and base", "", task_table(summaries), "", "## Joints", ""]
    parts += [comparison_table(summaries), ""]
    return atomic_write_text(directory / "comparison.md", "\n".join(parts))


def cmd_simulate(args: argparse.Namespace) -> int:
    """``ffsr-pin simulate``: result ``.npz``, ``metrics.json``, figures and optional playback."""
    out = Output(args.quiet)
    spec, scenario = load_scenario(args.scenario, args)
    output_folder(args.out)  # before the runs: a folder that cannot be written loses no run
    label, result = run_scenario(spec, scenario, args.controller, args.scenario, args.out, args, out)
    npz = result.save(args.out / f"{label}.npz")
    summary = metrics.summary(result)
    if "ee_position" in result:  # a task-space run: end-effector and base figures (task_space.metrics)
        from ..control.task_space.metrics import task_summary

        summary["task"] = task_summary(result)
    metrics_path = write_json(args.out / "metrics.json", {
        "scenario": scenario.name, "file": str(args.scenario), "controller": label,
        "metrics": summary, "meta": result.meta})
    out.result(f"wrote {npz}\nwrote {metrics_path}")
    if not args.no_figures:
        from ..analysis import plots

        if "ee_position" in result:  # a task-space run: the hand's error and the base's rotation first
            notice_paths(plots.task_space_figures(result, args.out, label=label), out)
        notice_paths(plots.paper_figures(result, args.out, label=label), out)
    if args.html:
        from .. import viz

        out.result(f"wrote {viz.export_html(result, args.out / 'playback.html', robot=scenario.robot)}")
    notice_paths([write_tables(args.out, scenario.name, {label: summary})], out)
    out.result(terminal_table({label: summary}))
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    """``ffsr-pin compare``: every listed controller on one scenario, a table and overlay plots."""
    out = Output(args.quiet)
    spec, scenario = load_scenario(args.scenario, args)
    names = [n.strip() for n in (args.controllers or spec["controller"]["name"]).split(",") if n.strip()]
    if not names:
        raise UsageError("--controllers: give at least one controller name")
    from ..scenario.files import reader as config

    for name in names:  # refuse an unknown name before running anything
        try:
            config.controller_from_spec(spec, scenario, name, source=args.scenario)
        except FfsrPinError as error:
            raise ConfigurationError(f"--controllers: {error}") from None
    output_folder(args.out)  # before the runs: a folder that cannot be written loses no run
    results: dict[str, Any] = {}
    summaries: dict[str, dict[str, Any]] = {}
    for name in names:
        label, result = run_scenario(spec, scenario, name, args.scenario, args.out, args, out)
        result.save(args.out / f"{label}.npz")
        results[label], summaries[label] = result, metrics.summary(result)
        if "ee_position" in result:
            from ..control.task_space.metrics import task_summary

            summaries[label]["task"] = task_summary(result)
    write_tables(args.out, scenario.name, summaries)
    write_json(args.out / "metrics.json", {"scenario": scenario.name, "file": str(args.scenario),
                                            "controllers": summaries})
    if not args.no_figures:
        from ..analysis import plots

        notice_paths(plots.comparison_figures(results, args.out), out)
        if all("ee_position" in r for r in results.values()):
            notice_paths([plots.plot_base_attitude(results, args.out / "compare_base_attitude.png")], out)
    out.result(terminal_table(summaries))
    out.notice(f"wrote {len(results)} results, comparison.md (every figure per joint) and metrics.json to {args.out}")
    return EXIT_OK


def add_simulate(sub: Any, common: argparse.ArgumentParser, func: Command) -> None:
    """The ``simulate`` subcommand's arguments, run by ``func``."""
    p = sub.add_parser("simulate", parents=[common], help="run a scenario file",
                       description="Run SCENARIO.toml; write DIR/<controller>.npz, DIR/metrics.json, figures "
                                   "and, with --html, DIR/playback.html.")
    p.add_argument("scenario", type=Path, help="a scenario file (TOML)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--controller", metavar="NAME",
                   help="override the file's controller.name: a preset (ffsr-pin controllers), module:Class or "
                        "path/to/file.py:Class")
    p.add_argument("--html", action="store_true", help="also write a self-contained HTML playback")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    add_package_dir(p)
    p.set_defaults(func=func)


def add_compare(sub: Any, common: argparse.ArgumentParser, func: Command) -> None:
    """The ``compare`` subcommand's arguments, run by ``func``."""
    p = sub.add_parser("compare", parents=[common], help="one scenario, several controllers",
                       description="Run SCENARIO.toml with each controller; write DIR/<name>.npz, "
                                   "DIR/comparison.md, DIR/metrics.json and overlay plots; print the table.")
    p.add_argument("scenario", type=Path, help="a scenario file (TOML)")
    p.add_argument("--controllers", metavar="A,B,...",
                   help="comma-separated presets (ffsr-pin controllers), module:Class or path/to/file.py:Class "
                        "(default: the file's controller)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    add_package_dir(p)
    p.set_defaults(func=func)
