"""The exported playback in a real browser: headless Chromium, WebGL through SwiftShader.

Checks that the page of the paper's run loads with no console error, that
its WebGL canvas shows the scene, and that the robot moves.

"Shows the scene" is decided on the pixels of a screenshot, twice over:
three.js reports triangles drawn in the last frame, and the screenshot holds
(a) at least ``MIN_ROBOT_PIXELS`` pixels of the URDF's orange link colour
(``link_orange``, 0.9 0.5 0.1: only the lit robot can produce them) and (b)
meshcat's background gradient (top rows lighter than bottom rows), which
WebGL draws too. A failed WebGL context leaves a blank (uniform) canvas and
fails all three.

Skipped, with the reason, only when no Chromium (``/usr/bin/chromium``) or no
Playwright is found AND the environment variable ``CI`` is unset; in CI
their absence fails the test (``.ci/run`` installs Chromium).
"""

from __future__ import annotations

import io
import os
import shutil
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ffsr_pin
from ffsr_pin import viz
from live_view import URL, ViewCommand, wait_gone

CHROMIUM = os.environ.get("FFSR_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox", "--disable-gpu",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
VIEWPORT = {"width": 800, "height": 560}
MIN_ROBOT_PIXELS = 300  # orange link pixels expected in a 800 x 560 view (the link covers several thousand)
MIN_CHANGED_PIXELS = 500  # pixels that must change between t = 2 s and t = 7 s
TIMEOUT_MS = 30_000


def _unavailable(reason: str) -> None:
    if os.environ.get("CI"):
        pytest.fail(f"{reason}; CI is set, so the browser test must run (.ci/run installs Chromium)")
    pytest.skip(f"{reason} (and CI is not set)")


def chromium_executable() -> str:
    """Chromium's path (``FFSR_CHROMIUM``, ``/usr/bin/chromium`` or on PATH), or skip/fail (see the module doc)."""
    chromium = CHROMIUM if os.path.exists(CHROMIUM) else shutil.which("chromium")
    if not chromium:
        _unavailable(f"no Chromium at {CHROMIUM} nor on PATH")
    assert chromium is not None
    return chromium


@pytest.fixture(scope="module")
def playwright() -> Iterator[Any]:
    """Playwright's sync API, one instance for the module (two cannot run at once in one thread)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("Playwright is not installed (pip install -e '.[test]')")
    with sync_playwright() as instance:
        yield instance


@pytest.fixture(scope="module")
def browser_page(playwright: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Any, list[str]]]:
    chromium = chromium_executable()
    scenario = ffsr_pin.scenario.presets.paper_two_link()
    folder = tmp_path_factory.mktemp("browser")
    html = viz.export_html(scenario.run("computed_torque"), folder / "playback.html", robot=scenario.robot)
    errors: list[str] = []
    context = playwright.chromium.launch_persistent_context(
        str(folder / "profile"), executable_path=chromium, headless=True, args=CHROMIUM_ARGS,
        viewport=VIEWPORT, offline=True,
    )
    try:
        page = context.new_page()
        page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
        page.on("pageerror", lambda error: errors.append(f"page error: {error}"))
        page.goto(html.as_uri())
        page.wait_for_function("window.viewer && viewer.animator && viewer.animator.actions.length > 0",
                               timeout=TIMEOUT_MS)
        yield page, errors
    finally:
        context.close()


def _canvas_at(page: Any, time_s: float) -> np.ndarray:
    """Screenshot ``(H, W, 3)`` uint8 of the page, overlay hidden, with the animation paused at ``time_s``."""
    from PIL import Image

    page.evaluate(f"viewer.animator.pause(); viewer.animator.seek({time_s}); viewer.render()")
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    png = page.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _orange_pixels(image: np.ndarray) -> int:
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(np.sum((r > 140) & (r - b > 90) & (g > 0.35 * r) & (g < 0.8 * r)))


PLAYBACK_CLOCK = "viewer.animator.actions.reduce((a, b) => Math.max(a, b.time), 0)"  # [s] of the result
TRAILS_SCRIPT = """() => {
    const trails = viewer.scene_tree.find(["meshcat", "ffsr", "trails"]);
    const clock = """ + PLAYBACK_CLOCK + """;
    const shown = {};
    for (const [name, tree] of Object.entries(trails.children)) {
        shown[name] = Object.keys(tree.children).sort().map(piece => tree.children[piece].object.visible);
    }
    return [clock, shown];
}"""


def _trail_pixels(image: np.ndarray) -> int:
    """Pixels of the actual end-effector trail's red (ACTUAL_COLOR 0xD62728; the robot's orange has far more green)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(np.sum((r > 150) & (g < 90) & (b < 90)))


