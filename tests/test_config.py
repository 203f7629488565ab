"""Scenario files: the shipped examples build what they claim, and every bad file is refused by name.

References are independent of the loader: the paper example is compared with
the hand-built :func:`ffsr_pin.scenario.presets.paper_two_link` (trajectory and
disturbance sampled at seeded random times and states), a scaled nominal
against the masses of the true robot.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import ffsr_pin
from ffsr_pin import ConfigurationError, config, scenarios
from scenario_factory import PD_GAINS, scenario_toml

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_two_link.toml"
PANDA = ROOT / "examples" / "panda_on_base.toml"

MINIMAL = scenario_toml(controller_lines=PD_GAINS, duration=0.1)


def write(tmp_path: Path, text: str, name: str = "scenario.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_paper_example_is_the_papers_section_5() -> None:
    built = config.load_scenario(PAPER)
    reference = scenarios.paper_two_link()
    assert built.t_final == reference.t_final and built.dt == reference.dt
    np.testing.assert_array_equal(built.q0, reference.q0)
    np.testing.assert_array_equal(built.dq0, reference.dq0)
    for key, value in reference.gains.items():
        assert built.gains[key] == value
    assert built.robot.total_mass == reference.robot.total_mass
    assert built.nominal.total_mass == reference.nominal.total_mass
    rng = np.random.default_rng(0)
    for t in rng.uniform(0.0, 10.0, 5):
        a, b = built.trajectory.sample(t), reference.trajectory.sample(t)
        for x, y in ((a.q, b.q), (a.dq, b.dq), (a.ddq, b.ddq)):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-15)
        q, dq = rng.standard_normal(2), rng.standard_normal(2)
        assert built.disturbance is not None and reference.disturbance is not None
        np.testing.assert_array_equal(built.disturbance(t, q, dq), reference.disturbance(t, q, dq))
    assert config.load_spec(PAPER)["controller"]["name"] == "paper"


def test_paper_example_builds_its_own_controller() -> None:
    pytest.importorskip("ffsr_pin.control.adaptive_nn")
    spec = config.load_spec(PAPER)
    controller = config.controller_from_spec(spec, config.load_scenario(PAPER))
    assert controller.n == 2


def test_panda_example_is_a_seven_dof_arm_with_a_lighter_nominal() -> None:
    spec = config.load_spec(PANDA)
    scenario = config.scenario_from_spec(spec, base_dir=PANDA.parent, source=PANDA)
    robot, nominal = scenario.robot, scenario.nominal
    assert robot.n == 7 and nominal is not robot
    base = robot.model.inertias[1].mass
    assert nominal.model.inertias[1].mass == base
    np.testing.assert_allclose(nominal.total_mass - base, 0.9 * (robot.total_mass - base), rtol=1e-12)
    assert scenario.trajectory.n == 7
    np.testing.assert_allclose(scenario.trajectory.sample(0.0).q, scenario.q0, atol=1e-15)
    assert config.controller_from_spec(spec, scenario).n == 7


@pytest.mark.parametrize("path", [PAPER, PANDA])
def test_validated_spec_validates_again_to_itself(path: Path) -> None:
    spec = config.load_spec(path)
    assert config.validate_spec(spec, source=path) == spec


def test_relative_urdf_is_resolved_from_the_file_not_the_working_directory(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "robots").mkdir()
    shutil.copy(ffsr_pin.TWO_LINK_URDF, tmp_path / "robots" / "mine.urdf")
    path = write(tmp_path, MINIMAL.replace('urdf = "two_link"', 'urdf = "robots/mine.urdf"'))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scenario = config.load_scenario(path)
    assert scenario.robot.source == str(tmp_path / "robots" / "mine.urdf")
    assert scenario.nominal is not scenario.robot and scenario.nominal.total_mass == scenario.robot.total_mass


def test_defaults_are_filled_in(tmp_path: Path) -> None:
    spec = config.load_spec(write(tmp_path, MINIMAL))
    assert spec["name"] == "scenario"
    assert spec["simulation"]["integrator"] == "rk4" and spec["simulation"]["substeps"] == 1
    assert spec["disturbance"] == [] and spec["nominal"] is None
    scenario = config.scenario_from_spec(spec, base_dir=tmp_path)
    assert scenario.disturbance is None
    np.testing.assert_array_equal(scenario.q0, np.zeros(2))


def test_summed_disturbances(tmp_path: Path) -> None:
    text = MINIMAL + """
