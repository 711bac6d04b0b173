"""The result database: schema version, migrations, refusal of foreign files, run round trips."""

from __future__ import annotations

import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from _store_util import make_db, synthetic_record
from hrieval.errors import StoreError
from hrieval.store import SCHEMA_VERSION, open_store
from hrieval.store.schema import MIGRATIONS

DATA = Path(__file__).parent / "data"
GOLDEN = DATA / f"store_schema_v{SCHEMA_VERSION}.sql"


def _ddl(path: Path) -> str:
    conn = sqlite3.connect(path)
    rows = conn.execute(
        "SELECT type, name, sql FROM sqlite_master WHERE sql IS NOT NULL AND name NOT LIKE 'sqlite_%' "
        "ORDER BY type, name"
    ).fetchall()
    conn.close()
    return "\n".join(f"-- {t} {n}\n{sql};" for t, n, sql in rows) + "\n"


def test_new_database_has_the_schema_version_in_the_file(tmp_path):
    db = tmp_path / "r.db"
    with open_store(db) as store:
        assert store.schema_version == SCHEMA_VERSION == max(MIGRATIONS)
    conn = sqlite3.connect(db)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    meta = dict(conn.execute("SELECT key, value FROM meta"))
    assert meta["schema_version"] == str(SCHEMA_VERSION)
    assert meta["application"] == "hrieval"
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    conn.close()


def test_schema_matches_the_golden_file(tmp_path):
    """A schema change must come with a migration and a new golden file (docs/conventions.md, "Code conventions")."""
    db = tmp_path / "r.db"
    open_store(db).close()
    assert _ddl(db) == GOLDEN.read_text(), "schema changed: add a migration, bump SCHEMA_VERSION, update the golden"


def test_released_migrations_are_never_edited(tmp_path):
    """Each version's migrations, applied in turn, give that version's golden file."""
    db = tmp_path / "r.db"
    conn = sqlite3.connect(db)
    for v in sorted(MIGRATIONS):
        for statement in MIGRATIONS[v]:
            statement(conn) if callable(statement) else conn.execute(statement)
        conn.commit()
        golden = DATA / f"store_schema_v{v}.sql"
        assert _ddl(db) == golden.read_text(), f"migration {v} no longer gives {golden.name}"
    conn.close()


def test_reopening_is_idempotent(tmp_path):
    db = tmp_path / "r.db"
    open_store(db).close()
    open_store(db).close()
    with open_store(db, readonly=True) as store:
        assert store.schema_version == SCHEMA_VERSION


def test_foreign_sqlite_file_is_refused(tmp_path):
    db = tmp_path / "other.db"
    conn = sqlite3.connect(db)
    conn.execute("CREATE TABLE runs (id INTEGER)")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="not an hrieval result database"):
        open_store(db)


def test_a_file_the_live_loop_wrote_first_is_accepted(tmp_path):
    db = tmp_path / "hrieval.db"
    conn = sqlite3.connect(db)
    conn.execute("CREATE TABLE live_runs (run_id TEXT PRIMARY KEY)")
    conn.execute("INSERT INTO live_runs VALUES ('x')")
    conn.commit()
    conn.close()
    with open_store(db) as store:
        assert store.schema_version == SCHEMA_VERSION
        assert store.campaigns() == []  # live tables of another shape are left alone, not copied in
        assert [tuple(r) for r in store.conn.execute("SELECT run_id FROM live_runs")] == [("x",)]


def test_newer_schema_is_refused(tmp_path):
    db = tmp_path / "r.db"
    open_store(db).close()
    conn = sqlite3.connect(db)
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="newer than this hrieval"):
        open_store(db)


def test_garbage_and_missing_files_are_refused(tmp_path):
    bad = tmp_path / "bad.db"
    bad.write_bytes(b"this is not a database" * 100)
    with pytest.raises(StoreError, match="not an SQLite database"):
        open_store(bad)
    with pytest.raises(StoreError, match="does not exist"):
        open_store(tmp_path / "missing.db", readonly=True)
    with pytest.raises(StoreError, match="folder"):
        open_store(tmp_path / "no" / "such" / "dir.db")


def test_run_round_trip_is_exact_and_duplicates_are_ignored(tmp_path):
    db = make_db(tmp_path / "r.db", runs=2)
    with open_store(db) as store:
        info = store.campaign()
        records = {r.key: r for r in store.records(info.id)}
        assert len(records) == 2 * 2 * 3 * 2
        ok = synthetic_record("E1", "M1", "KPIECE1", 1)
        got = records[ok.key]
        assert got.comparable() == ok.comparable()
        assert np.array_equal(got.joint_path, ok.joint_path) and got.joint_path.dtype == np.float64
        assert got.extra == ok.extra
        failed = records[synthetic_record("E2", "M1", "RRT", 0, failed=True).key]
        assert failed.status_name == "TIMEOUT" and math.isnan(failed.length) and failed.joint_path.shape[0] == 0
        exp = store.experiments(info.id)[0]
        pid = next(iter(store.planner_settings()))
        assert (
            store.add_run(ok, campaign_id=info.id, experiment_id=exp.id, planner_config_id=pid, session_id=None) is None
        )
        assert len(store.finished_keys(info.id)) == len(records)


def test_long_metrics_table_is_the_papers_format(tmp_path):
    db = make_db(tmp_path / "r.db", runs=1)
    with open_store(db) as store:
        rows = list(store.metrics_long())
    by_run: dict[int, dict[str, float]] = {}
    for campaign, experiment, query, seq, _planner, metric, value, run_id in rows:
        assert campaign == "synthetic" and seq == 0 and experiment in ("E1", "E2") and query in ("M1", "M2")
        by_run.setdefault(run_id, {})[metric] = value
    solved = [m for m in by_run.values() if m["solved"] == 1.0]
    failed = [m for m in by_run.values() if m["solved"] == 0.0]
    assert len(failed) == 1 and set(failed[0]) == {"time", "ppt", "it", "st", "pt", "solved", "correct"}
    for m in solved:
        assert {"time", "ppt", "it", "st", "pt", "length", "smoothness", "clearance", "clearance_min"} <= set(m)
        assert m["time"] == pytest.approx(m["ppt"] + m["it"] + m["st"] + m["pt"])


def test_campaign_lookup_by_id_name_and_hash(tmp_path):
    db = make_db(tmp_path / "r.db", runs=1)
    with open_store(db, readonly=True) as store:
        c = store.campaign()
        assert store.campaign(c.id) == store.campaign("synthetic") == store.campaign(c.config_hash) == c
        with pytest.raises(StoreError, match="campaigns: 1 \\(synthetic"):
            store.campaign("nope")
    empty = tmp_path / "empty.db"
    open_store(empty).close()
    with open_store(empty, readonly=True) as store, pytest.raises(StoreError, match="no campaign"):
        store.campaign()