def test_trails_grow_while_the_playback_plays_by_itself(browser_page: tuple[Any, list[str]]) -> None:
    """DURING autoplay (no pause, no seek): the trail pieces already passed are shown, the later ones hidden,
    and the red trail is on screen. (Each piece's clip used to end at its own reveal time and loop at once:
    no piece was ever shown while playing.)"""
    page, errors = browser_page
    assert page.evaluate("viewer.animator.playing")
    page.wait_for_function(f"{PLAYBACK_CLOCK} > 3.0",
                           timeout=TIMEOUT_MS)
    clock, shown = page.evaluate(TRAILS_SCRIPT)
    page.add_style_tag(content="#ffsr-overlay, .dg.main { display: none !important; }")
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB")).astype(int)
    assert page.evaluate("viewer.animator.playing")  # still playing by itself: nothing paused or sought
    assert set(shown) == {"actual_end_effector", "desired_end_effector"}
    duration = page.evaluate("viewer.animator.duration")
    for name, visible in shown.items():
        pieces = len(visible)
        passed = int(clock / duration * pieces)  # piece i is revealed at about (i + 1) / pieces of the run
        assert pieces > 100 and clock < 0.8 * duration
        assert all(visible[:passed - 2]), (
            f"{name}: at t = {clock:.2f} s {sum(visible[:passed])} of the {passed} pieces passed are shown")
        assert not any(visible[passed + 3:]), f"{name}: pieces ahead of t = {clock:.2f} s are shown"
    assert _trail_pixels(image) >= 100, f"no trail on screen during autoplay ({_trail_pixels(image)} px)"
    assert errors == [], f"console errors: {errors}"


def test_playback_renders_and_moves_in_chromium(browser_page: tuple[Any, list[str]], tmp_path: Path) -> None:
    page, errors = browser_page
    # it plays by itself: the animation clock advances
    start = page.evaluate("viewer.animator.actions.reduce((a, b) => Math.max(a, b.time), 0)")
    page.wait_for_timeout(1200)
    later = page.evaluate("viewer.animator.actions.reduce((a, b) => Math.max(a, b.time), 0)")
    assert page.evaluate("viewer.animator.playing") and later > start, (start, later)
    assert page.evaluate("viewer.animator.duration") == pytest.approx(10.0, abs=1e-6)

    page.add_style_tag(content="#ffsr-overlay, .dg.main { display: none !important; }")  # pixels of the scene only
    early = _canvas_at(page, 2.0)
    triangles = page.evaluate("viewer.renderer.info.render.triangles")
    late = _canvas_at(page, 7.0)
    from PIL import Image

    Image.fromarray(early.astype(np.uint8)).save(tmp_path / "t2.png")  # kept by pytest for inspection
    Image.fromarray(late.astype(np.uint8)).save(tmp_path / "t7.png")

    assert errors == [], f"console errors: {errors}"
    # the scene is rendered, not blank
    assert triangles > 0
    for image in (early, late):
        assert image.std() > 10.0, "uniform screenshot: nothing rendered"
        assert _orange_pixels(image) >= MIN_ROBOT_PIXELS, f"robot not visible ({_orange_pixels(image)} px)"
        top, bottom = image[:20].mean(axis=(0, 1)), image[-20:].mean(axis=(0, 1))
        assert top.sum() > bottom.sum() + 60, f"no background gradient (top {top}, bottom {bottom})"
    # and the robot moves between t = 2 s and t = 7 s
    changed = int(np.sum(np.abs(early - late).max(axis=2) > 40))
    assert changed >= MIN_CHANGED_PIXELS, f"only {changed} pixels differ between t = 2 s and t = 7 s"


