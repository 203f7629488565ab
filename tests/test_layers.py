"""The package's import graph: every import runs down a declared layer order, and there is no circle.

The graph is read from the source with ``ast`` (every ``import`` statement, also
those inside functions and under ``TYPE_CHECKING``: a lazy import is still a
dependency). A module may import modules of its own layer or of a layer
below it, never above; and no chain of imports leads back to where it started.
The layers are those of ``docs/api.md``, whose sections are checked to list
the modules in the same order.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import ffsr_pin

PACKAGE = Path(ffsr_pin.__file__).resolve().parent
API_DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"

#: Bottom to top: one line per folder (the ground modules sit at the package root). A name covers a module
#: and, for a package, every module in it ("" is ``ffsr_pin`` itself).
LAYERS: list[tuple[str, list[str]]] = [
    ("ground", ["exceptions", "validation", "trajectories", "disturbances", "results", "_moved"]),
    ("dynamics", ["dynamics"]),
    ("model", ["model"]),
    ("control", ["control"]),
    ("analysis", ["analysis"]),
    ("sim", ["sim"]),
    ("planning", ["planning"]),
    ("scenario", ["scenario"]),
    ("faces", ["viz", "campaign", "cli", ""]),
]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """``module -> modules of the package it imports`` (names relative to ``ffsr_pin``; ``""`` is the package).

    ``from P import a`` is an edge to the module ``P.a`` when there is one, else to ``P`` itself.
    """
    files = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        package = [p for p in (name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]) if p]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    module = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else []))
                elif node.module == "ffsr_pin" or (node.module or "").startswith("ffsr_pin."):
                    module = (node.module or "").removeprefix("ffsr_pin").lstrip(".")
                else:
                    continue
                for alias in node.names:
                    submodule = ".".join(filter(None, [module, alias.name]))
                    targets.add(submodule if submodule in files else module)
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name == "ffsr_pin" or alias.name.startswith("ffsr_pin."):
                        targets.add(alias.name.removeprefix("ffsr_pin").lstrip("."))
        graph[name] = {t for t in targets if t in files and t != name}
    return graph


def layer_of(module: str) -> int:
    """Index of the layer holding ``module`` (the longest declared prefix)."""
    best, index = -1, -1
    for i, (_, names) in enumerate(LAYERS):
        for name in names:
            covers = module == name or (name and module.startswith(name + "."))
            if covers and len(name) > best:
                best, index = len(name), i
    return index


def test_every_module_has_a_layer() -> None:
    missing = sorted(m or "ffsr_pin" for m in import_graph() if layer_of(m) < 0)
    assert not missing, f"modules without a declared layer (add them to LAYERS and docs/api.md): {missing}"


def test_no_import_runs_up_the_layers() -> None:
    graph = import_graph()
    upward = [f"{m or 'ffsr_pin'} ({LAYERS[layer_of(m)][0]}) imports {t} ({LAYERS[layer_of(t)][0]})"
              for m, targets in sorted(graph.items()) for t in sorted(targets) if layer_of(t) > layer_of(m)]
    assert not upward, "imports running up the layers:\n" + "\n".join(upward)


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (a list of modules, first == last), or ``None``."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for target in sorted(graph.get(node, ())):
            if state.get(target) == 1:
                return path[path.index(target):] + [target]
            if target not in state and (cycle := visit(target)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)) is not None:
            return cycle
    return None


def test_the_import_graph_has_no_circle() -> None:
    cycle = find_cycle(import_graph())
    assert cycle is None, "import circle: " + " -> ".join(m or "ffsr_pin" for m in cycle or [])


@pytest.mark.parametrize(("graph", "circle"), [
    ({"a": {"b"}, "b": {"c"}, "c": set()}, False),
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, True),
    ({"a": {"a2"}, "a2": set(), "b": {"a", "b2"}, "b2": {"b"}}, True),
])
def test_the_circle_finder_finds_circles(graph: dict[str, set[str]], circle: bool) -> None:
    found = find_cycle(graph)
    assert (found is not None) is circle
    if found is not None:
        assert found[0] == found[-1] and all(b in graph[a] for a, b in zip(found, found[1:], strict=False))


def test_the_graph_sees_lazy_and_absolute_imports() -> None:
    """The reader is not blind: imports inside functions and ``ffsr_pin.``-absolute ones are edges."""
    graph = import_graph()
    assert "scenario.files.reader" in graph["campaign.scenario"]  # inside resolve_scenario
    assert "sim.loop" in graph["scenario.presets"]  # inside Scenario.run
    assert "scenario.files.task" in graph["scenario.files.reader"]


def test_api_doc_lists_the_modules_in_layer_order() -> None:
    """docs/api.md's sections read bottom-up like LAYERS: a module listed later is never in a lower layer."""
    listed = re.findall(r"^::: ffsr_pin\.([\w.]+)$", API_DOC.read_text(encoding="utf-8"), re.M)
    assert listed, "no modules in docs/api.md"
    layers = [layer_of(m) for m in listed]
    out_of_order = [f"{a} after {b}" for a, b, la, lb in zip(listed[1:], listed, layers[1:], layers, strict=False)
                    if la < lb]
    assert not out_of_order, f"docs/api.md lists a lower layer after a higher one: {out_of_order}"
    assert -1 not in layers, [m for m, la in zip(listed, layers, strict=True) if la < 0]
