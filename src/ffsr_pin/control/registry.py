"""Named controller presets: ``name -> factory(scenario, **parameters) -> Controller``.

Control-law modules register their presets here with :func:`register_controller`
at import (``ffsr_pin.control`` imports them all), and
:meth:`ffsr_pin.scenario.presets.Scenario.controller` builds them by name.

A preset declares its parameters once (a tuple of
:class:`~ffsr_pin.control.parameters.Parameter`). :func:`build_controller`
refuses a keyword the preset does not declare, checks every value, resolves the
defaults (an override, else ``scenario.gains`` for a shared parameter, else the
declared default) and calls the factory with every declared parameter. The
scenario-file reader and the docs tables use the same declarations
(:data:`PARAMETERS`, :func:`shared_gains`).

A factory registered without ``parameters`` receives the overrides unchecked
(and cannot take gains from a scenario file's ``[controller]`` table).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from ..exceptions import ConfigurationError
from .base import Controller
from .parameters import (
    GAIN_SHAPES,
    PAPER_GAINS,
    REQUIRED,
    TORQUE_LIMIT,
    FromScenario,
    Parameter,
    ParameterError,
    SameAs,
    markdown_table,
    unknown_key_message,
)

ControllerFactory = Callable[..., Controller]
#: name -> factory(scenario, **parameters)
CONTROLLERS: dict[str, ControllerFactory] = {}
#: name -> the preset's declared parameters (``None``: undeclared, overrides passed unchecked)
PARAMETERS: dict[str, tuple[Parameter, ...] | None] = {}

#: What "one meaning" of a shared gain fixes. Not the default, and not ``optional``: a preset may
#: default a shared gain to none and derive it (``robust``'s eta from its learning_rate).
_SHARED_FIELDS = ("kind", "unit", "shapes", "low", "high", "strict", "finite", "increasing", "choices")


def register_controller(name: str, parameters: tuple[Parameter, ...] | None = None
                        ) -> Callable[[ControllerFactory], ControllerFactory]:
    """Decorator registering a controller factory under ``name``.

    Args:
        name: the preset's name.
        parameters: its declared parameters; the factory is then called with every one of
            them, checked and resolved (see :func:`build_controller`).

    Raises:
        ValueError: a parameter declared differently by another preset where one of them is shared
            (a shared gain has one meaning in ``scenario.gains``, and no option reuses its name for
            another).
    """
    if parameters is not None:
        names = [p.name for p in parameters]
        if len(set(names)) != len(names):
            raise ValueError(f"controller {name!r} declares a parameter twice: {names}")
        known = shared_gains()
        declared = {q.name: q for other in PARAMETERS.values() for q in other or ()}
        for p in parameters:
            # A shared gain has one meaning: any preset declaring a parameter of that name (shared or its own
            # option) declares the same kind, unit, shapes and bounds (the defaults may differ).
            other = known.get(p.name) or (declared.get(p.name) if p.shared else None)
            if other is not None and any(getattr(p, f) != getattr(other, f) for f in _SHARED_FIELDS):
                raise ValueError(f"controller {name!r}: parameter {p.name!r} is declared differently by another "
                                 f"preset, where it is a shared gain (one name, one meaning)")

    def decorate(factory: ControllerFactory) -> ControllerFactory:
        CONTROLLERS[name] = factory
        PARAMETERS[name] = None if parameters is None else tuple(parameters)
        return factory

    return decorate


def available_controllers() -> list[str]:
    """Sorted names of every registered preset."""
    return sorted(CONTROLLERS)


def shared_gains() -> dict[str, Parameter]:
    """The shared gains of every registered preset (the keys a scenario file's ``[controller]`` table
    accepts, stored in ``scenario.gains``), by name."""
    gains: dict[str, Parameter] = {}
    for name in CONTROLLERS:  # registration order
        for p in PARAMETERS.get(name) or ():
            if p.shared:
                gains.setdefault(p.name, p)
    return gains


def _unknown(name: str) -> ConfigurationError:
    return ConfigurationError(f"unknown controller {name!r}; available: {', '.join(available_controllers())}")


def resolve_parameters(name: str, scenario: Any, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Every declared parameter of preset ``name``, checked: the override, else ``scenario.gains`` (shared
    parameters), else the declared default.

    Raises:
        ConfigurationError: unknown preset.
        ParameterError: an unknown keyword or a bad value (naming it); an unknown key in
            ``scenario.gains`` (named ``gains.KEY``).
    """
    if name not in CONTROLLERS:
        raise _unknown(name)
    parameters = PARAMETERS[name]
    if parameters is None:
        return dict(overrides)
    declared = {p.name: p for p in parameters}
    for key in overrides:
        if key not in declared:
            raise ParameterError(key, unknown_key_message(key, declared, f"parameter of controller {name!r}"))
    gains = dict(getattr(scenario, "gains", {}) or {})
    allowed_gains = shared_gains()
    for key in gains:
        if key not in allowed_gains:
            raise ParameterError(f"gains.{key}", unknown_key_message(key, allowed_gains, "gain in scenario.gains"))
    n = scenario.robot.n
    values: dict[str, Any] = {}
    for p in parameters:
        if p.name in overrides:
            values[p.name] = p.check(overrides[p.name], n)
        elif p.shared and p.name in gains:
            try:
                values[p.name] = p.check(gains[p.name], n)
            except ParameterError as error:
                raise ParameterError(f"gains.{p.name}", error.problem) from None
        elif isinstance(p.default, SameAs):
            values[p.name] = values[p.default.parameter]
        elif isinstance(p.default, FromScenario):
            values[p.name] = p.check(getattr(scenario, p.default.attribute), n)
        elif p.default is REQUIRED:
            raise ParameterError(p.name, f"required by controller {name!r}")
        else:
            values[p.name] = p.default
    return values


