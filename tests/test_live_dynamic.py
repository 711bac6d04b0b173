"""The dynamic campaign on a tiny grid: stored, reported (Fig. 10-style figure, update-rate table)."""

import json
import sqlite3

import pytest

from hrieval.live.dynamic import DynamicCampaign, run_dynamic


def test_tiny_dynamic_campaign_writes_the_report(tmp_path):
    c = DynamicCampaign(experiments=("E1",), planners=("RRTConnect", "RRT"), inputs=("ground_truth",), iterations=3)
    seen = []
    s = run_dynamic(db_path=str(tmp_path / "d.db"), out_dir=str(tmp_path / "rep"), campaign=c,
                    progress=lambda label, done, total: seen.append((done, total)))  # fmt: skip
    assert seen[0] == (0, 2) and seen[-1] == (2, 2)
    assert len(s.runs) == 2 and all(r.plans == 3 for r in s.runs)
    names = {p.split("/")[-1] for p in s.files}
    assert {"dynamic_tpix.png", "dynamic_update_rates.md", "dynamic_safety.csv", "dynamic_summary.json"} <= names
    series = s.tpix["ground_truth"]["E1"]
    assert set(series) == {"RRTConnect", "RRT"}
    vals = [v for ys in series.values() for v in ys if v is not None]
    assert vals and all(0.0 <= v <= 1.0 for v in vals)
    summary = json.loads((tmp_path / "rep" / "dynamic_summary.json").read_text())
    assert summary["update_rates"]["ground_truth"]["hz"] > 0
    db = sqlite3.connect(tmp_path / "d.db")
    n = db.execute("SELECT COUNT(DISTINCT run_key || ':' || execution_sequence) FROM dynamic_metrics_long").fetchone()
    assert n[0] == 6
    db.close()

    # Stored like a static campaign: read back equal, reported and exported from the database.
    from hrieval.cli import main
    from hrieval.live.storage import read_records, read_runs
    from hrieval.store import open_store

    stored = {r.run_id: r for r in read_runs(tmp_path / "d.db")}
    for run in s.runs:
        assert list(stored[run.run_id].records) == list(run.records)
        assert read_records(tmp_path / "d.db", run.run_id) == list(run.records)
        assert stored[run.run_id].scene_update_hz == run.scene_update_hz
    with open_store(tmp_path / "d.db", readonly=True) as store:
        info = store.campaign()
        assert info.kind == "dynamic" and {e.name for e in store.experiments(info.id)} == {"E1-ground_truth"}
        assert len(store.run_rows(info.id)) == 6
    out = tmp_path / "rep2"
    assert main(["report", str(tmp_path / "d.db"), "--out", str(out)]) == 0
    assert (out / "index.html").is_file() and (out / "table1.txt").is_file()
    again = json.loads((out / "dynamic_summary.json").read_text())
    assert again["tpix"] == summary["tpix"]
    assert main(["export", str(tmp_path / "d.db"), "--format", "csv", "--out", str(tmp_path / "m.csv")]) == 0
    lines = (tmp_path / "m.csv").read_text().splitlines()
    assert lines[0].startswith("campaign,experiment,query,execution_sequence,planner,metric,value")
    assert any(",E1-ground_truth,track,0,RRT,mode,1.0," in line for line in lines)


# Metrics that are durations of computation (wall clock), and so differ between two runs of one campaign.
TIMINGS = {"time", "ppt", "it", "st", "pt", "metrics_time", "parameterize_time"}


@pytest.mark.slow  # ~20-30 s: compiles / runs a campaign twice
def test_same_campaign_same_seed_stores_the_same_plans(tmp_path):
    """Two runs of one dynamic campaign with one seed store the same plans and metrics, timings apart."""
    c = DynamicCampaign(experiments=("E2",), planners=("RRT",), inputs=("depth",), iterations=4, seed=5)

    def stored(name):
        run_dynamic(db_path=str(tmp_path / f"{name}.db"), out_dir=str(tmp_path / name), campaign=c)
        db = sqlite3.connect(tmp_path / f"{name}.db")
        rows = db.execute(
            "SELECT experiment, input, execution_sequence, mode, target, planner, metric, value "
            "FROM dynamic_metrics_long ORDER BY execution_sequence, metric"
        ).fetchall()
        db.close()
        return [r for r in rows if r[6] not in TIMINGS]

    a, b = stored("a"), stored("b")
    assert len(a) > 4 * 20  # every plan has its rows
    assert {r[6] for r in a} >= {"length", "smoothness", "clearance", "min_separation", "mode"}
    assert a == b


