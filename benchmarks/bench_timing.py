"""Wall-clock figures that used to be pass/fail assertions in tests/ (medians and ratios, never asserted):

1. ``evaluate_path`` on one 100 x 6 path (the paper reports 2.11 ms per plan for its metrics);
2. roadmap reuse: PRM and SPARS on E2, M1 with a fresh roadmap, then M2 reusing it (ppt ratio);
3. the plan pipeline on E2 with RRTConnect: median ppt and st per manoeuvre and the motion states checked
   (the figure issue 10 asks to compare before and after the certified-motion change).

    python benchmarks/bench_timing.py            # about a minute on an idle machine
"""

from __future__ import annotations

import os
import statistics
import timeit

import numpy as np

os.environ.setdefault("NB_LEAK_CHECK", "0")


def bench_evaluate_path() -> None:
    from hrieval.metrics import evaluate_path

    rng = np.random.default_rng(3)
    knots = rng.uniform(-3, 3, size=(3, 6))
    s = np.linspace(0, 2, 100)
    q = np.stack([np.interp(s, [0, 1, 2], knots[:, j]) for j in range(6)], axis=1)
    cl = rng.uniform(0, 0.3, 100)
    tcp = rng.uniform(-0.5, 0.5, (100, 3))
    ok = np.ones(100, dtype=bool)
    runs = timeit.repeat(
        lambda: evaluate_path(q, clearance=cl, tcp_xyz=tcp, valid=ok, within_bounds=ok), number=200, repeat=7
    )
    per = [r / 200 for r in runs]
    print(f"evaluate_path, 100 x 6 path: median {statistics.median(per) * 1e6:.1f} µs, best {min(per) * 1e6:.1f} µs")


def bench_roadmap_reuse(setup, reps: int = 5) -> None:
    for planner in ("PRM", "SPARS"):
        first, second = [], []
        for seed in range(reps):
            a = setup.context.plan(setup.queries[0], planner, seed=seed)
            b = setup.context.plan(setup.queries[1], planner, seed=seed + 100, reuse_roadmap=True)
            first.append(a.times.plan)
            second.append(b.times.plan)
        f, s = statistics.median(first), statistics.median(second)
        print(f"{planner} E2: fresh M1 ppt {f * 1e3:.1f} ms, M2 reusing it {s * 1e3:.1f} ms, ratio {s / f:.2f}")


def bench_pipeline(setup, runs: int = 20) -> None:
    from hrieval.planning.runs import plan_runs

    list(plan_runs("E2", "RRTConnect", runs=2, setup=setup))  # warm
    recs = list(plan_runs("E2", "RRTConnect", runs=runs, setup=setup))
    for m in ("E2/M1", "E2/M2"):
        sel = [r.result for r in recs if r.query == m]
        ppt = statistics.median(r.times.plan for r in sel) * 1e3
        st = statistics.median(r.times.simplify for r in sel) * 1e3
        states = statistics.median(r.extra["motion_states"] for r in sel)
        print(f"RRTConnect {m}, {runs} runs: median ppt {ppt:.2f} ms, st {st:.2f} ms, motion states {states:.0f}")


def main() -> None:
    from hrieval.planning.experiment import setup_experiment

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    bench_evaluate_path()
    setup = setup_experiment("E2")
    bench_roadmap_reuse(setup)
    bench_pipeline(setup)


if __name__ == "__main__":
    main()
