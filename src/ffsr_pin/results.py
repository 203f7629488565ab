"""Simulation results: named time series, diagnostics, atomic ``.npz`` save and load.

A :class:`SimulationResult` holds arrays sampled once per control period:
``t (N,)``; ``q, dq, q_ref, dq_ref, ddq_ref, tau (N, n)`` (``q`` holds joint
coordinates: continuous joints as angles); ``base_position (N, 3)`` [m];
``base_quaternion (N, 4)`` ``[x, y, z, w]``; ``momentum (N, 6)`` world-frame ``[p; L]`` about the world
origin; ``center_of_mass (N, 3)``; plus every internal the controller exposes
(e.g. ``f_hat``, ``lambda_hat``, ``omega``) and, when recorded, the true
``f``. Arrays are reachable as attributes (``result.q``) and by key
(``result["q"]``). ``tau[k]`` is the torque held over ``[t[k], t[k+1])``.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import FfsrPinError

_META_KEY = "__meta__"


def atomic_write_bytes(path: str | os.PathLike[str], write: Any, *, suffix: str = "") -> Path:
    """Write a file atomically: ``write(handle)`` into a temporary file, then rename over ``path``."""
    target = Path(path)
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
    """

    def __init__(self, arrays: dict[str, np.ndarray], meta: dict[str, Any] | None = None) -> None:
        self.arrays = dict(arrays)
        self.meta = dict(meta or {})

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
        return SimulationResult({k: v[:count] for k, v in self.arrays.items()}, dict(self.meta))

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write every array and the diagnostics to one ``.npz``, atomically (temp file + rename)."""
        payload = dict(self.arrays)
        payload[_META_KEY] = np.array(json.dumps(self.meta, default=json_default))
        return atomic_write_bytes(path, lambda handle: np.savez_compressed(handle, **payload),  # type: ignore[arg-type]
                                  suffix=".npz")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SimulationResult:
        """Read a result written by :meth:`save`.

        Raises:
            FfsrPinError: missing or unreadable file, or not a result.
        """
        try:
            with np.load(path, allow_pickle=False) as archive:
                arrays = {k: archive[k] for k in archive.files}
        except (OSError, ValueError) as error:
            raise FfsrPinError(f"{os.fspath(path)}: cannot read a simulation result ({error})") from None
        meta = json.loads(str(arrays.pop(_META_KEY))) if _META_KEY in arrays else {}
        if "t" not in arrays:
            raise FfsrPinError(f"{os.fspath(path)}: not a simulation result (no 't' array)")
        return cls(arrays, meta)

    def to_html(self, path: str | os.PathLike[str], robot: Any = None, **options: Any) -> Path:
        """Write a self-contained HTML playback (see :mod:`ffsr_pin.viz`)."""
        from . import viz

        return viz.export_html(self, path, robot=robot, **options)

    def __repr__(self) -> str:
        span = f"t in [0, {self.arrays['t'][-1]:.4g}] s" if len(self) else "empty"
        return f"SimulationResult({len(self)} samples, {span}, arrays={sorted(self.arrays)})"


def load(path: str | os.PathLike[str]) -> SimulationResult:
    """Read a :class:`SimulationResult` from ``path`` (``.npz``)."""
    return SimulationResult.load(path)


def json_default(value: Any) -> Any:
    """``json.dumps(..., default=json_default)``: NumPy arrays and scalars as plain lists and numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot serialize {type(value).__name__}")
