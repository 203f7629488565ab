"""``ffsr-pin check``: certify a URDF, a scenario file's robot or an example-robot-data arm on a base."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from ..exceptions import ConfigurationError, FfsrPinError, InvalidRobotError, UsageError
from ..model.description import missing_meshes, package_search_dirs, read_urdf_text, visual_meshes
from ..model.robot import DEFAULT_BASE_INERTIA, DEFAULT_BASE_MASS
from ..results import json_default
from .common import EXIT_CHECK_FAILED, EXIT_OK, PROG, Command, Output, add_package_dir, package_dir_option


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


class MeshReport:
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


def check_target(args: argparse.Namespace) -> tuple[Any, MeshReport | None]:
    """The check report, and the mesh report of a URDF-based robot (``None`` for an example-robot-data arm)."""
    from ..model import check
    from ..model.robot import SpaceRobot
    from ..scenario.files import reader as config

    options = {"frame": args.frame, "seed": args.seed, "states": args.states}
    extra = package_dir_option(args)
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
        mesh_report = (MeshReport(robot.source, robot.package_dirs)
                       if robot.source is not None and os.path.isfile(robot.source) else None)
        return check.check_robot(robot, **options), mesh_report
    if not path.exists() and target in config.SHIPPED_URDFS:
        target = config.SHIPPED_URDFS[target]
    report = check.check_urdf(target, **options)  # raises for a missing file
    return report, MeshReport(target, package_search_dirs(target, extra))


def cmd_check(args: argparse.Namespace) -> int:
    """``ffsr-pin check``: exit 0 when every check passes, 1 otherwise; a warning lists the missing meshes."""
    out = Output(args.quiet)
    report, mesh_report = check_target(args)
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


def add_check(sub: Any, common: argparse.ArgumentParser, func: Command) -> None:
    """The ``check`` subcommand's arguments, run by ``func``."""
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
    add_package_dir(p)
    p.set_defaults(func=func)
