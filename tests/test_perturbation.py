"""Geometric uncertainty of the TRUE plant: link lengths, joint placements and centres of mass.

References are independent of the perturbation code: link lengths are read
from Pinocchio's forward kinematics (joint origins in the world), and the
scaling law of M* follows from dimensional analysis (a similar body scaled by
``s`` with the same masses has kinetic energy scaled by ``s^2`` at the same
joint rates, and the zero-momentum base motion scales with it).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from ffsr_pin import SpaceRobot
from ffsr_pin.exceptions import ConfigurationError, InvalidRobotError
from ffsr_pin.scenario.perturbation import (
    Uncertainty,
    draw_sample,
    perturbed_robot,
    scaled_inertia,
    scaled_lengths,
)
from ffsr_pin.scenario.presets import paper_two_link

GEOMETRY = Uncertainty(link_mass=0.3, link_inertia=0.3, link_com=0.3, link_length=0.3, base_length=0.3)


def joint_origins(robot: SpaceRobot, q: np.ndarray) -> np.ndarray:
    """World positions ``(njoints, 3)`` of every joint origin, then of every frame, at joint coordinates ``q``."""
    model = robot.model
    data = model.createData()
    q_full = robot.full_configuration(q)
    pin.forwardKinematics(model, data, q_full)
    pin.updateFramePlacements(model, data)
    return np.array([data.oMi[j].translation for j in range(model.njoints)]), \
        np.array([data.oMf[f].translation for f in range(model.nframes)])


def test_perturbed_link_length_equals_nominal_times_its_factor(robot: SpaceRobot) -> None:
    model = robot.model
    rng = np.random.default_rng(4)
    for index in range(5):
        sample = draw_sample(robot, GEOMETRY, 11, index)
        assert sample.link_length_scale is not None
        assert np.all(np.abs(sample.link_length_scale - 1.0) <= 0.3)
        assert abs(sample.base_length_scale - 1.0) <= 0.3
        assert np.any(sample.link_length_scale != 1.0)
        plant = perturbed_robot(robot, sample)
        q = rng.uniform(-1.0, 1.0, robot.n)
        for j in range(2, model.njoints):  # a prismatic joint's origin slides with q: measure at q_j = 0
            if model.joints[j].shortname().startswith("JointModelP"):
                q[model.joints[j].idx_v - 6] = 0.0
        joints0, frames0 = joint_origins(robot, q)
        joints1, frames1 = joint_origins(plant, q)
        factor = np.concatenate([[1.0, sample.base_length_scale], sample.link_length_scale])
        for c in range(2, model.njoints):  # distance from a joint to its parent joint: the parent link's length
            p = model.parents[c]
            length0 = np.linalg.norm(joints0[c] - joints0[p])
            length1 = np.linalg.norm(joints1[c] - joints1[p])
            assert length1 == pytest.approx(length0 * factor[p], rel=1e-12, abs=1e-14)
        for f, frame in enumerate(model.frames):  # a tool tip moves with the link that carries it
            if frame.parentJoint >= 1:
                p = frame.parentJoint
                d0 = np.linalg.norm(frames0[f] - joints0[p])
                d1 = np.linalg.norm(frames1[f] - joints1[p])
                assert d1 == pytest.approx(d0 * factor[p], rel=1e-12, abs=1e-14)
        check = [plant.model.inertias[j].mass for j in range(1, model.njoints)]
        assert all(m > 0 for m in check)


def test_paper_robot_link_lengths_are_scaled() -> None:
    """The paper's links: 1.1 m (joint 1 to joint 2) and 1.0 m (joint 2 to the end effector)."""
    robot = paper_two_link().robot
    sample = draw_sample(robot, GEOMETRY, 0, 3)
    plant = perturbed_robot(robot, sample)
    q = np.array([0.3, -0.7])
    joints, frames = joint_origins(plant, q)
    tip = frames[plant.model.getFrameId("end_effector")]
    assert np.linalg.norm(joints[3] - joints[2]) == pytest.approx(1.1 * sample.link_length_scale[0], rel=1e-12)
    assert np.linalg.norm(tip - joints[3]) == pytest.approx(1.0 * sample.link_length_scale[1], rel=1e-12)
    assert np.linalg.norm(joints[2] - joints[1]) == pytest.approx(0.5 * sample.base_length_scale, rel=1e-12)


