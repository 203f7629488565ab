r"""The compiled dynamics backend: Pinocchio's C++ algorithms on the ``pin.Model`` itself, one call each.

For small robots the cost of the pure-Python backend
(:class:`ffsr_pin.dynamics.backend.PythonBackend`) is the number of Python-level calls
(about 0.4 us per Pinocchio call, 0.3-1 us per small NumPy call), not the
arithmetic. ``_kernel/kernel.cpp`` runs the same sequence of Pinocchio
algorithms (``crba``, ``computeCoriolisMatrix``, ``aba``, ``integrate``,
``computeCentroidalMomentum``) in one C++ call per operation, with the
reduction's linear algebra (a Cholesky factor, two triangular products) in
Eigen and the plant step's coefficients handed over from Python
(:class:`ffsr_pin.dynamics.backend.StepCoefficients`).

It is a Boost.Python extension, as the extensions of the stack-of-tasks
ecosystem are: it takes the ``pin.Model`` object itself (Boost.Python
extracts the ``pinocchio::Model`` it holds, so every joint type Pinocchio
supports works) and NumPy arrays through eigenpy. It is built on first use
with CMake from the package configs that the installed wheels ship
(``find_package(pinocchio)``, ``find_package(eigenpy)`` under
``site-packages/cmeel.prefix``), against exactly the installed ``pin``; see
``docs/performance.md`` for why on first use rather than at install time.
The build goes to ``$FFSR_PIN_CACHE_DIR`` (default
``$XDG_CACHE_HOME/ffsr_pin`` or ``~/.cache/ffsr_pin``, or a per-user folder
in the temporary directory when the home is read-only) under a key of the
sources, the Pinocchio, NumPy and Python versions and the Pinocchio
installation; it takes about 1.5 minutes on a quiet two-core machine (longer under load), once per
environment. Processes that start together (Dask workers) wait on a file lock for one build.

Whatever fails (no compiler, no CMake, missing headers) leaves the
pure-Python backend in place, with one :class:`KernelUnavailableWarning`
saying why. A failed build is remembered in the cache
(``build-KEY.failed``, holding the reason and the compiler it was tried with),
so that later processes fall back at once instead of trying (and announcing)
the build again. A new cache key (another pin, NumPy or Python version, a
changed source) or another compiler (``$CXX``, or a ``c++`` installed since)
tries again; so does deleting the file.

Environment: ``FFSR_PIN_KERNEL=auto`` (default: use it when it builds),
``off`` (pure Python), ``require`` (raise :class:`KernelUnavailableError`
instead of falling back; CI sets this).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.machinery
import importlib.util
import json
import logging
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import KernelError as KernelError  # re-exported: the kernel's place in the error tree
from ..exceptions import KernelUnavailableError, KernelUnavailableWarning, ShapeError, SingularInertiaError
from ..validation import as_vector
from . import configuration
from .backend import DynamicsBackend, PythonBackend, PythonBatchStepper, StepCoefficients, Stepper
from .wrenches import WrenchSet

SOURCE = Path(__file__).with_name("_kernel") / "kernel.cpp"
CMAKE_LISTS = SOURCE.with_name("CMakeLists.txt")
MODULE_NAME = "_ffsr_kernel"
#: What the one warning of a failed build says to do about it.
INSTALL_HINT = ("to get the fast path install a C++ compiler (e.g. `apt-get install g++`, or build-essential) "
                "or point $CXX to one, and CMake >= 3.22 (`pip install cmake`)")


_log = logging.getLogger(__name__)
_module: ModuleType | None = None
_module_error: str | None = None
_warned: set[str] = set()


def mode() -> str:
    """``"auto"``, ``"off"`` or ``"require"`` from ``FFSR_PIN_KERNEL``."""
    value = os.environ.get("FFSR_PIN_KERNEL", "auto").strip().lower() or "auto"
    if value not in ("auto", "off", "require"):
        raise KernelUnavailableError(f"FFSR_PIN_KERNEL={value!r}: expected auto, off or require")
    return value


def cache_dir() -> Path:
    """Where compiled kernels are kept (created if needed).

    ``$FFSR_PIN_CACHE_DIR``, else ``$XDG_CACHE_HOME/ffsr_pin`` or ``~/.cache/ffsr_pin``; a per-user
    folder in the temporary directory when that one cannot be written (a read-only home).
    """
    if "FFSR_PIN_CACHE_DIR" in os.environ:
        return Path(os.environ["FFSR_PIN_CACHE_DIR"])
    home_cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "ffsr_pin"
    try:
        home_cache.mkdir(parents=True, exist_ok=True)
        if os.access(home_cache, os.W_OK):
            return home_cache
    except OSError:
        pass
    user = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"ffsr_pin-{user}"


def _unavailable(reason: str) -> None:
    """Fall back (warn once per reason), or raise when the kernel is required."""
    if mode() == "require":
        raise KernelUnavailableError(f"compiled kernel required (FFSR_PIN_KERNEL=require) but {reason}")
    if reason not in _warned:
        _warned.add(reason)
        warnings.warn(f"ffsr_pin: compiled kernel not used ({reason}); running the pure-Python path",
                      KernelUnavailableWarning, stacklevel=3)


def _prefix() -> Path:
    """The installation prefix of the ``pin`` wheel (``site-packages/cmeel.prefix``): CMake configs, headers."""
    prefix = Path(pin.__file__).resolve().parents[4]  # <prefix>/lib/pythonX.Y/site-packages/pinocchio
    if not (prefix / "lib" / "cmake" / "pinocchio").is_dir():
        raise RuntimeError(f"Pinocchio's CMake config is not in {prefix} (pin not installed from the wheel?)")
    return prefix


def _key() -> str:
    """The cache key: sources, versions, and the Pinocchio installation it links to (one per environment)."""
    text = "|".join((SOURCE.read_text(), CMAKE_LISTS.read_text(), pin.__version__, np.__version__, sys.version,
                     str(Path(pin.__file__).resolve()), str(sysconfig.get_config_var("EXT_SUFFIX"))))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@contextlib.contextmanager
def _lock(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` (POSIX); no-op where ``fcntl`` is missing."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    with open(path, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


class _BuildFailed(RuntimeError):
    """The kernel cannot be built here, and trying again will not help until something changes."""


def _compiler() -> str:
    return os.environ.get("CXX", "c++")


def _compiler_identity() -> dict[str, Any]:
    """The tools a build is tried with: ``$CXX``, where it resolves, that file's modification time, and
    the CMake and Ninja found (installing one of them since is a reason to try again)."""
    compiler = _compiler()
    found = shutil.which(compiler)
    try:
        stamp = os.stat(found).st_mtime_ns if found else None
    except OSError:
        stamp = None
    return {"compiler": compiler, "path": found, "mtime_ns": stamp,
            "cmake": _tool("cmake", "CMAKE_BIN_DIR", "cmake"), "ninja": _tool("ninja", "BIN_DIR", "ninja")}


def _remembered_failure(marker: Path) -> str | None:
    """The reason recorded in ``marker`` when it applies to the compiler of this process, else ``None``."""
    try:
        record = json.loads(marker.read_text())
    except (OSError, ValueError):
        return None  # no marker (or an unreadable one): try the build
    if not isinstance(record, dict) or record.get("identity") != _compiler_identity():
        return None  # another compiler, or one installed or updated since: try again
    return f"{record.get('reason')} (remembered from an earlier run; delete {marker} to retry)"


def _remember_failure(marker: Path, reason: str) -> None:
    """Record a failed build for later processes (best effort: an unwritable cache only costs a retry)."""
    from ..results import atomic_write_text

    with contextlib.suppress(OSError):
        atomic_write_text(marker, json.dumps({"reason": reason, "identity": _compiler_identity()}) + "\n")


def _tool(module: str, directory: str, program: str) -> str | None:
    """``program`` from the PyPI wheel ``module`` (a dependency) if installed, else from the ``PATH``."""
    try:
        wheel = __import__(module)
        found = Path(getattr(wheel, directory)) / program
        if found.is_file():
            return str(found)
    except (ImportError, AttributeError):
        pass
    return shutil.which(program)


def _generator() -> list[str]:
    """CMake's generator arguments: Ninja (the ``ninja`` wheel or the ``PATH``), else Make, else none found."""
    ninja = _tool("ninja", "BIN_DIR", "ninja")
    if ninja is not None:
        return ["-G", "Ninja", f"-DCMAKE_MAKE_PROGRAM={ninja}"]
    if shutil.which("make") is not None:
        return ["-G", "Unix Makefiles"]
    raise _BuildFailed(f"no build tool for CMake (ninja or make; `pip install ninja`); {INSTALL_HINT}")


