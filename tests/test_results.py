"""Saved results are portable: the ``.npz`` embeds the robot it needs, so it can be viewed after the URDF moved.

The reference for each rebuilt robot is the robot that was simulated, loaded independently from its
original source before the source was removed; they must agree exactly in structure and to rounding in
kinematics and dynamics.
"""

from __future__ import annotations

import json
import logging
import pickle
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ffsr_pin
from ffsr_pin import PDController, SimulationResult, SpaceRobot, cli, config, simulate, viz
from ffsr_pin.trajectories import QuinticPointToPoint
from urdf_factory import TRIANGLE_STL, meshed_urdf

TRIANGLE = "package://mesh_pkg/meshes/triangle.stl"


def assert_same_robot(rebuilt: SpaceRobot, reference: SpaceRobot, seed: int = 0) -> None:
    """Same joints, frames, bodies; same frame placements and M* at seeded random states (rounding)."""
    assert rebuilt.joint_names == reference.joint_names and rebuilt.frame_names == reference.frame_names
    np.testing.assert_allclose([i.mass for i in rebuilt.model.inertias],
                               [i.mass for i in reference.model.inertias], rtol=1e-14)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        q, _ = reference.random_state(rng)
        for robot in (rebuilt, reference):
            pin.framesForwardKinematics(robot.model, robot.data, robot.full_configuration(q))
        for a, b in zip(rebuilt.data.oMf, reference.data.oMf, strict=True):
            np.testing.assert_allclose(a.homogeneous, b.homogeneous, rtol=0, atol=1e-12)
        M = reference.generalized_inertia(q)
        np.testing.assert_allclose(rebuilt.generalized_inertia(q), M, rtol=0, atol=1e-12 * np.abs(M).max())


def mesh_paths(robot: SpaceRobot) -> list[Path]:
    return [Path(g.meshPath) for g in robot.visual_model.geometryObjects]


def test_a_result_is_viewable_after_its_urdf_is_gone(tmp_path: Path, capsys, caplog) -> None:
    """simulate -> delete the URDF -> view --html; then the meshes move too ("another machine")."""
    (tmp_path / "mesh_pkg" / "meshes").mkdir(parents=True)  # found as the URDF folder's parent
    (tmp_path / "mesh_pkg" / "meshes" / "triangle.stl").write_text(TRIANGLE_STL)
    robots = tmp_path / "robots"
    robots.mkdir()
    (robots / "meshed.urdf").write_text(meshed_urdf([TRIANGLE, TRIANGLE, TRIANGLE]))
    scenario = tmp_path / "meshed.toml"
    scenario.write_text('[robot]\nurdf = "robots/meshed.urdf"\n[controller]\nname = "pd"\n'
                        '[trajectory]\nkind = "quintic"\ngoal = [0.2, -0.1]\nduration = 0.05\n'
                        '[simulation]\nduration = 0.05\n')
    reference = SpaceRobot.from_urdf(robots / "meshed.urdf")
    out = tmp_path / "out"
    assert cli.main(["-q", "simulate", str(scenario), "--out", str(out), "--no-figures"]) == 0
    shutil.rmtree(robots)  # the URDF is gone; the result must not need it

    code = cli.main(["-q", "view", str(out / "pd.npz"), "--html", str(tmp_path / "playback.html")])
    assert code == 0, capsys.readouterr().err
    assert (tmp_path / "playback.html").stat().st_size > 0
    result = ffsr_pin.SimulationResult.load(out / "pd.npz")
    rebuilt = viz.robot_for_result(result)
    assert_same_robot(rebuilt, reference)
    triangle = tmp_path / "mesh_pkg" / "meshes" / "triangle.stl"
    assert mesh_paths(rebuilt) == [triangle] * 3  # found in the folders recorded at simulation time

    # A loaded result saved again, or pickled (campaign series), still carries the robot.
    again = SimulationResult.load(result.save(tmp_path / "again.npz"))
    assert_same_robot(viz.robot_for_result(again), reference)
    assert_same_robot(viz.robot_for_result(pickle.loads(pickle.dumps(simulate_two_link_like(rebuilt)))), reference)

    # Another machine: the meshes are elsewhere. Without a hint the robot is drawn as shapes and a warning
    # names the missing meshes; --package-dir finds them (and simulate records its --package-dir).
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    shutil.move(str(tmp_path / "mesh_pkg"), str(moved / "mesh_pkg"))
    with caplog.at_level(logging.WARNING, logger="ffsr_pin.model.description"):
        shapes_only = viz.robot_for_result(result)
    assert shapes_only.visual_model.ngeoms == 0 and TRIANGLE in caplog.text
    assert_same_robot(shapes_only, reference)
    found = viz.robot_for_result(result, package_dirs=[str(moved)])
    assert mesh_paths(found) == [moved / "mesh_pkg" / "meshes" / "triangle.stl"] * 3
    code = cli.main(["-q", "view", str(out / "pd.npz"), "--html", str(tmp_path / "moved.html"),
                     "--package-dir", str(moved)])
    assert code == 0 and (tmp_path / "moved.html").stat().st_size > 0
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "meshed.urdf").write_text(meshed_urdf([TRIANGLE, TRIANGLE, TRIANGLE]))
    assert cli.main(["-q", "simulate", str(scenario), "--out", str(out), "--no-figures",
                     "--package-dir", str(moved)]) == 0
    assert ffsr_pin.SimulationResult.load(out / "pd.npz").robot_description["package_dirs"][0] == str(moved)


