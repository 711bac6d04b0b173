"""Benchmarks of the planning core (issue: planning and evaluation core).

Prints, with medians, against the goals and the paper's reference figures side by side:

1. batched validity + clearance on the static scenes E1-E3, states/s on one core (batches of 1,000), with
   coal's exact mesh distance on the same states for the ratio;
2. planning time medians of RRTConnect, RRT and KPIECE1 on the six manoeuvres (30 runs each): ppt (the
   planner's solve) and T = ppt + it + st + pt;
3. all metrics of one plan on its interpolated path (the checker call for clearance included), and the exact
   clearance metrics (coal) per plan beside the bound's cost.

"states" is the median number of robot states the motion checks of one plan evaluated (simplification
included).

    python benchmarks/bench_core.py            # about 2 minutes
    python benchmarks/bench_core.py --runs 5   # quicker
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

os.environ.setdefault("NB_LEAK_CHECK", "0")


def _median_time(fn, reps: int) -> float:
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def bench_checker(batches: int, passes: int = 5) -> None:
    from hrieval.collision.checker import CollisionChecker
    from hrieval.collision.exact import ExactChecker
    from hrieval.robot.model import load_robot
    from hrieval.robot.spheres import phone_at_tool0, robot_spheres
    from hrieval.scene.world import experiment_world

    model = load_robot("ur3")
    spheres = robot_spheres(model, attached=(phone_at_tool0(),))
    print(
        f"\n1. Batched validity + clearance, one core, batches of 1,000 fresh random states "
        f"(goal >= 1,000,000 states/s); {passes} passes over {batches} batches per scene, interleaved"
    )
    scenes = {}
    for posture in ("E1", "E2", "E3"):
        world = experiment_world(posture)
        checker = CollisionChecker(model, spheres, world)
        rng = np.random.default_rng(0)
        qs = [rng.uniform(model.lower, model.upper, (1000, 6)) for _ in range(batches)]
        checker.check(qs[0])  # compile / load the cached kernel
        scenes[posture] = (world, checker, qs, [])
    for _ in range(passes):  # interleaved, so a noisy moment of the machine does not hit one scene only
        for _world, checker, qs, times in scenes.values():
            t = []
            for q in qs:
                t0 = time.perf_counter()
                checker.check(q)
                t.append(time.perf_counter() - t0)
            times.append(t)
    print(f"   {'scene':<6}{'kernel states/s':>16}{'best pass':>12}{'numpy ref':>11}{'coal exact':>12}{'ratio':>9}")
    for posture, (world, checker, qs, times) in scenes.items():
        exact = ExactChecker(model, spheres, world, clearance_ignore=checker.clearance_ignore)
        all_rate = 1000 / float(np.median(np.concatenate(times)))
        best_rate = 1000 / min(float(np.median(t)) for t in times)
        it2 = iter(qs * 3)
        t_numpy = _median_time(lambda c=checker, i=it2: c.check_reference(next(i)), max(3, batches // 4))
        few = qs[0][:40]
        t_exact = _median_time(lambda e=exact, f=few: e.check(f), 3) / len(few)
        print(
            f"   {posture:<6}{all_rate:>16,.0f}{best_rate:>12,.0f}{1000 / t_numpy:>11,.0f}{1 / t_exact:>12,.0f}"
            f"{all_rate * t_exact:>8,.0f}x"
        )
    print("   (kernel: median over every batch of every pass; best pass: the fastest pass's median)")


def bench_planning(runs: int, motion_check: str) -> dict:
    from hrieval.planning.backend import PipelineConfig
    from hrieval.planning.experiment import setup_experiment

    goals = {"RRTConnect": 2.0, "RRT": 5.0, "KPIECE1": 10.0}
    paper = {"RRTConnect": None, "RRT": 20.0, "KPIECE1": 84.0}
    ppt: dict[str, list[float]] = {p: [] for p in goals}
    total: dict[str, list[float]] = {p: [] for p in goals}
    states: dict[str, list[int]] = {p: [] for p in goals}
    solved: dict[str, int] = dict.fromkeys(goals, 0)
    setups = [setup_experiment(e, pipeline=PipelineConfig(motion_check=motion_check)) for e in ("E1", "E2", "E3")]
    for s in setups:  # warm-up: kernel load, first planner allocation
        s.context.plan(s.queries[0], "RRTConnect", seed=0)
    for planner in goals:
        for s in setups:
            for q in s.queries:
                for k in range(runs):
                    before = s.context.motion_states
                    r = s.context.plan(q, planner, seed=1000 + k, time_limit=5.0)
                    states[planner].append(s.context.motion_states - before)
                    solved[planner] += r.solved
                    ppt[planner].append(r.times.plan * 1e3)
                    total[planner].append(r.times.total * 1e3)
    n = 6 * runs
    print(
        f"\n2. Planning time on the six manoeuvres, {runs} runs each ({n} plans per planner), medians, "
        f"{motion_check} motion checks"
    )
    print(f"   {'planner':<12}{'ppt ms':>9}{'goal':>8}{'T ms':>9}{'paper T ms':>12}{'states':>8}{'solved':>9}")
    for p in goals:
        ref = "-" if paper[p] is None else f"{paper[p]:.0f}"
        mark = "ok" if np.median(ppt[p]) <= goals[p] else "MISSED"
        print(
            f"   {p:<12}{np.median(ppt[p]):>9.2f}{'<= ' + format(goals[p], 'g'):>8}{np.median(total[p]):>9.2f}"
            f"{ref:>12}{np.median(states[p]):>8.0f}{solved[p]:>6}/{n}  {mark}"
        )
    return {"setups": setups}


def bench_metrics(setups) -> None:
    s = setups[1]
    r = s.context.plan(s.queries[0], "RRTConnect", seed=7)
    path = r.path
    t = _median_time(lambda: s.context.evaluate(path), 2000)
    print(
        f"\n3. All metrics of one plan ({len(path)} interpolated waypoints, clearance via the checker): "
        f"median {t * 1e3:.3f} ms (goal <= 0.2 ms; paper 2.11 ms) -> {2.11e-3 / t:.0f}x the paper"
    )
    bench_exact_metrics(setups)


def bench_exact_metrics(setups, plans_per_query: int = 3) -> None:
    """Exact clearance metrics (person, static scene, segment samples) per plan beside the bound's cost."""
    from hrieval.collision.clearance import ExactClearance

    bound_t, exact_t, cpu_t, waypoints, queries = [], [], [], [], np.zeros(3)
    for s in setups:
        exact = ExactClearance(s.model, s.spheres, s.world, clearance_ignore=s.checker.clearance_ignore)
        resolution = s.context.pipeline.longest_valid_segment_fraction * s.context.extent
        for q in s.queries:
            for planner in ("RRTConnect", "KPIECE1"):
                for k in range(plans_per_query):
                    r = s.context.plan(q, planner, seed=100 + k, time_limit=5.0)
                    if r.metrics is None:
                        continue
                    path = r.path
                    exact.metrics(path, bound=s.checker.check(path).clearance, resolution_rad=resolution)  # warm
                    bound_t.append(_median_time(lambda p=path, c=s.context: c.evaluate(p), 20))
                    exact_t.append(
                        _median_time(
                            lambda p=path, e=exact, c=s.checker, res=resolution: e.metrics(
                                p, bound=c.check(p).clearance, resolution_rad=res
                            ),
                            5,
                        )
                    )
                    cpu = []
                    for _ in range(5):  # CPU time: what a loaded machine does not inflate as much as wall time
                        c0 = time.process_time()
                        pc = exact.path(path, resolution_rad=resolution)
                        cpu.append(time.process_time() - c0)
                    cpu_t.append(float(np.median(cpu)))
                    queries += pc.queries
                    waypoints.append(len(path))
    n = len(exact_t)
    print(
        f"   exact clearance metrics (coal: person, static scene, segment samples) over {n} plans of RRTConnect and "
        f"KPIECE1 on E1-E3 ({np.median(waypoints):.0f} waypoints median):\n"
        f"   median {np.median(exact_t) * 1e3:.2f} ms per plan (CPU {np.median(cpu_t) * 1e3:.2f} ms; goal <= 2 ms) "
        f"beside the bound's {np.median(bound_t) * 1e3:.3f} ms; coal queries per plan: "
        f"{queries[0] / n:.0f} hull, {queries[1] / n:.0f} hull witnesses on the mesh, {queries[2] / n:.0f} mesh; "
        f"load average {os.getloadavg()[0]:.2f} at the end"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=30, help="runs per manoeuvre and planner (default 30)")
    ap.add_argument("--batches", type=int, default=200, help="checker batches of 1,000 states (default 200)")
    ap.add_argument("--exact-only", action="store_true", help="only the exact clearance metrics line (section 3)")
    args = ap.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, one process, load average {os.getloadavg()[0]:.2f} at start"
    )
    if args.exact_only:
        from hrieval.planning.experiment import setup_experiment

        bench_exact_metrics([setup_experiment(e) for e in ("E1", "E2", "E3")])
        return
    bench_checker(args.batches)
    out = bench_planning(args.runs, "certified")
    bench_planning(args.runs, "discrete")
    bench_metrics(out["setups"])


if __name__ == "__main__":
    main()
