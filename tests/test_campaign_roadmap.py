"""Multi-query planners with roadmap reuse: the first query of a scene builds the roadmap, the others reuse
it; construction and query time are recorded apart; an interrupted job is re-run whole."""

from __future__ import annotations

from hrieval.campaign import load_scenario, run_campaign
from hrieval.campaign.jobs import make_jobs
from hrieval.store import open_store
from hrieval.store.schema import transaction


def test_roadmap_jobs_cover_all_queries_of_a_scene():
    scenario = load_scenario("paper_static", check_reach=False).select(experiments=["E1"], planners=["PRM", "RRT"])
    jobs, n = make_jobs(scenario, runs=2, reuse_roadmap=True)
    assert n == 2 * 2 * 2
    prm = [j for j in jobs if j.planner == "PRM"]
    assert len(prm) == 2 and all(j.roadmap_job for j in prm)
    assert [(s.key.query, s.reuse_roadmap) for s in prm[0].runs] == [("M1", False), ("M2", True)]
    assert all(len(j.runs) == 1 and not j.roadmap_job for j in jobs if j.planner == "RRT")


def test_prm_reuses_its_roadmap_and_a_cut_job_is_rerun_whole(tmp_path):
    db = tmp_path / "r.db"
    kw = dict(runs=1, experiments=["E1"], planners=["PRM"], reuse_roadmap=True, workers=1)
    s = run_campaign("paper_static", db_path=db, **kw)
    assert s.runs_recorded == 2
    with open_store(db) as store:
        rows = {r["query"]: r for r in store.run_rows(s.campaign_id)}
        assert rows["M1"]["roadmap"] == "fresh" and rows["M2"]["roadmap"] == "reused"
        metrics = {
            m: v
            for m, v in store.conn.execute("SELECT metric, value FROM metrics WHERE run_id = ?", (rows["M2"]["id"],))
        }
        assert metrics["roadmap_fresh"] == 0.0 and {"construction_time", "query_time"} <= set(metrics)
        with transaction(store.conn) as c:  # as if the campaign had been killed between the two queries
            c.execute("DELETE FROM runs WHERE id = ?", (rows["M2"]["id"],))
    s2 = run_campaign("paper_static", db_path=db, **kw)
    assert (s2.runs_recorded, s2.runs_skipped) == (1, 1)
    with open_store(db, readonly=True) as store:
        after = {r["query"]: r for r in store.run_rows(s.campaign_id)}
    assert after["M1"]["id"] == rows["M1"]["id"]  # kept
    assert after["M2"]["roadmap"] == "reused"  # recorded from a whole re-run of the job, not a fresh roadmap
    # reuse is part of the campaign's identity: the same scenario without it is another campaign
    s3 = run_campaign("paper_static", db_path=db, **{**kw, "reuse_roadmap": False})
    assert s3.campaign_id != s.campaign_id and s3.runs_recorded == 2
