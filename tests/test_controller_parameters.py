"""Declared controller parameters: one declaration per preset drives the Python API, scenario files and docs.

References are independent of the checking code: the constructors' own signatures (names and
defaults), the built controllers' attributes, the text of the docs files, and hand-written
scenario files with one mistake each.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

from ffsr_pin import ConfigurationError, config, scenarios
from ffsr_pin.control import registry
from ffsr_pin.control.adaptive_law import AdaptiveNNOptions
from ffsr_pin.control.adaptive_nn import ADAPTIVE_NN_PARAMETERS, AdaptiveNNRobustController
from ffsr_pin.control.parameters import REQUIRED, ParameterError
from scenario_factory import PD_GAINS, scenario_toml

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "ffsr_pin"
PRESETS = ["paper", "robust", "nn_nominal", "pd", "computed_torque"]

BASE = scenario_toml(controller="NAME", controller_lines=PD_GAINS, duration=0.1)


def scenario_file(tmp_path: Path, name: str = "pd", gains: str = "", options: str = "") -> Path:
    text = BASE.replace("NAME", name).replace("Kd = 15.0\n", "Kd = 15.0\n" + gains)
    if options:
        text = text.replace("[trajectory]", f"[controller.options]\n{options}[trajectory]")
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def refusal(path: Path) -> str:
    """The one-line message of loading and building ``path`` (read, dimensions, controller)."""
    with pytest.raises(ConfigurationError) as info:
        spec = config.load_spec(path)
        scenario = config.scenario_from_spec(spec, base_dir=path.parent, source=path)
        config.controller_from_spec(spec, scenario, source=path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    return message


def file_names(name: str) -> list[str]:
    return [p.name for p in registry.PARAMETERS[name] or () if p.kind != "object"]


# ------------------------------------------------------------------ the four reported cases
@pytest.mark.parametrize(("typo", "meant"), [("Lamda", "Lambda"), ("Kvv", "Kv")])
def test_misspelt_gain_under_controller_is_refused_on_read(tmp_path: Path, typo: str, meant: str) -> None:
    path = scenario_file(tmp_path, "computed_torque", gains=f"{typo} = 6.0\n")
    with pytest.raises(ConfigurationError) as info:
        config.load_spec(path)  # before: stored as a gain, and the run used the default
    message = str(info.value)
    assert message.startswith(f"{path}: controller.{typo}: unknown key")
    assert f"did you mean {meant!r}" in message
    for name in registry.shared_gains():
        assert name in message


@pytest.mark.parametrize("preset", PRESETS)
def test_unknown_option_is_blamed_on_the_option(tmp_path: Path, preset: str) -> None:
    path = scenario_file(tmp_path, preset, options="foo = 1\n")
    message = refusal(path)  # before: 'controller.name' (adaptive presets), or silently ignored (pd, computed_torque)
    assert message.startswith(f"{path}: controller.options.foo: unknown option of controller {preset!r}")
    for name in file_names(preset):
        assert name in message


def test_vector_eta_is_per_joint_and_a_wrong_size_names_eta(tmp_path: Path) -> None:
    """eta may be one per joint (issue 20, the inertia-aware scaling); another size is refused under its name."""
    path = scenario_file(tmp_path, "paper", gains="eta = [1.0, 2.0, 3.0]\n")
    with pytest.raises(ConfigurationError, match=r": controller\.eta: has 3 entries, the robot has 2 joints") as info:
        config.load_scenario(path)  # the robot's joint count is known once it is built
    assert str(info.value).startswith(f"{path}: ")
    scenario = scenarios.paper_two_link()
    with pytest.raises(ConfigurationError, match="^eta: "):
        scenario.controller("paper", eta=np.array([1.0, 2.0, 3.0]))
    with pytest.raises(ConfigurationError, match="^eta: "):
        AdaptiveNNRobustController(2, dt=1e-3, Lambda=6, Kp=20, Kd=15, epsilon_M=0.9, eta=[1.0, -2.0], gamma1=8,
                                   gamma2=0.1)
    np.testing.assert_array_equal(scenario.controller("paper", eta=np.array([1.0, 2.0])).eta, [1.0, 2.0])


@pytest.mark.parametrize(("old", "new", "key"), [("Kp = 20.0", "Kp = 0", "Kp"),
                                                ("Kd = 15.0", "Kd = [15.0, 0.0]", "Kd"),
                                                ("Kd = 15.0", "Kd = 15.0\nLambda = 0.0", "Lambda")])
def test_zero_gain_is_refused_on_read_under_its_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    path = scenario_file(tmp_path, "pd")
    path.write_text(path.read_text().replace(old, new))
    with pytest.raises(ConfigurationError) as info:
        config.load_spec(path)  # before: passed the file check, refused at build under 'controller.name'
    assert str(info.value).startswith(f"{path}: controller.{key}: zero gain")


# ------------------------------------------------------------------ every key, every preset
@pytest.mark.parametrize("preset", PRESETS)
def test_python_api_refuses_an_unknown_keyword_listing_the_declared_ones(preset: str) -> None:
    scenario = scenarios.paper_two_link()
    with pytest.raises(ParameterError) as info:
        scenario.controller(preset, foo=1)
    assert info.value.key == "foo"
    for p in registry.PARAMETERS[preset] or ():
        assert p.name in str(info.value)


def test_unknown_key_in_scenario_gains_is_refused_with_a_suggestion() -> None:
    scenario = scenarios.paper_two_link()
    scenario.gains["Lamda"] = 6.0
    with pytest.raises(ConfigurationError, match=r"gains\.Lamda: unknown .*did you mean 'Lambda'"):
        scenario.controller("pd")


def test_python_only_parameter_is_refused_in_a_file(tmp_path: Path) -> None:
    message = refusal(scenario_file(tmp_path, "robust", options='nominal = "two_link_nominal"\n'))
    assert "controller.options.nominal" in message and "Python only" in message


def _bad_values(p) -> list[object]:
    """Values that break ``p``'s declared bounds or type (one per declared rule)."""
    if p.kind == "choice":
        return ["no_such_choice"]
    if p.kind == "boolean":
        return ["yes"]
    if p.kind == "integer":
        return [p.low - 1, 1.5]
    if p.kind == "gain":
        return [0.0, -1.0, "high"]
    bad: list[object] = ["text"]
    if p.low is not None:
        bad.append(p.low if p.strict else p.low - 1.0)
    if p.increasing:
        bad.append([1.0, 0.0])
    return bad


