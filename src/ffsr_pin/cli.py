"""ffsr-pin: dynamics and control of free-floating space robots, on Pinocchio.

Commands:
  check        certify a URDF (or an example-robot-data arm on a base): structure,
               masses, inertias, and the momentum-reduction identities at random states
  simulate     run a scenario file, write the result .npz, metrics, figures, playback
  compare      run one scenario with several controllers, print the side-by-side table
  plan         solve a scenario's [plan] with Crocoddyl, replay it on the full plant, compare (the plan extra)
  view         play a result in meshcat, or export it as one self-contained HTML file
  campaign     Monte-Carlo robustness campaigns on Dask (the campaign extra)
  controllers  the controller presets and their parameters (yours: path/to/file.py:Class)
  export       a result as MATLAB .mat or CSV

Exit codes: 0 success; 1 a check failed; 2 an error (bad input, a diverged
simulation, a missing feature), printed as one line ``ffsr-pin: error: ...``
(use --debug for the traceback); 141 the reader of stdout went away (e.g.
``ffsr-pin check ... --json | head``), as a shell reports SIGPIPE.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from .analysis import metrics
from .analysis.tables import comparison_table, task_table, terminal_table
from .control.registry import resolve_controller
from .exceptions import (
    ConfigurationError,
    EventError,
    FeatureUnavailable,
    FfsrPinError,
    FileAccessError,
    InvalidRobotError,
    SimulationDiverged,
    UsageError,
)
from .model.description import existing_dirs, missing_meshes, package_search_dirs, read_urdf_text, visual_meshes
from .model.robot import DEFAULT_BASE_INERTIA, DEFAULT_BASE_MASS
from .results import json_default

PROG = "ffsr-pin"
EXIT_OK, EXIT_CHECK_FAILED, EXIT_ERROR = 0, 1, 2
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports; 1 would read as "a check failed"


# ---------------------------------------------------------------------------- output helpers
class _Output:
    """Where messages go: results to stdout, notices to stderr (silenced by --quiet)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet

    def result(self, text: str) -> None:
        print(text, flush=True)

    def notice(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)


@contextlib.contextmanager
def _warnings_as_notices(quiet: bool) -> Iterator[None]:
    """Show the warnings raised while a command runs as one-line notices ``ffsr-pin: note: ...`` on stderr (none
    with ``--quiet``), each once, in the scenario file's terms when the warning carries them
    (:class:`~ffsr_pin.exceptions.FfsrPinWarning`'s ``file_message``), without Python's source line."""
    shown: set[str] = set()

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int, file: Any = None,
             line: str | None = None) -> None:
        text = getattr(message, "file_message", None) or str(message)
        text = " ".join(text.split()).removeprefix("ffsr_pin: ")
        if not issubclass(category, UserWarning) or category is UserWarning:
            text = f"{category.__name__}: {text}"  # another library's warning: say what kind
        if not quiet and text not in shown:
            shown.add(text)
            print(f"{PROG}: note: {text}", file=sys.stderr, flush=True)

    with warnings.catch_warnings():  # the filters stay as they are (e.g. DeprecationWarning ignored); only the display
        warnings.showwarning = show
        yield


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def _write_json(path: Path, payload: Any) -> Path:
    from .results import atomic_write_text

    return atomic_write_text(path, json.dumps(payload, indent=2, default=json_default) + "\n")


def _progress(args: argparse.Namespace) -> bool | None:
    return False if args.quiet else None  # None: a bar on a terminal for long runs


# ---------------------------------------------------------------------------- check
def _format_number(value: float | None) -> str:
    return "-" if value is None else f"{value:.2e}"


