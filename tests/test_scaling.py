"""One home for scaling a robot's masses and inertias (ffsr_pin.model.scaling): scenarios, config, campaigns."""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

import ffsr_pin
from ffsr_pin import cli, config, perturbation, scaling, scenarios
from ffsr_pin.exceptions import ConfigurationError
from ffsr_pin.model.robot import DEFAULT_BASE_INERTIA, DEFAULT_BASE_MASS, DEFAULT_BASE_SIZE, SpaceRobot


def test_scaled_arm_scales_every_arm_body_and_keeps_the_base() -> None:
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    scaled = scaling.scaled_arm(robot, 1.3)
    assert scaled.model is not robot.model and scaled.name == f"{robot.name}_mass_x1.3"
    base, base_scaled = robot.model.inertias[1], scaled.model.inertias[1]
    assert base_scaled.mass == base.mass and np.array_equal(base_scaled.inertia, base.inertia)
    for j in range(2, robot.model.njoints):
        body, new = robot.model.inertias[j], scaled.model.inertias[j]
        assert new.mass == pytest.approx(1.3 * body.mass, rel=1e-15)
        np.testing.assert_allclose(new.inertia, 1.3 * body.inertia, rtol=1e-15, atol=0)
        np.testing.assert_array_equal(new.lever, body.lever)
    # total mass in closed form: base + 1.3 x arm
    arm = robot.total_mass - base.mass
    assert scaled.total_mass == pytest.approx(base.mass + 1.3 * arm, rel=1e-14)
    with pytest.raises(ConfigurationError, match="mass_scale"):
        scaling.scaled_arm(robot, 0.0)


def test_the_shape_keeping_scaling_agrees_with_the_principal_moment_form() -> None:
    """scaled_inertia(k) (k I_c) equals the general form with unit moment factors (through the eigenbasis)."""
    robot = SpaceRobot.from_example_robot("panda")
    for body in robot.model.inertias[2:]:
        direct = scaling.scaled_inertia(body, 0.7)
        general = scaling.scaled_inertia(body, 0.7, np.ones(3), np.zeros(3))
        np.testing.assert_allclose(direct.inertia, general.inertia, rtol=0, atol=1e-12 * max(1.0, body.mass))
        assert direct.mass == general.mass


def test_scenarios_config_and_perturbation_share_the_one_scaling(tmp_path: Path) -> None:
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    expected = scaling.scaled_arm(robot, 1.1)
    nominal = scenarios.perturbed_copy(robot, mass_scale=1.1)
    spec = {"urdf": "two_link", "mass_scale": 1.1}
    from_file = config.robot_from_spec(spec, base_dir=tmp_path, like=None)
    for other in (nominal, from_file):
        for j in range(1, robot.model.njoints):
            np.testing.assert_array_equal(other.model.inertias[j].inertia, expected.model.inertias[j].inertia)
            assert other.model.inertias[j].mass == expected.model.inertias[j].mass
    assert perturbation.scaled_inertia is scaling.scaled_inertia


def test_the_example_robot_base_defaults_have_one_home() -> None:
    """SpaceRobot.from_example_robot, the scenario file's [robot] table and `ffsr-pin check` agree."""
    signature = inspect.signature(SpaceRobot.from_example_robot).parameters
    assert signature["base_mass"].default == DEFAULT_BASE_MASS
    assert tuple(signature["base_inertia"].default) == DEFAULT_BASE_INERTIA
    assert signature["base_size"].default == DEFAULT_BASE_SIZE
    spec = config.validate_spec({"robot": {"example": "panda"}, "controller": {"name": "pd"},
                                 "trajectory": {"kind": "sines", "amplitudes": [0.1] * 7,
                                                "frequencies": [1.0] * 7},
                                 "simulation": {"duration": 0.01}})
    robot_spec = spec["robot"]
    assert robot_spec["base_mass"] == DEFAULT_BASE_MASS and robot_spec["base_size"] == DEFAULT_BASE_SIZE
    assert tuple(robot_spec["base_inertia"]) == DEFAULT_BASE_INERTIA
    args = cli.build_parser().parse_args(["check", "--example-robot", "panda"])
    assert args.base_mass == DEFAULT_BASE_MASS and tuple(args.base_inertia) == DEFAULT_BASE_INERTIA
