"""What every ``ffsr-pin`` command shares: the program's name and exit codes, where messages go (results to
stdout, notices to stderr), warnings shown as notices, the ``--package-dir`` option and the output folder."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ..exceptions import ConfigurationError, FileAccessError
from ..model.description import existing_dirs
from ..results import json_default

PROG = "ffsr-pin"
EXIT_OK, EXIT_CHECK_FAILED, EXIT_ERROR = 0, 1, 2
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports; 1 would read as "a check failed"
#: A command: the parsed arguments in, the exit code out.
Command = Callable[[argparse.Namespace], int]


class Output:
    """Where messages go: results to stdout, notices to stderr (silenced by --quiet)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet

    def result(self, text: str) -> None:
        print(text, flush=True)

    def notice(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)


@contextlib.contextmanager
def warnings_as_notices(quiet: bool) -> Iterator[None]:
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


def one_line(error: BaseException) -> str:
    """The message of ``error`` on one line (its type's name when it has none)."""
    return " ".join(str(error).split()) or type(error).__name__


def write_json(path: Path, payload: Any) -> Path:
    """Write ``payload`` as indented JSON at ``path``, atomically (NumPy values as plain numbers)."""
    from ..results import atomic_write_text

    return atomic_write_text(path, json.dumps(payload, indent=2, default=json_default) + "\n")


def progress_option(args: argparse.Namespace) -> bool | None:
    """The ``progress`` argument of a run: ``False`` with ``--quiet``, else ``None`` (a bar on a terminal)."""
    return False if args.quiet else None


def package_dir_option(args: argparse.Namespace) -> list[str]:
    """The ``--package-dir`` folders, absolute and checked to exist."""
    try:
        return existing_dirs(getattr(args, "package_dir", None) or ())
    except ConfigurationError as error:
        raise ConfigurationError(f"--package-dir: {error}") from None


def add_package_dir(parser: argparse.ArgumentParser) -> None:
    """Add the repeatable ``--package-dir DIR`` option to a subcommand's ``parser``."""
    parser.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                        help="a folder where package:// meshes are looked for (repeatable; searched before the "
                             "URDF's folder, its parent and example-robot-data's share folder)")


def output_folder(folder: Path) -> Path:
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


def notice_paths(paths: list[Path], out: Output) -> None:
    """One ``wrote PATH`` notice per path."""
    for path in paths:
        out.notice(f"wrote {path}")