def format_report(report: Any) -> str:
    """Human-readable text of a :class:`~ffsr_pin.model.check.CheckReport`."""
    lines = [f"robot   {report.robot}  ({report.source})"]
    if report.joints:
        lines.append(f"DOF     n = {report.n} (configuration {report.nq_joints}), {len(report.bodies)} moving bodies")
        lines.append(f"mass    total {report.total_mass:.6g} kg, base {report.base_mass:.6g} kg, "
                     f"arm {report.arm_mass:.6g} kg, base/arm ratio {report.mass_ratio:.4g}")
        lines.append("joints")
        width = max(len(j.name) for j in report.joints)
        for j in report.joints:
            lines.append(f"  {j.name:<{width}}  {j.type.removeprefix('JointModel'):<12} nq={j.nq} nv={j.nv}")
        lines.append("bodies  (mass [kg], principal moments about the centre of mass [kg m^2])")
        width = max(len(b.name) for b in report.bodies)
        for b in report.bodies:
            moments = ", ".join(f"{m:.4g}" for m in b.principal_moments)
            flag = "ok" if b.valid else "INVALID"
            lines.append(f"  {b.name:<{width}}  {b.mass:>10.5g}  [{moments}]  {flag}")
    lines.append(f"checks  ({report.states} random states, seed {report.seed}, frame {report.frame!r}, "
                 f"{report.dynamics_path or 'not run'})")
    width = max(len(c.name) for c in report.checks)
    for c in report.checks:
        figure = "" if c.residual is None else f"  {_format_number(c.residual)} <= {c.tolerance:g}"
        lines.append(f"  {c.status.upper():<4}  {c.name:<{width}}  {c.description}{figure}")
        if c.detail and (c.status != "pass" or c.residual is not None):
            lines.append(f"        {'':<{width}}  {c.detail}")
    lines += [f"note    {note}" for note in getattr(report, "notes", [])]
    if report.passed:
        lines.append(f"all {len(report.checks)} checks passed")
    else:
        failed = [c.name for c in report.failed]
        lines.append(f"FAILED: {', '.join(failed)}")
    return "\n".join(lines)


def _package_dirs(args: argparse.Namespace) -> list[str]:
    """The ``--package-dir`` folders, absolute and checked to exist."""
    try:
        return existing_dirs(getattr(args, "package_dir", None) or ())
    except ConfigurationError as error:
        raise ConfigurationError(f"--package-dir: {error}") from None


def _add_package_dir(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                        help="a folder where package:// meshes are looked for (repeatable; searched before the "
                             "URDF's folder, its parent and example-robot-data's share folder)")


class _MeshReport:
    """The visual meshes of a URDF-based robot: the folders searched and the meshes none of them resolves."""

    def __init__(self, urdf: str, package_dirs: list[str]) -> None:
        text = read_urdf_text(urdf)
        self.package_dirs = package_dirs
        self.count = len(visual_meshes(text))
        self.missing = missing_meshes(text, package_dirs)

    def line(self) -> str:
        found = "all found" if not self.missing else f"{len(self.missing)} NOT FOUND"
        return f"meshes  {self.count} visual meshes, {found}"

    def warning(self) -> str:
        return (f"{PROG}: warning: {len(self.missing)} of {self.count} visual meshes not found "
                f"(searched {', '.join(self.package_dirs) or 'no folder'}; add --package-dir DIR): "
                f"{', '.join(self.missing)}")


def _check_target(args: argparse.Namespace) -> tuple[Any, _MeshReport | None]:
    """The check report, and the mesh report of a URDF-based robot (``None`` for an example-robot-data arm)."""
    from .model import check
    from .model.robot import SpaceRobot
    from .scenario.files import reader as config

    options = {"frame": args.frame, "seed": args.seed, "states": args.states}
    extra = _package_dirs(args)
    if args.example_robot is not None:
        if args.robot is not None:
            raise UsageError("give either ROBOT.urdf or --example-robot, not both")
        robot = SpaceRobot.from_example_robot(args.example_robot, base_mass=args.base_mass,
                                              base_inertia=args.base_inertia)
        return check.check_robot(robot, **options), None
    if args.robot is None:
        raise UsageError("give a URDF file (or a shipped name, or a scenario .toml) or --example-robot NAME")
    target = args.robot
    path = Path(target)
    if path.suffix == ".toml":
        spec = config.load_spec(path)
        try:
            robot = config.robot_from_spec(spec["robot"], base_dir=path.resolve().parent, package_dirs=extra)
        except InvalidRobotError as error:
            raise InvalidRobotError(f"{path}: robot: {error}") from None
        except FfsrPinError as error:
            raise ConfigurationError(f"{path}: robot: {error}") from None
        mesh_report = (_MeshReport(robot.source, robot.package_dirs)
                       if robot.source is not None and os.path.isfile(robot.source) else None)
        return check.check_robot(robot, **options), mesh_report
    if not path.exists() and target in config.SHIPPED_URDFS:
        target = config.SHIPPED_URDFS[target]
    report = check.check_urdf(target, **options)  # raises for a missing file
    return report, _MeshReport(target, package_search_dirs(target, extra))


