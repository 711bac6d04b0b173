"""The result database: one writer (the campaign's parent process), any number of readers.

Every write is one transaction; :meth:`ResultStore.add_run` writes a run row and its long-table metrics
together, so a run is either fully stored or absent, whenever the writer is killed. The runs' unique key
(experiment, query, planner label, run index) is what makes campaigns resumable.
"""

from __future__ import annotations

import functools
import json
import math
import os
import socket
import sqlite3
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from hrieval.errors import StoreError
from hrieval.store import dynamic
from hrieval.store.columns import MetricTable, read_metric_table
from hrieval.store.dynamic import DynamicPlan, DynamicRunInfo
from hrieval.store.provenance import config_hash
from hrieval.store.records import CLEARANCE_PARTS, RunKey, RunRecord
from hrieval.store.rows import insert_run, json_text, last_rowid, now_iso, run_record, run_row_dict
from hrieval.store.schema import (
    close,
    connect,
    peek_version,
    schema_version,
    store_error,
    transaction,
)

_R = TypeVar("_R")
_DECODE_ERRORS = (ValueError, TypeError, KeyError, IndexError, UnicodeDecodeError)


def _reading(method: Callable[..., _R]) -> Callable[..., _R]:
    """A read of stored values: one that does not decode (bad JSON, a path blob of the wrong size, a value
    of another type in a damaged file) is a :class:`StoreError` naming the file, not a traceback."""

    @functools.wraps(method)
    def read(self: ResultStore, *args: Any, **kwargs: Any) -> _R:
        try:
            return method(self, *args, **kwargs)
        except _DECODE_ERRORS as exc:
            raise store_error(self.conn, exc) from None

    return read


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
    scenario: dict[str, Any]
    kind: str = "static"
    """"static" (hrieval bench), "dynamic" (hrieval dynamic) or "live" (hrieval live / serve)."""


@dataclass(frozen=True)
class CampaignSummary:
    """What a listing shows of one campaign (the dashboard's campaign card): counts, not runs."""

    campaign: CampaignInfo
    runs: int
    """Stored runs (for a dynamic or live campaign: its plans)."""
    solved: int
    """Of them, the solved ones."""
    planners: tuple[str, ...]
    """Planner labels with stored runs, sorted."""
    experiments: tuple[str, ...]
    """Experiment names of the campaign, in the order they were registered."""
    last_run_id: int | None
    """Id of the newest stored run, ``None`` without runs: with ``runs``, a cheap mark that the campaign's
    runs changed (for a cache of what is computed from them)."""


@dataclass(frozen=True)
class ExperimentInfo:
    id: int
    campaign_id: int
    name: str
    scene_type: str
    posture: str
    robot: str
    time_limit: float
    scene: dict[str, Any]
    queries: list[Any]
    config_hash: str
    provenance: dict[str, Any]


