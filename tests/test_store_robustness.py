"""A result database that is damaged, foreign, newer, unwritable or a folder: every command that reads it
ends with one line naming the problem (exit 2), and never changes the file (issues 11 and 16)."""

from __future__ import annotations

import contextlib
import os
import sqlite3
import subprocess
from pathlib import Path

import pytest

from _store_util import make_db
from hrieval.cli import main
from hrieval.errors import StoreError
from hrieval.store import SCHEMA_VERSION, open_store
from hrieval.store.db import migrate_store
from hrieval.store.schema import peek_version


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def damaged(kind: str, folder: Path) -> Path:
    """A file of one of the four kinds of bad database the issues name."""
    db = folder / f"{kind}.db"
    if kind == "truncated":
        make_db(db, runs=2)
        data = db.read_bytes()
        db.write_bytes(data[: len(data) // 2])
    elif kind == "random":
        db.write_bytes(os.urandom(8192))
    elif kind == "foreign":
        conn = sqlite3.connect(db)
        conn.execute("CREATE TABLE runs (id INTEGER, name TEXT)")
        conn.execute("INSERT INTO runs VALUES (1, 'not ours')")
        conn.commit()
        conn.close()
    elif kind == "newer":
        make_db(db, runs=1)
        conn = sqlite3.connect(db)
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
        conn.commit()
        conn.close()
    elif kind == "middle":  # a page in the middle overwritten: only a full read (or quick_check) sees it
        make_db(db, runs=2)
        data = bytearray(db.read_bytes())
        page = int.from_bytes(data[16:18], "big")
        mid = (len(data) // page // 2) * page
        data[mid : mid + page] = os.urandom(page)
        db.write_bytes(bytes(data))
    else:
        raise ValueError(kind)
    return db


KINDS = ("truncated", "random", "foreign", "newer")
COMMANDS = {
    "report": lambda db, tmp: ["report", str(db), "--out", str(tmp / "rep")],
    "export-csv": lambda db, tmp: ["export", str(db), "--format", "csv", "--out", str(tmp / "logs")],
    "export-ompl": lambda db, tmp: ["export", str(db), "--out", str(tmp / "logs")],
    "bench": lambda db, tmp: ["bench", "--db", str(db), "--quick", "--no-progress", "--no-report"],
    "migrate": lambda db, tmp: ["migrate", str(db)],
}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_bad_database_gives_one_line_and_is_never_modified(tmp_path, capsys, kind, command):
    folder = tmp_path / "db"
    folder.mkdir()
    db = damaged(kind, folder)
    before = _snapshot(folder)
    code = main(COMMANDS[command](db, tmp_path))
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("hrieval: error: ") and "\n" not in err, err
    assert str(db) in err
    assert _snapshot(folder) == before  # same bytes, and no -wal / -shm / lock file left next to it


def test_a_page_damaged_in_the_middle_is_refused_before_a_writer_writes(tmp_path):
    db = damaged("middle", tmp_path)
    before = db.read_bytes()
    with pytest.raises(StoreError, match="damaged|malformed"):
        open_store(db)
    assert db.read_bytes() == before


def test_unwritable_folder_names_the_folder_not_a_bad_file(tmp_path, capsys):
    folder = tmp_path / "locked"
    folder.mkdir()
    if subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not available here")
    try:
        code = main(["bench", "--db", str(folder / "r.db"), "--quick", "--no-progress"])
        err = capsys.readouterr().err.strip()
    finally:
        subprocess.run(["chattr", "-i", str(folder)], check=True)
    assert code == 2 and "\n" not in err
    assert "folder" in err and "not writable" in err and "not an SQLite database" not in err


def test_immutable_database_refuses_bench_in_one_line_and_report_still_reads_it(tmp_path, capsys):
    db = make_db(tmp_path / "r.db", runs=2)
    if subprocess.run(["chattr", "+i", str(db)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not available here")
    try:
        before = db.read_bytes()
        code = main(["bench", "--db", str(db), "--quick", "--no-progress", "--no-report"])
        err = capsys.readouterr().err.strip()
        assert code == 2 and "\n" not in err and "read-only" in err, err
        assert main(["report", str(db), "--out", str(tmp_path / "rep")]) == 0
        assert "E1" in capsys.readouterr().out
        assert db.read_bytes() == before
    finally:
        subprocess.run(["chattr", "-i", str(db)], check=True)
        for leftover in (tmp_path / "r.db-wal", tmp_path / "r.db-shm"):  # mode=ro readers may leave them
            with contextlib.suppress(FileNotFoundError):
                leftover.unlink()


def test_report_on_a_folder_says_it_is_a_folder(tmp_path, capsys):
    (tmp_path / "results").mkdir()
    assert main(["report", str(tmp_path / "results")]) == 2
    err = capsys.readouterr().err
    assert "is a folder" in err and "does not exist" not in err


def test_migrate_creates_the_schema_of_an_empty_file_and_refuses_a_missing_one(tmp_path, capsys):
    empty = tmp_path / "empty.db"
    empty.touch()
    assert main(["migrate", str(empty)]) == 0
    assert f"schema version 0 -> {SCHEMA_VERSION}" in capsys.readouterr().out
    assert migrate_store(empty) == (SCHEMA_VERSION, SCHEMA_VERSION)
    assert main(["migrate", str(tmp_path / "missing.db")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "writable once" not in err
    assert not (tmp_path / "missing.db").exists()


def test_readers_and_writers_leave_no_wal_or_shm_file(tmp_path):
    db = make_db(tmp_path / "r.db", runs=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.db"]
    with open_store(db, readonly=True) as store:
        assert store.campaign().name == "synthetic"
        with pytest.raises(StoreError, match="readonly|read-only"):  # a reader is read-only (query_only)
            store.conn.execute("DELETE FROM runs")
    with open_store(db) as store:
        store.begin_session(executor="local", workers=1, provenance={})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.db"]


def test_reading_the_version_of_a_wal_file_leaves_no_side_files(tmp_path):
    # migrate reads the version first; on a WAL-mode file a mode=ro connection leaves -wal / -shm behind,
    # which a damaged file's refused migrate then left next to it (found by the slow database fuzz test).
    db = tmp_path / "w.db"
    conn = sqlite3.connect(db)
    conn.execute("PRAGMA journal_mode = WAL")
    conn.execute("CREATE TABLE t (x)")
    conn.execute("PRAGMA user_version = 3")
    conn.commit()
    conn.close()
    before = db.read_bytes()
    assert peek_version(db) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.db"]
    assert db.read_bytes() == before


def test_a_deleted_database_is_noticed_by_the_writer(tmp_path):
    folder = tmp_path / "gone"
    folder.mkdir()
    db = make_db(folder / "r.db", runs=1)
    with open_store(db) as store:
        store.check_file()
        for p in folder.iterdir():
            p.unlink()
        folder.rmdir()
        with pytest.raises(StoreError, match="was deleted"):
            store.check_file()
