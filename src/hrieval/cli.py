"""``hrieval``: a thin command line over the library. Every command is a function users can also call.

User errors (:class:`hrieval.errors.HrievalError`) are caught once here, printed, and exit with status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Sequence

from hrieval import __version__
from hrieval.errors import HrievalError


def _quiet_native_leaks() -> None:
    # nanobind reports "leaked instances" of OMPL objects at interpreter exit: harmless, noisy.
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
                "experiment": rec.experiment,
                "query": rec.query,
                "run": rec.run,
                "seed": rec.seed,
                "planner": r.planner,
                "status": r.status.name,
                "reason": r.reason,
                "times_s": {"T": t.total, "ppt": t.plan, "it": t.interpolate, "st": t.simplify, "pt": t.process},
                "metrics": None
                if r.metrics is None
                else {
                    "length": r.metrics.length,
                    "smoothness": r.metrics.smoothness,
                    "clearance_mean": r.metrics.clearance_mean,
                    "clearance_min": r.metrics.clearance_min,
                    "tcp_length_m": r.metrics.tcp_length_m,
                    "correct": r.metrics.correct,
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


def _tqdm_progress(desc: str):
    from tqdm import tqdm

    bar = {"bar": None}

    def update(p) -> None:
        if bar["bar"] is None:
            bar["bar"] = tqdm(total=p.total, desc=desc, unit="run", dynamic_ncols=True)
        b = bar["bar"]
        b.n = p.done
        b.set_postfix(failures=p.failures, skipped=p.skipped, refresh=False)
        b.refresh()
        if p.done >= p.total:
            b.close()

    return update


def _cmd_bench(args: argparse.Namespace) -> int:
    from hrieval.campaign.runner import run_campaign
    from hrieval.report import format_table1, write_report
    from hrieval.report.analysis import analyse

    summary = run_campaign(
        args.scenario,
        db_path=args.db,
        runs=args.runs,
        quick=args.quick,
        workers=args.workers,
        executor=args.executor,
        scheduler=args.scheduler,
        progress=None if args.no_progress else _tqdm_progress("campaign"),
        reuse_roadmap=args.reuse_roadmap,
        experiments=args.experiment or None,
        planners=args.planner or None,
        seed=args.seed,
        time_limit=args.time_limit,
    )
    print(
        f"campaign {summary.name!r} (id {summary.campaign_id}): {summary.runs_recorded} runs recorded, "
        f"{summary.runs_skipped} already stored, {summary.failures} without an exact solution, "
        f"{summary.wall_time_s:.1f} s on {summary.workers} {summary.executor} worker(s) -> {summary.db_path}"
    )
    print(format_table1(analyse(args.db, campaign=summary.campaign_id)))
    if not args.no_report:
        paths = write_report(args.db, args.report_dir, campaign=summary.campaign_id)
        print(f"report: {getattr(paths, 'html', args.report_dir)}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from hrieval.report import format_table1, write_report
    from hrieval.report.analysis import analyse

    print(format_table1(analyse(args.db, campaign=args.campaign)))
    paths = write_report(args.db, args.out, campaign=args.campaign)
    print(f"report: {getattr(paths, 'html', args.out)}")
    for f in getattr(paths, "dynamic", ()):
        print(f"dynamic report: {f}")
    return 0


def _cmd_migrate(args: argparse.Namespace) -> int:
    from hrieval.store.db import migrate_store

    before, after = migrate_store(args.db)
    print(f"{args.db}: schema version {before} -> {after}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from hrieval.store.export import export

    for path in export(args.db, fmt=args.format, out=args.out, campaign=args.campaign):
        print(path)
    return 0


def _cmd_sense(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hrieval.perception import run_sense, write_stage_figure

    report = run_sense(args.experiment, args.input, args.frames, bag=args.bag, write_bag=args.write_bag, seed=args.seed)
    print(report.table())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for path in write_stage_figure([report], out / f"stage_times_{args.input}"):
        print(f"figure: {path}")
    return 0


def _cmd_live(args: argparse.Namespace) -> int:
    from hrieval.live import run_live

    def show(event) -> None:
        if event.kind == "plan":
            rec = event.data.get("record")
            if rec is None:
                return
            m = rec.metrics or {}
            t = (rec.times_s or {}).get("T")
            line = (
                f"t={event.time_s:7.2f}s mode {rec.mode} it {rec.sequence:>3} {rec.target:<8} {rec.status:<13}"
                + (f" T {t * 1e3:7.2f} ms" if isinstance(t, float) else "")
                + (f" length {m['length']:.3f}" if isinstance(m.get("length"), float) else "")
                + (f" clearance min {m['clearance_min']:.3f} m" if isinstance(m.get("clearance_min"), float) else "")
                + f" -> {rec.outcome}"
            )
            print(line + (f" ({rec.reason})" if rec.reason else ""))
        elif event.kind in ("mode", "stop"):
            print(f"t={event.time_s:7.2f}s {event.kind}: {event.data}")
        elif event.kind == "scene" and int(event.time_s) % 10 == 0:
            rate = event.data.get("rate_hz") or event.data.get("rate")
            if rate:
                print(f"t={event.time_s:7.2f}s scene update rate {float(rate):.1f} Hz")

    summary = run_live(
        args.experiment,
        args.planner,
        input=args.input,
        iterations=args.iterations,
        seed=args.seed,
        db_path=args.db,
        on_event=None if args.quiet else show,
        realtime=args.realtime,
    )
    print(
        f"{summary.plans} plans ({summary.solved} solved, {summary.completed} executed), {summary.stops} stops, "
        f"{summary.replans} replans, {summary.collisions} executed samples in contact "
        f"({summary.contact_plans} plans, deepest {summary.penetration_max_m * 1e3:.1f} mm); scene update "
        f"{summary.scene_update_hz:.1f} Hz ({summary.frames_dropped} of {summary.frames_received} frames dropped); "
        f"metrics {summary.metrics_ms_mean:.2f} ms/plan; frame-to-plan p50 {summary.frame_to_plan_ms_p50:.1f} ms; "
        f"min separation {summary.min_separation_m:.3f} m -> {summary.db_path}"
    )
    return 0


def _cmd_dynamic(args: argparse.Namespace) -> int:
    from hrieval.live import run_dynamic

    def progress(label: str, done: int, total: int) -> None:
        print(f"[{done}/{total}] {label}", flush=True)

    summary = run_dynamic(quick=args.quick, db_path=args.db, progress=progress, out_dir=args.out)
    for inp, rate in summary.update_rates.items():
        print(f"scene update ({inp}): {rate.get('hz', float('nan')):.1f} Hz, median {rate.get('median_ms', 0):.1f} ms")
    for run in summary.runs:
        print(
            f"{run.experiment} {run.input} {run.planner}: {run.solved}/{run.plans} solved, "
            f"{run.contact_plans} plans with ground-truth contact (deepest {run.penetration_max_m * 1e3:.1f} mm)"
        )
    for f in summary.files:
        print(f"report: {f}")
    print(f"dynamic campaign done in {summary.wall_time_s:.0f} s -> {summary.db_path}")
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    import signal
    import threading

    from hrieval.server.app import serve

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with serve(host=args.host, port=args.port, db_path=args.db, report_dir=args.report_dir) as bridge:
        token = f"?token={bridge.token}" if bridge.token_required else ""
        print(
            f"rosbridge v2 on ws://{bridge.host}:{bridge.port}  dashboard {bridge.page_url('/')}{token}  "
            f"app {bridge.page_url('/app')}{token}",
            flush=True,
        )
        if args.experiment:
            from hrieval.live.bridge import attach_to_bridge  # the live loop driven by the app

            attach_to_bridge(
                bridge, experiment=args.experiment, planner=args.planner, input=args.input, db_path=args.db, stop=stop
            )
        with contextlib.suppress(KeyboardInterrupt):
            stop.wait()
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

    bench = sub.add_parser("bench", help="static campaign: E1-E3 x manoeuvres x planners x runs, stored + Table 1")
    bench.add_argument("scenario", nargs="?", default="paper_static", help="scenario name or YAML/TOML file")
    bench.add_argument("--quick", action="store_true", help="5 runs per series (the README's main job)")
    bench.add_argument("--runs", type=int, default=None, help="runs per series (default: the scenario's, 50)")
    bench.add_argument("--experiment", action="append", help="only these experiments (repeatable)")
    bench.add_argument("--planner", action="append", help="only these planners (repeatable)")
    bench.add_argument("--workers", type=int, default=None, help="parallel runs (default: one per core)")
    bench.add_argument("--executor", choices=("local", "dask"), default="local")
    bench.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    bench.add_argument("--reuse-roadmap", action="store_true", help="PRM/SPARS keep their roadmap per scene")
    bench.add_argument("--seed", type=int, default=None, help="campaign seed (default: the scenario's)")
    bench.add_argument("--time-limit", type=float, default=None, help="seconds per run (default: the scenario's)")
    bench.add_argument("--db", default="hrieval.db", help="SQLite result file (default ./hrieval.db)")
    bench.add_argument("--report-dir", default="report", help="where the HTML report goes (default report/)")
    bench.add_argument("--no-report", action="store_true", help="do not write the report")
    bench.add_argument("--no-progress", action="store_true", help="no progress bar")
    bench.set_defaults(func=_cmd_bench)

    report = sub.add_parser("report", help="Table 1, statistics, figures and an HTML page of a stored campaign")
    report.add_argument("db", nargs="?", default="hrieval.db")
    report.add_argument("--out", default="report")
    report.add_argument("--campaign", default=None, help="campaign id or name (default: the last one)")
    report.set_defaults(func=_cmd_report)

    migrate = sub.add_parser("migrate", help="migrate a result database to this hrieval's schema (lossless)")
    migrate.add_argument("db", nargs="?", default="hrieval.db")
    migrate.set_defaults(func=_cmd_migrate)

    export = sub.add_parser("export", help="export a campaign as OMPL benchmark logs, CSV or Parquet")
    export.add_argument("db", nargs="?", default="hrieval.db")
    export.add_argument("--format", choices=("ompl", "csv", "parquet"), default="ompl")
    export.add_argument("--out", default="logs")
    export.add_argument("--campaign", default=None)
    export.set_defaults(func=_cmd_export)

    sense = sub.add_parser("sense", help="perception: scene update rate and stage times (synthetic Kinect or bag)")
    sense.add_argument("--experiment", "-e", default="E2")
    sense.add_argument("--input", choices=("depth", "pointcloud"), default="depth")
    sense.add_argument("--frames", type=int, default=300)
    sense.add_argument("--bag", default=None, help="read frames from a ROS 1/2 bag instead of rendering")
    sense.add_argument("--write-bag", default=None, help="also write the rendered frames to this bag")
    sense.add_argument("--seed", type=int, default=0)
    sense.add_argument("--out", default="report", help="where the stage-time figure goes")
    sense.set_defaults(func=_cmd_sense)

    live = sub.add_parser("live", help="the paper's Algorithm 1 in a dynamic scene, every plan evaluated and stored")
    live.add_argument("--experiment", "-e", default="E1")
    live.add_argument("--planner", "-p", default="RRTConnect")
    live.add_argument("--input", choices=("depth", "pointcloud", "ground_truth"), default="depth")
    live.add_argument("--iterations", type=int, default=100)
    live.add_argument("--seed", type=int, default=0)
    live.add_argument("--db", default="hrieval.db")
    live.add_argument("--realtime", action="store_true", help="wall clock instead of the simulated clock")
    live.add_argument("--quiet", action="store_true")
    live.set_defaults(func=_cmd_live)

    dyn = sub.add_parser("dynamic", help="dynamic campaign (paper Fig. 10): E1-E3 x planners x both inputs")
    dyn.add_argument("--quick", action="store_true", help="fewer iterations")
    dyn.add_argument("--db", default="hrieval.db")
    dyn.add_argument("--out", default="report")
    dyn.set_defaults(func=_cmd_dynamic)

    srv = sub.add_parser("serve", help="rosbridge v2 endpoint + phone app (/app) + dashboard (/)")
    srv.add_argument("--host", default="127.0.0.1", help="bind address (non-loopback requires the token)")
    srv.add_argument("--port", type=int, default=9090)
    srv.add_argument("--experiment", "-e", default=None, help="run the live loop for this experiment")
    srv.add_argument("--planner", "-p", default="RRTConnect")
    srv.add_argument("--input", choices=("depth", "pointcloud", "ground_truth"), default="depth")
    srv.add_argument("--db", default="hrieval.db")
    srv.add_argument("--report-dir", default="report")
    srv.set_defaults(func=_cmd_serve)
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
