"""This tree against a pinned reference commit, plan by plan, interleaved (issue 18).

Runs the quick campaign's plans (E1-E3 x M1, M2 x RRT, KPIECE1, SPARS, PRM, RRTConnect, a few seeds each) in two
long-lived child processes: one with this tree's ``src`` on its PYTHONPATH, one with a ``git worktree`` of the
reference commit (made here at ``/tmp/ref<commit>`` if missing). The parent sends the same plan (experiment,
manoeuvre, planner, seed) to both in alternating order, so both sides see the same load. Each child reports the
stage times of the plan (``PlanResult.times``: ppt, it, st, pt, T; wall seconds, as the campaign records them),
its CPU time (``time.process_time`` around ``PlanningContext.plan``) and a fingerprint of the path, so a changed
same-seed path shows.

Prints per planner and stage the medians (ms) on each side and the ratio new/reference, then the CPU-time
medians and ratio, the share of identical same-seed paths, and the load average before and after. On a loaded
machine read the ratios and the CPU column, not the wall figures alone.

    python benchmarks/bench_pipeline.py            # 3 seeds per plan
    python benchmarks/bench_pipeline.py --quick    # E2 only, 2 seeds
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REFERENCE = "30988a9"
PLANNERS = ("RRTConnect", "RRT", "KPIECE1", "PRM", "SPARS")
EXPERIMENTS = ("E1", "E2", "E3")
MANOEUVRES = ("M1", "M2")
STAGES = ("ppt", "it", "st", "pt", "T")

_CHILD = r"""
import json, os, sys, time
os.environ.setdefault("NB_LEAK_CHECK", "0")
import numpy as np
from hrieval.planning.experiment import setup_experiment
setups = {}
out = sys.stdout
sys.stdout = sys.stderr
out.write(json.dumps({"ready": True}) + "\n"); out.flush()
for line in sys.stdin:
    job = json.loads(line)
    setup = setups.get(job["exp"])
    if setup is None:
        setup = setups[job["exp"]] = setup_experiment(job["exp"])
    query = {q.name.split("/")[-1]: q for q in setup.queries}[job["m"]]
    c0 = time.process_time()
    r = setup.context.plan(query, job["planner"], time_limit=job["time_limit"], seed=job["seed"])
    cpu = time.process_time() - c0
    t = r.times
    path = np.asarray(r.path)
    out.write(json.dumps({
        "ppt": t.plan, "it": t.interpolate, "st": t.simplify, "pt": t.process, "T": t.total, "cpu": cpu,
        "status": int(r.status), "path": [len(path), round(float(path.sum()), 9) if len(path) else 0.0],
    }) + "\n")
    out.flush()
"""


def reference_tree(commit: str) -> Path:
    """A git worktree of ``commit`` at /tmp/ref<commit>, made with ``git worktree add`` if not there yet."""
    where = Path(f"/tmp/ref{commit}")
    if not (where / "src" / "hrieval").is_dir():
        repo = Path(__file__).resolve().parents[1]
        subprocess.run(["git", "-C", str(repo), "worktree", "add", "--detach", str(where), commit], check=True)
    return where


class Side:
    """One child process planning with the hrieval under ``src``."""

    def __init__(self, name: str, src: Path) -> None:
        self.name = name
        env = dict(os.environ, PYTHONPATH=str(src), NB_LEAK_CHECK="0")
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, text=True
        )
        assert json.loads(self.proc.stdout.readline())["ready"]
        self.rows: list[dict] = []

    def plan(self, job: dict) -> dict:
        self.proc.stdin.write(json.dumps(job) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"{self.name} child died on {job}")
        row = dict(json.loads(line), **job)
        self.rows.append(row)
        return row

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="E2 only, 2 seeds per plan")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per plan (default 3, quick 2)")
    ap.add_argument("--reference", default=REFERENCE, help=f"reference commit (default {REFERENCE})")
    ap.add_argument("--planners", default=",".join(PLANNERS))
    ap.add_argument("--time-limit", type=float, default=5.0)
    args = ap.parse_args()
    seeds = args.seeds or (2 if args.quick else 3)
    experiments = ("E2",) if args.quick else EXPERIMENTS
    planners = tuple(args.planners.split(","))
    here = Path(__file__).resolve().parents[1] / "src"
    ref = reference_tree(args.reference) / "src"
    load0 = os.getloadavg()
    new, old = Side("new", here), Side("ref", ref)
    jobs = [
        {"exp": e, "m": m, "planner": p, "seed": s, "time_limit": args.time_limit}
        for e in experiments
        for m in MANOEUVRES
        for p in planners
        for s in range(seeds)
    ]
    # warm-up plan on each side (numba compile / caches), not counted
    for side in (new, old):
        for e in experiments:
            side.plan(dict(jobs[0], exp=e))
        side.rows.clear()
    for i, job in enumerate(jobs):  # alternate who goes first
        for side in (new, old) if i % 2 == 0 else (old, new):
            side.plan(job)
    new.close()
    old.close()
    load1 = os.getloadavg()
    print(f"hrieval {here.parent} vs reference {args.reference}; {len(jobs)} plans per side, interleaved")
    print(f"load average before {load0[0]:.1f} {load0[1]:.1f} {load0[2]:.1f}; after {load1[0]:.1f} {load1[1]:.1f}")
    cols = "".join(f"{s + ' new':>10}{s + ' ref':>10}{'ratio':>7}" for s in (*STAGES, "cpu"))
    print(f"{'planner':<11}{cols}{'same path':>11}")
    for p in planners:
        a = [r for r in new.rows if r["planner"] == p]
        b = [r for r in old.rows if r["planner"] == p]
        line = f"{p:<11}"
        for s in (*STAGES, "cpu"):
            ma, mb = np.median([r[s] for r in a]) * 1e3, np.median([r[s] for r in b]) * 1e3
            line += f"{ma:>10.2f}{mb:>10.2f}{ma / mb if mb else float('nan'):>7.2f}"
        same = sum(x["path"] == y["path"] and x["status"] == y["status"] for x, y in zip(a, b, strict=True))
        print(line + f"{same:>5}/{len(a):<5}")
    print("stages ms (wall, as recorded); cpu = process_time of the whole plan call, ms; ratio = new / reference")


if __name__ == "__main__":
    main()
