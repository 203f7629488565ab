r"""The declared schema of scenario files: every table and key declared once, read by one generic reader.

Each table of a scenario file (``[robot]``, ``[trajectory]``, ``[[disturbance]]``, ``[[wrench]]``,
``[simulation]``, ``[target]``, ``[[event]]``, ``[task]``, ``[plan]``, ...) is a :class:`Table` of
:class:`Key` declarations, in the spirit of the controllers' :class:`~ffsr_pin.control.parameters.Parameter`
(whose declarations ``[controller]`` keeps). From that one declaration

* :func:`read_table` checks a table and fills in its defaults (unknown keys with a close match, types,
  signs, fixed shapes, choices, kind-dependent keys, keys that apply only with another), raising
  :class:`~ffsr_pin.ConfigurationError` ``FILE: TABLE.KEY: problem``; its output reads again to itself;
* :func:`joint_arrays` checks the joint dimensions (``"n"`` in a shape) once the robot is known;
* :meth:`Table.build` makes the library object of a checked table (its constructor, given by the table);
* :func:`toml_lines` writes the key list of ``docs/cli.md`` (``benchmarks/docs_numbers.py``).

Defaults that a constructor also states are read from it (:func:`default_of`), never typed again.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...control.parameters import REQUIRED
from .values import Context, check_table, is_number, plain, read_array, read_number, read_string, type_name

__all__ = ["KEY_KINDS", "REQUIRED", "Key", "Table", "default_of", "joint_arrays", "read_table", "read_tables",
           "toml_lines"]

#: The kinds of value a key can hold: ``"string"`` (``choices`` if given), ``"number"``, ``"integer"``,
#: ``"boolean"``, ``"array"`` (numbers of declared ``shapes``), ``"strings"`` (an array of names),
#: ``"table"`` (a declared sub-table), ``"tables"`` (one table or an array of tables of ``table``) and
#: ``"custom"`` (read by ``read``: a value checked elsewhere, e.g. the registry's controller parameters).
KEY_KINDS = ("string", "number", "integer", "boolean", "array", "strings", "table", "tables", "custom")


def default_of(function: Callable[..., Any], name: str) -> Any:
    """The default of keyword ``name`` in ``function``'s signature: the constructor is the one home."""
    default = inspect.signature(function).parameters[name].default
    if default is inspect.Parameter.empty:
        raise ValueError(f"{function.__qualname__} has no default for {name!r}")
    return default


@dataclass(frozen=True)
class Key:
    """One key of a scenario-file table.

    Attributes:
        name: the key.
        kind: one of :data:`KEY_KINDS`.
        default: the value when absent: a value, :data:`REQUIRED` or ``None`` (optional, left unset).
        unit: SI unit (empty: none).
        doc: one line for the key list.
        choices: the strings a ``"string"`` accepts.
        words: strings accepted instead of a number, array or table (``torque_limits = "urdf"``).
        sign: ``"positive"``, ``"nonnegative"`` or ``"nonzero"`` (an array not all zero), on every entry.
        shapes: accepted shapes of an ``"array"``: ``()`` a number, integers fixed sizes, letters symbolic
            (``"n"``: one row per joint, checked by :func:`joint_arrays`).
        table: the declaration of a ``"table"`` or ``"tables"`` key.
        read: ``read(value, path, ctx)`` of a ``"custom"`` key.
        kinds: the values of the table's ``kind`` this key belongs to (empty: every kind).
        requires: ``(other key, problem)``: the key applies only when ``other`` is set; given without it,
            ``problem`` is the refusal.
        missing: the refusal of an absent required key (default ``"missing (required)"``).
        entry: what one entry of an array is called in a sign refusal (``"every limit must be > 0"``).
        example: the value shown in the key list (default: the default).
    """

    name: str
    kind: str
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""
    choices: tuple[str, ...] = ()
    words: tuple[str, ...] = ()
    sign: str = ""
    shapes: tuple[tuple[int | str, ...], ...] = ((),)
    table: Table | None = None
    read: Callable[[Any, str, Context], Any] | None = None
    kinds: tuple[str, ...] = ()
    requires: tuple[str, str] | None = None
    missing: str = ""
    entry: str = "entry"
    example: Any = None

    def __post_init__(self) -> None:
        if self.kind not in KEY_KINDS:
            raise ValueError(f"key {self.name!r}: kind {self.kind!r} is not one of {KEY_KINDS}")
        if (self.kind in ("table", "tables")) != (self.table is not None):
            raise ValueError(f"key {self.name!r}: a table key needs its table (and only a table key)")
        if (self.kind == "custom") != (self.read is not None):
            raise ValueError(f"key {self.name!r}: a custom key needs read (and only a custom key)")


