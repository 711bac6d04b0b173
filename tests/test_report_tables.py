"""Table 1 of a report: percentage values and TPIx from the planners' per-experiment means (Eq. 5)."""

from __future__ import annotations

import numpy as np
import pytest

from _store_util import EXPERIMENTS, PLANNERS, make_db
from hrieval.metrics import percentage_values, tpix
from hrieval.report import analyse, format_table1
from hrieval.store import open_store


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return make_db(tmp_path_factory.mktemp("report") / "r.db", runs=4)


def test_table1_is_eq5_on_the_means_of_the_solved_runs(db):
    report = analyse(db)
    assert [e.name for e in report.experiments] == list(EXPERIMENTS)
    with open_store(db, readonly=True) as store:
        rows = store.run_rows(store.campaign().id)
    for e in report.experiments:
        means = {}
        for p in PLANNERS:
            solved = [r for r in rows if r["experiment"] == e.name and r["planner"] == p and r["solved"]]
            means[p] = {
                "time": np.mean([r["time_total"] for r in solved]),
                "length": np.mean([r["length"] for r in solved]),
                "clearance": np.mean([r["clearance_mean"] for r in solved]),
                "smoothness": np.mean([r["smoothness"] for r in solved]),
            }
        v, index = percentage_values(means), tpix(means)
        for row in e.table1:
            assert row.v == pytest.approx(v[row.planner])
            assert row.tpix == pytest.approx(index[row.planner])
        # the slowest, longest, roughest planner has V = 1 for those metrics (Table 1's KPIECE row)
        kpiece = next(r for r in e.table1 if r.planner == "KPIECE1")
        assert kpiece.v["time"] == kpiece.v["length"] == kpiece.v["smoothness"] == 1.0
    overall = {r.planner: r for r in report.overall.table1}
    for p in PLANNERS:
        per = [r for e in report.experiments for r in e.table1 if r.planner == p]
        assert overall[p].tpix == pytest.approx(np.mean([r.tpix for r in per]))
        assert overall[p].experiments == len(EXPERIMENTS)


def test_success_rates_and_failures(db):
    report = analyse(db)
    e2 = next(e for e in report.experiments if e.name == "E2")
    rrt = e2.planners["RRT"]
    assert (rrt.runs, rrt.solved) == (8, 7) and rrt.status_counts == {"EXACT": 7, "TIMEOUT": 1}
    low, high = rrt.success.low, rrt.success.high
    assert 0 < low < 7 / 8 < high < 1
    assert report.failures == [("E2", "M1", "RRT", 0, "TIMEOUT", "no solution within 5 s")]


def test_significance_has_effect_sizes_and_holm_adjusted_p(db):
    e1 = analyse(db).experiments[0]
    sig = {s.metric: s for s in e1.significance}
    assert set(sig) >= {"time", "length", "clearance", "smoothness"}
    pairs = sig["length"].pairs
    assert len(pairs) == 3 and all(t.p_holm >= t.comparison.p_value for t in pairs)
    kp = next(t for t in pairs if {t.a, t.b} == {"KPIECE1", "PRM"})
    assert abs(kp.comparison.cliffs_delta) == 1.0 and kp.comparison.magnitude == "large"
    assert sig["length"].kruskal.p_value < 0.05


def test_format_table1_is_the_papers_layout(db):
    text = format_table1(db)
    header = next(line for line in text.splitlines() if line.startswith("Planner"))
    assert header.split()[:6] == [
        "Planner",
        "Time(rel.)",
        "Length(rel.)",
        "Clearance(rel.)",
        "Smoothness(rel.)",
        "TPIx",
    ]
    assert "Experiment E1" in text and "Experiment E2" in text and "Overall" in text
    assert "cannot be recomputed from its own percentage columns" in text
    kpiece = next(line for line in text.splitlines() if line.startswith("KPIECE1"))
    assert kpiece.split()[1:5] == ["1.00", "1.00", "1.00", "1.00"]
    short = format_table1(db, per_experiment=False)
    assert "Experiment E1" not in short and "Overall" in short
