"""The Parquet store of a campaign: its manifest, one part file per finished batch, and resume.

Layout::

    STORE/campaign.json            manifest: scenario, seed, uncertainty, options, columns, and ``runs``:
                                   the description of what every run computes with (resume checks it)
    STORE/runs/part-*.parquet      one part per finished batch, written atomically
    STORE/series/<controller>/sample-NNNNNN.npz   (optional) full time series
"""

from __future__ import annotations

import io
import json
import os
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..exceptions import CampaignStoreError, ConfigurationError
from ..results import atomic_write_bytes, atomic_write_text, reading
from ..scenario.perturbation import Uncertainty, draw_sample
from ..scenario.presets import Scenario
from .options import PER_JOINT_METRICS, SCALAR_METRICS, RunOptions
from .scenario import describe_runs

if TYPE_CHECKING:
    import pyarrow as pa

#: Store format version (the manifest's ``format``). 2: the manifest describes every run (``runs``).
STORE_FORMAT = 2
INSTALL_HINT = 'campaigns need Dask and pyarrow: pip install "ffsr-pin[campaign]"'


def require_pyarrow() -> Any:
    """The ``pyarrow`` module (with its Parquet part), or an ``ImportError`` naming the campaign extra."""
    try:
        import pyarrow as pa
        import pyarrow.parquet  # noqa: F401
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error
    return pa


def store_schema(scenario: Scenario, uncertainty: Uncertainty) -> pa.Schema:
    """The Parquet schema of a campaign's rows (fixed by the robot's links and joints)."""
    pa = require_pyarrow()
    params = draw_sample(scenario.robot, uncertainty, 0, 0).parameters()
    fields = [pa.field("sample", pa.int64(), nullable=False), pa.field("controller", pa.string(), nullable=False),
              pa.field("seed", pa.int64(), nullable=False), pa.field("status", pa.string(), nullable=False),
              pa.field("reason", pa.string()), pa.field("success", pa.bool_(), nullable=False),
              pa.field("diverged_time", pa.float64())]
    fields += [pa.field(k, pa.int64() if isinstance(v, int) else pa.float64()) for k, v in params.items()]
    fields += [pa.field(f"{m}_{j + 1}", pa.float64()) for m in PER_JOINT_METRICS for j in range(scenario.robot.n)]
    fields += [pa.field(m, pa.float64()) for m in SCALAR_METRICS]
    fields += [pa.field("wall_time", pa.float64()), pa.field("cpu_time", pa.float64()), pa.field("worker", pa.string())]
    # how the run was stepped (campaign.run_batch): runs advanced together (1: alone, 0: not simulated), and why alone
    fields += [pa.field("stepped", pa.int64()), pa.field("alone_reason", pa.string())]
    return pa.schema(fields)


def _runs_dir(store: Path) -> Path:
    return store / "runs"


def part_files(store: str | os.PathLike[str]) -> list[Path]:
    """The finished part files of a store, sorted by name."""
    return sorted(_runs_dir(Path(store)).glob("part-*.parquet"))


def read_manifest(store: str | os.PathLike[str]) -> dict[str, Any]:
    """The manifest (``campaign.json``) of a store.

    Raises:
        CampaignStoreError: no manifest there, or a damaged one (truncated, not JSON): named.
    """
    path = Path(store) / "campaign.json"
    if not path.is_file():
        raise CampaignStoreError(f"{os.fspath(store)}: not a campaign store (no campaign.json)")
    with reading(path, "the campaign manifest", CampaignStoreError):
        manifest = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(manifest, dict):
        raise CampaignStoreError(f"{path}: cannot read the campaign manifest (not a JSON object)")
    missing = [key for key, kind in _MANIFEST_KEYS.items() if not isinstance(manifest.get(key), kind)]
    if missing:
        raise CampaignStoreError(f"{path}: cannot read the campaign manifest (no valid {', '.join(missing)})")
    return manifest


#: What every manifest holds (format 1 and later), with its JSON type; a damaged one is named.
_MANIFEST_KEYS: dict[str, type | tuple[type, ...]] = {
    "format": int, "samples": int, "n": int, "controllers": list, "columns": list, "success_bound": (int, float)}


def _read_part(path: Path, columns: Sequence[str] | None = None) -> pa.Table:
    """One part file; a damaged one is named (its runs run again once it is moved away)."""
    import pyarrow.parquet as pq

    with reading(path, "a part file of the store", CampaignStoreError,
                 hint="move it away, and its runs run again with --resume"):
        return pq.read_table(path, columns=None if columns is None else list(columns))


def load_store(store: str | os.PathLike[str], columns: Sequence[str] | None = None) -> pa.Table:
    """Every row of a store as one ``pyarrow.Table``, sorted by ``(sample, controller)``.

    Args:
        store: the campaign directory.
        columns: read only these columns (``None``: all).

    Raises:
        CampaignStoreError: no store there, or a damaged manifest or part file (named).
    """
    pa = require_pyarrow()
    manifest = read_manifest(store)
    files = part_files(store)
    if not files:
        return pa.schema(_schema_from_manifest(manifest)).empty_table()
    cols = None if columns is None else list(dict.fromkeys(["sample", "controller", *columns]))
    # parts written by an earlier version may lack later columns (stepped, alone_reason): null there
    table = pa.concat_tables([_read_part(f, cols) for f in files], promote_options="default")
    return table.sort_by([("sample", "ascending"), ("controller", "ascending")])


def _schema_from_manifest(manifest: dict[str, Any]) -> list[Any]:
    pa = require_pyarrow()
    return [pa.field(name, pa.type_for_alias(kind)) for name, kind in manifest["columns"]]