def test_geometry_draws_leave_every_other_draw_of_a_sample_unchanged() -> None:
    """Additive: a campaign without geometric spread draws exactly the samples it drew before."""
    robot = paper_two_link().robot
    without = Uncertainty()
    with_lengths = dataclasses.replace(without, link_length=0.3, base_length=0.2)
    for index in range(4):
        a = draw_sample(robot, without, 5, index).parameters()
        b = draw_sample(robot, with_lengths, 5, index).parameters()
        lengths = {k for k in b if "length_scale" in k}
        assert lengths == {"link_length_scale_1", "link_length_scale_2", "base_length_scale"}
        assert {k: v for k, v in b.items() if k not in lengths} == {k: v for k, v in a.items() if k not in lengths}
        assert all(a[k] == 1.0 for k in lengths)
        assert any(b[k] != 1.0 for k in lengths)


@pytest.mark.parametrize("s", [0.6, 1.7])
def test_scaling_every_length_and_com_by_s_scales_M_star_by_s_squared(robot: SpaceRobot, s: float) -> None:
    """Masses fixed, every placement and centre of mass times ``s``, rotational inertias times ``s^2``
    (a similar body): :math:`M^*_s(q) = s^2 M^*(q)` for revolute joints at every ``q``."""
    model = robot.model
    if any(model.joints[j].shortname().startswith("JointModelP") for j in range(2, model.njoints)):
        pytest.skip("a prismatic coordinate is a length itself: M* does not scale by s^2")
    scaled = scaled_lengths(model, np.full(model.njoints, s))
    for j in range(1, model.njoints):
        body = model.inertias[j]
        scaled.inertias[j] = scaled_inertia(body, 1.0, np.full(3, s * s), (s - 1.0) * np.array(body.lever))
        expected = s * s * np.array(body.inertia)
        np.testing.assert_allclose(scaled.inertias[j].inertia, expected, rtol=1e-12,
                                   atol=1e-12 * np.abs(expected).max())
    similar = SpaceRobot(scaled, name="similar")
    rng = np.random.default_rng(2)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, robot.n)
        np.testing.assert_allclose(similar.generalized_inertia(q), s * s * robot.generalized_inertia(q),
                                   rtol=1e-10, atol=1e-12 * np.abs(robot.generalized_inertia(q)).max())


def test_scaling_lengths_alone_changes_only_the_translational_part() -> None:
    """Point-mass links (zero rotational inertia) on the paper's geometry: with lengths and levers times
    ``s`` the arm's whole M* scales by ``s^2``, while M* of the unscaled arm differs from it."""
    robot = paper_two_link().robot
    model = pin.Model(robot.model)
    for j in range(2, model.njoints):  # a point mass at each link's centre of mass
        body = model.inertias[j]
        model.inertias[j] = pin.Inertia(body.mass, body.lever, 1e-9 * np.eye(3))
    point = SpaceRobot(model, validate=False, name="point masses")
    s = 1.3
    scaled = scaled_lengths(model, np.array([1.0, s, s, s]))
    for j in range(2, model.njoints):
        body = model.inertias[j]
        scaled.inertias[j] = pin.Inertia(body.mass, s * body.lever, s * s * body.inertia)
    base = model.inertias[1]
    scaled.inertias[1] = pin.Inertia(base.mass, base.lever, s * s * base.inertia)
    similar = SpaceRobot(scaled, validate=False, name="scaled point masses")
    q = np.array([0.4, 1.1])
    np.testing.assert_allclose(similar.generalized_inertia(q), s * s * point.generalized_inertia(q), rtol=1e-9)


