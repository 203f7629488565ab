"""The module names before the layers became folders still import, as the very same module objects."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from ffsr_pin import _moved
from test_layers import import_graph

MODULES = set(import_graph())  # read once: the source's modules by their current names


@pytest.mark.parametrize("old", sorted(_moved.MOVED))
def test_an_old_name_is_the_new_module(old: str) -> None:
    new = _moved.new_name(old)
    assert new is not None and new in MODULES, f"{old} -> {new}: no such module"
    assert importlib.import_module(f"ffsr_pin.{old}") is importlib.import_module(f"ffsr_pin.{new}")


def test_a_submodule_through_an_old_package_is_not_a_second_copy() -> None:
    """``ffsr_pin.controllers.adaptive_nn`` must not be loaded again from the new folder's path (two classes)."""
    code = ("import ffsr_pin.controllers.adaptive_nn as a, ffsr_pin.control.adaptive_nn as b, sys;"
            "import ffsr_pin.task_space.paths as p, ffsr_pin.control.task_space.paths as p2;"
            "assert a is b and p is p2, 'duplicate module';"
            "assert a.AdaptiveNNRobustController.__module__ == 'ffsr_pin.control.adaptive_law';"
            "from ffsr_pin.simulation import simulate; from ffsr_pin.sim.loop import simulate as s2;"
            "assert simulate is s2")
    # A fresh interpreter: the old names imported first, before anything loaded the new ones.
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_longest_moved_prefix_decides() -> None:
    assert _moved.new_name("task_space.config") == "scenario.files.task"
    assert _moved.new_name("task_space.paths") == "control.task_space.paths"
    assert _moved.new_name("controllers.registry") == "control.registry"
    assert _moved.new_name("viz.export") is None  # not moved
