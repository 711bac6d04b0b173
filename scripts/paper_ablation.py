"""The ablations behind docs/results/paper.md: which setting moves our Table 1 towards the paper's.

    python scripts/paper_ablation.py --out ablation/ [--runs 50] [--moveit-runs 10] [--workers 2]

Runs five campaigns into ``OUT/<name>.db`` (resumable: a rerun skips what is stored) and prints the Table 1
comparison of scripts/paper_table.py for all of them:

``static``            paper_static as shipped (L2, simplification on, PRM/SPARS stop at the first solution, 5 s)
``static_nosimplify`` the same without path simplification (MoveIt simplifies; the probe of issue #7 did not)
``static_l1``         the same with MoveIt's L1 joint distance for length and smoothness
``moveit``            paper_moveit: L1, PRM and SPARS to the 10 s time limit (MoveIt's benchmark defaults)
``moveit_nosimplify`` paper_moveit without simplification

The two ``moveit`` campaigns cost about 2 planners × 6 queries × runs × 10 s of CPU; ``--moveit-runs``
keeps them short (the paper ran 50).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from hrieval.campaign.runner import run_campaign
from hrieval.campaign.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from paper_table import campaign_table  # noqa: E402


def variants():
    static = load_scenario("paper_static")
    moveit = load_scenario("paper_moveit")

    def pipe(s, **kw):
        return dataclasses.replace(s, pipeline=dataclasses.replace(s.pipeline, **kw))

    return {
        "static": (static, False),
        "static_nosimplify": (dataclasses.replace(pipe(static, simplify=False), name="paper_static_nosimplify"), False),
        "static_l1": (dataclasses.replace(pipe(static, distance="l1"), name="paper_static_l1"), False),
        "moveit": (moveit, True),
        "moveit_nosimplify": (dataclasses.replace(pipe(moveit, simplify=False), name="paper_moveit_nosimplify"), True),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("ablation"), help="folder of the databases")
    ap.add_argument("--runs", type=int, default=50, help="runs per series of the static variants")
    ap.add_argument("--moveit-runs", type=int, default=10, help="runs per series of the moveit variants")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    ap.add_argument("--only", nargs="*", default=None, help="run only these variants")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    dbs = []
    for name, (scenario, slow) in variants().items():
        db = args.out / f"{name}.db"
        if args.only is None or name in args.only:
            summary = run_campaign(
                scenario, db_path=db, runs=args.moveit_runs if slow else args.runs, workers=args.workers
            )
            print(
                f"{name}: {summary.runs_recorded} runs recorded, {summary.runs_skipped} stored before, "
                f"{summary.wall_time_s:.0f} s, {summary.status_counts}",
                file=sys.stderr,
            )
        if db.exists():
            dbs.append(str(db))
    print("\n\n".join(campaign_table(db) for db in dbs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