def cmd_check(args: argparse.Namespace) -> int:
    """``ffsr-pin check``: exit 0 when every check passes, 1 otherwise; a warning lists the missing meshes."""
    out = _Output(args.quiet)
    report, mesh_report = _check_target(args)
    if args.json:
        payload = report.to_dict()
        if mesh_report is not None:
            payload["package_dirs"], payload["missing_meshes"] = mesh_report.package_dirs, mesh_report.missing
        out.result(json.dumps(payload, indent=2, default=json_default))
    else:
        text = format_report(report)
        if mesh_report is not None and mesh_report.count > 0:
            text += "\n" + mesh_report.line()
        out.result(text)
    if mesh_report is not None and mesh_report.missing:
        print(mesh_report.warning(), file=sys.stderr)
    if not report.passed:
        print(f"{PROG}: check failed: {', '.join(c.name for c in report.failed) or 'skipped checks'}",
              file=sys.stderr)
        return EXIT_CHECK_FAILED
    return EXIT_OK


# ---------------------------------------------------------------------------- simulate / compare
def _load(path: Path, args: argparse.Namespace) -> tuple[dict[str, Any], Any]:
    from .scenario.files import reader as config

    spec = config.load_spec(path)
    scenario = config.scenario_from_spec(spec, base_dir=path.resolve().parent, source=path,
                                         package_dirs=_package_dirs(args))
    return spec, scenario


def _run(spec: dict[str, Any], scenario: Any, name: str | None, path: Path, out_dir: Path,
         args: argparse.Namespace, out: _Output) -> tuple[str, Any]:
    from .scenario.files import reader as config

    controller = config.controller_from_spec(spec, scenario, name, source=path)
    label = spec["controller"]["name"] if name is None else resolve_controller(name)  # module:Class -> its name
    out.notice(f"simulating {scenario.name} with {label!r}: {scenario.t_final:g} s at dt = {scenario.dt:g} s")
    try:
        result = scenario.run(controller, progress=_progress(args), **config.run_options(spec))
    except (SimulationDiverged, EventError) as error:  # the run stopped: what was computed is kept
        if error.partial is not None:
            saved = error.partial.save(out_dir / f"{label}.partial.npz")
            out.notice(f"partial result up to t = {error.time:g} s written to {saved}")
        raise
    return label, result


def _output_folder(folder: Path) -> Path:
    """Make ``folder`` and make sure files can be written in it, BEFORE anything is computed for it.

    Raises:
        FileAccessError: naming the folder (a file of that name, a file in its path, no permission...).
    """
    import tempfile

    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:  # named by the part of the path that is in the way
        raise FileAccessError.from_os_error(error, error.filename or folder) from None
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:  # the folder refuses files (its temporary file is not worth naming)
        raise FileAccessError.from_os_error(error, folder) from None
    return folder


def _write_tables(directory: Path, title: str, summaries: dict[str, dict[str, Any]]) -> Path:
    """``DIR/comparison.md``: the long forms of the tables (every figure, per joint; task-space figures first for a
    task-space run), which the terminal shows in short (:func:`~ffsr_pin.analysis.tables.terminal_table`)."""
    from .results import atomic_write_text

    parts = [f"# {title}", ""]
    if any("task" in s for s in summaries.values()):
        parts += ["## End effector and base", "", task_table(summaries), "", "## Joints", ""]
    parts += [comparison_table(summaries), ""]
    return atomic_write_text(directory / "comparison.md", "\n".join(parts))


def _notice_paths(paths: list[Path], out: _Output) -> None:
    for path in paths:
        out.notice(f"wrote {path}")