[[disturbance]]
kind = "friction"
viscous = [0.5, 0.25]
[[disturbance]]
kind = "random"
amplitude = 0.3
seed = 4
"""
    scenario = config.load_scenario(write(tmp_path, text))
    q, dq = np.array([0.1, 0.2]), np.array([1.0, -2.0])
    random = ffsr_pin.disturbances.BoundedRandom(0.3, 2, seed=4)
    expected = np.array([0.5, 0.25]) * dq + random(0.7, q, dq)
    assert scenario.disturbance is not None
    np.testing.assert_allclose(scenario.disturbance(0.7, q, dq), expected, rtol=1e-15)


# (edit of MINIMAL, the key the message must name, a phrase it must contain)
BAD_FILES = [
    (lambda s: 'colour = "red"\n' + s, "colour", "unknown key"),
    (lambda s: s.replace("duration = 0.1", "duration = 0.1\ndurration = 2.0"), "simulation.durration",
     "unknown key"),
    (lambda s: s.replace("duration = 0.1", 'duration = "ten"'), "simulation.duration", "expected a number"),
    (lambda s: s.replace("duration = 0.1", "duration = 0.1005"), "simulation.duration", "whole number"),
    (lambda s: s.replace("Kp = 20.0", "Kp = -20.0"), "controller.Kp", "negative gain"),
    (lambda s: s.replace("Kd = 15.0", "Kd = [15.0, -1.0]"), "controller.Kd", "negative gain"),
    (lambda s: s.replace("Kd = 15.0", "Kd = [[1.0, 2.0], [2.0, 1.0]]"), "controller.Kd", "not positive definite"),
    (lambda s: s.replace("Kd = 15.0", "Kd = [[1.0, 0.5], [0.0, 1.0]]"), "controller.Kd", "not symmetric"),
    (lambda s: s.replace("Kd = 15.0", 'Kd = "high"'), "controller.Kd", "a gain must be a number"),
    (lambda s: s.replace('name = "pd"', "name = 3"), "controller.name", "expected a string"),
    (lambda s: s.replace('kind = "paper"', 'kind = "spline"'), "trajectory.kind", "not one of"),
    (lambda s: s.replace('urdf = "two_link"', 'urdf = "two_link"\nbase_mass = 100.0'), "robot.base_mass",
     "example-robot-data"),
    (lambda s: s.replace('urdf = "two_link"', 'urdf = "missing.urdf"'), "robot", "no such URDF"),
    (lambda s: s.replace("[robot]", "[robot\n"), "", "invalid TOML"),
    (lambda s: s + '[disturbance]\nkind = "wind"\n', "disturbance.kind", "not one of"),
    (lambda s: s + '[disturbance]\nkind = "paper"\nreading = "juxtaposed"\n', "disturbance.reading", "not one of"),
]

# dimension errors, found when the robot (n = 2) is known
BAD_DIMENSIONS = [
    (lambda s: s.replace('kind = "paper"', 'kind = "sines"\namplitudes = [[0.1], [0.2], [0.3]]\n'
                                           'frequencies = [[1.0], [1.0], [1.0]]'),
     "trajectory.amplitudes", "3 rows (joints), the robot has 2"),
    (lambda s: s.replace('kind = "paper"', 'kind = "quintic"\ngoal = [1.0, 2.0, 3.0]\nduration = 1.0'),
     "trajectory.goal", "3 entries, the robot has 2"),
    (lambda s: s.replace("Kp = 20.0", "Kp = [1.0, 2.0, 3.0]"), "controller.Kp", "3 entries"),
    (lambda s: s.replace("Kd = 15.0", "Kd = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]"),
     "controller.Kd", "3x3 matrix"),
    (lambda s: s + "[initial]\nq = [0.0]\n", "initial.q", "1 entries, the robot has 2"),
    (lambda s: s.replace('urdf = "two_link"', 'urdf = "two_link"\n[nominal]\nmass_scale = -1.0'),
     "nominal.mass_scale", "must be positive"),
]


@pytest.mark.parametrize(("edit", "key", "phrase"), BAD_FILES + BAD_DIMENSIONS)
def test_bad_scenario_file_names_the_key_and_the_file(tmp_path: Path, edit, key: str, phrase: str) -> None:
    path = write(tmp_path, edit(MINIMAL), "bad.toml")
    with pytest.raises(ConfigurationError) as info:
        config.load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert f": {key}: " in message or key == ""
    assert phrase in message
    assert "\n" not in message


@pytest.mark.parametrize(("edit", "key", "phrase"), [bad for bad in BAD_FILES if "no such URDF" not in bad[2]])
def test_structural_errors_are_found_without_building_the_robot(tmp_path: Path, edit, key: str,
                                                                phrase: str) -> None:
    path = write(tmp_path, edit(MINIMAL), "bad.toml")
    with pytest.raises(ConfigurationError, match=phrase):
        config.load_spec(path)


def test_missing_file_and_missing_table(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="no such scenario file"):
        config.load_spec(tmp_path / "absent.toml")
    path = write(tmp_path, MINIMAL.replace("[trajectory]\nkind = \"paper\"\n", ""))
    with pytest.raises(ConfigurationError, match=r"trajectory: missing \[trajectory\] table"):
        config.load_spec(path)


def test_unknown_controller_is_named_with_the_available_ones(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL.replace('name = "pd"', 'name = "telepathy"'))
    spec = config.load_spec(path)
    scenario = config.scenario_from_spec(spec, base_dir=tmp_path, source=path)
    with pytest.raises(ConfigurationError) as info:
        config.controller_from_spec(spec, scenario, source=path)
    assert str(info.value).startswith(f"{path}: controller.name: ")
    assert "'telepathy'" in str(info.value) and "pd" in str(info.value)


def test_joint_friction_key_reaches_the_plant(tmp_path: Path) -> None:
    """``[simulation] joint_friction = true`` applies the URDF's damping: a spinning rotor decays as exp(-b t / M*)."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from test_simulation import M_STAR, rotor_urdf

    b, dq0 = 0.7, 2.0
    write(tmp_path, rotor_urdf(damping=b), "rotor.urdf")
    text = f"""
[robot]
urdf = "rotor.urdf"
[controller]
name = "pd"
Kp = 1e-9
Kd = 1e-9
[trajectory]
kind = "sines"
amplitudes = [0.0]
frequencies = [1.0]
[initial]
dq = [{dq0}]
[simulation]
duration = 0.5
control_period = 0.001
joint_friction = true
"""
    path = write(tmp_path, text)
    spec = config.load_spec(path)
    assert config.run_options(spec)["joint_friction"] is True
    scenario = config.load_scenario(path)
    result = scenario.run(config.controller_from_spec(spec, scenario), **config.run_options(spec))
    # the PD's 1e-9 gains add at most ~1e-9 N m: far below the damping torque b dq ~ 1 N m
    np.testing.assert_allclose(result.dq[:, 0], dq0 * np.exp(-b * result.t / M_STAR), rtol=1e-6)
    with pytest.raises(ConfigurationError, match="simulation.joint_friction"):
        config.load_spec(write(tmp_path, text.replace("joint_friction = true", 'joint_friction = "yes"')))
