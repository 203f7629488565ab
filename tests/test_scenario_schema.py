"""The declared schema of scenario files (``ffsr_pin.scenario.files.schema``): one declaration per table, read by
one reader; every declared key is refused by name when its value has the wrong type; defaults come from the
constructors; every example file reads again to itself; the key list of docs/cli.md names every declared key."""

from __future__ import annotations

import inspect
import re
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from ffsr_pin import ConfigurationError, disturbances, simulate
from ffsr_pin.model.robot import SpaceRobot, default_mount
from ffsr_pin.scenario.files import events, plan, reader, schema, tables, task
from ffsr_pin.scenario.files.values import Context
from ffsr_pin.sim import plant

ROOT = Path(__file__).resolve().parents[1]

#: (table, a minimal valid value of it): every key of the table's kind is then set to a bad value in turn.
MINIMAL: list[tuple[schema.Table, dict[str, Any]]] = [
    (tables.SIMULATION, {"duration": 0.1}),
    (tables.ROBOT, {"example": "panda"}),
    (tables.ROBOT, {"urdf": "two_link"}),
    (tables.NOMINAL, {"mass_scale": 0.9}),
    (tables.TRAJECTORY, {"kind": "sines", "amplitudes": [0.1, 0.1], "frequencies": [1.0, 1.0]}),
    (tables.TRAJECTORY, {"kind": "quintic", "goal": [0.0, 0.0], "duration": 1.0}),
    (tables.DISTURBANCE, {"kind": "paper"}),
    (tables.DISTURBANCE, {"kind": "friction"}),
    (tables.DISTURBANCE, {"kind": "random", "amplitude": 0.1}),
    (tables.WRENCH, {"frame": "base", "kind": "pulse", "value": [1.0, 0, 0, 0, 0, 0], "t0": 0.1, "t1": 0.2}),
    (tables.WRENCH, {"frame": "base", "kind": "sines", "amplitudes": [1.0, 0, 0, 0, 0, 0], "frequencies": [1.0]}),
    (tables.INITIAL, {}),
    (events.TARGET, {"mass": 1.0, "inertia": [1.0, 1.0, 1.0], "position": [1.0, 0.0, 0.0]}),
    (events.EVENT, {"kind": "capture", "distance": 0.1}),
    (events.EVENT, {"kind": "payload", "frame": "link2", "mass": 1.0, "time": 0.1}),
    (events.EVENT, {"kind": "switch", "time": 0.1, "gains": {"Kp": 3.0}}),
    (task.TASK, {"path": {"kind": "line", "duration": 1.0, "displacement": [0.1, 0.0, 0.0]}}),
    (task.PATH, {"kind": "circle", "duration": 1.0, "radius": 0.1, "axis": [0, 0, 1.0],
                 "start_direction": [1.0, 0, 0]}),
    (plan.PLAN, {"goal_position": [1.0, 0.0, 0.0], "duration": 1.0, "step": 0.1}),
]
WRONG = {"string": 3, "number": "x", "integer": 1.5, "boolean": "yes", "array": "x", "strings": 3, "table": 3,
         "tables": 3}


def _keys_of(table: schema.Table, value: dict[str, Any]) -> list[schema.Key]:
    kind = value.get("kind")
    return [key for key in table.keys if not key.kinds or kind in key.kinds]


CASES = [(table, value, key) for table, value in MINIMAL for key in _keys_of(table, value)
         if key.kind != "custom" and key.name != "kind"]


@pytest.mark.parametrize(("table", "value", "key"), CASES,
                         ids=[f"{t.name}-{v.get('kind', i)}-{k.name}" for i, (t, v, k) in enumerate(CASES)])
def test_every_declared_key_is_refused_by_name(table: schema.Table, value: dict[str, Any], key: schema.Key) -> None:
    """A value of the wrong type for any declared key: one line naming the file, the table and the key."""
    ctx = Context("f.toml")
    schema.read_table(table, value, table.name, ctx)  # the minimal table is valid
    with pytest.raises(ConfigurationError) as info:
        schema.read_table(table, {**value, key.name: WRONG[key.kind]}, table.name, ctx)
    message = str(info.value)
    assert message.startswith(f"f.toml: {table.name}.{key.name}: ") and "\n" not in message


