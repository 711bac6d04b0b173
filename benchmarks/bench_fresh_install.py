"""The first ``hrieval bench --quick`` after an install against a later one (issue 10: first run = later runs).

Runs the command twice in a fresh HOME: first with empty ``NUMBA_CACHE_DIR`` and ``HRIEVAL_CACHE`` (what a new
install has), then again with the caches the first run filled. Prints, per run, the wall time, the CPU time
of the command and its workers, the load average before and after, the statuses, and per planner the median
and maximum planning time T; then whether both runs stored byte-identical paths. The goal: the same statuses
and paths, and a fresh install within 30 s wall on 2 idle cores. A load average above the cores makes the wall
times meaningless (the CPU times stay comparable).

    python benchmarks/bench_fresh_install.py              # about 1 minute on an idle 2-core machine
    python benchmarks/bench_fresh_install.py --workers 1
"""

from __future__ import annotations

import argparse
import os
import resource
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _run(db: Path, env: dict[str, str], workers: int | None) -> dict:
    cmd = [sys.executable, "-m", "hrieval.cli", "bench", "--quick", "--db", str(db)]
    cmd += ["--report-dir", str(db.parent / f"{db.stem}_report")]
    if workers is not None:
        cmd += ["--workers", str(workers)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": wall, "cpu": cpu, "load": (load0, os.getloadavg()[0]), "compiling": "compiling" in proc.stderr}


def _summary(db: Path) -> tuple[dict[str, int], dict[str, tuple[float, float]]]:
    con = sqlite3.connect(db)
    statuses = dict(con.execute("SELECT status_name, COUNT(*) FROM runs GROUP BY 1").fetchall())
    times: dict[str, list[float]] = {}
    for planner, t in con.execute("SELECT planner, time_total FROM runs"):
        times.setdefault(planner, []).append(t)
    con.close()
    med = {p: (sorted(ts)[len(ts) // 2], max(ts)) for p, ts in times.items()}
    return statuses, med


def _paths(db: Path) -> dict:
    con = sqlite3.connect(db)
    rows = con.execute(
        "SELECT e.name, r.query, r.planner, r.run_index, r.joint_path FROM runs r JOIN experiments e "
        "ON e.id = r.experiment_id"
    ).fetchall()
    con.close()
    return {row[:4]: row[4] for row in rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="hrieval-fresh-"))
    env = {
        **os.environ,
        "HOME": str(tmp / "home"),
        "NUMBA_CACHE_DIR": str(tmp / "numba"),
        "HRIEVAL_CACHE": str(tmp / "cache"),
        "NB_LEAK_CHECK": "0",
    }
    (tmp / "home").mkdir()
    print(f"{os.cpu_count()} CPUs; caches in {tmp}")
    results = {}
    for name in ("fresh", "later"):
        db = tmp / f"{name}.db"
        r = _run(db, env, args.workers)
        statuses, med = _summary(db)
        results[name] = db
        load = f"load {r['load'][0]:.1f} -> {r['load'][1]:.1f}"
        print(f"{name:>5}: {r['wall']:6.1f} s wall, {r['cpu']:6.1f} s CPU, {load}, 'compiling' shown: {r['compiling']}")
        print(f"       statuses {statuses}")
        print(
            "       T median / max (ms): " + ", ".join(f"{p} {m * 1e3:.1f}/{x * 1e3:.1f}" for p, (m, x) in med.items())
        )
    a, b = _paths(results["fresh"]), _paths(results["later"])
    same = sum(a[k] == b.get(k) for k in a)
    print(f"byte-identical paths: {same} of {len(a)}")


if __name__ == "__main__":
    main()
