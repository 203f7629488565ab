"""Reading a URDF before Pinocchio does: a file or XML text, in UTF-8, well-formed, a ``<robot>``, and every
problem of its tree (:mod:`.urdf_tree`) and numbers (:mod:`.urdf_numbers`) in one error."""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET

from ..exceptions import InvalidRobotError
from .urdf_numbers import number_problems
from .urdf_tree import axis_problems, tree_problems

#: How messages name a URDF given as XML text instead of a file (:meth:`ffsr_pin.SpaceRobot.from_urdf`).
URDF_TEXT_LABEL = "URDF text"
#: A "path" longer than this, or with a line break, is not quoted whole in a message.
_LONGEST_QUOTED_PATH = 300


def is_urdf_text(value: object) -> bool:
    """``True`` when ``value`` is URDF XML text rather than a path: a string whose first character other than
    blanks (and a byte-order mark) is ``<`` (what ``xacro`` and ``robot_descriptions`` users hold)."""
    return isinstance(value, str) and value.lstrip("\ufeff \t\r\n").startswith("<")


def require_file(path: str | os.PathLike[str]) -> str:
    """``path`` as a string, if it names an existing regular file.

    Raises:
        InvalidRobotError: ``"no such file"`` or ``"is a directory, not a URDF file"``; a string too long or
            with a line break to be a path is named by its length and first characters, on one line.
    """
    source = os.fspath(path)
    if os.path.isdir(source):
        raise InvalidRobotError("is a directory, not a URDF file", source=source)
    if not os.path.isfile(source):
        if len(source) > _LONGEST_QUOTED_PATH or "\n" in source or "\r" in source:
            raise InvalidRobotError(f"expected a URDF file path or URDF XML text (starting with '<'), got a string of "
                                    f"{len(source)} characters that is neither (it starts {source[:40]!r})")
        raise InvalidRobotError("no such file", source=source)
    return source


def check_urdf_file(path: str | os.PathLike[str]) -> ET.Element:
    """Check that ``path`` is a readable URDF that Pinocchio can build, and return its root element.

    The file's bytes are checked by :func:`check_urdf_text`.

    Raises:
        InvalidRobotError: a missing path or a directory, or a refusal of :func:`check_urdf_text`.
    """
    source = require_file(path)
    with open(source, "rb") as stream:
        return check_urdf_text(stream.read(), source=source)


def check_urdf_text(data: bytes, *, source: str) -> ET.Element:
    """Check that ``data`` (a URDF's bytes) is a URDF that Pinocchio can build, and return its root element.

    Refuses (see the module docstring) an empty or non-UTF-8 text, malformed XML, a root other than
    ``<robot>``, a URDF without links, and then, every one listed in one error: links and joints that
    are not one tree (:func:`tree_problems`), physical numbers that are not finite or out of range
    (:func:`number_problems`), joint axes that are zero, underflowing, non-finite or not three numbers.
    The physics of the inertials is judged on the merged bodies (:func:`check_model_inertias`), not here.

    Args:
        data: the URDF, as bytes.
        source: how messages name it (the file, or a label for text held in memory).

    Raises:
        InvalidRobotError: naming ``source`` and, where one is at fault, the link or joint (every
            problem is in the message, every link or joint at fault in ``items``).
    """
    if not data.strip():
        raise InvalidRobotError("the file is empty", source=source)
    _decode(data, source)
    try:
        root = ET.fromstring(data)
    except ET.ParseError as error:
        raise InvalidRobotError(f"malformed XML: {error}", source=source) from None
    if root.tag != "robot":
        raise InvalidRobotError(
            f"not a URDF: the root element is <{root.tag}>, expected <robot>", source=source
        )
    if not root.findall("link"):
        raise InvalidRobotError("the URDF has no <link>", source=source)
    bad = [*tree_problems(root), *number_problems(root), *axis_problems(root)]
    if bad:
        names = [name for name, _ in bad if name is not None]
        refusal = InvalidRobotError("; ".join(problem for _, problem in bad), source=source,
                                    item=names[0] if names else None)
        refusal.items = list(dict.fromkeys(names))
        raise refusal
    return root


def _decode(data: bytes, source: str) -> None:
    """Refuse a file urdfdom cannot read: it reads UTF-8 only, whatever the XML declaration says."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")) or b"\x00" in data[:200]:
        raise InvalidRobotError(
            "the file is UTF-16 (or UTF-32) encoded; Pinocchio's URDF parser (urdfdom) reads UTF-8 "
            "only: convert it, e.g. iconv -f UTF-16 -t UTF-8", source=source)
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        declared = re.match(rb"\s*<\?xml[^>]*encoding\s*=\s*[\"']([^\"']+)", data)
        encoding = declared.group(1).decode("ascii", "replace") if declared else "latin-1?"
        raise InvalidRobotError(
            f"the file is not UTF-8 (byte 0x{data[error.start]:02x} on line {line}; declared encoding "
            f"{encoding!r}); Pinocchio's URDF parser (urdfdom) reads UTF-8 only: re-save it as UTF-8, "
            f"e.g. iconv -f {encoding.upper().rstrip('?')} -t UTF-8", source=source) from None
