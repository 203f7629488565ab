"""Meshcat glue: the offline HTML playback (decoded back into meshcat commands) and the live viewer.

No browser here (see test_browser.py). The HTML's embedded meshcat commands
are decoded with msgpack and checked against independent computations:
Pinocchio forward kinematics of the result's samples.
"""

from __future__ import annotations

import base64
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

import ffsr_pin
from ffsr_pin import (
    ConfigurationError,
    FfsrPinError,
    NonFiniteError,
    SimulationResult,
    SpaceRobot,
    UnknownFrameError,
    viz,
)
from ffsr_pin.sim.loop import FreeFloatingPlant
from live_view import URL, ViewCommand, gone, wait_gone
from urdf_factory import dual_arm_urdf, random_chain_urdf

MAX_BYTES = 5_000_000  # the bound for the paper's 10 s scenario


@pytest.fixture(scope="module")
def paper() -> tuple[SpaceRobot, SimulationResult]:
    scenario = ffsr_pin.scenario.presets.paper_two_link()
    return scenario.robot, scenario.run("computed_torque")


@pytest.fixture(scope="module")
def paper_html(paper: tuple[SpaceRobot, SimulationResult], tmp_path_factory: pytest.TempPathFactory) -> Path:
    robot, result = paper
    return viz.export_html(result, tmp_path_factory.mktemp("html") / "playback.html", robot=robot)


def decode(path: Path) -> list[dict[str, Any]]:
    """The meshcat commands embedded in an exported page, in replay order."""
    text = path.read_text(encoding="utf-8")
    match = re.search(r"var commands = (\[.*?\]);", text, re.S)
    assert match, "no embedded command list"
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(match.group(1))]


def page_meta(path: Path) -> dict[str, Any]:
    text = path.read_text(encoding="utf-8")
    match = re.search(r'<script type="application/json" id="ffsr-playback">(.*?)</script>', text, re.S)
    assert match
    return json.loads(match.group(1))


def objects(commands: list[dict[str, Any]], prefix: str) -> dict[str, dict[str, Any]]:
    return {c["path"]: c for c in commands if c["type"] == "set_object" and c["path"].startswith(prefix)}


def animation_clips(commands: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    assert commands[-1] is anim, "the animation must come after the objects it drives"
    return {a["path"]: a["clip"] for a in anim["animations"]}


def track(clip: dict[str, Any], name: str) -> tuple[np.ndarray, np.ndarray]:
    (tr,) = [t for t in clip["tracks"] if t["name"] == name]
    return np.array([k["time"] for k in tr["keys"]], float), np.array([k["value"] for k in tr["keys"]])


def frame_position(robot: SpaceRobot, q_full: np.ndarray, frame: str) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q_full)
    return np.array(data.oMf[robot.frame_id(frame)].translation)


def trail_points(commands: list[dict[str, Any]], name: str) -> np.ndarray:
    pieces = objects(commands, f"/meshcat/ffsr/trails/{name}/")
    assert pieces, f"no trail {name}"
    chunks = []
    for path in sorted(pieces):
        geometry = pieces[path]["object"]["geometries"][0]
        array = geometry["data"]["attributes"]["position"]["array"]  # a msgpack typed array (float32)
        chunks.append(np.frombuffer(array.data, dtype=np.float32).astype(float).reshape(-1, 3))
    return np.vstack(chunks)


