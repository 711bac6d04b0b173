"""The SQLite schema of a result database, its version, and the migrations between versions.

One file holds everything (``hrieval.db`` by default): the campaigns, their experiments (scene parameters,
the resolved queries and the provenance of the session that registered them), the planner configs, the
runs (status, seed, the four time parts, the path metrics, the joint and ``tool0`` paths) and the paper's
long metrics table (execution sequence, planner, metric name, metric value). The dynamic evaluation's plans
(the live loop, Algorithm 1) are runs too, of campaigns of kind ``dynamic`` or ``live``, with a
``dynamic_runs`` row per live run and a ``dynamic_plans`` row per plan (:mod:`hrieval.store.dynamic`).

Versions: 1, the static campaigns; 2, the dynamic runs (``campaigns.kind``, ``dynamic_runs``,
``dynamic_plans``, the ``dynamic_metrics_long`` view), and the live loop's old tables of a v1 file
(``live_runs``, ``live_plans``, ``live_metrics``) copied into them, the old tables left as they were.

The schema version is stored twice, in ``PRAGMA user_version`` and in ``meta.schema_version``. Opening a
file applies the migrations from its version up to :data:`SCHEMA_VERSION` in one transaction; a file of a
newer version, or an SQLite file that is not an hrieval database, is refused with a :class:`StoreError`.
To change the schema, append a migration to :data:`MIGRATIONS` and bump :data:`SCHEMA_VERSION`; never edit
a released migration.

Paths are stored as BLOBs of little-endian float64 in row-major order, ``(waypoints, dof)`` for the
joint path and ``(waypoints, 3)`` for the ``tool0`` path (``np.frombuffer(blob, "<f8").reshape(n, -1)``).
"""

from __future__ import annotations

import contextlib
import functools
import os
import sqlite3
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from hrieval.errors import StoreError
from hrieval.store.legacy import import_live_tables
from hrieval.store.rows import now_iso

SCHEMA_VERSION = 3
APPLICATION = "hrieval"

