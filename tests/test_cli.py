"""The ``ffsr-pin`` command line: exit codes, machine-readable output, files written, one-line errors.

Commands run in-process through :func:`ffsr_pin.cli.main` (fast); one test
runs the real console entry point in a subprocess to see exactly what a user
sees on stderr.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ffsr_pin
from ffsr_pin import ConfigurationError, cli, config
from scenario_factory import scenario_toml
from urdf_factory import TRIANGLE_STL, inertial_xml, meshed_urdf, random_chain_urdf

SHORT = scenario_toml(name="short", disturbance=True, duration=0.05)

NUMERICAL = {"P1", "P2", "coriolis_bias", "forward_dynamics", "momentum", "generalized_jacobian"}


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_check_paper_robot_passes(capsys) -> None:
    code, out, err = run(capsys, "check", ffsr_pin.TWO_LINK_URDF)
    assert code == 0, out + err
    assert "all 10 checks passed" in out or ("all 9 checks passed" in out and "pure Python" in out)
    assert "base/arm ratio" in out and "end_effector" in out


def test_check_json_parses_and_lists_every_check(capsys) -> None:
    code, out, _ = run(capsys, "check", "two_link", "--json", "--states", "2", "--seed", "3")
    assert code == 0
    report = json.loads(out)
    assert report["passed"] is True and report["failed"] == []
    kernel = {"kernel"} if report["dynamics_path"] == "compiled kernel" else set()
    assert {c["name"] for c in report["checks"]} == NUMERICAL | {"urdf_file", "structure", "inertias"} | kernel
    assert report["n"] == 2 and report["states"] == 2 and report["seed"] == 3
    # the masses are those of the URDF, summed independently here
    assert report["total_mass"] == pytest.approx(300.0 + 10.0 + 12.0)
    assert report["mass_ratio"] == pytest.approx(300.0 / 22.0)
    for check in report["checks"]:
        if check["residual"] is not None:
            assert 0.0 <= check["residual"] <= check["tolerance"]


def _massless_moving_link_urdf() -> str:
    return ('<?xml version="1.0"?><robot name="broken">'
            f'<link name="base">{inertial_xml(100.0, np.zeros(3), np.diag([10.0, 10.0, 10.0]))}</link>'
            '<joint name="j1" type="revolute"><parent link="base"/><child link="ghost"/>'
            '<origin xyz="0.5 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
            '<link name="ghost"/></robot>')


def test_check_broken_urdf_fails_naming_the_check(tmp_path: Path, capsys) -> None:
    path = tmp_path / "broken.urdf"
    path.write_text(_massless_moving_link_urdf())  # legal XML, but a moving body without mass
    code, out, err = run(capsys, "check", str(path))
    assert code == 1
    assert "FAILED: inertias" in out
    assert "'ghost'" in out
    assert err.strip() == "ffsr-pin: check failed: inertias"
    code, out, _ = run(capsys, "check", str(path), "--json")
    report = json.loads(out)
    assert code == 1 and report["failed"] == ["inertias"]
    assert {c["name"] for c in report["checks"] if c["status"] == "skip"} == NUMERICAL


def test_check_unphysical_moving_body_fails_inertias(tmp_path: Path, capsys) -> None:
    text = random_chain_urdf(2, seed=0).replace('izz="', 'izz="5', 1)  # breaks the triangle inequality of 'base'
    path = tmp_path / "triangle.urdf"
    path.write_text(text)
    code, out, err = run(capsys, "check", str(path))
    assert code == 1
    assert "check failed: inertias" in err and "'base'" in out and "triangle inequality" in out
    assert "PASS  urdf_file" in out  # the file is readable; the merged body the dynamics uses is at fault


def test_check_malformed_file_fails_and_missing_file_is_an_error(tmp_path: Path, capsys) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text("<robot><link name='a'>")
    code, out, err = run(capsys, "check", str(path))
    assert code == 1 and "urdf_file" in err and "malformed XML" in out
    code, out, err = run(capsys, "check", str(tmp_path / "absent.urdf"))
    assert code == 2 and err.strip() == f"ffsr-pin: error: {tmp_path / 'absent.urdf'}: no such file"


def test_check_scenario_file_checks_its_robot_and_zero_states_is_refused(capsys) -> None:
    paper = Path(__file__).resolve().parents[1] / "examples" / "paper_two_link.toml"
    code, out, _ = run(capsys, "check", str(paper), "--states", "1", "--json")
    assert code == 0 and json.loads(out)["source"] == ffsr_pin.TWO_LINK_URDF
    code, _, err = run(capsys, "check", "two_link", "--states", "0")
    assert code == 2 and err.strip() == "ffsr-pin: error: states must be >= 1, got 0"


def test_check_unknown_frame_lists_the_frames(capsys) -> None:
    code, _, err = run(capsys, "check", "two_link", "--frame", "nose")
    assert code == 2
    assert err.startswith("ffsr-pin: error: unknown frame 'nose'") and "end_effector" in err


def test_check_example_robot_arm(capsys) -> None:
    code, out, _ = run(capsys, "check", "--example-robot", "panda", "--base-mass", "400",
                       "--base-inertia", "60", "70", "80", "--states", "2", "--json")
    report = json.loads(out)
    assert code == 0 and report["passed"] and report["n"] == 7
    assert report["bodies"][0]["mass"] == pytest.approx(400.0, abs=1.0)


def test_simulate_writes_result_and_metrics(tmp_path: Path, capsys) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    code, out, err = run(capsys, "simulate", str(scenario), "--out", str(tmp_path / "out"))
    assert code == 0, err
    result = ffsr_pin.SimulationResult.load(tmp_path / "out" / "pd.npz")
    np.testing.assert_allclose(result.t, np.arange(51) * 1e-3, atol=1e-12)
    assert result.meta["controller"] == "pd" and result.q.shape == (51, 2)
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["controller"] == "pd" and metrics["scenario"] == "short"
    assert len(metrics["metrics"]["rms_error"]) == 2
    assert "\npd " in out  # the short table's row
    assert "| pd " in (tmp_path / "out" / "comparison.md").read_text()  # the long form
    assert (tmp_path / "out" / "errors.png").stat().st_size > 0


def test_compare_writes_a_row_per_controller(tmp_path: Path, capsys) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    code, out, _ = run(capsys, "--quiet", "compare", str(scenario), "--controllers", "pd,computed_torque",
                       "--out", str(tmp_path / "cmp"))
    assert code == 0
    table = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "| pd " in table and "| computed_torque " in table
    assert (tmp_path / "cmp" / "computed_torque.npz").is_file()
    assert (tmp_path / "cmp" / "compare_errors.png").stat().st_size > 0
    assert set(json.loads((tmp_path / "cmp" / "metrics.json").read_text())["controllers"]) == {
        "pd", "computed_torque"}


def test_compare_refuses_an_unknown_controller_before_running(tmp_path: Path, capsys) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    code, _, err = run(capsys, "compare", str(scenario), "--controllers", "pd,telepathy", "--out",
                       str(tmp_path / "cmp"))
    assert code == 2 and "'telepathy'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "cmp" / "pd.npz").exists()


def test_bad_scenario_is_one_line_and_debug_gives_the_exception(tmp_path: Path, capsys) -> None:
    scenario = tmp_path / "bad.toml"
    scenario.write_text(SHORT.replace('name = "pd"', 'name = "pd"\nKp = -3.0'))
    code, out, err = run(capsys, "simulate", str(scenario), "--out", str(tmp_path / "out"))
    assert code == 2 and out == ""
    assert err == (f"ffsr-pin: error: {scenario}: controller.Kp: negative gain -3; "
                   "gains must be > 0 (positive definite)\n")
    with pytest.raises(ConfigurationError):
        cli.main(["--debug", "simulate", str(scenario), "--out", str(tmp_path / "out")])
    with pytest.raises(ConfigurationError):
        cli.main(["simulate", str(scenario), "--out", str(tmp_path / "out"), "--debug"])


def test_view_of_a_missing_result_is_one_line(tmp_path: Path, capsys) -> None:
    code, _, err = run(capsys, "view", str(tmp_path / "none.npz"))
    assert code == 2 and err.startswith("ffsr-pin: error: ") and len(err.strip().splitlines()) == 1


def test_console_script_prints_no_traceback(tmp_path: Path) -> None:
    scenario = tmp_path / "bad.toml"
    scenario.write_text(SHORT.replace("duration = 0.05", "duration = -1.0"))
    process = subprocess.run([sys.executable, "-m", "ffsr_pin.cli", "simulate", str(scenario), "--out",
                              str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert process.returncode == 2
    assert process.stderr == f"ffsr-pin: error: {scenario}: simulation.duration: must be positive, got -1.0\n"
    assert "Traceback" not in process.stdout + process.stderr


def test_a_closed_stdout_pipe_exits_quietly() -> None:
    """`ffsr-pin check ... --json | head`: the reader is gone before the report is written. No traceback,
    the shell's SIGPIPE status 141."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # every write to the pipe now fails with EPIPE
    try:
        process = subprocess.run([sys.executable, "-m", "ffsr_pin.cli", "check", "two_link", "--json",
                                  "--states", "1"], stdout=write_end, stderr=subprocess.PIPE, text=True,
                                 timeout=300)
    finally:
        os.close(write_end)
    assert "Traceback" not in process.stderr and "BrokenPipeError" not in process.stderr, process.stderr
    assert process.returncode == 141


