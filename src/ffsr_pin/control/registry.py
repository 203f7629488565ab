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

Controllers from anywhere (:func:`resolve_controller`): wherever a preset name is taken
(``scenario.controller``, a scenario file's ``[controller] name``, ``ffsr-pin --controller(s)``), a
reference ``module:Class`` or ``path/to/file.py:Class`` loads the module or file and registers what it
names, and an installed package offers presets through the entry-point group :data:`ENTRY_POINT_GROUP`.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from types import ModuleType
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
    return ConfigurationError(f"unknown controller {name!r}; available: {', '.join(available_controllers())} "
                              "(or module:Class, path/to/file.py:Class)")


def resolve_parameters(name: str, scenario: Any, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Every declared parameter of preset ``name``, checked: the override, else ``scenario.gains`` (shared
    parameters), else the declared default.

    Raises:
        ConfigurationError: unknown preset.
        ParameterError: an unknown keyword or a bad value (naming it); an unknown key in
            ``scenario.gains`` (named ``gains.KEY``).
    """
    name = resolve_controller(name)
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
    return CONTROLLERS[resolve_controller(name)](scenario, **values)


# --------------------------------------------------------------------- controllers from anywhere
#: The entry-point group through which an installed package offers presets: ``name = "pkg.module:Object"``.
ENTRY_POINT_GROUP = "ffsr_pin.controllers"
#: Environment variable listing references (separated by ``;``: ``:`` is part of a reference) that every process
#: loads when it meets a name it does not know; :func:`resolve_controller` appends to it, so that Dask workers
#: started later know them (a remote cluster's workers need it set, or the package installed).
REFERENCES_VARIABLE = "FFSR_PIN_CONTROLLERS"
_SEPARATOR = ";"
#: reference as written (file paths absolute) -> the registered name it resolved to.
_RESOLVED: dict[str, str] = {}


def is_reference(name: str) -> bool:
    """``name`` names an object in a module or file (``module:Object``, ``path/to/file.py:Object``)."""
    return ":" in name


def _absolute(reference: str, base_dir: str | os.PathLike[str] | None) -> tuple[str, str, bool]:
    """``(where, attribute, is_file)`` of ``reference``, a file path made absolute against ``base_dir``."""
    where, _, attribute = reference.rpartition(":")
    if not where or not attribute.isidentifier():
        raise ConfigurationError(f"controller {reference!r}: expected NAME, module:Class or path/to/file.py:Class")
    is_file = where.endswith(".py") or "/" in where or os.sep in where
    if is_file:
        path = Path(where).expanduser()
        if not path.is_absolute():
            path = Path(base_dir if base_dir is not None else os.getcwd()) / path
        where = str(path.resolve())
    return where, attribute, is_file


def _import(where: str, is_file: bool, reference: str) -> ModuleType:
    if not is_file:
        try:
            return importlib.import_module(where)
        except ImportError as error:
            raise ConfigurationError(f"controller {reference!r}: cannot import module {where!r} ({error})") from None
    if not os.path.isfile(where):
        raise ConfigurationError(f"controller {reference!r}: no such file {where}")
    digest = hashlib.sha1(where.encode()).hexdigest()[:10]
    module_name = f"_ffsr_pin_controller_{Path(where).stem}_{digest}"  # one module per file, whoever loads it
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.spec_from_file_location(module_name, where)
    if spec is None or spec.loader is None:
        raise ConfigurationError(f"controller {reference!r}: {where} is not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module  # before executing: dataclasses and pickling look the module up
    try:
        spec.loader.exec_module(module)
    except Exception as error:
        del sys.modules[module_name]
        raise ConfigurationError(f"controller {reference!r}: importing {where} failed: "
                                 f"{type(error).__name__}: {error}") from error
    return module


def _same_class(a: Any, b: type) -> bool:
    """``a`` is ``b``, or the class of the same name defined in the same file (imported under two names)."""
    if a is b:
        return True
    if not isinstance(a, type) or a.__qualname__ != b.__qualname__:
        return False
    files = [getattr(sys.modules.get(c.__module__), "__file__", None) for c in (a, b)]
    return None not in files and os.path.realpath(files[0]) == os.path.realpath(files[1])  # type: ignore[arg-type]


def _register_object(obj: Any, module: ModuleType, reference: str) -> str:
    """The registered name of ``obj`` (from ``module``), registering it when it is a class with ``from_scenario``.

    Accepted: a factory already registered with :func:`register_controller` (the module registered it on import);
    a :class:`~ffsr_pin.control.base.Controller` subclass with a classmethod ``from_scenario(scenario,
    **parameters)`` (its parameters declared in a class attribute ``PARAMETERS``, a tuple of
    :class:`~ffsr_pin.control.parameters.Parameter`), registered under its ``name``; a Controller subclass whose
    ``name`` the module registered a preset under.
    """
    for name, factory in CONTROLLERS.items():
        if factory is obj:
            return name
    if isinstance(obj, type) and issubclass(obj, Controller):
        name = obj.name if obj.name != Controller.name else obj.__name__
        build = getattr(obj, "from_scenario", None)
        if callable(build):
            existing = CONTROLLERS.get(name)
            if existing is not None and _same_class(getattr(existing, "controller_class", None), obj):
                return name  # the same file under another name (module:Class and file.py:Class): registered once
            if existing is not None:
                raise ConfigurationError(f"controller {reference!r}: its name {name!r} is already a registered "
                                         f"preset; give the class another `name`")
            parameters = getattr(obj, "PARAMETERS", None)

            def factory(scenario: Any, **values: Any) -> Controller:
                return build(scenario, **values)

            factory.controller_class = obj  # type: ignore[attr-defined]
            register_controller(name, None if parameters is None else tuple(parameters))(factory)
            return name
        registered = CONTROLLERS.get(name)
        if registered is not None and getattr(registered, "__module__", None) == module.__name__:
            return name
        raise ConfigurationError(
            f"controller {reference!r}: class {obj.__name__} has no classmethod from_scenario(scenario, "
            f"**parameters) and its module registers no preset named {name!r} (register_controller); "
            "see docs/tutorials/own-controller.md")
    raise ConfigurationError(f"controller {reference!r}: {getattr(obj, '__name__', type(obj).__name__)} is not a "
                             "Controller class nor a factory registered with register_controller")


def resolve_controller(name: str, base_dir: str | os.PathLike[str] | None = None) -> str:
    """The registered name of controller ``name``, loading it first when it is not registered yet.

    ``name`` is a registered preset (``robust``), a reference ``module:Class`` (imported) or
    ``path/to/file.py:Class`` (relative to ``base_dir``, default the working directory; loaded once per file),
    or the name of an entry point of group :data:`ENTRY_POINT_GROUP` of an installed package. A loaded
    reference is added to ``$FFSR_PIN_CONTROLLERS``, so that processes started afterwards (campaign workers)
    resolve the same names.

    Raises:
        ConfigurationError: an unknown name (listing the registered ones), a module or file that cannot be
            imported, an object that is not a controller class or registered factory.
    """
    if name in CONTROLLERS:
        return name
    if not is_reference(name):
        _load_from_environment()
        if name in CONTROLLERS:
            return name
        raise _unknown(name)
    where, attribute, is_file = _absolute(name, base_dir)
    key = f"{where}:{attribute}"
    if key in _RESOLVED:
        return _RESOLVED[key]
    module = _import(where, is_file, name)
    if not hasattr(module, attribute):
        raise ConfigurationError(f"controller {name!r}: {where} defines no {attribute!r}")
    registered = _register_object(getattr(module, attribute), module, name)
    _RESOLVED[key] = registered
    known = _environment_references()
    if key not in known:
        os.environ[REFERENCES_VARIABLE] = _SEPARATOR.join([*known, key])
    return registered


def load_entry_points() -> list[str]:
    """Register the presets that installed packages offer (entry-point group :data:`ENTRY_POINT_GROUP`, each
    ``name = "package.module:Object"``) under the entry points' names; the names registered.

    Raises:
        ConfigurationError: an entry point that cannot be loaded (naming it and its package).
    """
    from importlib.metadata import entry_points

    names = []
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        if entry.name not in CONTROLLERS:
            try:
                registered = resolve_controller(entry.value)
            except ConfigurationError as error:
                package = entry.dist.name if entry.dist is not None else "an installed package"
                raise ConfigurationError(f"entry point {entry.name!r} of {package} ({ENTRY_POINT_GROUP}): "
                                         f"{error}") from None
            if registered != entry.name:  # the entry point's name is the one users type
                CONTROLLERS[entry.name], PARAMETERS[entry.name] = CONTROLLERS[registered], PARAMETERS[registered]
        names.append(entry.name)
    return names


def _load_from_environment() -> None:
    """Load the entry points of :data:`ENTRY_POINT_GROUP` and the references of ``$FFSR_PIN_CONTROLLERS``."""
    load_entry_points()
    for reference in _environment_references():
        if reference not in _RESOLVED:
            resolve_controller(reference)


def _environment_references() -> list[str]:
    """The references of ``$FFSR_PIN_CONTROLLERS`` (entries that are not ``where:Object`` are ignored)."""
    return [r.strip() for r in os.environ.get(REFERENCES_VARIABLE, "").split(_SEPARATOR) if is_reference(r.strip())]


def describe_presets(names: list[str] | None = None) -> str:
    """Plain text for ``ffsr-pin controllers``: each preset (default: every registered one), where it comes from,
    and its declared parameters (unit, type and bounds, default, description), at most 100 columns wide."""
    import textwrap

    blocks = []
    for name in [resolve_controller(name) for name in (names if names is not None else available_controllers())]:
        factory = CONTROLLERS[name]
        origin = next((reference for reference, registered in _RESOLVED.items() if registered == name), None)
        origin = origin or getattr(getattr(factory, "controller_class", factory), "__module__", "?")
        lines = [f"{name}  ({origin})"]
        parameters = PARAMETERS[name]
        if parameters is None:
            lines.append("    parameters not declared (passed to the factory unchecked)")
        for p in parameters or ():
            shared = "; shared: [controller]\0" + p.name if p.shared else ""  # NUL: no line break there
            unit = f" [{p.unit}]" if p.unit else ""
            default = p.default_text
            if p.shared:  # "`scenario.gains` (20)": the [controller] key says where it comes from
                default = default.removeprefix("`scenario.gains` (").removesuffix(")")
            bounds = "" if p.bounds_text == "-" else ", " + p.bounds_text
            text = f"{p.name}{unit}  {p.type_text}{bounds}; default {default}{shared}".replace("`", "")
            lines += [line.replace("\0", " ") for line in textwrap.wrap(text, 98, initial_indent="  ",
                                                                          subsequent_indent="      ")]
            lines += textwrap.wrap(p.description, 96, initial_indent="      ", subsequent_indent="      ")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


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
