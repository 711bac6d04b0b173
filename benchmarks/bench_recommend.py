"""How long ``hrieval recommend`` takes on a full campaign database (issue 14: <= 5 s on ``paper_static``).

Give the database of a full static campaign (``hrieval bench paper_static --db paper.db``: 1,500 runs, 3
experiments x 2 queries x 5 planners x 50 runs); without one, a synthetic database of the same shape is
written to a temporary folder through the store API (its planning times are drawn, not measured).

Prints, beside the 1-minute load average (a busy machine inflates every wall time, not the CPU time):

- the whole command as a fresh process (``python -m hrieval.cli recommend DB``, default objective; with
  ``--json``; with ``--experiment E2``): median and range of the wall times, median CPU time (user + sys);
- ``recommend()`` in-process with SciPy already imported: the ranking itself (reading the store, the
  bootstrap, the pairwise tests), without the start-up of Python, NumPy and SciPy (about 1 s of CPU).

Run: python benchmarks/bench_recommend.py [DB] [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

GOAL_S = 5.0


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def synthetic_db(path: Path) -> Path:
    """paper_static's shape: E1-E3 x M1, M2 x 5 planners x 50 runs, every metric a static run stores."""
    from hrieval.store import RunKey, RunRecord, open_store

    rng = np.random.default_rng(0)
    planners = {"RRT": 0.2, "RRTConnect": 0.08, "KPIECE1": 0.2, "PRM": 0.1, "SPARS": 0.5}
    with open_store(path) as store:
        cid = store.ensure_campaign(
            name="paper_static", config_hash="bench", scenario={}, source="bench", seed=0, reuse_roadmap=False,
            runs_requested=50,
        )  # fmt: skip
        pids = {p: store.ensure_planner(p, {"planner": p}) for p in planners}
        for e in ("E1", "E2", "E3"):
            eid = store.ensure_experiment(
                cid, name=e, posture=e, robot="ur3", time_limit=5.0, scene={"posture": e},
                queries=[{"name": "M1"}, {"name": "M2"}], provenance={},
            )  # fmt: skip
            for q in ("M1", "M2"):
                for p, t in planners.items():
                    for k in range(50):
                        record = RunRecord(
                            key=RunKey(e, q, p, k), seed=k, status=6, status_name="EXACT", reason="",
                            time_plan_s=float(t * rng.lognormal(0, 0.4)), length=float(4 + rng.random()),
                            smoothness=float(0.1 * rng.random()), clearance_mean=float(0.1 + 0.01 * rng.random()),
                            clearance_min=0.05, tcp_length_m=0.5, correct=True, waypoints=10,
                            joint_path=rng.random((40, 6)), tcp_path=rng.random((40, 3)),
                        )  # fmt: skip
                        store.add_run(
                            record, campaign_id=cid, experiment_id=eid, planner_config_id=pids[p], session_id=None
                        )
    return path


def command_times(db: Path, extra: list[str], runs: int) -> tuple[list[float], list[float]]:
    env = os.environ | {"PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    wall, cpu = [], []
    for k in range(runs + 1):  # the first run warms the page cache and the .pyc files
        c0, t0 = _cpu_children(), time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "hrieval.cli", "recommend", str(db), *extra],
            check=True, stdout=subprocess.DEVNULL, env=env,
        )  # fmt: skip
        if k:
            wall.append(time.perf_counter() - t0)
            cpu.append(_cpu_children() - c0)
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("db", nargs="?", type=Path, help="result database of a full static campaign")
    parser.add_argument("--runs", type=int, default=3, help="fresh processes per case (after one warm-up)")
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    with tempfile.TemporaryDirectory() as tmp:
        db = args.db or synthetic_db(Path(tmp) / "synthetic.db")
        from hrieval.store import open_store

        with open_store(db, readonly=True) as store:
            runs = sum(s.runs for s in store.campaign_summaries())
        print(f"database {db}: {runs} runs; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        for label, extra in (("default", []), ("--json", ["--json"]), ("--experiment E2", ["--experiment", "E2"])):
            wall, cpu = command_times(db, extra, args.runs)
            print(
                f"hrieval recommend {label:<16} wall median {statistics.median(wall):5.2f} s "
                f"[{min(wall):.2f}, {max(wall):.2f}]  CPU median {statistics.median(cpu):5.2f} s  (goal {GOAL_S:g} s)"
            )
        import scipy.stats  # noqa: F401 - imported once, as the command does, outside the timing below

        from hrieval.report.recommend import recommend

        recommend(db, resamples=20)  # warm: first reads, lazy imports
        for label, kw in (("all experiments", {}), ("--experiment E2", {"experiments": ["E2"]})):
            c0, t0 = time.process_time(), time.perf_counter()
            recommend(db, **kw)
            print(
                f"recommend() in-process, {label:<16} CPU {time.process_time() - c0:5.3f} s, "
                f"wall {time.perf_counter() - t0:5.3f} s"
            )
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
