"""The live loop's plans in the result database (schema v2): stored like static runs and read back equal,
one transaction per plan (a killed run keeps what it stored), v1 files migrated without loss (their old
live_* tables copied in), and report / export on a dynamic campaign."""

from __future__ import annotations

import dataclasses
import json
import math
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hrieval.errors import StoreError
from hrieval.live.records import LivePlanRecord
from hrieval.live.safety import PlanSafety
from hrieval.live.storage import StoreSink, read_records, read_runs, to_dynamic_plan
from hrieval.metrics import SafetyFigures
from hrieval.planning.result import PlanStatus
from hrieval.store import SCHEMA_VERSION, open_store
from hrieval.store.dynamic import STATUS_VALUES
from hrieval.store.export import export

V1_SAMPLE = Path(__file__).parent / "data" / "store_v1_sample.sql"
V1_TABLES = ("meta", "sessions", "campaigns", "experiments", "planner_configs", "runs", "metrics")
LEGACY = ("live_runs", "live_plans", "live_metrics")


def _record(seq: int, *, run_id: str = "live-test", status: str = "EXACT", executed: bool = True) -> LivePlanRecord:
    rng = np.random.default_rng(seq)
    solved = status == "EXACT"
    path = np.cumsum(rng.normal(0, 0.05, size=(5 + seq, 6)), axis=0) if solved else None
    fig = SafetyFigures(0.2 + seq / 100, 0.35, 0.1 * seq, seq, 0)
    safety = PlanSafety(fig, None if seq % 2 else fig, 0.2 + seq / 100, math.inf, 1, 0, 0) if executed else None
    return LivePlanRecord(
        run_id=run_id,
        sequence=seq,
        mode=1 if seq == 0 else 2,
        target="track" if seq == 0 else ("left", "right")[seq % 2],
        experiment="E2",
        planner="RRTConnect",
        input="depth",
        seed=100 + seq,
        scene_time_s=0.5 + 7 * seq + 1e-13,
        wall_start=1.7e9 + seq + 0.123456789,
        wall_end=1.7e9 + seq + 0.9,
        start=tuple(float(x) for x in rng.normal(size=6)),
        goal_position=(0.4, 0.1 * seq, 0.2),
        goal_orientation_xyzw=(0.0, 0.7071067811865476, 0.0, 0.7071067811865476),
        status=status,
        reason="" if solved else "no solution within 1 s",
        times_s={"ppt": 0.0123 + seq, "it": 1e-4, "st": 3e-3, "pt": 2e-3, "T": 0.0174 + seq},
        metrics={
            "length": 1.5 + seq,
            "smoothness": 0.02,
            "clearance": 0.11,
            "clearance_min": 0.07,
            "tcp_length_m": 0.3,
            "correct": 1.0,
            "waypoints": float(5 + seq),
        }
        if solved
        else {},  # fmt: skip
        metrics_time_s=0.0021,
        outcome=("completed" if executed else "not_executed") if solved else "not_executed",
        replan_of=seq - 1 if seq == 3 else None,
        trajectory_s=1.25 if solved else 0.0,
        executed_s=1.25 if executed else 0.0,
        parameterize_time_s=0.004,
        scene_updates=37,
        safety=safety,
        path=path,
    )


def _write(db: Path, records: list[LivePlanRecord], *, end: bool = True, **sink_options) -> None:
    sink = StoreSink(db, **sink_options)
    info = {"kind": "live", "experiment": "E2", "planner": "RRTConnect", "input": "depth", "seed": 100,
            "config": {"time_limit_s": 1.0, "planner": "RRTConnect", "iterations": len(records)}}  # fmt: skip
    sink.begin_run(records[0].run_id, info)
    for r in records:
        sink.write(r)
    if end:
        sink.end_run(records[0].run_id, {"run_id": records[0].run_id, "plans": len(records), "scene_update_hz": 99.5})
    sink.close()


