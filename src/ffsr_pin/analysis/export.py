r"""A saved result in the formats of other tools: MATLAB ``.mat`` (SPART, SpaceDyn users) and CSV.

:func:`export_result` writes a :class:`~ffsr_pin.results.SimulationResult` (or the ``.npz`` it was saved as)

* as ``.mat`` (:func:`scipy.io.savemat`): every array under its result name (``t``, ``q``, ``tau``, ...), time
  along the first axis (``q`` is ``N x n`` in MATLAB too), plus ``units`` (a struct: array name -> unit text),
  ``meta`` and ``events`` (JSON text, ``jsondecode`` in MATLAB);
* as CSV: one row per sample, one column per scalar entry of every time series (``q_1``, ``q_2``, ...,
  ``ee_rotation_1_2`` row-major), the header naming each column's unit (``q_1 [rad]``); arrays that are not
  time series (none in the library's runs) are left out and named in the returned notes.

Units follow :data:`ARRAY_UNITS`; joint quantities assume revolute joints (a prismatic joint's ``q`` is in m,
its ``tau`` in N). Both files are written atomically (:func:`ffsr_pin.results.atomic_write_bytes`).
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import UsageError
from ..results import SimulationResult, atomic_write_bytes, json_default

__all__ = ["ARRAY_UNITS", "FORMATS", "export_result", "unit_of"]

#: The formats of :func:`export_result`.
FORMATS = ("mat", "csv")

#: Unit of each array a run records (joint quantities for revolute joints). ``momentum`` is ``[p; L]``:
#: N s for the first three entries, N m s for the last three.
ARRAY_UNITS: dict[str, str] = {
    "t": "s",
    "q": "rad", "q_ref": "rad", "dq": "rad/s", "dq_ref": "rad/s", "ddq_ref": "rad/s^2",
    "tau": "N m", "f": "N m", "f_hat": "N m", "f_nominal": "N m", "disturbance": "N m",
    "base_position": "m", "base_quaternion": "-", "center_of_mass": "m",
    "momentum": "N s (p), N m s (L)",
    "lambda_hat": "-", "omega": "-", "weight_norm": "-",
    "ee_position": "m", "ee_position_ref": "m", "ee_rotation": "-", "ee_rotation_ref": "-",
}


def unit_of(name: str, column: int | None = None) -> str:
    """The unit of array ``name`` (of its entry ``column`` for ``momentum``); ``"?"`` when not recorded."""
    if name == "momentum" and column is not None:
        return "N s" if column < 3 else "N m s"
    return ARRAY_UNITS.get(name, "?")


def _time_series(result: SimulationResult) -> tuple[dict[str, np.ndarray], list[str]]:
    samples = len(result)
    series, other = {}, []
    for name, array in result.arrays.items():
        array = np.asarray(array)
        if array.ndim >= 1 and array.shape[0] == samples and array.dtype.kind in "biuf":
            series[name] = array
        else:
            other.append(name)
    return series, other


def _csv_bytes(result: SimulationResult) -> tuple[bytes, list[str]]:
    series, other = _time_series(result)
    header: list[str] = []
    columns: list[np.ndarray] = []
    for name, array in series.items():
        flat = array.reshape(array.shape[0], -1)
        if array.ndim == 1:
            header.append(f"{name} [{unit_of(name)}]")
        else:
            for k in range(flat.shape[1]):
                index = "_".join(str(i + 1) for i in np.unravel_index(k, array.shape[1:]))
                header.append(f"{name}_{index} [{unit_of(name, k)}]")
        columns.append(flat.astype(float))
    table = np.hstack(columns) if columns else np.empty((0, 0))
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(header)
    for row in table:
        writer.writerow([repr(float(v)) for v in row])  # repr: the shortest text that reads back the same float
    notes = [f"not in the CSV (not time series): {', '.join(other)}"] if other else []
    return text.getvalue().encode("utf-8"), notes


def _mat_writer(result: SimulationResult) -> tuple[Any, list[str]]:
    from scipy.io import savemat

    payload: dict[str, Any] = {name: np.asarray(array) for name, array in result.arrays.items()}
    reserved = [name for name in ("units", "meta", "events") if name in payload]
    if reserved:
        raise UsageError(f"cannot export to .mat: the result has arrays named {', '.join(reserved)}, "
                         "the names of the file's own entries")
    payload["units"] = {name: unit_of(name) for name in result.arrays}
    payload["meta"] = json.dumps(result.meta, default=json_default)
    payload["events"] = json.dumps(result.events, default=json_default)

    def write(handle: Any) -> None:
        savemat(handle, payload, do_compression=True, oned_as="column")

    return write, []


def export_result(result: SimulationResult | str | os.PathLike[str], fmt: str,
                  out: str | os.PathLike[str] | None = None) -> tuple[Path, list[str]]:
    """Write ``result`` as ``fmt`` (``"mat"`` or ``"csv"``) to ``out`` (default: the ``.npz``'s path with the
    format's suffix); return the path written and notes on what was left out.

    Raises:
        UsageError: an unknown format, or no ``out`` for a result that is not a file.
        ResultFileError: an unreadable ``.npz``.
    """
    if fmt not in FORMATS:
        raise UsageError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    source: Path | None = None
    if not isinstance(result, SimulationResult):
        source = Path(result)
        result = SimulationResult.load(source)
    if out is None:
        if source is None:
            raise UsageError("give the output file (out=...) for a result that was not loaded from a file")
        out = source.with_suffix(f".{fmt}")
    if fmt == "csv":
        data, notes = _csv_bytes(result)
        return atomic_write_bytes(out, lambda handle: handle.write(data), suffix=".csv"), notes
    write, notes = _mat_writer(result)
    return atomic_write_bytes(out, write, suffix=".mat"), notes