@dataclass(frozen=True)
class Table:
    """One table of a scenario file.

    Attributes:
        name: the table as written (``"simulation"``, ``"task.path"``, ``"event"``).
        keys: its declared keys, in the order of the key list.
        doc: one line for the key list.
        rules: ``rule(out, path, ctx)`` run in order after the keys are read: the checks that join keys
            (exactly one of two, a whole number of periods, a default computed from another key); a rule may
            complete ``out``.
        builder: ``builder(values, **context)``, the constructor of the table's library object (its keys are
            already checked); :meth:`build` calls it.
        header: write the table's ``[name]`` header in the key list (``False``: the top level).
        array: an array of tables, written ``[[name]]`` in the key list (one table is also accepted).
    """

    name: str
    keys: tuple[Key, ...]
    doc: str = ""
    rules: tuple[Callable[[dict[str, Any], str, Context], None], ...] = ()
    builder: Callable[..., Any] | None = None
    header: bool = True
    array: bool = False

    def __post_init__(self) -> None:
        for i, key in enumerate(self.keys):  # one name twice only for disjoint kinds (``amplitude`` of two kinds)
            for other in self.keys[:i]:
                if other.name == key.name and not (key.kinds and other.kinds and
                                                   not set(key.kinds) & set(other.kinds)):
                    raise ValueError(f"table {self.name!r} declares key {key.name!r} twice")

    def key(self, name: str, kind: str | None = None) -> Key:
        """The declaration of key ``name`` (for ``kind``, when the table has kinds)."""
        return next(key for key in self.keys if key.name == name and (kind is None or not key.kinds
                                                                        or kind in key.kinds))

    @property
    def kinds(self) -> tuple[str, ...]:
        """The choices of the table's ``kind`` key (empty: the table has no kinds)."""
        return next((key.choices for key in self.keys if key.name == "kind"), ())

    def build(self, values: Mapping[str, Any], **context: Any) -> Any:
        """The library object of a table checked by :func:`read_table` (see :attr:`builder`)."""
        if self.builder is None:
            raise TypeError(f"table {self.name!r} declares no builder")
        return self.builder(values, **context)


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def read_table(table: Table, value: Any, path: str, ctx: Context) -> dict[str, Any]:
    """The checked table ``value`` (at ``path``, e.g. ``"wrench[0]"``) with every default filled in.

    ``None`` stands for an absent key (so that the output reads again to itself); keys that do not apply
    (another ``kind``, a ``requires`` not met) are left out.

    Raises:
        ConfigurationError: ``FILE: PATH.KEY: problem``.
    """
    if not isinstance(value, Mapping):
        raise ctx.error(path, f"expected a table, got {type_name(value)}")
    kind = None
    if table.kinds:
        kind = read_string(value, "kind", _join(path, "kind"), ctx, choices=table.kinds)
    allowed = [key for key in table.keys if not key.kinds or kind in key.kinds]
    given = {name: item for name, item in check_table(value, path, ctx, tuple(k.name for k in allowed)).items()
             if item is not None}
    out: dict[str, Any] = {}
    for key in allowed:
        where = _join(path, key.name)
        if key.requires is not None and given.get(key.requires[0]) is None:
            if key.name in given:
                raise ctx.error(where, key.requires[1])
            continue
        if key.name in given:
            out[key.name] = read_value(key, given[key.name], where, ctx)
        elif key.default is REQUIRED:
            for_kind = f" for kind = {kind!r}" if key.kinds else ""
            raise ctx.error(where, key.missing or f"missing (required{for_kind})")
        elif key.kind == "table" and isinstance(key.default, Mapping):
            out[key.name] = read_table(key.table, key.default, where, ctx)  # type: ignore[arg-type]
        else:
            out[key.name] = plain(np.asarray(key.default)) if isinstance(key.default, tuple) else key.default
    for rule in table.rules:
        rule(out, path, ctx)
    return out