# ---------------------------------------------------------------------------- the paper's playback
def test_paper_html_is_one_small_self_contained_file(paper_html: Path) -> None:
    size = paper_html.stat().st_size
    assert 100_000 < size <= MAX_BYTES, f"{size} bytes"
    text = paper_html.read_text(encoding="utf-8")
    assert "new MeshCat.Viewer" in text and "MeshCat" in text[:2_000_000]
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=|fetch\(\s*[\"']http", text), "loads something external"
    leftovers = [p.name for p in paper_html.parent.iterdir() if p.name != paper_html.name]
    assert leftovers == [], "the atomic write left temporary files"


def test_paper_frame_rate_and_real_time_duration(paper: tuple[SpaceRobot, SimulationResult],
                                                 paper_html: Path) -> None:
    robot, result = paper
    meta = page_meta(paper_html)
    clips = animation_clips(decode(paper_html))
    duration = float(result.t[-1] - result.t[0])
    for path in (f"/meshcat/robot/visuals/{g.name}" for g in robot.visual_model.geometryObjects):
        clip = clips[path]
        assert 25 <= clip["fps"] <= 60
        keys, _ = track(clip, ".position")
        assert len(keys) == meta["frames"]
        assert keys[-1] / clip["fps"] == pytest.approx(duration, abs=1e-9)  # plays for the simulated duration
        assert np.allclose(np.diff(keys), 1.0)  # one frame per 1/fps s of simulated time
    assert meta["frames"] == int(duration * meta["fps"]) + 1 == 301
    assert meta["duration"] == pytest.approx(duration)


def test_paper_base_drifts_and_rotates_as_simulated(paper: tuple[SpaceRobot, SimulationResult],
                                                    paper_html: Path) -> None:
    robot, result = paper
    clips = animation_clips(decode(paper_html))
    base = next(g for g in robot.visual_model.geometryObjects if g.parentJoint == 1)
    keys, positions = track(clips[f"/meshcat/robot/visuals/{base.name}"], ".position")
    _, quats = track(clips[f"/meshcat/robot/visuals/{base.name}"], ".quaternion")
    t = result.t[0] + keys / 30.0
    index = np.abs(result.t[None, :] - t[:, None]).argmin(axis=1)  # the nearest samples
    # the box's origin is the base frame's origin: its animated position is the simulated base position
    assert np.allclose(positions, result.base_position[index], atol=1e-9)
    assert np.ptp(positions, axis=0).max() > 1e-2  # it drifts
    expected = result.base_quaternion[index]  # [x, y, z, w] as three.js
    assert np.allclose(np.abs(np.sum(quats * expected, axis=1)), 1.0, atol=1e-9)
    assert np.ptp(quats[:, 2]) > 1e-3  # it rotates


def test_paper_trails_follow_actual_and_desired_end_effector(paper: tuple[SpaceRobot, SimulationResult],
                                                             paper_html: Path) -> None:
    robot, result = paper
    commands = decode(paper_html)
    plant = FreeFloatingPlant(robot)
    pose_end = np.concatenate([result.base_position[-1], result.base_quaternion[-1]])
    actual = trail_points(commands, "actual_end_effector")
    desired = trail_points(commands, "desired_end_effector")
    q_end = plant.configuration(result.q[-1], pose_end)
    q_ref_end = plant.configuration(result.q_ref[-1], pose_end)
    q_start = plant.configuration(result.q[0], np.concatenate([result.base_position[0], result.base_quaternion[0]]))
    assert np.allclose(actual[-1], frame_position(robot, q_end, "end_effector"), atol=1e-5)
    assert np.allclose(actual[0], frame_position(robot, q_start, "end_effector"), atol=1e-5)
    assert np.allclose(desired[-1], frame_position(robot, q_ref_end, "end_effector"), atol=1e-5)
    assert not np.allclose(actual, desired, atol=1e-3)  # two different paths
    # pieces become visible in time order, none before its end is reached
    clips = animation_clips(commands)
    reveal = sorted(track(clips[p], ".visible")[0][-1] for p in clips if "/trails/actual_" in p)
    assert reveal[0] > 0 and reveal[-1] == pytest.approx(300.0)
    assert len(objects(commands, "/meshcat/ffsr/markers/")) == 2


def task_space_like(result: SimulationResult) -> SimulationResult:
    """The paper run with a task-space reference path ``ee_position_ref`` (N, 3) [m]: a helix, unlike any trail."""
    t = result.t
    helix = np.column_stack([0.5 * np.cos(t), 0.5 * np.sin(t), 0.1 * t])
    return SimulationResult({**result.arrays, "ee_position_ref": helix}, result.meta)


def line_points(command: dict[str, Any]) -> np.ndarray:
    array = command["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    return np.frombuffer(array.data, dtype=np.float32).astype(float).reshape(-1, 3)


def test_sampled_task_space_reference_is_the_logged_path(paper: tuple[SpaceRobot, SimulationResult]) -> None:
    """Playback.reference holds ee_position_ref at each frame's nearest sample; None for a joint-space run."""
    robot, result = paper
    short = task_space_like(result.truncated(1001))
    playback = viz.sample_result(robot, short, fps=25)
    nearest = np.abs(short.t[None, :] - playback.times[:, None]).argmin(axis=1)
    np.testing.assert_array_equal(playback.reference, short["ee_position_ref"][nearest])
    assert viz.sample_result(robot, result.truncated(1001), fps=25).reference is None


def test_html_and_live_views_draw_the_task_space_reference(paper: tuple[SpaceRobot, SimulationResult],
                                                           tmp_path: Path) -> None:
    """A run with ee_position_ref: one reference line (HTML playback and live play), next to the trails."""
    robot, result = paper
    short = task_space_like(result.truncated(1001))
    expected = viz.sample_result(robot, short, fps=25).reference
    page = viz.export_html(short, tmp_path / "task.html", robot=robot, fps=25)
    commands = decode(page)
    (line,) = objects(commands, "/meshcat/ffsr/reference/").values()
    np.testing.assert_allclose(line_points(line), expected, atol=1e-6)  # float32 in meshcat
    assert objects(commands, "/meshcat/ffsr/trails/actual_")  # the end-effector trail is still drawn
    assert page_meta(page)["reference_path"] is True and "task reference" in page.read_text()
    plain = viz.export_html(result.truncated(1001), tmp_path / "joint.html", robot=robot, fps=25)
    assert not objects(decode(plain), "/meshcat/ffsr/reference/") and page_meta(plain)["reference_path"] is False

    with viz.MeshcatViewer(robot) as viewer:
        recorder = viz._SceneRecorder()
        viewer.viewer.window = recorder  # what play() sends, recorded instead of streamed
        viewer.play(short, speed=50.0, fps=25)
    live = [umsgpack.unpackb(c) for c in recorder.commands()]
    (line,) = objects(live, "/meshcat/ffsr/reference/").values()
    np.testing.assert_allclose(line_points(line), expected, atol=1e-6)


def test_rebuilds_robot_from_result_source(paper: tuple[SpaceRobot, SimulationResult], tmp_path: Path) -> None:
    _, result = paper
    short = result.truncated(1001)
    out = viz.export_html(short, tmp_path / "p.html", fps=50)
    meta = page_meta(out)
    assert meta["robot"] == "two_link_space_robot" and meta["fps"] == 50 and meta["frames"] == 51


# ---------------------------------------------------------------------------- other robots
def synthetic_result(robot: SpaceRobot, duration: float = 1.0, dt: float = 0.01) -> SimulationResult:
    t = np.arange(0.0, duration + dt / 2, dt)
    q = 0.4 * np.sin(np.outer(t, np.arange(1, robot.n + 1)))
    angle = 0.2 * t
    quat = np.stack([np.zeros_like(t), np.zeros_like(t), np.sin(angle / 2), np.cos(angle / 2)], axis=1)
    return SimulationResult({"t": t, "q": q, "q_ref": 1.1 * q, "base_position": np.outer(t, [0.05, 0.02, 0.0]),
                             "base_quaternion": quat}, {"robot_source": robot.source, "controller": "test"})


def test_robot_without_visuals_shows_fallback_shapes(tmp_path: Path) -> None:
    urdf = tmp_path / "chain.urdf"
    urdf.write_text(random_chain_urdf(5, seed=3))
    robot = SpaceRobot.from_urdf(urdf)
    assert robot.visual_model.ngeoms == 0
    out = viz.export_html(synthetic_result(robot), tmp_path / "chain.html")
    shapes = objects(decode(out), "/meshcat/robot/visuals/")
    names = [p.rsplit("/", 1)[1] for p in shapes]
    assert "fallback_base" in names
    assert sum(n.startswith("fallback_joint_") for n in names) == robot.n
    assert sum(n.startswith("fallback_link_") for n in names) >= robot.n  # joint-to-joint segments and the tool
    assert page_meta(out)["trails"]["actual"] == ["tool"]


def test_fallback_visual_model_places_shapes_on_the_bodies(tmp_path: Path) -> None:
    urdf = tmp_path / "dual.urdf"
    urdf.write_text(dual_arm_urdf())
    assert viz.fallback_visual_model(SpaceRobot.from_urdf(urdf).model).ngeoms > 0  # branched, prismatic...
    urdf.write_text(random_chain_urdf(6, seed=4))  # all revolute: every joint origin is fixed in its parent
    robot = SpaceRobot.from_urdf(urdf)
    geom = viz.fallback_visual_model(robot.model)
    data, gdata = robot.model.createData(), pin.GeometryData(geom)
    rng = np.random.default_rng(1)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)  # a unit quaternion (a far-off norm is refused)
    q = robot.full_configuration(rng.normal(size=robot.n), np.concatenate([rng.normal(size=3), quat]))
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, geom, gdata)
    for j in range(2, robot.model.njoints):  # a sphere on every joint origin
        sphere = geom.getGeometryId(f"fallback_joint_{robot.model.names[j]}")
        assert np.allclose(gdata.oMg[sphere].translation, data.oMi[j].translation, atol=1e-9)


