"""The store's columnar reads: ``metric_table`` (what recommend reads) and ``campaign_summaries`` (the dashboard)."""

from __future__ import annotations

import math

import numpy as np

from hrieval.store import open_store
from test_recommend import make_db


def test_metric_table_holds_what_run_rows_and_metrics_long_hold(tmp_path):
    db = make_db(tmp_path / "r.db", runs=6)
    with open_store(db, readonly=True) as store:
        cid = store.campaign().id
        table = store.metric_table(cid)
        rows = store.run_rows(cid)
        long = {(r[7], r[5]): r[6] for r in store.metrics_long(cid)}
        only_e2 = store.metric_table(cid, experiments=["E2"])
    assert table.run_id.tolist() == [r["id"] for r in rows]  # the same runs, in run_rows' order
    assert table.experiment == tuple(r["experiment"] for r in rows)
    assert table.query == tuple(r["query"] for r in rows) and table.planner == tuple(r["planner"] for r in rows)
    assert table.solved.tolist() == [bool(r["solved"]) for r in rows]
    assert table.planner_config_id.tolist() == [r["planner_config_id"] for r in rows]
    assert set(table.metrics) == {m for _, m in long} and list(table.metrics) == sorted(table.metrics)
    for i, run in enumerate(table.run_id):
        for j, m in enumerate(table.metrics):
            stored = long.get((int(run), m))
            assert (math.isnan(table.values[i, j]) and stored is None) or table.values[i, j] == stored
    assert np.isnan(table.column("no_such_metric")).all() and len(table.column("time")) == len(table)
    assert set(only_e2.experiment) == {"E2"} and len(only_e2) == len(table) // 2
    e2 = [i for i, e in enumerate(table.experiment) if e == "E2"]
    np.testing.assert_array_equal(only_e2.values, table.values[e2])


def test_campaign_summaries_count_runs_planners_and_experiments(tmp_path):
    db = make_db(tmp_path / "r.db", runs=6, name="A", digest="a")
    make_db(db, runs=2, experiments=("E3",), configs=("Best",), name="B", digest="b")
    with open_store(db, readonly=True) as store:
        a, b = store.campaign_summaries()
        newest = max(r["id"] for c in store.campaigns() for r in store.run_rows(c.id))
    assert (a.campaign.name, a.runs, a.solved) == ("A", 2 * 2 * 4 * 6, 2 * 2 * 4 * 6 - 2 * 2 * 5)
    assert a.planners == ("Best", "Flaky", "TwinA", "TwinB") and a.experiments == ("E1", "E2")
    assert (b.campaign.name, b.runs, b.solved, b.planners, b.experiments) == ("B", 4, 4, ("Best",), ("E3",))
    assert b.last_run_id == newest and a.last_run_id < b.last_run_id