def test_status_names_match_the_planning_enum():
    assert {s.name: s.value for s in PlanStatus} == STATUS_VALUES


def test_a_live_run_reads_back_equal_through_the_result_store(tmp_path):
    db = tmp_path / "live.db"
    records = [_record(0), _record(1), _record(2, status="TIMEOUT", executed=False), _record(3)]
    _write(db, records)
    back = read_records(db, "live-test")
    assert back == records  # every field but the path (compare=False) ...
    for a, b in zip(back, records, strict=True):  # ... which is exact too
        assert (a.path is None) == (b.path is None)
        if a.path is not None:
            assert a.path.dtype == np.float64 and np.array_equal(a.path, b.path)
    with open_store(db, readonly=True) as store:
        info = store.campaign()
        assert info.kind == "live" and info.name == "live-test"
        (exp,) = store.experiments(info.id)
        assert (exp.name, exp.posture, exp.scene_type, exp.time_limit) == ("E2-depth", "E2", "dynamic", 1.0)
        (run,) = store.dynamic_runs(info.id)
        assert (run.run_key, run.experiment, run.input, run.planner, run.state) == (
            "live-test", "E2", "depth", "RRTConnect", "finished"
        )  # fmt: skip
        assert run.summary == {"run_id": "live-test", "plans": 4, "scene_update_hz": 99.5}
        plans = store.dynamic_plans(run.id)
        assert [p.sequence for p in plans] == [0, 1, 2, 3] and plans[3].replan_of == 2
        # The static part is a runs row like a campaign's: statuses, the four times, metrics, the path.
        statics = {r.key.run: r for r in store.records(info.id)}
        for rec, plan in zip(records, plans, strict=True):
            r = statics[rec.sequence]
            assert r.key == plan.run.key and (r.key.experiment, r.key.query) == ("E2-depth", rec.target)
            assert (r.status, r.status_name, r.seed) == (PlanStatus[rec.status].value, rec.status, rec.seed)
            assert (r.time_plan_s, r.time_interpolate_s, r.time_simplify_s, r.time_process_s) == tuple(
                rec.times_s[k] for k in ("ppt", "it", "st", "pt")
            )
            assert r.started_at == rec.wall_start and plan.scene_time_s == rec.scene_time_s
            if rec.metrics:
                assert (r.length, r.clearance_mean, r.tcp_length_m) == (
                    rec.metrics["length"], rec.metrics["clearance"], rec.metrics["tcp_length_m"]
                )  # fmt: skip
            assert (plan.mode, plan.target, plan.input, plan.outcome) == (rec.mode, rec.target, "depth", rec.outcome)
        # The paper's long format: execution sequence, planner, metric, value, with the live metrics as rows.
        rows = [tuple(r) for r in store.metrics_long(info.id)]
        by_seq: dict[int, dict[str, float]] = {}
        for _c, experiment, _q, seq, planner, metric, value, _rid in rows:
            assert (experiment, planner) == ("E2-depth", "RRTConnect")
            by_seq.setdefault(seq, {})[metric] = value
        assert by_seq[0]["time"] == pytest.approx(records[0].times_s["T"])
        assert by_seq[1]["mode"] == 2.0 and by_seq[1]["min_separation"] == records[1].safety.figures.min_separation_m
        assert {"ppt", "it", "st", "pt", "solved", "stops", "metrics_time", "trajectory_duration"} <= set(by_seq[0])
        assert "length" not in by_seq[2] and by_seq[2]["solved"] == 0.0
        view = store.conn.execute(
            "SELECT DISTINCT input, mode, target, execution_sequence FROM dynamic_metrics_long ORDER BY 4"
        ).fetchall()
        assert [tuple(v) for v in view] == [("depth", r.mode, r.target, r.sequence) for r in records]