_V1 = (
    """CREATE TABLE meta (
        key TEXT PRIMARY KEY,
        value TEXT NOT NULL
    )""",
    # One row per invocation of a campaign (a resumed campaign has several): where and with what it ran.
    """CREATE TABLE sessions (
        id INTEGER PRIMARY KEY,
        campaign_id INTEGER REFERENCES campaigns(id) ON DELETE CASCADE,
        started_at TEXT NOT NULL,
        finished_at TEXT,
        state TEXT NOT NULL DEFAULT 'running',    -- running | finished | interrupted | failed
        executor TEXT NOT NULL,
        workers INTEGER NOT NULL,
        hostname TEXT NOT NULL,
        provenance TEXT NOT NULL,                 -- JSON: package versions, machine, git commit
        runs_recorded INTEGER NOT NULL DEFAULT 0
    )""",
    """CREATE TABLE campaigns (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL,
        config_hash TEXT NOT NULL UNIQUE,         -- sha256 of the scenario and the options that change results
        scenario TEXT NOT NULL,                   -- JSON of the validated scenario
        source TEXT NOT NULL,                     -- the scenario file's path (or built-in name)
        seed INTEGER NOT NULL,
        reuse_roadmap INTEGER NOT NULL,
        runs_requested INTEGER NOT NULL,
        created_at TEXT NOT NULL,
        updated_at TEXT NOT NULL
    )""",
    """CREATE TABLE experiments (
        id INTEGER PRIMARY KEY,
        campaign_id INTEGER NOT NULL REFERENCES campaigns(id) ON DELETE CASCADE,
        name TEXT NOT NULL,
        scene_type TEXT NOT NULL,                 -- 'static' for campaigns
        posture TEXT NOT NULL,                    -- person posture (E1, E2, E3)
        robot TEXT NOT NULL,
        time_limit REAL NOT NULL,                 -- seconds per run
        scene TEXT NOT NULL,                      -- JSON: person placement, table, attached bodies, grid, pipeline
        queries TEXT NOT NULL,                    -- JSON: per query its start joints (resolved) and goal
        config_hash TEXT NOT NULL,
        provenance TEXT NOT NULL,                 -- JSON of the session that registered the experiment
        created_at TEXT NOT NULL,
        UNIQUE (campaign_id, name)
    )""",
    """CREATE TABLE planner_configs (
        id INTEGER PRIMARY KEY,
        planner TEXT NOT NULL,                    -- OMPL planner name
        settings TEXT NOT NULL,                   -- JSON of the resolved config (every parameter)
        config_hash TEXT NOT NULL UNIQUE
    )""",
    """CREATE TABLE runs (
        id INTEGER PRIMARY KEY,
        campaign_id INTEGER NOT NULL REFERENCES campaigns(id) ON DELETE CASCADE,
        experiment_id INTEGER NOT NULL REFERENCES experiments(id) ON DELETE CASCADE,
        planner_config_id INTEGER NOT NULL REFERENCES planner_configs(id),
        session_id INTEGER REFERENCES sessions(id) ON DELETE SET NULL,
        planner TEXT NOT NULL,                    -- label in the scenario
        query TEXT NOT NULL,
        run_index INTEGER NOT NULL,
        seed INTEGER NOT NULL,
        status INTEGER NOT NULL,                  -- OMPL status enum value
        status_name TEXT NOT NULL,
        reason TEXT NOT NULL,
        solved INTEGER NOT NULL,                  -- 0/1
        correct INTEGER NOT NULL,                 -- 0/1
        time_total REAL NOT NULL,                 -- T = ppt + it + st + pt, seconds
        time_plan REAL NOT NULL,
        time_interpolate REAL NOT NULL,
        time_simplify REAL NOT NULL,
        time_process REAL NOT NULL,
        length REAL,                              -- NULL when there is no path
        smoothness REAL,
        clearance_mean REAL,
        clearance_min REAL,
        tcp_length REAL,
        waypoints INTEGER NOT NULL,
        dof INTEGER NOT NULL,
        joint_path BLOB,
        tcp_path BLOB,
        roadmap TEXT,                             -- fresh | reused | NULL
        extra TEXT NOT NULL,                      -- JSON
        worker TEXT NOT NULL,
        started_at REAL NOT NULL,
        wall_s REAL NOT NULL,
        recorded_at TEXT NOT NULL,
        UNIQUE (experiment_id, query, planner, run_index)
    )""",
    # The paper's long format (§3.4): execution sequence, planner name, metric name, metric value.
    """CREATE TABLE metrics (
        id INTEGER PRIMARY KEY,
        run_id INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
        experiment_id INTEGER NOT NULL REFERENCES experiments(id) ON DELETE CASCADE,
        execution_sequence INTEGER NOT NULL,      -- run index within (experiment, query, planner)
        planner TEXT NOT NULL,
        metric TEXT NOT NULL,
        value REAL,
        UNIQUE (run_id, metric)
    )""",
    "CREATE INDEX runs_by_campaign ON runs (campaign_id, experiment_id, planner)",
    "CREATE INDEX metrics_by_experiment ON metrics (experiment_id, planner, metric)",
    """CREATE VIEW metrics_long AS
        SELECT c.name AS campaign, e.name AS experiment, r.query AS query, m.execution_sequence,
               m.planner, m.metric, m.value, m.run_id, r.campaign_id
        FROM metrics m JOIN runs r ON r.id = m.run_id JOIN experiments e ON e.id = m.experiment_id
        JOIN campaigns c ON c.id = r.campaign_id""",
)


