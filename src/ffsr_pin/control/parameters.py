r"""Declared controller parameters: one home for each parameter's name, type, shape, bounds, default,
unit and description.

Every preset of :mod:`ffsr_pin.control.registry` declares its parameters once as a tuple of
:class:`Parameter`. From that declaration

* :func:`~ffsr_pin.control.registry.build_controller` (hence ``scenario.controller(name,
  **overrides)``) refuses an unknown keyword and checks every value before the factory runs;
* the scenario-file reader (:mod:`ffsr_pin.scenario.files.reader`) checks every key of ``[controller]`` and
  ``[controller.options]`` when the file is read, under the key the user wrote;
* the tables of ``docs/controllers.md`` and ``docs/cli.md`` are generated
  (:func:`markdown_table`; ``tests/test_controller_parameters.py`` checks they are current).

A value is checked by :meth:`Parameter.check`, which raises :class:`ParameterError` (a
:class:`~ffsr_pin.ConfigurationError`) naming the parameter.

Shapes are written with symbolic dimensions: ``()`` a scalar, ``("n",)`` one entry per joint,
``("n", "n")`` a joint matrix, ``(2,)`` a pair; other letters (``"m"``, ``"d"``, ``"p"``) are free
but must agree where repeated.
"""

from __future__ import annotations

import difflib
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ConfigurationError

__all__ = [
    "GAIN_SHAPES",
    "KINDS",
    "PAPER_GAINS",
    "REQUIRED",
    "FromPreset",
    "FromScenario",
    "Parameter",
    "ParameterError",
    "SameAs",
    "TORQUE_LIMIT",
    "check_values",
    "markdown_table",
    "unknown_key_message",
]

#: The paper's controller parameters (Section 5); the defaults of the shared gains.
PAPER_GAINS: dict[str, float] = {
    "Kd": 15.0,  # [N m s/rad]
    "Kp": 20.0,  # [N m/rad]
    "epsilon_M": 0.9,  # [N m]
    "eta": 20.0,
    "Lambda": 6.0,  # [1/s]
    "gamma1": 8.0,
    "gamma2": 0.1,  # [1/s]
}

#: The kinds of value a parameter can hold.
KINDS = ("gain", "number", "integer", "boolean", "choice", "object")
#: A gain: a scalar, a diagonal ``(n,)`` or a matrix ``(n, n)``.
GAIN_SHAPES: tuple[tuple[int | str, ...], ...] = ((), ("n",), ("n", "n"))


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a parameter that must be given.
REQUIRED: Any = _Required()


@dataclass(frozen=True)
class FromScenario:
    """A default taken from the scenario at build time (e.g. ``FromScenario("t_final")``)."""

    attribute: str

    def __str__(self) -> str:
        return f"scenario.{self.attribute}"


@dataclass(frozen=True)
class FromPreset:
    """A default left to another preset: the parameter is passed on to the preset named by parameter
    ``preset`` only when given (e.g. the inner joint law of ``task_adaptive_nn``), which then resolves
    it by its own declaration (its default or ``scenario.gains``)."""

    preset: str

    def __str__(self) -> str:
        return f"default of {self.preset}"


@dataclass(frozen=True)
class SameAs:
    """A default equal to the resolved value of another (earlier declared) parameter."""

    parameter: str

    def __str__(self) -> str:
        return f"= {self.parameter}"


class ParameterError(ConfigurationError):
    """A controller parameter is unknown or has a bad value.

    Attributes:
        key: the parameter's name.
        problem: what is wrong, without the name.
    """

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"{key}: {problem}")
        self.key = key
        self.problem = problem


def unknown_key_message(key: str, allowed: Iterable[str], what: str = "key") -> str:
    """``"unknown KEY; allowed: a, b, c (did you mean 'b'?)"`` with a close match from :mod:`difflib`."""
    names = sorted(allowed, key=str.lower)
    message = f"unknown {what}; allowed: {', '.join(names) if names else '(none)'}"
    close = difflib.get_close_matches(key, names, n=1, cutoff=0.6)
    if not close:  # case slips ("kp" for "Kp") score low in difflib
        close = [name for name in names if name.lower() == key.lower()][:1]
    return f"{message} (did you mean {close[0]!r}?)" if close else message


