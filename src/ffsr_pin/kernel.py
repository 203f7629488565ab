r"""The compiled kernel: the reduction and the plant step in one C++ call each, over Pinocchio's C++.

For small robots the cost of the pure-Python paths (:mod:`ffsr_pin.reduction`,
:meth:`ffsr_pin.FreeFloatingPlant.step`) is the number of Python-level calls
(about 0.4 us per Pinocchio call, 0.3-1 us per small NumPy call), not the
arithmetic. ``_kernel/kernel.cpp`` runs the same sequence of Pinocchio
algorithms (``crba``, ``computeCoriolisMatrix``, ``aba``, ``integrate``) in
one call. It writes no dynamics of its own.

It is compiled on first use against the headers of the installed ``pin``
wheel (and Eigen from ``cmeel-eigen``), linked to that wheel's
``libpinocchio_default``, and cached in ``$FFSR_PIN_CACHE_DIR`` (default
``$XDG_CACHE_HOME/ffsr_pin`` or ``~/.cache/ffsr_pin``, or a per-user folder
in the temporary directory when the home is read-only) under a key of the
source, the Pinocchio, NumPy and Python versions and the Pinocchio
installation it links to. The first compile takes about
15 s; processes that start together (Dask workers) wait on a file lock for
one compile.

Each :class:`Kernel` rebuilds the Pinocchio model joint by joint in C++ and is
used only after ``aba`` and ``crba`` agree with the Python model on random
states (relative 1e-10). Whatever fails (no compiler, missing headers, a
joint type the kernel does not know, a disagreement) leaves the pure-Python
path in place, with one :class:`KernelUnavailableWarning` saying why.

A failed build is remembered in the cache (``build-KEY.failed``, holding the
reason and the compiler it was tried with), so that later processes fall
back at once instead of trying (and announcing) the compile again. A new
cache key (another pin, NumPy or Python version, a changed source) or another
compiler (``$CXX``, or a ``c++`` installed since) tries again; so does
deleting the file.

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
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from .exceptions import KernelError as KernelError  # re-exported: the kernel's place in the error tree
from .exceptions import KernelUnavailableError, KernelUnavailableWarning, ShapeError

SOURCE = Path(__file__).with_name("_kernel") / "kernel.cpp"
MODULE_NAME = "_ffsr_kernel"
_DEFINES = ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "BOOST_MPL_LIMIT_LIST_SIZE=30",
            "BOOST_MPL_LIMIT_VECTOR_SIZE=30", "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
            "BOOST_FUSION_INVOKE_MAX_ARITY=12")  # as libpinocchio_default was built (its CMake targets)
_FLAGS = ("-O2", "-std=c++17", "-shared", "-fPIC", "-fvisibility=hidden", "-w")
_CHECK_STATES = 3
_CHECK_TOLERANCE = 1e-10
#: What the one warning of a failed build says to do about it.
INSTALL_HINT = ("to get the fast path install a C++ compiler (e.g. `apt-get install g++`, or build-essential) "
                "or point $CXX to one")


Kernel = Any  # _ffsr_kernel.Kernel (compiled; no stubs)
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


def _include_dirs() -> tuple[list[str], Path]:
    """Include directories (Pinocchio, Boost, Eigen, NumPy, Python) and the library directory."""
    prefix = Path(pin.__file__).resolve().parents[4]  # <prefix>/lib/pythonX.Y/site-packages/pinocchio
    include = prefix / "include"
    if not (include / "pinocchio" / "config.hpp").is_file():
        raise RuntimeError(f"the Pinocchio headers are not in {include} (pin not installed from the wheel?)")
    eigen = [p for p in (include / "eigen3", Path(sys.prefix) / "include" / "eigen3", Path("/usr/include/eigen3"))
             if (p / "Eigen" / "Core").is_file()]
    if not eigen:
        raise RuntimeError("the Eigen headers are missing (pip install cmeel-eigen)")
    dirs = [str(include), str(eigen[0]), np.get_include(), sysconfig.get_paths()["include"]]
    return dirs, prefix / "lib"


def _key() -> str:
    """The cache key: source, versions, and the Pinocchio installation it links to (one per environment)."""
    text = "|".join((SOURCE.read_text(), pin.__version__, np.__version__, sys.version,
                     str(Path(pin.__file__).resolve()), str(sysconfig.get_config_var("EXT_SUFFIX")),
                     " ".join(_DEFINES), " ".join(_FLAGS)))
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
    """The compiler a build is tried with: ``$CXX``, where it resolves, and that file's modification time."""
    compiler = _compiler()
    found = shutil.which(compiler)
    try:
        stamp = os.stat(found).st_mtime_ns if found else None
    except OSError:
        stamp = None
    return {"compiler": compiler, "path": found, "mtime_ns": stamp}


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
    from .results import atomic_write_text

    with contextlib.suppress(OSError):
        atomic_write_text(marker, json.dumps({"reason": reason, "identity": _compiler_identity()}) + "\n")