def build_controller(name: str, scenario: Any, **overrides: Any) -> Controller:
    """A fresh controller of preset ``name`` for ``scenario``.

    Raises:
        ConfigurationError: unknown name (the message lists the available ones).
        ParameterError: an override the preset does not declare (the message lists the declared
            ones), or a bad value (named).
    """
    values = resolve_parameters(name, scenario, overrides)
    return CONTROLLERS[name](scenario, **values)


def parameter_tables() -> str:
    """The markdown tables of every declared preset's parameters (``docs/controllers.md``), presets that
    declare the same parameters grouped in one table with a default column each."""
    groups: dict[tuple[str, ...], dict[str, tuple[Parameter, ...]]] = {}
    for name in CONTROLLERS:  # registration order: the library's presets first
        parameters = PARAMETERS[name]
        if parameters is not None:
            groups.setdefault(tuple(p.name for p in parameters), {})[name] = parameters
    blocks = []
    for columns in groups.values():
        title = ", ".join(f"`{name}`" for name in columns)
        blocks.append(f"### {title}\n\n{markdown_table(columns)}")
    return "\n\n".join(blocks)


def gains_table() -> str:
    """The markdown table of the shared gains (``docs/cli.md``: the keys of ``[controller]``) with the
    presets that use each."""
    gains = shared_gains()
    lines = ["| key | type | bounds | unit | default | used by | description |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for key, p in gains.items():
        users = [name for name in CONTROLLERS if any(q.name == key and q.shared for q in PARAMETERS[name] or ())]
        default = p.default_text.removeprefix("`scenario.gains` (").removesuffix(")")
        cells = [f"`{key}`", p.type_text, p.bounds_text, p.unit or "-", default,
                 ", ".join(f"`{u}`" for u in users), p.description]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


#: The generated blocks of the docs: (file relative to the repository, marker name, generator).
DOC_TABLES: tuple[tuple[str, str, Callable[[], str]], ...] = (
    ("docs/controllers.md", "controller-parameters", parameter_tables),
    ("docs/cli.md", "controller-gains", gains_table),
)


def generated_block(marker: str, body: str) -> str:
    """``body`` between the ``<!-- BEGIN generated: marker -->`` and ``<!-- END generated: marker -->`` lines."""
    return (f"<!-- BEGIN generated: {marker} (ffsr_pin.control.registry; edit the declarations, not this) -->\n"
            f"{body}\n<!-- END generated: {marker} -->")


def update_docs(root: str) -> list[str]:
    """Rewrite the generated tables of :data:`DOC_TABLES` under repository ``root``; the files changed.

    ``python -c "from ffsr_pin.control.registry import update_docs; update_docs('.')"``
    """
    import re
    from pathlib import Path

    changed = []
    for name, marker, make in DOC_TABLES:
        path = Path(root) / name
        text = path.read_text(encoding="utf-8")
        pattern = re.compile(rf"<!-- BEGIN generated: {re.escape(marker)}[^\n]*-->\n.*?<!-- END generated: "
                             rf"{re.escape(marker)} -->", re.S)
        new = pattern.sub(generated_block(marker, make()).replace("\\", "\\\\"), text)  # escaped: tables hold "\\|"
        if new != text:
            temporary = path.with_name(path.name + ".tmp")
            temporary.write_text(new, encoding="utf-8")
            temporary.replace(path)  # atomic: a reader never sees half a file
            changed.append(name)
    return changed


# --------------------------------------------------------------------- the baselines
def _gain(name: str, unit: str, description: str, default: Any = None) -> Parameter:
    return Parameter(name, "gain", PAPER_GAINS[name] if default is None else default, unit, description,
                     shapes=GAIN_SHAPES, shared=True)


#: ``pd``: :class:`~ffsr_pin.control.baselines.PDController`.
PD_PARAMETERS: tuple[Parameter, ...] = (
    _gain("Kp", "N m/rad", "proportional gain K_p"),
    _gain("Kd", "N m s/rad", "derivative gain K_d"),
    TORQUE_LIMIT,
)

#: ``computed_torque``: :class:`~ffsr_pin.control.baselines.ComputedTorqueController` on ``scenario.nominal``.
COMPUTED_TORQUE_PARAMETERS: tuple[Parameter, ...] = (
    _gain("Lambda", "1/s", "sliding-surface gain Lambda of s = de + Lambda e"),
    _gain("Kd", "N m s/rad", "derivative gain K_d"),
    _gain("Kv", "N m s/rad", "feedback gain K_v on s (default: K_d)", default=SameAs("Kd")),
    TORQUE_LIMIT,
)


@register_controller("pd", PD_PARAMETERS)
def _pd(scenario: Any, *, Kp: Any, Kd: Any, torque_limit: Any) -> Controller:
    from .baselines import PDController

    return PDController(scenario.robot.n, Kp=Kp, Kd=Kd, torque_limit=torque_limit)


@register_controller("computed_torque", COMPUTED_TORQUE_PARAMETERS)
def _computed_torque(scenario: Any, *, Lambda: Any, Kd: Any, Kv: Any, torque_limit: Any) -> Controller:
    from .baselines import ComputedTorqueController

    return ComputedTorqueController(scenario.nominal, Lambda=Lambda, Kv=Kv, torque_limit=torque_limit)
