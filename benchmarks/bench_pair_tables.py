"""Pair tables on the MotionBenchMaker UR5 and Panda: build time, free cells, and the self model against coal.

Prints per robot the time to build (or read) the tables, each table's free fraction, and on N random states
with no world: the fraction coal calls self-free on the meshes, the fraction the fitted capsules alone and the
capsules with the pair tables call valid, and how many of the latter coal finds in contact (false-free).

    python benchmarks/bench_pair_tables.py --robot panda --states 10000
    HRIEVAL_CACHE=$(mktemp -d) python benchmarks/bench_pair_tables.py --robot ur5   # a fresh build

Data: ../shared/data/mbm (docs/robots.md).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=("ur5", "panda"), required=True)
    ap.add_argument("--states", type=int, default=10000)
    repo = Path(__file__).resolve().parents[1]
    found = [p / "shared/data/mbm" for p in (repo.parent, repo.parent.parent) if (p / "shared/data/mbm").is_dir()]
    ap.add_argument("--data", type=Path, default=found[0] if found else None)
    args = ap.parse_args()

    from hrieval.campaign.problems import load_problem_robot
    from hrieval.collision.checker import CollisionChecker
    from hrieval.collision.exact import ExactChecker
    from hrieval.scene.world import World

    d = args.data / args.robot
    urdf, srdf = d / f"{args.robot}.urdf", d / f"{args.robot}.srdf"
    t = time.perf_counter()
    model, tabled = load_problem_robot(urdf, srdf, pair_tables=True)
    built = time.perf_counter() - t
    model, fitted = load_problem_robot(urdf, srdf)
    print(f"{args.robot}: tables in {built:.1f} s (built or read from the cache); load {os.getloadavg()[0]:.1f}")
    for tb in tabled.pair_tables:
        pair = f"{tabled.bodies[tb.body_a]}/{tabled.bodies[tb.body_b]}"
        print(f"  {pair:40} joints {tb.joints} cells {tb.count[0]} x {tb.count[1]}: {tb.free.mean():.1%} free")
    world = World(())
    q = np.random.default_rng(7).uniform(model.lower, model.upper, (args.states, model.dof))
    with_tables = CollisionChecker(model, tabled, world).check(q).valid
    capsules = CollisionChecker(model, fitted, world).check(q).valid
    contact = ExactChecker(model, fitted, world).contact(q).contact
    false_free = int((with_tables & contact).sum())
    print(
        f"  {args.states} random states: coal self-free {(~contact).mean():.1%}; "
        f"fitted capsules {capsules.mean():.1%}; capsules + tables {with_tables.mean():.1%}; false-free {false_free}"
    )


if __name__ == "__main__":
    main()