def _compile(target: Path, log: Path) -> None:
    """Compile ``kernel.cpp`` into ``target`` (atomically: temp file + rename); the output goes to ``log``.

    Raises:
        _BuildFailed: no compiler, missing headers, or the compiler failed (a lasting condition).
        RuntimeError: the compiler timed out or could not be started for a passing reason.
    """
    try:
        includes, libdir = _include_dirs()
    except RuntimeError as error:
        raise _BuildFailed(str(error)) from None
    compiler = _compiler()
    with tempfile.NamedTemporaryFile(dir=target.parent, suffix=".so", delete=False) as tmp:
        partial = Path(tmp.name)
    command = [compiler, *_FLAGS, *(f"-D{d}" for d in _DEFINES), *(f"-I{d}" for d in includes), str(SOURCE),
               "-o", str(partial), f"-L{libdir}", "-lpinocchio_default", f"-Wl,-rpath,{libdir}"]
    if sys.platform == "darwin":  # Python's symbols resolve at load time, as for any extension module
        command += ["-undefined", "dynamic_lookup"]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=900)
    except (FileNotFoundError, PermissionError) as error:  # no such compiler, or not executable
        partial.unlink(missing_ok=True)
        raise _BuildFailed(f"no C++ compiler: {compiler!r} could not run ({error}); {INSTALL_HINT}") from None
    except (OSError, subprocess.TimeoutExpired) as error:
        partial.unlink(missing_ok=True)
        raise RuntimeError(f"the C++ compiler {compiler!r} could not run: {error}") from error
    log.write_text(" ".join(command) + "\n\n" + done.stdout + done.stderr)
    if done.returncode != 0:
        partial.unlink(missing_ok=True)
        raise _BuildFailed(f"compiling the kernel failed; the compiler's output is in {log}; {INSTALL_HINT}")
    os.replace(partial, target)


def load_module() -> ModuleType | None:
    """The compiled extension module (compiled on first use), or ``None`` when it cannot be built."""
    global _module, _module_error
    if _module is not None or _module_error is not None:
        return _module
    key = _key()
    directory = cache_dir()
    target = directory / f"{MODULE_NAME}-{key}{sysconfig.get_config_var('EXT_SUFFIX') or '.so'}"
    marker = directory / f"build-{key}.failed"
    try:
        directory.mkdir(parents=True, exist_ok=True)
        if not target.is_file():
            with _lock(directory / f"{key}.lock"):
                if not target.is_file():  # another process may have built it while we waited
                    remembered = _remembered_failure(marker)  # or failed to, now or in an earlier run
                    if remembered is not None:
                        raise _BuildFailed(remembered)
                    _log.warning("ffsr_pin: compiling the kernel (once, about 15 s; cached in %s)", directory)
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
        module.set_shape_error(ShapeError)  # a disturbance of the wrong shape raises the project's error
    except Exception as error:  # no compiler, no headers, a broken cache file: fall back
        _module_error = str(error)
        return None
    _module = module
    return module


def describe(model: pin.Model) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The model as the kernel's constructor takes it.

    Returns ``(kinds, parents (nj,), placements (nj, 4, 4), dynamic parameters (nj, 10), axes (nj, 3),
    armature (nv,))`` for joints ``1..njoints-1``; a joint's inertia is that of its whole body (fixed
    links merged), as Pinocchio stores it.
    """
    joints = range(1, model.njoints)
    kinds = [model.joints[j].shortname() for j in joints]
    axes = np.zeros((len(kinds), 3))
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    for row, j in enumerate(joints):  # an unaligned joint's axis is its motion subspace (not bound for all)
        if "Unaligned" in kinds[row]:
            S = np.asarray(data.joints[j].S).reshape(6)
            axes[row] = S[:3] if kinds[row].startswith("JointModelPrismatic") else S[3:]
    return (kinds, np.array([model.parents[j] for j in joints], dtype=np.int64),
            np.array([model.jointPlacements[j].homogeneous for j in joints]),
            np.array([model.inertias[j].toDynamicParameters() for j in joints]), axes,
            np.array(model.armature, dtype=float))


def _agrees(kernel: Kernel, model: pin.Model) -> bool:
    """``aba`` and ``crba`` of the kernel's model against the Python model, on seeded random states."""
    data = model.createData()
    rng = np.random.default_rng(20261213)
    for _ in range(_CHECK_STATES):
        q = pin.integrate(model, pin.neutral(model), rng.standard_normal(model.nv))
        v, u = rng.standard_normal(model.nv), rng.standard_normal(model.nv)
        for ours, reference in ((kernel.aba(q, v, u), pin.aba(model, data, q, v, u)),
                                (kernel.crba(q), pin.crba(model, data, q))):
            if not np.all(np.abs(ours - reference) <= _CHECK_TOLERANCE * (1.0 + np.abs(reference).max())):
                return False
    return True


def build(model: pin.Model) -> Kernel | None:
    """A :class:`Kernel` for ``model`` (free-flyer root, zero gravity), or ``None`` to use pure Python."""
    if mode() == "off":
        return None
    if np.any(model.gravity.vector != 0.0):
        return None  # the plant step freezes the base in its stages, which needs zero gravity
    module = load_module()
    if module is None:
        _unavailable(str(_module_error))
        return None
    try:
        kernel = module.Kernel(*describe(model))
    except module.KernelError as error:  # a joint type it does not know
        _unavailable(str(error))
        return None
    if not _agrees(kernel, model):
        _unavailable(f"its model of {model.name!r} disagrees with Pinocchio's (unsupported feature?)")
        return None
    return kernel

