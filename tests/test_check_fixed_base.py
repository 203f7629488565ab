"""``ffsr-pin check`` says when a URDF looks fixed-base (its root link is the world), without failing a check."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import ffsr_pin
from ffsr_pin import cli
from ffsr_pin.model import check

WORLD = """<link name="{name}"/>
  <joint name="{name}_to_base" type="fixed">
    <parent link="{name}"/>
    <child link="base"/>
  </joint>
  <link name="base">"""


def rooted(tmp_path: Path, name: str) -> Path:
    """The paper's robot with a link ``name`` fixed to its base as the new root."""
    text = Path(ffsr_pin.TWO_LINK_URDF).read_text()
    assert text.count('<link name="base">') == 1
    path = tmp_path / f"{name}.urdf"
    path.write_text(text.replace('<link name="base">', WORLD.format(name=name)))
    return path


@pytest.mark.parametrize("name", ["world", "World"])
def test_a_world_root_is_named_in_a_note(tmp_path: Path, name: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = rooted(tmp_path, name)
    report = check.check_urdf(path, states=1)
    assert report.passed  # the physics is fine: a massless world link merged into the base
    (note,) = report.notes
    assert f"the root link is {name!r}: this looks like a fixed-base description" in note
    assert cli.main(["check", str(path), "--states", "1"]) == 0
    assert f"\nnote    the root link is {name!r}" in capsys.readouterr().out
    assert cli.main(["check", str(path), "--states", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["notes"] == [note]


def test_a_spacecraft_root_has_no_note(tmp_path: Path) -> None:
    assert check.check_urdf(ffsr_pin.TWO_LINK_URDF, states=1).notes == []
    assert check.check_urdf(rooted(tmp_path, "bus"), states=1).notes == []  # a root named otherwise