def simulate_two_link_like(robot: SpaceRobot) -> SimulationResult:
    """A 10 ms PD run of ``robot`` (any number of joints)."""
    trajectory = QuinticPointToPoint(np.zeros(robot.n), np.full(robot.n, 0.1), 0.05)
    return simulate(robot, PDController(robot.n, Kp=20.0, Kd=15.0), trajectory, t_final=0.01, dt=1e-3)


def test_an_example_robot_result_keeps_its_base_and_mount(tmp_path: Path) -> None:
    """Rebuilt from the file, not from the name alone: base mass, inertia and mount as simulated."""
    mount = pin.SE3(pin.rpy.rpyToMatrix(np.array([0.1, -0.2, 0.3])), np.array([0.05, -0.1, 0.4]))
    robot = SpaceRobot.from_example_robot("panda", base_mass=321.0, base_inertia=(40.0, 50.0, 60.0),
                                          base_size=0.8, mount=mount)
    path = simulate_two_link_like(robot).save(tmp_path / "panda.npz")
    rebuilt = viz.robot_for_result(ffsr_pin.SimulationResult.load(path))
    assert_same_robot(rebuilt, robot)
    np.testing.assert_allclose(rebuilt.model.inertias[1].inertia, robot.model.inertias[1].inertia, rtol=1e-14)


def test_files_without_an_embedded_robot_still_load_and_view(tmp_path: Path) -> None:
    """A file as written before the description was embedded: arrays and ``__meta__`` only."""
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    fresh = simulate_two_link_like(robot)
    path = tmp_path / "old.npz"
    np.savez_compressed(path, **fresh.arrays, __meta__=np.array(json.dumps(fresh.meta)))
    old = SimulationResult.load(path)
    assert old.meta == fresh.meta
    assert_same_robot(viz.robot_for_result(old), robot)
    assert viz.export_html(old, tmp_path / "old.html").stat().st_size > 0


def test_the_embedded_description_is_plain_json(tmp_path: Path) -> None:
    """The description is stored as JSON text (no pickle), with the URDF's text and absolute folders."""
    robot = config.robot_from_spec({"urdf": "two_link"}, base_dir=tmp_path)
    path = simulate_two_link_like(robot).save(tmp_path / "run.npz")
    with np.load(path, allow_pickle=False) as archive:
        embedded = json.loads(str(archive["__robot__"]))
    assert embedded["kind"] == "urdf" and embedded["urdf"] == Path(ffsr_pin.TWO_LINK_URDF).read_text()
    assert embedded["package_dirs"] == robot.package_dirs and all(Path(d).is_absolute()
                                                                     for d in embedded["package_dirs"])
    from ffsr_pin import description

    for bad, match in (({"kind": "sdf"}, "unknown kind"), ({"kind": "urdf"}, "no 'urdf'"),
                       ({"kind": "urdf", "urdf": "<robot"}, "embedded .* malformed XML")):
        with pytest.raises(ffsr_pin.FfsrPinError, match=match):
            description.robot_from_description(bad)