CASES = [(preset, p, value) for preset in PRESETS for p in registry.PARAMETERS[preset] or ()
         if p.kind != "object" for value in _bad_values(p)]


@pytest.mark.parametrize(("preset", "p", "value"), CASES,
                         ids=[f"{c[0]}-{c[1].name}-{c[2]!r}" for c in CASES])
def test_every_declared_bound_is_checked_by_name_in_python_and_in_files(tmp_path: Path, preset, p, value) -> None:
    scenario = scenarios.paper_two_link()
    with pytest.raises(ParameterError) as info:
        scenario.controller(preset, **{p.name: value})
    assert info.value.key == p.name
    literal = {str: lambda v: f'"{v}"', list: lambda v: str(v)}.get(type(value), str)(value)
    path = scenario_file(tmp_path, preset, options=f"{p.name} = {literal}\n")
    with pytest.raises(ConfigurationError) as file_info:
        config.load_spec(path)
    assert str(file_info.value).startswith(f"{path}: controller.options.{p.name}: ")


def test_joint_dimensions_of_options_are_checked_with_the_robot_under_their_key(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, "paper", options="tau_max = [50.0, 50.0, 50.0]\n")
    config.load_spec(path)  # the robot is not known yet
    assert refusal(path).startswith(f"{path}: controller.options.tau_max: has 3 entries, the robot has 2 joints")


def test_a_spec_edited_after_reading_is_still_blamed_on_the_right_key(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, "paper", options="nodes = 16\n")
    spec = config.load_spec(path)
    scenario = config.scenario_from_spec(spec, base_dir=tmp_path, source=path)
    spec["controller"]["options"]["nodes"] = 0
    with pytest.raises(ConfigurationError, match=r": controller\.options\.nodes: .*must be >= 1"):
        config.controller_from_spec(spec, scenario, source=path)


# ------------------------------------------------------------------ the declarations are the truth
def test_adaptive_declaration_is_the_constructors_options() -> None:
    """The constructor's keywords beyond n, dt, name are the fields of its options object, generated from the
    declaration (issue 21: no signature copy), with the declared defaults."""
    assert list(inspect.signature(AdaptiveNNRobustController.__init__).parameters) == ["self", "n", "dt", "name",
                                                                                       "parameters"]
    fields = {f.name: f for f in dataclasses.fields(AdaptiveNNOptions)}
    assert [p.name for p in ADAPTIVE_NN_PARAMETERS] == list(fields)
    for p in ADAPTIVE_NN_PARAMETERS:
        default = fields[p.name].default
        if p.default is REQUIRED:
            assert default is dataclasses.MISSING, p.name
        else:
            assert np.array_equal(np.asarray(p.default, dtype=object), np.asarray(default, dtype=object)), p.name


