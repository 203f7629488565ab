r"""Building the compiled kernel: finding the tools, compiling ``_kernel/`` with CMake, the cache.

``_kernel/kernel.cpp`` and the headers beside it (the compiled backend's C++, one translation
unit; :mod:`ffsr_pin.dynamics.compiled` is its Python adapter) is a Boost.Python extension, as the
extensions of the stack-of-tasks ecosystem are: it takes the ``pin.Model`` object itself and NumPy
arrays through eigenpy. It is built on first use with CMake from the package configs that the installed wheels ship
(``find_package(pinocchio)``, ``find_package(eigenpy)`` under ``site-packages/cmeel.prefix``),
against exactly the installed ``pin``; see ``docs/performance.md`` for why on first use rather
than at install time. The build goes to :func:`cache_dir` (``$FFSR_PIN_CACHE_DIR``, default
``$XDG_CACHE_HOME/ffsr_pin`` or ``~/.cache/ffsr_pin``, or a per-user folder in the temporary
directory when the home is read-only) under a key of the sources, the Pinocchio, NumPy and Python
versions and the Pinocchio installation; it takes about 1.5 minutes on a quiet two-core machine
(longer under load), once per environment. Processes that start together (Dask workers) wait on a
file lock for one build.

Whatever fails (no compiler, no CMake, missing headers) is a reason, returned by
:func:`load_module` as :class:`~ffsr_pin.exceptions.KernelUnavailableError`; what to do with
it (fall back with one warning, or refuse) is the backend registry's choice
(:mod:`ffsr_pin.dynamics.registry`). A failed build is remembered in the cache
(``build-KEY.failed``, holding the reason and the compiler it was tried with), so that later
processes give up at once instead of trying (and announcing) the build again. A new cache key
(another pin, NumPy or Python version, a changed source) or another compiler (``$CXX``, or a
``c++`` installed since) tries again; so does deleting the file.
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
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import KernelUnavailableError, ShapeError, SingularInertiaError

SOURCE = Path(__file__).with_name("_kernel") / "kernel.cpp"
CMAKE_LISTS = SOURCE.with_name("CMakeLists.txt")
#: The headers ``kernel.cpp`` includes (one concept each, one translation unit): beside it, in the cache key.
HEADERS = tuple(sorted(SOURCE.parent.glob("*.hpp")))
MODULE_NAME = "_ffsr_kernel"
#: What the one warning of a failed build says to do about it.
INSTALL_HINT = ("to get the fast path install a C++ compiler (e.g. `apt-get install g++`, or build-essential) "
                "or point $CXX to one, and CMake >= 3.22 (`pip install cmake`)")


_log = logging.getLogger(__name__)
_module: ModuleType | None = None
_module_error: str | None = None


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



def _prefix() -> Path:
    """The installation prefix of the ``pin`` wheel (``site-packages/cmeel.prefix``): CMake configs, headers."""
    prefix = Path(pin.__file__).resolve().parents[4]  # <prefix>/lib/pythonX.Y/site-packages/pinocchio
    if not (prefix / "lib" / "cmake" / "pinocchio").is_dir():
        raise RuntimeError(f"Pinocchio's CMake config is not in {prefix} (pin not installed from the wheel?)")
    return prefix


def _key() -> str:
    """The cache key: sources, versions, and the Pinocchio installation it links to (one per environment)."""
    sources = [SOURCE.read_text(), CMAKE_LISTS.read_text(), *(f"{h.name}\n{h.read_text()}" for h in HEADERS)]
    text = "|".join((*sources, pin.__version__, np.__version__, sys.version,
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
    for header in HEADERS:
        shutil.copyfile(header, sources / header.name)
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
    """``True`` when loading the module will compile it first: not built in this environment yet and no
    earlier build failure remembered (whether it is used at all is ``FFSR_PIN_KERNEL``'s, in the registry)."""
    if _module is not None or _module_error is not None:
        return False
    target = module_path()
    return not target.is_file() and not (target.parent / f"build-{_key()}.failed").is_file()


def load_module() -> ModuleType:
    """The compiled extension module, compiled on first use (once per process and cache key).

    Raises:
        KernelUnavailableError: it cannot be built or loaded here; the message says why and what to install.
            The reason is kept: later calls in this process raise it again at once.
    """
    global _module, _module_error
    if _module is not None:
        return _module
    if _module_error is not None:
        raise KernelUnavailableError(_module_error)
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
    except Exception as error:  # no compiler, no headers, a broken cache file: a reason, kept
        _module_error = str(error)
        raise KernelUnavailableError(_module_error) from None
    _module = module
    return module