@pytest.mark.parametrize("factor", [0.0, -1.0, np.nan, np.inf])
def test_a_collapsed_or_mirrored_link_is_refused(factor: float) -> None:
    model = paper_two_link().robot.model
    scales = np.ones(model.njoints)
    scales[3] = factor
    with pytest.raises(InvalidRobotError, match="joint2"):
        scaled_lengths(model, scales)
    with pytest.raises(ConfigurationError, match="shape"):
        scaled_lengths(model, np.ones(3))


def test_invalid_perturbed_plants_are_refused_with_a_project_error() -> None:
    robot = paper_two_link().robot
    sample = draw_sample(robot, GEOMETRY, 0, 0)
    bad_length = dataclasses.replace(sample, link_length_scale=np.array([1.0, -0.2]))
    with pytest.raises(InvalidRobotError, match="length factor"):
        perturbed_robot(robot, bad_length)
    bad_mass = dataclasses.replace(sample, link_mass_scale=np.array([1.0, -0.5]))
    with pytest.raises(InvalidRobotError, match="mass"):
        perturbed_robot(robot, bad_mass)
    bad_moments = dataclasses.replace(sample, link_inertia_scale=np.array([[1.0, 1.0, 1.0], [-3.0, 1.0, 1.0]]))
    with pytest.raises(InvalidRobotError, match="link2"):
        perturbed_robot(robot, bad_moments)
    # a robot shrunk to a speck (lengths x 1e-8, rotational inertias x 1e-16): every body passes on its own,
    # but the reduction's H_b (kg next to kg m^2) is refused as ill-conditioned
    model = scaled_lengths(robot.model, np.full(robot.model.njoints, 1e-8))
    for j in range(1, model.njoints):
        body = model.inertias[j]
        model.inertias[j] = pin.Inertia(body.mass, 1e-8 * body.lever, 1e-16 * body.inertia)
    with pytest.raises(InvalidRobotError, match="H_b"):
        SpaceRobot(model)


@pytest.mark.parametrize("name", ["link_length", "base_length"])
@pytest.mark.parametrize("value", [1.0, -0.1, np.nan])
def test_geometric_spreads_are_relative_and_below_one(name: str, value: float) -> None:
    with pytest.raises(ConfigurationError, match=name):
        Uncertainty(**{name: value})
    with pytest.raises(ConfigurationError, match=name):
        Uncertainty.from_mapping({name: value})


def test_geometric_spreads_default_off_and_from_mapping() -> None:
    assert Uncertainty().link_length == 0.0 and Uncertainty().base_length == 0.0
    u = Uncertainty.from_mapping({"link_length": 0.2, "base_length": 0.1})
    assert (u.link_length, u.base_length) == (0.2, 0.1)
    assert u.as_dict()["link_length"] == 0.2
    robot = paper_two_link().robot
    none = draw_sample(robot, Uncertainty.none(), 0, 0)
    assert perturbed_robot(robot, none).model.jointPlacements[3] == robot.model.jointPlacements[3]


def test_campaign_rows_record_the_length_factors() -> None:
    pytest.importorskip("pyarrow")
    from ffsr_pin import campaign

    scenario = dataclasses.replace(paper_two_link(), t_final=0.05)
    u = dataclasses.replace(Uncertainty.none(), link_length=0.3)
    rows = campaign.run_batch(scenario, u, 3, [(0, ["pd"]), (1, ["pd"])], campaign.RunOptions())
    schema = campaign.store_schema(scenario, u)
    for index, row in enumerate(rows):
        sample = draw_sample(scenario.robot, u, 3, index)
        assert row["status"] == "ok"
        assert row["link_length_scale_1"] == sample.link_length_scale[0] != 1.0
        assert row["link_length_scale_2"] == sample.link_length_scale[1]
        assert "link_length_scale_2" in schema.names and "base_length_scale" in schema.names
    assert rows[0]["max_error_1"] != rows[1]["max_error_1"]
