"""The dynamic campaign on a tiny grid: stored, reported (Fig. 10-style figure, update-rate table)."""

import json
import sqlite3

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
    n = db.execute("SELECT COUNT(DISTINCT run_id || ':' || sequence) FROM live_metrics").fetchone()[0]
    assert n == 6
