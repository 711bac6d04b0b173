"""A dynamic campaign killed by SIGKILL mid-way and resumed: finished runs are not run again, the cut-off run
is redone from its start, and every plan is stored once."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import pytest

SCRIPT = textwrap.dedent(
    """
    import sys
    from hrieval.live.dynamic import DynamicCampaign, run_dynamic
    c = DynamicCampaign(experiments=("E1",), planners=("RRTConnect", "RRT", "PRM"), inputs=("ground_truth",),
                        iterations=3)
    run_dynamic(db_path=sys.argv[1], out_dir=sys.argv[2], campaign=c, resume=sys.argv[3] == "resume",
                progress=lambda label, done, total: print(f"[{done}/{total}] {label}", flush=True))
    print("DONE", flush=True)
    """
)


def _plans(db):
    conn = sqlite3.connect(db)
    rows = conn.execute(
        "SELECT d.run_key, p.sequence, p.wall_start, d.state FROM dynamic_plans p "
        "JOIN dynamic_runs d ON d.id = p.dynamic_run_id ORDER BY d.run_key, p.sequence"
    ).fetchall()
    runs = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    campaigns = conn.execute("SELECT COUNT(*) FROM campaigns WHERE kind = 'dynamic'").fetchone()[0]
    conn.close()
    return rows, runs, campaigns


@pytest.mark.slow
def test_a_killed_dynamic_campaign_resumes_and_stores_each_plan_once(tmp_path):
    db, out = tmp_path / "d.db", tmp_path / "rep"
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(db), str(out), "new"], stdout=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        for line in proc.stdout:  # kill once the first run finished and the second has stored a plan
            if line.startswith("[1/3]"):
                break
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            rows, _, _ = _plans(db)
            if any("RRT-" in r[0] and r[3] == "running" for r in rows):
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
        proc.stdout.close()
    before, _, _ = _plans(db)
    first = {(k, s): w for k, s, w, st in before if st == "finished"}
    assert len(first) == 3 and any(st == "running" for *_, st in before)  # one finished, one cut off
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(db), str(out), "resume"], capture_output=True, text=True,
                       timeout=900)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "[1/3] E1 RRTConnect ground_truth (stored)" in r.stdout
    after, runs, campaigns = _plans(db)
    keys = [(k, s) for k, s, _, _ in after]
    assert len(keys) == len(set(keys)) == 9 == runs  # 3 runs x 3 plans, each stored once, no orphan plan
    assert campaigns == 1
    assert all(st == "finished" for *_, st in after)
    assert {(k, s): w for k, s, w, _ in after if (k, s) in first} == first  # the finished run was not run again
    assert (out / "dynamic_summary.json").exists()


def test_resume_without_a_stored_campaign_is_refused(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "dynamic", "--resume", "--db", str(tmp_path / "none.db"),
         "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2 and "no dynamic campaign" in r.stderr and len(r.stderr.strip().splitlines()) == 1
