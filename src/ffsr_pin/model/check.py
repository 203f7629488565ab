r"""Certify a robot description: physical validity and the momentum-reduction identities.

:func:`check_urdf` (a file) and :func:`check_robot` (a built
:class:`~ffsr_pin.SpaceRobot`, e.g. an example-robot-data arm on a base)
return a :class:`CheckReport`: the robot's structure (joints, bodies, masses,
inertias, base-to-arm mass ratio) and a list of :class:`CheckResult`, each a
measured residual next to its tolerance. The numerical checks are the
identities of ``tests/test_reduction.py``, evaluated at ``states`` random
seeded states ``(q, dq)`` (``robot.random_state``, standard deviation 1 rad
or m per joint), and each against an independent reference:

* ``P1``: :math:`M^*(q)` ``(n, n)`` is symmetric and positive definite.
* ``P2``: :math:`\dot M^* = C^* + C^{*T}` with :math:`\dot M^*` by central
  differences along :math:`\dot q` (``pin.integrate``, step ``h = 1e-5``),
  hence :math:`\dot M^* - 2C^*` is skew-symmetric.
* ``coriolis_bias``: :math:`C^*(q, \dot q)\dot q` equals the reduced bias
  :math:`c^*` from RNEA, and :math:`C^*(q, 0) = 0`.
* ``forward_dynamics``: the joint part of ABA on the full free-floating
  model satisfies :math:`M^*\ddot q + C^*\dot q = \tau`, and the base
  receives no wrench (RNEA of the full motion is :math:`[0_6; \tau]`).
* ``momentum``: along the reduced motion :math:`v = S(q)\dot q` the
  centroidal momentum (``pin.computeCentroidalMomentum``, an algorithm
  independent of CRBA) is zero.
* ``generalized_jacobian``: :math:`J^*\dot q = J v` for the chosen frame, and
  equals the frame twist by central differences of its placement.
* ``kernel``: when the compiled kernel (:mod:`ffsr_pin.dynamics.compiled`) is in use,
  its :math:`M^*, C^*` equal those of the pure-Python path
  (:mod:`ffsr_pin.dynamics.reduction`). The checks above then test the kernel, since
  they go through the public methods. Without the kernel this check is
  absent, and ``report.dynamics_path`` says so.

Residuals are relative: the largest absolute deviation divided by the size of
the quantities compared (stated per check). Tolerances: :data:`EXACT` between
two exact algorithms, :data:`FINITE_DIFFERENCE` against central differences
(truncation :math:`O(h^2)` plus rounding :math:`O(\epsilon/h)`, about 1e-8).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..dynamics import reduction
from ..exceptions import ConfigurationError, InvalidRobotError
from ..validation import (
    body_names,
    check_inertia,
    check_urdf_file,
    link_inertia_problems,
    require_file,
    warn_link_inertias,
)
from .robot import SpaceRobot

#: Relative tolerance between two exact algorithms (CRBA, Coriolis, RNEA, ABA, centroidal).
EXACT = 1e-9
#: Relative tolerance against central differences.
FINITE_DIFFERENCE = 1e-6
#: Central-difference step along the configuration manifold [rad or m].
STEP = 1e-5

PASS, FAIL, SKIP = "pass", "fail", "skip"
#: What the ``urdf_file`` check certifies.
URDF_FILE_CHECK = "readable UTF-8 URDF, one tree, physical numbers, joint axes nonzero"


@dataclass(frozen=True)
class CheckResult:
    """One check: its verdict, the worst measured residual and the tolerance.

    Attributes:
        name: short identifier (``"P1"``, ``"P2"``, ``"inertias"``...).
        status: ``"pass"``, ``"fail"`` or ``"skip"`` (not run because an
            earlier structural check failed).
        description: what was compared, in words.
        residual: worst relative residual over the states (``None`` for
            checks without a number).
        tolerance: the bound the residual had to stay below (``None`` likewise).
        detail: why it failed or was skipped, or the figure of note.
    """

    name: str
    status: str
    description: str
    residual: float | None = None
    tolerance: float | None = None
    detail: str = ""

    @property
    def passed(self) -> bool:
        """``True`` when the check ran and passed."""
        return self.status == PASS


@dataclass(frozen=True)
class JointInfo:
    """A manipulator joint: name, Pinocchio type (e.g. ``"JointModelRZ"``), ``nq``, ``nv``."""

    name: str
    type: str
    nq: int
    nv: int


@dataclass(frozen=True)
class BodyInfo:
    """A moving body of the built model (fixed-joint links merged into their parent).

    Attributes:
        name: the URDF link carried by the joint.
        joint: the joint carrying it (``"root_joint"`` for the base).
        mass: [kg].
        com: centre of mass in the joint frame ``(3,)`` [m].
        principal_moments: eigenvalues of the rotational inertia about the
            centre of mass, ascending ``(3,)`` [kg m^2].
        valid: passes :func:`~ffsr_pin.validation.check_inertia`.
        problem: the reason when not valid.
    """

    name: str
    joint: str
    mass: float
    com: list[float]
    principal_moments: list[float]
    valid: bool
    problem: str = ""


@dataclass
class CheckReport:
    """Everything ``ffsr-pin check`` prints.

    Attributes:
        robot: the model's name.
        source: the file or ``example-robot-data:NAME``.
        n: manipulator velocity dimension (DOF); ``nq_joints``: its configuration dimension.
        joints, bodies: the structure (empty when the file could not be built).
        total_mass, base_mass, arm_mass: [kg]; ``base_mass`` is the body of the
            free flyer (links fixed to the base included).
        mass_ratio: ``base_mass / arm_mass``.
        frame: the frame whose generalized Jacobian was checked.
        seed, states: how the random states were drawn.
        dynamics_path: ``"compiled kernel"`` or ``"pure Python"`` (what the
            public methods, and so the checks, ran).
        checks: the verdicts, in the order run.
        notes: what looks wrong for a free-floating robot without failing a check (a URDF whose root link is a
            fixed world frame: :func:`fixed_base_note`).
    """

    robot: str
    source: str
    n: int = 0
    nq_joints: int = 0
    joints: list[JointInfo] = field(default_factory=list)
    bodies: list[BodyInfo] = field(default_factory=list)
    total_mass: float = 0.0
    base_mass: float = 0.0
    arm_mass: float = 0.0
    mass_ratio: float = 0.0
    frame: str | None = None
    seed: int = 0
    states: int = 0
    dynamics_path: str = ""
    checks: list[CheckResult] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """``True`` when no check failed or was skipped."""
        return all(check.passed for check in self.checks)

    @property
    def failed(self) -> list[CheckResult]:
        """The checks that failed (skipped ones are not listed: they follow from a failure)."""
        return [check for check in self.checks if check.status == FAIL]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serializable dictionary (with ``passed`` and ``failed`` names)."""
        out = asdict(self)
        out["passed"] = self.passed
        out["failed"] = [check.name for check in self.failed]
        return out


