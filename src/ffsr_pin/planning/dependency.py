r"""Crocoddyl, checked before use: a pair of ``pin`` and ``crocoddyl`` that cannot work together is refused.

Crocoddyl's wheels (``crocoddyl``, ``libcrocoddyl``) link to Pinocchio's shared libraries
(``libpinocchio_default.so``, ...) without a version in their names, and ``libcrocoddyl``
requires ``libpinocchio`` without a bound. pip therefore installs any ``pin`` beside any
``crocoddyl``, and a pair built against different Pinocchio releases loads fine but ends the
process with SIGSEGV at the first cost on a frame (placement, translation, rotation,
velocity). Measured: ``pin`` 4.1.0 with ``crocoddyl`` 3.2.1 (the newest on the index) crashes;
``pin`` 4.0.0 with ``crocoddyl`` 3.2.1 works. The ``plan`` extra of ``pyproject.toml`` pins
the working pair (:data:`COMPATIBLE`).

A bound in an extra does not hold when the packages are installed some other way, so
:func:`require_crocoddyl` also runs :data:`PROBE` -- a frame-goal problem on a free-floating
model, with the actuation, integrator and solver the planner uses -- in a SUBPROCESS, once per
process, and raises :class:`~ffsr_pin.exceptions.IncompatibleDependency` naming both versions
and the fix when it does not exit cleanly. A crash is thereby a clear error, never the end of
the caller's process; a future compatible pair passes without an edit here.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from importlib import metadata
from types import ModuleType

from ..exceptions import FeatureUnavailable, IncompatibleDependency

#: The working pair, as the ``plan`` extra of ``pyproject.toml`` bounds it (a test checks they agree).
COMPATIBLE: dict[str, str] = {"pin": ">=4.0,<4.1", "crocoddyl": ">=3.2.1,<3.3"}

#: What to run to get the working pair.
INSTALL_HINT = ("pip install 'ffsr-pin[plan]' (from a checkout: pip install -e '.[plan]'), or "
                + " ".join(f"'{name}{bound}'" for name, bound in COMPATIBLE.items()))

#: Seconds the probe may take (two imports and a 3-node solve; generous for a loaded machine).
PROBE_TIMEOUT = 300.0

#: The probe: every Crocoddyl part the planner uses, on a free flyer named ``root_joint`` plus two joints.
PROBE = """
import numpy as np, pinocchio as pin, crocoddyl
model = pin.Model()
base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
model.appendBodyToJoint(base, pin.Inertia.FromBox(50.0, 1.0, 1.0, 1.0), pin.SE3.Identity())
parent = base
for i in range(2):
    parent = model.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5])), f"j{i}")
    model.appendBodyToJoint(parent, pin.Inertia.FromCylinder(2.0, 0.05, 0.5), pin.SE3.Identity())
tip = model.addFrame(pin.Frame("tip", parent, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5])), pin.FrameType.OP_FRAME))
model.gravity = pin.Motion.Zero()
model.effortLimit[:] = 10.0
state = crocoddyl.StateMultibody(model)
actuation = crocoddyl.ActuationModelFloatingBase(state)
assert actuation.nu == model.nv - 6, actuation.nu
x0 = state.zero()
def action(terminal):
    costs = crocoddyl.CostModelSum(state, actuation.nu)
    for name, residual in (
        ("translation", crocoddyl.ResidualModelFrameTranslation(state, tip, np.array([0.1, 0.0, 1.0]), actuation.nu)),
        ("rotation", crocoddyl.ResidualModelFrameRotation(state, tip, np.eye(3), actuation.nu)),
        ("placement", crocoddyl.ResidualModelFramePlacement(state, tip, pin.SE3.Identity(), actuation.nu)),
        ("velocity", crocoddyl.ResidualModelFrameVelocity(state, tip, pin.Motion.Zero(),
                                                          pin.LOCAL_WORLD_ALIGNED, actuation.nu)),
        ("state", crocoddyl.ResidualModelState(state, x0, actuation.nu)),
        ("control", crocoddyl.ResidualModelControl(state, actuation.nu))):
        costs.addCost(name, crocoddyl.CostModelResidual(state, residual), 1.0)
    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)
    return crocoddyl.IntegratedActionModelRK(dam, crocoddyl.RKType.four, 0.0 if terminal else 0.05)
running = [action(False) for _ in range(3)]
problem = crocoddyl.ShootingProblem(x0, running, action(True))
solver = crocoddyl.SolverBoxFDDP(problem)
solver.solve([x0] * 4, problem.quasiStatic([x0] * 3), 2, False)
assert np.isfinite(solver.cost), solver.cost
print("ok")
"""

_verdict: str | None = None  # "ok" once the probe passed in this process


def installed_versions() -> dict[str, str]:
    """``{"pin": ..., "crocoddyl": ...}``: the installed versions (``"not installed"`` for a missing one)."""
    out = {}
    for name in COMPATIBLE:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _exit_description(returncode: int) -> str:
    if returncode < 0:
        try:
            return f"ended with signal {signal.Signals(-returncode).name}"
        except ValueError:
            return f"ended with signal {-returncode}"
    return f"exited with status {returncode}"


def run_probe(script: str = PROBE, *, timeout: float = PROBE_TIMEOUT) -> None:
    """Run ``script`` in a fresh Python process of this interpreter; raise when it does not print ``ok``.

    Raises:
        IncompatibleDependency: the probe crashed, failed, or timed out (the message names the installed
            ``pin`` and ``crocoddyl`` versions, how the probe ended, and :data:`INSTALL_HINT`).
    """
    versions = installed_versions()
    pair = f"crocoddyl {versions['crocoddyl']} with pin {versions['pin']}"
    try:
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=timeout,
                              check=False)
    except subprocess.TimeoutExpired:
        raise IncompatibleDependency(f"motion planning: the Crocoddyl probe ({pair}) did not finish in "
                                     f"{timeout:g} s", versions=versions) from None
    if done.returncode == 0 and done.stdout.strip().endswith("ok"):
        return
    last = (done.stderr.strip().splitlines() or ["no message"])[-1]
    raise IncompatibleDependency(
        f"motion planning: {pair} do not work together: a frame-goal problem run in a subprocess "
        f"{_exit_description(done.returncode)} ({last}); a Crocoddyl built against another Pinocchio library "
        f"ends the process at the first cost on a frame (known: pin 4.1.0 with crocoddyl 3.2.1). "
        f"Install the working pair: {INSTALL_HINT}", versions=versions)


def require_crocoddyl() -> ModuleType:
    """The ``crocoddyl`` module, after checking (once per process) that it works with the installed ``pin``.

    Raises:
        FeatureUnavailable: Crocoddyl is not installed (with the command that installs it).
        IncompatibleDependency: it is installed but does not work with this ``pin`` (see the module doc).
    """
    global _verdict
    try:
        import crocoddyl
    except ImportError as error:
        raise FeatureUnavailable(f"motion planning needs Crocoddyl, which cannot be imported ({error}): "
                                 f"{INSTALL_HINT}") from None
    if _verdict != "ok":
        run_probe()
        _verdict = "ok"
    return crocoddyl
