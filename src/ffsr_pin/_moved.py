"""The module names of ffsr-pin before its layers became folders, kept importable for one release.

``import ffsr_pin.robot`` (or ``from ffsr_pin.simulation import simulate``) still
works and gives the very module object of the new place
(``ffsr_pin.model.robot``, ``ffsr_pin.sim.loop``): one module under two names,
so ``isinstance`` checks, monkeypatching and pickles agree whichever name is
used. The finder is installed first on ``sys.meta_path`` by ``ffsr_pin``'s
``__init__``, so an old dotted name never loads a second copy of a module.
New code imports the new names; these go in the release after next.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
from types import ModuleType

#: Old name -> new name, both relative to ``ffsr_pin``. A package maps its submodules by prefix.
MOVED: dict[str, str] = {
    "configuration": "dynamics.configuration",
    "reduction": "dynamics.reduction",
    "wrenches": "dynamics.wrenches",
    "backend": "dynamics.backend",
    "kernel": "dynamics.kernel",
    "urdf_reading": "model.urdf_reading",
    "robot": "model.robot",
    "description": "model.description",
    "scaling": "model.scaling",
    "check": "model.check",
    "controllers": "control",
    "task_space.config": "scenario.files.task",
    "task_space": "control.task_space",
    "metrics": "analysis.metrics",
    "tables": "analysis.tables",
    "plots": "analysis.plots",
    "target": "sim.target",
    "capture": "sim.capture",
    "events": "sim.events",
    "plant": "sim.plant",
    "simulation": "sim.loop",
    "batch": "sim.batch",
    "scenarios": "scenario.presets",
    "perturbation": "scenario.perturbation",
    "config": "scenario.files.reader",
    "event_config": "scenario.files.events",
    "_toml": "scenario.files.values",
}

_PREFIX = "ffsr_pin."


def new_name(old: str) -> str | None:
    """The current dotted name (``ffsr_pin.``-relative) of an old one, or ``None`` when it did not move.

    The longest moved prefix decides: ``task_space.config`` -> ``scenario.files.task``,
    ``task_space.paths`` -> ``control.task_space.paths``.
    """
    parts = old.split(".")
    for k in range(len(parts), 0, -1):
        head = ".".join(parts[:k])
        if head in MOVED:
            return ".".join([MOVED[head], *parts[k:]])
    return None


class _AliasLoader(importlib.abc.Loader):
    """Loads an old name as the module of its new name (the same object in ``sys.modules``)."""

    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return None  # a placeholder; exec_module puts the real module in its place

    def exec_module(self, module: ModuleType) -> None:
        # The import system returns whatever sys.modules holds under the name after exec_module.
        sys.modules[module.__name__] = importlib.import_module(self.target)


class _AliasFinder(importlib.abc.MetaPathFinder):
    """Finds ``ffsr_pin.<old name>`` and hands it to an :class:`_AliasLoader`."""

    def find_spec(self, fullname: str, path: object = None,
                  target: object = None) -> importlib.machinery.ModuleSpec | None:
        if not fullname.startswith(_PREFIX):
            return None
        new = new_name(fullname[len(_PREFIX):])
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(_PREFIX + new))


def install() -> None:
    """Put the finder first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _AliasFinder())
