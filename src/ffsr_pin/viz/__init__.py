r"""Meshcat faces of a simulation: a live viewer and a self-contained HTML playback.

Only glue: the robot is drawn by Pinocchio's
:class:`pinocchio.visualize.MeshcatVisualizer`, the scene, animation and
viewer are the ``meshcat`` package's. ``meshcat`` is imported here only, so
``import ffsr_pin`` stays light and headless.

Two faces:

* :class:`MeshcatViewer` (live): starts a meshcat server bound to
  ``127.0.0.1`` only, shows a configuration (:meth:`MeshcatViewer.display`)
  and streams a :class:`~ffsr_pin.results.SimulationResult` in real time, or
  faster or slower (:meth:`MeshcatViewer.play`).
* :func:`export_html` (offline): ONE HTML file holding meshcat's viewer
  (its JavaScript inline), the scene and a meshcat animation. It plays in a
  browser with no network and no server.

What is shown, for a result with arrays ``t (N,)`` [s], ``q (N, n)`` joint
coordinates [rad or m], ``q_ref (N, n)``, ``base_position (N, 3)`` [m] and
``base_quaternion (N, 4)`` ``[x, y, z, w]``:

* the robot, base included, at frames sampled every :math:`1/f` seconds of
  simulated time (:math:`f` = ``fps``, 25 to 60) from the simulation's
  samples (the nearest sample; no interpolation beyond the browser's
  keyframe blending), so the animation lasts the simulated duration;
* the ACTUAL path of each end-effector frame, :math:`p(q_k, x_{b,k})`, and
  the DESIRED path :math:`p(q^{ref}_k, x_{b,k})`: the forward kinematics of
  the reference joint coordinates composed with the ACTUAL base pose
  :math:`x_{b,k}`, i.e. where the reference puts the tool given where the
  base really is. (A joint-space reference defines no world path by itself:
  the base motion that would go with it depends on the dynamics.) Both are
  drawn as trails growing with time, plus a marker at the current point;
* robots whose URDF has no visual: simple shapes per body (a box of the
  base's equivalent inertia, a cylinder per link segment, a sphere per
  joint), never an empty scene.

* a task-space run (arrays ``ee_position`` and ``ee_position_ref (N, 3)``
  [m]): the REFERENCE path ``ee_position_ref`` as one blue line, next to the
  actual end-effector trail.

Conventions: a configuration passed to :meth:`MeshcatViewer.display` is
either the full Pinocchio configuration ``(nq,)`` (base pose first) or joint
coordinates ``(n,)`` (continuous joints as angles) with a base pose; the
conversion is :mod:`ffsr_pin.dynamics.configuration`'s.

The package, by concept (in the manner of ``pinocchio.visualize``):
:mod:`~ffsr_pin.viz.configurations` (a result's robot, coordinates to
configurations), :mod:`~ffsr_pin.viz.geometry` (fallback shapes),
:mod:`~ffsr_pin.viz.sampling` (a result sampled for playback, no meshcat),
:mod:`~ffsr_pin.viz.recorder` (meshcat commands recorded for a static page),
:mod:`~ffsr_pin.viz.scene` (robot, trails, camera, animation),
:mod:`~ffsr_pin.viz.export` (the HTML page) and :mod:`~ffsr_pin.viz.live`
(the server and :class:`MeshcatViewer`).
"""

from ..exceptions import VisualizationError
from .configurations import default_end_effector_frames, display_configuration, full_configurations, robot_for_result
from .export import export_html, render_html
from .geometry import fallback_visual_model
from .live import SERVER_START_TIMEOUT, MeshcatViewer, exit_on_sigterm, serve, view_result
from .recorder import SceneRecorder
from .sampling import DEFAULT_FPS, FPS_RANGE, Playback, sample_result
from .scene import robot_visualizer

# The former private names: the server subprocess runs `from ffsr_pin.viz import _serve` (its command line is how
# the live-view tests find it), and tests record scenes through the other two.
_serve = serve
_SceneRecorder = SceneRecorder
_robot_visualizer = robot_visualizer

__all__ = [
    "DEFAULT_FPS",
    "FPS_RANGE",
    "SERVER_START_TIMEOUT",
    "MeshcatViewer",
    "Playback",
    "VisualizationError",
    "default_end_effector_frames",
    "display_configuration",
    "exit_on_sigterm",
    "export_html",
    "fallback_visual_model",
    "full_configurations",
    "render_html",
    "robot_for_result",
    "sample_result",
    "view_result",
]
