"""Docs that stay true (``benchmarks/docs_numbers.py``): the generated blocks of the docs are what the code
prints now, and the scenario-file key list names every key the readers accept."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import docs_numbers
import pytest

from ffsr_pin.scenario.files import reader, schema

ROOT = Path(__file__).resolve().parents[1]


def accepted_keys(monkeypatch: pytest.MonkeyPatch) -> dict[str, set[str]]:
    """``table -> keys its reader accepts``, recorded while every example file is read (every table goes through
    the schema's one reader)."""
    seen: dict[str, set[str]] = {}
    original = schema.check_table

    def record(value: Any, key: str, ctx: Any, allowed: tuple[str, ...]) -> Any:
        seen.setdefault(re.sub(r"\[\d+\]", "", key) or "(top level)", set()).update(allowed)
        return original(value, key, ctx, allowed)

    monkeypatch.setattr(schema, "check_table", record)
    for path in sorted((ROOT / "examples").glob("*.toml")):
        reader.load_spec(path)
    return seen


def test_the_key_list_names_every_key_the_readers_accept(monkeypatch: pytest.MonkeyPatch) -> None:
    block = docs_numbers.scenario_keys()
    keys = accepted_keys(monkeypatch)
    for table in ("(top level)", "robot", "simulation", "task", "task.path", "target", "event"):
        assert table in keys, f"no example file has a {table} table"
    missing = {f"{table}.{key}" for table, names in keys.items() for key in names
               if not re.search(rf"(^|[^A-Za-z_]){re.escape(key)}([^A-Za-z_]|$)", block, flags=re.M)}
    assert not missing, f"keys the readers accept but the generated key list does not name: {sorted(missing)}"
    for table in ("[task]", "[task.path]", "[target]", "[[event]]", "[[wrench]]", "[simulation]"):
        assert table in block


def test_the_cheap_blocks_are_current() -> None:
    assert docs_numbers.main(["--check", "--quick"]) == 0, "run python benchmarks/docs_numbers.py"


@pytest.mark.slow
def test_every_generated_block_is_current() -> None:
    """The reproduction table (six 10 s runs) and the check output: what the code prints now (CI runs this too)."""
    assert docs_numbers.main(["--check"]) == 0, "run python benchmarks/docs_numbers.py"
