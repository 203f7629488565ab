"""The free-floating space robot: a Pinocchio model with a free-flyer root and zero gravity.

:class:`SpaceRobot` wraps (never hides) a Pinocchio ``model``/``data`` pair whose
root joint is ``pin.JointModelFreeFlyer()``: the URDF root link is the
spacecraft base. It is the checked public face of :mod:`ffsr_pin.dynamics.reduction`:
every method validates shapes and finiteness, builds the full configuration
from the manipulator configuration and an optional base pose, and calls the
reduction. :math:`M^*` and :math:`C^*` go through the robot's dynamics backend
(:attr:`SpaceRobot.backend`, named by ``backend="auto" | "compiled" | "python"`` and made once
by :mod:`ffsr_pin.dynamics.registry`: ``"auto"`` is the compiled one when it is available, else
the pure-Python one), which
checks ``q`` and ``dq`` once with the library's checks (the same errors and
messages on both; the compiled one reads a finite float64 ``(n,)`` array
without calling Python).

Conventions (one for every public method; :mod:`ffsr_pin.dynamics.configuration` converts):

* ``q`` is the manipulator's JOINT COORDINATES ``(n,)``: one number per degree
  of freedom (a continuous joint's angle, not its ``cos, sin``), the same
  convention as the controllers, trajectories and result arrays; ``dq`` the
  joint velocities ``(n,)``. ``q_full`` ``(nq,)`` is Pinocchio's full
  configuration; :meth:`SpaceRobot.full_configuration` and
  :meth:`SpaceRobot.joint_coordinates` convert.
* ``base_pose`` is ``(7,)`` ``[x, y, z, qx, qy, qz, qw]`` of the base in the
  world (default: origin, identity).
* Unit quaternions and ``(cos, sin)`` pairs are normalized within
  :data:`~ffsr_pin.dynamics.configuration.UNIT_NORM_TOLERANCE` and refused beyond it.
* ``momentum`` is the system's spatial momentum ``[p; L]`` ``(6,)`` about the
  WORLD origin in world axes [kg m/s, kg m^2/s], the conserved quantity.
  ``None`` means zero.
* The base twist is Pinocchio's free-flyer velocity: ``[linear; angular]``
  ``(6,)`` of the base frame origin, expressed in the LOCAL base frame.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..dynamics import backend as backends
from ..dynamics import configuration, reduction, registry
from ..exceptions import (
    ConfigurationError,
    InvalidRobotError,
    ShapeError,
)
from ..validation import (
    URDF_TEXT_LABEL,
    as_vector,
    check_model_inertias,
    check_model_joints,
    check_urdf_file,
    check_urdf_text,
    frame_index,
    is_urdf_text,
    link_inertia_problems,
    robot_frames,
    warn_link_inertias,
)
from .mounting import DEFAULT_BASE_INERTIA as DEFAULT_BASE_INERTIA  # re-exported
from .mounting import DEFAULT_BASE_MASS as DEFAULT_BASE_MASS  # re-exported
from .mounting import DEFAULT_BASE_SIZE as DEFAULT_BASE_SIZE  # re-exported
from .mounting import GRIPPER_JOINT_KEYWORDS as GRIPPER_JOINT_KEYWORDS  # re-exported: from_example_robot's default
from .mounting import default_mount as default_mount  # re-exported (scenario files)
from .mounting import mount_example_robot
from .urdf_reading import build_urdf_model, build_visuals, reduce_locked_joints

_URDF_DIR = Path(__file__).resolve().parent / "urdf"
#: The paper's two-link robot (Section 5), true parameters.
TWO_LINK_URDF: str = str(_URDF_DIR / "two_link.urdf")
#: The paper's two-link robot with the paper's estimated (nominal) parameters.
TWO_LINK_NOMINAL_URDF: str = str(_URDF_DIR / "two_link_nominal.urdf")

#: Condition number of H_b above which the momentum reduction is refused.
MAX_BASE_CONDITION = 1e12

#: Name tokens that mark an end-effector frame among those on the longest chain's tip (whole tokens:
#: "ee" matches ``ee_link`` but not ``wheel_left_link`` or ``screen``).
END_EFFECTOR_TOKENS = ("end", "effector", "ee", "tcp", "tool", "tool0", "hand", "gripper", "grasp")

class SpaceRobot:
    """A free-floating space robot: base (free flyer) plus an n-DOF manipulator tree.

    Args:
        model: Pinocchio model whose joint 1 is a free flyer (the base).
            Gravity is set to zero.
        visual_model: optional ``pin.GeometryModel`` of visuals (for meshcat).
        name: a human-readable name.
        source: the file the model came from (used in messages and by viewers).
        package_dirs: directories used to resolve ``package://`` mesh paths.
        validate: check every moving body's inertia (default ``True``). The
            joints are always checked (:func:`~ffsr_pin.validation.check_model_joints`):
            a non-unit axis would abort the process, a mimic joint is refused.
        backend: the dynamics backend, by name (:mod:`ffsr_pin.dynamics.registry`): ``"auto"``
            (default: the compiled one when it can be built, else the Python one with one warning;
            ``FFSR_PIN_KERNEL`` can change that for a process), ``"compiled"`` (made at once: raises
            :class:`~ffsr_pin.exceptions.KernelUnavailableError` with the reason when it cannot be
            built), ``"python"``.

    Attributes:
        model: the Pinocchio model (public; do not mutate after construction;
            the compiled backend holds its own copy).
        data: a Pinocchio data used by the methods (not thread-safe: use one
            ``SpaceRobot`` per thread or process).
        n: manipulator velocity dimension.
        nq_joints: dimension of the manipulator's part of Pinocchio's configuration
            (``nq - 7``; larger than ``n`` with continuous or spherical joints).
        backend_name: the backend asked for (``"auto"``, ``"compiled"``, ``"python"``); the one that
            runs is ``backend.name``.
        embedded_description: what a result embeds to rebuild this robot, kept once made
            (:func:`~ffsr_pin.model.description.describe_robot`; set by
            :func:`~ffsr_pin.model.description.robot_from_description`); ``None`` until then.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        visual_model: pin.GeometryModel | None = None,
        name: str | None = None,
        source: str | None = None,
        package_dirs: Sequence[str] = (),
        validate: bool = True,
        backend: str = "auto",
    ) -> None:
        registry.check_backend_name(backend)
        if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
            raise InvalidRobotError(
                "joint 1 must be a free flyer (the spacecraft base); "
                "load the URDF with SpaceRobot.from_urdf", source=source,
            )
        if model.nv <= 6:
            raise InvalidRobotError("the robot has no manipulator joint (nv == 6)", source=source)
        check_model_joints(model, source=source)  # always: a bad axis aborts the process in Pinocchio's C++
        model.gravity = pin.Motion.Zero()  # in orbit
        if validate:
            check_model_inertias(model, source=source)
        self.model = model
        self.data = model.createData()
        self.n = model.nv - 6
        self.nq_joints = model.nq - 7
        self.name = name or model.name
        self.source = source
        self.package_dirs = list(package_dirs)
        self._visual_model = visual_model
        self._example_robot_args: dict[str, Any] | None = None  # to rebuild visuals after unpickling
        self.backend_name = backend  # what was asked for; self.backend.name is what runs
        self._urdf_xml: str | None = None  # the URDF's text when loaded from text, not a file (from_urdf)
        self._backend: backends.DynamicsBackend | None = None  # made on first use
        self._frames = robot_frames(model)  # name -> index of the frames that move with the robot
        self.embedded_description: dict[str, Any] | None = None  # made on first use (model.description)
        self._check_base_inertia()
        if backend == "compiled":  # asked for by name: refused here, not at the first use, when it cannot be had
            self._backend = registry.make_backend(model, backend, self.data)

    def __getstate__(self) -> dict[str, Any]:
        # Pickle the model only: data is recreated, visuals (meshes: up to hundreds of MB) rebuilt on demand.
        state = dict(self.__dict__)
        del state["data"]
        state["_backend"] = None  # may hold a C++ object: chosen again on first use after unpickling
        if self._urdf_xml is not None or (self.source is not None and (os.path.isfile(self.source)
                                                                       or self._example_robot_args)):
            state["_visual_model"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state.setdefault("backend_name", "auto")  # pickled before robots named their backend
        state.setdefault("embedded_description", state.pop("_description", None))  # its former, private name
        self.__dict__.update(state)
        self.data = self.model.createData()
        if "_frames" not in state:  # pickled by an earlier version
            self._frames = robot_frames(self.model)
            self._urdf_xml = None

    @property
    def urdf_text(self) -> str | None:
        """The URDF's XML text when the robot was loaded from text (:meth:`from_urdf`), else ``None``."""
        return self._urdf_xml

    @property
    def example_robot_args(self) -> dict[str, Any] | None:
        """How :meth:`from_example_robot` built this robot (its keyword arguments), else ``None``."""
        return self._example_robot_args

    def with_model(self, model: pin.Model, *, name: str | None = None, source: str | None = None,
                   same_geometry: bool = False) -> SpaceRobot:
        """A robot on ``model``, a modified copy of :attr:`model` (other masses, inertias, lengths), that keeps
        this robot's origin: its source, URDF text, ``package://`` folders and the backend that runs it.

        The one place a robot is derived from another (``scaling.scaled_arm``, ``scaling.with_payload``,
        ``scenario.perturbation.perturbed_robot``), so what a result embeds (``model.description``) and which
        backend steps a batch stay those of the original.

        Args:
            model: the new model (same joints as :attr:`model`).
            name: default: this robot's name.
            source: default: this robot's :attr:`source`.
            same_geometry: ``model`` changed inertias only: keep this robot's visuals (and how to rebuild them).
        """
        derived = SpaceRobot(model, visual_model=self._visual_model if same_geometry else None,
                             name=self.name if name is None else name,
                             source=self.source if source is None else source, package_dirs=self.package_dirs,
                             backend=self.backend.name)
        derived._urdf_xml = self._urdf_xml
        if same_geometry:
            derived._example_robot_args = self._example_robot_args
        return derived

    @property
    def backend(self) -> backends.DynamicsBackend:
        """The dynamics backend of this robot (:mod:`ffsr_pin.dynamics.backend`), made once (on first use for
        ``"auto"``) from :attr:`backend_name` by :func:`ffsr_pin.dynamics.registry.make_backend`; its
        ``name`` is the one that runs (``"compiled"`` or ``"python"``)."""
        if self._backend is None:
            self._backend = registry.make_backend(self.model, self.backend_name, self.data)
        return self._backend

    @property
    def kernel(self) -> backends.DynamicsBackend | None:
        """The compiled backend when this robot uses it, else ``None`` (pure Python)."""
        chosen = self.backend
        return None if chosen.name == "python" else chosen

    @kernel.setter
    def kernel(self, value: None) -> None:
        """Deprecated: ``robot.kernel = None`` is ``SpaceRobot(..., backend="python")``."""
        if value is not None:
            raise ConfigurationError("SpaceRobot.kernel can only be set to None (the pure-Python path)")
        warnings.warn("robot.kernel = None is deprecated: build the robot with backend='python' "
                      "(SpaceRobot(model, backend='python'), SpaceRobot.from_urdf(path, backend='python'))",
                      DeprecationWarning, stacklevel=2)
        self.backend_name = "python"
        self._backend = backends.PythonBackend(self.model, self.data)

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike[str],
        *,
        package_dirs: Sequence[str] | None = None,
        validate: bool = True,
        backend: str = "auto",
    ) -> SpaceRobot:
        """Load a URDF whose root link is the spacecraft base.

        The rule, shared with :meth:`from_example_robot`: the bodies the
        dynamics uses (after Pinocchio merges links on fixed joints) must be
        physical; links that are unphysical on their own but merged into a
        physical body (a massless sensor frame, a rank-1 inertia) are
        accepted with one :class:`~ffsr_pin.exceptions.RobotDescriptionWarning`
        listing them. Mimic joints are locked together with the joints they
        follow, with a warning (ffsr-pin does not simulate mimic couplings).

        Args:
            path: the URDF file (UTF-8), or the URDF's XML text itself (a string
                starting with ``<``: what ``xacro`` gives; the robot's
                :attr:`source` is then ``None`` and messages say "URDF text").
            package_dirs: where to resolve ``package://`` meshes (default: the
                file's directory and its parent; none for XML text).
            validate: check every moving body's inertia. The file's structure
                (encoding, XML, joint axes) is always checked.
            backend: the dynamics backend by name (see :class:`SpaceRobot`).

        Raises:
            InvalidRobotError: the file is missing, a directory, empty, not
                UTF-8, malformed, not a URDF, not one tree of links and joints,
                has an unphysical number, is refused by urdfdom (its reason is
                in the message), or describes an unphysical or unreducible robot
                (every bad body is listed); a string that is neither a file nor
                XML text is named in one line.
        """
        xml = path if isinstance(path, str) and is_urdf_text(path) else None
        if xml is not None:  # XML text: named "URDF text" in messages; robot.source is None
            source = URDF_TEXT_LABEL
            root = check_urdf_text(xml.encode("utf-8"), source=source)  # always: what Pinocchio would crash on
            dirs = list(package_dirs) if package_dirs is not None else []
        else:
            source = os.fspath(path)
            root = check_urdf_file(source)  # always: what Pinocchio would crash on or misread
            here = Path(source).resolve().parent
            dirs = list(package_dirs) if package_dirs is not None else [str(here), str(here.parent)]
        model, _, _ = reduce_locked_joints(build_urdf_model(source, xml=xml), root, (), source=source)
        robot = cls(model, name=model.name, source=None if xml is not None else source, package_dirs=dirs,
                    validate=validate, backend=backend)
        robot._urdf_xml = xml
        if validate:
            warn_link_inertias(link_inertia_problems(root, source=source), source=source)
        return robot

    @classmethod
    def from_example_robot(
        cls,
        name: str,
        *,
        base_mass: float = DEFAULT_BASE_MASS,
        base_inertia: Iterable[float] | np.ndarray = DEFAULT_BASE_INERTIA,
        base_size: float = DEFAULT_BASE_SIZE,
        mount: pin.SE3 | None = None,
        lock_joints: Sequence[str] | None = None,
        backend: str = "auto",
    ) -> SpaceRobot:
        """Mount an arm from ``example-robot-data`` on a rigid spacecraft base.

        The arm's fixed base is attached with Pinocchio's ``appendModel`` to a
        base body carried by a free flyer; joints in ``lock_joints`` are
        removed with ``buildReducedModel`` at their neutral value. The rule
        of :meth:`from_urdf` applies: the merged bodies must be physical, links
        unphysical only before merging give one warning.

        Args:
            name: an ``example_robot_data.load`` name, e.g. ``"panda"``, ``"ur5"``.
            base_mass: base mass [kg].
            base_inertia: base rotational inertia about its centre of mass
                [kg m^2], ``(3,)`` principal moments or ``(3, 3)``.
            base_size: edge of the cube drawn for the base [m] (visual only).
            mount: pose of the arm's root in the base frame (default: :func:`default_mount`, on the
                top face, ``z = base_size / 2``).
            lock_joints: joint names to lock; default: every joint whose name
                contains one of :data:`GRIPPER_JOINT_KEYWORDS`. Mimic joints
                and the joints they follow are always locked (warned), as in
                :meth:`from_urdf`.
            backend: the dynamics backend by name (see :class:`SpaceRobot`).

        Raises:
            InvalidRobotError: unknown robot, invalid base inertia, unknown joint.
        """
        arm = mount_example_robot(name, base_mass=base_mass, base_inertia=base_inertia, base_size=base_size,
                                  mount=mount, lock_joints=lock_joints)
        robot = cls(arm.model, visual_model=arm.visuals, name=arm.model.name, source=arm.source, backend=backend)
        warn_link_inertias(link_inertia_problems(arm.urdf_root, source=arm.urdf), source=arm.source)
        robot._example_robot_args = arm.arguments
        return robot

    # ------------------------------------------------------------------ helpers
    def _check_base_inertia(self) -> None:
        H = pin.crba(self.model, self.data, pin.neutral(self.model))
        eig = np.linalg.eigvalsh(H[:6, :6])  # reads the lower triangle; Pinocchio's Python crba fills both
        if eig[0] <= 0.0 or eig[-1] > MAX_BASE_CONDITION * eig[0]:
            raise InvalidRobotError(
                f"the base inertia H_b is singular (eigenvalues {eig.tolist()}): "
                "the whole system's mass or rotational inertia is degenerate",
                source=self.source,
            )

    @property
    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry (built from the URDF on first access).

        Raises:
            MissingMeshError: a mesh cannot be found or read (the message names
                the mesh file and the package directories searched).
        """
        if self._visual_model is None:
            if self._example_robot_args is not None:
                self._visual_model = SpaceRobot.from_example_robot(**self._example_robot_args).visual_model
            elif self._urdf_xml is not None:
                self._visual_model = build_visuals(self.model, URDF_TEXT_LABEL, self.package_dirs, xml=self._urdf_xml)
            elif self.source is None or not os.path.isfile(self.source):
                self._visual_model = pin.GeometryModel()
            else:
                self._visual_model = build_visuals(self.model, self.source, self.package_dirs)
        return self._visual_model

    @property
    def joint_names(self) -> list[str]:
        """Names of the manipulator joints (the free flyer excluded), in model order."""
        return [self.model.names[j] for j in range(2, self.model.njoints)]

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the model."""
        return [frame.name for frame in self.model.frames]

    @property
    def total_mass(self) -> float:
        """Total mass of base and manipulator [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    @property
    def end_effector_frame(self) -> str:
        """The default end-effector frame: the one rule every face uses (``check``, playback, task space).

        1. A frame named exactly ``end_effector``, if any.
        2. Else the tip of the longest chain: the leaf joint with the most moving joints between it
           and the base (ties: the longer reach, the summed joint offsets at the neutral
           configuration; then model order). Among the body and operational frames carried by that
           joint, one whose name has a token (split at ``_``, ``-``, ``.``) in
           :data:`END_EFFECTOR_TOKENS`; else the one farthest from the joint.
        """
        model = self.model
        if model.existFrame("end_effector"):
            return "end_effector"
        children = {model.parents[j] for j in range(1, model.njoints)}
        depth, reach = [0] * model.njoints, [0.0] * model.njoints
        for j in range(2, model.njoints):  # parents precede children in a Pinocchio model
            parent = model.parents[j]
            depth[j] = depth[parent] + 1
            reach[j] = reach[parent] + float(np.linalg.norm(model.jointPlacements[j].translation))
        leaves = [j for j in range(2, model.njoints) if j not in children]
        tip = max(leaves, key=lambda j: (depth[j], reach[j], -j))
        kinds = (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
        carried = [f for f in model.frames if f.parentJoint == tip and f.type in kinds]
        if not carried:
            return str(model.names[tip])
        tokens = [f for f in carried
                  if set(re.split(r"[_\-.]", f.name.lower())) & set(END_EFFECTOR_TOKENS)]
        pool = tokens or carried
        return str(max(pool, key=lambda f: float(np.linalg.norm(f.placement.translation))).name)

    def frame_id(self, frame: str | int) -> int:
        """Index of a frame of the robot given by name (or an index, checked): one that moves with it
        (:func:`~ffsr_pin.validation.frame_index`: the world, ``universe``, is refused).

        Raises:
            UnknownFrameError: listing the valid names.
        """
        frames = self._frames
        if type(frame) is str and (index := frames.get(frame)) is not None:  # the per-step path: one look-up
            return index
        return frame_index(self.model, frame, frames)

    def neutral(self) -> np.ndarray:
        """The neutral joint coordinates ``(n,)`` (zeros: Pinocchio's neutral configuration)."""
        return np.zeros(self.n)

    def random_state(self, rng: np.random.Generator, *, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """A random manipulator state ``(q (n,), dq (n,))`` for tests and checks, normal with std ``scale``."""
        return scale * rng.standard_normal(self.n), scale * rng.standard_normal(self.n)

    def full_configuration(self, q: Any, base_pose: Any = None) -> np.ndarray:
        """Pinocchio's full configuration ``(nq,)`` from joint coordinates ``q`` ``(n,)`` and ``base_pose`` ``(7,)``."""
        return configuration.full_configuration(self.model, q, base_pose)

    def joint_coordinates(self, q_full: Any, *, near: Any = None) -> np.ndarray:
        r"""Joint coordinates ``(n,)`` of a full configuration ``q_full`` ``(nq,)`` (normalized first).

        ``near`` ``(n,)``: unwrap continuous angles to the ones nearest it (default: in
        :math:`(-\pi, \pi]`).
        """
        return configuration.joint_coordinates(self.model, q_full, near)

    def _reduction_input(self, q: Any, base_pose: Any) -> np.ndarray:
        """``q`` checked, then ``base_pose`` (which M*, C* do not use), in the order of :meth:`full_configuration`;
        the backend reads the checked ``q`` without checking it again."""
        q = configuration.coordinates(self.model, q)
        configuration.base_pose(base_pose)
        return q

    def _momentum(self, momentum: Any) -> np.ndarray | None:
        return None if momentum is None else as_vector(momentum, 6, "momentum")

    # ------------------------------------------------------------------ dynamics
    def generalized_inertia(self, q: Any, *, base_pose: Any = None) -> np.ndarray:
        r"""Generalized inertia matrix :math:`M^*(q)` ``(n, n)``, symmetric positive definite.

        :math:`M^* = H_m - H_{bm}^T H_b^{-1} H_{bm}`; independent of ``base_pose``.
        """
        if base_pose is not None:
            q = self._reduction_input(q, base_pose)
        return (self._backend or self.backend).inertia(q)  # chosen backend without a property call; it checks q

    def reduced_coriolis(self, q: Any, dq: Any, *, base_pose: Any = None) -> np.ndarray:
        r"""Reduced Coriolis matrix :math:`C^*(q, \dot q)` ``(n, n)`` at ZERO momentum.

        :math:`C^* = S^T C(q, S\dot q) S`, so that :math:`\dot M^* - 2C^*` is
        skew-symmetric (P2). For nonzero momentum use :meth:`reduced_bias`.
        """
        return self.generalized_inertia_and_coriolis(q, dq, base_pose=base_pose)[1]

    def generalized_inertia_and_coriolis(
        self, q: Any, dq: Any, *, base_pose: Any = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(M*, C*)`` at zero momentum, sharing one ``crba`` (for controllers)."""
        if base_pose is not None:
            q = self._reduction_input(q, base_pose)
        return (self._backend or self.backend).inertia_and_coriolis(q, dq)  # it checks q and dq, once

    def generalized_inertia_and_coriolis_batch(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(M*, C*)``, each ``(B, n, n)``, at zero momentum for ``B`` joint states ``q, dq`` ``(B, n)``
        (row ``b`` equals :meth:`generalized_inertia_and_coriolis` of row ``b``; one backend call)."""
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.n or dq.shape != q.shape:
            raise ShapeError("q, dq of a batch (each (B, n))", (-1, self.n),
                             q.shape if q.shape != dq.shape else dq.shape)
        return self.backend.inertia_and_coriolis_batch(np.ascontiguousarray(q), np.ascontiguousarray(dq))

    def reduced_bias(self, q: Any, dq: Any, *, momentum: Any = None, base_pose: Any = None) -> np.ndarray:
        r"""Reduced bias vector :math:`c^*` ``(n,)`` [N m] for a given momentum.

        ``M* ddq + c* + d = tau``; at zero momentum ``c* = C* dq``.
        """
        q_full = self.full_configuration(q, base_pose)
        dq = as_vector(dq, self.n, "dq")
        return reduction.reduced_bias(self.model, self.data, q_full, dq, self._momentum(momentum))

    def reduced_forward_dynamics(
        self, q: Any, dq: Any, tau: Any, *, momentum: Any = None, base_pose: Any = None
    ) -> np.ndarray:
        r"""Joint accelerations :math:`\ddot q` ``(n,)`` of the free-floating system.

        Args:
            q: ``(n,)``; dq: ``(n,)``; tau: joint torques ``(n,)`` [N m].
            momentum: world-frame momentum ``(6,)`` (default zero).
            base_pose: ``(7,)``; matters only for a nonzero momentum.
        """
        q_full = self.full_configuration(q, base_pose)
        dq = as_vector(dq, self.n, "dq")
        tau = as_vector(tau, self.n, "tau")
        return reduction.forward_dynamics(self.model, self.data, q_full, dq, tau, self._momentum(momentum))

    def base_twist(self, q: Any, dq: Any, *, momentum: Any = None, base_pose: Any = None) -> np.ndarray:
        """Base twist ``[linear; angular]`` ``(6,)`` in the LOCAL base frame [m/s, rad/s].

        Zero momentum: ``-H_b^{-1} H_bm dq``; otherwise ``H_b^{-1}(h_b - H_bm dq)``.
        """
        q_full = self.full_configuration(q, base_pose)
        dq = as_vector(dq, self.n, "dq")
        return reduction.full_velocity(self.model, self.data, q_full, dq, self._momentum(momentum))[:6]

    def generalized_jacobian(
        self, q: Any, frame: str | int, *, base_pose: Any = None,
        reference_frame: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED,
    ) -> np.ndarray:
        r"""Generalized Jacobian :math:`J^*(q)` ``(6, n)`` of ``frame`` (zero momentum).

        ``J* dq`` is the frame twist ``[linear; angular]`` in ``reference_frame``
        (default ``LOCAL_WORLD_ALIGNED``: frame origin, world axes).

        Raises:
            UnknownFrameError: listing the valid frame names.
        """
        frame_id = self.frame_id(frame)
        q_full = self.full_configuration(q, base_pose)
        return reduction.generalized_jacobian(self.model, self.data, q_full, frame_id, reference_frame)

    def momentum(self, q_full: Any, v: Any) -> np.ndarray:
        """World-frame spatial momentum ``[p; L]`` ``(6,)`` about the world origin of a full state.

        Args:
            q_full: Pinocchio's configuration ``(nq,)`` (unit blocks normalized, see module doc);
            v: Pinocchio's velocity ``(nv,)`` (base twist in the LOCAL base frame, then ``dq``).
        """
        q_full = configuration.normalized_configuration(self.model, q_full)
        v = as_vector(v, self.model.nv, "v")
        h_b = pin.crba(self.model, self.data, q_full)[:6] @ v  # first six rows of H v: momentum in the base frame
        return reduction.momentum_in_world_frame(q_full, h_b)

    def center_of_mass(self, q_full: Any) -> np.ndarray:
        """System centre of mass ``(3,)`` [m] in the world of a full configuration ``(nq,)``."""
        q_full = configuration.normalized_configuration(self.model, q_full)
        return np.array(pin.centerOfMass(self.model, self.data, q_full))

    def __repr__(self) -> str:
        return f"SpaceRobot({self.name!r}, n={self.n}, mass={self.total_mass:.4g} kg)"