def test_example_robot_meshes_are_resolved() -> None:
    import meshcat

    robot = SpaceRobot.from_example_robot("panda")
    recorder = viz._SceneRecorder()
    viz._robot_visualizer(robot, meshcat.Visualizer(window=recorder))
    shapes = objects([umsgpack.unpackb(c) for c in recorder.commands()], "/meshcat/robot/visuals/")
    assert len(shapes) == robot.visual_model.ngeoms  # every mesh was found and converted
    meshes = [c for c in shapes.values() if c["object"]["object"]["type"] == "_meshfile_object"]
    assert len(meshes) >= 7
    assert all(m["object"]["object"]["data"] for m in meshes)


def test_full_configurations_match_the_plant(tmp_path: Path) -> None:
    urdf = tmp_path / "dual.urdf"
    urdf.write_text(dual_arm_urdf())
    robot = SpaceRobot.from_urdf(urdf)
    assert robot.nq_joints > robot.n  # continuous joints: coordinates differ from Pinocchio's q
    plant = FreeFloatingPlant(robot)
    rng = np.random.default_rng(0)
    coords = rng.normal(size=(4, robot.n))
    pos = rng.normal(size=(4, 3))
    quat = rng.normal(size=(4, 4))
    quat /= np.linalg.norm(quat, axis=1)[:, None]
    got = viz.full_configurations(robot, coords, pos, quat)
    for k in range(4):
        assert np.allclose(got[k], plant.configuration(coords[k], np.concatenate([pos[k], quat[k]])))
    assert np.allclose(plant.joint_coordinates(got[2]), coords[2])


