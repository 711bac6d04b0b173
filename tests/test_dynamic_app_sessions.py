"""App sessions and repetitions stored in the result database beside the plans, read back, and shown on the
dashboard (schema v3)."""

from __future__ import annotations

import sqlite3

import pytest

from hrieval.errors import StoreError
from hrieval.store import open_store
from hrieval.store.app import add_repetition, end_app_session, read_app_sessions, start_app_session


def test_app_sessions_and_repetitions_are_stored_and_read_back(tmp_path):
    db = tmp_path / "r.db"
    start_app_session(db, session_key="s-1", participant="P07", started_at=1000.0, info={"app": "0.3"})
    for k, (ex, n) in enumerate([("left", 1), ("right", 1), ("left", 2), ("right", 2)]):
        add_repetition(db, session_key="s-1", exercise=ex, count=n, at=1001.0 + k)
    end_app_session(db, session_key="s-1", ended_at=1010.0)
    start_app_session(db, session_key="s-2", participant="P08", started_at=2000.0)
    got = read_app_sessions(db)
    assert [s.session_key for s in got] == ["s-1", "s-2"]
    s = got[0]
    assert s.participant == "P07" and s.started_at == 1000.0 and s.ended_at == 1010.0 and s.info == {"app": "0.3"}
    assert [(r.exercise, r.count, r.at) for r in s.repetitions] == [
        ("left", 1, 1001.0), ("right", 1, 1002.0), ("left", 2, 1003.0), ("right", 2, 1004.0)
    ]  # fmt: skip
    assert s.counts() == {"left": 2, "right": 2}
    assert got[1].ended_at is None and got[1].repetitions == ()
    assert [x.session_key for x in read_app_sessions(db, participant="P08")] == ["s-2"]


def test_a_repetition_is_stored_once_and_bad_input_is_refused(tmp_path):
    db = tmp_path / "r.db"
    start_app_session(db, session_key="s", participant="anon-1", started_at=5.0)
    add_repetition(db, session_key="s", exercise="left", count=1, at=6.0)
    with pytest.raises(StoreError, match="already stored"):
        add_repetition(db, session_key="s", exercise="left", count=1, at=7.0)
    with pytest.raises(StoreError, match="already"):
        start_app_session(db, session_key="s", participant="anon-1", started_at=5.0)
    with pytest.raises(StoreError, match="anonymous"):
        start_app_session(db, session_key="t", participant="jane.doe@example.org", started_at=5.0)
    with pytest.raises(StoreError, match="anonymous"):
        start_app_session(db, session_key="t", participant="Jane Doe", started_at=5.0)
    with pytest.raises(StoreError, match="no app session"):
        add_repetition(db, session_key="nope", exercise="left", count=1, at=6.0)
    with pytest.raises(StoreError, match="integer >= 1"):
        add_repetition(db, session_key="s", exercise="left", count=0, at=6.0)
    with pytest.raises(StoreError, match="Unix time"):
        add_repetition(db, session_key="s", exercise="left", count=2, at=float("nan"))
    assert [len(s.repetitions) for s in read_app_sessions(db)] == [1]  # nothing lost, nothing added


def test_a_v2_database_is_migrated_keeping_its_plans(tmp_path):
    from hrieval.store.schema import MIGRATIONS, SCHEMA_VERSION

    db = tmp_path / "old.db"
    conn = sqlite3.connect(db)
    for v in (1, 2):
        for st in MIGRATIONS[v]:
            st(conn) if callable(st) else conn.execute(st)
    conn.execute("INSERT INTO meta (key, value) VALUES ('application', 'hrieval'), ('schema_version', '2')")
    conn.execute("PRAGMA user_version = 2")
    conn.commit()
    conn.close()
    start_app_session(db, session_key="s", participant="P1", started_at=1.0)
    with open_store(db, readonly=True) as store:
        assert store.schema_version == SCHEMA_VERSION == 3
    assert read_app_sessions(db)[0].participant == "P1"


def test_the_dashboard_listing_shows_the_app_sessions(tmp_path):
    from pathlib import Path

    from hrieval.server.dashboard import campaigns_listing

    db = tmp_path / "r.db"
    start_app_session(db, session_key="s-1", participant="P07", started_at=1000.0)
    for n in (1, 2):
        add_repetition(db, session_key="s-1", exercise="left", count=n, at=1000.0 + n)
    add_repetition(db, session_key="s-1", exercise="right", count=1, at=1005.0)
    start_app_session(db, session_key="s-2", participant="P08", started_at=2000.0)
    listing = campaigns_listing(db_path=db, report_dir=None)
    assert listing["errors"] == []
    assert [s["session_key"] for s in listing["app_sessions"]] == ["s-2", "s-1"]  # newest first
    s1 = listing["app_sessions"][1]
    assert s1["participant"] == "P07" and s1["repetitions"] == 3 and s1["counts"] == {"left": 2, "right": 1}
    assert s1["ended_at"] is None
    static = Path(__import__("hrieval.server", fromlist=["x"]).__file__).parent / "static"
    assert 'id="app-sessions"' in (static / "index.html").read_text()
    assert "renderAppSessions(Array.isArray(listing.app_sessions)" in (static / "js" / "dashboard.js").read_text()
    # A database of schema v2 (no app tables): no sessions, no error.
    old = tmp_path / "old.db"
    sqlite3.connect(old).close()
    assert campaigns_listing(db_path=old, report_dir=None)["app_sessions"] == []
