"""Behaviour is unchanged by refactoring: the golden campaign stores the same paths and metric rows as before.

``tests/data/golden_scenario.yaml`` (UR3 + phone, E1 and E3, both manoeuvres, RRT, KPIECE1, SPARS, PRM,
RRTConnect and an RRT* that grows until its budget, 2 runs each: 48 runs) runs with a work budget, so every
plan is the same under any machine load. ``tests/data/golden_campaign.json`` holds what it stored on main
876535e, regenerated once since, for the certified check's tighter motion bounds (``layout.axis_reach``, 2026-12-21:
the same 44 paths with fewer checked states; the 4 plans the budget of states cuts, two RRTs and two RRT*s on E3,
went further), read straight from the SQLite file: per run the seed, status, reason, the path metrics, the sha256
of the joint and tool0 path BLOBs and the planner's work counters, and every row of the long metrics table.
Left out, because they depend on the clock or the machine: the time parts (``time``, ``ppt``, ``it``, ``st``,
``pt``, ``construction_time``, ``query_time`` and ``extra``'s ``*_s``), the load average and CPU count,
worker ids, wall times and timestamps.

Paths are compared as bytes (their sha256) and every float exactly, not within a tolerance (JSON keeps a
float's repr, which round-trips), so a changed last digit anywhere fails the test. The golden file pins the
installed OMPL, NumPy and coal too: a new version of one of them may change it (regenerate, and say why).

Regenerate only for an intended change of behaviour, and say so in the commit:
``PYTHONPATH=src python tests/test_golden_campaign.py --write``.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import sys
from pathlib import Path
from typing import Any

DATA = Path(__file__).parent / "data"
SCENARIO = DATA / "golden_scenario.yaml"
GOLDEN = DATA / "golden_campaign.json"

#: Long-table metrics measured by the clock (left out of the comparison).
TIMED_METRICS = frozenset({"time", "ppt", "it", "st", "pt", "construction_time", "query_time"})
#: ``runs.extra`` keys that depend on the machine or its load rather than on the plan.
MACHINE_EXTRA = frozenset({"cpus", "load_avg_1m"})
RUN_COLUMNS = (
    "seed",
    "status",
    "status_name",
    "reason",
    "solved",
    "correct",
    "length",
    "smoothness",
    "clearance_mean",
    "clearance_min",
    "tcp_length",
    "waypoints",
    "dof",
    "roadmap",
)


def _sha(blob: bytes | None) -> str | None:
    return None if blob is None else hashlib.sha256(blob).hexdigest()


def _untimed(extra: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in sorted(extra.items()) if k not in MACHINE_EXTRA and not k.endswith("_s")}


def stored(db: Path) -> dict[str, Any]:
    """What must stay identical, read from the database file itself (not through hrieval.store)."""
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    conn.row_factory = sqlite3.Row
    try:
        experiments = {
            r["name"]: [{"name": q["name"], "start_joints": q["start_joints"]} for q in json.loads(r["queries"])]
            for r in conn.execute("SELECT name, queries FROM experiments ORDER BY name")
        }
        configs = {
            r["planner_label"]: {"settings": json.loads(r["settings"]), "config_hash": r["config_hash"]}
            for r in conn.execute(
                "SELECT DISTINCT r.planner AS planner_label, p.settings, p.config_hash FROM runs r "
                "JOIN planner_configs p ON p.id = r.planner_config_id ORDER BY r.planner"
            )
        }
        metrics: dict[int, dict[str, float | None]] = {}
        for m in conn.execute("SELECT run_id, metric, value FROM metrics ORDER BY run_id, metric"):
            if m["metric"] not in TIMED_METRICS:
                metrics.setdefault(m["run_id"], {})[m["metric"]] = m["value"]
        runs = []
        for r in conn.execute(
            "SELECT e.name AS experiment, r.* FROM runs r JOIN experiments e ON e.id = r.experiment_id "
            "ORDER BY e.name, r.query, r.planner, r.run_index"
        ):
            runs.append(
                {
                    "key": f"{r['experiment']}/{r['query']}/{r['planner']}/{r['run_index']}",
                    **{c: r[c] for c in RUN_COLUMNS},
                    "joint_path_sha256": _sha(r["joint_path"]),
                    "tcp_path_sha256": _sha(r["tcp_path"]),
                    "extra": _untimed(json.loads(r["extra"])),
                    "metrics": metrics.get(r["id"], {}),
                }
            )
        return {"experiments": experiments, "planner_configs": configs, "runs": runs}
    finally:
        conn.close()


def run_golden(db: Path) -> dict[str, Any]:
    from hrieval.campaign import run_campaign

    summary = run_campaign(SCENARIO, db_path=db, workers=1)
    assert summary.runs_recorded == 48
    return stored(db)


def _differences(got: dict[str, Any], want: dict[str, Any]) -> list[str]:
    out = [f"{part} differ" for part in ("experiments", "planner_configs") if got[part] != want[part]]
    gk, wk = [r["key"] for r in got["runs"]], [r["key"] for r in want["runs"]]
    if gk != wk:
        return [*out, f"run keys differ: {sorted(set(gk) ^ set(wk))}"]
    for g, w in zip(got["runs"], want["runs"], strict=True):
        for field in w:
            if g[field] != w[field]:
                if isinstance(w[field], dict):
                    keys = sorted(k for k in set(g[field]) | set(w[field]) if g[field].get(k) != w[field].get(k))
                    detail = ", ".join(f"{k}: {w[field].get(k)!r} -> {g[field].get(k)!r}" for k in keys)
                else:
                    detail = f"{w[field]!r} -> {g[field]!r}"
                out.append(f"{g['key']} {field}: {detail}")
    return out


def test_the_golden_campaign_stores_the_same_paths_and_metrics(tmp_path):
    want = json.loads(GOLDEN.read_text())
    got = run_golden(tmp_path / "golden.db")
    problems = _differences(got, want)
    assert not problems, f"{len(problems)} differences from {GOLDEN.name}:\n" + "\n".join(problems[:40])
    assert got == want  # (the same, field by field, as the listing above says)


if __name__ == "__main__":  # regenerate the golden file: an intended change of behaviour only
    import tempfile

    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: PYTHONPATH=src python tests/test_golden_campaign.py --write")
    with tempfile.TemporaryDirectory() as tmp:
        data = run_golden(Path(tmp) / "golden.db")
    GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN} ({len(data['runs'])} runs)")