def test_runs_of_a_campaign_share_it_and_a_run_key_is_never_overwritten(tmp_path):
    db = tmp_path / "d.db"
    opts = {"kind": "dynamic", "campaign": "dynamic-1", "campaign_key": "1", "scenario": {"iterations": 2}}
    sink = StoreSink(db, **opts)
    for planner in ("RRT", "PRM"):
        key = f"dyn-{planner}"
        sink.begin_run(key, {"experiment": "E1", "planner": planner, "input": "pointcloud", "seed": 0})
        sink.write(dataclasses.replace(_record(0, run_id=key), planner=planner))
    with pytest.raises(StoreError, match="stored already"):
        sink.begin_run("dyn-RRT", {"experiment": "E1", "planner": "RRT", "input": "pointcloud", "seed": 0})
    sink.close()
    with open_store(db, readonly=True) as store:
        (info,) = store.campaigns()
        assert (info.kind, info.name) == ("dynamic", "dynamic-1")
        assert [r.planner for r in store.dynamic_runs(info.id)] == ["RRT", "PRM"]
        assert len(store.run_rows(info.id)) == 2
        (session,) = store.sessions(info.id)
        # Closed without end_run: the runs were cut short, and so was the session.
        assert session["state"] == "interrupted" and session["runs_recorded"] == 2


