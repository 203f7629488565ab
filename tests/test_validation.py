"""Loading and validating robot descriptions (issue 12, items 1, 4, 7 and 9).

A zero joint axis aborts the process inside Pinocchio's C++ (SIGABRT), so the
tests of that defect run the load in a child process: an abort fails the test
instead of killing pytest.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ffsr_pin
from ffsr_pin import FfsrPinError, InvalidRobotError, SpaceRobot, check, cli
from ffsr_pin.exceptions import MissingMeshError, RobotDescriptionWarning
from urdf_factory import inertial_xml

BASE = f'<link name="base">{inertial_xml(100.0, np.zeros(3), np.eye(3) * 10)}</link>'
SRC = str(Path(ffsr_pin.__file__).resolve().parents[1])


def link(name: str, mass: float = 1.0, moments: tuple[float, float, float] = (1.0, 1.0, 1.0),
         com: float = 0.2) -> str:
    return f'<link name="{name}">{inertial_xml(mass, np.array([com, 0.0, 0.0]), np.diag(moments))}</link>'


def joint(name: str, parent: str, child: str, kind: str = "revolute", axis: str = "0 0 1",
          extra: str = "") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0.5 0 0" rpy="0.3 0 0"/><axis xyz="{axis}"/>'
            f'<limit lower="-1" upper="1" effort="1" velocity="1"/>{extra}</joint>')


def write(tmp_path: Path, body: str, *, name: str = "r.urdf", encoding: str = "utf-8") -> Path:
    path = tmp_path / name
    path.write_bytes(f'<?xml version="1.0" encoding="{encoding}"?><robot name="r">{body}</robot>'.encode(encoding))
    return path


def run_child(script: str, *args: str) -> subprocess.CompletedProcess[str]:
    """Run ``script`` in a fresh interpreter (ffsr_pin from this checkout): an abort is a return code < 0."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([SRC, os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script), *args], capture_output=True,
                          text=True, env=env, timeout=300)


def example_robot_file(subpath: str) -> Path:
    example_robot_data = pytest.importorskip("example_robot_data")
    path = Path(example_robot_data.getModelPath(subpath)) / subpath
    if not path.is_file():
        pytest.skip(f"example-robot-data has no {subpath}")
    return path


# ---------------------------------------------------------------------------- item 1: joint axes
BAD_AXES = ["0 0 0", "0 0 1e-320", "1e-200 0 0"]


@pytest.mark.parametrize("axis", BAD_AXES)
def test_zero_or_underflowing_axis_is_refused_by_from_urdf_and_check(tmp_path: Path, axis: str) -> None:
    path = write(tmp_path, BASE + joint("shoulder", "base", "arm", axis=axis) + link("arm"))
    child = run_child("""
        import sys
        from ffsr_pin import InvalidRobotError, SpaceRobot, check
        try:
            SpaceRobot.from_urdf(sys.argv[1])
        except InvalidRobotError as error:
            print("refused:", error.item, error)
        report = check.check_urdf(sys.argv[1])
        print("check:", report.passed, [c.detail for c in report.checks if c.name == "urdf_file"][0])
    """, str(path))
    assert child.returncode == 0, f"the child died (return code {child.returncode}): {child.stderr[-300:]}"
    refused, checked = child.stdout.splitlines()
    assert refused.startswith("refused: shoulder ") and "'shoulder'" in refused and "axis" in refused
    assert checked.startswith("check: False ") and "'shoulder'" in checked


def test_every_bad_axis_is_listed(tmp_path: Path) -> None:
    body = (BASE + joint("j1", "base", "a1", axis="0 0 0") + link("a1")
            + joint("j2", "a1", "a2", kind="prismatic", axis="nan 0 1") + link("a2")
            + joint("j3", "a2", "a3", kind="continuous", axis="1 0") + link("a3"))
    with pytest.raises(InvalidRobotError) as info:
        SpaceRobot.from_urdf(write(tmp_path, body))
    assert all(f"joint '{name}'" in str(info.value) for name in ("j1", "j2", "j3"))
    assert info.value.items == ["j1", "j2", "j3"]


