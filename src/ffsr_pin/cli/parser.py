"""The ``ffsr-pin`` argument parser: the program's own flags, then one subcommand per command module."""

from __future__ import annotations

import argparse
from collections.abc import Mapping

from .campaign import add_campaign
from .check import add_check
from .common import PROG, Command
from .controllers import add_controllers
from .export import add_export
from .plan import add_plan
from .simulate import add_compare, add_simulate
from .view import add_view

#: The subcommands in the order ``--help`` lists them, each with the function adding its arguments.
SUBCOMMANDS = {"check": add_check, "simulate": add_simulate, "compare": add_compare, "plan": add_plan,
               "view": add_view, "campaign": add_campaign, "controllers": add_controllers, "export": add_export}


def make_parser(description: str | None, commands: Mapping[str, Command]) -> argparse.ArgumentParser:
    """The parser of every subcommand of :data:`SUBCOMMANDS`, each running ``commands[name]``.

    Args:
        description: the text ``ffsr-pin --help`` shows first.
        commands: name -> the function running that subcommand (parsed arguments in, exit code out).
    """
    from .. import __version__

    parser = argparse.ArgumentParser(prog=PROG, description=description,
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
    for name, add in SUBCOMMANDS.items():
        add(sub, common, commands[name])
    return parser