def cmd_simulate(args: argparse.Namespace) -> int:
    """``ffsr-pin simulate``: result ``.npz``, ``metrics.json``, figures and optional playback."""
    out = _Output(args.quiet)
    spec, scenario = _load(args.scenario, args)
    _output_folder(args.out)  # before the runs: a folder that cannot be written loses no run
    label, result = _run(spec, scenario, args.controller, args.scenario, args.out, args, out)
    npz = result.save(args.out / f"{label}.npz")
    summary = metrics.summary(result)
    if "ee_position" in result:  # a task-space run: end-effector and base figures (task_space.metrics)
        from .control.task_space.metrics import task_summary

        summary["task"] = task_summary(result)
    metrics_path = _write_json(args.out / "metrics.json", {
        "scenario": scenario.name, "file": str(args.scenario), "controller": label,
        "metrics": summary, "meta": result.meta})
    out.result(f"wrote {npz}\nwrote {metrics_path}")
    if not args.no_figures:
        from .analysis import plots

        if "ee_position" in result:  # a task-space run: the hand's error and the base's rotation first
            _notice_paths(plots.task_space_figures(result, args.out, label=label), out)
        _notice_paths(plots.paper_figures(result, args.out, label=label), out)
    if args.html:
        from . import viz

        out.result(f"wrote {viz.export_html(result, args.out / 'playback.html', robot=scenario.robot)}")
    _notice_paths([_write_tables(args.out, scenario.name, {label: summary})], out)
    out.result(terminal_table({label: summary}))
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    """``ffsr-pin compare``: every listed controller on one scenario, a table and overlay plots."""
    out = _Output(args.quiet)
    spec, scenario = _load(args.scenario, args)
    names = [n.strip() for n in (args.controllers or spec["controller"]["name"]).split(",") if n.strip()]
    if not names:
        raise UsageError("--controllers: give at least one controller name")
    from .scenario.files import reader as config

    for name in names:  # refuse an unknown name before running anything
        try:
            config.controller_from_spec(spec, scenario, name, source=args.scenario)
        except FfsrPinError as error:
            raise ConfigurationError(f"--controllers: {error}") from None
    _output_folder(args.out)  # before the runs: a folder that cannot be written loses no run
    results: dict[str, Any] = {}
    summaries: dict[str, dict[str, Any]] = {}
    for name in names:
        label, result = _run(spec, scenario, name, args.scenario, args.out, args, out)
        result.save(args.out / f"{label}.npz")
        results[label], summaries[label] = result, metrics.summary(result)
        if "ee_position" in result:
            from .control.task_space.metrics import task_summary

            summaries[label]["task"] = task_summary(result)
    _write_tables(args.out, scenario.name, summaries)
    _write_json(args.out / "metrics.json", {"scenario": scenario.name, "file": str(args.scenario),
                                             "controllers": summaries})
    if not args.no_figures:
        from .analysis import plots

        _notice_paths(plots.comparison_figures(results, args.out), out)
        if all("ee_position" in r for r in results.values()):
            _notice_paths([plots.plot_base_attitude(results, args.out / "compare_base_attitude.png")], out)
    out.result(terminal_table(summaries))
    out.notice(f"wrote {len(results)} results, comparison.md (every figure per joint) and metrics.json to {args.out}")
    return EXIT_OK


# ---------------------------------------------------------------------------- plan
def _format_plan(plan: Any, merit: dict[str, Any]) -> str:
    """The plan command's table: the solver's figures, then the replay's against the baselines."""
    state = "converged" if plan.converged else "NOT converged"
    lines = [f"plan     {plan.iterations} Box-FDDP iterations ({state}), {plan.solve_time:.2f} s, "
             f"{len(plan.t)} knots every {plan.step:g} s over {plan.duration:g} s ({plan.integrator})",
             f"goal     replayed {merit['goal_error']:.3e} m from the goal at T (planned {plan.goal_error:.3e} m)",
             f"base     largest rotation replayed {merit['base_rotation_max']:.3e} rad "
             f"(planned {merit['base_rotation_planned']:.3e} rad)"]
    for name in ("quintic", "reaction_null_space"):
        if f"{name}_base_rotation_max" in merit:
            lines.append(f"         {name}: {merit[f'{name}_base_rotation_max']:.3e} rad "
                         f"(ratio plan / {name} {merit[f'rotation_ratio_{name}']:.3g}"
                         + (f", goal error {merit[f'{name}_goal_error']:.3e} m" if f"{name}_goal_error" in merit
                            else "") + ")")
    lines.append(f"torque   largest |tau| / limit {merit['torque_ratio_max']:.3g} "
                 f"({'within' if merit['within_torque_limits'] else 'BEYOND'} the limits)")
    drift = "n/a (external wrenches)" if merit["momentum_drift"] is None else f"{merit['momentum_drift']:.2e}"
    lines.append(f"momentum drift {drift} (plant); plan vs replay: attitude "
                 f"{merit['plan_vs_replay_attitude']:.2e} rad, frame {merit['plan_vs_replay_frame']:.2e} m")
    grab = merit.get("capture")
    if grab is not None:
        impulse = ", ".join(f"{x:.4g}" for x in grab["grasp_impulse"])
        lines += [f"capture  at t = {grab['time']:g} s: relative velocity {grab['relative_velocity']:.3e} m/s "
                  f"({100 * grab['relative_velocity_ratio']:.3g} % of the target's {grab['target_velocity']:.3e} m/s), "
                  f"contact distance {grab['contact_distance']:.2e} m",
                  f"         impulse on the hand [{impulse}] [N s, N m s] (LOCAL), energy lost "
                  f"{grab['energy_lost']:.3e} J",
                  f"         momentum robot + target: relative change at the capture {grab['momentum_error']:.2e}, "
                  f"largest change over the run {grab['momentum_drift_run']:.2e}"]
    return "\n".join(lines)


