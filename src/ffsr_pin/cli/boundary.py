"""The error boundary of the command line: every error of a command becomes one line and an exit code.

:func:`run` parses the arguments and runs the command; :func:`guarded` is the boundary itself: a library
error (:class:`~ffsr_pin.exceptions.FfsrPinError`) or a refusal of the operating system is printed as
``ffsr-pin: error: ...`` and exit 2 (``--debug`` re-raises it), an interrupt exits 130, and a reader of
stdout that went away exits 141 quietly.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

from ..exceptions import FfsrPinError, FileAccessError
from .common import EXIT_BROKEN_PIPE, EXIT_ERROR, PROG, one_line, warnings_as_notices


def run(build_parser: Callable[[], argparse.ArgumentParser], argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` with the parser ``build_parser()`` makes and run its command; returns the exit code."""
    try:
        code = guarded(build_parser(), argv)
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


def guarded(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Run the command ``argv`` names, its errors as one line on stderr (``BrokenPipeError`` goes on to :func:`run`)."""
    args = parser.parse_args(argv)
    try:
        with warnings_as_notices(getattr(args, "quiet", False)):
            code = args.func(args)
    except (FfsrPinError, OSError) as error:
        # The boundary of every file the commands read or write: the library names the file in a damaged one
        # (results.reading), and any refusal of the operating system (a file where a folder is expected, a
        # folder where a file is, no permission, a full disk) is one line naming the path. BrokenPipeError
        # goes on to run().
        if isinstance(error, BrokenPipeError) or getattr(args, "debug", False):
            raise
        if not isinstance(error, FfsrPinError):
            error = FileAccessError.from_os_error(error)
        print(f"{PROG}: error: {one_line(error)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    return int(code or 0)
