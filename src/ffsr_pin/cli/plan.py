"""``ffsr-pin plan``: solve a scenario's ``[plan]`` with Crocoddyl, replay it on the full plant, compare it with
the baselines."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..analysis import metrics
from ..exceptions import ConfigurationError
from .common import EXIT_OK, PROG, Command, Output, add_package_dir, notice_paths, write_json
from .simulate import load_scenario, run_scenario


def format_plan(plan: Any, merit: dict[str, Any]) -> str:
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
    from .. import planning
    from ..scenario.files import reader as config

    out = Output(args.quiet)
    if config.load_spec(args.scenario).get("plan") is None:  # before solving anything
        raise ConfigurationError(f"{args.scenario}: no [plan] table (ffsr-pin plan solves a scenario's [plan]; "
                                 "see docs/planning.md)")
    out.notice(f"planning {args.scenario} with Crocoddyl (Box-FDDP, RK4)")
    spec, scenario = load_scenario(args.scenario, args)  # solves the plan: the scenario's trajectory is the plan's
    plan = scenario.trajectory.plan
    out.notice(f"solved: {plan.iterations} iterations, {plan.solve_time:.2f} s"
               + ("" if plan.converged else " (NOT converged: the replay below shows what it is worth)"))
    args.out.mkdir(parents=True, exist_ok=True)
    label, result = run_scenario(spec, scenario, None, args.scenario, args.out, args, out)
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
    metrics_path = write_json(args.out / "metrics.json", {
        "scenario": scenario.name, "file": str(args.scenario), "controller": label, "feedforward": feedforward,
        "plan": plan.summary(), "replay": merit, "metrics": metrics.summary(result), "meta": result.meta})
    out.result(f"wrote {npz}\nwrote {metrics_path}")
    if not args.no_figures:
        from ..planning.figures import plan_figures

        notice_paths(plan_figures(plan, result, baselines, args.out), out)
    if not args.no_html:
        from .. import viz

        out.result(f"wrote {viz.export_html(result, args.out / 'playback.html', robot=scenario.robot)}")
    out.result(format_plan(plan, merit))
    if plan.exploits_discretization:
        print(f"{PROG}: warning: the plan's momentum drifts by {plan.momentum_drift:.2e} of the arm's: the "
              "optimizer used the discretization error as a force (shorten [plan].step; see docs/planning.md)",
              file=sys.stderr)
    if not plan.converged:
        print(f"{PROG}: warning: the plan did not converge in {plan.iterations} iterations "
              "(raise [plan].max_iterations or relax the objective)", file=sys.stderr)
    return EXIT_OK


def add_plan(sub: Any, common: argparse.ArgumentParser, func: Command) -> None:
    """The ``plan`` subcommand's arguments, run by ``func``."""
    p = sub.add_parser("plan", parents=[common], help="plan a motion with Crocoddyl and replay it",
                       description="Solve SCENARIO.toml's [plan] (Crocoddyl Box-FDDP on the robot's free-floating "
                                   "model), replay the plan on the full plant with the file's controller, run the "
                                   "baselines of [plan].compare; write DIR/plan.npz, DIR/metrics.json, figures and "
                                   "DIR/playback.html. Needs the plan extra (pip install 'ffsr-pin[plan]').")
    p.add_argument("scenario", type=Path, help="a scenario file (TOML) with a [plan] table")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--no-html", action="store_true", help="do not write the playback page")
    add_package_dir(p)
    p.set_defaults(func=func)