def cmd_plan(args: argparse.Namespace) -> int:
    """``ffsr-pin plan``: solve ``[plan]``, replay it on the plant, run the baselines; write ``plan.npz``,
    ``metrics.json``, figures and ``playback.html``. A plan that did not converge is reported (stderr, metrics)."""
    from . import planning
    from .scenario.files import reader as config

    out = _Output(args.quiet)
    if config.load_spec(args.scenario).get("plan") is None:  # before solving anything
        raise ConfigurationError(f"{args.scenario}: no [plan] table (ffsr-pin plan solves a scenario's [plan]; "
                                 "see docs/planning.md)")
    out.notice(f"planning {args.scenario} with Crocoddyl (Box-FDDP, RK4)")
    spec, scenario = _load(args.scenario, args)  # solves the plan: the scenario's trajectory is the plan's
    plan = scenario.trajectory.plan
    out.notice(f"solved: {plan.iterations} iterations, {plan.solve_time:.2f} s"
               + ("" if plan.converged else " (NOT converged: the replay below shows what it is worth)"))
    args.out.mkdir(parents=True, exist_ok=True)
    label, result = _run(spec, scenario, None, args.scenario, args.out, args, out)
    name = spec["controller"]["name"]
    feedforward = name in planning.FEEDFORWARD_CONTROLLERS
    planning.with_plan(plan, result, feedforward=feedforward)
    options = config.run_options(spec)
    baselines: dict[str, Any] = {}
    if "quintic" in spec["plan"]["compare"]:
        out.notice("running the joint-space quintic to the same final configuration")
        baselines["quintic"] = planning.joint_space_baseline(
            plan, scenario.controller(name, **spec["controller"]["options"]), feedforward=feedforward,
            dt=scenario.dt, t_final=scenario.t_final, **options)
    if "reaction_null_space" in spec["plan"]["compare"]:
        out.notice("running reaction-null-space motion to the same goal")
        baselines["reaction_null_space"] = planning.reaction_null_space_baseline(
            plan, dt=scenario.dt, t_final=scenario.t_final, **options)
    merit = planning.plan_figures_of_merit(plan, result, list(baselines.items()))
    grab = planning.capture_figures_of_merit(plan, result)
    if grab is not None:
        merit["capture"] = grab
    npz = result.save(args.out / "plan.npz")
    metrics_path = _write_json(args.out / "metrics.json", {
        "scenario": scenario.name, "file": str(args.scenario), "controller": label, "feedforward": feedforward,
        "plan": plan.summary(), "replay": merit, "metrics": metrics.summary(result), "meta": result.meta})
    out.result(f"wrote {npz}\nwrote {metrics_path}")
    if not args.no_figures:
        from .planning.figures import plan_figures

        _notice_paths(plan_figures(plan, result, baselines, args.out), out)
    if not args.no_html:
        from . import viz

        out.result(f"wrote {viz.export_html(result, args.out / 'playback.html', robot=scenario.robot)}")
    out.result(_format_plan(plan, merit))
    if plan.exploits_discretization:
        print(f"{PROG}: warning: the plan's momentum drifts by {plan.momentum_drift:.2e} of the arm's: the "
              "optimizer used the discretization error as a force (shorten [plan].step; see docs/planning.md)",
              file=sys.stderr)
    if not plan.converged:
        print(f"{PROG}: warning: the plan did not converge in {plan.iterations} iterations "
              "(raise [plan].max_iterations or relax the objective)", file=sys.stderr)
    return EXIT_OK


