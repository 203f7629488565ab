"""The Parquet store of a campaign: its manifest, one part file per finished batch, and resume.

Layout::

    STORE/campaign.json            manifest: scenario, seed, uncertainty, options, columns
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
from ..results import atomic_write_bytes, atomic_write_text
from ..scenario.perturbation import Uncertainty, draw_sample
from ..scenario.presets import Scenario
from .options import PER_JOINT_METRICS, SCALAR_METRICS, RunOptions

if TYPE_CHECKING:
    import pyarrow as pa

#: Store format version (the manifest's ``format``).
STORE_FORMAT = 1
INSTALL_HINT = 'campaigns need Dask and pyarrow: pip install "ffsr-pin[campaign]"'


def _require_pyarrow() -> Any:
    try:
        import pyarrow as pa
        import pyarrow.parquet  # noqa: F401
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error
    return pa


def store_schema(scenario: Scenario, uncertainty: Uncertainty) -> pa.Schema:
    """The Parquet schema of a campaign's rows (fixed by the robot's links and joints)."""
    pa = _require_pyarrow()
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


def load_store(store: str | os.PathLike[str], columns: Sequence[str] | None = None) -> pa.Table:
    """Every row of a store as one ``pyarrow.Table``, sorted by ``(sample, controller)``.

    Args:
        store: the campaign directory.
        columns: read only these columns (``None``: all).

    Raises:
        CampaignStoreError: no store there.
    """
    pa = _require_pyarrow()
    import pyarrow.parquet as pq

    files = part_files(store)
    if not (Path(store) / "campaign.json").is_file():
        raise CampaignStoreError(f"{os.fspath(store)}: not a campaign store (no campaign.json)")
    if not files:
        manifest = json.loads((Path(store) / "campaign.json").read_text())
        return pa.schema(_schema_from_manifest(manifest)).empty_table()
    cols = None if columns is None else list(dict.fromkeys(["sample", "controller", *columns]))
    # parts written by an earlier version may lack later columns (stepped, alone_reason): null there
    table = pa.concat_tables([pq.read_table(f, columns=cols) for f in files], promote_options="default")
    return table.sort_by([("sample", "ascending"), ("controller", "ascending")])


def _schema_from_manifest(manifest: dict[str, Any]) -> list[Any]:
    pa = _require_pyarrow()
    return [pa.field(name, pa.type_for_alias(kind)) for name, kind in manifest["columns"]]


def _finished_pairs(store: Path) -> set[tuple[int, str]]:
    import pyarrow.parquet as pq

    done: set[tuple[int, str]] = set()
    for f in part_files(store):
        table = pq.read_table(f, columns=["sample", "controller"])
        done.update(zip(table.column("sample").to_pylist(), table.column("controller").to_pylist(), strict=True))
    return done


def _write_part(store: Path, rows: list[dict[str, Any]], schema: pa.Schema) -> Path:
    pa = _require_pyarrow()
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


def _manifest(scenario: Scenario, uncertainty: Uncertainty, seed: int, samples: int, controllers: Sequence[str],
              options: RunOptions, schema: pa.Schema) -> dict[str, Any]:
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
    }


_MUST_MATCH = ("format", "scenario", "t_final", "dt", "n", "seed", "uncertainty", "tracking_window",
               "learning_window", "success_bound")


def _open_store(store: Path, manifest: dict[str, Any], resume: bool) -> dict[str, Any]:
    path = store / "campaign.json"
    if path.is_file():
        old = json.loads(path.read_text())
        if not resume and part_files(store):
            raise ConfigurationError(
                f"{store} already holds a campaign ({len(part_files(store))} part files); "
                "pass resume=True (--resume) to finish it, or choose another store")
        if resume:
            diff = [k for k in _MUST_MATCH if old.get(k) != manifest.get(k)]
            if diff:
                detail = "; ".join(f"{k}: stored {old.get(k)!r}, now {manifest.get(k)!r}" for k in diff)
                raise ConfigurationError(f"cannot resume {store}: the campaign differs ({detail})")
            manifest = dict(manifest)
            manifest["samples"] = max(int(old["samples"]), manifest["samples"])
            manifest["controllers"] = list(dict.fromkeys([*old["controllers"], *manifest["controllers"]]))
    atomic_write_text(path, json.dumps(manifest, indent=2))
    return manifest