HAND_BUILT = """
    import sys
    import numpy as np
    import pinocchio as pin
    from ffsr_pin import InvalidRobotError, SpaceRobot
    axis = np.array([float(x) for x in sys.argv[1].split()])
    model = pin.Model()
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(base, pin.Inertia(100.0, np.zeros(3), 10 * np.eye(3)), pin.SE3.Identity())
    arm = model.addJoint(base, pin.JointModelRevoluteUnaligned(axis), pin.SE3(np.eye(3), np.array([0.5, 0, 0])),
                         "shoulder")
    model.appendBodyToJoint(arm, pin.Inertia(1.0, np.array([0.3, 0, 0]), np.eye(3)), pin.SE3.Identity())
    try:
        robot = SpaceRobot(model)
        robot.generalized_inertia(np.zeros(robot.nq_joints))  # builds the compiled kernel when it can
        print("accepted")
    except InvalidRobotError as error:
        print("refused:", error.item, error)
"""


@pytest.mark.parametrize("axis", ["0 0 0", "0 0 1e-320", "0 0 2"])
def test_non_unit_axis_of_a_hand_built_model_is_refused(axis: str) -> None:
    child = run_child(HAND_BUILT, axis)
    assert child.returncode == 0, f"the child died (return code {child.returncode}): {child.stderr[-300:]}"
    assert child.stdout.startswith("refused: shoulder ") and "unit axis" in child.stdout


def test_hand_built_model_with_a_unit_axis_is_accepted() -> None:
    child = run_child(HAND_BUILT, "0.6 0 0.8")
    assert child.returncode == 0 and child.stdout.strip() == "accepted", child.stdout + child.stderr[-300:]


def test_zero_axis_in_a_scenario_file_is_refused(tmp_path: Path) -> None:
    write(tmp_path, BASE + joint("shoulder", "base", "arm", axis="0 0 0") + link("arm"))
    scenario = tmp_path / "s.toml"
    scenario.write_text('[robot]\nurdf = "r.urdf"\n[controller]\nname = "pd"\nKp = 20.0\nKd = 15.0\n'
                        '[trajectory]\nkind = "quintic"\ngoal = [0.5]\nduration = 1.0\n'
                        '[simulation]\nduration = 0.1\ncontrol_period = 0.001\n')
    child = run_child("""
        import sys
        from ffsr_pin import FfsrPinError, cli, config
        try:
            config.load_scenario(sys.argv[1])
        except FfsrPinError as error:
            print("refused:", error)
        sys.exit(cli.main(["check", sys.argv[1]]))
    """, str(scenario))
    assert child.returncode == cli.EXIT_ERROR, f"return code {child.returncode}: {child.stderr[-300:]}"
    assert child.stdout.startswith("refused:") and "'shoulder'" in child.stdout and "axis" in child.stdout
    assert "'shoulder'" in child.stderr and "Traceback" not in child.stderr


# ---------------------------------------------------------------------------- item 4: mimic joints
MIMIC = (BASE + joint("j1", "base", "a1") + link("a1")
         + joint("j2", "a1", "a2", extra='<mimic joint="j1" multiplier="2.0" offset="0.3"/>') + link("a2")
         + joint("j3", "a2", "a3", axis="0 1 0") + link("a3", 2.0, (0.5, 0.4, 0.3)))


def test_mimic_joints_are_locked_where_the_coupling_holds(tmp_path: Path) -> None:
    path = write(tmp_path, MIMIC)
    with pytest.warns(RobotDescriptionWarning, match=r"mimic.*'j2' \(follows 'j1'\)"):
        robot = SpaceRobot.from_urdf(path)
    assert robot.joint_names == ["j3"]  # not three independent joints
    # Reference: the model with independent joints at q1 = 0, q2 = 2 q1 + 0.3, with j1 and j2 held rigid:
    # the Schur complement of the base block in H restricted to (base, j3).
    free = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    data = free.createData()
    for q3 in (-0.7, 0.4):
        q_full = np.concatenate([pin.neutral(free)[:7], [0.0, 0.3, q3]])
        H = pin.crba(free, data, q_full)
        keep = [0, 1, 2, 3, 4, 5, 8]
        H = H[np.ix_(keep, keep)]
        M_ref = H[6:, 6:] - H[:6, 6:].T @ np.linalg.solve(H[:6, :6], H[:6, 6:])
        np.testing.assert_allclose(robot.generalized_inertia([q3]), M_ref, rtol=1e-12, atol=0)
    assert robot.total_mass == pytest.approx(sum(i.mass for i in free.inertias), rel=1e-15)


def test_mimic_joint_of_a_hand_built_model_is_refused(tmp_path: Path) -> None:
    model = pin.buildModelFromUrdf(str(write(tmp_path, MIMIC)), pin.JointModelFreeFlyer(), mimic=True)
    assert model.joints[model.getJointId("j2")].shortname() == "JointModelMimic"
    with pytest.raises(InvalidRobotError, match="'j2' is a mimic joint.*ABA") as info:
        SpaceRobot(model)
    assert info.value.item == "j2"