def test_resolution_override_then_scenario_gains_then_default() -> None:
    scenario = scenarios.paper_two_link()
    scenario.gains["Kd"] = 7.0
    np.testing.assert_array_equal(scenario.controller("computed_torque").Kv, 7.0 * np.eye(2))  # Kv = Kd
    np.testing.assert_array_equal(scenario.controller("computed_torque", Kv=3.0).Kv, 3.0 * np.eye(2))
    np.testing.assert_array_equal(scenario.controller("pd").Kd, 7.0 * np.eye(2))
    scenario.gains["eta"] = 55.0
    assert scenario.controller("paper").eta == 55.0  # a shared gain of paper
    robust_default = scenario.controller("robust")  # robust's own value: learning_rate x each joint's inertia
    inertias = [scenario.nominal.generalized_inertia(scenario.trajectory.sample(t).q)
                for t in np.linspace(0.0, scenario.t_final, 41)]
    np.testing.assert_allclose(robust_default.eta, 2000.0 / np.max([np.diag(np.linalg.inv(M)) for M in inertias],
                                                                   axis=0), rtol=1e-12)
    assert scenario.controller("robust", eta=300.0).eta == 300.0
    robust = scenario.controller("robust", lambda0=12.0, nodes=16)  # 16 < 5^2 grid points: 16 random centres
    assert robust.lambda0 == 12.0 and robust.network.centres.shape[1] == 16 and robust.nominal is scenario.nominal
    assert np.isfinite(robust.robust_gain_max).all()  # derived from robust_gain_rate (one per joint)
    assert scenario.controller("robust", robust_gain_max=np.inf).robust_gain_max == np.inf
    assert scenario.controller("paper").nominal is None


def test_file_options_reach_the_controller(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, "robust", options="nodes = 16\nlambda0 = 12.0\nrobust_gain_max = inf\n")
    spec = config.load_spec(path)
    controller = config.controller_from_spec(spec, config.scenario_from_spec(spec, base_dir=tmp_path), source=path)
    assert controller.lambda0 == 12.0 and controller.network.centres.shape[1] == 16
    assert controller.robust_gain_max == np.inf
    assert config.validate_spec(spec, source=path) == spec


# ------------------------------------------------------------------ docs
def test_docs_tables_are_generated_from_the_declarations() -> None:
    for name, marker, make in registry.DOC_TABLES:
        text = (ROOT / name).read_text(encoding="utf-8")
        assert registry.generated_block(marker, make()) in text, (
            f"{name}: the {marker} table is stale; run "
            "python -c \"from ffsr_pin.control.registry import update_docs; update_docs('.')\"")


def test_every_declared_parameter_is_documented_in_its_presets_table() -> None:
    text = (ROOT / "docs" / "controllers.md").read_text(encoding="utf-8")
    block = text[text.index("<!-- BEGIN generated: controller-parameters"):]
    sections = re.split(r"^### ", block, flags=re.M)[1:]
    for preset in PRESETS:
        section = next(s for s in sections if f"`{preset}`" in s.splitlines()[0])
        rows = {line.split("|")[1].strip() for line in section.splitlines() if line.startswith("| `")}
        assert {f"`{p.name}`" for p in registry.PARAMETERS[preset] or ()} <= rows, preset
    cli = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    for name in registry.shared_gains():
        assert f"| `{name}` |" in cli


# ------------------------------------------------------------------ package sources (issue item 7)
def source_files() -> list[Path]:
    return [p for p in PACKAGE.rglob("*") if p.is_file() and "__pycache__" not in p.parts
            and p.suffix in (".py", ".cpp", ".urdf", ".md", ".toml", ".txt", ".typed")]


def test_no_package_source_contains_control_characters() -> None:
    assert source_files()
    for path in source_files():
        text = path.read_text(encoding="utf-8")
        bad = [(i + 1, hex(ord(c))) for i, line in enumerate(text.split("\n")) for c in line
               if ord(c) < 32 or ord(c) == 127]
        assert not bad, f"{path.relative_to(ROOT)}: control characters (line, code) {bad}"


def test_package_sources_refer_only_to_files_in_the_repository() -> None:
    for path in source_files():
        text = path.read_text(encoding="utf-8")
        outside = re.findall(r"(?:\.\./|/work/|/home/)[\w./-]+", text)
        assert not outside, f"{path.relative_to(ROOT)} points outside the repository: {outside}"
        for ref in re.findall(r"\bdocs/[\w./-]+\.md\b", text):
            assert (ROOT / ref).is_file(), f"{path.relative_to(ROOT)} refers to a missing {ref}"


@pytest.mark.parametrize(("option", "key"), [({"centres": np.zeros((5, 3)), "width": 1.0}, "centres"),
                                             ({"normalize": np.ones(3)}, "normalize")])
def test_explicit_network_arrays_of_the_wrong_input_dimension_are_named(option: dict, key: str) -> None:
    # shared input x = [q, dq, dq_r, ddq_r]: d = 4 n = 8; before: a raw numpy ValueError or a ShapeError on 'scale'
    with pytest.raises(ConfigurationError, match=rf"^{key}: .*\(m, 8\)|^{key}: .*\(8,\)"):
        AdaptiveNNRobustController(2, dt=1e-3, Lambda=6, Kp=20, Kd=15, epsilon_M=0.9, eta=20, gamma1=8, gamma2=0.1,
                                   **option)
