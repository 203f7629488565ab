"""Controllers from anywhere: a scenario file or the command line names ``path/to/file.py:Class``,
``module:Class`` or an installed package's entry point, with the declared parameters checked as a built-in
preset's are (``ffsr_pin.control.registry.resolve_controller``)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Iterator
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest

from ffsr_pin import ConfigurationError, cli
from ffsr_pin.control import registry
from ffsr_pin.scenario.files import reader
from scenario_factory import scenario_toml

CONTROLLER_FILE = '''
from typing import Any, ClassVar

import numpy as np

from ffsr_pin import Controller
from ffsr_pin.control.base import gain
from ffsr_pin.control.parameters import GAIN_SHAPES, Parameter


class PDFeedforward(Controller):
    """tau = inertia ddq_d + Kp (q_d - q) + Kd (dq_d - dq)."""

    name = "{name}"
    PARAMETERS: ClassVar[tuple[Parameter, ...]] = (
        Parameter("Kp", "gain", 20.0, "N m/rad", "proportional gain", shapes=GAIN_SHAPES, shared=True),
        Parameter("Kd", "gain", 15.0, "N m s/rad", "derivative gain", shapes=GAIN_SHAPES, shared=True),
        Parameter("inertia", "number", 1.0, "kg m^2", "feedforward inertia", low=0.0),
    )

    def __init__(self, n: int, *, Kp: Any, Kd: Any, inertia: float) -> None:
        super().__init__(n)
        self.Kp, self.Kd, self.inertia = gain(Kp, n, "Kp"), gain(Kd, n, "Kd"), inertia

    @classmethod
    def from_scenario(cls, scenario: Any, **parameters: Any) -> "PDFeedforward":
        return cls(scenario.robot.n, **parameters)

    def compute(self, t, q, dq, ref):
        return self.inertia * ref.ddq + self.Kp @ (ref.q - q) + self.Kd @ (ref.dq - dq)


class NoFactory(Controller):
    name = "no_factory"

    def compute(self, t, q, dq, ref):
        return np.zeros(self.n)
'''

SCENARIO = scenario_toml(controller="{controller}", duration=0.05, control_period=None,
                         controller_lines="Kp = 30.0\n[controller.options]\ninertia = {inertia}\n")


@pytest.fixture(autouse=True)
def clean_registry(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """What a test registers is forgotten after it (the docs tables list the registry's presets)."""
    controllers, parameters, resolved = dict(registry.CONTROLLERS), dict(registry.PARAMETERS), dict(registry._RESOLVED)
    monkeypatch.delenv(registry.REFERENCES_VARIABLE, raising=False)
    yield
    for table, saved in ((registry.CONTROLLERS, controllers), (registry.PARAMETERS, parameters),
                         (registry._RESOLVED, resolved)):
        table.clear()
        table.update(saved)  # type: ignore[attr-defined]


def write_controller(folder: Path, name: str = "pd_ff", file: str = "my_controller.py") -> Path:
    path = folder / file
    path.write_text(CONTROLLER_FILE.replace("{name}", name))
    return path


def write_scenario(folder: Path, controller: str, inertia: float = 2.0) -> Path:
    path = folder / "scenario.toml"
    path.write_text(SCENARIO.format(controller=controller, inertia=inertia))
    return path


def test_a_file_names_a_controller_in_a_python_file_beside_it(tmp_path: Path) -> None:
    write_controller(tmp_path)
    path = write_scenario(tmp_path, "my_controller.py:PDFeedforward")
    spec = reader.load_spec(path)
    assert spec["controller"]["name"] == "pd_ff"
    scenario = reader.scenario_from_spec(spec, base_dir=tmp_path, source=path)
    controller = reader.controller_from_spec(spec, scenario, source=path)
    assert type(controller).__name__ == "PDFeedforward"
    assert controller.inertia == 2.0  # the file's [controller.options]
    np.testing.assert_array_equal(controller.Kp, 30.0 * np.eye(2))  # the file's shared gain


def test_declared_parameters_are_checked_on_read_under_their_key(tmp_path: Path) -> None:
    write_controller(tmp_path)
    with pytest.raises(ConfigurationError, match=r"controller\.options\.inertia: must be >= 0"):
        reader.load_spec(write_scenario(tmp_path, "my_controller.py:PDFeedforward", inertia=-1.0))
    path = tmp_path / "typo.toml"
    path.write_text(SCENARIO.format(controller="my_controller.py:PDFeedforward", inertia=1.0)
                    .replace("inertia =", "inertai ="))
    with pytest.raises(ConfigurationError, match=r"controller\.options\.inertai: unknown option .*did you mean"):
        reader.load_spec(path)


@pytest.mark.parametrize(("name", "problem"), [
    ("my_controller.py:Missing", "defines no 'Missing'"),
    ("nowhere.py:PDFeedforward", "no such file"),
    ("my_controller.py:NoFactory", "no classmethod from_scenario"),
    ("no_such_module_xyz:Class", "cannot import module"),
    ("os:path", "is not a Controller class"),
])
def test_a_bad_reference_is_one_error_naming_the_key(tmp_path: Path, name: str, problem: str) -> None:
    write_controller(tmp_path)
    with pytest.raises(ConfigurationError, match=rf"controller\.name: controller '{name}': .*{problem}"):
        reader.load_spec(write_scenario(tmp_path, name))


def test_a_reference_may_not_take_a_builtin_name(tmp_path: Path) -> None:
    write_controller(tmp_path, name="pd")
    with pytest.raises(ConfigurationError, match="'pd' is already a registered preset"):
        registry.resolve_controller(str(tmp_path / "my_controller.py") + ":PDFeedforward")


def test_module_reference_and_one_registration_per_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_controller(tmp_path, file="user_laws_module.py")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert registry.resolve_controller("user_laws_module:PDFeedforward") == "pd_ff"
    # the same file again, by a path relative to another folder: the same registration, not a clash
    assert registry.resolve_controller("../user_laws_module.py:PDFeedforward", base_dir=tmp_path / "sub") == "pd_ff"
    sys.modules.pop("user_laws_module", None)


def test_command_line_runs_the_file_controller(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`simulate --controller path:Class` runs that law: its torques are the law's on the recorded states."""
    write_controller(tmp_path)
    path = tmp_path / "pd.toml"  # the file names pd; --controller overrides it
    path.write_text(SCENARIO.format(controller="pd", inertia=0).replace("[controller.options]\ninertia = 0\n", ""))
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["-q", "simulate", str(path), "--controller", "my_controller.py:PDFeedforward", "--out",
                     str(out), "--no-figures"]) == 0
    from ffsr_pin.results import SimulationResult

    result = SimulationResult.load(out / "pd_ff.npz")
    assert result.meta["controller"] == "pd_ff"
    # inertia: its declared default 1; Kp from the file's [controller], Kd the declared default
    expected = result["ddq_ref"] + 30.0 * (result["q_ref"] - result["q"]) + 15.0 * (result["dq_ref"] - result["dq"])
    np.testing.assert_allclose(result["tau"], expected, rtol=1e-12, atol=1e-12)


def test_entry_point_of_an_installed_package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_controller(tmp_path, file="installed_laws.py")
    monkeypatch.syspath_prepend(str(tmp_path))
    points = [EntryPoint("vendor_pd", "installed_laws:PDFeedforward", registry.ENTRY_POINT_GROUP)]
    monkeypatch.setattr("importlib.metadata.entry_points",
                        lambda group=None: [p for p in points if p.group == group])
    assert registry.resolve_controller("vendor_pd") == "vendor_pd"
    assert registry.PARAMETERS["vendor_pd"] == registry.PARAMETERS["pd_ff"]
    sys.modules.pop("installed_laws", None)


def test_processes_started_later_resolve_the_same_name(tmp_path: Path) -> None:
    """A loaded reference goes into $FFSR_PIN_CONTROLLERS, from which a campaign's worker process loads it."""
    write_controller(tmp_path)
    assert registry.resolve_controller(str(tmp_path / "my_controller.py:PDFeedforward")) == "pd_ff"
    env = dict(os.environ)
    assert env[registry.REFERENCES_VARIABLE] == f"{tmp_path / 'my_controller.py'}:PDFeedforward"
    code = "from ffsr_pin.control import registry; print(registry.resolve_controller('pd_ff'))"
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == "pd_ff"


def test_controllers_command_lists_every_preset_with_its_parameters(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["controllers"]) == 0
    text = capsys.readouterr().out
    for name in registry.available_controllers():
        assert f"\n{name}  (" in f"\n{text}", name
    assert "  Kp [N m/rad]  gain" in text
    assert max(len(line) for line in text.splitlines()) <= 100


def test_controllers_command_loads_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_controller(tmp_path)
    assert cli.main(["controllers", str(tmp_path / "my_controller.py") + ":PDFeedforward"]) == 0
    text = capsys.readouterr().out
    assert text.startswith(f"pd_ff  ({tmp_path / 'my_controller.py'}:PDFeedforward)")
    assert "inertia [kg m^2]  number, >= 0; default 1" in text


def test_campaign_defaults_to_the_files_controller_and_robust(tmp_path: Path) -> None:
    write_controller(tmp_path)
    path = write_scenario(tmp_path, "my_controller.py:PDFeedforward")
    args = argparse.Namespace(controllers=None, scenario=str(path))
    assert cli._campaign_controllers(args) == ["pd_ff", "robust"]
    assert cli._campaign_controllers(argparse.Namespace(controllers=None, scenario="paper_two_link")) == [
        "paper", "robust"]
    assert cli._campaign_controllers(argparse.Namespace(controllers="robust,pd,robust", scenario=str(path))) == [
        "robust", "pd"]