def _compile(target: Path, log: Path) -> None:
    """Configure and build ``_kernel/`` with CMake into ``target`` (atomically); the output goes to ``log``.

    Raises:
        _BuildFailed: no compiler, no CMake, no CMake config of pin, or the build failed (a lasting condition).
        RuntimeError: a tool timed out or could not be started for a passing reason.
    """
    try:
        prefix = _prefix()
    except RuntimeError as error:
        raise _BuildFailed(str(error)) from None
    compiler = _compiler()
    if shutil.which(compiler) is None:
        raise _BuildFailed(f"no C++ compiler: {compiler!r} is not a program on the PATH; {INSTALL_HINT}")
    cmake = _tool("cmake", "CMAKE_BIN_DIR", "cmake")
    if cmake is None:
        raise _BuildFailed(f"no CMake (>= 3.22) to build it with; {INSTALL_HINT}")
    build = log.with_suffix("")  # build-KEY/, next to build-KEY.log
    shutil.rmtree(build, ignore_errors=True)
    sources = build / "src"  # exactly the files of the cache key
    sources.mkdir(parents=True)
    shutil.copyfile(SOURCE, sources / "kernel.cpp")
    shutil.copyfile(CMAKE_LISTS, sources / "CMakeLists.txt")
    commands = [[cmake, "-S", str(sources), "-B", str(build / "out"), *_generator(), "-DCMAKE_BUILD_TYPE=Release",
                 f"-DCMAKE_PREFIX_PATH={prefix}", f"-DCMAKE_CXX_COMPILER={compiler}",
                 f"-DPython_EXECUTABLE={sys.executable}"],
                [cmake, "--build", str(build / "out"), "--config", "Release"]]
    output = []
    for command in commands:
        try:
            done = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        except (OSError, subprocess.TimeoutExpired) as error:
            raise RuntimeError(f"{command[0]!r} could not run: {error}") from error
        output.append(" ".join(command) + "\n\n" + done.stdout + done.stderr)
        log.write_text("\n".join(output))
        if done.returncode != 0:
            raise _BuildFailed(f"compiling the kernel failed; the compiler's output is in {log}; {INSTALL_HINT}")
    built = [p for p in (build / "out").glob(f"{MODULE_NAME}*") if p.suffix in (".so", ".pyd", ".dylib")]
    if not built:
        raise _BuildFailed(f"building the kernel produced no module; the build log is in {log}")
    with tempfile.NamedTemporaryFile(dir=target.parent, suffix=".so", delete=False) as tmp:
        partial = Path(tmp.name)
    shutil.copyfile(built[0], partial)
    os.replace(partial, target)
    shutil.rmtree(build, ignore_errors=True)


