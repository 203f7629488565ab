"""``ffsr-pin controllers``: the controller presets and their declared parameters."""

from __future__ import annotations

import argparse
from typing import Any

from .common import EXIT_OK, Command, Output


def cmd_controllers(args: argparse.Namespace) -> int:
    """``ffsr-pin controllers``: every registered preset with its declared parameters (``--load REF`` adds one)."""
    from ..control import registry

    out = Output(args.quiet)
    for reference in args.load:
        registry.resolve_controller(reference)
    registry.load_entry_points()
    out.result(registry.describe_presets([args.name] if args.name else None))
    return EXIT_OK


def add_controllers(sub: Any, common: argparse.ArgumentParser, func: Command) -> None:
    """The ``controllers`` subcommand's arguments, run by ``func``."""
    p = sub.add_parser("controllers", parents=[common], help="list the controller presets and their parameters",
                       description="Every registered controller preset with its declared parameters (type, "
                                   "bounds, unit, default), the built-in ones and those of installed packages "
                                   "(entry-point group ffsr_pin.controllers). A scenario file's [controller] name, "
                                   "--controller and --controllers also take module:Class or path/to/file.py:Class.")
    p.add_argument("name", nargs="?", default=None, help="one preset (or module:Class, path/to/file.py:Class)")
    p.add_argument("--load", action="append", default=[], metavar="REF",
                   help="also load module:Class or path/to/file.py:Class (repeatable)")
    p.set_defaults(func=func)