# ---------------------------------------------------------------------------- refusals
@pytest.mark.parametrize(("options", "error", "match"), [
    ({"fps": 24}, ConfigurationError, "fps"),
    ({"fps": 61}, ConfigurationError, "fps"),
    ({"colour": "red"}, ConfigurationError, "colour"),
    ({"frames": "no_such_frame"}, UnknownFrameError, "no_such_frame"),
])
def test_bad_options_are_refused(paper: tuple[SpaceRobot, SimulationResult], tmp_path: Path,
                                 options: dict[str, Any], error: type[Exception], match: str) -> None:
    robot, result = paper
    with pytest.raises(error, match=match):
        viz.export_html(result.truncated(100), tmp_path / "x.html", robot=robot, **options)
    assert not (tmp_path / "x.html").exists()


def test_bad_results_are_refused(paper: tuple[SpaceRobot, SimulationResult], tmp_path: Path) -> None:
    robot, result = paper
    short = result.truncated(100)
    no_q = SimulationResult({k: v for k, v in short.arrays.items() if k != "q"}, short.meta)
    with pytest.raises(viz.VisualizationError, match="'q'"):
        viz.export_html(no_q, tmp_path / "x.html", robot=robot)
    with pytest.raises(viz.VisualizationError, match="two samples"):
        viz.export_html(result.truncated(1), tmp_path / "x.html", robot=robot)
    bad = SimulationResult(dict(short.arrays), short.meta)
    bad.arrays["q"] = short.q.copy()
    bad.arrays["q"][5, 1] = np.nan
    with pytest.raises(NonFiniteError):
        viz.export_html(bad, tmp_path / "x.html", robot=robot)
    with pytest.raises(viz.VisualizationError, match="SimulationResult"):
        viz.export_html({"t": short.t}, tmp_path / "x.html", robot=robot)  # type: ignore[arg-type]
    assert not (tmp_path / "x.html").exists()