def module_path() -> Path:
    """Where the compiled module of this environment is cached (it exists once built; see :func:`load_module`)."""
    return cache_dir() / f"{MODULE_NAME}-{_key()}{sysconfig.get_config_var('EXT_SUFFIX') or '.so'}"


def build_pending() -> bool:
    """``True`` when using the kernel will compile it first: not built in this environment yet, no earlier
    build failure remembered, and not switched off (``FFSR_PIN_KERNEL=off``)."""
    if mode() == "off" or _module is not None or _module_error is not None:
        return False
    target = module_path()
    return not target.is_file() and not (target.parent / f"build-{_key()}.failed").is_file()


def load_module() -> ModuleType | None:
    """The compiled extension module (compiled on first use), or ``None`` when it cannot be built."""
    global _module, _module_error
    if _module is not None or _module_error is not None:
        return _module
    key = _key()
    target = module_path()
    directory = target.parent
    marker = directory / f"build-{key}.failed"
    try:
        directory.mkdir(parents=True, exist_ok=True)
        if not target.is_file():
            with _lock(directory / f"{key}.lock"):
                if not target.is_file():  # another process may have built it while we waited
                    remembered = _remembered_failure(marker)  # or failed to, now or in an earlier run
                    if remembered is not None:
                        raise _BuildFailed(remembered)
                    _log.warning("ffsr_pin: compiling the kernel (once per environment, 1.5 minutes or more; "
                                 "cached in %s)", directory)
                    try:
                        _compile(target, directory / f"build-{key}.log")
                    except _BuildFailed as error:
                        _remember_failure(marker, str(error))
                        raise
        loader = importlib.machinery.ExtensionFileLoader(MODULE_NAME, str(target))
        spec = importlib.util.spec_from_file_location(MODULE_NAME, target, loader=loader)
        assert spec is not None
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
        # What only C++ sees raises the errors of the Python backend: a singular H, a disturbance's shape.
        module.set_errors(SingularInertiaError, ShapeError)
    except Exception as error:  # no compiler, no headers, a broken cache file: fall back
        _module_error = str(error)
        return None
    _module = module
    return module


