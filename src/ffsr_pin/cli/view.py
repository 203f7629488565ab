"""``ffsr-pin view``: play a result in meshcat, or export it as one self-contained HTML page."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from .common import EXIT_OK, Command, Output, add_package_dir, package_dir_option


def cmd_view(args: argparse.Namespace) -> int:
    """``ffsr-pin view``: live meshcat playback, or ``--html OUT`` for a self-contained page."""
    from .. import viz
    from ..results import SimulationResult

    out = Output(args.quiet)
    result = SimulationResult.load(args.result)
    robot = viz.robot_for_result(result, package_dirs=package_dir_option(args))  # embedded in the file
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


def add_view(sub: Any, common: argparse.ArgumentParser, func: Command) -> None:
    """The ``view`` subcommand's arguments, run by ``func``."""
    p = sub.add_parser("view", parents=[common], help="play a result (meshcat) or export HTML",
                       description="Live meshcat playback of RESULT.npz, or --html OUT for one self-contained page.")
    p.add_argument("result", type=Path, help="a result .npz written by simulate/compare")
    p.add_argument("--html", type=Path, metavar="OUT", help="write a self-contained HTML playback instead")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed factor for the live view (default 1)")
    add_package_dir(p)
    p.set_defaults(func=func)
