"""MotionBenchMaker problems with RRTConnect: valid / solved / exact-free per scenario, planning-time median and
its ratio to VAMP's published median (39 µs UR5, 35 µs Panda, Ryzen 9 7950X).

    PYTHONPATH=src python benchmarks/bench_mbm.py --robot ur5 --per-scenario 10 --spheres vamp

``--spheres fitted``: spheres fitted to the meshes (conservative) against the world, VAMP's between links;
``--spheres vamp``: VAMP's spherized model for both (what VAMP's figures use). Data: ../shared/data/mbm.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from hrieval.campaign.problems import iter_problems, load_problem_robot, run_problem, summarise

VAMP_MEDIAN_US = {"ur5": 39.0, "panda": 35.0}
VAMP_VALID = {"ur5": 608, "panda": 699}


def throughput(model, spheres, problem, *, states: int = 200_000) -> dict[str, float]:
    """Validity checks per CPU second on collision-free random states of ``problem``'s scene (free states end
    no test early: every sphere is checked, alone or through its cluster, and every self pair), with the fitted
    grid of a problem scene: validity alone (``all_valid``, a planner's check) and with the clearance."""
    from hrieval.collision.checker import CollisionChecker

    world = problem.scene.world(robot_links=model.link_names)
    checker = CollisionChecker(model, spheres, world, fit_grid=True)
    q = np.random.default_rng(0).uniform(model.lower, model.upper, (states, model.dof))
    free = np.ascontiguousarray(q[checker.check(q).valid])
    checker.check(free[:10])
    checker.all_valid(free[:10])

    def rate(fn) -> float:
        t0 = time.process_time()
        repeats = 0
        while time.process_time() - t0 < 2.0:
            fn(free)
            repeats += 1
        return repeats * len(free) / (time.process_time() - t0)

    return {
        "free_states": len(free),
        "states_per_cpu_s": rate(checker.all_valid),  # validity alone: a planner's check
        "with_clearance_per_cpu_s": rate(checker.check),
        "cells": float(np.prod(checker.spec.shape)),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", choices=("ur5", "panda"), required=True)
    repo = Path(__file__).resolve().parents[1]
    data = next(
        (p / "shared/data/mbm" for p in (repo.parent, repo.parent.parent) if (p / "shared/data/mbm").is_dir()), None
    )
    ap.add_argument("--data", type=Path, default=data, help="the mbm folder (default: ../shared/data/mbm)")
    ap.add_argument(
        "--problems", type=Path, default=None, help="folder or tarball (default: <data>/<robot>/problems.tar.bz2)"
    )
    ap.add_argument("--per-scenario", type=int, default=None)
    ap.add_argument("--spheres", choices=("fitted", "vamp"), default="vamp")
    ap.add_argument("--time-limit", type=float, default=1.0)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--throughput", action="store_true", help="only the validity throughput on free states")
    args = ap.parse_args()
    d = args.data / args.robot
    spherized = d / f"{args.robot}_spherized.urdf"
    model, spheres = load_problem_robot(d / f"{args.robot}.urdf", d / f"{args.robot}.srdf", spherized=spherized)
    if args.spheres == "vamp":
        from hrieval.robot.spherized import spheres_from_urdf

        spheres = spheres_from_urdf(model, spherized)
    if args.throughput:
        first = next(iter_problems(args.problems or d / "problems.tar.bz2", scenario="box", limit=1))
        r = throughput(model, spheres, first)
        print(
            f"{args.robot} ({args.spheres} spheres, box/0001): "
            f"{r['states_per_cpu_s'] / 1e6:.2f} M free states per CPU s (validity alone; with the clearance "
            f"{r['with_clearance_per_cpu_s'] / 1e6:.2f} M) "
            f"({r['free_states']} free of 200,000 random; grid {r['cells'] / 1e6:.2f} M cells); load "
            f"{os.getloadavg()[0]:.1f}"
        )
        return
    outcomes, invalid = [], []
    t0 = time.perf_counter()
    for p in iter_problems(args.problems or d / "problems.tar.bz2", limit=args.per_scenario):
        o = run_problem(p, model, spheres, time_limit=args.time_limit, exact_check=True)
        outcomes.append(o)
        if not o.valid:
            invalid.append((o.problem, o.reason))
    wall = time.perf_counter() - t0
    summary = summarise(outcomes)
    print(
        f"robot {args.robot}, spheres {args.spheres}, RRTConnect, time limit {args.time_limit} s, "
        f"machine {platform.processor() or platform.machine()} ({os.cpu_count()} cores), load {os.getloadavg()[0]:.1f}"
    )
    print(f"{'scenario':18} total valid solved exact_free plan_median_us")
    for k, v in summary.items():
        print(
            f"{k:18} {v['total']:5} {v['valid']:5} {v['solved']:6} {v['exact_free']:10} "
            f"{v['plan_median_s'] * 1e6:14.0f}"
        )
    med = summary["all"]["plan_median_s"] * 1e6
    print(
        f"median {med:.0f} us = {med / VAMP_MEDIAN_US[args.robot]:.0f} x VAMP's {VAMP_MEDIAN_US[args.robot]:.0f} us "
        f"(VAMP: {VAMP_VALID[args.robot]} of 700 valid); wall {wall:.0f} s"
    )
    for name, why in invalid:
        print(f"invalid {name}: {why}")
    if args.json:
        times = [o.plan_time_s for o in outcomes if o.solved]
        args.json.write_text(
            json.dumps(
                {
                    "summary": summary,
                    "invalid": invalid,
                    "plan_times_s": times,
                    "median_us": float(np.median(times) * 1e6) if times else None,
                },
                indent=1,
            )
        )


if __name__ == "__main__":
    main()
