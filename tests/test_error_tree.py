"""The error tree: one home (ffsr_pin.exceptions), one root, and the root itself never raised."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import numpy as np
import pytest

import ffsr_pin
from ffsr_pin import exceptions, reduction
from ffsr_pin.exceptions import FfsrPinError, InvalidRobotError, SingularInertiaError

PACKAGE = Path(ffsr_pin.__file__).resolve().parent
#: Error classes still defined beside the code that raises them (owned by other work; see the report).
DEFINED_ELSEWHERE = {"ffsr_pin.control.parameters.ParameterError", "ffsr_pin.dynamics.kernel_build._BuildFailed"}


def all_modules() -> list[str]:
    return ["ffsr_pin"] + [m.name for m in pkgutil.walk_packages([str(PACKAGE)], prefix="ffsr_pin.")]


def test_the_bare_root_is_never_raised() -> None:
    raised = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
                func = node.exc.func
                if isinstance(func, ast.Name) and func.id == "FfsrPinError":
                    raised.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    assert not raised, f"raise a subclass that names the problem, not FfsrPinError itself: {raised}"


def test_error_classes_live_in_exceptions_and_derive_from_the_root() -> None:
    elsewhere = []
    for name in all_modules():
        module = importlib.import_module(name)
        for attribute in vars(module).values():
            if (isinstance(attribute, type) and issubclass(attribute, Exception)
                    and not issubclass(attribute, Warning)
                    and attribute.__module__ == name and name != "ffsr_pin.exceptions"):
                elsewhere.append(f"{name}.{attribute.__name__}")
    assert set(elsewhere) <= DEFINED_ELSEWHERE, sorted(set(elsewhere) - DEFINED_ELSEWHERE)
    for cls in vars(exceptions).values():
        if (isinstance(cls, type) and issubclass(cls, Exception) and not issubclass(cls, Warning)
                and cls.__module__ == "ffsr_pin.exceptions"):
            assert issubclass(cls, FfsrPinError), cls


@pytest.mark.parametrize("name", ["KernelUnavailableError", "KernelError", "VisualizationError",
                                  "FeatureUnavailable", "ResultFileError", "CampaignStoreError"])
def test_the_moved_errors_are_in_the_tree(name: str) -> None:
    cls = getattr(exceptions, name)
    assert issubclass(cls, FfsrPinError) and cls.__module__ == "ffsr_pin.exceptions"


def test_the_faces_re_export_their_errors() -> None:
    from ffsr_pin import kernel, viz

    assert kernel.KernelUnavailableError is exceptions.KernelUnavailableError
    assert kernel.KernelError is exceptions.KernelError
    assert viz.VisualizationError is exceptions.VisualizationError


def test_a_singular_inertia_at_run_time_is_not_a_bad_robot_file() -> None:
    """H loses rank at a state (a body's inertia zeroed after the robot was built): the state is refused."""
    robot = ffsr_pin.SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    model = robot.model.copy()
    import pinocchio as pin

    model.inertias[model.njoints - 1] = pin.Inertia.Zero()  # the last link: no mass, no inertia
    data = model.createData()
    with pytest.raises(SingularInertiaError, match="at this state") as info:
        reduction.generalized_inertia(model, data, pin.neutral(model))
    assert not isinstance(info.value, InvalidRobotError)
    assert isinstance(info.value, FfsrPinError)
    # the physics itself is unchanged: on the intact model the factor still works
    assert np.all(np.linalg.eigvalsh(reduction.generalized_inertia(robot.model, robot.data,
                                                                   pin.neutral(robot.model))) > 0)


def test_a_missing_result_file_is_a_result_file_error(tmp_path: Path) -> None:
    with pytest.raises(exceptions.ResultFileError, match="missing.npz"):
        ffsr_pin.SimulationResult.load(tmp_path / "missing.npz")