def test_example_robot_mimic_joints_stay_locked_when_nothing_is_locked() -> None:
    pytest.importorskip("example_robot_data")
    with pytest.warns(RobotDescriptionWarning, match="'panda_finger_joint2' \\(follows 'panda_finger_joint1'\\)"):
        robot = SpaceRobot.from_example_robot("panda", lock_joints=[])
    assert robot.n == 7 and not any("finger" in name for name in robot.joint_names)


# ---------------------------------------------------------------------------- item 9: merged bodies
def _declared_bad_links(path: Path) -> set[str]:
    """Links whose own inertial is unphysical, by an independent reading of the file."""
    bad = set()
    for element in ET.parse(path).getroot().findall("link"):
        inertial = element.find("inertial")
        if inertial is None:
            continue
        mass = float(inertial.find("mass").get("value"))  # type: ignore[union-attr]
        i = {k: float(inertial.find("inertia").get(k)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}  # type: ignore[union-attr]
        inertia = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]],
                            [i["ixz"], i["iyz"], i["izz"]]])
        if mass == 0.0 and not inertia.any():
            continue  # a frame link
        moments = np.linalg.eigvalsh(inertia)
        if mass <= 0.0 or moments[0] <= 0.0 or moments[2] > moments[0] + moments[1] + 1e-9 * moments.sum():
            bad.add(element.get("name"))
    return bad


@pytest.mark.parametrize("subpath, sensor_link", [
    ("talos_data/robots/talos_reduced.urdf", "rgbd_optical_frame"),
    ("anymal_b_simple_description/robots/anymal.urdf", "base"),
])
def test_real_robots_with_unphysical_fixed_links_load(subpath: str, sensor_link: str) -> None:
    path = example_robot_file(subpath)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = SpaceRobot.from_urdf(path)
    messages = [str(w.message) for w in caught if issubclass(w.category, RobotDescriptionWarning)
                and "unphysical inertial" in str(w.message)]
    assert len(messages) == 1  # one warning, listing every pre-merge link
    bad = _declared_bad_links(path)
    assert sensor_link in bad
    assert all(f"link {name!r}" in messages[0] for name in bad)
    # The dynamics uses Pinocchio's merged bodies, unchanged, and every one of them is physical.
    reference = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    assert robot.model.nv == reference.nv
    for j in range(1, reference.njoints):
        mine, theirs = robot.model.inertias[j], reference.inertias[j]
        assert mine.mass == theirs.mass and np.array_equal(mine.inertia, theirs.inertia)
        moments = np.linalg.eigvalsh(theirs.inertia)
        assert theirs.mass > 0 and moments[0] > 0 and moments[2] <= moments[0] + moments[1] * (1 + 1e-9)


def test_both_loaders_follow_the_same_rule() -> None:
    path = example_robot_file("talos_data/robots/talos_left_arm.urdf")
    found = {}
    for loader, load in (("from_urdf", lambda: SpaceRobot.from_urdf(path)),
                         ("from_example_robot", lambda: SpaceRobot.from_example_robot("talos_arm"))):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            load()
        found[loader] = {name for name in _declared_bad_links(path)
                         for w in caught if "unphysical inertial" in str(w.message) and f"'{name}'" in str(w.message)}
    assert found["from_urdf"] == found["from_example_robot"] == _declared_bad_links(path) != set()


def test_every_bad_moving_body_is_reported(tmp_path: Path) -> None:
    body = (BASE + joint("j1", "base", "a1") + link("a1", 0.0)
            + joint("j2", "a1", "a2") + '<link name="a2"/>' + joint("tip", "a2", "pad", kind="fixed")
            + link("pad", 1.0, (0.1, 0.1, 1.0)) + joint("j3", "a2", "a3") + link("a3"))
    with pytest.raises(InvalidRobotError) as info:
        SpaceRobot.from_urdf(write(tmp_path, body))
    message = str(info.value)
    assert "'a1'" in message and "mass" in message
    assert "'a2' (with merged link(s) 'pad')" in message and "triangle" in message
    assert info.value.items == ["a1", "a2"] and "'a3'" not in message


# ---------------------------------------------------------------------------- item 7: file input
def test_latin1_file_is_refused_naming_the_encoding(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + joint("schulter_gelenk_ä", "base", "oberarm_ö") + link("oberarm_ö"),
                 encoding="iso-8859-1")
    with pytest.raises(InvalidRobotError, match="not UTF-8.*0xe4.*'iso-8859-1'.*re-save it as UTF-8"):
        SpaceRobot.from_urdf(path)


