"""Dynamic runs in the result database: the live loop's plans (Algorithm 1) stored like the static runs.

A *dynamic run* is one run of the live loop for an (experiment, planner, scene input): a ``dynamic_runs``
row. Each of its plans is

- a ``runs`` row with the columns of a static run (status, seed, ppt / it / st / pt, the path metrics, the
  joint path), keyed (experiment, query, planner, run index) = (``E1-depth``, the target ``track`` /
  ``left`` / ``right``, the planner, the execution sequence);
- the paper's long-format ``metrics`` rows (execution sequence, planner, metric, value): the static names
  (``time``, ``ppt``, ``it``, ``st``, ``pt``, ``solved``, ``correct``, ``length``, ``smoothness``,
  ``clearance``, ``clearance_min``, ``tcp_length``, ``waypoints``) and the live ones (``mode``,
  ``metrics_time``, ``trajectory_duration``, ``min_separation``, ``stops``, ... — :data:`LIVE_METRIC_NAMES`
  renames the live record's own names);
- a ``dynamic_plans`` row with what only a live plan has: mode, target, input, scene and wall times,
  outcome, the plan it replaces, and the whole record as JSON (safety figures included), so the live
  record reads back equal.

All three are written in one transaction (:meth:`ResultStore.add_dynamic_plan`): a killed run keeps every
plan stored before it. The experiment row of a dynamic run is per (paper experiment, input) — ``E1-depth``
with posture E1 and scene type ``dynamic`` — so Table 1 of ``hrieval report`` compares planners on one scene
input, as Fig. 10 does.

The functions here run inside the caller's transaction; :class:`~hrieval.store.db.ResultStore` wraps them.
"""

from __future__ import annotations

import json
import math
import sqlite3
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from hrieval.errors import StoreError
from hrieval.store.records import RunRecord
from hrieval.store.rows import insert_run, json_text, last_rowid, now_iso, run_record, run_row_dict

#: OMPL's planner status values by name (:class:`hrieval.planning.result.PlanStatus`), for plans whose record
#: carries the name only.
STATUS_VALUES: dict[str, int] = {
    "UNKNOWN": 0,
    "INVALID_START": 1,
    "INVALID_GOAL": 2,
    "UNRECOGNIZED_GOAL_TYPE": 3,
    "TIMEOUT": 4,
    "APPROXIMATE": 5,
    "EXACT": 6,
    "CRASH": 7,
    "ABORT": 8,
    "INFEASIBLE": 9,
}

#: The live record's long-format names (``LivePlanRecord.metric_rows``) that a static run has under another
#: name; the others are stored as they are.
LIVE_METRIC_NAMES: dict[str, str] = {
    "time_T": "time",
    "time_ppt": "ppt",
    "time_it": "it",
    "time_st": "st",
    "time_pt": "pt",
    "tcp_length_m": "tcp_length",
}

DYNAMIC_KINDS = ("dynamic", "live")


def experiment_name(experiment: str, input: str) -> str:
    """The experiment row of a dynamic run: one per (paper experiment, scene input), e.g. ``E1-depth``."""
    return f"{experiment}-{input}" if input else experiment


def live_metrics(rows: Iterable[tuple[str, float]], run: RunRecord) -> dict[str, float]:
    """The long-format metrics of a live plan beyond the static ones of ``run`` (:meth:`RunRecord.metrics`),
    from the live record's (name, value) rows, renamed by :data:`LIVE_METRIC_NAMES`."""
    static = run.metrics()
    out: dict[str, float] = {}
    for name, value in rows:
        name = LIVE_METRIC_NAMES.get(name, name)
        if name not in static:
            out[name] = float(value)
    return out


@dataclass(frozen=True)
class DynamicPlan:
    """One plan of a live run as the store keeps it."""

    run: RunRecord
    """The static part: ``run.key`` = (experiment row name, target, planner, execution sequence)."""
    mode: int
    """1: continuous operator tracking, 2: reaching task."""
    target: str
    input: str
    scene_time_s: float
    wall_start: float
    """Unix time the plan started."""
    wall_end: float
    """Unix time its execution ended (or the plan, when not executed)."""
    outcome: str
    """"completed", "stopped" or "not_executed"."""
    replan_of: int | None
    metrics: dict[str, float]
    """Long-format metrics beyond the static ones (:func:`live_metrics`), e.g. min_separation, stops."""
    record: dict[str, Any]
    """The whole live record, JSON-able (the live loop reads it back; the path is in ``run.joint_path``)."""

    @property
    def sequence(self) -> int:
        return self.run.key.run