# v2: the live loop's plans are stored like the static runs (hrieval.store.dynamic), and the live loop's own
# tables of v1 (live_runs, live_plans, live_metrics, written next to them by its old SQLiteSink) are copied
# into them; the old tables are kept as they were.
_V2: tuple[str | Callable[[sqlite3.Connection], object], ...] = (
    # static (hrieval bench) | dynamic (hrieval dynamic) | live (hrieval live, hrieval serve)
    "ALTER TABLE campaigns ADD COLUMN kind TEXT NOT NULL DEFAULT 'static'",
    # One row per live run of Algorithm 1 (one experiment, planner and scene input); its plans are runs rows.
    """CREATE TABLE dynamic_runs (
        id INTEGER PRIMARY KEY,
        campaign_id INTEGER NOT NULL REFERENCES campaigns(id) ON DELETE CASCADE,
        experiment_id INTEGER NOT NULL REFERENCES experiments(id) ON DELETE CASCADE,
        planner_config_id INTEGER NOT NULL REFERENCES planner_configs(id),
        session_id INTEGER REFERENCES sessions(id) ON DELETE SET NULL,
        run_key TEXT NOT NULL UNIQUE,             -- the loop's run id
        kind TEXT NOT NULL,                       -- dynamic | live
        experiment TEXT NOT NULL,                 -- the paper's experiment (E1, E2, E3)
        planner TEXT NOT NULL,
        input TEXT NOT NULL,                      -- depth | pointcloud | ground_truth
        seed INTEGER NOT NULL,
        state TEXT NOT NULL DEFAULT 'running',    -- running | finished | interrupted | failed
        started_at TEXT NOT NULL,
        finished_at TEXT,
        info TEXT NOT NULL,                       -- JSON: the loop's resolved config and where it ran
        summary TEXT                              -- JSON: the run's summary (update rates, ...), once it ended
    )""",
    # What only a live plan has, one row per runs row of a dynamic run (runs.query = target,
    # runs.run_index = sequence).
    """CREATE TABLE dynamic_plans (
        run_id INTEGER PRIMARY KEY REFERENCES runs(id) ON DELETE CASCADE,
        dynamic_run_id INTEGER NOT NULL REFERENCES dynamic_runs(id) ON DELETE CASCADE,
        sequence INTEGER NOT NULL,                -- execution sequence within the live run
        mode INTEGER NOT NULL,                    -- 1 operator tracking, 2 reaching task
        target TEXT NOT NULL,                     -- track | left | right | external
        input TEXT NOT NULL,
        scene_time REAL NOT NULL,                 -- scene time the plan was requested, seconds
        wall_start REAL NOT NULL,                 -- Unix time the plan started
        wall_end REAL NOT NULL,                   -- Unix time its execution ended (or the plan, if not executed)
        outcome TEXT NOT NULL,                    -- completed | stopped | not_executed
        replan_of INTEGER,                        -- sequence of the stopped plan this one replaces
        record TEXT NOT NULL,                     -- JSON: the whole plan record, safety figures included
        UNIQUE (dynamic_run_id, sequence)
    )""",
    "CREATE INDEX dynamic_runs_by_campaign ON dynamic_runs (campaign_id, experiment, planner, input)",
    # The paper's long format for the dynamic evaluation: with the live run, input, mode and target.
    """CREATE VIEW dynamic_metrics_long AS
        SELECT c.name AS campaign, d.experiment, d.input, d.run_key, p.sequence AS execution_sequence, p.mode,
               p.target, m.planner, m.metric, m.value, m.run_id, d.campaign_id
        FROM metrics m JOIN dynamic_plans p ON p.run_id = m.run_id JOIN dynamic_runs d ON d.id = p.dynamic_run_id
        JOIN campaigns c ON c.id = d.campaign_id""",
    import_live_tables,
)

