"""Hostile URDFs (issue 23, items 1, 9 and 12): structures Pinocchio crashes on, unphysical numbers, XML text.

Pinocchio walks the link tree urdfdom builds without checking it: a kinematic loop through the root
makes it recurse until the process dies (SIGSEGV), so the structure tests load in a child process, where
a crash is a negative return code and not the end of pytest.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest

from ffsr_pin import InvalidRobotError, SpaceRobot, check, cli
from ffsr_pin.model.description import describe_robot, robot_from_description
from ffsr_pin.model.robot import TWO_LINK_URDF
from test_validation import BASE, joint, link, run_child, write

# ---------------------------------------------------------------------------- item 1: not one tree
#: name -> (links and joints, a phrase of the refusal). Each is a way for the links and joints not to be a tree.
NOT_A_TREE = {
    # the root 'c' carries 'base', whose chain closes on itself: Pinocchio recursed until SIGSEGV
    "loop_through_the_base": (BASE + link("a") + link("c") + joint("j1", "base", "a")
                              + joint("j2", "a", "base", kind="fixed") + joint("j3", "c", "base"),
                              "link 'base' is the child of two joints"),
    "four_bar": (BASE + link("a") + link("b") + link("c") + joint("j1", "base", "a") + joint("j2", "a", "b")
                 + joint("j3", "b", "c") + joint("j4", "c", "a"), "link 'a' is the child of two joints"),
    "joint_on_itself": (BASE + link("a") + joint("j1", "base", "a") + joint("j2", "a", "a"),
                        "joint 'j2' has link 'a' as both its parent and its child"),
    # a cycle not attached to the root: Pinocchio dropped it silently (a lighter robot)
    "detached_cycle": (BASE + link("a") + link("b") + link("c") + joint("j1", "base", "a") + joint("j2", "b", "c")
                       + joint("j3", "c", "b"), "kinematic loop: link(s) 'b', 'c'"),
    "every_link_a_child": (BASE + link("a") + joint("j1", "base", "a") + joint("j2", "a", "base"),
                           "no root link"),
    "missing_parent": (BASE + link("a") + joint("j1", "nowhere", "a"),
                       "joint 'j1': its parent link 'nowhere' is not a <link>"),
    "missing_child": (BASE + link("a") + joint("j1", "base", "a") + joint("j2", "a", "nowhere"),
                      "joint 'j2': its child link 'nowhere' is not a <link>"),
    "duplicate_link": (BASE + link("a") + link("a") + joint("j1", "base", "a"), "link 'a' is defined twice"),
    "duplicate_joint": (BASE + link("a") + link("b") + joint("j1", "base", "a") + joint("j1", "a", "b"),
                        "joint 'j1' is defined twice"),
    "two_roots": (BASE + link("a") + link("spare") + joint("j1", "base", "a"), "2 root links"),
    "no_parent_tag": (BASE + link("a") + joint("j1", "base", "a").replace('<parent link="base"/>', ""),
                      "joint 'j1' has no <parent"),
    "unknown_type": (BASE + link("a") + joint("j1", "base", "a", kind="hinge"), "type 'hinge'"),
    "link_named_universe": (BASE + link("universe") + joint("j1", "base", "universe"),
                            "link 'universe' has the name Pinocchio gives to the world"),
    "joint_named_root_joint": (BASE + link("a") + joint("root_joint", "base", "a"),
                               "joint 'root_joint' has the name Pinocchio gives to the free flyer"),
    "mimic_of_nothing": (BASE + link("a") + link("b") + joint("j1", "base", "a")
                         + joint("j2", "a", "b", extra='<mimic joint="nowhere"/>'),
                         "<mimic joint='nowhere'> must name another moving joint"),
}


def test_every_way_of_not_being_a_tree_is_refused_before_pinocchio_sees_the_file(tmp_path: Path) -> None:
    paths = {case: str(write(tmp_path, body, name=f"{case}.urdf")) for case, (body, _) in NOT_A_TREE.items()}
    child = run_child("""
        import json, sys
        from ffsr_pin import InvalidRobotError, SpaceRobot, check
        from ffsr_pin.sim.target import Target
        for case, path in json.loads(sys.argv[1]).items():
            out = {}
            for loader, load in (("robot", SpaceRobot.from_urdf), ("target", Target.from_urdf)):
                try:
                    load(path)
                    out[loader] = "accepted"
                except InvalidRobotError as error:
                    out[loader] = str(error)
            report = check.check_urdf(path)
            out["check"] = [[c.name, c.status, c.detail] for c in report.checks[:1]]
            print(json.dumps([case, out]), flush=True)
    """, json.dumps(paths))
    assert child.returncode == 0, f"the child died (return code {child.returncode}): {child.stderr[-500:]}"
    seen = dict(json.loads(line) for line in child.stdout.splitlines())
    assert set(seen) == set(NOT_A_TREE)
    for case, (_, phrase) in NOT_A_TREE.items():
        out = seen[case]
        assert phrase in out["robot"] and phrase in out["target"], (case, out)
        assert out["check"][0][:2] == ["urdf_file", "fail"] and phrase in out["check"][0][2], (case, out)
        assert "\n" not in out["robot"] and "urdfdom" not in out["robot"], (case, out)  # ours, before Pinocchio


def test_real_trees_are_not_refused() -> None:
    """Every URDF of example-robot-data (real robots, several with fixed frames, mimic joints) passes."""
    example_robot_data = pytest.importorskip("example_robot_data")
    from ffsr_pin.validation import check_urdf_file

    files = sorted(Path(example_robot_data.getModelPath("")).glob("**/*.urdf"))
    refused = {}
    for path in files:
        try:
            check_urdf_file(path)
        except InvalidRobotError as error:
            refused[path.name] = str(error)
    assert len(files) - len(refused) >= 50
    # the few it refuses have a real defect, which Pinocchio refuses too (a missing link, no link) or which
    # SpaceRobot.from_urdf refused anyway (a mimic joint following a joint the file does not have)
    defects = ("is not a <link> of the file", "the URDF has no <link>", "must name another moving joint")
    for name, message in refused.items():
        assert any(defect in message for defect in defects), (name, message)


def test_a_crash_inside_pinocchios_parser_is_reported_on_the_real_stderr(tmp_path: Path) -> None:
    """The parser runs with fd 2 redirected (urdfdom's reasons are captured); a fatal signal there must still
    be reported where the user sees it, not in the sink."""
    child = run_child("""
        import faulthandler, sys
        import pinocchio as pin
        from ffsr_pin import SpaceRobot

        def crashing_parser(*args, **kwargs):
            faulthandler._sigsegv()  # what a structure Pinocchio cannot walk did

        pin.buildModelFromUrdf = crashing_parser
        SpaceRobot.from_urdf(sys.argv[1])
    """, TWO_LINK_URDF)
    assert child.returncode < 0  # it did crash
    assert "Fatal Python error: Segmentation fault" in child.stderr and "build_urdf_model" in child.stderr


def test_the_stderr_redirection_leaves_the_fault_handler_as_it_found_it() -> None:
    import faulthandler

    from ffsr_pin.model.urdf_reading import build_urdf_model

    was = faulthandler.is_enabled()
    try:
        for state in (False, True):
            faulthandler.enable() if state else faulthandler.disable()
            build_urdf_model(TWO_LINK_URDF)
            assert faulthandler.is_enabled() is state
    finally:
        faulthandler.enable() if was else faulthandler.disable()


# ---------------------------------------------------------------------------- item 9: physical numbers
#: name -> (a joint's or link's XML, the phrase of the refusal). Each is a number no physical robot has.
UNPHYSICAL = {
    "negative_damping": (joint("j1", "base", "arm", extra='<dynamics damping="-0.5"/>') + link("arm"),
                         'joint \'j1\': <dynamics damping="-0.5"> is negative'),
    "negative_friction": (joint("j1", "base", "arm", extra='<dynamics friction="-1"/>') + link("arm"),
                          'joint \'j1\': <dynamics friction="-1"> is negative'),
    "limits_swapped": (joint("j1", "base", "arm").replace('lower="-1" upper="1"', 'lower="2" upper="-2"')
                       + link("arm"), "the lower position limit is above the upper one"),
    "negative_effort": (joint("j1", "base", "arm").replace('effort="1"', 'effort="-5"') + link("arm"),
                        '<limit effort="-5"> is negative'),
    "negative_velocity": (joint("j1", "base", "arm").replace('velocity="1"', 'velocity="-3"') + link("arm"),
                          '<limit velocity="-3"> is negative'),
    "nan_limit": (joint("j1", "base", "arm").replace('upper="1"', 'upper="nan"') + link("arm"),
                  "upper='nan' is not finite"),
    "nan_mass": (joint("j1", "base", "arm") + link("arm").replace('<mass value="1"/>', '<mass value="nan"/>'),
                 "link 'arm': <mass> value='nan' is not finite"),
    "negative_mass_of_a_fixed_link": (joint("j1", "base", "arm") + link("arm") + joint("f", "arm", "tip", kind="fixed")
                                      + link("tip", mass=-0.1), "link 'tip': <mass value=\"-0.1\"> is negative"),
    "inf_inertia": (joint("j1", "base", "arm") + link("arm").replace('ixx="1"', 'ixx="inf"'),
                    "<inertia> ixx='inf' is not finite"),
    "nan_inertial_origin": (joint("j1", "base", "arm")
                            + link("arm", com=0.0).replace('<origin xyz="0 0 0"', '<origin xyz="nan 0 0"'),
                            "<inertial><origin> xyz='nan 0 0' is not finite"),
    "nan_joint_origin": (joint("j1", "base", "arm").replace('rpy="0.3 0 0"', 'rpy="0.3 nan 0"') + link("arm"),
                         "<origin> rpy='0.3 nan 0' is not finite"),
    "nan_mimic_multiplier": (joint("j1", "base", "arm") + link("arm") + joint("j2", "arm", "b",
                             extra='<mimic joint="j1" multiplier="nan"/>') + link("b"),
                             "<mimic> multiplier='nan' is not finite"),
}


@pytest.mark.parametrize("case", sorted(UNPHYSICAL))
def test_every_unphysical_number_is_refused_by_loading_and_by_check(tmp_path: Path, case: str) -> None:
    body, phrase = UNPHYSICAL[case]
    path = write(tmp_path, BASE + body)
    with pytest.raises(InvalidRobotError) as info:
        SpaceRobot.from_urdf(path)
    assert phrase in str(info.value)
    report = check.check_urdf(path)
    urdf_file = report.checks[0]
    assert (urdf_file.name, urdf_file.status) == ("urdf_file", "fail") and phrase in urdf_file.detail
    assert not report.passed


def test_check_lists_every_unphysical_number_of_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    body = (BASE + joint("j1", "base", "a", extra='<dynamics damping="-1"/>') + link("a")
            + joint("j2", "a", "b").replace('lower="-1" upper="1"', 'lower="1" upper="0"') + link("b"))
    path = write(tmp_path, body)
    code = cli.main(["check", str(path)])
    out = capsys.readouterr().out
    assert code == cli.EXIT_CHECK_FAILED
    assert 'joint \'j1\': <dynamics damping="-1"> is negative' in out and "joint 'j2'" in out


def test_a_hand_built_model_with_negative_damping_or_swapped_limits_is_refused() -> None:
    import numpy as np
    import pinocchio as pin

    for field, value in (("damping", -1.0), ("friction", -0.1), ("effortLimit", -2.0), ("velocityLimit", -1.0),
                         ("lowerPositionLimit", 5.0)):
        model = SpaceRobot.from_urdf(TWO_LINK_URDF).model
        vector = np.array(getattr(model, field))
        vector[-1] = value  # the last joint (lowerPositionLimit: above its upper limit)
        setattr(model, field, vector)
        with pytest.raises(InvalidRobotError, match="joint2"):
            SpaceRobot(model)
    SpaceRobot(pin.Model(SpaceRobot.from_urdf(TWO_LINK_URDF).model))  # the untouched model is accepted


# ---------------------------------------------------------------------------- item 12: URDF text
def test_from_urdf_accepts_the_xml_text_and_builds_the_same_robot() -> None:
    import numpy as np

    text = Path(TWO_LINK_URDF).read_text(encoding="utf-8")
    from_file, from_text = SpaceRobot.from_urdf(TWO_LINK_URDF), SpaceRobot.from_urdf(text)
    assert from_text.source is None and from_text.n == from_file.n
    rng = np.random.default_rng(0)
    q = rng.standard_normal(from_file.n)
    assert np.array_equal(from_text.generalized_inertia(q), from_file.generalized_inertia(q))
    # the text is what describes it: a saved result rebuilds it, a pickled one keeps it
    description = describe_robot(from_text)
    assert description is not None and description["urdf"] == text and description["source"] is None
    rebuilt = robot_from_description(description)
    assert np.array_equal(rebuilt.generalized_inertia(q), from_file.generalized_inertia(q))
    assert pickle.loads(pickle.dumps(from_text))._urdf_xml == text
    assert len(from_text.visual_model.geometryObjects) == len(from_file.visual_model.geometryObjects)


def test_from_urdf_refuses_bad_xml_text_naming_it_in_one_line() -> None:
    text = Path(TWO_LINK_URDF).read_text(encoding="utf-8")
    looped = text.replace("</robot>", '<joint name="back" type="fixed"><parent link="link2"/>'
                                      '<child link="link1"/></joint></robot>')
    for bad, phrase in ((looped, "URDF text: link 'link1' is the child of two joints"),
                        ("<robot", "URDF text: malformed XML")):
        with pytest.raises(InvalidRobotError) as info:
            SpaceRobot.from_urdf(bad)
        assert str(info.value).startswith(phrase) and "\n" not in str(info.value)


def test_a_string_that_is_neither_a_path_nor_xml_is_named_in_one_short_line() -> None:
    for bad in ("x" * 3000, "robot text\nwith lines"):
        with pytest.raises(InvalidRobotError) as info:
            SpaceRobot.from_urdf(bad)
        message = str(info.value)
        assert "\n" not in message and len(message) < 250 and "expected a URDF file path or URDF XML text" in message