# ---------------------------------------------------------------------------- helpers
def _moved(robot: SpaceRobot, q: np.ndarray, direction: np.ndarray, step: float) -> np.ndarray:
    """Joint coordinates after ``step`` along the joint tangent ``direction`` (on the manifold)."""
    tangent = np.concatenate([np.zeros(6), step * direction])
    return robot.joint_coordinates(pin.integrate(robot.model, robot.full_configuration(q), tangent), near=q)


def _size(*arrays: np.ndarray) -> float:
    """The largest absolute entry of the compared quantities (the scale of a relative residual)."""
    return max(float(np.abs(a).max()) if a.size else 0.0 for a in arrays)


def _relative(deviation: np.ndarray, scale: float) -> float:
    dev = float(np.abs(deviation).max()) if deviation.size else 0.0
    if dev == 0.0:
        return 0.0
    return dev / scale if scale > 0.0 else float("inf")


def _coriolis_scale(M: np.ndarray, dq: np.ndarray) -> float:
    """The natural size of Mdot* and C* [kg m^2 rad/s]: ``|M*| |dq|``, so that a robot whose M* is constant
    (Mdot* = C* = 0, residuals at round-off) is not judged relative to a zero."""
    return _size(M) * float(np.abs(dq).max()) if dq.size else 0.0


