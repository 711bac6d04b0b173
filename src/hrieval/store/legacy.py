"""The live loop's tables of schema v1 (``live_runs``, ``live_plans``, ``live_metrics``), copied into the
dynamic runs of v2 (:mod:`hrieval.store.dynamic`) by the v2 migration; the old tables are left as they were.

The old ``SQLiteSink`` wrote them into ``hrieval.db`` beside (or before) the result database. Each old live
run becomes a ``dynamic_runs`` row, each of its plans a ``runs`` row with its long metrics and a
``dynamic_plans`` row, in campaigns of their kind: the runs of one ``hrieval dynamic`` invocation (run ids
``dynamic-<stamp>-...``) share a campaign, every other run has its own. What the old tables did not keep
stays unknown rather than made up: the planner settings (only the name), the robot (``ur3``, the only one
the live loop had), the experiment's time limit (0 unless the run's info had the loop config). The plan
record is rebuilt from the row's JSON and its metrics rows — times, path metrics and the safety figures,
which the old long format held in full (``penetration_max_m`` was not recorded; it reads as 0).
"""

from __future__ import annotations

import json
import math
import re
import sqlite3
from collections import defaultdict
from datetime import UTC, datetime
from typing import Any

import numpy as np

from hrieval.store.dynamic import (
    STATUS_VALUES,
    DynamicPlan,
    experiment_name,
    insert_dynamic_plan,
    insert_dynamic_run,
    live_metrics,
    read_dynamic_run,
)
from hrieval.store.provenance import config_hash
from hrieval.store.records import RunKey, RunRecord
from hrieval.store.rows import json_text, last_rowid

_TABLES = {
    "live_runs": {"run_id", "kind", "experiment", "planner", "input", "seed", "started", "info", "summary"},
    "live_plans": {"run_id", "sequence", "mode", "target", "record", "path", "status", "outcome"},
    "live_metrics": {"run_id", "sequence", "metric", "value"},
}
_PATH_METRICS = ("length", "smoothness", "clearance", "clearance_min", "tcp_length_m", "correct", "waypoints")
SOURCE = "live_runs/live_plans/live_metrics (the live loop's tables of schema v1)"


def has_live_tables(conn: sqlite3.Connection) -> bool:
    """All three old tables are there with the columns the old sink wrote."""
    for table, needed in _TABLES.items():
        columns = {r[1] for r in conn.execute(f'PRAGMA table_info("{table}")')}
        if not needed <= columns:
            return False
    return True


def import_live_tables(conn: sqlite3.Connection) -> int:
    """Copy the old live runs into the dynamic tables (inside the caller's transaction); runs copied.

    Files without the three tables (or with other columns) are left alone. Runs whose key is stored
    already are skipped, so importing twice copies nothing twice.
    """
    if not has_live_tables(conn):
        return 0
    runs = conn.execute("SELECT * FROM live_runs ORDER BY started, run_id").fetchall()
    metrics: dict[tuple[str, int], list[tuple[str, float]]] = defaultdict(list)
    for rid, seq, metric, value in conn.execute("SELECT run_id, sequence, metric, value FROM live_metrics"):
        metrics[(rid, int(seq))].append((metric, math.nan if value is None else float(value)))
    campaigns: dict[str, int] = {}
    copied = 0
    for run in runs:
        key = str(run["run_id"])
        if conn.execute("SELECT 1 FROM dynamic_runs WHERE run_key = ?", (key,)).fetchone() is not None:
            continue
        plans = conn.execute("SELECT * FROM live_plans WHERE run_id = ? ORDER BY sequence", (key,)).fetchall()
        info = _loads(run["info"]) or {}
        kind = "dynamic" if run["kind"] == "dynamic" else "live"
        group = _group(key, kind)
        if group not in campaigns:
            campaigns[group] = _campaign(conn, group, kind, runs)
        campaign_id = campaigns[group]
        experiment, inp, planner = str(run["experiment"] or ""), str(run["input"] or ""), str(run["planner"] or "")
        started = _iso(run["started"])
        exp_id = _experiment(conn, campaign_id, experiment, inp, info, started)
        planner_id = _planner(conn, planner)
        dyn_id = insert_dynamic_run(
            conn,
            campaign_id=campaign_id,
            experiment_id=exp_id,
            planner_config_id=planner_id,
            session_id=None,
            run_key=key,
            kind=kind,
            experiment=experiment,
            planner=planner,
            input=inp,
            seed=int(run["seed"] or 0),
            info={**info, "imported_from": SOURCE},
            started_at=started,
        )
        dyn = read_dynamic_run(conn, dyn_id)
        for plan in plans:
            insert_dynamic_plan(conn, dyn, _plan(plan, metrics[(key, int(plan["sequence"]))], experiment, inp))
        summary = _loads(run["summary"])
        if summary is not None:
            conn.execute(
                "UPDATE dynamic_runs SET state = 'finished', finished_at = ?, summary = ? WHERE id = ?",
                (started, json.dumps(summary, sort_keys=True), dyn_id),
            )
        copied += 1
    return copied