def read_tables(table: Table, value: Any, path: str, ctx: Context) -> list[dict[str, Any]]:
    """One table or an array of tables (``[[wrench]]``): each read by :func:`read_table`, at ``path`` for a
    single table and ``path[i]`` in an array."""
    if isinstance(value, list):
        return [read_table(table, item, f"{path}[{i}]", ctx) for i, item in enumerate(value)]
    return [read_table(table, value, path, ctx)]


def read_value(key: Key, value: Any, path: str, ctx: Context) -> Any:
    """One given (not ``None``) value, checked by its declaration."""
    if key.words and isinstance(value, str):
        if value not in key.words:
            other = {"array": "an array", "table": "a table"}.get(key.kind, key.kind)
            raise ctx.error(path, f"{value!r} is not one of {', '.join(key.words)} (or {other})")
        return value
    if key.kind == "string":
        return read_string({"v": value}, "v", path, ctx, choices=key.choices or None)
    if key.kind in ("number", "integer"):
        return read_number({"v": value}, "v", path, ctx, positive=key.sign == "positive",
                       nonnegative=key.sign == "nonnegative", integer=key.kind == "integer")
    if key.kind == "boolean":
        if not isinstance(value, bool):
            raise ctx.error(path, f"expected a boolean, got {type_name(value)}")
        return value
    if key.kind == "strings":
        if not (isinstance(value, list) and all(isinstance(item, str) for item in value)):
            raise ctx.error(path, f"expected an array of names, got {type_name(value)}")
        if key.choices:
            for item in value:
                if item not in key.choices:
                    raise ctx.error(path, f"unknown {key.entry} {item!r}; choose from {', '.join(key.choices)}")
        return list(value)
    if key.kind == "table":
        return read_table(key.table, value, path, ctx)  # type: ignore[arg-type]
    if key.kind == "tables":
        return read_tables(key.table, value, path, ctx)  # type: ignore[arg-type]
    if key.kind == "custom":
        return key.read(value, path, ctx)  # type: ignore[misc]
    return _read_array(key, value, path, ctx)


def _shape_text(shape: tuple[int | str, ...]) -> str:
    return "(" + ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "") + ")"


def _read_array(key: Key, value: Any, path: str, ctx: Context) -> Any:
    """A number (when ``()`` is among the shapes) or a rectangular array of a declared shape, signs checked."""
    if is_number(value) and () in key.shapes:
        return read_number({"v": value}, "v", path, ctx, positive=key.sign == "positive",
                       nonnegative=key.sign == "nonnegative")
    shapes = [shape for shape in key.shapes if shape]
    array = read_array(value, path, ctx, ndim=tuple(sorted({len(shape) for shape in shapes})))
    fits = [shape for shape in shapes if len(shape) == array.ndim
            and all(isinstance(d, str) or d == size for d, size in zip(shape, array.shape, strict=True))]
    if not fits:
        if shapes == [(shapes[0][0],)]:
            raise ctx.error(path, f"expected {shapes[0][0]} numbers, got {array.size}")
        raise ctx.error(path, f"expected shape {' or '.join(_shape_text(s) for s in shapes)}, got {array.shape}")
    if key.sign == "positive" and not (array > 0).all():
        unit = f" {key.unit}" if key.unit else ""
        raise ctx.error(path, f"every {key.entry} must be > 0{unit}, got {array.tolist()}")
    if key.sign == "nonnegative" and (array < 0).any():
        raise ctx.error(path, f"must not be negative, got {array.tolist()}")
    if key.sign == "nonzero" and not np.linalg.norm(array) > 0:
        raise ctx.error(path, "must be a nonzero vector")
    return array.tolist()