def test_help_lists_every_command(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for command in ("check", "simulate", "compare", "view", "campaign"):
        assert command in out


def test_view_calls_the_live_viewer_and_closes_it(tmp_path: Path, capsys, monkeypatch) -> None:
    viz = importlib.import_module("ffsr_pin.viz")
    calls: list[dict] = []

    class FakeViewer:
        closed = False
        animation_duration = 0.0  # one pass of the playback [s]

        def close(self) -> None:
            FakeViewer.closed = True

    def fake_live(result, **options):
        calls.append(options)
        options["announce"]("http://127.0.0.1:7000/static/")
        return FakeViewer()

    monkeypatch.setattr(viz, "view_result", fake_live)
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    assert cli.main(["-q", "simulate", str(scenario), "--out", str(tmp_path), "--no-figures"]) == 0
    capsys.readouterr()
    code, out, _ = run(capsys, "view", str(tmp_path / "pd.npz"), "--speed", "2")
    assert code == 0 and calls[0]["speed"] == 2.0 and FakeViewer.closed
    assert "http://127.0.0.1:7000/static/" in out


# ---------------------------------------------------------------------------- meshes (package:// paths)
TRIANGLE = "package://mesh_pkg/meshes/triangle.stl"
GONE = "package://mesh_pkg/meshes/gone.stl"


def mesh_layout(tmp_path: Path, meshes: list[str]) -> tuple[Path, Path]:
    """``ROOT/mesh_pkg/meshes/triangle.stl`` and ``robots/deep/robot.urdf`` showing ``meshes``; neither the
    URDF's folder nor its parent holds ``mesh_pkg``. Returns (the URDF, ROOT)."""
    root = tmp_path / "mesh_root"
    (root / "mesh_pkg" / "meshes").mkdir(parents=True)
    (root / "mesh_pkg" / "meshes" / "triangle.stl").write_text(TRIANGLE_STL)
    urdf = tmp_path / "robots" / "deep" / "robot.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(meshed_urdf(meshes))
    return urdf, root


def meshed_scenario(urdf: str, joints: int, robot_keys: str = "") -> str:
    """A 0.05 s PD scenario on the URDF ``urdf`` (a path relative to the scenario file)."""
    return (f'[robot]\nurdf = "{urdf}"\n{robot_keys}\n[controller]\nname = "pd"\n'
            f'[trajectory]\nkind = "quintic"\ngoal = {[0.1] * joints}\nduration = 0.05\n'
            '[simulation]\nduration = 0.05\n')


def test_check_lists_the_missing_meshes_and_package_dir_finds_them(tmp_path: Path, capsys) -> None:
    urdf, root = mesh_layout(tmp_path, [TRIANGLE, TRIANGLE, GONE])
    code, out, err = run(capsys, "check", str(urdf), "--states", "1")
    assert code == 0, err  # missing meshes are a warning: the dynamics do not need them
    warnings = [line for line in err.splitlines() if line.startswith("ffsr-pin: warning:")]
    assert len(warnings) == 1 and "2 of 2 visual meshes not found" in warnings[0]
    assert TRIANGLE in warnings[0] and GONE in warnings[0] and "--package-dir" in warnings[0]
    assert "meshes  2 visual meshes, 2 NOT FOUND" in out
    code, out, err = run(capsys, "check", str(urdf), "--states", "1", "--json", "--package-dir", str(tmp_path),
                         "--package-dir", str(root))  # repeatable, searched in the order given
    report = json.loads(out)
    assert code == 0 and report["missing_meshes"] == [GONE] and report["package_dirs"][:2] == [str(tmp_path),
                                                                                                str(root)]
    assert GONE in err and TRIANGLE not in err
    code, _, err = run(capsys, "check", str(urdf), "--package-dir", str(tmp_path / "nowhere"))
    assert code == 2 and err.startswith("ffsr-pin: error: --package-dir: no such directory") and "nowhere" in err


def test_scenario_package_dirs_are_relative_to_the_file(tmp_path: Path, capsys) -> None:
    urdf, _ = mesh_layout(tmp_path, [TRIANGLE, TRIANGLE])
    folder = tmp_path / "scenarios"
    folder.mkdir()
    scenario = folder / "meshed.toml"
    scenario.write_text(meshed_scenario("../robots/deep/robot.urdf", 1, 'package_dirs = ["../mesh_root"]'))
    robot = config.load_scenario(scenario).robot
    paths = [Path(g.meshPath) for g in robot.visual_model.geometryObjects]
    assert paths == [tmp_path / "mesh_root" / "mesh_pkg" / "meshes" / "triangle.stl"] * 2
    code, out, _ = run(capsys, "check", str(scenario), "--states", "1", "--json")
    assert code == 0 and json.loads(out)["missing_meshes"] == []
    scenario.write_text(scenario.read_text().replace('"../mesh_root"', '"../no_root"'))
    with pytest.raises(ConfigurationError, match="robot: package_dirs: no such directory '../no_root'"):
        config.load_scenario(scenario)
    with pytest.raises(ConfigurationError, match="robot.package_dirs: applies only to a URDF"):
        config.validate_spec({"robot": {"example": "panda", "package_dirs": ["x"]},
                                       "controller": {"name": "pd"}, "trajectory": {"kind": "paper"},
                                       "simulation": {"duration": 1.0}})


def test_example_robot_data_meshes_are_found_by_default(tmp_path: Path, capsys) -> None:
    """A URDF copied out of example-robot-data, its meshes left in the installed package: both the package
    name of the installed files and the original ROS package name resolve without any flag."""
    ours = "package://example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"
    ros = "package://ur_description/meshes/ur5/visual/shoulder.dae"
    urdf = tmp_path / "ur_copy.urdf"
    urdf.write_text(meshed_urdf([ours, ros]))
    scenario = tmp_path / "ur.toml"
    scenario.write_text(meshed_scenario("ur_copy.urdf", 1))
    visuals = config.load_scenario(scenario).robot.visual_model
    assert [Path(g.meshPath).name for g in visuals.geometryObjects] == ["base.dae", "shoulder.dae"]
    code, out, err = run(capsys, "check", str(urdf), "--states", "1", "--json")
    assert code == 0 and json.loads(out)["missing_meshes"] == [] and "warning" not in err


def test_campaign_takes_package_dirs_to_its_scenario(tmp_path: Path, capsys, monkeypatch) -> None:
    """campaign --package-dir: the scenario file is loaded with the folder first in its robot's search path."""
    campaign = pytest.importorskip("ffsr_pin.campaign")
    urdf, root = mesh_layout(tmp_path, [TRIANGLE, TRIANGLE])
    scenario = tmp_path / "meshed.toml"
    scenario.write_text(meshed_scenario(str(urdf), 1))
    seen = []

    def fake_run_campaign(scenario_or_path, **options):
        seen.append(scenario_or_path)
        raise ConfigurationError("stopped by the test")

    monkeypatch.setattr(campaign, "run_campaign", fake_run_campaign)
    code, _, err = run(capsys, "campaign", str(scenario), "--samples", "1", "--out", str(tmp_path / "store"),
                       "--package-dir", str(root))
    assert code == 2 and "stopped by the test" in err
    assert seen[0].robot.package_dirs[0] == str(root)
    assert mesh_paths_of(seen[0].robot) == [root / "mesh_pkg" / "meshes" / "triangle.stl"] * 2


def mesh_paths_of(robot: ffsr_pin.SpaceRobot) -> list[Path]:
    return [Path(g.meshPath) for g in robot.visual_model.geometryObjects]


def test_check_passes_a_robot_whose_reduced_inertia_is_constant(tmp_path: Path) -> None:
    """A wheel spinning about its symmetry axis through the base's centre of mass: M* is constant, so
    Mdot* = C* = 0 exactly and the P2 / bias residuals are round-off, which must not be judged relative to
    zero (they were: 'FAIL P2' with a relative residual of about 1)."""
    import sys

    from ffsr_pin import check

    sys.path.insert(0, str(Path(__file__).parent))
    from test_simulation import rotor_urdf

    path = tmp_path / "rotor.urdf"
    tilted = rotor_urdf().replace('<origin xyz="0 0 0.3"/>', '<origin xyz="0.2 0.1 0.3" rpy="0.3 0.2 0.1"/>')
    for text in (rotor_urdf(), tilted):  # tilted: M* constant but computed through rotations (round-off)
        path.write_text(text)
        report = check.check_urdf(path)
        assert report.passed, [(c.name, c.detail) for c in report.failed]
    # and the check still fails a wrong C*: the same scale against a Coriolis matrix off by 1 %
    robot = ffsr_pin.SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    rng = np.random.default_rng(0)
    states = [robot.random_state(rng) for _ in range(3)]
    original = robot.generalized_inertia_and_coriolis

    def wrong(q, dq, **kw):  # type: ignore[no-untyped-def]
        M, C = original(q, dq, **kw)
        return M, 1.01 * C

    robot.generalized_inertia_and_coriolis = wrong  # type: ignore[method-assign]
    assert check._check_p2(robot, states).status == check.FAIL