def type_name(value: Any) -> str:
    """How a message names the kind of ``value``: ``"a boolean"``, ``"an integer"``, ``"a number"``, ``"a string"``,
    ``"an array"``, ``"a table"``, else its type's name (the one rule of controller parameters and scenario files)."""
    if isinstance(value, (bool, np.bool_)):
        return "a boolean"
    if isinstance(value, numbers.Integral):
        return "an integer"
    if isinstance(value, numbers.Real):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "an array"
    if isinstance(value, Mapping):
        return "a table"
    return type(value).__name__


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _shape_text(shape: tuple[int | str, ...]) -> str:
    if not shape:
        return "scalar"
    return "(" + ", ".join(str(d) for d in shape) + ("," if len(shape) == 1 else "") + ")"


@dataclass(frozen=True)
class Parameter:
    """One controller parameter.

    Attributes:
        name: the keyword (and scenario-file key).
        kind: one of :data:`KINDS`: ``"gain"`` (symmetric positive definite: a scalar > 0, a
            diagonal of entries > 0, or a matrix), ``"number"``, ``"integer"``, ``"boolean"``,
            ``"choice"`` (a string of ``choices``), ``"object"`` (an instance of ``cls``; Python
            only, not settable from a file).
        default: the value when not given: a value, :data:`REQUIRED`, :class:`FromScenario`,
            :class:`SameAs` or :class:`FromPreset`. For a ``shared`` parameter, the default when
            ``scenario.gains`` lacks it.
        unit: SI unit, e.g. ``"N m s/rad"`` (empty: dimensionless or not a quantity).
        description: one line.
        shapes: accepted array shapes (symbolic, see the module docstring). For ``"number"`` the
            default ``((),)`` is a scalar; for ``"boolean"`` and ``"choice"``, array shapes also
            accepted instead of the flag or the string (an explicit array).
        low, high: bounds on every entry of a number (inclusive unless ``strict``).
        strict: ``low`` is exclusive (``> low``).
        finite: refuse infinite entries (``False``: ``inf`` allowed, e.g. "no cap").
        increasing: a pair must satisfy ``value[0] < value[1]``.
        optional: ``None`` is accepted (meaning "unset", see the description).
        choices: the strings a ``"choice"`` accepts.
        cls: the class an ``"object"`` must be an instance of.
        shared: taken from ``scenario.gains`` (the scenario file's ``[controller]`` keys) when
            the scenario has it; otherwise the preset's own default applies.
    """

    name: str
    kind: str
    default: Any
    unit: str = ""
    description: str = ""
    shapes: tuple[tuple[int | str, ...], ...] = ((),)
    low: float | None = None
    high: float | None = None
    strict: bool = False
    finite: bool = True
    increasing: bool = False
    optional: bool = False
    choices: tuple[str, ...] = ()
    cls: type | None = None
    shared: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"parameter {self.name!r}: kind {self.kind!r} is not one of {KINDS}")
        if self.kind == "object" and self.cls is None:
            raise ValueError(f"parameter {self.name!r}: an object parameter needs cls")

    # ------------------------------------------------------------------ checking
    def check(self, value: Any, n: int | None = None) -> Any:
        """The value, checked and normalized (float, int, bool, str, ``numpy`` array or object).

        Args:
            value: the value given.
            n: the number of joints, if known; ``"n"`` dimensions are checked only then.

        Raises:
            ParameterError: naming :attr:`name`.
        """
        if value is None:
            if self.optional:
                return None
            raise self._error("must be given (None is not accepted)")
        if self.kind == "object":
            assert self.cls is not None
            if not isinstance(value, self.cls):
                raise self._error(f"expected a {self.cls.__name__} (set from Python only), got {type_name(value)}")
            return value
        if self.kind == "boolean" and isinstance(value, (bool, np.bool_)):
            return bool(value)
        if self.kind == "choice" and isinstance(value, str):
            if value not in self.choices:
                raise self._error(f"{value!r} is not one of {', '.join(self.choices)}")
            return value
        if self.kind == "integer":
            if not (isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))):
                raise self._error(f"expected an integer, got {type_name(value)}")
            self._check_bounds(np.array([float(value)]), value)
            return int(value)
        numeric_shapes = self.shapes if self.kind in ("gain", "number") else tuple(s for s in self.shapes if s)
        if not numeric_shapes:
            expected = {"boolean": "a boolean (true or false)", "choice": f"one of {', '.join(self.choices)}"}
            raise self._error(f"expected {expected[self.kind]}, got {type_name(value)}")
        return self._check_array(value, numeric_shapes, n)

    def _error(self, problem: str) -> ParameterError:
        return ParameterError(self.name, problem)

    def _check_array(self, value: Any, shapes: tuple[tuple[int | str, ...], ...], n: int | None) -> Any:
        accepted = " or ".join(_shape_text(s) for s in shapes).replace("scalar", "a scalar")
        if isinstance(value, (str, bytes, Mapping, bool, np.bool_)) or not (
                _is_real(value) or isinstance(value, (list, tuple, np.ndarray))):
            if self.kind == "gain":
                raise self._error(f"a gain must be a number, an array or a matrix, got {type_name(value)}")
            raise self._error(f"expected numbers: {accepted}, got {type_name(value)}")
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise self._error(f"expected numbers of shape {accepted} (rows of equal length)") from None
        matching = [s for s in shapes if len(s) == array.ndim]
        if not matching:
            got = "a scalar" if array.ndim == 0 else f"an array of shape {array.shape}"
            raise self._error(f"expected {accepted}, got {got}")
        problems = [p for p in (self._shape_problem(array.shape, s, n) for s in matching) if p]
        if len(problems) == len(matching):
            raise self._error(problems[0])
        if np.isnan(array).any() or (self.finite and not np.isfinite(array).all()):
            raise self._error(f"must be finite, got {self._show(array)}")
        if self.kind == "gain":
            self._check_gain(array)
        else:
            self._check_bounds(array, value)
        if self.increasing and not (array.ndim == 1 and (np.diff(array) > 0).all()):
            raise self._error(f"must be increasing (low < high), got {self._show(array)}")
        return float(array) if array.ndim == 0 else array

    @staticmethod
    def _shape_problem(shape: tuple[int, ...], expected: tuple[int | str, ...], n: int | None) -> str:
        bound: dict[str, int] = {} if n is None else {"n": n}
        for axis, (size, dim) in enumerate(zip(shape, expected, strict=True)):
            if isinstance(dim, int):
                if size != dim:
                    return f"axis {axis} has {size} entries, expected {dim}"
            elif dim in bound and bound[dim] != size:
                if dim == "n" and n is not None:
                    what = f"has {shape[0]} entries" if len(shape) == 1 else "is a " + "x".join(map(str, shape)) + \
                        (" matrix" if len(shape) == 2 else " array")
                    return f"{what}, the robot has {n} joints"
                return f"shape {shape} is not {_shape_text(expected)}"
            else:
                bound[dim] = size
        return ""

    def _check_gain(self, array: np.ndarray) -> None:
        if array.ndim < 2:
            if (array <= 0).any():
                sign = "negative" if (array < 0).any() else "zero"
                raise self._error(f"{sign} gain {self._show(array)}; gains must be > 0 (positive definite)")
            return
        scale = max(1.0, float(np.abs(array).max()))
        if not np.allclose(array, array.T, rtol=1e-12, atol=1e-12 * scale):
            raise self._error("gain matrix is not symmetric")
        eig = np.linalg.eigvalsh(array)
        if eig[0] <= 0:
            raise self._error(f"gain matrix is not positive definite (eigenvalues {np.round(eig, 6).tolist()})")

    def _check_bounds(self, array: np.ndarray, value: Any) -> None:
        if self.low is not None:
            bad = (array <= self.low) if self.strict else (array < self.low)
            if bad.any():
                raise self._error(f"must be {'>' if self.strict else '>='} {self.low:g}, got {self._show(value)}")
        if self.high is not None and (array > self.high).any():
            raise self._error(f"must be <= {self.high:g}, got {self._show(value)}")

    @staticmethod
    def _show(value: Any) -> str:
        if isinstance(value, np.ndarray):
            return str(value.tolist()) if value.ndim else f"{float(value):g}"
        return repr(value) if isinstance(value, str) else str(value)

    # ------------------------------------------------------------------ documentation
    @property
    def type_text(self) -> str:
        """The kind and shape, e.g. ``"gain: scalar, (n,) or (n, n)"``."""
        if self.kind == "object":
            assert self.cls is not None
            text = f"`{self.cls.__name__}` (Python only)"
        elif self.kind == "number" and self.shapes == ((),):
            text = "number"
        elif self.kind in ("gain", "number"):
            shapes = [_shape_text(s) for s in self.shapes]
            text = f"{self.kind}: " + (" or ".join(shapes) if len(shapes) < 3 else
                                       ", ".join(shapes[:-1]) + " or " + shapes[-1])
        else:
            text = self.kind
            arrays = [s for s in self.shapes if s]
            if arrays:
                text += " or array " + " or ".join(_shape_text(s) for s in arrays)
        if self.optional:
            text += " or none"
        return text

    @property
    def bounds_text(self) -> str:
        """The bounds in words, e.g. ``"> 0, inf allowed"``."""
        if self.kind == "gain":
            return "positive definite"
        if self.kind == "choice":
            return "one of " + ", ".join(f"`{c}`" for c in self.choices)
        parts = []
        if self.low is not None and self.high is not None:
            parts.append(f"{'(' if self.strict else '['}{self.low:g}, {self.high:g}]")
        elif self.low is not None:
            parts.append(f"{'>' if self.strict else '>='} {self.low:g}")
        elif self.high is not None:
            parts.append(f"<= {self.high:g}")
        if self.increasing:
            parts.append("low < high")
        if self.kind in ("number",) and not self.finite:
            parts.append("inf allowed")
        return ", ".join(parts) or "-"

    @property
    def default_text(self) -> str:
        """The default as written in the docs tables."""
        default = self.default
        if default is REQUIRED:
            text = "required"
        elif isinstance(default, (FromScenario, SameAs, FromPreset)):
            text = f"`{default}`"
        elif default is None:
            text = "none"
        elif isinstance(default, str):
            text = f"`{default}`"
        elif isinstance(default, bool):
            text = "true" if default else "false"
        elif isinstance(default, (tuple, list)):
            text = "(" + ", ".join(f"{x:g}" for x in default) + ")"
        else:
            text = f"{default:g}"
        return f"`scenario.gains` ({text})" if self.shared else text