# ---------------------------------------------------------------------------- view
def cmd_view(args: argparse.Namespace) -> int:
    """``ffsr-pin view``: live meshcat playback, or ``--html OUT`` for a self-contained page."""
    from . import viz
    from .results import SimulationResult

    out = _Output(args.quiet)
    result = SimulationResult.load(args.result)
    robot = viz.robot_for_result(result, package_dirs=_package_dirs(args))  # embedded in the file
    if args.html is not None:
        out.result(f"wrote {viz.export_html(result, args.html, robot=robot)}")
        return EXIT_OK
    with viz.exit_on_sigterm():  # SIGTERM/SIGHUP unwind through the finally below: the server stops
        viewer = viz.view_result(result, robot=robot, speed=args.speed, announce=out.result)
        try:
            if sys.stdin is not None and sys.stdin.isatty():
                input("press Enter to close the viewer ")
            else:  # no terminal to wait on: serve one pass of the playback (the browser keeps what it got)
                time.sleep(viewer.animation_duration or 0.0)
        finally:
            viewer.close()
    return EXIT_OK


# ---------------------------------------------------------------------------- campaign
def cmd_campaign(args: argparse.Namespace) -> int:
    """``ffsr-pin campaign``: a Monte-Carlo campaign into a Parquet store; exit 1 when runs are missing."""
    from . import campaign

    out = _Output(args.quiet)
    scenario: Any = args.scenario
    file_options: dict[str, Any] = {}
    if args.package_dir and os.path.isfile(scenario):  # the scenario file's robot searches those folders first
        scenario, file_options = campaign.resolve_scenario_and_options(scenario, package_dirs=_package_dirs(args))
    try:
        summary = campaign.run_campaign(
            scenario, samples=args.samples, seed=args.seed, controllers=_campaign_controllers(args), store=args.out,
            scheduler=args.scheduler, resume=args.resume, workers=args.workers,
            uncertainty=campaign.load_uncertainty(args.uncertainty),
            progress=not (args.no_progress or args.quiet),
            batch_size=args.batch_size, vectorize=args.vectorize, success_bound=args.success_bound,
            save_series=args.series, simulate_options=file_options)
    except ImportError as error:  # Dask or pyarrow missing: the install hint
        raise FeatureUnavailable(str(error)) from None
    out.result(summary.table())
    out.result(f"{summary.executed} runs executed ({summary.skipped} already stored), {summary.failures} failed, "
               f"{summary.wall_time:.1f} s (--vectorize {summary.vectorize}: {summary.stepping()}); "
               f"store {summary.store}; "
               f"report {summary.report}")
    if not summary.complete:
        print(f"{PROG}: campaign incomplete: {summary.expected - summary.stored} runs missing "
              f"({summary.lost_batches} lost batches); rerun with --resume", file=sys.stderr)
        return EXIT_CHECK_FAILED
    return EXIT_OK


def _campaign_controllers(args: argparse.Namespace) -> list[str]:
    """The registered names of ``--controllers`` (presets, ``module:Class``, ``path/to/file.py:Class``); by default
    the scenario file's controller and ``robust`` (``paper`` and ``robust`` for the built-in paper_two_link)."""
    if args.controllers is not None:
        names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    elif os.path.isfile(args.scenario):
        from .scenario.files.reader import load_spec

        names = [load_spec(args.scenario)["controller"]["name"], "robust"]
    else:
        names = ["paper", "robust"]
    try:
        return list(dict.fromkeys(resolve_controller(name) for name in names))
    except ConfigurationError as error:
        raise ConfigurationError(f"--controllers: {error}") from None


