"""Start-up of the command line: what a user waits for on a one-off command (issues 11 and 18).

Each command runs N times as a fresh process (``hrieval`` on PATH, else ``python -m hrieval.cli``) after one
warm-up run, so the numba and robot caches under ``$HRIEVAL_CACHE`` are warm, as on a user's second call.
Prints the median and range of the wall times and the median CPU time (user + sys, which a busy machine does
not inflate as it does wall time) beside the goals, then the largest imports of one plan
(``python -X importtime``) and whether the planning path loaded statistics or plotting modules.

Goals: ``hrieval --help`` <= 0.2 s; ``hrieval plan -e E2 -p Foo`` rejected <= 0.5 s; one plan
(``hrieval plan -e E2 -p RRTConnect -n 1``) <= 1.5 s wall, warm. The load average is printed: on a busy
machine every figure grows.

Run: python benchmarks/bench_cli.py [--runs 7]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time

CASES = (
    ("hrieval --help", ["--help"], 0.2, 0),
    ("hrieval plan -e E2 -p Foo (rejected)", ["plan", "-e", "E2", "-p", "Foo"], 0.5, 2),
    ("hrieval plan -e E2 -p RRTConnect -n 1", ["plan", "-e", "E2", "-p", "RRTConnect", "-n", "1"], 1.5, 0),
)

PROBE = """
import sys
from hrieval.cli import main
main(["plan", "-e", "E2", "-p", "RRTConnect", "-n", "1", "--json"])
heavy = ("scipy.stats", "matplotlib", "yourdfpy", "trimesh", "networkx", "pandas", "dask", "optuna", "shapely")
print("loaded after one plan:", sorted(m for m in heavy if m in sys.modules) or "none of " + ", ".join(heavy))
import hrieval
print("hrieval imported from", hrieval.__file__)
"""


_MODULE = [False]


def command() -> list[str]:
    """``hrieval`` on PATH (the installed console script), else — or with ``--module`` — ``python -m
    hrieval.cli``: the entry point of the tree on PYTHONPATH, which an old install's script does not call."""
    exe = shutil.which("hrieval")
    return [exe] if exe and not _MODULE[0] else [sys.executable, "-m", "hrieval.cli"]


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def wall_and_cpu_times(argv: list[str], runs: int, expect_rc: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (user + sys) seconds of ``runs`` fresh processes; CPU time is what load does not inflate."""
    wall, cpu = [], []
    for k in range(runs + 1):
        c0, t0 = _cpu_s(), time.perf_counter()
        p = subprocess.run([*command(), *argv], capture_output=True, text=True)
        dt, dc = time.perf_counter() - t0, _cpu_s() - c0
        if p.returncode != expect_rc:
            raise SystemExit(f"{argv}: exit {p.returncode}, expected {expect_rc}: {p.stderr.strip()[-500:]}")
        if k:  # run 0 warms the caches
            wall.append(dt)
            cpu.append(dc)
    return wall, cpu


def top_imports(n: int = 8) -> list[tuple[float, str]]:
    p = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", PROBE], capture_output=True, text=True, env=os.environ.copy()
    )
    for line in p.stdout.strip().splitlines()[-2:]:
        print("  " + line)
    rows = []
    for line in p.stderr.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and parts[1].strip().isdigit():
            name = parts[2].rstrip()
            if len(name) - len(name.lstrip()) <= 1:  # top-level imports only (indent of one)
                rows.append((int(parts[1]) / 1e6, name.strip()))
    return sorted(rows, reverse=True)[:n]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="timed runs per command (after one warm-up)")
    ap.add_argument("--module", action="store_true", help="run python -m hrieval.cli, not the hrieval script")
    args = ap.parse_args()
    _MODULE[0] = args.module
    print(f"command: {' '.join(command())}; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'case':<42} {'wall median':>11} {'min':>6} {'max':>6} {'CPU median':>10} {'goal':>5}  met (wall)")
    for label, argv, goal, rc in CASES:
        t, c = wall_and_cpu_times(argv, args.runs, rc)
        med = statistics.median(t)
        print(
            f"{label:<42} {med:9.3f} s {min(t):6.3f} {max(t):6.3f} {statistics.median(c):8.3f} s {goal:5.2f}  "
            f"{'yes' if med <= goal else 'NO'}"
        )
    print("largest top-level imports of one plan (cumulative s, python -X importtime):")
    for seconds, name in top_imports():
        print(f"  {seconds:6.3f}  {name}")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
