"""``runs`` rows <-> :class:`~hrieval.store.records.RunRecord`: the one INSERT of a run and its long metrics
(used by the static campaigns and the live loop alike) and the conversions back, inside the caller's
transaction. Undefined values (NaN, inf) are stored as NULL; paths as little-endian float64 BLOBs.
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections.abc import Mapping
from datetime import UTC, datetime
from typing import Any

import numpy as np

from hrieval.errors import StoreError
from hrieval.store.records import RunKey, RunRecord


def now_iso() -> str:
    """The current UTC time, ISO 8601 with microseconds."""
    return datetime.now(UTC).isoformat(timespec="microseconds")


def json_text(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, default=_default)


def _default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, tuple | set | frozenset):
        return list(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return str(obj)


def _real(x: float) -> float | None:
    """NULL for NaN / inf (undefined values)."""
    return float(x) if x is not None and math.isfinite(x) else None


def _blob(a: np.ndarray) -> bytes | None:
    return np.ascontiguousarray(a, dtype="<f8").tobytes() if a.size else None


def _array(blob: bytes | None, n: int, cols: int) -> np.ndarray:
    if blob is None or n == 0:
        return np.zeros((0, cols))
    return np.frombuffer(blob, dtype="<f8").reshape(n, -1).copy()


def insert_run(
    c: sqlite3.Connection,
    record: RunRecord,
    *,
    campaign_id: int,
    experiment_id: int,
    planner_config_id: int,
    session_id: int | None,
    extra_metrics: dict[str, float] | None = None,
) -> int | None:
    """INSERT a run and its long-table metrics (plus ``extra_metrics``) inside the caller's transaction;
    ``None`` if the run's key was stored already."""
    k = record.key
    jp, tp = record.joint_path, record.tcp_path
    cur = c.execute(
        "INSERT OR IGNORE INTO runs (campaign_id, experiment_id, planner_config_id, session_id, planner, "
        "query, run_index, seed, status, status_name, reason, solved, correct, time_total, time_plan, "
        "time_interpolate, time_simplify, time_process, length, smoothness, clearance_mean, clearance_min, "
        "tcp_length, waypoints, dof, joint_path, tcp_path, roadmap, extra, worker, started_at, wall_s, "
        "recorded_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, "
        "?, ?, ?, ?, ?, ?, ?, ?)",
        (
            campaign_id,
            experiment_id,
            planner_config_id,
            session_id,
            k.planner,
            k.query,
            k.run,
            record.seed,
            record.status,
            record.status_name,
            record.reason,
            int(record.solved),
            int(record.correct),
            record.time_total_s,
            record.time_plan_s,
            record.time_interpolate_s,
            record.time_simplify_s,
            record.time_process_s,
            _real(record.length),
            _real(record.smoothness),
            _real(record.clearance_mean),
            _real(record.clearance_min),
            _real(record.tcp_length_m),
            int(jp.shape[0]),
            int(jp.shape[1]) if jp.ndim == 2 else 0,
            _blob(jp),
            _blob(tp),
            record.roadmap,
            json_text(record.extra),
            record.worker,
            record.started_at,
            record.wall_s,
            now_iso(),
        ),
    )
    if cur.rowcount == 0:
        return None
    run_id = last_rowid(cur)
    metrics = {**record.metrics(), **(extra_metrics or {})}
    c.executemany(
        "INSERT INTO metrics (run_id, experiment_id, execution_sequence, planner, metric, value) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        [(run_id, experiment_id, k.run, k.planner, m, _real(v)) for m, v in metrics.items()],
    )
    return run_id


def run_record(d: dict[str, Any]) -> RunRecord:
    """A :class:`RunRecord` from a ``runs`` row read with paths (:meth:`ResultStore.run_rows`)."""
    return RunRecord(
        key=RunKey(d["experiment"], d["query"], d["planner"], d["run_index"]),
        seed=d["seed"],
        status=d["status"],
        status_name=d["status_name"],
        reason=d["reason"],
        time_plan_s=d["time_plan"],
        time_interpolate_s=d["time_interpolate"],
        time_simplify_s=d["time_simplify"],
        time_process_s=d["time_process"],
        length=_nan(d["length"]),
        smoothness=_nan(d["smoothness"]),
        clearance_mean=_nan(d["clearance_mean"]),
        clearance_min=_nan(d["clearance_min"]),
        tcp_length_m=_nan(d["tcp_length"]),
        correct=bool(d["correct"]),
        waypoints=d["waypoints"],
        clearance_parts=dict(d.get("clearance_parts", {})),
        joint_path=d["joint_path"],
        tcp_path=d["tcp_path"],
        roadmap=d["roadmap"],
        extra=d["extra"],
        worker=d["worker"],
        started_at=d["started_at"],
        wall_s=d["wall_s"],
    )


def run_row_dict(row: Mapping[str, Any] | sqlite3.Row, experiment: str) -> dict[str, Any]:
    """A ``runs`` row (all columns) as :meth:`ResultStore.run_rows` gives it with paths."""
    d = dict(row)
    d["experiment"] = experiment
    d["extra"] = json.loads(d["extra"])
    d["joint_path"] = _array(d["joint_path"], d["waypoints"], d["dof"] or 1)
    d["tcp_path"] = _array(d["tcp_path"], d["waypoints"], 3)
    return d


def last_rowid(cur: sqlite3.Cursor) -> int:
    rowid = cur.lastrowid
    if rowid is None:  # pragma: no cover - an INSERT always sets it
        raise StoreError("SQLite reported no row id for an insert")
    return int(rowid)


def _nan(x: float | None) -> float:
    return math.nan if x is None else float(x)
