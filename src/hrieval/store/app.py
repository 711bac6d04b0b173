"""The person's side of a study in the result database: app sessions and the repetitions of each exercise
(schema v3, tables ``app_sessions`` and ``app_repetitions``), beside the robot's plans, so a study's report
can put the person's task next to the planners' metrics.

A participant is an anonymous id (letters, digits, ``-``, ``_``, ``.``; 1–64 characters): a name or an
e-mail address is refused. Times are Unix seconds. A repetition is (exercise, count): the count-th time
the exercise was reported done in the session; storing the same one twice is refused, so a resumed app
cannot count a repetition twice.
"""

from __future__ import annotations

import json
import math
import re
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrieval.errors import StoreError
from hrieval.store.db import open_store
from hrieval.store.schema import transaction

PARTICIPANT_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
EXERCISE_RE = re.compile(r"^[A-Za-z0-9_ .-]{1,64}$")


@dataclass(frozen=True)
class Repetition:
    exercise: str
    count: int
    at: float
    """Unix time it was reported done."""


@dataclass(frozen=True)
class AppSession:
    session_key: str
    participant: str
    started_at: float
    ended_at: float | None
    campaign_id: int | None = None
    info: dict[str, Any] = field(default_factory=dict)
    repetitions: tuple[Repetition, ...] = ()

    def counts(self) -> dict[str, int]:
        """exercise → repetitions stored."""
        out: dict[str, int] = {}
        for r in self.repetitions:
            out[r.exercise] = out.get(r.exercise, 0) + 1
        return out

    def as_dict(self) -> dict[str, Any]:
        return {
            "session_key": self.session_key,
            "participant": self.participant,
            "started_at": self.started_at,
            "ended_at": self.ended_at,
            "campaign_id": self.campaign_id,
            "info": self.info,
            "counts": self.counts(),
            "repetitions": [r.__dict__ for r in self.repetitions],
        }


def _time(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v >= 0):
        raise StoreError(f"{name} must be a Unix time in seconds (a finite number >= 0); got {value!r}")
    return v


def _check(name: str, value: str, pattern: re.Pattern[str], accepted: str) -> str:
    if not isinstance(value, str) or not pattern.match(value):
        raise StoreError(f"{name} {value!r} is not accepted; accepted: {accepted}")
    return value


def start_app_session(
    db_path: str | Path,
    *,
    session_key: str,
    participant: str,
    started_at: float,
    campaign_id: int | None = None,
    info: dict[str, Any] | None = None,
) -> None:
    """Store a new app session (refused when ``session_key`` is already stored)."""
    _check("session key", session_key, PARTICIPANT_RE, "1-64 letters, digits, '-', '_' or '.'")
    _check("participant id", participant, PARTICIPANT_RE, "an anonymous id of 1-64 letters, digits, '-', '_' or '.'")
    t = _time("started_at", started_at)
    with open_store(db_path) as store, transaction(store.conn) as c:
        try:
            c.execute(
                "INSERT INTO app_sessions (session_key, participant, campaign_id, started_at, info) "
                "VALUES (?, ?, ?, ?, ?)",
                (session_key, participant, campaign_id, t, json.dumps(info or {}, sort_keys=True)),
            )
        except sqlite3.IntegrityError as exc:
            raise StoreError(f"app session {session_key!r} is already stored ({exc})") from None


def _session_id(conn: sqlite3.Connection, session_key: str) -> int:
    row = conn.execute("SELECT id FROM app_sessions WHERE session_key = ?", (session_key,)).fetchone()
    if row is None:
        raise StoreError(f"no app session {session_key!r} is stored; start it first")
    return int(row[0])


def add_repetition(db_path: str | Path, *, session_key: str, exercise: str, count: int, at: float) -> None:
    """Store repetition ``count`` (≥ 1) of ``exercise`` in the session (refused when already stored)."""
    _check("exercise", exercise, EXERCISE_RE, "1-64 letters, digits, spaces, '-', '_' or '.'")
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise StoreError(f"a repetition count must be an integer >= 1; got {count!r}")
    t = _time("at", at)
    with open_store(db_path) as store, transaction(store.conn) as c:
        sid = _session_id(c, session_key)
        try:
            c.execute(
                "INSERT INTO app_repetitions (app_session_id, exercise, count, at) VALUES (?, ?, ?, ?)",
                (sid, exercise, count, t),
            )
        except sqlite3.IntegrityError:
            raise StoreError(
                f"repetition {count} of {exercise!r} is already stored for app session {session_key!r}"
            ) from None


def end_app_session(db_path: str | Path, *, session_key: str, ended_at: float) -> None:
    t = _time("ended_at", ended_at)
    with open_store(db_path) as store, transaction(store.conn) as c:
        sid = _session_id(c, session_key)
        c.execute("UPDATE app_sessions SET ended_at = ? WHERE id = ?", (t, sid))


def read_app_sessions(db_path: str | Path, *, participant: str | None = None) -> list[AppSession]:
    """The stored app sessions (oldest first) with their repetitions (in the order they were done); none in a
    file of schema version < 3."""
    with open_store(db_path, readonly=True) as store:
        if store.schema_version < 3:  # a file of an older schema opened read-only has no app tables
            return []
        conn = store.conn
        q = "SELECT id, session_key, participant, started_at, ended_at, campaign_id, info FROM app_sessions"
        args: tuple = ()
        if participant is not None:
            q += " WHERE participant = ?"
            args = (participant,)
        out = []
        for sid, key, who, t0, t1, camp, info in conn.execute(q + " ORDER BY started_at, id", args).fetchall():
            reps = tuple(
                Repetition(e, int(n), float(at))
                for e, n, at in conn.execute(
                    "SELECT exercise, count, at FROM app_repetitions WHERE app_session_id = ? ORDER BY at, id",
                    (sid,),
                )
            )
            out.append(AppSession(key, who, float(t0), None if t1 is None else float(t1), camp, json.loads(info), reps))
        return out