class ResultStore:
    """A result database file; a context manager that closes the connection."""

    def __init__(self, path: str | Path, *, readonly: bool = False, shared: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        self.conn = connect(self.path, readonly=readonly, shared=shared)
        st = os.stat(self.path)
        self._identity = (st.st_dev, st.st_ino)

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection (a writer checkpoints first: no ``-wal`` / ``-shm`` file is left behind)."""
        close(self.conn, checkpoint=not self.readonly)

    def check_file(self) -> None:
        """Raise :class:`StoreError` unless ``path`` is still the file this store opened.

        On Linux a deleted or replaced database file stays writable through the open connection, so writes
        would go on succeeding into a file nobody can open again; a campaign calls this after every write.
        """
        try:
            st = os.stat(self.path)
        except OSError as exc:
            raise StoreError(
                f"result database {self.path} was deleted (or its folder was) while hrieval was writing to it "
                f"({exc.strerror}); the runs written since are lost — stopped; run the command again with a --db "
                "in a folder that stays"
            ) from exc
        if (st.st_dev, st.st_ino) != self._identity:
            raise StoreError(
                f"result database {self.path} was replaced by another file while hrieval was writing to it; "
                "the runs written since went to the old file — stopped; run the command again"
            )

    @property
    def schema_version(self) -> int:
        return schema_version(self.conn)

    # -- writing ------------------------------------------------------------------------------------
    def begin_session(
        self, *, executor: str, workers: int, provenance: dict[str, Any], campaign_id: int | None = None
    ) -> int:
        with transaction(self.conn) as c:
            cur = c.execute(
                "INSERT INTO sessions (campaign_id, started_at, executor, workers, hostname, provenance) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (campaign_id, now_iso(), executor, workers, socket.gethostname(), json_text(provenance)),
            )
            return last_rowid(cur)

    def mark_stale_sessions(self, campaign_id: int) -> int:
        """Mark the campaign's sessions still ``running`` as ``interrupted`` (call holding its lock, see
        :mod:`hrieval.store.lock`: no live process can own them); how many there were."""
        with transaction(self.conn) as c:
            cur = c.execute(
                "UPDATE sessions SET state = 'interrupted', finished_at = ? "
                "WHERE campaign_id = ? AND state = 'running'",
                (now_iso(), campaign_id),
            )
            return int(cur.rowcount)

    @_reading
    def running_sessions(self, campaign_id: int) -> list[dict[str, Any]]:
        """Sessions of the campaign marked ``running`` (id, started_at, hostname, pid), newest first."""
        rows = self.conn.execute(
            "SELECT id, started_at, hostname, provenance FROM sessions WHERE campaign_id = ? AND state = 'running' "
            "ORDER BY id DESC",
            (campaign_id,),
        ).fetchall()
        out = []
        for r in rows:
            try:
                pid = json.loads(r["provenance"]).get("pid")
            except (ValueError, AttributeError):
                pid = None
            out.append({"id": r["id"], "started_at": r["started_at"], "hostname": r["hostname"], "pid": pid})
        return out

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
        scenario: dict[str, Any],
        source: str,
        seed: int,
        reuse_roadmap: bool,
        runs_requested: int,
        kind: str = "static",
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
                "created_at, updated_at, kind) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    name,
                    config_hash,
                    json_text(scenario),
                    source,
                    seed,
                    int(reuse_roadmap),
                    runs_requested,
                    now,
                    now,
                    kind,
                ),
            )
            return last_rowid(cur)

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
        scene: dict[str, Any],
        queries: list[Any],
        provenance: dict[str, Any],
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
                    json_text(scene),
                    json_text(queries),
                    digest,
                    json_text(provenance),
                    now_iso(),
                ),
            )
            return last_rowid(cur)

    def ensure_planner(self, planner: str, settings: dict[str, Any]) -> int:
        digest = config_hash(settings)
        with transaction(self.conn) as c:
            row = c.execute("SELECT id FROM planner_configs WHERE config_hash = ?", (digest,)).fetchone()
            if row is not None:
                return int(row["id"])
            cur = c.execute(
                "INSERT INTO planner_configs (planner, settings, config_hash) VALUES (?, ?, ?)",
                (planner, json_text(settings), digest),
            )
            return last_rowid(cur)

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
        with transaction(self.conn) as c:
            return insert_run(
                c,
                record,
                campaign_id=campaign_id,
                experiment_id=experiment_id,
                planner_config_id=planner_config_id,
                session_id=session_id,
            )

    # -- dynamic runs (the live loop; rows and rules in hrieval.store.dynamic) ----------------------------
    def begin_dynamic_run(self, **fields: Any) -> DynamicRunInfo:
        """Register a live run (keyword fields of :func:`hrieval.store.dynamic.insert_dynamic_run`)."""
        with transaction(self.conn) as c:
            run_id = dynamic.insert_dynamic_run(c, **fields)
        return self.dynamic_run(run_id)

    def add_dynamic_plan(self, run: DynamicRunInfo, plan: DynamicPlan) -> int:
        """Store one plan of a live run — its runs row, long metrics and dynamic row — in one transaction."""
        with transaction(self.conn) as c:
            return dynamic.insert_dynamic_plan(c, run, plan)

    def end_dynamic_run(self, run_id: int, *, summary: dict[str, Any] | None, state: str = "finished") -> None:
        with transaction(self.conn) as c:
            dynamic.finish_dynamic_run(c, run_id, summary=summary, state=state)

    def add_dynamic_event(self, run_id: int, event: dict[str, Any]) -> int:
        """Store one safety / stop event of a live run as it happens (one transaction)."""
        with transaction(self.conn) as c:
            return dynamic.insert_dynamic_event(c, run_id, event)

    def dynamic_events(self, run_id: int) -> list[dynamic.DynamicEvent]:
        return dynamic.read_dynamic_events(self.conn, run_id)

    @_reading
    def dynamic_run(self, run_id: int) -> DynamicRunInfo:
        return dynamic.read_dynamic_run(self.conn, run_id)

    @_reading
    def dynamic_runs(self, campaign_id: int) -> list[DynamicRunInfo]:
        """The live runs of a campaign, in the order they began (none in a v1 file opened read-only)."""
        if self.schema_version < 2:
            return []
        return dynamic.read_dynamic_runs(self.conn, campaign_id)

    @_reading
    def dynamic_plans(self, run_id: int) -> list[DynamicPlan]:
        """The stored plans of a live run, by execution sequence (joint paths included)."""
        return dynamic.read_dynamic_plans(self.conn, run_id)

    # -- reading ------------------------------------------------------------------------------------
    @_reading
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
                kind=r["kind"] if "kind" in r.keys() else "static",  # noqa: SIM118 - sqlite3.Row; v1 read-only
            )
            for r in rows
        ]

    @_reading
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

    @_reading
    def campaign_summaries(self) -> list[CampaignSummary]:
        """Every campaign with its run counts, planners and experiments, oldest first (three aggregate queries,
        no run row is read: cheap enough for a page that refreshes)."""
        # Only columns stored before the path BLOBs: reading one after them walks the BLOBs' overflow pages.
        runs: dict[int, tuple[int, int, int | None]] = {
            int(cid): (int(n), int(solved or 0), None if last is None else int(last))
            for cid, n, solved, last in self.conn.execute(
                "SELECT campaign_id, COUNT(*), SUM(solved), MAX(id) FROM runs GROUP BY campaign_id"
            )
        }
        planners: dict[int, list[str]] = {}
        for cid, planner in self.conn.execute(
            "SELECT DISTINCT campaign_id, planner FROM runs ORDER BY campaign_id, planner"
        ):
            planners.setdefault(int(cid), []).append(str(planner))
        experiments: dict[int, list[str]] = {}
        for cid, name in self.conn.execute("SELECT campaign_id, name FROM experiments ORDER BY id"):
            experiments.setdefault(int(cid), []).append(str(name))
        out = []
        for c in self.campaigns():
            n, solved, last = runs.get(c.id, (0, 0, None))
            out.append(
                CampaignSummary(c, n, solved, tuple(planners.get(c.id, ())), tuple(experiments.get(c.id, ())), last)
            )
        return out

    @_reading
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

    @_reading
    def planner_settings(self) -> dict[int, tuple[str, dict[str, Any]]]:
        rows = self.conn.execute("SELECT id, planner, settings FROM planner_configs").fetchall()
        return {r["id"]: (r["planner"], json.loads(r["settings"])) for r in rows}

    def stored_run_indices(self, experiment_id: int, query: str, planner: str, start: int, stop: int) -> set[int]:
        """Run indices in ``[start, stop)`` stored for one series (a range scan of the runs' unique index)."""
        rows = self.conn.execute(
            "SELECT run_index FROM runs WHERE experiment_id = ? AND query = ? AND planner = ? "
            "AND run_index >= ? AND run_index < ?",
            (experiment_id, query, planner, start, stop),
        )
        return {int(r[0]) for r in rows}

    def count_stored(self, experiment_id: int, query: str, planner: str, runs: int) -> int:
        """How many of the run indices ``0 .. runs - 1`` of one series are stored."""
        row = self.conn.execute(
            "SELECT COUNT(*) FROM runs WHERE experiment_id = ? AND query = ? AND planner = ? AND run_index < ?",
            (experiment_id, query, planner, runs),
        ).fetchone()
        return int(row[0])

    def session_run_count(self, session_id: int) -> int:
        """Runs stored by one session."""
        return int(self.conn.execute("SELECT COUNT(*) FROM runs WHERE session_id = ?", (session_id,)).fetchone()[0])

    @_reading
    def finished_keys(self, campaign_id: int) -> set[RunKey]:
        rows = self.conn.execute(
            "SELECT e.name, r.query, r.planner, r.run_index FROM runs r JOIN experiments e ON e.id = r.experiment_id "
            "WHERE r.campaign_id = ?",
            (campaign_id,),
        )
        return {RunKey(*row) for row in rows}

    @_reading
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
            if paths:
                out.append(run_row_dict(row, row["experiment"]))
                continue
            d = dict(row)
            d["extra"] = json.loads(d["extra"])
            out.append(d)
        parts: dict[int, dict[str, float]] = {}
        marks = ", ".join("?" for _ in CLEARANCE_PARTS)
        for run_id, metric, value in self.conn.execute(
            "SELECT m.run_id, m.metric, m.value FROM metrics m JOIN runs r ON r.id = m.run_id "
            f"WHERE r.campaign_id = ? AND m.metric IN ({marks})",
            (campaign_id, *CLEARANCE_PARTS),
        ):
            parts.setdefault(run_id, {})[metric] = math.nan if value is None else float(value)
        for d in out:
            d["clearance_parts"] = parts.get(d["id"], {})
        return out

    @_reading
    def metric_table(self, campaign_id: int, *, experiments: Sequence[str] | None = None) -> MetricTable:
        """The campaign's runs and their long-table metrics as columns, only what statistics need
        (:mod:`hrieval.store.columns`); only the runs of ``experiments`` when given."""
        return read_metric_table(self.conn, campaign_id, experiments=experiments)

    @_reading
    def records(self, campaign_id: int) -> list[RunRecord]:
        """The stored runs of a campaign as :class:`RunRecord` (paths included)."""
        return [run_record(d) for d in self.run_rows(campaign_id, paths=True)]

    def metrics_long(self, campaign_id: int | None = None) -> Iterator[tuple[Any, ...]]:
        """Rows (campaign, experiment, query, execution_sequence, planner, metric, value, run_id)."""
        sql = "SELECT campaign, experiment, query, execution_sequence, planner, metric, value, run_id FROM metrics_long"
        args: Iterable[Any] = ()
        if campaign_id is not None:
            sql += " WHERE campaign_id = ?"
            args = (campaign_id,)
        cur = self.conn.execute(sql + " ORDER BY run_id, metric", tuple(args))
        try:
            yield from cur
        finally:  # a reader stopped early (or failed) must not keep the statement, and the file, open
            cur.close()

    @_reading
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


def open_store(path: str | Path, *, readonly: bool = False, shared: bool = False) -> ResultStore:
    """Open a result database (created and migrated to the current schema unless ``readonly``)."""
    try:
        return ResultStore(path, readonly=readonly, shared=shared)
    except sqlite3.Error as exc:
        raise StoreError(f"cannot open result database {path}: {exc}") from exc
    except OSError as exc:
        raise StoreError(f"cannot open result database {path}: {exc.strerror or exc}") from exc


def migrate_store(path: str | Path) -> tuple[int, int]:
    """Migrate an existing result database to this hrieval's schema; its versions before and after.

    An empty SQLite file (schema version 0) gets the schema. A missing file is refused (``migrate`` never
    creates one), as are files ``open_store`` refuses (foreign, damaged, newer).
    """
    path = Path(path)
    if not path.is_file():
        what = "is a folder" if path.is_dir() else "does not exist"
        raise StoreError(f"{path} {what}; hrieval migrate takes an existing result database file")
    before = peek_version(path)
    with open_store(path) as store:
        return before, store.schema_version