def _loads(text: str | None) -> Any:
    if text is None:
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return None


def _iso(unix: float | None) -> str:
    if unix is None:
        return datetime.now(UTC).isoformat(timespec="microseconds")
    return datetime.fromtimestamp(float(unix), UTC).isoformat(timespec="microseconds")


def _group(run_key: str, kind: str) -> str:
    """The campaign of an old run: one per ``hrieval dynamic`` invocation (``dynamic-<stamp>-...``)."""
    m = re.match(r"^dynamic-(\d+)-", run_key)
    return f"dynamic-{m.group(1)}" if kind == "dynamic" and m else run_key


def _campaign(conn: sqlite3.Connection, group: str, kind: str, runs: list[sqlite3.Row]) -> int:
    members = [r for r in runs if _group(str(r["run_id"]), "dynamic" if r["kind"] == "dynamic" else "live") == group]
    scenario = _scenario(kind, members)
    digest = config_hash({"imported_live_runs": group})
    row = conn.execute("SELECT id FROM campaigns WHERE config_hash = ?", (digest,)).fetchone()
    if row is not None:
        return int(row[0])
    n_plans = conn.execute(
        f"SELECT COUNT(*) FROM live_plans WHERE run_id IN ({','.join('?' * len(members))})",
        [r["run_id"] for r in members],
    ).fetchone()[0]
    stamps = [r["started"] for r in members if r["started"] is not None]
    created = _iso(min(stamps) if stamps else None)
    updated = _iso(max(stamps) if stamps else None)
    cur = conn.execute(
        "INSERT INTO campaigns (name, config_hash, scenario, source, seed, reuse_roadmap, runs_requested, created_at, "
        "updated_at, kind) VALUES (?, ?, ?, ?, ?, 0, ?, ?, ?, ?)",
        (
            group,
            digest,
            json_text(scenario),
            SOURCE,
            int(min((r["seed"] or 0) for r in members)),
            int(n_plans),
            created,
            updated,
            kind,
        ),
    )
    return last_rowid(cur)


def _scenario(kind: str, members: list[sqlite3.Row]) -> dict[str, Any]:
    """The scenario recorded for an imported campaign: its kind, experiments, inputs and planners."""
    return {
        "kind": kind,
        "imported_from": SOURCE,
        "experiments": sorted({str(r["experiment"]) for r in members}),
        "inputs": sorted({str(r["input"]) for r in members}),
        "planners": [{"planner": p} for p in dict.fromkeys(str(r["planner"]) for r in members)],
    }


def _experiment(
    conn: sqlite3.Connection, campaign_id: int, experiment: str, inp: str, info: dict[str, Any], at: str
) -> int:
    name = experiment_name(experiment, inp)
    row = conn.execute("SELECT id FROM experiments WHERE campaign_id = ? AND name = ?", (campaign_id, name)).fetchone()
    if row is not None:
        return int(row[0])
    config = info.get("config") or {}
    scene = {"input": inp, "imported_from": SOURCE, "placement": config.get("placement")}
    time_limit = float(config.get("time_limit_s", 0.0) or 0.0)
    cur = conn.execute(
        "INSERT INTO experiments (campaign_id, name, scene_type, posture, robot, time_limit, scene, queries, "
        "config_hash, provenance, created_at) VALUES (?, ?, 'dynamic', ?, ?, ?, ?, '[]', ?, '{}', ?)",
        (
            campaign_id,
            name,
            experiment,
            str(info.get("robot", "ur3")),
            time_limit,
            json_text(scene),
            config_hash({"scene": scene, "queries": [], "time_limit": time_limit, "robot": "ur3"}),
            at,
        ),
    )
    return last_rowid(cur)