@pytest.mark.parametrize(("table", "value"), MINIMAL, ids=[f"{t.name}-{i}" for i, (t, _) in enumerate(MINIMAL)])
def test_a_checked_table_reads_again_to_itself_and_refuses_unknown_keys(table: schema.Table,
                                                                        value: dict[str, Any]) -> None:
    ctx = Context(None)
    once = schema.read_table(table, value, table.name, ctx)
    assert schema.read_table(table, once, table.name, ctx) == once
    with pytest.raises(ConfigurationError, match=rf"^{re.escape(table.name)}\.colour: unknown key"):
        schema.read_table(table, {**value, "colour": "red"}, table.name, ctx)


def test_absent_keys_take_their_declared_defaults() -> None:
    out = schema.read_table(tables.SIMULATION, {"duration": 0.1}, "simulation", Context(None))
    for key in tables.SIMULATION.keys[1:]:
        assert out[key.name] == key.default
    friction = schema.read_table(tables.DISTURBANCE, {"kind": "friction"}, "disturbance", Context(None))
    assert friction == {"kind": "friction", "viscous": 0.0, "coulomb": 0.0, "smoothing_velocity": 1e-2}


def test_defaults_are_read_from_the_constructors() -> None:
    """max_joint_velocity, the integrator and the flags from simulate(); the Coulomb smoothing velocity from
    Friction (and the plant's); the base and its mount from SpaceRobot.from_example_robot / default_mount."""
    signature = inspect.signature(simulate).parameters
    for name in tables.SIMULATE_OPTIONS:
        assert tables.SIMULATION.key(name).default == signature[name].default
    smoothing = tables.DISTURBANCE.key("smoothing_velocity").default
    assert smoothing == disturbances.COULOMB_SMOOTHING_VELOCITY == plant.COULOMB_SMOOTHING_VELOCITY
    assert inspect.signature(disturbances.Friction).parameters["smoothing_velocity"].default == smoothing
    spec = schema.read_table(tables.ROBOT, {"example": "panda", "base_size": 0.6}, "robot", Context(None))
    placement = default_mount(0.6)
    np.testing.assert_array_equal(spec["mount"]["xyz"], placement.translation)
    np.testing.assert_allclose(pin.rpy.rpyToMatrix(np.array(spec["mount"]["rpy"])), placement.rotation, atol=1e-15)
    assert placement.translation[2] == 0.3  # on the top face of a 0.6 m cube
    example = inspect.signature(SpaceRobot.from_example_robot).parameters
    assert spec["base_mass"] == example["base_mass"].default


@pytest.mark.parametrize("path", sorted((ROOT / "examples").glob("*.toml")), ids=lambda p: p.name)
def test_every_example_file_validates_again_to_itself(path: Path) -> None:
    spec = reader.load_spec(path)
    assert reader.validate_spec(spec, source=path) == spec


def test_the_key_list_names_every_declared_table_and_key() -> None:
    """docs/cli.md's key list is written from the declarations: each declared key has its own line."""
    text = reader.key_list()
    lines = text.splitlines()
    for table, names in reader.accepted_tables().items():
        if table != "(top level)":
            assert re.search(rf"^\[\[?{re.escape(table)}\]\]?", text, re.M), table
        for name in names:
            if name in ("controller", "robot", "nominal", "trajectory", "task", "plan", "disturbance", "wrench",
                        "initial", "target", "event", "simulation", "mount", "path", "objective", "thrusters",
                        "orientation"):
                continue  # a table: its header
            assert any(re.match(rf"^(# )?{re.escape(name)} = ", line) for line in lines), f"{table}.{name}"


def test_a_declaration_refuses_a_key_declared_twice_and_a_table_key_without_its_table() -> None:
    with pytest.raises(ValueError, match="twice"):
        schema.Table("t", (schema.Key("a", "number"), schema.Key("a", "string")))
    schema.Table("t", (schema.Key("a", "number", kinds=("x",)), schema.Key("a", "string", kinds=("y",))))
    with pytest.raises(ValueError, match="needs its table"):
        schema.Key("a", "table")
    with pytest.raises(ValueError, match="kind"):
        schema.Key("a", "float")
