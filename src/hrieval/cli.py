"""``hrieval``: a thin command line over the library. Every command is a function users can also call.

User errors (:class:`hrieval.errors.HrievalError`) are caught once here, printed, and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence

from hrieval import __version__
from hrieval.errors import HrievalError


def _quiet_native_leaks() -> None:
    # nanobind reports "leaked instances" of OMPL objects at interpreter exit: harmless, noisy.
    try:
        import nanobind  # noqa: F401
    except ImportError:
        pass
    os.environ.setdefault("NB_LEAK_CHECK", "0")


def _cmd_plan(args: argparse.Namespace) -> int:
    from hrieval.planning.backend import PipelineConfig
    from hrieval.planning.runs import plan_runs

    pipeline = PipelineConfig(
        simplify=not args.no_simplify,
        interpolate=not args.no_interpolate,
        distance=args.distance,
        smoothness=args.smoothness,
    )
    header = (
        f"{'query':<7} {'run':>3} {'status':<13} {'T ms':>8} {'ppt':>7} {'it':>6} {'st':>7} {'pt':>6} "
        f"{'length':>7} {'smooth':>7} {'clr mean':>8} {'clr min':>7} {'tcp m':>6}"
    )
    if not args.json:
        print(f"experiment {args.experiment}, planner {args.planner}, {args.runs} run(s) per manoeuvre")
        print(header)
    for rec in plan_runs(
        args.experiment,
        args.planner,
        runs=args.runs,
        manoeuvres=tuple(args.manoeuvre) if args.manoeuvre else None,
        time_limit=args.time_limit,
        seed=args.seed,
        pipeline=pipeline,
        robot=args.robot,
        reuse_roadmap=args.reuse_roadmap,
    ):
        r = rec.result
        t = r.times
        if args.json:
            out = {
                "experiment": rec.experiment, "query": rec.query, "run": rec.run, "seed": rec.seed,
                "planner": r.planner, "status": r.status.name, "reason": r.reason,
                "times_s": {"T": t.total, "ppt": t.plan, "it": t.interpolate, "st": t.simplify, "pt": t.process},
                "metrics": None if r.metrics is None else {
                    "length": r.metrics.length, "smoothness": r.metrics.smoothness,
                    "clearance_mean": r.metrics.clearance_mean, "clearance_min": r.metrics.clearance_min,
                    "tcp_length_m": r.metrics.tcp_length_m, "correct": r.metrics.correct,
                    "waypoints": r.metrics.waypoints,
                },
            }
            print(json.dumps(out))
            continue
        ms = 1e3
        row = (
            f"{rec.query.split('/')[-1]:<7} {rec.run:>3} {r.status.name:<13} {t.total * ms:8.2f} {t.plan * ms:7.2f} "
            f"{t.interpolate * ms:6.2f} {t.simplify * ms:7.2f} {t.process * ms:6.2f} "
        )
        if r.metrics is not None:
            m = r.metrics
            row += (
                f"{m.length:7.3f} {m.smoothness:7.3f} {m.clearance_mean:8.4f} {m.clearance_min:7.4f} "
                f"{m.tcp_length_m:6.3f}"
            )
            if not m.correct:
                row += "  NOT CORRECT"
        if r.reason:
            row += f"  ({r.reason})"
        print(row)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from hrieval.planning.configs import PLANNERS

    p = argparse.ArgumentParser(prog="hrieval", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"hrieval {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    plan = sub.add_parser("plan", help="plan an experiment's manoeuvres with one planner and print the metrics")
    plan.add_argument("--experiment", "-e", default="E1", help="E1, E2 or E3 (default E1)")
    plan.add_argument("--planner", "-p", default="RRTConnect", help=f"one of {', '.join(PLANNERS)} (KPIECE too)")
    plan.add_argument("--runs", "-n", type=int, default=5, help="runs per manoeuvre (default 5)")
    plan.add_argument("--manoeuvre", "-m", action="append", help="M1 or M2 (repeatable; default both)")
    plan.add_argument("--time-limit", type=float, default=5.0, help="seconds per plan (default 5)")
    plan.add_argument("--seed", type=int, default=0, help="seed of the first run; run k uses seed + k")
    plan.add_argument("--robot", default="ur3", help="ur3 (default), ur3_full_range, ur5, ur10 or a URDF path")
    plan.add_argument("--distance", choices=("l2", "l1"), default="l2", help="joint distance of the metrics")
    plan.add_argument("--smoothness", choices=("moveit", "ompl"), default="moveit", help="smoothness formula")
    plan.add_argument("--no-simplify", action="store_true", help="skip path simplification")
    plan.add_argument("--no-interpolate", action="store_true", help="skip path interpolation")
    plan.add_argument("--reuse-roadmap", action="store_true", help="PRM/SPARS keep their roadmap across runs")
    plan.add_argument("--json", action="store_true", help="one JSON object per run")
    plan.set_defaults(func=_cmd_plan)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    _quiet_native_leaks()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except HrievalError as exc:
        print(f"hrieval: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hrieval: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