def default_frame(robot: SpaceRobot) -> str:
    """The frame checked by default: :attr:`SpaceRobot.end_effector_frame` (the one rule)."""
    return robot.end_effector_frame


def _states(robot: SpaceRobot, seed: int, count: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield robot.random_state(rng)


# ---------------------------------------------------------------------------- the identities
def _check_p1(robot: SpaceRobot, states: list[tuple[np.ndarray, np.ndarray]]) -> CheckResult:
    worst_asym, worst_ratio = 0.0, np.inf
    for q, _ in states:
        M = robot.generalized_inertia(q)
        worst_asym = max(worst_asym, _relative(M - M.T, _size(M)))
        eig = np.linalg.eigvalsh(0.5 * (M + M.T))
        worst_ratio = min(worst_ratio, eig[0] / eig[-1] if eig[-1] > 0 else -np.inf)
    ok = worst_asym <= EXACT and worst_ratio > 0.0
    detail = f"smallest eig(M*)/largest eig(M*) = {worst_ratio:.3g}"
    if not ok:
        detail = ("M* is not positive definite; " if worst_ratio <= 0 else "M* is not symmetric; ") + detail
    return CheckResult("P1", PASS if ok else FAIL, "M*(q) symmetric positive definite",
                       worst_asym, EXACT, detail)


def _check_p2(robot: SpaceRobot, states: list[tuple[np.ndarray, np.ndarray]]) -> CheckResult:
    worst_sum, worst_skew = 0.0, 0.0
    for q, dq in states:
        Mdot = (robot.generalized_inertia(_moved(robot, q, dq, STEP))
                - robot.generalized_inertia(_moved(robot, q, dq, -STEP))) / (2 * STEP)
        M, C = robot.generalized_inertia_and_coriolis(q, dq)
        scale = max(_size(Mdot, C + C.T), _coriolis_scale(M, dq))
        worst_sum = max(worst_sum, _relative(C + C.T - Mdot, scale))
        N = Mdot - 2.0 * C
        worst_skew = max(worst_skew, _relative(N + N.T, scale))
    worst = max(worst_sum, worst_skew)
    ok = worst <= FINITE_DIFFERENCE
    return CheckResult("P2", PASS if ok else FAIL,
                       "Mdot* = C* + C*^T (central differences), Mdot* - 2 C* skew-symmetric",
                       worst, FINITE_DIFFERENCE,
                       f"|C*+C*^T - Mdot*| {worst_sum:.2e}, |N + N^T| {worst_skew:.2e} "
                       "(relative to max(|Mdot*|, |M*| |dq|))")


def _check_bias(robot: SpaceRobot, states: list[tuple[np.ndarray, np.ndarray]]) -> CheckResult:
    worst = 0.0
    for q, dq in states:
        M, C = robot.generalized_inertia_and_coriolis(q, dq)
        bias = robot.reduced_bias(q, dq)
        scale = _coriolis_scale(M, dq)
        worst = max(worst, _relative(C @ dq - bias, max(_size(C @ dq, bias), scale * float(np.abs(dq).max()))))
        C0 = robot.reduced_coriolis(q, np.zeros(robot.n))
        worst = max(worst, _relative(C0, max(_size(C), scale)))
    ok = worst <= EXACT
    return CheckResult("coriolis_bias", PASS if ok else FAIL,
                       "C* dq = reduced RNEA bias c*, C*(q, 0) = 0", worst, EXACT)


def _check_forward_dynamics(robot: SpaceRobot, states: list[tuple[np.ndarray, np.ndarray]],
                            rng: np.random.Generator) -> CheckResult:
    worst_joint, worst_base = 0.0, 0.0
    for q, dq in states:
        M, C = robot.generalized_inertia_and_coriolis(q, dq)
        tau = rng.standard_normal(robot.n) * max(1.0, float(np.abs(np.diag(M)).max()))  # [N m]
        ddq = robot.reduced_forward_dynamics(q, dq, tau)  # ABA on the full model
        worst_joint = max(worst_joint, _relative(M @ ddq + C @ dq - tau, _size(tau, M @ ddq, C @ dq)))
        q_full = robot.full_configuration(q)
        v = np.concatenate([robot.base_twist(q, dq), dq])
        a = pin.aba(robot.model, robot.data, q_full, v, np.concatenate([np.zeros(6), tau]))
        wrench = pin.rnea(robot.model, robot.data, q_full, v, a)
        worst_base = max(worst_base, _relative(wrench[:6], _size(tau)))
    worst = max(worst_joint, worst_base)
    ok = worst <= EXACT
    return CheckResult("forward_dynamics", PASS if ok else FAIL,
                       "ABA of the full model = M*^-1 (tau - C* dq); no wrench on the base",
                       worst, EXACT, f"joint residual {worst_joint:.2e}, base wrench {worst_base:.2e}")


def _check_momentum(robot: SpaceRobot, states: list[tuple[np.ndarray, np.ndarray]]) -> CheckResult:
    worst = 0.0
    for q, dq in states:
        q_full = robot.full_configuration(q)
        v = np.concatenate([robot.base_twist(q, dq), dq])
        A = pin.computeCentroidalMap(robot.model, robot.data, q_full)
        arm_alone = A[:, 6:] @ dq  # the momentum the joint motion would carry with the base held
        hg = pin.computeCentroidalMomentum(robot.model, robot.data, q_full, v).vector
        worst = max(worst, _relative(hg, _size(arm_alone)))
    ok = worst <= EXACT
    return CheckResult("momentum", PASS if ok else FAIL,
                       "centroidal momentum of the reduced motion v = S dq is zero", worst, EXACT,
                       "relative to the momentum of the joint motion with the base held")


def _check_jacobian(robot: SpaceRobot, states: list[tuple[np.ndarray, np.ndarray]], frame: str) -> CheckResult:
    fid = robot.frame_id(frame)
    worst_exact, worst_fd = 0.0, 0.0
    for q, dq in states:
        q_full = robot.full_configuration(q)
        v = np.concatenate([robot.base_twist(q, dq), dq])
        J = pin.computeFrameJacobian(robot.model, robot.data, q_full, fid, pin.LOCAL)
        twist = robot.generalized_jacobian(q, fid, reference_frame=pin.LOCAL) @ dq
        worst_exact = max(worst_exact, _relative(twist - J @ v, _size(J @ v)))
        placements = []
        for step in (STEP, -STEP):
            pin.framesForwardKinematics(robot.model, robot.data, pin.integrate(robot.model, q_full, step * v))
            placements.append(robot.data.oMf[fid].copy())
        fd = pin.log6(placements[1].actInv(placements[0])).vector / (2 * STEP)
        worst_fd = max(worst_fd, _relative(twist - fd, _size(twist, fd)))
    ok = worst_exact <= EXACT and worst_fd <= FINITE_DIFFERENCE
    return CheckResult("generalized_jacobian", PASS if ok else FAIL,
                       f"J* dq = J v and = central-difference twist of frame {frame!r}",
                       max(worst_exact, worst_fd), FINITE_DIFFERENCE,
                       f"vs J v {worst_exact:.2e} (tol {EXACT:g}), vs differences {worst_fd:.2e}")


def _check_kernel(robot: SpaceRobot, states: list[tuple[np.ndarray, np.ndarray]]) -> CheckResult:
    worst = 0.0
    for q, dq in states:
        M, C = robot.generalized_inertia_and_coriolis(q, dq)
        M_ref, C_ref = reduction.generalized_inertia_and_coriolis(robot.model, robot.data,
                                                                  robot.full_configuration(q), dq)
        worst = max(worst, _relative(M - M_ref, _size(M_ref)), _relative(C - C_ref, _size(C_ref, M_ref)))
    ok = worst <= EXACT
    return CheckResult("kernel", PASS if ok else FAIL, "compiled M*, C* = pure-Python M*, C*", worst, EXACT)


#: The numerical checks in the order they run: name -> function(robot, states, frame, rng)
#: (``check_robot`` adds ``kernel`` when the compiled kernel is in use).
NUMERICAL_CHECKS: dict[str, Callable[..., CheckResult]] = {
    "P1": lambda robot, states, frame, rng: _check_p1(robot, states),
    "P2": lambda robot, states, frame, rng: _check_p2(robot, states),
    "coriolis_bias": lambda robot, states, frame, rng: _check_bias(robot, states),
    "forward_dynamics": lambda robot, states, frame, rng: _check_forward_dynamics(robot, states, rng),
    "momentum": lambda robot, states, frame, rng: _check_momentum(robot, states),
    "generalized_jacobian": lambda robot, states, frame, rng: _check_jacobian(robot, states, frame),
}


# ---------------------------------------------------------------------------- structure
def _structure(report: CheckReport, robot: SpaceRobot) -> None:
    model = robot.model
    names = body_names(model)
    report.robot = robot.name
    report.n, report.nq_joints = robot.n, robot.nq_joints
    report.joints = [JointInfo(model.names[j], model.joints[j].shortname(), model.joints[j].nq, model.joints[j].nv)
                     for j in range(2, model.njoints)]
    report.bodies = []
    for j in range(1, model.njoints):
        body = model.inertias[j]
        inertia = np.array(body.inertia)
        problem = ""
        try:
            check_inertia(float(body.mass), inertia, what=names[j])
        except InvalidRobotError as error:
            problem = str(error)
        report.bodies.append(BodyInfo(names[j], model.names[j], float(body.mass), np.array(body.lever).tolist(),
                                      np.linalg.eigvalsh(0.5 * (inertia + inertia.T)).tolist(), not problem,
                                      problem))
    report.total_mass = robot.total_mass
    report.base_mass = float(model.inertias[1].mass)
    report.arm_mass = report.total_mass - report.base_mass
    report.mass_ratio = report.base_mass / report.arm_mass if report.arm_mass > 0 else float("inf")


def _skip_numerical(report: CheckReport, reason: str) -> CheckReport:
    for name in NUMERICAL_CHECKS:
        report.checks.append(CheckResult(name, SKIP, "not run", detail=reason))
    return report


def check_robot(robot: SpaceRobot, *, frame: str | None = None, seed: int = 0, states: int = 5,
                _report: CheckReport | None = None) -> CheckReport:
    """Structure, physical validity and the reduction identities of a built robot.

    Args:
        robot: the robot (e.g. ``SpaceRobot.from_example_robot("panda")``).
        frame: the frame for the generalized-Jacobian check (default:
            :func:`default_frame`).
        seed: seed of the random states.
        states: how many random states ``(q, dq)`` each identity is evaluated at.

    Returns:
        The :class:`CheckReport`; ``report.passed`` is the overall verdict.

    Raises:
        UnknownFrameError: ``frame`` is not in the model (the message lists the valid names).
        ConfigurationError: ``states < 1`` or ``seed`` not an integer ``>= 0``.
    """
    _check_sampling(seed, states)
    report = _report if _report is not None else CheckReport(robot.name, robot.source or robot.name)
    frame = frame if frame is not None else default_frame(robot)
    robot.frame_id(frame)  # raises UnknownFrameError early, listing the frames
    report.frame, report.seed, report.states = frame, seed, states
    _structure(report, robot)
    bad = [body for body in report.bodies if not body.valid]
    report.checks.append(CheckResult(
        "inertias", FAIL if bad else PASS,
        "every moving body: mass > 0, inertia SPD, triangle inequality",
        detail="; ".join(body.problem for body in bad) if bad else f"{len(report.bodies)} bodies",
    ))
    if bad:
        return _skip_numerical(report, "a body is unphysical")
    sampled = list(_states(robot, seed, states))
    rng = np.random.default_rng([seed, 1])
    report.dynamics_path = "compiled kernel" if robot.kernel is not None else "pure Python"
    checks = dict(NUMERICAL_CHECKS)
    if robot.kernel is not None:
        checks["kernel"] = lambda robot, states, frame, rng: _check_kernel(robot, states)
    for name, run in checks.items():
        try:
            report.checks.append(run(robot, sampled, frame, rng))
        except (InvalidRobotError, np.linalg.LinAlgError) as error:
            report.checks.append(CheckResult(name, FAIL, "raised", detail=str(error)))
    return report


def _check_sampling(seed: Any, states: Any) -> None:
    """Refuse a seed or a number of states the random states cannot be drawn with (before anything runs)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigurationError(f"seed must be an integer >= 0, got {seed!r}")
    if isinstance(states, bool) or not isinstance(states, (int, np.integer)) or states < 1:
        raise ConfigurationError(f"states must be >= 1, got {states!r}")


#: Root-link names of a fixed-base description: the link a fixed-base arm is bolted to the world by.
FIXED_BASE_ROOTS = ("world", "map", "odom", "ground", "earth", "universe")


def fixed_base_note(root: Any) -> str | None:
    """A note when the URDF (its parsed ``<robot>`` element) looks like a fixed-base description: its root link is
    named like the world (:data:`FIXED_BASE_ROOTS`). ffsr-pin makes the root link the free-floating base, so such a
    file simulates a "spacecraft" with the mass of the world link (usually none) plus what is fixed to it."""
    links = [link.get("name") for link in root.findall("link")]
    children = {child.get("link") for joint in root.findall("joint") for child in joint.findall("child")}
    roots = [name for name in links if name not in children]
    if len(roots) != 1 or (roots[0] or "").lower() not in FIXED_BASE_ROOTS:
        return None
    return (f"the root link is {roots[0]!r}: this looks like a fixed-base description (an arm bolted to the world). "
            "ffsr-pin makes the root link the free-floating spacecraft base (a free-flyer joint, zero gravity): "
            f"remove the {roots[0]!r} link, or make the root the spacecraft's body with its real mass and inertia")


def check_urdf(path: str | os.PathLike[str], *, frame: str | None = None, seed: int = 0,
               states: int = 5) -> CheckReport:
    """Check a URDF file whose root link is the spacecraft base.

    First the file (``urdf_file``: :func:`~ffsr_pin.validation.check_urdf_file`:
    UTF-8, well-formed, one tree of links and joints, every physical number
    finite and in range, nonzero joint axes), then the built
    model (``structure``: urdfdom accepts it, a free flyer can carry it, it has
    joints, ``H_b`` is invertible), then :func:`check_robot`, which judges the
    inertias of the merged bodies (links unphysical on their own but merged
    into physical bodies give one warning, as in ``SpaceRobot.from_urdf``). A
    failing structural check marks the later checks ``"skip"``.

    Raises:
        InvalidRobotError: the path does not exist or is a directory (a usage
            error, not a check).
        UnknownFrameError: ``frame`` is not in the model.
        ConfigurationError: ``states < 1`` or ``seed`` not an integer ``>= 0``.
    """
    _check_sampling(seed, states)
    source = require_file(path)
    report = CheckReport(os.path.splitext(os.path.basename(source))[0], source)
    try:
        root = check_urdf_file(source)
        report.checks.append(CheckResult("urdf_file", PASS, URDF_FILE_CHECK))
    except InvalidRobotError as error:
        report.checks.append(CheckResult("urdf_file", FAIL, URDF_FILE_CHECK, detail=str(error)))
        for name in ("structure", "inertias"):
            report.checks.append(CheckResult(name, SKIP, "not run", detail="the file cannot be read as a URDF"))
        return _skip_numerical(report, "the file cannot be read as a URDF")
    try:
        robot = SpaceRobot.from_urdf(source, validate=False)
    except InvalidRobotError as error:
        report.checks.append(CheckResult("structure", FAIL, "free-flyer model with joints and invertible H_b",
                                         detail=str(error)))
        report.checks.append(CheckResult("inertias", SKIP, "not run", detail="the model could not be built"))
        return _skip_numerical(report, "the model could not be built")
    report.checks.append(CheckResult("structure", PASS, "free-flyer model with joints and invertible H_b"))
    note = fixed_base_note(root)
    if note is not None:
        report.notes.append(note)
    report = check_robot(robot, frame=frame, seed=seed, states=states, _report=report)
    if all(check.passed for check in report.checks if check.name == "inertias"):  # the rule of from_urdf
        warn_link_inertias(link_inertia_problems(root, source=source), source=source)
    return report