class CompiledStepper:
    """A plant's step in one C++ call (:class:`ffsr_pin.dynamics.backend.Stepper`); ``step`` is the C++ method.

    ``wrenches`` (:class:`ffsr_pin.dynamics.wrenches.WrenchSet`): the C++ step transforms them into Pinocchio's
    ``fext`` at each stage's true configuration; their values come from ``WrenchSet.values`` (one
    callback per stage), or once when they are all constant.
    """

    def __init__(self, native: Any, wrenches: WrenchSet | None = None) -> None:
        self._native = native
        self.wrenches = wrenches
        if wrenches is not None:
            # the values once when constant (evaluated at binding), else per stage by the callback
            constant = np.array(wrenches.values(0.0, 1.0, np.zeros(0), np.zeros(0)) if wrenches.constant
                                else np.zeros((len(wrenches), 6)), dtype=float, order="C")
            native.set_wrenches(list(wrenches.frames), list(wrenches.world),
                                None if wrenches.constant else wrenches.values, constant)
        self.step = native.step  # no Python frame per step

    def set_coefficients(self, coefficients: StepCoefficients) -> None:
        self._native.set_coefficients(coefficients.tangent, coefficients.velocity, coefficients.offsets,
                                      coefficients.final)


class CompiledBackend:
    """:class:`ffsr_pin.dynamics.backend.DynamicsBackend` over a C++ copy of the ``pin.Model``; the methods are the
    C++ ones (no Python frame). One per robot; each plant gets its own :class:`CompiledStepper` over the
    same model."""

    name = "compiled"

    def __init__(self, module: ModuleType, model: pin.Model) -> None:
        self._module = module
        n = model.nv - 6

        # The checks of the Python backend, called by C++ only for what is not already a finite float64
        # (n,) array (that it reads as it is): they raise the library's errors or return such an array.
        def coordinates(q: Any) -> np.ndarray:
            return np.ascontiguousarray(configuration.coordinates(model, q))

        def rates(dq: Any) -> np.ndarray:
            return np.ascontiguousarray(as_vector(dq, n, "dq"))

        self._native = module.Backend(model, coordinates, rates)
        self.inertia = self._native.inertia
        self.inertia_and_coriolis = self._native.inertia_and_coriolis

    def centroidal(self, q_table: np.ndarray, v_table: np.ndarray) -> np.ndarray:
        # eigenpy returns a one-row matrix as a vector; the protocol's table is (N, 9)
        return np.reshape(self._native.centroidal(q_table, v_table), (len(q_table), 9))

    def inertia_and_coriolis_batch(self, q_table: np.ndarray, dq_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = dq_table.shape[1]
        M, C = self._module.batch_inertia_and_coriolis(self._native, q_table, dq_table)
        return np.reshape(M, (-1, n, n)), np.reshape(C, (-1, n, n))

    def stepper(self, load: Any, wrenches: WrenchSet | None = None) -> CompiledStepper:
        return CompiledStepper(self._module.Stepper(self._native, load), wrenches)


class CompiledBatchStepper:
    """``B`` plants stepped in one C++ call (the interface of
    :class:`ffsr_pin.dynamics.backend.PythonBatchStepper`); the
    joint load is one call per stage with ``(B, n)`` arrays (:func:`ffsr_pin.disturbances.stacked_load`)."""

    def __init__(self, native: Any) -> None:
        self._native = native

    def set_coefficients(self, coefficients: StepCoefficients) -> None:
        self._native.set_coefficients(coefficients.tangent, coefficients.velocity, coefficients.offsets,
                                      coefficients.final)

    def step(self, t: float, Q: np.ndarray, V: np.ndarray, TAU: np.ndarray, active: np.ndarray,
             bound: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """``(Q', V', healthy (B,), all healthy)`` (see :class:`ffsr_pin.dynamics.backend.PythonBatchStepper`)."""
        Q_new, V_new, healthy, all_healthy = self._native.step(t, Q, V, TAU, active, bound)
        # eigenpy returns a one-row matrix as a vector: the tables keep their (B, .) shape
        return np.reshape(Q_new, Q.shape), np.reshape(V_new, V.shape), healthy, all_healthy


def batch_stepper(backends: Sequence[DynamicsBackend], steppers: Callable[[], list[Stepper]],
                  batched_load: Any) -> CompiledBatchStepper | PythonBatchStepper:
    """The plant step of ``B`` runs: compiled when every run's backend is (one C++ loop over the runs, the load
    ``batched_load(t, q (B, n), dq (B, n)) -> (B, n)`` once per stage), else the runs' own Python steppers
    (``steppers()``) in turn."""
    if all(isinstance(b, CompiledBackend) for b in backends):
        first = backends[0]
        assert isinstance(first, CompiledBackend)
        natives = [b._native for b in backends if isinstance(b, CompiledBackend)]
        return CompiledBatchStepper(first._module.BatchStepper(natives, batched_load))
    return PythonBatchStepper(steppers())


def build(model: pin.Model) -> CompiledBackend | None:
    """The compiled backend for ``model`` (free-flyer root, zero gravity), or ``None`` to use pure Python."""
    if mode() == "off":
        return None
    if np.any(model.gravity.vector != 0.0):
        return None  # the plant step freezes the base in its stages, which needs zero gravity
    module = load_module()
    if module is None:
        _unavailable(str(_module_error))
        return None
    try:
        return CompiledBackend(module, model)
    except Exception as error:  # noqa: BLE001 - e.g. a pin.Model of another Pinocchio than the one built against
        _unavailable(f"it cannot take the model {model.name!r}: {error}")
        return None


def select(model: pin.Model, data: pin.Data | None = None) -> DynamicsBackend:
    """The dynamics backend of ``model``, chosen once: the compiled one when it can be built and used
    (``FFSR_PIN_KERNEL``, see :func:`build` for the fall-back and its warning), else
    :class:`~ffsr_pin.dynamics.backend.PythonBackend`."""
    compiled = build(model)
    return compiled if compiled is not None else PythonBackend(model, data)
