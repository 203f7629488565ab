"""The offline face: one self-contained HTML page (meshcat's viewer inline, the scene as embedded commands)."""

from __future__ import annotations

import base64
import html as html_lib
import json
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..exceptions import ConfigurationError, VisualizationError
from ..model.robot import SpaceRobot
from ..results import SimulationResult, atomic_write_text
from .configurations import robot_for_result
from .recorder import SceneRecorder, import_meshcat
from .sampling import DEFAULT_FPS, sample_result
from .scene import ACTUAL_COLOR, DESIRED_COLOR, REFERENCE_COLOR, build_scene

log = logging.getLogger("ffsr_pin.viz")


_HTML_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; overflow: hidden; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#ffsr-overlay {{ position: absolute; left: 10px; top: 8px; font: 13px/1.4 sans-serif; color: #fff;
  background: rgba(0, 0, 0, 0.45); padding: 6px 10px; border-radius: 4px; pointer-events: none; }}
#ffsr-overlay .swatch {{ display: inline-block; width: 18px; height: 3px; vertical-align: middle; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="ffsr-overlay"><b>{heading}</b><br>
<span id="ffsr-time">t = 0.00 s</span> / {duration:.2f} s &middot; {fps:g} fps{legend}</div>
<script type="application/json" id="ffsr-playback">{meta_json}</script>
<script>
{meshcat_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = {commands_json};
  for (var i = 0; i < commands.length; i++) {{
    var raw = atob(commands[i]);
    var bytes = new Uint8Array(raw.length);
    for (var j = 0; j < raw.length; j++) {{ bytes[j] = raw.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
  var label = document.getElementById("ffsr-time");
  var t0 = {t0!r};
  function tick() {{
    var shown = viewer.animator.actions.reduce(function (a, b) {{ return Math.max(a, b.time); }}, 0);
    label.textContent = "t = " + (t0 + shown).toFixed(2) + " s";
    requestAnimationFrame(tick);
  }}
  tick();
}})();
</script>
</body>
</html>
"""


def _meshcat_js() -> str:
    meshcat = import_meshcat()

    path = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as error:
        raise VisualizationError(f"meshcat's viewer script is missing ({path}: {error}); reinstall meshcat") from None


def render_html(robot: SpaceRobot, result: SimulationResult, *, fps: float = DEFAULT_FPS,
                frames: Sequence[str] | str | None = None, trails: bool = True, loop: bool = True,
                title: str | None = None) -> tuple[str, dict[str, Any]]:
    """The playback page as text, and its metadata (see :func:`export_html`)."""
    meshcat = import_meshcat()

    playback = sample_result(robot, result, fps=fps, frames=frames)
    recorder = SceneRecorder()
    viewer = meshcat.Visualizer(window=recorder)
    build_scene(robot, viewer, playback, trails=trails, loop=loop)
    commands = [base64.b64encode(c).decode("ascii") for c in recorder.commands()]
    controller = result.meta.get("controller")
    heading = title or " - ".join(str(x) for x in (robot.name, controller) if x)
    meta = {
        "robot": robot.name, "controller": controller, "fps": playback.fps, "frames": len(playback.times),
        "duration": playback.duration, "t0": float(playback.times[0]),
        "trails": {"actual": sorted(playback.actual) if trails else [],
                   "desired": sorted(playback.desired) if trails else []},
        "desired_path": "forward kinematics of q_ref with the actual base pose",
        "reference_path": trails and playback.reference is not None,
        "loop": loop,
    }
    legend = ""
    if trails:
        legend = (f'<br><span class="swatch" style="background:#{ACTUAL_COLOR:06x}"></span> actual '
                  f'&nbsp;<span class="swatch" style="background:#{DESIRED_COLOR:06x}"></span> desired '
                  "end-effector path")
        if playback.reference is not None:
            legend += (f' &nbsp;<span class="swatch" style="background:#{REFERENCE_COLOR:06x}"></span> '
                       "task reference")
    page = _HTML_TEMPLATE.format(
        title=html_lib.escape(heading or "ffsr-pin playback"), heading=html_lib.escape(heading or "playback"),
        duration=playback.duration, fps=playback.fps, legend=legend,
        meta_json=json.dumps(meta).replace("</", "<\\/"), meshcat_js=_meshcat_js(),
        commands_json=json.dumps(commands), t0=float(playback.times[0]),
    )
    return page, meta


def export_html(result: SimulationResult, path: str | os.PathLike[str], *, robot: SpaceRobot | None = None,
                **options: Any) -> Path:
    """Write ONE self-contained HTML file that plays ``result`` in a browser, offline.

    The file holds meshcat's viewer script inline and the scene as embedded
    meshcat commands: no network, no server. It shows the robot (base drifting
    and rotating, arm moving), the actual and desired end-effector paths as
    growing trails, a time read-out; it loops (meshcat's panel: play, pause,
    reset, time scrubber, speed).

    Args:
        result: a :class:`~ffsr_pin.results.SimulationResult` with ``t (N,)``,
            ``q (N, n)``, ``base_position (N, 3)``, ``base_quaternion (N, 4)``
            and (for the desired trail) ``q_ref (N, n)``.
        path: the ``.html`` file to write (atomically; parents created).
        robot: the robot that was simulated; default: rebuilt from the
            result (:func:`robot_for_result`).
        **options: ``fps`` (frames per second of simulated time, 25 to 60,
            default 30), ``frames`` (frame name(s) whose paths are drawn,
            default :func:`default_end_effector_frames`), ``trails`` (default
            ``True``), ``loop`` (default ``True``), ``title``.

    Returns:
        The path written.

    Raises:
        VisualizationError: the result cannot be shown or the robot not rebuilt.
        ConfigurationError: an unknown option or an ``fps`` out of range.
        UnknownFrameError: an unknown frame in ``frames``.
    """
    allowed = {"fps", "frames", "trails", "loop", "title"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ConfigurationError(f"unknown export_html option(s) {unknown}; options: {', '.join(sorted(allowed))}")
    if not isinstance(result, SimulationResult):
        raise VisualizationError(f"expected a SimulationResult, got {type(result).__name__}")
    robot = robot if robot is not None else robot_for_result(result)
    page, meta = render_html(robot, result, **options)
    target = atomic_write_text(path, page)
    log.info("wrote %s: %d frames at %g fps over %.3g s, %.2f MB", target, meta["frames"], meta["fps"],
             meta["duration"], len(page.encode("utf-8")) / 1e6)
    return target