# v3: the person's side of a study, from the phone app (hrieval.store.app): one row per app session of an
# anonymous participant, one per repetition of an exercise, next to the plans of the same time.
_V3: tuple[str | Callable[[sqlite3.Connection], object], ...] = (
    """CREATE TABLE app_sessions (
        id INTEGER PRIMARY KEY,
        session_key TEXT NOT NULL UNIQUE,         -- the app's session id
        participant TEXT NOT NULL,                -- anonymous participant id (no name, no e-mail)
        campaign_id INTEGER REFERENCES campaigns(id) ON DELETE SET NULL,  -- the live campaign it ran beside
        started_at REAL NOT NULL,                 -- Unix time
        ended_at REAL,                            -- Unix time; NULL while it runs
        info TEXT NOT NULL DEFAULT '{}'           -- JSON: app version, device, ...
    )""",
    """CREATE TABLE app_repetitions (
        id INTEGER PRIMARY KEY,
        app_session_id INTEGER NOT NULL REFERENCES app_sessions(id) ON DELETE CASCADE,
        exercise TEXT NOT NULL,                   -- e.g. track, left, right
        count INTEGER NOT NULL,                   -- 1, 2, ...: the repetition's number within the exercise
        at REAL NOT NULL,                         -- Unix time the repetition was reported done
        UNIQUE (app_session_id, exercise, count)
    )""",
    "CREATE INDEX app_sessions_by_participant ON app_sessions (participant, started_at)",
)

#: migrations[v] takes a database of version v - 1 to version v: SQL statements, or functions of the
#: connection (inside the migration's transaction) for what SQL alone cannot do.
MIGRATIONS: dict[int, tuple[str | Callable[[sqlite3.Connection], object], ...]] = {1: _V1, 2: _V2, 3: _V3}


class _Cursor(sqlite3.Cursor):
    """A cursor whose SQLite errors are :class:`StoreError` naming the file (a damaged file is bad input).

    A cursor that failed closes itself: a statement left open would keep the connection alive past its
    ``close()`` (SQLite's deferred close), and with it the ``-wal`` / ``-shm`` files.
    """

    def _guard(self, method: Callable[..., Any], *args: Any) -> Any:
        try:
            return method(*args)
        except sqlite3.IntegrityError:
            raise  # a constraint the caller enforces through the schema (a duplicate), not a damaged file
        except (sqlite3.Error, UnicodeDecodeError) as exc:
            with contextlib.suppress(sqlite3.Error):
                self.close()
            raise store_error(self.connection, exc) from None

    def execute(self, *args: Any) -> _Cursor:
        cursor: _Cursor = self._guard(super().execute, *args)
        return cursor

    def executemany(self, *args: Any) -> _Cursor:
        cursor: _Cursor = self._guard(super().executemany, *args)
        return cursor

    def fetchone(self) -> Any:
        return self._guard(super().fetchone)

    def fetchmany(self, *args: Any) -> list[Any]:
        rows: list[Any] = self._guard(super().fetchmany, *args)
        return rows

    def fetchall(self) -> list[Any]:
        rows: list[Any] = self._guard(super().fetchall)
        return rows

    def __next__(self) -> Any:
        return self._guard(super().__next__)


class _Connection(sqlite3.Connection):
    """The store's connection: every statement through :class:`_Cursor`; ``db_path`` names the file."""

    db_path: Path = Path("?")

    def cursor(self, factory: Any = _Cursor) -> Any:  # noqa: D102 - sqlite3's signature
        return super().cursor(factory)

    def execute(self, *args: Any) -> Any:
        return self.cursor().execute(*args)

    def executemany(self, *args: Any) -> Any:
        return self.cursor().executemany(*args)


def _hint(exc: sqlite3.Error) -> str:
    name = getattr(exc, "sqlite_errorname", "")
    text = str(exc)
    if name.startswith(("SQLITE_CORRUPT", "SQLITE_NOTADB")) or "malformed" in text:
        return "the file is damaged or not a result database; restore it from a copy (hrieval never repairs it)"
    if name.startswith("SQLITE_READONLY") or "readonly" in text:
        return (
            "the file cannot be written (permissions, immutable flag or read-only mount); make it writable, "
            "or read it with hrieval report / export"
        )
    if name.startswith("SQLITE_FULL"):
        return "the disk is full; free some space and run the command again (stored runs are kept)"
    if name.startswith(("SQLITE_BUSY", "SQLITE_LOCKED")):
        return "another process holds the database locked for longer than 30 s; try again when it is done"
    if name.startswith(("SQLITE_IOERR", "SQLITE_CANTOPEN")):
        return "the file or its folder is not accessible (deleted, moved, or a disk error)"
    return "the file does not hold what this hrieval expects; restore it from a copy"


