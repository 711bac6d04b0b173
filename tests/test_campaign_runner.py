"""The campaign runner: records every run once, resumes, survives hanging and crashing workers, fails on a
bad scene before any run starts."""

from __future__ import annotations

import time

import pytest

from hrieval.campaign import load_scenario, loads_scenario, run_campaign
from hrieval.campaign.worker import FAULT_ENV
from hrieval.errors import CampaignError
from hrieval.store import open_store

TINY = """
name: tiny
time_limit: 2.0
planners: [RRTConnect, RRT]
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


def _keys(db):
    with open_store(db, readonly=True) as store:
        rows = store.run_rows(store.campaign().id)
    return [(r["experiment"], r["query"], r["planner"], r["run_index"]) for r in rows], rows


def test_campaign_records_every_run_and_resumes(tmp_path):
    db = tmp_path / "r.db"
    scenario = loads_scenario(TINY, filename="tiny.yaml")
    seen = []
    s = run_campaign(scenario, db_path=db, runs=1, workers=1, progress=seen.append)
    assert (s.runs_total, s.runs_recorded, s.runs_skipped, s.failures) == (4, 4, 0, 0)
    assert seen[0].done == 0 and seen[0].total == 4 and seen[-1].done == 4 and seen[-1].eta_s == 0
    # more runs: only the new ones are run; the first series are kept
    s2 = run_campaign(scenario, db_path=db, runs=2, workers=1)
    assert (s2.runs_recorded, s2.runs_skipped) == (4, 4) and s2.campaign_id == s.campaign_id
    keys, rows = _keys(db)
    assert len(keys) == len(set(keys)) == 8
    assert all(r["status_name"] == "EXACT" and r["waypoints"] >= 10 for r in rows)
    # the same command again runs nothing
    s3 = run_campaign(scenario, db_path=db, runs=2)
    assert (s3.runs_recorded, s3.runs_skipped) == (0, 8)
    with open_store(db, readonly=True) as store:
        info = store.campaign()
        (exp,) = store.experiments(info.id)
        assert exp.posture == "E1" and len(exp.queries[0]["start_joints"]) == 6
        assert exp.provenance["versions"]["ompl"] and exp.provenance["machine"]["cpu_count"]
        assert [x["state"] for x in store.sessions(info.id)] == ["finished", "finished"]


def test_hanging_and_crashing_runs_are_recorded_and_the_campaign_goes_on(tmp_path, monkeypatch):
    monkeypatch.setenv(FAULT_ENV, "crash:RRT:0:M1,hang:RRTConnect:0:M2,raise:RRT:0:M2,spin:RRTConnect:0:M1")
    db = tmp_path / "r.db"
    t0 = time.time()
    s = run_campaign(loads_scenario(TINY, filename="tiny.yaml"), db_path=db, runs=1, workers=2, grace_s=3.0)
    assert s.runs_recorded == 4 and s.failures == 4
    _, rows = _keys(db)
    for r in rows:  # a killed run keeps its real start (it was stored with started_at 0: 1970) and duration
        assert t0 <= r["started_at"] <= time.time(), (r["status_name"], r["started_at"])
        if r["status_name"] == "TIMEOUT":
            assert r["wall_s"] > 2.0  # it ran until the watchdog killed it (3 s idle, or 5 s)
        elif "SIGKILL" in r["reason"]:
            assert r["wall_s"] > 0.0
    by = {(r["query"], r["planner"]): r for r in rows}
    assert by[("M1", "RRT")]["status_name"] == "CRASH"
    assert "killed by SIGKILL" in by[("M1", "RRT")]["reason"]
    assert by[("M2", "RRTConnect")]["status_name"] == "TIMEOUT"  # a deadlock is caught by the idle watchdog
    assert "used no CPU" in by[("M2", "RRTConnect")]["reason"]
    assert by[("M1", "RRTConnect")]["status_name"] == "TIMEOUT"  # a busy hang by the time budget
    assert "time_limit + grace = 5 s" in by[("M1", "RRTConnect")]["reason"]
    assert by[("M2", "RRT")]["status_name"] == "CRASH" and "injected fault" in by[("M2", "RRT")]["reason"]


def test_bad_scene_fails_before_any_run(tmp_path):
    # the start is reachable (IK has solutions) but every solution puts the phone inside the table
    bad = TINY.replace("[0.28, 0.22, 0.45], orientation", "[0.28, 0.22, -0.01], orientation")
    db = tmp_path / "r.db"
    with pytest.raises(CampaignError, match=r"experiment E1.*query M1, start: pose .* no valid IK solution"):
        run_campaign(loads_scenario(bad, filename="bad.yaml"), db_path=db, runs=1, workers=1)
    with open_store(db, readonly=True) as store:
        assert store.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 0


def test_runner_arguments_are_validated(tmp_path):
    scenario = load_scenario("paper_static", check_reach=False)
    with pytest.raises(CampaignError, match="valid executors: dask, local"):
        run_campaign(scenario, db_path=tmp_path / "r.db", executor="ray")  # type: ignore[arg-type]
    with pytest.raises(CampaignError, match="planners: RRT, KPIECE1"):
        run_campaign(scenario, db_path=tmp_path / "r.db", planners=["RRT", "BITstar"])
    with pytest.raises(CampaignError, match="runs must be at least 1"):
        run_campaign(scenario, db_path=tmp_path / "r.db", runs=0)