def test_a_killed_live_run_keeps_every_plan_it_stored(tmp_path):
    """The writer is SIGKILLed after its second plan: both plans are there, complete, and the run reads
    as a run without a summary (figures from its records)."""
    db = tmp_path / "killed.db"
    script = textwrap.dedent(
        f"""
        import os, signal, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_store_dynamic import _record
        from hrieval.live.storage import StoreSink
        sink = StoreSink({str(db)!r})
        sink.begin_run("live-test", {{"experiment": "E2", "planner": "RRTConnect", "input": "depth", "seed": 0}})
        sink.write(_record(0))
        sink.write(_record(1))
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -9, proc.stderr
    assert read_records(db, "live-test") == [_record(0), _record(1)]
    (run,) = read_runs(db)
    assert run.plans == 2 and run.solved == 2 and "killed" in run.notes[0]
    assert math.isnan(run.scene_update_hz)
    with open_store(db, readonly=True) as store:
        (d,) = store.dynamic_runs(store.campaign().id)
        assert d.state == "running" and d.summary is None
        for seq in (0, 1):  # every long-format row of both plans
            plan = to_dynamic_plan(_record(seq))
            n = store.conn.execute("SELECT COUNT(*) FROM metrics WHERE execution_sequence = ?", (seq,)).fetchone()
            assert n[0] == len(plan.run.metrics()) + len(plan.metrics)


def _v1_file(tmp_path: Path) -> Path:
    db = tmp_path / "v1.db"
    conn = sqlite3.connect(db)
    conn.executescript(V1_SAMPLE.read_text())
    conn.close()
    return db


def _rows(db: Path, table: str) -> list[tuple]:
    conn = sqlite3.connect(db)
    try:
        cols = [r[1] for r in conn.execute(f"PRAGMA table_info({table})")]
        v1_cols = [c for c in cols if not (table == "campaigns" and c == "kind")]
        return sorted(conn.execute(f"SELECT {', '.join(v1_cols)} FROM {table}").fetchall(), key=repr)
    finally:
        conn.close()


def test_a_v1_file_is_migrated_without_loss_and_its_live_tables_copied_in(tmp_path):
    db = _v1_file(tmp_path)
    assert sqlite3.connect(db).execute("PRAGMA user_version").fetchone()[0] == 1
    before = {t: _rows(db, t) for t in V1_TABLES + LEGACY}
    # Read-only, a v1 file is read as it is (nothing written): its static campaign reports.
    with open_store(db, readonly=True) as store:
        assert store.schema_version == 1 and store.campaign().kind == "static"
    with pytest.raises(StoreError, match="hrieval migrate"):
        read_runs(db)
    from hrieval.cli import main

    assert main(["migrate", str(db)]) == 0
    after = {t: _rows(db, t) for t in V1_TABLES + LEGACY}
    for t in V1_TABLES[1:]:  # every row kept as it was (the imported live runs come on top)
        assert set(before[t]) <= set(after[t]), f"rows of {t} changed in the migration"
    for t in LEGACY:
        assert after[t] == before[t]
    meta_before, meta_after = dict(before["meta"]), dict(after["meta"])
    assert meta_after == {**meta_before, "schema_version": str(SCHEMA_VERSION)}
    with open_store(db, readonly=True) as store:
        static, live = store.campaigns()
        assert (static.kind, live.kind, live.name) == ("static", "dynamic", "dynamic-1700000000")
        assert len(store.records(static.id)) == 12  # the static campaign as it was
        (run,) = store.dynamic_runs(live.id)
        assert run.run_key == "dynamic-1700000000-E1-RRTConnect-depth-s0" and run.state == "finished"
        assert run.summary == {"plans": 3, "solved": 2, "run_id": run.run_key, "scene_update_hz": 120.5}
    # The old records, rebuilt from the old row JSON and long metrics: times, metrics, safety figures.
    recs = read_records(db, "dynamic-1700000000-E1-RRTConnect-depth-s0")
    assert [(r.sequence, r.target, r.status, r.outcome, r.replan_of) for r in recs] == [
        (0, "track", "EXACT", "completed", None), (1, "left", "EXACT", "stopped", None),
        (2, "left", "TIMEOUT", "not_executed", 1),
    ]  # fmt: skip
    first = recs[0]
    assert first.times_s == {"ppt": 0.02, "it": 0.001, "st": 0.005, "pt": 0.002, "T": 0.028}
    assert first.metrics["length"] == 0.35 and first.metrics["tcp_length_m"] == 0.11
    assert first.safety == PlanSafety(
        SafetyFigures(0.21, 0.35, 0.125, 1, 0), SafetyFigures(0.19, 0.35, 0.25, 2, 0), 0.21, 0.19, 0, 0, 0
    )
    assert recs[1].safety.measured is None and recs[1].safety.stops == 1 and recs[2].safety is None
    assert recs[0].path.shape == (3, 6) and recs[2].path is None
    # Migrating again, or opening it again, copies nothing twice.
    open_store(db).close()
    with open_store(db, readonly=True) as store:
        assert store.conn.execute("SELECT COUNT(*) FROM dynamic_plans").fetchone()[0] == 3


def test_report_and_export_of_a_dynamic_campaign(tmp_path):
    db = tmp_path / "d.db"
    _write(db, [_record(0), _record(1), _record(2, status="TIMEOUT", executed=False), _record(3)], kind="dynamic",
           campaign="dyn", campaign_key="k")  # fmt: skip
    from hrieval.report import write_report

    paths = write_report(db, tmp_path / "rep")
    assert paths.html.is_file() and "E2-depth" in paths.table1.read_text()
    assert "Dynamic evaluation" in paths.html.read_text() and "dynamic_tpix.png" in paths.html.read_text()
    names = {p.name for p in paths.dynamic}
    assert {"dynamic_tpix.png", "dynamic_safety.csv", "dynamic_summary.json", "dynamic_update_rates.md"} <= names
    summary = json.loads((tmp_path / "rep" / "dynamic_summary.json").read_text())
    assert summary["runs"][0]["plans"] == 4
    (csv_path,) = export(db, fmt="csv", out=tmp_path / "csv")
    lines = csv_path.read_text().splitlines()
    with open_store(db, readonly=True) as store:
        assert len(lines) - 1 == len(list(store.metrics_long()))
    assert any(line.startswith("dyn,E2-depth,right,1,RRTConnect,min_separation,") for line in lines)
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    (pq_path,) = export(db, fmt="parquet", out=tmp_path / "pq")
    assert pq.read_table(pq_path).num_rows == len(lines) - 1
    with pytest.raises(StoreError, match="dynamic campaign.*csv or --format parquet"):
        export(db, fmt="ompl", out=tmp_path / "logs")