def finished_pairs(store: Path) -> set[tuple[int, str]]:
    """The ``(sample, controller)`` pairs the part files of ``store`` hold (a resume runs the others)."""
    done: set[tuple[int, str]] = set()
    for f in part_files(store):
        table = _read_part(f, ["sample", "controller"])
        done.update(zip(table.column("sample").to_pylist(), table.column("controller").to_pylist(), strict=True))
    return done


def write_part(store: Path, rows: list[dict[str, Any]], schema: pa.Schema) -> Path:
    """Write ``rows`` (one batch) as one new Parquet part file of ``store``, atomically; a row's ``_series`` (its
    time series) goes to ``series/<controller>/sample-NNNNNN.npz``. Returns the part's path."""
    pa = require_pyarrow()
    import pyarrow.parquet as pq

    for row in rows:
        series = row.pop("_series", None)
        if series is not None:
            series.save(store / "series" / row["controller"] / f"sample-{row['sample']:06d}.npz")
    table = pa.Table.from_pylist(rows, schema=schema)
    first = min(row["sample"] for row in rows)
    path = _runs_dir(store) / f"part-{first:06d}-{uuid.uuid4().hex[:12]}.parquet"

    def write(handle: Any) -> None:
        buffer = io.BytesIO()
        pq.write_table(table, buffer)
        handle.write(buffer.getvalue())

    return atomic_write_bytes(path, write)


def make_manifest(scenario: Scenario, uncertainty: Uncertainty, seed: int, samples: int, controllers: Sequence[str],
                  options: RunOptions, schema: pa.Schema) -> dict[str, Any]:
    """The campaign's ``campaign.json``: what its runs are (a resume must match it, :func:`open_store`)."""
    tracking, learning = options.windows(scenario.t_final)
    return {
        "format": STORE_FORMAT,
        "scenario": scenario.name, "t_final": scenario.t_final, "dt": scenario.dt,
        "robot": scenario.robot.name, "nominal": scenario.nominal.name,
        "n": scenario.robot.n, "seed": int(seed), "samples": int(samples), "controllers": list(controllers),
        "uncertainty": uncertainty.as_dict(),
        "tracking_window": list(tracking), "learning_window": list(learning),
        "success_bound": options.success_bound,
        "columns": [[f.name, str(f.type)] for f in schema],
        # every option that changes a run (campaign.scenario.describe_runs): a resume must match it
        "runs": describe_runs(scenario, options.simulate_options, controllers),
    }


_MUST_MATCH = ("format", "scenario", "t_final", "dt", "n", "seed", "uncertainty", "tracking_window",
               "learning_window", "success_bound")
#: Differences of the runs' description named in a refused resume (the rest are counted).
_SHOWN_DIFFERENCES = 4


def _short(value: Any) -> str:
    text = "(absent)" if value is _ABSENT else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


_ABSENT = object()


def _run_differences(old: dict[str, Any], new: dict[str, Any], controllers: set[str]) -> list[str]:
    """``"path: stored X, now Y"`` for each leaf of the runs' description that differs; a controller in one
    campaign only (one added on resume) is not a difference."""
    def kept(path: str) -> bool:
        return not path.startswith("controllers.") or path.split(".", 2)[1] in controllers

    paths = [p for p in dict.fromkeys([*old, *new]) if kept(p) and old.get(p, _ABSENT) != new.get(p, _ABSENT)]
    return [f"{p}: stored {_short(old.get(p, _ABSENT))}, now {_short(new.get(p, _ABSENT))}" for p in paths]


def open_store(store: Path, manifest: dict[str, Any], resume: bool) -> dict[str, Any]:
    """Write ``manifest`` as ``store``'s ``campaign.json`` and return the one the runs follow: a store holding
    runs is refused unless ``resume``; a resume must match the stored manifest (the differences are named) and
    merges it with this one (the larger sample count, the controllers of both)."""
    path = store / "campaign.json"
    if path.is_file():
        old = read_manifest(store)
        if not resume and part_files(store):
            raise ConfigurationError(
                f"{store} already holds a campaign ({len(part_files(store))} part files); "
                "pass resume=True (--resume) to finish it, or choose another store")
        if resume:
            if old.get("format") != manifest["format"]:
                raise ConfigurationError(
                    f"cannot resume {store}: it was written by another version of ffsr-pin (store format "
                    f"{old.get('format')!r}, this one writes {manifest['format']}), whose runs cannot be checked "
                    "against this campaign's; finish it with that version, or start a new store")
            diff = [f"{k}: stored {old.get(k)!r}, now {manifest.get(k)!r}" for k in _MUST_MATCH
                    if old.get(k) != manifest.get(k)]
            both = set(old.get("controllers", [])) & set(manifest["controllers"])
            diff += _run_differences(old.get("runs", {}), manifest["runs"], both)
            if diff:
                more = len(diff) - _SHOWN_DIFFERENCES
                detail = "; ".join(diff[:_SHOWN_DIFFERENCES]) + (f"; and {more} more" if more > 0 else "")
                raise ConfigurationError(f"cannot resume {store}: the campaign differs ({detail}); resume with "
                                         "the options it was started with, or start a new store")
            manifest = dict(manifest)
            manifest["samples"] = max(int(old["samples"]), manifest["samples"])
            manifest["controllers"] = list(dict.fromkeys([*old["controllers"], *manifest["controllers"]]))
            manifest["runs"] = {**old["runs"], **manifest["runs"]}  # the controllers of both runs described
    atomic_write_text(path, json.dumps(manifest, indent=2))
    return manifest