def test_unrebuildable_robot_is_a_clear_error(paper: tuple[SpaceRobot, SimulationResult], tmp_path: Path) -> None:
    _, result = paper
    short = result.truncated(100)
    for source, match in ((None, "robot_source"), (str(tmp_path / "gone.urdf"), "gone.urdf"),
                          ("example-robot-data:no_such_arm", "no_such_arm")):
        meta = dict(short.meta, robot_source=source)
        with pytest.raises(FfsrPinError, match=match) as info:
            viz.export_html(SimulationResult(short.arrays, meta), tmp_path / "x.html")
        assert "robot=" in str(info.value)


def test_import_ffsr_pin_does_not_import_meshcat() -> None:
    code = "import sys, ffsr_pin, ffsr_pin.viz; assert 'meshcat' not in sys.modules, 'meshcat imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


# ---------------------------------------------------------------------------- live viewer
def _listening_addresses(port: int) -> list[str]:
    """IPv4 addresses (hex, as in /proc/net/tcp) listening on ``port``; tornado binds 127.0.0.1 as IPv4 only."""
    found = []
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        address, port_hex = fields[1].rsplit(":", 1)
        if int(port_hex, 16) == port and fields[3] == "0A":  # LISTEN
            found.append(address)
    return found


def test_live_viewer_on_loopback_displays_and_plays(paper: tuple[SpaceRobot, SimulationResult]) -> None:
    robot, result = paper
    with viz.MeshcatViewer(robot) as viewer:
        match = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/static/", viewer.url)
        assert match, viewer.url
        if os.path.exists("/proc/net/tcp"):
            assert _listening_addresses(int(match.group(1))) == ["0100007F"]  # 127.0.0.1 only
            assert viewer.zmq_url.startswith("tcp://127.0.0.1:")
            assert _listening_addresses(int(viewer.zmq_url.rsplit(":", 1)[1])) == ["0100007F"]
        q_full = viewer.display([0.3, -0.2])
        assert np.allclose(q_full[7:], [0.3, -0.2])
        assert np.allclose(viewer.display(q_full), q_full)
        with pytest.raises(ffsr_pin.ShapeError):
            viewer.display(np.zeros(5))
        with pytest.raises(ConfigurationError, match="speed"):
            viewer.play(result, speed=0.0)
        wall = viewer.play(result, speed=40.0)  # 10 s of simulation in 0.25 s
        assert 0.2 <= wall < 3.0
        assert "new MeshCat.Viewer" in viewer.static_html()  # meshcat's own snapshot of the live scene
        process = viewer._process
        assert process is not None and process.poll() is None
    assert process.wait(timeout=10) is not None  # the server stopped with the viewer


def test_live_play_paces_frames_in_simulated_time(paper: tuple[SpaceRobot, SimulationResult]) -> None:
    robot, result = paper
    slept: list[float] = []
    with viz.MeshcatViewer(robot) as viewer:
        start = time.perf_counter()
        viewer.play(result.truncated(2001), speed=0.5, fps=10, trails=False, sleep=slept.append)
        assert time.perf_counter() - start < 5.0
    # with a sleep that returns at once, frame k asks to wait until its due time t_k / speed
    due = np.arange(1, 21) * 0.1 / 0.5
    assert np.allclose(slept, due, atol=0.2)