# ---------------------------------------------------------------------------- the live viewer
def _visual_positions(page: Any, names: list[str]) -> np.ndarray:
    """World positions ``(len(names), 3)`` [m, meshcat's frame] of the robot's visuals in the browser's scene."""
    script = """names => names.map(name => {
        const node = viewer.scene_tree.find(["meshcat", "robot", "visuals", name]).object;
        node.updateMatrixWorld(true);
        return Array.from(node.matrixWorld.elements.slice(12, 15));
    })"""
    return np.array(page.evaluate(script, names), dtype=float)


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="finds the server process through /proc")
def test_live_view_command_moves_in_chromium(playwright: Any, tmp_path: Path) -> None:
    """`ffsr-pin view RESULT.npz`: says it waits for a browser; once Chromium connects the robot moves on
    screen (the visuals' world matrices in the three.js scene change, and so do the pixels); SIGTERM ends the
    command and its meshcat server."""
    from PIL import Image

    chromium = chromium_executable()
    scenario = ffsr_pin.scenario.presets.paper_two_link()
    robot = scenario.robot
    path = scenario.run("computed_torque").save(tmp_path / "paper.npz")  # 10 s: one pass outlasts the test
    names = [g.name for g in robot.visual_model.geometryObjects]
    command = ViewCommand(path)
    try:
        first = command.line()
        url = URL.search(first)
        server = command.server_pid()
        assert url and "waiting for a browser" in first, first
        browser = playwright.chromium.launch(executable_path=chromium, headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            errors: list[str] = []
            page.on("pageerror", lambda error: errors.append(f"page error: {error}"))
            page.goto(url.group(0))
            assert "browser connected" in command.line(timeout=30)
            page.wait_for_function("window.viewer && viewer.animator && viewer.animator.actions.length > 0",
                                   timeout=TIMEOUT_MS)
            page.add_style_tag(content=".dg.main { display: none !important; }")  # the scene's pixels only
            before, shot_before = _visual_positions(page, names), page.screenshot()
            # 1.5 s of PLAYBACK time, not of wall time: a loaded machine renders fewer frames, not a slower robot
            start, _ = page.evaluate(TRAILS_SCRIPT)
            page.wait_for_function(f"{PLAYBACK_CLOCK} >= {start + 1.5}", timeout=TIMEOUT_MS)
            after, shot_after = _visual_positions(page, names), page.screenshot()
            clock, shown = page.evaluate(TRAILS_SCRIPT)  # while it plays: the trails passed so far are shown
        finally:
            browser.close()
        early = np.asarray(Image.open(io.BytesIO(shot_before)).convert("RGB")).astype(int)
        late = np.asarray(Image.open(io.BytesIO(shot_after)).convert("RGB")).astype(int)
        Image.fromarray(early.astype(np.uint8)).save(tmp_path / "live_before.png")  # kept for inspection
        Image.fromarray(late.astype(np.uint8)).save(tmp_path / "live_after.png")
        assert errors == [], errors
        assert shown and all(sum(visible) >= 5 for visible in shown.values()), (clock, shown)
        moved = float(np.abs(after - before).max())
        assert moved > 1e-2, f"the robot did not move in 1.5 s of playback (largest change {moved:.2e} m)"
        for image in (early, late):
            assert _orange_pixels(image) >= MIN_ROBOT_PIXELS, f"robot not visible ({_orange_pixels(image)} px)"
        changed = int(np.sum(np.abs(early - late).max(axis=2) > 40))
        assert changed >= MIN_CHANGED_PIXELS, f"only {changed} pixels differ 1.5 s of playback apart"

        command.process.send_signal(signal.SIGTERM)
        command.process.wait(timeout=20)
        assert wait_gone(server), "the meshcat server outlived `ffsr-pin view` after SIGTERM"
    finally:
        command.close()