@dataclass(frozen=True)
class DynamicRunInfo:
    """A ``dynamic_runs`` row: one live run."""

    id: int
    campaign_id: int
    experiment_id: int
    planner_config_id: int
    session_id: int | None
    run_key: str
    """The live loop's run id."""
    kind: str
    experiment: str
    """The paper's experiment (E1..E3); its experiment row is :func:`experiment_name` (experiment, input)."""
    planner: str
    input: str
    seed: int
    state: str
    """running (or killed while running) | finished | interrupted | failed."""
    started_at: str
    finished_at: str | None
    info: dict[str, Any]
    summary: dict[str, Any] | None
    """The run's summary (``LiveSummary.as_dict()``) once it ended; None for a run that was killed."""


def insert_dynamic_run(
    c: sqlite3.Connection,
    *,
    campaign_id: int,
    experiment_id: int,
    planner_config_id: int,
    session_id: int | None,
    run_key: str,
    kind: str,
    experiment: str,
    planner: str,
    input: str,
    seed: int,
    info: dict[str, Any],
    started_at: str | None = None,
) -> int:
    """INSERT a live run; its id. A run key that is stored already is an error (plans are never replaced)."""
    if kind not in DYNAMIC_KINDS:
        raise StoreError(f"unknown dynamic run kind {kind!r}; valid: {', '.join(DYNAMIC_KINDS)}")
    if c.execute("SELECT 1 FROM dynamic_runs WHERE run_key = ?", (run_key,)).fetchone() is not None:
        raise StoreError(f"live run {run_key!r} is stored already; give the new run another run id")
    cur = c.execute(
        "INSERT INTO dynamic_runs (campaign_id, experiment_id, planner_config_id, session_id, run_key, kind, "
        "experiment, planner, input, seed, state, started_at, info) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, "
        "'running', ?, ?)",
        (
            campaign_id,
            experiment_id,
            planner_config_id,
            session_id,
            run_key,
            kind,
            experiment,
            planner,
            input,
            int(seed),
            started_at or now_iso(),
            json_text(info),
        ),
    )
    return last_rowid(cur)


def insert_dynamic_plan(c: sqlite3.Connection, run: DynamicRunInfo, plan: DynamicPlan) -> int:
    """INSERT one plan (runs row, long metrics, dynamic_plans row); the runs row's id."""
    run_id = insert_run(
        c,
        plan.run,
        campaign_id=run.campaign_id,
        experiment_id=run.experiment_id,
        planner_config_id=run.planner_config_id,
        session_id=run.session_id,
        extra_metrics=plan.metrics,
    )
    if run_id is None:
        k = plan.run.key
        raise StoreError(
            f"plan {k.run} of live run {run.run_key!r} collides with a stored run ({k.experiment}, {k.query}, "
            f"{k.planner}, {k.run}) of campaign {run.campaign_id}"
        )
    c.execute(
        "INSERT INTO dynamic_plans (run_id, dynamic_run_id, sequence, mode, target, input, scene_time, wall_start, "
        "wall_end, outcome, replan_of, record) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        (
            run_id,
            run.id,
            plan.sequence,
            int(plan.mode),
            plan.target,
            plan.input,
            float(plan.scene_time_s),
            float(plan.wall_start),
            float(plan.wall_end),
            plan.outcome,
            plan.replan_of,
            record_json(plan.record),
        ),
    )
    return run_id


def finish_dynamic_run(c: sqlite3.Connection, run_id: int, *, summary: dict[str, Any] | None, state: str) -> None:
    """End a live run: its state, end time and summary (``None``: none, e.g. a run cut short)."""
    c.execute(
        "UPDATE dynamic_runs SET state = ?, finished_at = ?, summary = COALESCE(?, summary) WHERE id = ?",
        (state, now_iso(), None if summary is None else record_json(summary), run_id),
    )


#: Safety and stop events of a live run, stored as they happen (a killed run keeps them): one row per event.
#: Created on the first event (``IF NOT EXISTS``), so a database without events is unchanged and older
#: readers ignore the table.
EVENTS_TABLE = """CREATE TABLE IF NOT EXISTS dynamic_events (
    id INTEGER PRIMARY KEY,
    dynamic_run_id INTEGER NOT NULL REFERENCES dynamic_runs(id) ON DELETE CASCADE,
    time REAL NOT NULL,                       -- Unix time of the event
    kind TEXT NOT NULL,                       -- stop | resume | person_stop | ...
    reason TEXT NOT NULL,
    sequence INTEGER,                         -- the plan it stopped, if any
    data TEXT NOT NULL                        -- JSON: the whole event
)"""


@dataclass(frozen=True)
class DynamicEvent:
    """A safety / stop event of a live run (``dynamic_events`` row)."""

    time: float
    """Unix time, seconds."""
    kind: str
    reason: str
    sequence: int | None
    data: dict[str, Any]
    """The whole event as it was given (time, kind and reason included)."""