def joint_arrays(table: Table, values: Mapping[str, Any], n: int, path: str, ctx: Context) -> dict[str, Any]:
    """The ``"array"`` values of a checked table as floats / float arrays, their joint dimension (``"n"``,
    the first axis) checked against the robot's ``n``; ``None`` values and other keys pass unchanged.

    Raises:
        ConfigurationError: ``PATH.KEY: has 3 entries, the robot has 2 joints`` (``3 rows (joints)`` for a
            matrix).
    """
    out = dict(values)
    for key in table.keys:
        value = values.get(key.name)
        if key.kind != "array" or value is None or isinstance(value, str):
            continue
        array = np.asarray(value, dtype=float)
        out[key.name] = float(array) if array.ndim == 0 else array
        if array.ndim == 0 or not any(shape and shape[0] == "n" for shape in key.shapes):
            continue
        if array.shape[0] != n:
            where = _join(path, key.name)
            if array.ndim == 1:
                raise ctx.error(where, f"has {array.size} entries, the robot has {n} joints")
            raise ctx.error(where, f"has {array.shape[0]} rows (joints), the robot has {n}")
    return out


# ---------------------------------------------------------------------------- the key list (docs/cli.md)
def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _key_note(key: Key) -> str:
    parts = [f"[{key.unit}]"] if key.unit else []
    if key.kinds:
        parts.append(f"{' | '.join(key.kinds)}:")
    parts.append(key.doc)
    if key.choices and key.kind == "string":
        parts.append("(" + " | ".join(f'"{c}"' for c in key.choices) + ")")
    if key.default is REQUIRED:
        parts.append("(required)")
    elif key.default is None and key.example is None:
        parts.append("(optional)")
    return " ".join(p for p in parts if p)


def _line(text: str, note: str, width: int = 35) -> str:
    return f"{text.ljust(width - 1)} # {note}" if note else text


def toml_lines(table: Table, *, width: int = 35) -> list[str]:
    """The key list of ``table`` (and its sub-tables, after it): a commented TOML block, one line per key.

    A key is shown with its example or default; keys of another ``kind`` than the first, optional keys
    without an example and the keys of an array of tables after the first are commented out.
    """
    lines: list[str] = []
    if table.header:
        lines.append(_line(f"[[{table.name}]]" if table.array else f"[{table.name}]", table.doc, width))
    subtables: list[tuple[Key, Table]] = []
    first_kind = table.kinds[0] if table.kinds else None
    for key in table.keys:
        if key.table is not None and (key.example is None or key.words):  # its own header (and a line for
            subtables.append((key, key.table))                             # the word form of the value)
            if key.example is None:
                continue
        shown = key.example if key.example is not None else key.default
        commented = (shown is None or shown is REQUIRED or (key.kinds and first_kind not in key.kinds))
        if shown is None or shown is REQUIRED:
            shown = "..."
        text = f"{'# ' if commented else ''}{key.name} = {shown if shown == '...' else _toml(shown)}"
        lines.append(_line(text, _key_note(key), width))
    for key, sub in subtables:
        name = f"{table.name}.{key.name}" if table.header else key.name
        header = f"[[{name}]]" if key.kind == "tables" or sub.array else f"[{name}]"
        lines.extend(["", _line(header, sub.doc or key.doc, width), *toml_lines(sub, width=width)[1:]])
    return lines


def table_keys(table: Table, prefix: str = "") -> dict[str, tuple[str, ...]]:
    """``table path -> its keys`` for ``table`` and its sub-tables (the tests' view of the declaration)."""
    out = {prefix or table.name: tuple(key.name for key in table.keys)}
    for key in table.keys:
        if key.table is not None:
            out.update(table_keys(key.table, key.table.name))
    return out


def described(tables: Sequence[Table]) -> str:
    """The key list of several tables, blank-line separated (``benchmarks/docs_numbers.py``)."""
    return "\n\n".join("\n".join(toml_lines(table)) for table in tables)