def _planner(conn: sqlite3.Connection, planner: str) -> int:
    settings = {"label": planner, "planner": planner, "imported_from": SOURCE}
    digest = config_hash(settings)
    row = conn.execute("SELECT id FROM planner_configs WHERE config_hash = ?", (digest,)).fetchone()
    if row is not None:
        return int(row[0])
    cur = conn.execute(
        "INSERT INTO planner_configs (planner, settings, config_hash) VALUES (?, ?, ?)",
        (planner, json_text(settings), digest),
    )
    return last_rowid(cur)


def _plan(row: sqlite3.Row, rows: list[tuple[str, float]], experiment: str, inp: str) -> DynamicPlan:
    """A plan of an old run: its record (the row's JSON, with the times, metrics and safety of its metrics
    rows) and the runs row made from it."""
    record: dict[str, Any] = _loads(row["record"]) or {}
    m = dict(rows)
    times = {k[len("time_") :]: v for k, v in m.items() if k.startswith("time_") and k != "time_below_protective"}
    path_metrics = {k: m[k] for k in _PATH_METRICS if k in m}
    record["times_s"] = times
    record["metrics"] = path_metrics
    record["safety"] = _safety(m)
    path = np.asarray(json.loads(row["path"]), dtype=np.float64) if row["path"] else np.zeros((0, 0))
    status = str(record.get("status", row["status"]))
    planner = str(record.get("planner", ""))
    run = RunRecord(
        key=RunKey(experiment_name(experiment, inp), str(row["target"]), planner, int(row["sequence"])),
        seed=int(record.get("seed", 0)),
        status=STATUS_VALUES.get(status, 0),
        status_name=status,
        reason=str(record.get("reason", "")),
        time_plan_s=times.get("ppt", 0.0),
        time_interpolate_s=times.get("it", 0.0),
        time_simplify_s=times.get("st", 0.0),
        time_process_s=times.get("pt", 0.0),
        length=path_metrics.get("length", math.nan),
        smoothness=path_metrics.get("smoothness", math.nan),
        clearance_mean=path_metrics.get("clearance", math.nan),
        clearance_min=path_metrics.get("clearance_min", math.nan),
        tcp_length_m=path_metrics.get("tcp_length_m", math.nan),
        correct=bool(path_metrics.get("correct", 0.0)),
        waypoints=int(path.shape[0]) if path.size else int(path_metrics.get("waypoints", 0)),
        joint_path=path,
        worker="imported",
        started_at=float(record.get("wall_start", 0.0)),
        wall_s=float(record.get("wall_end", 0.0)) - float(record.get("wall_start", 0.0)),
    )
    return DynamicPlan(
        run=run,
        mode=int(row["mode"]),
        target=str(row["target"]),
        input=inp,
        scene_time_s=float(record.get("scene_time_s", 0.0)),
        wall_start=float(record.get("wall_start", 0.0)),
        wall_end=float(record.get("wall_end", 0.0)),
        outcome=str(row["outcome"]),
        replan_of=record.get("replan_of"),
        metrics={**live_metrics(rows, run), "mode": float(row["mode"])},
        record=record,
    )


def _safety(m: dict[str, float]) -> dict[str, Any] | None:
    """The plan's safety figures from the old long format (present when the plan was executed)."""
    if "stops" not in m:
        return None

    def figures(prefix: str) -> dict[str, Any] | None:
        if f"{prefix}min_separation" not in m:
            return None
        return {
            "min_separation_m": m[f"{prefix}min_separation"],
            "protective_distance_max_m": m[f"{prefix}protective_distance_max"],
            "time_below_protective_s": m[f"{prefix}time_below_protective"],
            "stops": int(m[f"{prefix}ssm_stops"]),
            "replans": int(m.get("replans", 0)),
        }

    true, measured = figures(""), figures("measured_")
    return {
        "figures": true,
        "measured": measured,
        "min_separation_true_m": true["min_separation_m"] if true else math.inf,
        "min_separation_measured_m": measured["min_separation_m"] if measured else math.inf,
        "stops": int(m["stops"]),
        "replans": int(m.get("replans", 0)),
        "collisions": int(m.get("collisions", 0)),
    }