def insert_dynamic_event(c: sqlite3.Connection, run_id: int, event: dict[str, Any]) -> int:
    """INSERT one event of live run ``run_id`` (a dict with at least ``kind``; ``time`` defaults to now)."""
    if not event.get("kind"):
        raise StoreError(f"a live run's event needs a kind; got {event!r}")
    c.execute(EVENTS_TABLE)
    seq = event.get("sequence")
    cur = c.execute(
        "INSERT INTO dynamic_events (dynamic_run_id, time, kind, reason, sequence, data) VALUES (?, ?, ?, ?, ?, ?)",
        (
            run_id,
            float(event.get("time", time.time())),
            str(event["kind"]),
            str(event.get("reason", "")),
            None if seq is None else int(seq),
            record_json(event),
        ),
    )
    return last_rowid(cur)


def read_dynamic_events(c: sqlite3.Connection, run_id: int) -> list[DynamicEvent]:
    """The events of live run ``run_id`` in the order they were stored (none: the table may not exist)."""
    if c.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'dynamic_events'").fetchone() is None:
        return []
    rows = c.execute(
        "SELECT time, kind, reason, sequence, data FROM dynamic_events WHERE dynamic_run_id = ? ORDER BY id",
        (run_id,),
    ).fetchall()
    return [DynamicEvent(float(r[0]), r[1], r[2], r[3], json.loads(r[4])) for r in rows]


def record_json(obj: Any) -> str:
    """JSON that keeps every float exactly, inf and NaN included (Python's json reads them back)."""
    return json.dumps(obj, sort_keys=True, default=_plain)


def _plain(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, tuple | set | frozenset):
        return list(obj)
    return str(obj)


def _run_info(row: sqlite3.Row) -> DynamicRunInfo:
    return DynamicRunInfo(
        id=row["id"],
        campaign_id=row["campaign_id"],
        experiment_id=row["experiment_id"],
        planner_config_id=row["planner_config_id"],
        session_id=row["session_id"],
        run_key=row["run_key"],
        kind=row["kind"],
        experiment=row["experiment"],
        planner=row["planner"],
        input=row["input"],
        seed=row["seed"],
        state=row["state"],
        started_at=row["started_at"],
        finished_at=row["finished_at"],
        info=json.loads(row["info"]),
        summary=None if row["summary"] is None else json.loads(row["summary"]),
    )


def read_dynamic_run(c: sqlite3.Connection, run_id: int) -> DynamicRunInfo:
    row = c.execute("SELECT * FROM dynamic_runs WHERE id = ?", (run_id,)).fetchone()
    if row is None:
        raise StoreError(f"no live run with id {run_id}")
    return _run_info(row)


def read_dynamic_runs(c: sqlite3.Connection, campaign_id: int) -> list[DynamicRunInfo]:
    rows = c.execute("SELECT * FROM dynamic_runs WHERE campaign_id = ? ORDER BY id", (campaign_id,)).fetchall()
    return [_run_info(r) for r in rows]


def read_dynamic_plans(c: sqlite3.Connection, run_id: int) -> list[DynamicPlan]:
    rows = c.execute(
        "SELECT e.name AS experiment_name, r.*, p.mode AS p_mode, p.target AS p_target, p.input AS p_input, "
        "p.scene_time AS p_scene_time, p.wall_start AS p_wall_start, p.wall_end AS p_wall_end, "
        "p.outcome AS p_outcome, p.replan_of AS p_replan_of, p.record AS p_record "
        "FROM dynamic_plans p JOIN runs r ON r.id = p.run_id JOIN experiments e ON e.id = r.experiment_id "
        "WHERE p.dynamic_run_id = ? ORDER BY p.sequence",
        (run_id,),
    ).fetchall()
    ids = [r["id"] for r in rows]
    extra = _extra_metrics(c, ids)
    out = []
    for row in rows:
        d = {k: v for k, v in zip(row.keys(), tuple(row), strict=True) if not k.startswith("p_")}
        d.pop("experiment_name")
        run = run_record(run_row_dict(d, row["experiment_name"]))
        static = run.metrics()
        out.append(
            DynamicPlan(
                run=run,
                mode=row["p_mode"],
                target=row["p_target"],
                input=row["p_input"],
                scene_time_s=row["p_scene_time"],
                wall_start=row["p_wall_start"],
                wall_end=row["p_wall_end"],
                outcome=row["p_outcome"],
                replan_of=row["p_replan_of"],
                metrics={k: v for k, v in extra.get(row["id"], {}).items() if k not in static},
                record=json.loads(row["p_record"]),
            )
        )
    return out


def _extra_metrics(c: sqlite3.Connection, run_ids: list[int]) -> dict[int, dict[str, float]]:
    out: dict[int, dict[str, float]] = {}
    for start in range(0, len(run_ids), 500):
        chunk = run_ids[start : start + 500]
        marks = ",".join("?" * len(chunk))
        for rid, metric, value in c.execute(
            f"SELECT run_id, metric, value FROM metrics WHERE run_id IN ({marks})", chunk
        ).fetchall():
            out.setdefault(rid, {})[metric] = math.nan if value is None else float(value)
    return out
