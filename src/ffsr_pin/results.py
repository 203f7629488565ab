"""Simulation results: named time series, diagnostics, atomic ``.npz`` save and load.

A :class:`SimulationResult` holds arrays sampled once per control period:
``t (N,)``; ``q, dq, q_ref, dq_ref, ddq_ref, tau (N, n)`` (``q`` holds joint
coordinates: continuous joints as angles); ``base_position (N, 3)`` [m];
``base_quaternion (N, 4)`` ``[x, y, z, w]``; ``momentum (N, 6)`` world-frame ``[p; L]`` about the world
origin; ``center_of_mass (N, 3)``; plus every internal the controller exposes
(e.g. ``f_hat``, ``lambda_hat``, ``omega``) and, when recorded, the true
``f``. Arrays are reachable as attributes (``result.q``) and by key
(``result["q"]``). ``tau[k]`` is the torque held over ``[t[k], t[k+1])``.

A saved ``.npz`` is portable: besides the arrays and ``meta`` it embeds
``robot_description``, the description of the robot that was simulated
(:func:`ffsr_pin.model.description.describe_robot`: the URDF's text and the folders
its meshes were found in, or the example-robot-data name with the base and
mount options), so that :func:`ffsr_pin.viz.robot_for_result` (and
``ffsr-pin view``) rebuilds it after the URDF moved or on another machine.
Files written before this lack it; their robot is rebuilt from
``meta["robot_source"]`` as before.

A run with events (:mod:`ffsr_pin.sim.events`) also carries ``events``: one record per event, in the
order they fired, ``{"time": t [s], "kind": "payload" | "capture" | "release" | "switch",
"details": {...}}`` (JSON-serializable; saved in the ``.npz``). Files without events load with
``events == []``.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import FfsrPinError, FileAccessError, ResultFileError

_META_KEY = "__meta__"
_ROBOT_KEY = "__robot__"
_EVENTS_KEY = "__events__"


#: What reading a damaged or foreign file raises besides the operating system's ``OSError``: a truncated or
#: corrupted archive (``zipfile.BadZipFile``, ``zlib.error``, ``EOFError``), bad JSON, text or Parquet
#: (``ValueError``: ``json.JSONDecodeError``, ``UnicodeDecodeError``, pyarrow's ``ArrowInvalid``).
FILE_FORMAT_ERRORS: tuple[type[Exception], ...] = (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error)


@contextmanager
def reading(path: str | os.PathLike[str], what: str, error: type[FfsrPinError] = ResultFileError, *,
            hint: str = "") -> Iterator[None]:
    """Turn the operating system's and the file formats' errors raised inside into ``error`` naming the file.

    ``with reading(path, "a simulation result"): ...`` raises ``error("PATH: cannot read a simulation result
    (PROBLEM)[; HINT]")`` for any of :data:`FILE_FORMAT_ERRORS` (an error of ffsr-pin's own passes unchanged).
    """
    try:
        yield
    except FfsrPinError:
        raise
    except FILE_FORMAT_ERRORS as problem:
        detail = " ".join(str(problem).split()) or type(problem).__name__
        if isinstance(problem, OSError):
            detail = FileAccessError.from_os_error(problem, path).reason
        raise error(f"{os.fspath(path)}: cannot read {what} ({detail})" + (f"; {hint}" if hint else "")) from None


def atomic_write_bytes(path: str | os.PathLike[str], write: Any, *, suffix: str = "") -> Path:
    """Write a file atomically: ``write(handle)`` into a temporary file, then rename over ``path``.

    Raises:
        FileAccessError: the folder cannot be made or written, or ``path`` is a folder (named: ``path``,
            never the temporary file); ``path`` is left as it was.
    """
    target = Path(path)
    try:
        return _atomic_write(target, write, suffix)
    except FfsrPinError:
        raise
    except OSError as error:
        # the folder when it could not be made, else the file (a refusal on the temporary file is the file's)
        named = error.filename if isinstance(error, (FileExistsError, NotADirectoryError)) else target
        raise FileAccessError.from_os_error(error, named or target) from None


def _atomic_write(target: Path, write: Any, suffix: str) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix + ".tmp", dir=target.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write text (UTF-8) atomically."""
    return atomic_write_bytes(path, lambda handle: handle.write(text.encode("utf-8")))


class SimulationResult:
    """Time series of one closed-loop run plus its diagnostics.

    Attributes:
        arrays: ``name -> ndarray`` with a leading time axis of length ``N``.
        meta: diagnostics and settings (JSON-serializable): ``momentum_drift``
            (max relative change of the momentum), ``wall_time`` [s],
            ``steps``, ``dt``, ``integrator``, ``controller``, ``robot``...
        robot_description: what the simulated robot can be rebuilt from
            (JSON-serializable, set by :func:`~ffsr_pin.simulate`; see
            :mod:`ffsr_pin.model.description`), or ``None`` (a robot built in Python,
            or a file written before it was embedded).
        events: the events of the run, in the order they fired: ``{"time", "kind", "details"}``
            dictionaries (see the module docstring); ``[]`` for a run without events.
    """

    robot_description: dict[str, Any] | None = None  # class default: results pickled before it existed
    events: list[dict[str, Any]] = []  # class default: results pickled before events existed (never mutated)

    def __init__(self, arrays: dict[str, np.ndarray], meta: dict[str, Any] | None = None, *,
                 robot_description: dict[str, Any] | None = None,
                 events: list[dict[str, Any]] | None = None) -> None:
        self.arrays = dict(arrays)
        self.meta = dict(meta or {})
        self.robot_description = robot_description
        self.events = list(events or [])

    def event_times(self, kind: str | None = None) -> list[float]:
        """Times [s] of the events (of ``kind`` only, when given), in the order they fired."""
        return [float(e["time"]) for e in self.events if kind is None or e["kind"] == kind]

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(f"result has no array {name!r}; arrays: {', '.join(sorted(arrays))}")

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def __contains__(self, name: object) -> bool:
        return name in self.arrays

    def __iter__(self) -> Iterator[str]:
        return iter(self.arrays)

    def __len__(self) -> int:
        return len(self.arrays["t"]) if "t" in self.arrays else 0

    @property
    def n(self) -> int:
        """Number of joints (columns of ``tau``)."""
        return int(self.arrays["tau"].shape[1])

    def window(self, t_start: float, t_end: float = np.inf) -> np.ndarray:
        """Boolean mask ``(N,)`` of samples with ``t_start <= t <= t_end``."""
        t = self.arrays["t"]
        return (t >= t_start - 1e-12) & (t <= t_end + 1e-12)

    def truncated(self, count: int) -> SimulationResult:
        """The first ``count`` samples (used for partial results)."""
        last = float(self.arrays["t"][count - 1]) if count > 0 and "t" in self.arrays else -np.inf
        return SimulationResult({k: v[:count] for k, v in self.arrays.items()}, dict(self.meta),
                                robot_description=self.robot_description,
                                events=[e for e in self.events if e["time"] <= last])

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write every array, the diagnostics and the robot's description to one ``.npz``, atomically.

        The file is written to a temporary file in the same folder, then renamed over ``path``.
        """
        payload = dict(self.arrays)
        payload[_META_KEY] = np.array(json.dumps(self.meta, default=json_default))
        if self.robot_description is not None:
            payload[_ROBOT_KEY] = np.array(json.dumps(self.robot_description))
        if self.events:
            payload[_EVENTS_KEY] = np.array(json.dumps(self.events, default=json_default))
        return atomic_write_bytes(path, lambda handle: np.savez_compressed(handle, **payload),  # type: ignore[arg-type]
                                  suffix=".npz")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SimulationResult:
        """Read a result written by :meth:`save` (also files without an embedded robot description).

        Raises:
            ResultFileError: missing or unreadable file, or not a result.
        """
        with reading(path, "a simulation result"):  # a truncated, empty or corrupted file: named, one line
            with np.load(path, allow_pickle=False) as archive:
                arrays = {k: archive[k] for k in archive.files}
            meta = json.loads(str(arrays.pop(_META_KEY))) if _META_KEY in arrays else {}
            description = json.loads(str(arrays.pop(_ROBOT_KEY))) if _ROBOT_KEY in arrays else None
            events = json.loads(str(arrays.pop(_EVENTS_KEY))) if _EVENTS_KEY in arrays else []
        if "t" not in arrays:
            raise ResultFileError(f"{os.fspath(path)}: not a simulation result (no 't' array)")
        return cls(arrays, meta, robot_description=description, events=events)

    def __repr__(self) -> str:
        span = f"t in [0, {self.arrays['t'][-1]:.4g}] s" if len(self) else "empty"
        return f"SimulationResult({len(self)} samples, {span}, arrays={sorted(self.arrays)})"


def json_default(value: Any) -> Any:
    """``json.dumps(..., default=json_default)``: NumPy arrays and scalars as plain lists and numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot serialize {type(value).__name__}")
