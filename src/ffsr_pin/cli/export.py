"""``ffsr-pin export``: a result as MATLAB ``.mat`` or CSV."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .common import EXIT_OK, PROG, Command, Output


def cmd_export(args: argparse.Namespace) -> int:
    """``ffsr-pin export``: a result ``.npz`` as MATLAB ``.mat`` or CSV."""
    from ..analysis.export import export_result

    out = Output(args.quiet)
    path, notes = export_result(args.result, args.format, args.out)
    for note in notes:
        out.notice(f"{PROG}: note: {note}")
    out.result(f"wrote {path}")
    return EXIT_OK


def add_export(sub: Any, common: argparse.ArgumentParser, func: Command) -> None:
    """The ``export`` subcommand's arguments, run by ``func``."""
    from ..analysis.export import FORMATS

    p = sub.add_parser("export", parents=[common], help="a result as MATLAB .mat or CSV",
                       description="Write RESULT.npz as MATLAB .mat (scipy.io.savemat: every array under its "
                                   "result name, t, q, tau, ...; units, meta and events beside them) or as CSV "
                                   "(one row per sample, a header naming every column's unit).")
    p.add_argument("result", type=Path, help="a result .npz written by simulate/compare")
    p.add_argument("--format", required=True, choices=FORMATS, help="mat or csv")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="output file (default: RESULT with the format's suffix)")
    p.set_defaults(func=func)
