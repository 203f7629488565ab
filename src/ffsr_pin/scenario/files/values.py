"""Reading the values of a scenario file (TOML) with messages that name the file and the key.

The checks of single values that the schema's reader (:mod:`ffsr_pin.scenario.files.schema`) applies by
each key's declaration: a table's allowed keys, strings with choices, finite numbers, rectangular arrays.
Each failure is a :class:`~ffsr_pin.exceptions.ConfigurationError` ``FILE: KEY: problem``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ...control.parameters import type_name as type_name  # the one rule, re-exported for the readers
from ...control.parameters import unknown_key_message
from ...exceptions import ConfigurationError

_REQUIRED = object()


class Context:
    """Where a value comes from, for messages: ``FILE: KEY: problem``."""

    def __init__(self, source: str | None) -> None:
        self.source = source

    def error(self, key: str, message: str) -> ConfigurationError:
        prefix = f"{self.source}: " if self.source else ""
        return ConfigurationError(f"{prefix}{key}: {message}")


def is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_table(value: Any, key: str, ctx: Context, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ctx.error(key, f"expected a table, got {type_name(value)}")
    for name in value:
        if name not in allowed:
            raise ctx.error(f"{key}.{name}" if key else name, unknown_key_message(name, allowed, "key"))
    return dict(value)


def read_string(table: Mapping[str, Any], key: str, path: str, ctx: Context, default: Any = _REQUIRED,
            choices: tuple[str, ...] | None = None) -> Any:
    value = table.get(key, default)
    if value is _REQUIRED:
        raise ctx.error(path, "missing (required)")
    if value is None:
        return None
    if not isinstance(value, str):
        raise ctx.error(path, f"expected a string, got {type_name(value)}")
    if choices is not None and value not in choices:
        raise ctx.error(path, f"{value!r} is not one of {', '.join(choices)}")
    return value


def read_number(table: Mapping[str, Any], key: str, path: str, ctx: Context, default: Any = _REQUIRED, *,
            positive: bool = False, nonnegative: bool = False, integer: bool = False) -> Any:
    value = table.get(key, default)
    if value is _REQUIRED:
        raise ctx.error(path, "missing (required)")
    if value is None:
        return None
    if integer and not (isinstance(value, int) and not isinstance(value, bool)):
        raise ctx.error(path, f"expected an integer, got {type_name(value)}")
    if not is_number(value):
        raise ctx.error(path, f"expected a number, got {type_name(value)}")
    if not np.isfinite(value):
        raise ctx.error(path, f"must be finite, got {value}")
    if positive and not value > 0:
        raise ctx.error(path, f"must be positive, got {value}")
    if nonnegative and value < 0:
        raise ctx.error(path, f"must not be negative, got {value}")
    return int(value) if integer else float(value)


def read_array(value: Any, path: str, ctx: Context, *, ndim: tuple[int, ...] = (1,)) -> np.ndarray:
    """A finite float array from a TOML array (of arrays), checked for type and rectangularity."""
    if not isinstance(value, list):
        raise ctx.error(path, f"expected an array, got {type_name(value)}")
    rows = value if value and isinstance(value[0], list) else None
    if rows is not None:
        if 2 not in ndim:
            raise ctx.error(path, "expected a flat array of numbers, got an array of arrays")
        if not all(isinstance(r, list) and len(r) == len(rows[0]) for r in rows):
            raise ctx.error(path, "rows must be arrays of equal length")
        flat = [x for r in rows for x in r]
    else:
        if 1 not in ndim:
            raise ctx.error(path, "expected an array of arrays (a matrix)")
        flat = value
    for x in flat:
        if not is_number(x):
            raise ctx.error(path, f"expected numbers, found {type_name(x)}")
    array = np.array(value, dtype=float)
    if not np.isfinite(array).all():
        raise ctx.error(path, "must be finite")
    return array


def plain(value: Any) -> Any:
    """A nested list for an array (what TOML gives), so that a validated spec validates again."""
    return value.tolist() if isinstance(value, np.ndarray) else value