def test_the_update_rate_line_prints_the_stored_median():
    """The line ``hrieval dynamic`` prints per input, from the update rates a real ``--quick`` run stored
    (it printed "median 0.0 ms": it read a key the report does not write)."""
    from pathlib import Path

    from hrieval.cli import update_rate_line

    rates = json.loads((Path(__file__).parent / "data" / "dynamic_quick_update_rates.json").read_text())["update_rates"]
    line = update_rate_line("depth", rates["depth"])
    assert line.startswith("scene update (depth): 54.2 Hz, mean 18.5 ms, median 14.0 ms")
    assert "median 65.5 ms" in update_rate_line("pointcloud", rates["pointcloud"])


def test_hrieval_dynamic_prints_a_non_zero_median(tmp_path, monkeypatch, capsys):
    """``hrieval dynamic --quick`` end to end on a smaller grid (the real --quick grid takes minutes)."""
    import re

    from hrieval.cli import main

    tiny = DynamicCampaign(experiments=("E1",), planners=("RRTConnect",), inputs=("depth",), iterations=2)
    monkeypatch.setattr("hrieval.live.dynamic.quick_campaign", lambda: tiny)
    assert main(["dynamic", "--quick", "--db", str(tmp_path / "d.db"), "--out", str(tmp_path / "rep")]) == 0
    medians = [float(m) for m in re.findall(r"scene update \(depth\): .* median ([0-9.]+) ms", capsys.readouterr().out)]
    assert len(medians) == 1 and medians[0] > 0.0


def test_runs_in_two_worker_processes_store_the_plans_of_one_process(tmp_path):
    """``workers=2``: each run in its own process, all in one campaign; scene time makes the plans those of a
    campaign run in turn (the wall-time figures apart)."""
    c = DynamicCampaign(experiments=("E1",), planners=("RRTConnect", "RRT", "PRM"), inputs=("ground_truth",),
                        iterations=2)  # fmt: skip
    one = run_dynamic(db_path=str(tmp_path / "a.db"), out_dir=str(tmp_path / "ra"), campaign=c)
    seen = []
    two = run_dynamic(db_path=str(tmp_path / "b.db"), out_dir=str(tmp_path / "rb"), campaign=c, workers=2,
                      progress=lambda label, done, total: seen.append((label, done)))  # fmt: skip
    assert sorted(d for _, d in seen) == [0, 1, 2, 3]

    def plans(db):
        conn = sqlite3.connect(db)
        rows = conn.execute(
            "SELECT d.planner, p.sequence, r.status_name, r.length, r.joint_path FROM dynamic_plans p "
            "JOIN dynamic_runs d ON d.id = p.dynamic_run_id JOIN runs r ON r.id = p.run_id ORDER BY 1, 2"
        ).fetchall()
        campaigns = conn.execute("SELECT COUNT(*) FROM campaigns").fetchone()[0]
        conn.close()
        return rows, campaigns

    (a, ca), (b, cb) = plans(tmp_path / "a.db"), plans(tmp_path / "b.db")
    assert len(a) == 6 and a == b and ca == cb == 1
    assert [r.planner for r in one.runs] == [r.planner for r in two.runs]
    assert [r.scene_updates for r in one.runs] == [r.scene_updates for r in two.runs]
    assert (tmp_path / "rb" / "dynamic_summary.json").exists()


def test_workers_below_one_are_refused(tmp_path):
    from hrieval.errors import HrievalError

    with pytest.raises(HrievalError, match="workers is 0"):
        run_dynamic(db_path=str(tmp_path / "d.db"), out_dir=str(tmp_path), campaign=DynamicCampaign(), workers=0)
