"""The live face: a meshcat server on 127.0.0.1 in a subprocess, the viewer that drives it, ``view_result``."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import tempfile
import time
import weakref
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ConfigurationError, VisualizationError
from ..model.robot import SpaceRobot
from ..results import SimulationResult
from .configurations import display_configuration, robot_for_result
from .recorder import import_meshcat
from .sampling import DEFAULT_FPS, sample_result
from .scene import ACTUAL_COLOR, DESIRED_COLOR, ROOT, build_scene, reference_line, robot_visualizer, trail_objects

#: Seconds to wait for the meshcat server subprocess to announce its URLs.
SERVER_START_TIMEOUT = 30.0


def serve(parent_pid: int) -> None:  # pragma: no cover - runs in the server subprocess
    """Entry point of the server subprocess: meshcat's ZMQ/websocket bridge, HTTP on 127.0.0.1 only.

    Changes to meshcat's bridge (0.3.2):

    * ``wait`` is answered through the ZMQ stream. meshcat answers it on the
      raw socket from a timer callback; the stream then misses the next
      request, and the client hangs in its next ``send`` (the viewer froze
      right after ``wait()`` once a browser had connected).
    * ``clients`` answers the number of connected browsers
      (:meth:`MeshcatViewer.wait` polls it, so waiting can time out).
    * A browser that connects gets every object first and the animation
      last (meshcat sends the root's animation before the objects it drives).
    * The server stops when ``parent_pid`` is no longer its parent: a killed
      viewer process leaves no server behind.
    """
    import tornado.ioloop
    from meshcat.servers import zmqserver
    from meshcat.servers.tree import walk

    class LocalBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self) -> Any:
            app = super().make_app()
            listen = app.listen
            app.listen = lambda port, **kwargs: listen(port, address="127.0.0.1", **kwargs)
            return app

        def wait_for_websockets(self) -> None:
            if self.websocket_pool:
                self.zmq_stream.send(b"ok")
            else:
                self.ioloop.call_later(0.1, self.wait_for_websockets)

        def handle_zmq(self, frames: list[bytes]) -> None:
            if frames[0] == b"clients":
                self.zmq_socket.send(str(len(self.websocket_pool)).encode("ascii"))
            else:
                super().handle_zmq(frames)

        def send_scene(self, websocket: Any) -> None:
            animations = []
            for node in walk(self.tree):
                if node.object is not None:
                    websocket.write_message(node.object, binary=True)
                for prop in node.properties:
                    websocket.write_message(prop, binary=True)
                if node.transform is not None:
                    websocket.write_message(node.transform, binary=True)
                if node.animation is not None:
                    animations.append(node.animation)
            for animation in animations:
                websocket.write_message(animation, binary=True)

    bridge = LocalBridge(host="127.0.0.1")
    sys.stdout.write(f"zmq_url={bridge.zmq_url}\nweb_url={bridge.web_url}\n")
    sys.stdout.flush()
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)  # the parent stops reading: later prints must not hit a closed pipe

    def stop_if_orphaned() -> None:
        if os.getppid() != parent_pid:
            tornado.ioloop.IOLoop.current().stop()

    tornado.ioloop.PeriodicCallback(stop_if_orphaned, 500).start()
    bridge.run()


def _stop_process(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@contextlib.contextmanager
def exit_on_sigterm() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise ``SystemExit(128 + signal)``.

    Python's default for these signals ends the process at once, skipping
    ``finally`` clauses and context managers, e.g. the
    :meth:`MeshcatViewer.close` that stops the meshcat server. Used by
    ``ffsr-pin view``; the previous handlers are restored on exit. Outside the
    main thread (where handlers cannot be installed) it does nothing.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise SystemExit(128 + signum)

    previous = {}
    for name in ("SIGTERM", "SIGHUP"):
        number = getattr(signal, name, None)
        if number is not None:
            previous[number] = signal.signal(number, handler)
    try:
        yield
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


class MeshcatViewer:
    """A live meshcat viewer of a :class:`SpaceRobot` (server on 127.0.0.1 only).

    Starts meshcat's server in a subprocess whose web server listens on the
    loopback interface only (see :func:`serve` for what it changes in
    meshcat's server), connects to it and loads the robot (Pinocchio's
    MeshcatVisualizer; simple shapes for a robot without visuals). Nothing is
    printed: the URL is :attr:`url`. Use as a context manager or call
    :meth:`close`; the server also stops when this process ends (normally,
    or killed: the server watches its parent).

    Two ways to show a result: :meth:`animate` (the browser plays a meshcat
    animation by itself; every browser that connects, now or later, plays it
    from the start; what ``ffsr-pin view`` uses) and :meth:`play` (streams
    the configurations from Python in real time; a browser that connects
    late sees the rest only).

    Args:
        robot: the robot to show.
        zmq_url: connect to an already running ``meshcat-server`` instead of
            starting one (its binding is then the caller's business).

    Attributes:
        url: the web address to open, e.g. ``http://127.0.0.1:7000/static/``.
        robot: the robot.
        visualizer: the ``pinocchio.visualize.MeshcatVisualizer``.
        viewer: the ``meshcat.Visualizer``.
        animation_duration: wall-clock duration [s] of one pass of the last
            :meth:`animate` (``None`` before).
    """

    def __init__(self, robot: SpaceRobot, *, zmq_url: str | None = None) -> None:
        meshcat = import_meshcat()

        self.robot = robot
        self._process: subprocess.Popen[bytes] | None = None
        if zmq_url is None:
            zmq_url, self._process = self._start_server()
            self._finalizer = weakref.finalize(self, _stop_process, self._process)
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL; we return it instead
            self.viewer = meshcat.Visualizer(zmq_url=zmq_url)
        self.url: str = self.viewer.url()
        self.zmq_url = zmq_url
        self.visualizer = robot_visualizer(robot, self.viewer)
        self._trail_nodes: list[str] = []
        self.animation_duration: float | None = None
        self.display(robot.full_configuration(robot.neutral()))

    @staticmethod
    def _start_server() -> tuple[str, subprocess.Popen[bytes]]:
        errors = tempfile.TemporaryFile()
        # the server imports this very ffsr_pin (e.g. a source tree on sys.path, not an installed copy)
        package_parent = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (package_parent, os.environ.get("PYTHONPATH"))
                                                          if p))
        process = subprocess.Popen(
            [sys.executable, "-u", "-c", f"from ffsr_pin.viz import _serve; _serve({os.getpid()})"],
            stdout=subprocess.PIPE, stderr=errors, stdin=subprocess.DEVNULL, start_new_session=True, env=env,
        )
        urls: dict[str, str] = {}
        deadline = time.monotonic() + SERVER_START_TIMEOUT
        assert process.stdout is not None
        while len(urls) < 2 and time.monotonic() < deadline:
            line = process.stdout.readline().decode("utf-8", "replace").strip()
            if not line and process.poll() is not None:
                break
            key, _, value = line.partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        if len(urls) < 2:
            _stop_process(process)
            errors.seek(0)
            detail = errors.read().decode("utf-8", "replace").strip().splitlines()[-3:]
            raise VisualizationError(f"the meshcat server did not start: {' | '.join(detail) or 'no output'}")
        errors.close()
        process.stdout.close()
        return urls["zmq_url"], process

    @property
    def server_pid(self) -> int | None:
        """Process id of the meshcat server started by this viewer (``None`` with an external server)."""
        return None if self._process is None else self._process.pid

    # -------------------------------------------------------------- use
    def browser_count(self) -> int | None:
        """Browsers connected now; ``None`` for an external server that cannot tell."""
        socket = self.viewer.window.zmq_socket
        socket.send(b"clients")
        reply = socket.recv().decode("utf-8", "replace")
        return int(reply) if reply.isdigit() else None

    def wait(self, timeout: float | None = None) -> None:
        """Block until a browser is connected to :attr:`url` (at most ``timeout`` seconds; default: no limit).

        Raises:
            VisualizationError: no browser connected within ``timeout``.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            count = self.browser_count()
            if count is None:  # an external meshcat-server: its own (blocking) wait
                self.viewer.wait()
                return
            if count > 0:
                return
            if deadline is not None and time.monotonic() >= deadline:
                raise VisualizationError(f"no browser connected to {self.url} within {timeout:g} s")
            time.sleep(0.1)

    def display(self, q: Any, *, base_pose: Any = None) -> np.ndarray:
        """Show one configuration; returns the full configuration ``(nq,)`` shown.

        Args:
            q: full configuration ``(nq,)`` or joint coordinates ``(n,)``
                (:func:`~ffsr_pin.viz.configurations.display_configuration`).
            base_pose: ``(7,)`` ``[x, y, z, qx, qy, qz, qw]`` with joint
                coordinates (default: origin, identity).
        """
        q_full = display_configuration(self.robot, q, base_pose)
        self.visualizer.display(q_full)
        return q_full

    def animate(self, result: SimulationResult, *, speed: float = 1.0, fps: float = DEFAULT_FPS,
                trails: bool = True, frames: Sequence[str] | str | None = None, loop: bool = True) -> float:
        """Send ``result`` as a meshcat animation that the browser plays by itself; returns one pass [s].

        The scene is the one of :func:`export_html` (robot, growing actual
        and desired end-effector trails, camera framing the motion), played
        at ``speed`` times real time: one pass lasts the simulated duration
        divided by ``speed`` seconds. It replaces the scene shown so far. The
        server keeps it: every browser that connects, also later, plays it
        from the start; meshcat's panel pauses, scrubs and replays it.

        Args:
            result: the result (see :func:`export_html`).
            speed: playback speed factor (``2``: twice real time).
            fps: keyframes per second of simulated time (25 to 60).
            trails: draw the end-effector paths.
            frames: frame name(s) whose paths are drawn (default
                :func:`default_end_effector_frames`).
            loop: repeat forever (else play once).

        Raises:
            ConfigurationError: ``speed <= 0`` or ``fps`` out of range.
        """
        if not (np.isfinite(speed) and speed > 0):
            raise ConfigurationError(f"speed must be a positive number, got {speed!r}")
        playback = sample_result(self.robot, result, fps=fps, frames=frames)
        self.viewer.delete()
        self._trail_nodes = []
        self.visualizer = build_scene(self.robot, self.viewer, playback, trails=trails, loop=loop, speed=speed)
        self.animation_duration = playback.duration / speed
        return self.animation_duration

    def play(self, result: SimulationResult, *, speed: float = 1.0, fps: float = DEFAULT_FPS,
             trails: bool = True, frames: Sequence[str] | str | None = None,
             sleep: Callable[[float], None] = time.sleep) -> float:
        """Stream ``result`` to the viewer in real time times ``speed``; returns the wall time [s].

        ``speed=2`` plays twice as fast, ``0.5`` at half speed. Frames are
        sampled every ``1/fps`` s of simulated time (10 to 60 fps); a frame
        that is late is shown anyway, so a slow link shows fewer, not later,
        frames. ``trails`` draws the whole actual and desired end-effector
        paths first (and a task-space run's reference path ``ee_position_ref``).
        (:meth:`animate` leaves the timing to the browser.)

        Raises:
            ConfigurationError: ``speed <= 0`` or ``fps`` out of range.
        """
        if not (np.isfinite(speed) and speed > 0):
            raise ConfigurationError(f"speed must be a positive number, got {speed!r}")
        playback = sample_result(self.robot, result, fps=fps, frames=frames, fps_range=(10.0, 60.0))
        self.clear_trails()
        if trails and playback.reference is not None:
            self._trail_nodes.append(reference_line(self.viewer, playback.reference))
        if trails:
            for label, paths, color in (("actual", playback.actual, ACTUAL_COLOR),
                                        ("desired", playback.desired, DESIRED_COLOR)):
                for frame, points in paths.items():
                    self._trail_nodes += [n for n, _ in trail_objects(self.viewer, f"{label}_{frame}",
                                                                      points, color, chunks=1)]
        start = time.perf_counter()
        for k, q_full in enumerate(playback.q_full):
            due = (playback.times[k] - playback.times[0]) / speed
            lag = due - (time.perf_counter() - start)
            if lag > 0:
                sleep(lag)
            elif k + 1 < len(playback.q_full) and -lag > 1.0 / (fps * speed):
                continue  # behind by more than a frame: skip this one
            self.visualizer.display(q_full)
        return time.perf_counter() - start

    def clear_trails(self) -> None:
        """Remove the trails drawn by :meth:`play` or :meth:`animate`."""
        self.viewer[ROOT].delete()
        self._trail_nodes = []

    def static_html(self) -> str:
        """The current scene as meshcat's standalone HTML (a snapshot, no animation)."""
        return str(self.viewer.static_html())

    def close(self) -> None:
        """Stop the server started by this viewer (no-op when connected to an external one)."""
        if self._process is not None:
            self._finalizer()
            self._process = None

    def __enter__(self) -> MeshcatViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"MeshcatViewer({self.robot.name!r}, url={self.url!r})"


def view_result(result: SimulationResult, *, robot: SpaceRobot | None = None, speed: float = 1.0,
                wait_for_browser: bool = True, timeout: float | None = None,
                announce: Callable[[str], None] | None = None, **options: Any) -> MeshcatViewer:
    """Play a result in a live viewer (``ffsr-pin view RESULT.npz``; ``--html`` uses :func:`export_html`).

    Starts a :class:`MeshcatViewer` and sends the result as an animation
    (:meth:`MeshcatViewer.animate`: the browser plays it by itself, from the
    start for every browser that connects, looping). Then it calls
    ``announce(message)`` (e.g. ``print``) with the URL, saying that it waits
    for a browser; waits for one (``wait_for_browser``, at most ``timeout``
    seconds) and announces that it plays. Returns the viewer, still open:
    close it (or use it as a context manager); its server also stops when
    this process ends.

    Args:
        result, robot: as :func:`export_html`.
        speed: playback speed factor.
        wait_for_browser: block until a browser is connected.
        timeout: at most this long [s] (default: no limit).
        announce: called with each message for the user.
        **options: ``fps``, ``frames``, ``trails``, ``loop`` of
            :meth:`MeshcatViewer.animate`.

    Raises:
        ConfigurationError: an unknown option, bad ``speed`` or ``fps``.
        VisualizationError: the result cannot be shown, or no browser within ``timeout``.
    """
    allowed = {"fps", "frames", "trails", "loop"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ConfigurationError(f"unknown view_result option(s) {unknown}; options: {', '.join(sorted(allowed))}")
    robot = robot if robot is not None else robot_for_result(result)
    say = announce if announce is not None else (lambda message: None)
    viewer = MeshcatViewer(robot)
    try:
        duration = viewer.animate(result, speed=speed, **options)
        if wait_for_browser:
            say(f"meshcat viewer at {viewer.url} - waiting for a browser to connect (open that address; "
                "Ctrl-C to quit)")
            viewer.wait(timeout)
            say(f"browser connected: playing {duration * speed:.2f} s of simulated time at speed {speed:g} "
                f"({duration:.2f} s per pass{', looping' if options.get('loop', True) else ''})")
        else:
            say(f"meshcat viewer at {viewer.url} (open it in a browser)")
    except BaseException:
        viewer.close()
        raise
    return viewer