def one_line(text: object) -> str:
    """``text`` with its line breaks and runs of blanks as single spaces (SQLite's messages have several)."""
    return " ".join(str(text).split())


def store_error(conn: Any, exc: BaseException) -> StoreError:
    """The one-line :class:`StoreError` for an error reading or writing the database of ``conn``."""
    path = getattr(conn, "db_path", "the result database")
    if isinstance(exc, sqlite3.Error):
        return StoreError(f"result database {path}: {one_line(exc)} ({_hint(exc)})")
    return StoreError(
        f"result database {path} holds a value this hrieval cannot read ({type(exc).__name__}: {one_line(exc)}); "
        "the file is damaged or was written by something else — restore it from a copy"
    )


def _check_header(path: Path) -> None:
    """Refuse a file that is not SQLite, or is shorter than its header says (a truncated copy), before SQLite
    reads it: a damaged file is reported, never written to."""
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(100)
    except OSError as exc:
        raise StoreError(f"cannot read result database {path}: {exc.strerror or exc}") from exc
    if size == 0:
        return  # an empty file is an empty SQLite database
    if size < 100 or not head.startswith(b"SQLite format 3\x00"):
        raise StoreError(
            f"{path} is not an SQLite database (its first bytes are not the SQLite header); "
            "give an hrieval result database (.db written by hrieval bench, live or dynamic)"
        )
    page_size = int.from_bytes(head[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(head[28:32], "big")
    valid_for, changes = head[92:96], head[24:28]
    if valid_for == changes and pages and size < pages * page_size:
        raise StoreError(
            f"result database {path} is truncated ({size} bytes; its header says {pages * page_size}); "
            "restore it from a copy (hrieval never repairs it)"
        )


def _check_access(path: Path, *, readonly: bool) -> None:
    if path.is_dir():
        raise StoreError(
            f"{path} is a folder, not a result database; give the path of a .db file (e.g. {path}/hrieval.db)"
        )
    if readonly:
        if not path.exists():
            raise StoreError(f"result database {path} does not exist; give the path of a file hrieval bench wrote")
        return
    folder = path.parent
    if not folder.exists():
        raise StoreError(f"cannot create result database {path}: folder {folder} does not exist; create it first")
    if not folder.is_dir():
        raise StoreError(f"cannot create result database {path}: {folder} is not a folder")
    if path.exists() and not os.access(path, os.W_OK):
        raise StoreError(
            f"cannot write result database {path}: the file is read-only (permissions, immutable flag or read-only "
            "mount); make it writable, use another --db, or read it with hrieval report / export"
        )
    if not os.access(folder, os.W_OK | os.X_OK):
        raise StoreError(
            f"cannot write result database {path}: folder {folder} is not writable (SQLite keeps its -wal and "
            "-shm files next to the database); use a --db in a writable folder"
        )


def connect(path: str | Path, *, readonly: bool = False, shared: bool = False) -> sqlite3.Connection:
    """Open (and create or migrate, unless ``readonly``) the result database at ``path``.

    WAL journal: readers (a report, the dashboard) never block the campaign's single writer, and a
    committed run survives the writer being killed, even with SIGKILL. A file of an older version opened
    ``readonly`` is read as it is (nothing is written to it; what a later version added reads as absent).
    A reader of a writable file opens it read-write with ``PRAGMA query_only`` so that, as the last
    connection, it removes the ``-wal`` and ``-shm`` files on close (SQLite's ``mode=ro`` leaves them).
    A file that is not SQLite, truncated, foreign, or of a newer schema version is refused with a
    :class:`StoreError` before anything is written to it. ``shared``: the connection may be used from other
    threads than the one that opened it (the caller serialises the calls).
    """
    path = Path(path)
    _check_access(path, readonly=readonly)
    if path.exists():
        _check_header(path)
    query_only = readonly and os.access(path, os.W_OK) and os.access(path.parent, os.W_OK | os.X_OK)
    conn = _open(path, mode_ro=readonly and not query_only, shared=shared)
    try:
        if query_only:
            conn.execute("PRAGMA query_only = ON")
        conn.execute("PRAGMA foreign_keys = ON")
        conn.execute("PRAGMA busy_timeout = 30000")
        version = conn.execute("PRAGMA user_version").fetchone()[0]
        conn.row_factory = sqlite3.Row
        _check_version(conn, path, version, readonly=readonly)
        if not readonly:
            if version > 0:
                _quick_check(conn, path)  # a writer never starts writing into a damaged file
            if version < SCHEMA_VERSION:
                _migrate(conn, version)
            conn.execute("PRAGMA journal_mode = WAL")
            conn.execute("PRAGMA synchronous = NORMAL")
    except BaseException:
        conn.close()
        raise
    return conn


def _open(path: Path, *, mode_ro: bool, shared: bool) -> _Connection:
    """The SQLite connection in autocommit (``mode_ro``: SQLite's read-only URI mode), ``db_path`` set."""
    try:
        if mode_ro:
            conn = sqlite3.connect(
                f"{path.resolve().as_uri()}?mode=ro",
                uri=True,
                timeout=30.0,
                check_same_thread=not shared,
                factory=_Connection,
            )
        else:
            conn = sqlite3.connect(path, timeout=30.0, check_same_thread=not shared, factory=_Connection)
    except sqlite3.Error as exc:
        raise StoreError(f"cannot open result database {path}: {one_line(exc)} ({_hint(exc)})") from exc
    conn.db_path = path
    conn.isolation_level = None  # autocommit; every write goes through transaction()
    return conn


def _check_version(conn: sqlite3.Connection, path: Path, version: int, *, readonly: bool) -> None:
    """Refuse a foreign file, a newer schema, missing tables, and (to a reader) an empty database."""
    _check_application(conn, path, version)
    if version > SCHEMA_VERSION:
        raise StoreError(
            f"{path} has schema version {version}, newer than this hrieval's {SCHEMA_VERSION}; upgrade hrieval"
        )
    if 0 < version <= SCHEMA_VERSION:
        _check_tables(conn, path, version)
    if readonly and version == 0:
        raise StoreError(
            f"{path} holds no hrieval results yet (an empty database); run hrieval bench --db {path}, "
            f"or hrieval migrate {path} to create the schema (version {SCHEMA_VERSION})"
        )


def peek_version(path: str | Path) -> int:
    """The schema version of an existing SQLite file (0 for an empty one), read without writing anything."""
    path = Path(path)
    _check_access(path, readonly=True)
    _check_header(path)
    # Like a reader in connect(): read-write with query_only where it may, so that closing it removes the
    # -wal / -shm files a WAL-mode file gets on opening (mode=ro would leave them behind).
    writable = os.access(path, os.W_OK) and os.access(path.parent, os.W_OK | os.X_OK)
    target, uri = (str(path), False) if writable else (f"{path.resolve().as_uri()}?mode=ro", True)
    try:
        conn = sqlite3.connect(target, uri=uri, timeout=30.0, factory=_Connection)
    except sqlite3.Error as exc:
        raise StoreError(f"cannot open result database {path}: {one_line(exc)} ({_hint(exc)})") from exc
    conn.db_path = path
    try:
        if writable:
            conn.execute("PRAGMA query_only = ON")
        return schema_version(conn)
    finally:
        conn.close()


def close(conn: sqlite3.Connection, *, checkpoint: bool) -> None:
    """Close ``conn``; a writer first checkpoints the WAL into the file, so that nothing is left in ``-wal``."""
    if checkpoint:
        with contextlib.suppress(sqlite3.Error, StoreError):
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.close()


@contextlib.contextmanager
def transaction(conn: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    """``BEGIN IMMEDIATE`` ... ``COMMIT``, or ``ROLLBACK`` on any exception."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    except BaseException:
        if conn.in_transaction:  # SQLite may have rolled back already (a full disk, an I/O error)
            with contextlib.suppress(sqlite3.Error, StoreError):
                conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")


def schema_version(conn: sqlite3.Connection) -> int:
    return int(conn.execute("PRAGMA user_version").fetchone()[0])


def _check_application(conn: sqlite3.Connection, path: Path, version: int) -> None:
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    # The live loop's own tables (its old SQLiteSink, before v2) may be there first in ./hrieval.db.
    foreign = {t for t in tables if not t.startswith(("live_", "sqlite_"))}
    if version == 0 and foreign:
        raise StoreError(
            f"{path} is an SQLite database but not an hrieval result database (tables: {', '.join(sorted(foreign))})"
        )
    if version > 0:
        row = conn.execute("SELECT value FROM meta WHERE key = 'application'").fetchone() if "meta" in tables else None
        if row is None or row[0] != APPLICATION:
            raise StoreError(f"{path} has user_version {version} but is not an hrieval result database")


@functools.cache
def _expected_columns(version: int) -> dict[str, tuple[str, ...]]:
    """Each table's columns in a file of schema ``version`` (from the migrations, in memory)."""
    mem = sqlite3.connect(":memory:")
    try:
        for v in range(1, version + 1):
            for statement in MIGRATIONS[v]:
                statement(mem) if callable(statement) else mem.execute(statement)
        return _columns(mem)
    finally:
        mem.close()


def _columns(conn: sqlite3.Connection) -> dict[str, tuple[str, ...]]:
    names = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
    return {n: tuple(r[1] for r in conn.execute(f'PRAGMA table_info("{n}")')) for n in names}


def _check_tables(conn: sqlite3.Connection, path: Path, version: int) -> None:
    """The hrieval tables of the file have the columns of its schema version (a damaged schema is refused
    before anything is written: SQLite reads the schema as text, and ``quick_check`` does not judge it)."""
    actual = _columns(conn)
    for table, columns in _expected_columns(version).items():
        if actual.get(table) != columns:
            found = ", ".join(actual.get(table, ())) or "missing"
            raise StoreError(
                f"result database {path} has a damaged schema (table {table}: {found}; schema version {version} "
                f"has {', '.join(columns)}); restore it from a copy"
            )


def _quick_check(conn: sqlite3.Connection, path: Path) -> None:
    """``PRAGMA quick_check``: every page readable and well formed (seconds per GB; readers skip it and report
    a damaged page when they reach it)."""
    problems = [one_line(r[0]) for r in conn.execute("PRAGMA quick_check(3)").fetchall()]
    if problems != ["ok"]:
        raise StoreError(
            f"result database {path} is damaged ({'; '.join(problems)}); restore it from a copy (hrieval never "
            "writes to a damaged file)"
        )


def _migrate(conn: sqlite3.Connection, version: int) -> None:
    from hrieval import __version__

    try:
        conn.execute("BEGIN IMMEDIATE")
        # Another process may have migrated it between our read and the lock.
        current = conn.execute("PRAGMA user_version").fetchone()[0]
        for v in range(current + 1, SCHEMA_VERSION + 1):
            for statement in MIGRATIONS[v]:
                if callable(statement):
                    statement(conn)
                else:
                    conn.execute(statement)
            conn.execute(f"PRAGMA user_version = {v}")
        if current == 0:
            conn.executemany(
                "INSERT INTO meta (key, value) VALUES (?, ?)",
                [("application", APPLICATION), ("created_at", now_iso()), ("created_by", __version__)],
            )
        conn.execute(
            "INSERT INTO meta (key, value) VALUES ('schema_version', ?) "
            "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
            (str(SCHEMA_VERSION),),
        )
        conn.execute("COMMIT")
    except (sqlite3.Error, StoreError, ValueError, KeyError, TypeError) as exc:
        if conn.in_transaction:
            with contextlib.suppress(sqlite3.Error, StoreError):
                conn.execute("ROLLBACK")
        raise StoreError(f"cannot migrate the result database to schema version {SCHEMA_VERSION}: {exc}") from exc
