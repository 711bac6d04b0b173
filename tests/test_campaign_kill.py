"""A campaign killed with SIGKILL mid-way loses no recorded run; re-running it completes it with every run
exactly once."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time

from hrieval.campaign import run_campaign
from hrieval.store import open_store

SCENARIO = """
name: killme
time_limit: 0.4
planners: [{planner: RRTstar, termination: time_limit}, RRTConnect]
experiments:
  - name: E1
    person: {posture: E1}
    queries:
      - name: M1
        start: {position: [0.28, 0.22, 0.45], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
        goal: {position: [0.28, -0.22, 0.45], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
      - name: M2
        start: {position: [0.22, -0.15, 0.15], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
        goal: {position: [0.25, 0.15, 0.50], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
"""
RUNS = 4
TOTAL = 2 * 2 * RUNS


def _count(db) -> int:
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            return conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            conn.close()
    except sqlite3.Error:
        return 0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is gone for our purpose
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


def test_sigkill_mid_campaign_then_resume_runs_everything_exactly_once(tmp_path):
    scenario = tmp_path / "killme.yaml"
    scenario.write_text(SCENARIO)
    db = tmp_path / "r.db"
    code = (
        "from hrieval.campaign import run_campaign; "
        f"run_campaign({str(scenario)!r}, db_path={str(db)!r}, runs={RUNS}, workers=1)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while _count(db) < 3:
        assert proc.poll() is None, f"campaign ended early: {proc.stderr.read().decode()}"
        assert time.monotonic() < deadline, "campaign recorded nothing within 120 s"
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL

    with open_store(db, readonly=True) as store:
        info = store.campaign()
        before = {
            (r["query"], r["planner"], r["run_index"]): (r["id"], r["recorded_at"]) for r in store.run_rows(info.id)
        }
        workers = {int(r["worker"].split(":")[1]) for r in store.run_rows(info.id)}
        (session,) = store.sessions(info.id)
    assert 3 <= len(before) < TOTAL, "the kill should land mid-campaign"
    assert session["state"] == "running" and session["finished_at"] is None
    # the orphaned worker notices its parent is gone and exits
    t0 = time.monotonic()
    while any(_alive(pid) for pid in workers) and time.monotonic() - t0 < 30:
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in workers)

    summary = run_campaign(scenario, db_path=db, runs=RUNS, workers=1)
    assert summary.runs_recorded == TOTAL - len(before) and summary.runs_skipped == len(before)
    with open_store(db, readonly=True) as store:
        rows = store.run_rows(info.id)
        n_metrics = store.conn.execute("SELECT COUNT(DISTINCT run_id) FROM metrics").fetchone()[0]
    keys = [(r["query"], r["planner"], r["run_index"]) for r in rows]
    assert len(keys) == len(set(keys)) == TOTAL  # every run exactly once
    assert n_metrics == TOTAL  # and each with its metrics
    after = {(r["query"], r["planner"], r["run_index"]): (r["id"], r["recorded_at"]) for r in rows}
    assert all(after[k] == v for k, v in before.items())  # finished runs were kept, not redone