def test_view_result_sends_an_animation_the_browser_plays(paper: tuple[SpaceRobot, SimulationResult]) -> None:
    robot, result = paper
    short = result.truncated(2001)  # 2 s
    messages: list[str] = []
    viewer = viz.view_result(short, robot=robot, speed=4.0, wait_for_browser=False, announce=messages.append)
    try:
        assert isinstance(viewer, viz.MeshcatViewer) and len(messages) == 1 and viewer.url in messages[0]
        assert viewer.animation_duration == pytest.approx(2.0 / 4.0)
        assert viewer.browser_count() == 0
        with pytest.raises(viz.VisualizationError, match="no browser"):
            viewer.wait(timeout=0.3)
    finally:
        viewer.close()
    with pytest.raises(ConfigurationError, match="colour"):
        viz.view_result(short, robot=robot, wait_for_browser=False, colour="red")


# ---------------------------------------------------------------------------- `ffsr-pin view` as a process
@pytest.fixture(scope="module")
def paper_npz(paper: tuple[SpaceRobot, SimulationResult], tmp_path_factory: pytest.TempPathFactory) -> Path:
    return paper[1].save(tmp_path_factory.mktemp("view") / "paper.npz")


needs_proc = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="finds the server process through /proc")


@needs_proc
@pytest.mark.parametrize("signal_number", [signal.SIGTERM, signal.SIGKILL])
def test_view_command_leaves_no_server_behind(paper_npz: Path, signal_number: int) -> None:
    """Ending `ffsr-pin view` by SIGTERM (its handler stops the server) or SIGKILL (the server sees its
    parent gone) stops its meshcat server too."""
    command = ViewCommand(paper_npz)
    try:
        first = command.line()
        assert URL.search(first), first
        server = command.server_pid()
        assert not gone(server)
        command.process.send_signal(signal_number)
        code = command.process.wait(timeout=20)
        assert wait_gone(server), f"the meshcat server {server} outlived `ffsr-pin view` ({signal_number!r})"
        # SIGTERM: a clean exit through the handler (128 + 15), not the default death (-15)
        assert code == (128 + signal_number if signal_number == signal.SIGTERM else -signal_number)
    finally:
        command.close()


@needs_proc
def test_view_command_plays_to_a_client_and_ends(paper_npz: Path) -> None:
    """Without a terminal, `ffsr-pin view` waits for a browser (here a websocket client speaking meshcat's
    protocol), says so, serves one pass of the playback and ends, its server with it."""
    import asyncio

    import tornado.websocket

    command = ViewCommand(paper_npz, "--speed", "5")
    try:
        first = command.line()
        url = URL.search(first)
        server = command.server_pid()
        assert url and "waiting for a browser" in first, first
        received: list[bytes] = []
        leave = threading.Event()

        async def connect() -> None:
            socket = await tornado.websocket.websocket_connect(url.group(0).replace("http", "ws").replace(
                "/static/", "/"))
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline:
                message = await socket.read_message()
                if message is None:
                    break
                received.append(bytes(message))
                if umsgpack.unpackb(received[-1]).get("type") == "set_animation":
                    break
            while not leave.is_set() and time.monotonic() < deadline:  # stay connected, as a browser does
                await asyncio.sleep(0.05)
            socket.close()

        client = threading.Thread(target=lambda: asyncio.run(connect()), daemon=True)
        client.start()
        try:
            assert "browser connected" in command.line(timeout=20)
        finally:
            leave.set()
            client.join(timeout=20)
        kinds = [umsgpack.unpackb(m)["type"] for m in received]
        assert kinds and kinds[-1] == "set_animation" and "set_object" in kinds  # objects first, animation last
        start = time.monotonic()
        assert command.process.wait(timeout=30) == 0, command.stderr()
        assert time.monotonic() - start > 1.0  # it served the 10 s / 5 pass (2 s), it did not quit at once
        assert wait_gone(server)
    finally:
        command.close()
