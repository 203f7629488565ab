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


# The package, one module per concept: common (exit codes, output, shared options), one module per command
# (check, simulate with compare, plan, view, campaign, controllers, export: its arguments and its action),
# parser (the subcommands together), boundary (errors as one line). Every name of the former module cli.py is
# here.

from __future__ import annotations

import argparse
from collections.abc import Sequence

from .boundary import run
from .campaign import campaign_controllers, cmd_campaign
from .check import cmd_check, format_report
from .common import EXIT_BROKEN_PIPE, EXIT_CHECK_FAILED, EXIT_ERROR, EXIT_OK, PROG
from .controllers import cmd_controllers
from .export import cmd_export
from .parser import make_parser
from .plan import cmd_plan
from .simulate import cmd_compare, cmd_simulate
from .view import cmd_view

__all__ = ["EXIT_BROKEN_PIPE", "EXIT_CHECK_FAILED", "EXIT_ERROR", "EXIT_OK", "PROG", "build_parser", "cmd_campaign",
           "cmd_check", "cmd_compare", "cmd_controllers", "cmd_export", "cmd_plan", "cmd_simulate", "cmd_view",
           "format_report", "main"]

_campaign_controllers = campaign_controllers  # the former module's name, kept for one release


def build_parser() -> argparse.ArgumentParser:
    """The ``ffsr-pin`` argument parser (subcommands check, simulate, compare, plan, view, campaign, controllers,
    export). The commands are read from this package when it is called (a test may replace one)."""
    return make_parser(__doc__, {"check": cmd_check, "simulate": cmd_simulate, "compare": cmd_compare,
                                 "plan": cmd_plan, "view": cmd_view, "campaign": cmd_campaign,
                                 "controllers": cmd_controllers, "export": cmd_export})


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ffsr-pin`` console script; returns the exit code."""
    return run(build_parser, argv)