def _add_campaign(sub: Any, common: argparse.ArgumentParser) -> None:
    from .campaign.options import DEFAULT_SUCCESS_BOUND

    p = sub.add_parser(
        "campaign", parents=[common], help="Monte-Carlo robustness campaign on Dask",
        description="Sample the uncertainty of a scenario and run every sample for each controller "
                    "(embedded LocalCluster, or --scheduler tcp://host:port). Results stream into a Parquet store.")
    p.add_argument("scenario", help="scenario TOML file, or the built-in name paper_two_link")
    p.add_argument("--samples", type=int, required=True, help="number of samples N")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--out", required=True, help="store directory")
    p.add_argument("--controllers", default=None, metavar="A,B,...",
                   help="comma-separated presets, module:Class or path/to/file.py:Class (default: the file's "
                        "controller and robust; paper,robust for paper_two_link)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    p.add_argument("--resume", action="store_true", help="run only the pairs missing from the store")
    p.add_argument("--workers", type=int, default=None, help="workers of the embedded cluster (default: cores)")
    p.add_argument("--batch-size", type=int, default=None, help="samples per task (default: --vectorize, or "
                   "N / (4 workers) between 1 and 8 when runs go one at a time)")
    p.add_argument("--vectorize", type=int, default=None, metavar="B",
                   help="runs of a controller stepped together as one array computation inside a task "
                        "(1: one at a time; default N / (2 workers), at most 128); results do not depend on it")
    p.add_argument("--uncertainty", default=None,
                   help="TOML file with an [uncertainty] table (or top-level keys), or 'none'")
    p.add_argument("--success-bound", type=float, default=DEFAULT_SUCCESS_BOUND,
                   help=f"success bound on the worst tracking error [rad] (default {DEFAULT_SUCCESS_BOUND})")
    p.add_argument("--series", action="store_true", help="also store every run's time series")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (as --quiet)")
    _add_package_dir(p)
    p.set_defaults(func=cmd_campaign)


# ---------------------------------------------------------------------------- controllers
def cmd_controllers(args: argparse.Namespace) -> int:
    """``ffsr-pin controllers``: every registered preset with its declared parameters (``--load REF`` adds one)."""
    from .control import registry

    out = _Output(args.quiet)
    for reference in args.load:
        registry.resolve_controller(reference)
    registry.load_entry_points()
    out.result(registry.describe_presets([args.name] if args.name else None))
    return EXIT_OK


def _add_controllers(sub: Any, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser("controllers", parents=[common], help="list the controller presets and their parameters",
                       description="Every registered controller preset with its declared parameters (type, "
                                   "bounds, unit, default), the built-in ones and those of installed packages "
                                   "(entry-point group ffsr_pin.controllers). A scenario file's [controller] name, "
                                   "--controller and --controllers also take module:Class or path/to/file.py:Class.")
    p.add_argument("name", nargs="?", default=None, help="one preset (or module:Class, path/to/file.py:Class)")
    p.add_argument("--load", action="append", default=[], metavar="REF",
                   help="also load module:Class or path/to/file.py:Class (repeatable)")
    p.set_defaults(func=cmd_controllers)


# ---------------------------------------------------------------------------- export
def cmd_export(args: argparse.Namespace) -> int:
    """``ffsr-pin export``: a result ``.npz`` as MATLAB ``.mat`` or CSV."""
    from .analysis.export import export_result

    out = _Output(args.quiet)
    path, notes = export_result(args.result, args.format, args.out)
    for note in notes:
        out.notice(f"{PROG}: note: {note}")
    out.result(f"wrote {path}")
    return EXIT_OK


def _add_export(sub: Any, common: argparse.ArgumentParser) -> None:
    from .analysis.export import FORMATS

    p = sub.add_parser("export", parents=[common], help="a result as MATLAB .mat or CSV",
                       description="Write RESULT.npz as MATLAB .mat (scipy.io.savemat: every array under its "
                                   "result name, t, q, tau, ...; units, meta and events beside them) or as CSV "
                                   "(one row per sample, a header naming every column's unit).")
    p.add_argument("result", type=Path, help="a result .npz written by simulate/compare")
    p.add_argument("--format", required=True, choices=FORMATS, help="mat or csv")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="output file (default: RESULT with the format's suffix)")
    p.set_defaults(func=cmd_export)


# ---------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The ``ffsr-pin`` argument parser (subcommands check, simulate, compare, plan, view, campaign)."""
    from . import __version__

    parser = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bars or notices")
    parser.add_argument("--debug", action="store_true", help="show the traceback of errors")
    # the same two flags after the subcommand; SUPPRESS keeps a flag given before it
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="no progress bars or notices")
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the traceback of errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("check", parents=[common], help="certify a URDF or an example-robot-data arm",
                       description="Structure, masses, inertias and the momentum-reduction identities "
                                   "(P1, P2, C* vs RNEA, reduced vs full forward dynamics, momentum of the "
                                   "reduced motion, generalized Jacobian) at random states. Exit 0 when all "
                                   "pass, 1 naming the failing checks.")
    p.add_argument("robot", nargs="?", default=None,
                   help="a URDF file whose root link is the base, a shipped name (two_link, two_link_nominal), "
                        "or a scenario .toml (its [robot])")
    p.add_argument("--example-robot", metavar="NAME", help="an example-robot-data arm mounted on a base, e.g. panda")
    p.add_argument("--base-mass", type=float, default=DEFAULT_BASE_MASS, metavar="KG",
                   help="base mass for --example-robot [kg]")
    p.add_argument("--base-inertia", type=float, nargs=3, default=DEFAULT_BASE_INERTIA,
                   metavar=("IXX", "IYY", "IZZ"), help="base principal moments for --example-robot [kg m^2]")
    p.add_argument("--frame", help="frame of the generalized-Jacobian check (default: the end effector)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random states (default 0)")
    p.add_argument("--states", type=int, default=5, help="number of random states (default 5)")
    p.add_argument("--json", action="store_true", help="the report as JSON on stdout")
    _add_package_dir(p)
    p.set_defaults(func=cmd_check)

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
    _add_package_dir(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("compare", parents=[common], help="one scenario, several controllers",
                       description="Run SCENARIO.toml with each controller; write DIR/<name>.npz, "
                                   "DIR/comparison.md, DIR/metrics.json and overlay plots; print the table.")
    p.add_argument("scenario", type=Path, help="a scenario file (TOML)")
    p.add_argument("--controllers", metavar="A,B,...",
                   help="comma-separated presets (ffsr-pin controllers), module:Class or path/to/file.py:Class "
                        "(default: the file's controller)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    _add_package_dir(p)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("plan", parents=[common], help="plan a motion with Crocoddyl and replay it",
                       description="Solve SCENARIO.toml's [plan] (Crocoddyl Box-FDDP on the robot's free-floating "
                                   "model), replay the plan on the full plant with the file's controller, run the "
                                   "baselines of [plan].compare; write DIR/plan.npz, DIR/metrics.json, figures and "
                                   "DIR/playback.html. Needs the plan extra (pip install 'ffsr-pin[plan]').")
    p.add_argument("scenario", type=Path, help="a scenario file (TOML) with a [plan] table")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--no-html", action="store_true", help="do not write the playback page")
    _add_package_dir(p)
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("view", parents=[common], help="play a result (meshcat) or export HTML",
                       description="Live meshcat playback of RESULT.npz, or --html OUT for one self-contained page.")
    p.add_argument("result", type=Path, help="a result .npz written by simulate/compare")
    p.add_argument("--html", type=Path, metavar="OUT", help="write a self-contained HTML playback instead")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed factor for the live view (default 1)")
    _add_package_dir(p)
    p.set_defaults(func=cmd_view)

    _add_campaign(sub, common)
    _add_controllers(sub, common)
    _add_export(sub, common)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ffsr-pin`` console script; returns the exit code."""
    try:
        code = _main(argv)
        sys.stdout.flush()  # a closed pipe shows here rather than at interpreter exit
    except BrokenPipeError:
        # The reader of stdout went away (`... | head`). As the Python docs' "Note on SIGPIPE" says: point
        # stdout at devnull so that the flush at exit does not raise again, and exit quietly.
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):  # stdout without a file descriptor (replaced in-process)
            pass
        return EXIT_BROKEN_PIPE
    return code


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with _warnings_as_notices(getattr(args, "quiet", False)):
            code = args.func(args)
    except (FfsrPinError, OSError) as error:
        # The boundary of every file the commands read or write: the library names the file in a damaged one
        # (results.reading), and any refusal of the operating system (a file where a folder is expected, a
        # folder where a file is, no permission, a full disk) is one line naming the path. BrokenPipeError
        # goes on to main().
        if isinstance(error, BrokenPipeError) or getattr(args, "debug", False):
            raise
        if not isinstance(error, FfsrPinError):
            error = FileAccessError.from_os_error(error)
        print(f"{PROG}: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    return int(code or 0)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
