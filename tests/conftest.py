"""Shared fixtures: the robots every physics test is parametrized over (built once per session)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# benchmarks/acceptance.py holds our process's acceptance criteria (not the library's): tests import it.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import ffsr_pin
from ffsr_pin import SpaceRobot
from ffsr_pin.dynamics import registry
from ffsr_pin.exceptions import KernelUnavailableError
from urdf_factory import dual_arm_urdf, random_chain_urdf

ROBOT_NAMES = ["two_link", "panda_on_base", "dual_arm", "random_chain12"]


def pytest_sessionstart(session: pytest.Session) -> None:
    """Build the compiled kernel before the first test, saying so on the terminal: pytest captures the
    library's own log line, and the build takes minutes once per environment (``ffsr_pin.dynamics.kernel_build``)."""
    import time

    from ffsr_pin.dynamics import kernel_build

    if registry.mode() == "off" or not kernel_build.build_pending():
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    say = reporter.write_line if reporter is not None else (lambda text: print(text, file=sys.stderr, flush=True))
    say(f"ffsr_pin: building the compiled kernel before the tests, once per environment (1.5 minutes or more; "
        f"cached in {kernel_build.cache_dir()}) ...")
    start = time.perf_counter()
    try:
        kernel_build.load_module()
        built = True
    except KernelUnavailableError:  # the tests say what that means (with FFSR_PIN_KERNEL=require they fail)
        built = False
    say(f"ffsr_pin: kernel {'built' if built else 'NOT built (the pure-Python path runs)'} in "
        f"{time.perf_counter() - start:.0f} s")


@pytest.fixture(scope="session")
def robot_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("urdf")
    files = {"dual_arm": dual_arm_urdf(), "random_chain12": random_chain_urdf(12, seed=0)}
    paths = {}
    for name, text in files.items():
        paths[name] = folder / f"{name}.urdf"
        paths[name].write_text(text)
    return paths


_CACHE: dict[str, SpaceRobot] = {}


def build_robot(name: str, robot_files: dict[str, Path]) -> SpaceRobot:
    if name not in _CACHE:
        if name == "two_link":
            _CACHE[name] = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
        elif name == "panda_on_base":
            _CACHE[name] = SpaceRobot.from_example_robot("panda", base_mass=400.0,
                                                          base_inertia=(60.0, 70.0, 80.0))
        else:
            _CACHE[name] = SpaceRobot.from_urdf(robot_files[name])
    return _CACHE[name]


@pytest.fixture(params=ROBOT_NAMES)
def robot(request: pytest.FixtureRequest, robot_files: dict[str, Path]) -> SpaceRobot:
    return build_robot(request.param, robot_files)


#: The dynamics backends every physics test runs over (tests/test_reduction.py, test_kernel.py,
#: test_simulation.py request the ``backend`` fixture), as qpsolvers runs its problems over every solver.
BACKENDS = ["python", "compiled"]
_ON_BACKEND: dict[tuple[int, str], tuple[SpaceRobot, SpaceRobot]] = {}  # (id, backend) -> (robot, twin)


def on_backend(robot: SpaceRobot, backend: str) -> SpaceRobot:
    """``robot`` on the named backend: a twin of it (same model, copied) with the backend chosen.

    The compiled backend where it cannot be built: a skip (a failure with ``FFSR_PIN_KERNEL=require``,
    as CI runs).
    """
    key = (id(robot), backend)
    if key not in _ON_BACKEND:
        try:
            twin = SpaceRobot(robot.model.copy(), name=robot.name, source=robot.source, validate=False,
                              backend=backend)
        except KernelUnavailableError as error:
            if registry.mode() == "require":
                raise
            pytest.skip(f"the compiled backend cannot be built on this machine: {error}")
        assert twin.backend.name == backend
        _ON_BACKEND[key] = (robot, twin)  # holding robot keeps its id from being reused
    return _ON_BACKEND[key][1]


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> str:
    """The name of a dynamics backend (``"python"``, ``"compiled"``)."""
    return str(request.param)
