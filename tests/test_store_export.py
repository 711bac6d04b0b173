"""Exports: OMPL benchmark logs that OMPL's own statistics script turns into a Planner Arena database;
CSV and Parquet of the long metrics table."""

from __future__ import annotations

import csv
import os
import sqlite3
import subprocess
import sys

import pytest

from _store_util import EXPERIMENTS, PLANNERS, QUERIES, make_db
from hrieval.errors import StoreError
from hrieval.store import export, open_store

RUNS = 3


def _stats_script():
    ompl = pytest.importorskip("ompl")
    path = os.path.join(os.path.dirname(ompl.__file__), "ompl_benchmark_statistics.py")
    if not os.path.isfile(path):
        pytest.skip("the ompl wheel has no ompl_benchmark_statistics.py")
    return path


def test_ompl_logs_parse_into_a_planner_arena_database(tmp_path):
    db = make_db(tmp_path / "r.db", runs=RUNS)
    logs = export(db, fmt="ompl", out=tmp_path / "logs")
    assert sorted(p.name for p in logs) == sorted(f"synthetic_{e}_{q}.log" for e in EXPERIMENTS for q in QUERIES)
    for p in logs:
        for line in p.read_text().splitlines():
            if line.count("; ") >= 10:
                assert line.endswith("; "), "every run line ends in '; '"
    arena = tmp_path / "arena.db"
    proc = subprocess.run(
        [sys.executable, _stats_script(), *map(str, logs), "-d", str(arena)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    conn = sqlite3.connect(arena)
    n_runs = len(EXPERIMENTS) * len(QUERIES) * len(PLANNERS) * RUNS
    assert conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == n_runs  # one row per run
    assert conn.execute("SELECT COUNT(*) FROM experiments").fetchone()[0] == len(EXPERIMENTS) * len(QUERIES)
    # Booleans are integers 0/1 (not the text 'true'), undefined values are NULL.
    assert {r[0] for r in conn.execute("SELECT DISTINCT typeof(solved) FROM runs")} == {"integer"}
    assert conn.execute("SELECT SUM(solved) FROM runs").fetchone()[0] == n_runs - 1
    failed = conn.execute("SELECT solution_length, status, time FROM runs WHERE solved = 0").fetchall()
    assert failed == [(None, 4, 5.0)]
    # Scene type and person posture are experiment parameters; Planner Arena reads columns 12 onwards.
    cols = [c[1] for c in conn.execute("PRAGMA table_info(experiments)")]
    assert {"scene_type", "person_posture", "query", "hrieval_experiment"} <= set(cols[12:])
    assert {r[0] for r in conn.execute("SELECT DISTINCT person_posture FROM experiments")} == set(EXPERIMENTS)
    assert {r[0] for r in conn.execute("SELECT name FROM plannerConfigs")} == {f"geometric_{p}" for p in PLANNERS}
    run_cols = {c[1] for c in conn.execute("PRAGMA table_info(runs)")}
    assert {"time", "simplification_time", "total_time", "solution_length", "solution_clearance", "status"} <= run_cols
    assert conn.execute("SELECT description FROM enums WHERE name = 'status' AND value = 6").fetchone() == (
        "Exact solution",
    )
    conn.close()


def test_planner_arena_loads_the_database_of_the_export(tmp_path):
    """export -> OMPL's ompl_benchmark_statistics.py -> Planner Arena's own loader (PyPI plannerarena)."""
    database = pytest.importorskip("plannerarena.database")
    db = make_db(tmp_path / "r.db", runs=RUNS)
    logs = export(db, fmt="ompl", out=tmp_path / "logs")
    arena = tmp_path / "arena.db"
    proc = subprocess.run(
        [sys.executable, _stats_script(), *map(str, logs), "-d", str(arena)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    data = database.load_database(arena)
    runs = data["runs"]
    assert runs.height == len(EXPERIMENTS) * len(QUERIES) * len(PLANNERS) * RUNS
    assert sorted(data["problem_names"]) == sorted(f"synthetic_{e}_{q}" for e in EXPERIMENTS for q in QUERIES)
    assert set(runs["planner"].cast(str).unique()) == set(PLANNERS)  # geometric_ stripped by Planner Arena
    assert set(runs["experiment"].unique()) == set(data["problem_names"])
    assert {"hrieval experiment", "person posture", "scene type", "query"} <= set(data["parameters"])
    assert set(runs["hrieval experiment"].unique()) == set(EXPERIMENTS)
    assert {"time", "solution length", "solution clearance", "solved", "status"} <= set(data["attributes"])
    per_planner = runs.group_by("planner").len()
    assert set(per_planner["len"]) == {len(EXPERIMENTS) * len(QUERIES) * RUNS}


def test_csv_is_the_long_metrics_table(tmp_path):
    db = make_db(tmp_path / "r.db", runs=RUNS)
    (path,) = export(db, fmt="csv", out=tmp_path / "out")
    assert path.name == "synthetic_metrics.csv"
    with path.open() as f:
        rows = list(csv.DictReader(f))
    with open_store(db, readonly=True) as store:
        n_metrics = store.conn.execute("SELECT COUNT(*) FROM metrics").fetchone()[0]
    assert len(rows) == n_metrics
    assert list(rows[0]) == [
        "campaign",
        "experiment",
        "query",
        "execution_sequence",
        "planner",
        "metric",
        "value",
        "run_id",
    ]
    assert {r["metric"] for r in rows} >= {"time", "ppt", "it", "st", "pt", "length", "smoothness", "clearance"}


def test_parquet_matches_csv(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    db = make_db(tmp_path / "r.db", runs=RUNS)
    (path,) = export(db, fmt="parquet", out=tmp_path / "m.parquet")
    table = pq.read_table(path)
    with open_store(db, readonly=True) as store:
        rows = list(store.metrics_long())
    assert table.num_rows == len(rows)
    assert table.column("value").to_pylist() == [r[6] for r in rows]


def test_bad_format_and_target(tmp_path):
    db = make_db(tmp_path / "r.db", runs=1)
    with pytest.raises(StoreError, match="valid formats: ompl, csv, parquet"):
        export(db, fmt="xlsx", out=tmp_path)  # type: ignore[arg-type]
    with pytest.raises(StoreError, match="does not exist"):
        export(db, fmt="csv", out=tmp_path / "no" / "such.csv")
