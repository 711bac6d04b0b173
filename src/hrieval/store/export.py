"""Exports of a result database to formats users already have tools for.

- ``ompl``: OMPL benchmark logs, one per (experiment, query) (:mod:`hrieval.store.ompl_log`); turn them
  into a Planner Arena database with ``ompl_benchmark_statistics.py logs/*.log -d arena.db``.
- ``csv``: the long metrics table (campaign, experiment, query, execution_sequence, planner, metric, value,
  run_id), one row per metric of a run — the paper's storage format plus where each value came from.
- ``parquet``: the same table (needs ``pyarrow``: ``pip install 'hrieval[parquet]'``).

A dynamic or live campaign (the live loop's plans) exports to CSV / Parquet the same way — experiment
``E1-depth`` (experiment and scene input), query the target (``track``, ``left``, ``right``), execution
sequence the plan's, with the live metrics (``mode``, ``min_separation``, ``stops``, ...) as rows; the view
``dynamic_metrics_long`` has input, mode and target as columns of their own. OMPL logs are refused for it
(each plan of a live run is another planning problem, not a repetition of one).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from hrieval.errors import MissingDependencyError, StoreError
from hrieval.store.db import METRICS_LONG_COLUMNS, CampaignInfo, ResultStore, open_store
from hrieval.store.ompl_log import write_ompl_logs
from hrieval.store.schema import store_error

ExportFormat = Literal["ompl", "csv", "parquet"]
FORMATS: tuple[str, ...] = ("ompl", "csv", "parquet")


def _target(out: Path, suffix: str, stem: str) -> Path:
    """A file path: ``out`` itself, or ``out/<stem><suffix>`` when ``out`` is a folder."""
    if out.is_dir() or out.suffix == "" or str(out).endswith(("/", "\\")):
        out.mkdir(parents=True, exist_ok=True)
        return out / f"{stem}{suffix}"
    if not out.parent.exists():
        raise StoreError(f"cannot write {out}: folder {out.parent} does not exist")
    return out


def export(
    db_path: str | Path,
    *,
    fmt: ExportFormat = "ompl",
    out: str | Path,
    campaign: int | str | None = None,
) -> list[Path]:
    """Export a campaign of ``db_path`` (default: the one updated last); the files written.

    ``out`` is a folder for ``ompl``; for ``csv`` / ``parquet`` a file, or a folder to write
    ``<campaign>_metrics.csv`` / ``.parquet`` into. ``campaign`` is an id, name or config hash.
    """
    if fmt not in FORMATS:
        raise StoreError(f"unknown export format {fmt!r}; valid formats: {', '.join(FORMATS)}")
    out = Path(out)
    with open_store(db_path, readonly=True) as store:
        info = store.campaign(campaign)
        if fmt == "ompl":
            return _ompl_logs(store, info, out)
        rows = list(store.metrics_long(info.id))
    if fmt == "csv":
        return [_write_csv(_target(out, ".csv", f"{info.name}_metrics"), rows)]
    return [_write_parquet(out, f"{info.name}_metrics", rows)]


def _ompl_logs(store: ResultStore, info: CampaignInfo, out: Path) -> list[Path]:
    """The OMPL benchmark logs of a static campaign (a live one is refused: each plan is another problem)."""
    if info.kind != "static":
        raise StoreError(
            f"campaign {info.name} is a {info.kind} campaign: OMPL benchmark logs hold repeated runs of one "
            "planning problem, and each plan of a live run solves another (its own start, target and "
            "scene); export it with --format csv or --format parquet"
        )
    try:
        return write_ompl_logs(store, out, campaign=info.id)
    except (ValueError, TypeError, KeyError, IndexError) as exc:  # a stored value of a damaged file
        raise store_error(store.conn, exc) from None


def _write_csv(path: Path, rows: list[tuple[Any, ...]]) -> Path:
    """The long metrics table as CSV at ``path``; NaN and undefined values as empty fields."""
    try:
        with path.open("w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(METRICS_LONG_COLUMNS)
            for r in rows:
                w.writerow(["" if (isinstance(v, float) and math.isnan(v)) or v is None else v for v in r])
    except OSError as exc:
        raise StoreError(f"cannot write {path}: {exc}") from exc
    return path


def _write_parquet(out: Path, stem: str, rows: list[tuple[Any, ...]]) -> Path:
    """The long metrics table as Parquet (``out`` or ``out/<stem>.parquet``), typed column by column."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise MissingDependencyError(
            "Parquet export needs pyarrow: pip install 'hrieval[parquet]' (or pip install pyarrow)"
        ) from exc
    path = _target(out, ".parquet", stem)
    cols: list[Sequence[Any]] = list(zip(*rows, strict=True)) if rows else [() for _ in METRICS_LONG_COLUMNS]
    types = (pa.string(), pa.string(), pa.string(), pa.int64(), pa.string(), pa.string(), pa.float64(), pa.int64())
    table = pa.table(
        {name: pa.array(list(col), type=t) for name, col, t in zip(METRICS_LONG_COLUMNS, cols, types, strict=True)}
    )
    try:
        pq.write_table(table, path)
    except OSError as exc:
        raise StoreError(f"cannot write {path}: {exc}") from exc
    return path