def check_values(parameters: Iterable[Parameter], values: Mapping[str, Any], n: int | None = None,
                 *, what: str = "parameter") -> dict[str, Any]:
    """Check ``values`` against ``parameters``: every key declared, every value valid.

    Returns:
        The checked, normalized values (only the keys given).

    Raises:
        ParameterError: an unknown key (listing the allowed names, with a close match) or a bad value.
    """
    declared = {p.name: p for p in parameters}
    out: dict[str, Any] = {}
    for key, value in values.items():
        if key not in declared:
            raise ParameterError(key, unknown_key_message(key, declared, what))
        out[key] = declared[key].check(value, n)
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def markdown_table(columns: Mapping[str, tuple[Parameter, ...]]) -> str:
    """A markdown table of parameters, one default column per preset.

    Args:
        columns: preset name -> its declaration; the declarations must name the same parameters
            in the same order (they may differ in their defaults).
    """
    names = list(columns)
    first = columns[names[0]]
    for name in names[1:]:
        if [p.name for p in columns[name]] != [p.name for p in first]:
            raise ValueError(f"presets {names[0]!r} and {name!r} declare different parameters")
    defaults = " | ".join(f"default (`{name}`)" for name in names) if len(names) > 1 else "default"
    lines = [f"| parameter | type | bounds | unit | {defaults} | description |",
             "| --- | --- | --- | --- | " + " | ".join("---" for _ in names) + " | --- |"]
    for i, p in enumerate(first):
        cells = [f"`{p.name}`", p.type_text, p.bounds_text, p.unit or "-",
                 *(columns[name][i].default_text for name in names), p.description]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


#: ``torque_limit``, declared by every joint-torque preset: the actuator limits the law is told ``(n,)`` [N m]; it
#: saturates its own command at them (the adaptive presets also stop integrating what the actuator cannot deliver,
#: ``docs/control-law.md``). Default: the scenario's
#: (:attr:`ffsr_pin.scenario.presets.Scenario.controller_torque_limits`: the nominal model's URDF effort limits when
#: the scenario's ``torque_limits`` is ``"urdf"``).
TORQUE_LIMIT = Parameter("torque_limit", "number", FromScenario("controller_torque_limits"), "N m",
                         "actuator limit of each torque: the law saturates its command there and does not wind up "
                         "(none: no limit)", shapes=((), ("n",)), optional=True, low=0.0, strict=True, finite=False)
