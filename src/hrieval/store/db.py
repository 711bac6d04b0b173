"""The result database: one writer (the campaign's parent process), any number of readers.

Every write is one transaction; :meth:`ResultStore.add_run` writes a run row and its long-table metrics
together, so a run is either fully stored or absent, whenever the writer is killed. The runs' unique key
(experiment, query, planner label, run index) is what makes campaigns resumable.
"""

from __future__ import annotations

import json
import math
import socket
import sqlite3
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.errors import StoreError
from hrieval.store.provenance import config_hash
from hrieval.store.records import RunKey, RunRecord
from hrieval.store.schema import connect, now_iso, schema_version, transaction


def _json(obj: Any) -> str:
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


@dataclass(frozen=True)
class CampaignInfo:
    id: int
    name: str
    config_hash: str
    source: str
    seed: int
    reuse_roadmap: bool
    runs_requested: int
    created_at: str
    updated_at: str
    scenario: dict


@dataclass(frozen=True)
class ExperimentInfo:
    id: int
    campaign_id: int
    name: str
    scene_type: str
    posture: str
    robot: str
    time_limit: float
    scene: dict
    queries: list
    config_hash: str
    provenance: dict


class ResultStore:
    """A result database file; a context manager that closes the connection."""

    def __init__(self, path: str | Path, *, readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        self.conn = connect(self.path, readonly=readonly)

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.conn.close()

    @property
    def schema_version(self) -> int:
        return schema_version(self.conn)

    # -- writing ------------------------------------------------------------------------------------
    def begin_session(self, *, executor: str, workers: int, provenance: dict, campaign_id: int | None = None) -> int:
        with transaction(self.conn) as c:
            cur = c.execute(
                "INSERT INTO sessions (campaign_id, started_at, executor, workers, hostname, provenance) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (campaign_id, now_iso(), executor, workers, socket.gethostname(), _json(provenance)),
            )
            return _rowid(cur)

    def end_session(self, session_id: int, *, state: str, runs_recorded: int) -> None:
        with transaction(self.conn) as c:
            c.execute(
                "UPDATE sessions SET finished_at = ?, state = ?, runs_recorded = ? WHERE id = ?",
                (now_iso(), state, runs_recorded, session_id),
            )

    def ensure_campaign(
        self,
        *,
        name: str,
        config_hash: str,
        scenario: dict,
        source: str,
        seed: int,
        reuse_roadmap: bool,
        runs_requested: int,
    ) -> int:
        """The id of the campaign with ``config_hash``, created if new (its requested runs only grow)."""
        now = now_iso()
        with transaction(self.conn) as c:
            row = c.execute("SELECT id, runs_requested FROM campaigns WHERE config_hash = ?", (config_hash,)).fetchone()
            if row is not None:
                c.execute(
                    "UPDATE campaigns SET updated_at = ?, runs_requested = ? WHERE id = ?",
                    (now, max(int(row["runs_requested"]), runs_requested), row["id"]),
                )
                return int(row["id"])
            cur = c.execute(
                "INSERT INTO campaigns (name, config_hash, scenario, source, seed, reuse_roadmap, runs_requested, "
                "created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (name, config_hash, _json(scenario), source, seed, int(reuse_roadmap), runs_requested, now, now),
            )
            return _rowid(cur)

    def set_session_campaign(self, session_id: int, campaign_id: int) -> None:
        with transaction(self.conn) as c:
            c.execute("UPDATE sessions SET campaign_id = ? WHERE id = ?", (campaign_id, session_id))

    def ensure_experiment(
        self,
        campaign_id: int,
        *,
        name: str,
        posture: str,
        robot: str,
        time_limit: float,
        scene: dict,
        queries: list,
        provenance: dict,
        scene_type: str = "static",
    ) -> int:
        """The id of experiment ``name`` of the campaign, created with its scene and provenance if new."""
        # Hash what the scenario says, not what IK resolved (``start_joints``): a resume after a code update
        # that moves a resolved start by 1e-12 rad is still the same experiment.
        specs = [{k: v for k, v in q.items() if k != "start_joints"} for q in queries]
        digest = config_hash({"scene": scene, "queries": specs, "time_limit": time_limit, "robot": robot})
        with transaction(self.conn) as c:
            row = c.execute(
                "SELECT id, config_hash FROM experiments WHERE campaign_id = ? AND name = ?", (campaign_id, name)
            ).fetchone()
            if row is not None:
                if row["config_hash"] != digest:
                    raise StoreError(
                        f"experiment {name} of campaign {campaign_id} in {self.path} was stored with another scene "
                        f"(config hash {row['config_hash']}, now {digest}); use another --db or a new scenario name"
                    )
                return int(row["id"])
            cur = c.execute(
                "INSERT INTO experiments (campaign_id, name, scene_type, posture, robot, time_limit, scene, queries, "
                "config_hash, provenance, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    campaign_id,
                    name,
                    scene_type,
                    posture,
                    robot,
                    time_limit,
                    _json(scene),
                    _json(queries),
                    digest,
                    _json(provenance),
                    now_iso(),
                ),
            )
            return _rowid(cur)

    def ensure_planner(self, planner: str, settings: dict) -> int:
        digest = config_hash(settings)
        with transaction(self.conn) as c:
            row = c.execute("SELECT id FROM planner_configs WHERE config_hash = ?", (digest,)).fetchone()
            if row is not None:
                return int(row["id"])
            cur = c.execute(
                "INSERT INTO planner_configs (planner, settings, config_hash) VALUES (?, ?, ?)",
                (planner, _json(settings), digest),
            )
            return _rowid(cur)

    def add_run(
        self,
        record: RunRecord,
        *,
        campaign_id: int,
        experiment_id: int,
        planner_config_id: int,
        session_id: int | None,
    ) -> int | None:
        """Store a run and its metrics in one transaction; ``None`` if the key was stored already."""
        k = record.key
        jp, tp = record.joint_path, record.tcp_path
        with transaction(self.conn) as c:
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
                    _json(record.extra),
                    record.worker,
                    record.started_at,
                    record.wall_s,
                    now_iso(),
                ),
            )
            if cur.rowcount == 0:
                return None
            run_id = _rowid(cur)
            c.executemany(
                "INSERT INTO metrics (run_id, experiment_id, execution_sequence, planner, metric, value) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                [(run_id, experiment_id, k.run, k.planner, m, _real(v)) for m, v in record.metrics().items()],
            )
            return run_id

    # -- reading ------------------------------------------------------------------------------------
    def campaigns(self) -> list[CampaignInfo]:
        """All campaigns, oldest first."""
        rows = self.conn.execute("SELECT * FROM campaigns ORDER BY id").fetchall()
        return [
            CampaignInfo(
                id=r["id"],
                name=r["name"],
                config_hash=r["config_hash"],
                source=r["source"],
                seed=r["seed"],
                reuse_roadmap=bool(r["reuse_roadmap"]),
                runs_requested=r["runs_requested"],
                created_at=r["created_at"],
                updated_at=r["updated_at"],
                scenario=json.loads(r["scenario"]),
            )
            for r in rows
        ]

    def campaign(self, which: int | str | None = None) -> CampaignInfo:
        """A campaign by id, name or config hash; ``None``: the one updated last."""
        found = self.campaigns()
        if not found:
            raise StoreError(f"{self.path} holds no campaign yet; run one first (hrieval bench)")
        if which is None:
            return max(found, key=lambda c: (c.updated_at, c.id))
        for c in sorted(found, key=lambda c: (c.updated_at, c.id), reverse=True):
            if which in (c.id, c.name, c.config_hash) or str(which) == str(c.id):
                return c
        listing = ", ".join(f"{c.id} ({c.name}, {c.config_hash})" for c in found)
        raise StoreError(f"no campaign {which!r} in {self.path}; campaigns: {listing}")

    def experiments(self, campaign_id: int) -> list[ExperimentInfo]:
        rows = self.conn.execute(
            "SELECT * FROM experiments WHERE campaign_id = ? ORDER BY id", (campaign_id,)
        ).fetchall()
        return [
            ExperimentInfo(
                id=r["id"],
                campaign_id=r["campaign_id"],
                name=r["name"],
                scene_type=r["scene_type"],
                posture=r["posture"],
                robot=r["robot"],
                time_limit=r["time_limit"],
                scene=json.loads(r["scene"]),
                queries=json.loads(r["queries"]),
                config_hash=r["config_hash"],
                provenance=json.loads(r["provenance"]),
            )
            for r in rows
        ]

    def planner_settings(self) -> dict[int, tuple[str, dict]]:
        rows = self.conn.execute("SELECT id, planner, settings FROM planner_configs").fetchall()
        return {r["id"]: (r["planner"], json.loads(r["settings"])) for r in rows}

    def finished_keys(self, campaign_id: int) -> set[RunKey]:
        rows = self.conn.execute(
            "SELECT e.name, r.query, r.planner, r.run_index FROM runs r JOIN experiments e ON e.id = r.experiment_id "
            "WHERE r.campaign_id = ?",
            (campaign_id,),
        )
        return {RunKey(*row) for row in rows}

    def run_rows(self, campaign_id: int, *, paths: bool = False) -> list[dict[str, Any]]:
        """The runs of a campaign as dicts (experiment name included), ordered by experiment, query, planner, run."""
        cols = "r.*" if paths else ", ".join(f"r.{c}" for c in _RUN_COLUMNS_NO_PATHS)
        rows = self.conn.execute(
            f"SELECT e.name AS experiment, {cols} FROM runs r JOIN experiments e ON e.id = r.experiment_id "
            "WHERE r.campaign_id = ? ORDER BY r.experiment_id, r.query, r.planner, r.run_index",
            (campaign_id,),
        ).fetchall()
        out = []
        for row in rows:
            d = dict(row)
            d["extra"] = json.loads(d["extra"])
            if paths:
                d["joint_path"] = _array(d["joint_path"], d["waypoints"], d["dof"] or 1)
                d["tcp_path"] = _array(d["tcp_path"], d["waypoints"], 3)
            out.append(d)
        return out

    def records(self, campaign_id: int) -> list[RunRecord]:
        """The stored runs of a campaign as :class:`RunRecord` (paths included)."""
        out = []
        for d in self.run_rows(campaign_id, paths=True):
            out.append(
                RunRecord(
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
                    joint_path=d["joint_path"],
                    tcp_path=d["tcp_path"],
                    roadmap=d["roadmap"],
                    extra=d["extra"],
                    worker=d["worker"],
                    started_at=d["started_at"],
                    wall_s=d["wall_s"],
                )
            )
        return out

    def metrics_long(self, campaign_id: int | None = None) -> Iterator[tuple]:
        """Rows (campaign, experiment, query, execution_sequence, planner, metric, value, run_id)."""
        sql = "SELECT campaign, experiment, query, execution_sequence, planner, metric, value, run_id FROM metrics_long"
        args: Iterable[Any] = ()
        if campaign_id is not None:
            sql += " WHERE campaign_id = ?"
            args = (campaign_id,)
        yield from self.conn.execute(sql + " ORDER BY run_id, metric", tuple(args))

    def sessions(self, campaign_id: int) -> list[dict[str, Any]]:
        rows = self.conn.execute("SELECT * FROM sessions WHERE campaign_id = ? ORDER BY id", (campaign_id,))
        out = []
        for r in rows:
            d = dict(r)
            d["provenance"] = json.loads(d["provenance"])
            out.append(d)
        return out


