"""The floors of the house (issue 21): rooms of a bounded size, a short package root, no private name crossing
modules.

Read from the source with ``ast``, like the layer test (tests/test_layers.py): no source file of the package
(Python or C++) over :data:`MAX_FILE_LINES` lines; no function body over :data:`MAX_BODY_LINES` lines, from its
first statement after the docstring to its last line; at most :data:`MAX_ROOT_MODULES` modules at the package
root (``__init__`` included; a subpackage is a folder, not a root module); and no module importing a private
(underscore) name from another, or reading a private attribute of an object that is not its own (``self``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import ffsr_pin

PACKAGE = Path(ffsr_pin.__file__).resolve().parent
MAX_FILE_LINES = 600
MAX_BODY_LINES = 60
MAX_ROOT_MODULES = 12
SOURCE_SUFFIXES = (".py", ".cpp", ".hpp", ".h")


def sources(root: Path = PACKAGE) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.suffix in SOURCE_SUFFIXES and p.is_file())


def long_files(root: Path = PACKAGE, limit: int = MAX_FILE_LINES) -> list[str]:
    """``"path: N lines"`` of every source file of ``root`` over ``limit`` lines."""
    counts = {p: len(p.read_text(encoding="utf-8").splitlines()) for p in sources(root)}
    return [f"{p.relative_to(root)}: {n} lines" for p, n in counts.items() if n > limit]


def body_lines(function: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines of ``function``'s body, from its first statement after the docstring to its last line."""
    body = function.body
    first = body[0]
    is_docstring = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(
        first.value.value, str)
    if is_docstring and len(body) > 1:
        first = body[1]
    return (function.end_lineno or function.lineno) - first.lineno + 1


def long_functions(root: Path = PACKAGE, limit: int = MAX_BODY_LINES) -> list[str]:
    """``"path:line name: N lines"`` of every function (methods and nested ones too) whose body is over ``limit``."""
    found = []
    for path in (p for p in sources(root) if p.suffix == ".py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and (n := body_lines(node)) > limit:
                found.append(f"{path.relative_to(root)}:{node.lineno} {node.name}: {n} lines")
    return found


def root_modules(root: Path = PACKAGE) -> list[str]:
    return sorted(p.stem for p in root.glob("*.py"))


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_crossings(root: Path = PACKAGE) -> list[str]:
    """Every private name a module takes from another: ``from .m import _x``, and ``obj._x`` (``obj`` not
    ``self`` or ``cls``) where the module neither defines nor assigns ``_x`` itself (a private attribute of
    another module's object)."""
    found = []
    for path in (p for p in sources(root) if p.suffix == ".py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        own = set()  # every name this module defines or assigns, as a name or as an attribute
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                own.add(node.name)
            elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
                own.add(node.attr)
            elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                own.add(node.id)
        where = path.relative_to(root)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                found += [f"{where}:{node.lineno} imports {node.module}.{a.name}" for a in node.names
                          if private(a.name) and a.name != "_moved"]  # _moved: the package's shim of old names
            elif (isinstance(node, ast.Attribute) and private(node.attr) and node.attr not in own
                  and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
                found.append(f"{where}:{node.lineno} reads {ast.unparse(node.value)}.{node.attr}")
    return found


def test_no_source_file_is_over_600_lines() -> None:
    found = long_files()
    assert not found, f"source files over {MAX_FILE_LINES} lines:\n" + "\n".join(found)


def test_no_function_body_is_over_60_lines() -> None:
    found = long_functions()
    assert not found, f"function bodies over {MAX_BODY_LINES} lines (docstring excluded):\n" + "\n".join(found)


def test_the_package_root_holds_at_most_12_modules() -> None:
    modules = root_modules()
    assert len(modules) <= MAX_ROOT_MODULES, f"{len(modules)} modules at the package root: {modules}"


def test_no_private_name_crosses_modules() -> None:
    found = private_crossings()
    assert not found, "private names taken from another module:\n" + "\n".join(found)


def test_the_measures_see_what_they_measure(tmp_path: Path) -> None:
    """The readers are not blind: a long file, a long body (its docstring not counted), a private import and a
    private attribute of another object are found in a package written for the purpose; the short ones are not."""
    docstring = '    """' + "\n".join(["doc"] * 10) + '"""\n'
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_BODY_LINES))
    (tmp_path / "rooms.py").write_text(
        f"def at_the_floor():\n{docstring}{body}\n\ndef over_it():\n{docstring}{body}    return x0\n", encoding="utf-8")
    (tmp_path / "big.cpp").write_text("int x;\n" * (MAX_FILE_LINES + 1), encoding="utf-8")
    (tmp_path / "small.cpp").write_text("int x;\n" * MAX_FILE_LINES, encoding="utf-8")
    (tmp_path / "user.py").write_text("from .rooms import _hidden\n\n\ndef f(plant):\n    plant._own = 1\n"
                                      "    return plant._flat, plant._own, _hidden\n\n\n"
                                      "class C:\n    def g(self):\n        return self._mine\n", encoding="utf-8")
    assert long_functions(tmp_path) == [f"rooms.py:{MAX_BODY_LINES + 14} over_it: {MAX_BODY_LINES + 1} lines"]
    assert long_files(tmp_path) == [f"big.cpp: {MAX_FILE_LINES + 1} lines"]
    assert root_modules(tmp_path) == ["rooms", "user"]
    assert private_crossings(tmp_path) == ["user.py:1 imports rooms._hidden", "user.py:6 reads plant._flat"]