def test_utf8_file_with_non_ascii_names_loads(tmp_path: Path) -> None:
    robot = SpaceRobot.from_urdf(write(tmp_path, BASE + joint("schulter_ä", "base", "oberarm_ö") + link("oberarm_ö")))
    assert robot.joint_names == ["schulter_ä"] and "oberarm_ö" in robot.frame_names


def test_utf16_file_is_refused_naming_the_encoding(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + joint("j1", "base", "arm") + link("arm"), encoding="utf-16")
    with pytest.raises(InvalidRobotError, match="UTF-16.*reads UTF-8 only"):
        SpaceRobot.from_urdf(path)


def test_directory_is_refused_as_a_directory(tmp_path: Path) -> None:
    folder = tmp_path / "robot.urdf"
    folder.mkdir()
    for load in (SpaceRobot.from_urdf, check.check_urdf):
        with pytest.raises(InvalidRobotError, match="is a directory"):
            load(folder)


URDFDOM_CASES = {  # the structure is refused before Pinocchio sees it (tests/test_urdf_structure.py) ...
    "two_roots": (BASE + link("spare") + joint("j1", "base", "arm") + link("arm"),
                  "2 root links, no joint's child: 'base', 'spare'"),
    "dangling": (BASE + joint("j1", "base", "nowhere"), "joint 'j1': its child link 'nowhere' is not a <link>"),
    "duplicate": (BASE + joint("j1", "base", "arm") + link("arm") + link("arm"), "link 'arm' is defined twice"),
    # ... what only urdfdom refuses comes with its reason
    "no_limits": (BASE + joint("j1", "base", "arm").replace('<limit lower="-1" upper="1" effort="1" velocity="1"/>',
                                                            "") + link("arm"),
                  "Joint [j1] is of type REVOLUTE but it does not specify limits"),
}


@pytest.mark.parametrize("case", sorted(URDFDOM_CASES))
def test_urdfdom_reason_is_in_the_error(tmp_path: Path, capfd: pytest.CaptureFixture[str], case: str) -> None:
    body, reason = URDFDOM_CASES[case]
    with pytest.raises(InvalidRobotError) as info:
        SpaceRobot.from_urdf(write(tmp_path, body))
    assert reason in str(info.value)
    assert reason not in capfd.readouterr().err  # in the error, not scattered on stderr


def test_missing_mesh_is_a_project_error_naming_mesh_and_dirs(tmp_path: Path) -> None:
    mesh = '<visual><geometry><mesh filename="package://no_such_pkg/meshes/arm.stl"/></geometry></visual>'
    path = write(tmp_path, BASE + joint("j1", "base", "arm") + link("arm").replace("</link>", mesh + "</link>"))
    robot = SpaceRobot.from_urdf(path, package_dirs=[str(tmp_path / "pkgs")])
    with pytest.raises(MissingMeshError) as info:
        robot.visual_model  # noqa: B018
    assert isinstance(info.value, FfsrPinError)
    assert info.value.mesh == "package://no_such_pkg/meshes/arm.stl"
    assert "package://no_such_pkg/meshes/arm.stl" in str(info.value) and str(tmp_path / "pkgs") in str(info.value)


def _bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    files = {
        "latin1": (write(tmp_path, BASE + joint("gelenk_ä", "base", "arm") + link("arm"), name="latin1.urdf",
                         encoding="iso-8859-1"), "not UTF-8"),
        "utf16": (write(tmp_path, BASE + joint("j1", "base", "arm") + link("arm"), name="utf16.urdf",
                        encoding="utf-16"), "UTF-16"),
    }
    for case, (body, reason) in URDFDOM_CASES.items():
        files[case] = (write(tmp_path, body, name=f"{case}.urdf"), reason)
    return files


def test_cli_check_reports_the_real_problem_without_traceback(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for case, (path, reason) in _bad_files(tmp_path).items():
        code = cli.main(["check", str(path)])
        out, err = capsys.readouterr()
        assert code != 0, case
        assert reason in out and "Traceback" not in err, (case, out, err)
    (tmp_path / "folder.urdf").mkdir()
    code = cli.main(["check", str(tmp_path / "folder.urdf")])
    out, err = capsys.readouterr()
    assert code == cli.EXIT_ERROR
    assert err.strip() == f"ffsr-pin: error: {tmp_path / 'folder.urdf'}: is a directory, not a URDF file"