METRICS_LONG_COLUMNS = ("campaign", "experiment", "query", "execution_sequence", "planner", "metric", "value", "run_id")

_RUN_COLUMNS_NO_PATHS = (
    "id",
    "campaign_id",
    "experiment_id",
    "planner_config_id",
    "session_id",
    "planner",
    "query",
    "run_index",
    "seed",
    "status",
    "status_name",
    "reason",
    "solved",
    "correct",
    "time_total",
    "time_plan",
    "time_interpolate",
    "time_simplify",
    "time_process",
    "length",
    "smoothness",
    "clearance_mean",
    "clearance_min",
    "tcp_length",
    "waypoints",
    "dof",
    "roadmap",
    "extra",
    "worker",
    "started_at",
    "wall_s",
    "recorded_at",
)


def _rowid(cur: sqlite3.Cursor) -> int:
    rowid = cur.lastrowid
    if rowid is None:  # pragma: no cover - an INSERT always sets it
        raise StoreError("SQLite reported no row id for an insert")
    return int(rowid)


def _nan(x: float | None) -> float:
    return math.nan if x is None else float(x)


def open_store(path: str | Path, *, readonly: bool = False) -> ResultStore:
    """Open a result database (created and migrated to the current schema unless ``readonly``)."""
    try:
        return ResultStore(path, readonly=readonly)
    except sqlite3.Error as exc:
        raise StoreError(f"cannot open result database {path}: {exc}") from exc
