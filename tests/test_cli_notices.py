"""Library warnings on the command line: one line each, ``ffsr-pin: note: ...``, silenced by ``-q``, in the
scenario file's terms (``[simulation] joint_friction``) rather than the Python API's."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

import ffsr_pin
from ffsr_pin import cli
from ffsr_pin.sim import plant
from scenario_factory import scenario_toml

SCENARIO = scenario_toml(urdf="damped.urdf", duration=0.02, control_period=None)


@pytest.fixture
def damped_scenario(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The paper's robot with a damped first joint, in a scenario that does not apply joint friction."""
    text = Path(ffsr_pin.TWO_LINK_URDF).read_text()
    text = text.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 1"/>\n    <dynamics damping="0.5"/>', 1)
    (tmp_path / "damped.urdf").write_text(text)
    path = tmp_path / "damped.toml"
    path.write_text(SCENARIO)
    monkeypatch.setattr(plant, "_warned", set())  # the library warns once per process and robot
    return path


def test_a_library_warning_is_one_note_naming_the_file_key(damped_scenario: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["simulate", str(damped_scenario), "--out", str(tmp_path / "out"), "--no-figures"]) == 0
    err = capsys.readouterr().err
    notes = [line for line in err.splitlines() if line.startswith("ffsr-pin: note: ")]
    assert len(notes) == 1, err
    assert "joint1 (damping 0.5, friction 0)" in notes[0]
    assert "set [simulation] joint_friction = true in the scenario file" in notes[0]
    assert "joint_friction=True" not in err and "Warning" not in err and ".py:" not in err  # no Python source line


def test_quiet_silences_the_notes(damped_scenario: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["-q", "simulate", str(damped_scenario), "--out", str(tmp_path / "out"), "--no-figures"]) == 0
    assert capsys.readouterr().err == ""


def test_the_python_api_keeps_its_own_words(damped_scenario: Path) -> None:
    from ffsr_pin.scenario.files.reader import load_scenario

    scenario = load_scenario(damped_scenario)
    with pytest.warns(plant.JointDynamicsWarning, match=r"pass joint_friction=True to simulate\(\)") as caught:
        scenario.run("pd", progress=False)
    assert "[simulation] joint_friction" in caught[0].message.file_message  # type: ignore[union-attr]


def test_notes_do_not_outlive_the_command(damped_scenario: Path, tmp_path: Path) -> None:
    before = warnings.showwarning
    cli.main(["-q", "simulate", str(damped_scenario), "--out", str(tmp_path / "out"), "--no-figures"])
    assert warnings.showwarning is before
