"""``hrieval``: a thin command line over the library. Every command is a function users can also call.

User errors (:class:`hrieval.errors.HrievalError`) are caught once here, printed, and exit with status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

from hrieval import __version__
from hrieval.errors import HrievalError


def _quiet_native_leaks() -> None:
    # nanobind reports "leaked instances" of OMPL objects at interpreter exit: harmless, noisy.
    os.environ.setdefault("NB_LEAK_CHECK", "0")


@dataclass(frozen=True)
class PlanColumn:
    """One numeric column of the ``hrieval plan`` table: a field of a run, its unit and its format."""

    label: str
    """Header text, e.g. ``"ppt"``."""
    unit: str
    """Unit printed under the header, e.g. ``"ms"`` (``"-"`` for a count or a ratio)."""
    value: Callable[[Any], float | None]
    """The column's value of a :class:`~hrieval.planning.runs.RunRecord`; None when the run has none."""
    digits: int = 2
    """Decimals printed."""

    @property
    def width(self) -> int:
        return max(len(self.label), len(self.unit), 5 + self.digits)

    def cell(self, record: Any) -> str:
        v = self.value(record)
        return f"{'-' if v is None else f'{v:.{self.digits}f}':>{self.width}}"


def _metric(name: str, scale: float = 1.0) -> Callable[[Any], float | None]:
    """A figure of the run's metrics row (:meth:`hrieval.planning.runs.RunRecord.metrics_row`), None without it."""

    def get(rec: Any) -> float | None:
        m = rec.metrics_row()
        return None if m is None or name not in m else float(m[name]) * scale

    return get


def _time(name: str) -> Callable[[Any], float | None]:
    return lambda rec: float(getattr(rec.result.times, name)) * 1e3


#: Unit of the smoothness per formula (docs/metrics.md §1): MoveIt's is a mean squared turn angle, OMPL's a squared
#: turn per joint-space path length.
SMOOTHNESS_UNITS = {"moveit": "rad^2", "ompl": "1/rad^2"}


def plan_columns(*, smoothness: str = "moveit") -> tuple[PlanColumn, ...]:
    """The numeric columns of ``hrieval plan``, each with its unit (times in ms, joint length in rad).

    A new per-run figure is one more entry here (label, unit, how to read it from the run); the header, the
    unit line, the rows and the median line follow.
    """
    return (
        PlanColumn("T", "ms", _time("total")),
        PlanColumn("ppt", "ms", _time("plan")),
        PlanColumn("it", "ms", _time("interpolate")),
        PlanColumn("st", "ms", _time("simplify")),
        PlanColumn("pt", "ms", _time("process")),
        PlanColumn("length", "rad", _metric("length"), digits=3),
        PlanColumn("smooth", SMOOTHNESS_UNITS[smoothness], _metric("smoothness"), digits=3),
        PlanColumn("clr mean", "m", _metric("clearance_mean"), digits=4),
        PlanColumn("clr min", "m", _metric("clearance_min"), digits=4),
        PlanColumn("person", "m", _metric("clearance_person_min"), digits=4),
        PlanColumn("bound", "m", _metric("clearance_bound_min"), digits=4),
        PlanColumn("tcp", "m", _metric("tcp_length_m"), digits=3),
    )


_KEY_WIDTHS = (7, 3, 13)  # query, run, status


def plan_header(columns: Sequence[PlanColumn]) -> str:
    """The two header lines of ``hrieval plan``'s table: the column labels, and their units under them."""
    q, r, st = _KEY_WIDTHS
    names = f"{'query':<{q}} {'run':>{r}} {'status':<{st}} " + " ".join(f"{c.label:>{c.width}}" for c in columns)
    units = f"{'':<{q}} {'':>{r}} {'':<{st}} " + " ".join(f"{c.unit:>{c.width}}" for c in columns)
    return f"{names}\n{units}"


def plan_row(rec: Any, columns: Sequence[PlanColumn]) -> str:
    """One run's line of the table (a :class:`hrieval.planning.runs.RunRecord`-like ``rec``)."""
    q, r, st = _KEY_WIDTHS
    res = rec.result
    row = f"{rec.query.split('/')[-1]:<{q}} {rec.run:>{r}} {res.status.name:<{st}} "
    row += " ".join(c.cell(rec) for c in columns)
    if res.metrics is not None and not res.metrics.correct:
        row += "  NOT CORRECT"
    if res.reason:
        row += f"  ({res.reason})"
    return row


def plan_summary(records: Sequence[Any], columns: Sequence[PlanColumn]) -> str:
    """Median of each column over the solved runs, and the solved count."""
    import statistics

    q, r, st = _KEY_WIDTHS
    solved = [rec for rec in records if rec.result.solved]
    cells = []
    for c in columns:
        values = sorted(v for v in (c.value(rec) for rec in solved) if v is not None)
        cells.append(f"{'-' if not values else f'{statistics.median(values):.{c.digits}f}':>{c.width}}")
    head = f"{'median':<{q}} {'':>{r}} {f'{len(solved)}/{len(records)} solved':<{st}} "
    return head + " ".join(cells)


def check_plan_args(
    *, experiment: str, planner: str, runs: int, manoeuvres: Sequence[str] | None, time_limit: float, robot: str
) -> None:
    """Reject bad ``hrieval plan`` arguments before anything heavy is imported (each check is milliseconds).

    The checks that need no NumPy come first, so a mistyped planner is refused at interpreter start-up cost.
    """
    import math

    from hrieval.errors import PlanningError, SceneError, unknown_name
    from hrieval.planning.configs import resolve_planner

    resolve_planner(planner)
    if runs < 1:
        raise PlanningError(f"--runs is {runs}; expected at least 1 run per manoeuvre")
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise PlanningError(f"--time-limit is {time_limit}; expected a positive number of seconds, e.g. 5")

    from hrieval.robot.model import resolve_robot_path
    from hrieval.scene.experiments import get_experiment

    exp = get_experiment(experiment)
    names = [m.name for m in exp.manoeuvres]
    for m in manoeuvres or ():
        if m not in names:
            raise SceneError(unknown_name("manoeuvre", m, names))
    resolve_robot_path(robot)


def _cmd_plan(args: argparse.Namespace) -> int:
    check_plan_args(
        experiment=args.experiment,
        planner=args.planner,
        runs=args.runs,
        manoeuvres=args.manoeuvre,
        time_limit=args.time_limit,
        robot=args.robot,
    )
    import json

    from hrieval.planning.backend import PipelineConfig
    from hrieval.planning.runs import plan_runs

    pipeline = PipelineConfig(
        simplify=not args.no_simplify,
        interpolate=not args.no_interpolate,
        distance=args.distance,
        smoothness=args.smoothness,
    )
    budget = _budget(args.budget_states)  # a bad budget fails before anything is printed
    columns = plan_columns(smoothness=args.smoothness)
    records: list[Any] = []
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
        budget=budget,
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
                "metrics": rec.metrics_row(),
            }
            print(json.dumps(out))
            continue
        if not records:  # the header once the arguments proved valid (plan_runs checks lazily)
            print(f"experiment {rec.experiment}, planner {r.planner}, {args.runs} run(s) per manoeuvre")
            print(plan_header(columns))
        records.append(rec)
        print(plan_row(rec, columns), flush=True)
    if records:
        print(plan_summary(records, columns))
    return 0


#: Progress bars still drawn; closed (ending their line) before "interrupted" is printed.
_OPEN_BARS: list[Any] = []


_BUDGET_HELP = "work budget per plan: stop after N checked states (same plans under any load)"


def _budget(states: int | None):
    from hrieval.planning.configs import WorkBudget

    return None if states is None else WorkBudget(states=states)


def _tqdm_progress(desc: str):
    from tqdm import tqdm

    bar: dict[str, Any] = {"bar": None}  # the tqdm bar, made on the first update

    def update(p) -> None:
        if p.stage == "compiling":
            print("compiling kernels (first run only) ...", file=sys.stderr, flush=True)
            return
        if bar["bar"] is None:
            bar["bar"] = tqdm(total=p.total, desc=desc, unit="run", dynamic_ncols=True)
            _OPEN_BARS.append(bar["bar"])
        b = bar["bar"]
        b.n = p.done
        b.set_postfix(failures=p.failures, skipped=p.skipped, refresh=False)
        b.refresh()
        if p.done >= p.total:
            b.close()

    return update


def _preloading(figures: bool) -> threading.Thread:
    """A thread importing what the report will use (``hrieval.report.preload``) while the campaign warms up."""
    from hrieval.report import preload

    def run() -> None:
        with contextlib.suppress(Exception):  # a missing module raises where the report needs it
            preload(figures=figures)

    thread = threading.Thread(target=run, name="hrieval-preload", daemon=True)
    thread.start()
    return thread


def _cmd_bench(args: argparse.Namespace) -> int:
    from hrieval.campaign.runner import run_campaign
    from hrieval.report import format_table1, write_report
    from hrieval.report.analysis import analyse

    problem_args = (
        args.robot,
        args.srdf,
        args.problem_set,
        args.limit,
        args.spheres,
        args.self_spheres,
        args.resolution,
        args.exact_primitives or None,
        args.pair_tables or None,
    )
    if args.problems is not None or any(a is not None for a in problem_args):
        return _cmd_bench_problems(args)

    preloading = _preloading(figures=not args.no_report)
    bar = None if args.no_progress else _tqdm_progress("campaign")

    def progress(p) -> None:
        if p.stage == "runs":
            preloading.join()  # done before the first timed run: nothing of this process competes with it
        if bar is not None:
            bar(p)

    summary = run_campaign(
        args.scenario,
        db_path=args.db,
        runs=args.runs,
        quick=args.quick,
        workers=args.workers,
        executor=args.executor,
        scheduler=args.scheduler,
        progress=progress,
        reuse_roadmap=args.reuse_roadmap,
        experiments=args.experiment or None,
        planners=args.planner or None,
        seed=args.seed,
        time_limit=args.time_limit,
        budget_states=args.budget_states,
    )
    preloading.join()
    print(
        f"campaign {summary.name!r} (id {summary.campaign_id}): {summary.runs_recorded} runs recorded, "
        f"{summary.runs_skipped} already stored, {summary.failures} without an exact solution, "
        f"{summary.wall_time_s:.1f} s on {summary.workers} {summary.executor} worker(s) -> {summary.db_path}"
    )
    analysed = analyse(args.db, campaign=summary.campaign_id)
    print(format_table1(analysed))
    if not args.no_report:
        paths = write_report(args.db, args.report_dir, campaign=summary.campaign_id, analysed=analysed)
        print(f"report: {getattr(paths, 'html', args.report_dir)}")
    return 0


def _cmd_bench_problems(args: argparse.Namespace) -> int:
    """``hrieval bench --problems SET --robot URDF --srdf SRDF``: a problem set (MotionBenchMaker) as a campaign."""
    from hrieval.campaign.problems import problem_set_scenario, select_problems
    from hrieval.campaign.runner import run_campaign
    from hrieval.errors import CampaignError
    from hrieval.report.problems import format_problem_table, problem_table, write_problem_report

    if args.problems is None or not args.robot or not args.srdf:
        raise CampaignError("a problem-set campaign needs --problems FOLDER|TARBALL, --robot URDF and --srdf SRDF")
    if args.scenario != "paper_static" or args.experiment or args.reuse_roadmap:
        raise CampaignError("with --problems, pick problems with --scenario NAME and --limit N (no SCENARIO argument, "
                            "--experiment or --reuse-roadmap)")  # fmt: skip
    scenario = problem_set_scenario(
        args.problems,
        robot=args.robot,
        srdf=args.srdf,
        self_spheres=args.self_spheres,
        spheres=args.spheres,
        resolution=0.015 if args.resolution is None else args.resolution,
        exact_primitives=args.exact_primitives,
        pair_tables=args.pair_tables,
        planners=args.planner or ("RRTConnect",),
        time_limit=1.0 if args.time_limit is None else args.time_limit,
        seed=args.seed or 0,
    )
    names = select_problems(scenario, set_name=args.problem_set, limit=args.limit)
    bar = None if args.no_progress else _tqdm_progress("problems")
    summary = run_campaign(
        scenario,
        db_path=args.db,
        runs=args.runs or 1,
        workers=args.workers,
        executor=args.executor,
        scheduler=args.scheduler,
        progress=bar,
        experiments=names,
        budget_states=args.budget_states,
    )
    print(
        f"campaign {summary.name!r} (id {summary.campaign_id}): {summary.runs_recorded} runs recorded, "
        f"{summary.runs_skipped} already stored, {summary.wall_time_s:.1f} s on {summary.workers} worker(s) "
        f"-> {summary.db_path}"
    )
    table = problem_table(args.db, campaign=summary.campaign_id)
    print(format_problem_table(table))
    if not args.no_report:
        print(f"report: {write_problem_report(table, args.report_dir)}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from hrieval.report import format_table1, write_report
    from hrieval.report.analysis import analyse

    analysed = analyse(args.db, campaign=args.campaign)
    print(format_table1(analysed))
    paths = write_report(args.db, args.out, campaign=args.campaign, analysed=analysed)
    print(f"report: {getattr(paths, 'html', args.out)}")
    for f in getattr(paths, "dynamic", ()):
        print(f"dynamic report: {f}")
    return 0


def _cmd_recommend(args: argparse.Namespace) -> int:
    import json

    from hrieval.report.recommend import format_recommendation, recommend

    dbs = args.db or ["hrieval.db"]
    if args.for_scene:
        return _recommend_for_scene(args, dbs)
    if len(dbs) > 1:
        raise HrievalError(f"{len(dbs)} databases given; several databases only with --for-scene SCENARIO")
    rec = recommend(
        dbs[0],
        objective=args.objective,
        weights=args.weights,
        requirements=args.require or (),
        experiments=args.experiment or None,
        campaign=args.campaign,
        resamples=args.resamples,
        seed=args.seed,
        alpha=args.alpha,
    )
    print(json.dumps(rec.to_dict(), indent=1) if args.json else format_recommendation(rec))
    return 0


def _recommend_for_scene(args: argparse.Namespace, dbs: list[str]) -> int:
    import json

    from hrieval.campaign import load_scenario
    from hrieval.report.history import recommend_for_scene
    from hrieval.report.recommend import format_recommendation

    scenario = load_scenario(args.for_scene).to_dict()
    names = [e["name"] for e in scenario["experiments"]]
    wanted = (args.experiment or names[:1])[0]
    if wanted not in names:
        raise HrievalError(f"scenario {args.for_scene} has no experiment {wanted!r}; experiments: {', '.join(names)}")
    exp = next(e for e in scenario["experiments"] if e["name"] == wanted)
    scene = {"robot": scenario["robot"], **exp}
    res = recommend_for_scene(
        scene,
        dbs,
        objective=args.objective,
        weights=args.weights,
        requirements=args.require or (),
        resamples=args.resamples,
        seed=args.seed,
        alpha=args.alpha,
    )
    if args.json:
        out = res.recommendation.to_dict() | {
            "advice": res.advice,
            "nearest": [
                {
                    "db": str(d.db_path),
                    "campaign": d.campaign,
                    "experiment": d.experiment,
                    "distance_m": d.distance_m,
                    "parts": dict(d.parts),
                }
                for d in res.nearest[:5]
            ],
        }
        print(json.dumps(out, indent=1))
        return 0
    print(f"scene {wanted} of {args.for_scene}; nearest measured scenes (distance, m):")
    for d in res.nearest[:5]:
        print(f"  {d.distance_m:6.2f}  {d.campaign}/{d.experiment}  ({d.db_path})")
    print(format_recommendation(res.recommendation))
    print(f"advice for the new scene: {res.advice}")
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from hrieval.campaign.tune import tune

    objectives = tuple(o.strip() for o in (args.multi or args.objective).split(",") if o.strip())

    def show(t) -> None:
        vals = ", ".join(f"{o} {_objective_text(o, v)}" for o, v in zip(objectives, t.values, strict=True))
        print(f"{t.label}: {vals}", flush=True)

    res = tune(
        args.scenario,
        planner=args.planner,
        trials=args.trials,
        objectives=objectives,
        runs=args.runs,
        db_path=args.db,
        experiments=args.experiment or None,
        seed=args.seed,
        workers=args.workers,
        progress=None if args.quiet else show,
    )
    print(
        f"study {res.study_name} in {res.storage}: {len(res.trials)} trials ({res.ran} run now), "
        f"{'best' if len(objectives) == 1 else 'Pareto front'}:"
    )
    for t in res.best:
        vals = ", ".join(f"{o} {_objective_text(o, v)}" for o, v in zip(objectives, t.values, strict=True))
        params = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in t.params.items())
        print(f"  {t.label}: {vals} ({params})")
    if len(objectives) == 2 and args.plot:
        from hrieval.report.figures import pareto_figure

        fig = pareto_figure(
            [t.values for t in res.trials], [t.values for t in res.best], objectives, directions=res.directions
        )
        fig.savefig(args.plot, dpi=130)
        print(f"Pareto front: {args.plot}")
    return 0


def _objective_text(name: str, value: float) -> str:
    return f"{value * 1e3:.1f} ms" if name == "time" else f"{value:.4g}"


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
    import os
    from pathlib import Path

    from hrieval.errors import PerceptionError
    from hrieval.perception import run_sense, write_stage_figure

    out = Path(args.out)
    base = next(p for p in (out.absolute(), *out.absolute().parents) if p.exists())
    if not (base.is_dir() and os.access(base, os.W_OK | os.X_OK)):
        raise PerceptionError(
            f"cannot create the figure folder {out} ({base} is not a writable folder); give another --out"
        )
    if args.figure and args.bag:
        raise PerceptionError("--figure draws a frame of the synthetic scene; leave out --bag (or --figure)")
    frames = args.frames if args.frames is not None else (None if args.bag else 300)
    report = run_sense(args.experiment, args.input, frames, bag=args.bag, write_bag=args.write_bag, seed=args.seed)
    print(report.table())
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PerceptionError(
            f"cannot create the figure folder {out} ({exc.strerror}); give a writable --out"
        ) from None
    for path in write_stage_figure([report], out / f"stage_times_{args.input}"):
        print(f"figure: {path}")
    if args.figure:
        from hrieval.perception.fig11 import sense_figure

        fig = sense_figure(out / f"fig11_{args.input}", experiment=args.experiment, input=args.input,
                           frames=min(frames or 15, 15), seed=args.seed)  # fmt: skip
        print(f"figure: {fig.path} (Fig. 11: depth image, occupancy map, overlay; {fig.occupied_cells} cells)")
    return 0


def _cmd_live(args: argparse.Namespace) -> int:
    robot = _live_robot(args)
    if args.dry_run:
        from hrieval.live.robot import describe
        from hrieval.planning.configs import resolve_planner

        print(
            describe(
                robot,
                experiment=args.experiment,
                planner=resolve_planner(args.planner),
                input=args.input,
                iterations=args.iterations,
                db_path=args.db,
            )
        )
        return 0
    if args.figure is not None and (args.bag is not None or args.input == "ground_truth"):
        raise HrievalError(
            "--figure draws the synthetic sensor's frames: --input depth, pointcloud or raw_pointcloud, no --bag"
        )
    if args.figure_every < 0:
        raise HrievalError(f"--figure-every is {args.figure_every}; expected 0 (the first plan only) or more plans")
    if args.bag is not None:
        return _live_bag(args)
    return _live_sim(args, robot)


def _live_robot(args: argparse.Namespace) -> Any:
    """The robot of ``hrieval live`` (:func:`hrieval.live.robot.parse_robot`), names and counts refused before
    the live stack (NumPy, numba, OMPL, perception) loads."""
    from hrieval.planning.configs import resolve_planner

    resolve_planner(args.planner)
    if args.iterations < 1:
        raise HrievalError(f"--iterations is {args.iterations}; expected at least 1 plan")
    from hrieval.scene.experiments import get_experiment

    get_experiment(args.experiment)
    from hrieval.live.robot import parse_robot

    robot = parse_robot(args.robot, speed_scale=args.speed_scale)
    if args.bag is not None and (robot.real or args.speed_scale is not None):
        raise HrievalError(
            "--bag replays with the simulated robot: --robot ur-rtde:HOST and --speed-scale do not apply"
        )
    return robot


def _live_bag(args: argparse.Namespace) -> int:
    """``hrieval live --bag``: the live loop on a recorded session (:func:`hrieval.live.replay.replay_bag`)."""
    if args.input == "ground_truth":
        raise HrievalError("--bag replays recorded frames: --input depth or pointcloud (ground_truth: simulation only)")
    if args.realtime:
        raise HrievalError("--bag replays in bag time; --realtime is for the simulated scene only")
    from hrieval.live.replay import replay_bag

    result = replay_bag(
        args.bag,
        experiment=args.experiment,
        planner=args.planner,
        input=args.input,
        iterations=args.iterations,
        seed=args.seed,
        db_path=args.db,
        on_event=None if args.quiet else _show_live_event,
    )
    s = result.summary
    print(
        f"{args.bag}: {result.frames} frames, {result.goals} goals replayed; {s.plans} plans ({s.solved} solved, "
        f"{s.completed} executed), {s.stops} stops, {s.replans} replans; scene update {s.scene_update_hz:.1f} Hz; "
        f"min separation {s.min_separation_m:.3f} m -> {s.db_path}"
    )
    return 0


def _live_sim(args: argparse.Namespace, robot: Any) -> int:
    """``hrieval live`` on the simulated scene, with the simulated robot or a real one (``--robot``)."""
    from hrieval.live import run_live

    options: dict = {}
    if robot.speed_scale != 1.0:
        from hrieval.live.loop import LoopConfig

        options["config"] = LoopConfig(velocity_scale=robot.speed_scale, acceleration_scale=robot.speed_scale)
    if robot.real:
        from hrieval.live.robot import make_driver

        options["driver"] = make_driver(robot)  # connects; the loop starts from the robot's joint state
    summary = run_live(
        args.experiment,
        args.planner,
        input=args.input,
        iterations=args.iterations,
        seed=args.seed,
        db_path=args.db,
        on_event=None if args.quiet else _show_live_event,
        realtime=args.realtime or robot.real,
        figure_dir=args.figure,
        figure_every=args.figure_every,
        **options,
    )
    for note in summary.notes:
        print(note)
    print(
        f"{summary.plans} plans ({summary.solved} solved, {summary.completed} executed), {summary.stops} stops, "
        f"{summary.replans} replans, {summary.collisions} executed samples in contact "
        f"({summary.contact_plans} plans, deepest {summary.penetration_max_m * 1e3:.1f} mm); scene update "
        f"{summary.scene_update_hz:.1f} Hz ({summary.frames_dropped} of {summary.frames_received} frames dropped); "
        f"metrics {summary.metrics_ms_mean:.2f} ms/plan; frame-to-plan p50 {summary.frame_to_plan_ms_p50:.1f} ms; "
        f"min separation {summary.min_separation_m:.3f} m -> {summary.db_path}"
    )
    return 0


def _show_live_event(event) -> None:
    """Print the live loop's plans, mode changes and stops, and the scene update rate every 10 s."""
    if event.kind == "plan":
        rec = event.data.get("record")
        if rec is not None:
            print(_live_plan_line(event.time_s, rec))
    elif event.kind in ("mode", "stop"):
        data = {k: v for k, v in event.data.items() if k != "trajectory"}
        print(f"t={event.time_s:7.2f}s {event.kind}: {data}")
    elif event.kind == "scene" and int(event.time_s) % 10 == 0:
        rate = event.data.get("rate_hz") or event.data.get("rate")
        if rate:
            print(f"t={event.time_s:7.2f}s scene update rate {float(rate):.1f} Hz")


def _live_plan_line(time_s: float, rec) -> str:
    """One plan of ``hrieval live``: scene time, mode, iteration, target, status, T, length, clearance, outcome."""
    m = rec.metrics or {}
    t = (rec.times_s or {}).get("T")
    line = (
        f"t={time_s:7.2f}s mode {rec.mode} it {rec.sequence:>3} {rec.target:<8} {rec.status:<13}"
        + (f" T {t * 1e3:7.2f} ms" if isinstance(t, float) else "")
        + (f" length {m['length']:.3f}" if isinstance(m.get("length"), float) else "")
        + (f" clearance min {m['clearance_min']:.3f} m" if isinstance(m.get("clearance_min"), float) else "")
        + f" -> {rec.outcome}"
    )
    return line + (f" ({rec.reason})" if rec.reason else "")


def update_rate_line(inp: str, rate: dict[str, float]) -> str:
    """One input's scene update line of ``hrieval dynamic``, from :func:`hrieval.report.dynamic.update_rates`."""
    nan = float("nan")
    return (
        f"scene update ({inp}): {rate.get('hz', nan):.1f} Hz, mean {rate.get('mean_ms', nan):.1f} ms, "
        f"median {rate.get('median_run_ms', nan):.1f} ms (median of the runs' means)"
    )


def _cmd_dynamic(args: argparse.Namespace) -> int:
    from hrieval.live import run_dynamic

    def progress(label: str, done: int, total: int) -> None:
        print(f"[{done}/{total}] {label}", flush=True)

    resume = args.resume_key or bool(args.resume)
    summary = run_dynamic(
        quick=args.quick, db_path=args.db, progress=progress, out_dir=args.out, resume=resume, workers=args.workers
    )
    for inp, rate in summary.update_rates.items():
        print(update_rate_line(inp, rate))
    for run in summary.runs:
        print(
            f"{run.experiment} {run.input} {run.planner}: {run.solved}/{run.plans} solved, "
            f"{run.contact_plans} plans with ground-truth contact (deepest {run.penetration_max_m * 1e3:.1f} mm)"
        )
    for f in summary.files:
        print(f"report: {f}")
    print(f"dynamic campaign done in {summary.wall_time_s:.0f} s -> {summary.db_path}")
    return 0


def _recommendation_card(db_path: str | os.PathLike[str]) -> dict:
    from pathlib import Path

    from hrieval.report.recommend import recommendation_card  # imported on the first listing, not at start-up

    return recommendation_card(Path(db_path))


def _cmd_serve(args: argparse.Namespace) -> int:
    import signal
    import threading

    from hrieval.server.app import serve

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    # the server is below the report layer: the CLI hands it the ranking for the dashboard's campaign cards
    with serve(
        host=args.host, port=args.port, db_path=args.db, report_dir=args.report_dir, recommender=_recommendation_card
    ) as bridge:
        print(
            f"rosbridge v2 on {bridge.url}  dashboard {bridge.page_url('/')}  app {bridge.page_url('/app')}",
            flush=True,
        )
        if args.experiment:
            from hrieval.live.topics import attach_to_bridge  # the live loop driven by the app

            attach_to_bridge(
                bridge, experiment=args.experiment, planner=args.planner, input=args.input, db_path=args.db, stop=stop
            )
        with contextlib.suppress(KeyboardInterrupt):
            stop.wait()
    return 0


def _cmd_ros(args: argparse.Namespace) -> int:
    import signal
    import threading

    from hrieval.ros.config import load_config
    from hrieval.ros.node import run_node

    config = load_config(
        args.config, remaps=tuple(args.topic or ()), input=args.input, wait_for_app=args.wait_for_app or None
    )
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if args.rosbridge is not None:
        from hrieval.ros.rosbridge_client import parse_url, run_rosbridge

        parse_url(args.rosbridge)
        node = run_rosbridge(
            args.rosbridge,
            stop=stop,
            experiment=args.experiment,
            planner=args.planner,
            config=config,
            db_path=args.db,
            iterations=args.iterations,
            time_limit_s=args.time_limit,
            seed=args.seed,
        )
        loop = node.loop
        print(f"hrieval ros: {len(loop.records)} plan(s), {loop.stats.stops} stop(s), run {loop.run_id} -> {args.db}")
        return 0
    ros_node = run_node(
        experiment=args.experiment,
        planner=args.planner,
        config=config,
        db_path=args.db,
        stop=stop,
        iterations=args.iterations,
        time_limit_s=args.time_limit,
        seed=args.seed,
    )
    loop = ros_node.loop
    print(f"hrieval ros: {len(loop.records)} plan(s), {loop.stats.stops} stop(s), run {loop.run_id} -> {args.db}")
    return 0


DESCRIPTION = (
    "hrieval: evaluate robot motion planners (OMPL) in static and dynamic scenes shared with a person - "
    "plans, static and dynamic campaigns stored in SQLite, Table 1, statistics and an HTML report."
)

EPILOG = "Run 'hrieval COMMAND --help' for the options of a command (defaults are shown there)."


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows '(default: X)' after every option whose default says something (not None, not a False flag)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default is None or action.default is False or action.default is argparse.SUPPRESS:
            return action.help or ""
        return super()._get_help_string(action) or ""


class _EpilogHelpFormatter(_HelpFormatter, argparse.RawDescriptionHelpFormatter):
    """:class:`_HelpFormatter` that keeps the epilog's line breaks (a command to copy)."""


class _TopHelpFormatter(argparse.HelpFormatter):
    """The top-level help: the command column is wide enough for the longest command name (``recommend``) —
    argparse measures sub-commands 2 columns less indented than it prints them."""

    def __init__(self, prog: str) -> None:
        super().__init__(prog)
        self._action_max_length = 4 + len("recommend")


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line on stderr (exit 2), like every other bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _scenario_epilog() -> str:
    """The built-in scenarios and where they are, read from the package folder (nothing heavy imported)."""
    from importlib import resources

    folder = resources.files("hrieval") / "data" / "scenarios"
    names = sorted(f.name for f in folder.iterdir() if f.name.endswith((".yaml", ".yml", ".toml")))
    stems = ", ".join(n.rsplit(".", 1)[0] for n in names)
    return (
        f"built-in scenarios: {stems}.\nThey are in {folder}; to make your own, copy one and pass its path, e.g.\n"
        f"  cp {folder / 'paper_static.yaml'} my.yaml && hrieval bench my.yaml\n"
        "(docs/campaigns.md describes every field). An interrupted campaign resumes where it stopped."
    )


def build_parser() -> argparse.ArgumentParser:
    from hrieval.planning.configs import PLANNERS

    p = _Parser(prog="hrieval", description=DESCRIPTION, epilog=EPILOG, formatter_class=_TopHelpFormatter)
    p.add_argument("--version", action="version", version=f"hrieval {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help: str, *, epilog: str | None = None) -> argparse.ArgumentParser:
        fmt = _HelpFormatter if epilog is None else _EpilogHelpFormatter
        return sub.add_parser(name, help=help, description=help, epilog=epilog, formatter_class=fmt)

    plan = command(
        "plan",
        "plan an experiment's manoeuvres with one planner and print the metrics of every run, with units, "
        "and their medians over the solved runs",
    )
    plan.add_argument("--experiment", "-e", default="E1", help="E1, E2 or E3")
    plan.add_argument("--planner", "-p", default="RRTConnect", help=f"one of {', '.join(PLANNERS)} (KPIECE too)")
    plan.add_argument("--runs", "-n", type=int, default=5, help="runs per manoeuvre")
    plan.add_argument("--manoeuvre", "-m", action="append", help="M1 or M2 (repeatable; default both)")
    plan.add_argument("--time-limit", type=float, default=5.0, help="seconds per plan")
    plan.add_argument("--seed", type=int, default=0, help="seed of the first run; run k uses seed + k")
    plan.add_argument("--robot", default="ur3", help="ur3, ur3_full_range, ur5, ur10 or a URDF path")
    plan.add_argument("--distance", choices=("l2", "l1"), default="l2", help="joint distance of the metrics")
    plan.add_argument("--smoothness", choices=("moveit", "ompl"), default="moveit", help="smoothness formula")
    plan.add_argument("--no-simplify", action="store_true", help="skip path simplification")
    plan.add_argument("--no-interpolate", action="store_true", help="skip path interpolation")
    plan.add_argument("--reuse-roadmap", action="store_true", help="PRM/SPARS keep their roadmap across runs")
    plan.add_argument("--json", action="store_true", help="one JSON object per run (times in s), no table")
    plan.add_argument("--budget-states", type=int, default=None, metavar="N", help=_BUDGET_HELP)
    plan.set_defaults(func=_cmd_plan)

    bench = command(
        "bench", "static campaign: E1-E3 x manoeuvres x planners x runs, stored + Table 1", epilog=_scenario_epilog()
    )
    bench.add_argument("scenario", nargs="?", default="paper_static", help="built-in scenario name or YAML/TOML file")
    bench.add_argument("--quick", action="store_true", help="5 runs per series (the README's main job)")
    bench.add_argument("--runs", type=int, default=None, help="runs per series (default: the scenario's, 50)")
    bench.add_argument("--experiment", action="append", help="only these experiments (repeatable)")
    bench.add_argument("--planner", action="append", help="only these planners (repeatable)")
    bench.add_argument("--workers", type=int, default=None, help="parallel runs (default: one per core)")
    bench.add_argument("--executor", choices=("local", "dask"), default="local", help="where the runs execute")
    bench.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    bench.add_argument("--reuse-roadmap", action="store_true", help="PRM/SPARS keep their roadmap per scene")
    bench.add_argument("--seed", type=int, default=None, help="campaign seed (default: the scenario's)")
    bench.add_argument("--time-limit", type=float, default=None, help="seconds per run (default: the scenario's)")
    bench.add_argument("--budget-states", type=int, default=None, metavar="N", help=_BUDGET_HELP)
    bench.add_argument("--db", default="hrieval.db", help="SQLite result file")
    bench.add_argument("--report-dir", default="report", help="folder the HTML report goes to")
    bench.add_argument("--no-report", action="store_true", help="do not write the report")
    bench.add_argument("--no-progress", action="store_true", help="no progress bar")
    problems = bench.add_argument_group("problem sets (MotionBenchMaker; docs/robots.md)")
    problems.add_argument(
        "--problems", default=None, metavar="PATH", help="folder or .tar.bz2 of sceneNNNN.yaml + requestNNNN.yaml"
    )
    problems.add_argument("--robot", default=None, metavar="URDF", help="the problems' robot")
    problems.add_argument("--srdf", default=None, metavar="SRDF", help="its SRDF (planning group, disabled pairs)")
    problems.add_argument(
        "--self-spheres",
        default=None,
        metavar="URDF",
        help="spherized URDF for self-collision (default: fitted capsules)",
    )
    problems.add_argument(
        "--spheres",
        default=None,
        metavar="URDF",
        help="spherized URDF as the whole sphere model (VAMP's: like for like, not conservative; default: fitted)",
    )
    problems.add_argument(
        "--resolution", type=float, default=None, metavar="M", help="distance-grid cell, m (error 0.87 x cell; 0.015)"
    )
    problems.add_argument(
        "--exact-primitives",
        action="store_true",
        help="spheres the grid calls touching measured exactly against the boxes/cylinders/spheres "
        "(valid grasps mm from objects; with VAMP's spheres paths may touch the meshes)",
    )
    problems.add_argument(
        "--pair-tables",
        action="store_true",
        help="self pairs moved against each other by 1-2 joints decided by a table of their meshes' distance "
        "(conservative where fitted capsules are too loose; built once per robot, seconds per pair)",
    )
    problems.add_argument(
        "--scenario",
        dest="problem_set",
        default=None,
        metavar="NAME",
        help="only this scenario of the set, e.g. table_pick",
    )
    problems.add_argument(
        "--limit", type=int, default=None, metavar="N", help="only the first N problems of each scenario"
    )
    bench.set_defaults(func=_cmd_bench)

    report = command("report", "Table 1, statistics, figures and an HTML page of a stored campaign")
    report.add_argument("db", nargs="?", default="hrieval.db", help="SQLite result file")
    report.add_argument("--out", default="report", help="folder for index.html and the figures")
    report.add_argument("--campaign", default=None, help="campaign id or name (default: the last one)")
    report.set_defaults(func=_cmd_report)

    rec = command(
        "recommend",
        "rank the planner configs of every stored scene: score, how often each is first over bootstrap resamples, "
        "success rate with its 95 %% Wilson interval, Holm-corrected ties, one line of advice (docs/decisions.md)",
    )
    rec.add_argument("db", nargs="*", help="SQLite result file (default hrieval.db); several with --for-scene")
    rec.add_argument(
        "--for-scene",
        default=None,
        metavar="SCENARIO",
        help="recommend for this scenario's experiment (--experiment, default its first) from the nearest measured "
        "scene of the databases, and say how far it is (m)",
    )
    rec.add_argument("--experiment", "-e", action="append", help="only these experiments (repeatable)")
    rec.add_argument("--campaign", default=None, help="campaign id or name (default: every static campaign)")
    rec.add_argument(
        "--objective",
        default="tpix",
        choices=("tpix", "time", "length", "clearance", "person-clearance", "smoothness"),
        help="what 'best' means: TPIx of the four paper metrics, or one metric (lower time/length/smoothness, "
        "higher clearance)",
    )
    rec.add_argument(
        "--weights", default=None, help="weighted TPIx instead of --objective, e.g. time=2,clearance=1 (stored names)"
    )
    rec.add_argument(
        "--require",
        nargs="+",
        action="extend",
        metavar="NAME>=X",
        help="constraints, e.g. success>=0.99 clearance_min>=0.05 (success: rate 0-1; metrics: mean over solved "
        "runs, in s / rad / m)",
    )
    rec.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples over the runs")
    rec.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    rec.add_argument("--alpha", type=float, default=0.05, help="significance level after Holm correction")
    rec.add_argument("--json", action="store_true", help="the recommendation as JSON (times in s), no table")
    rec.set_defaults(func=_cmd_recommend)

    tn = command(
        "tune",
        "search a planner's parameters for a scenario with Optuna (TPE; NSGA-II for --multi); every trial's runs are "
        "stored like a campaign's, a killed study resumes (docs/decisions.md)",
    )
    tn.add_argument("--scenario", default="paper_static", help="built-in scenario name or YAML/TOML file")
    tn.add_argument("--planner", "-p", default="RRTConnect", help=f"one of {', '.join(PLANNERS)}")
    tn.add_argument("--trials", type=int, default=100, help="completed trials wanted in the study")
    tn.add_argument("--runs", type=int, default=5, help="runs per query per trial")
    tn.add_argument(
        "--objective",
        default="time",
        help="metric to optimise: time (median T over all runs, s), or a stored metric's mean (clearance, "
        "person-clearance, length, ...; clearances maximised)",
    )
    tn.add_argument("--multi", default=None, help="several objectives, e.g. time,person-clearance (NSGA-II)")
    tn.add_argument("--experiment", "-e", action="append", help="only these experiments (repeatable)")
    tn.add_argument("--seed", type=int, default=0, help="seed of the sampler")
    tn.add_argument("--workers", type=int, default=1, help="parallel runs of a trial")
    tn.add_argument("--db", default="hrieval.db", help="SQLite result file (the study goes to <db>.optuna.sqlite3)")
    tn.add_argument("--plot", default=None, help="with two objectives: write the Pareto front figure to this PNG")
    tn.add_argument("--quiet", action="store_true", help="print only the result, not every trial")
    tn.set_defaults(func=_cmd_tune)

    migrate = command("migrate", "migrate a result database to this hrieval's schema (lossless)")
    migrate.add_argument("db", nargs="?", default="hrieval.db", help="SQLite result file, changed in place")
    migrate.set_defaults(func=_cmd_migrate)

    export = command("export", "export a campaign as OMPL benchmark logs, CSV or Parquet")
    export.add_argument("db", nargs="?", default="hrieval.db", help="SQLite result file")
    export.add_argument(
        "--format", choices=("ompl", "csv", "parquet"), default="ompl", help="OMPL .log files, or a metrics table"
    )
    export.add_argument("--out", default="logs", help="folder the files are written to")
    export.add_argument("--campaign", default=None, help="campaign id or name (default: the last one)")
    export.set_defaults(func=_cmd_export)

    sense = command("sense", "perception: scene update rate and stage times (synthetic Kinect or bag)")
    sense.add_argument("--experiment", "-e", default="E2", help="E1, E2 or E3: the person's posture")
    sense.add_argument("--input", choices=("depth", "pointcloud"), default="depth", help="sensor stream")
    sense.add_argument(
        "--frames",
        type=int,
        default=None,
        help="frames to process, >= 1 (default: 300 synthetic, all of a bag; the first 3 are warm-up)",
    )
    sense.add_argument("--bag", default=None, help="read frames from a ROS 1/2 bag instead of rendering")
    sense.add_argument("--write-bag", default=None, help="also write the rendered frames to this bag")
    sense.add_argument("--seed", type=int, default=0, help="seed of the person's motion and the sensor noise")
    sense.add_argument("--out", default="report", help="where the stage-time figure goes")
    sense.add_argument(
        "--figure", action="store_true", help="also write Fig. 11 (depth image, occupancy map, overlay) of a frame"
    )
    sense.set_defaults(func=_cmd_sense)

    live = command("live", "the paper's Algorithm 1 in a dynamic scene, every plan evaluated and stored")
    live.add_argument("--experiment", "-e", default="E1", help="E1, E2 or E3")
    live.add_argument("--planner", "-p", default="RRTConnect", help=f"one of {', '.join(PLANNERS)}")
    live.add_argument(
        "--input",
        choices=("depth", "pointcloud", "raw_pointcloud", "ground_truth"),
        default="depth",
        help="what the scene is built from: the depth map, the filtered cloud (crop box + voxel grid), the raw cloud "
        "(no crop, no voxel grid: the paper's slowest path), or the person's true shapes",
    )
    live.add_argument("--iterations", type=int, default=100, help="plans of the tracking + reaching task")
    live.add_argument("--seed", type=int, default=0, help="seed of the person's motion, noise and planners")
    live.add_argument("--db", default="hrieval.db", help="SQLite result file")
    live.add_argument("--realtime", action="store_true", help="wall clock instead of the simulated clock")
    live.add_argument("--quiet", action="store_true", help="print only the summary, not every plan")
    live.add_argument(
        "--robot",
        default="sim",
        help="sim (the simulated UR3), or ur-rtde:HOST: a real UR over RTDE (wall clock, from its joint state)",
    )
    live.add_argument(
        "--speed-scale",
        type=float,
        default=None,
        help="fraction of the joint velocity/acceleration limits, (0, 1] (default: 0.25 for ur-rtde, 1 for sim)",
    )
    live.add_argument("--dry-run", action="store_true", help="validate the settings, print what would run, exit")
    live.add_argument(
        "--bag", default=None, help="replay a recorded session (ROS 1 .bag or ROS 2 folder of the node's topics)"
    )
    live.add_argument(
        "--figure",
        default=None,
        metavar="DIR",
        help="write Fig. 11 (depth image, occupancy map, overlay) of the first plan's frame, every stop's frame "
        "and the last frame into DIR (docs/live.md)",
    )
    live.add_argument(
        "--figure-every", type=int, default=0, metavar="N", help="with --figure, also every N-th plan's frame"
    )
    live.set_defaults(func=_cmd_live)

    dyn = command("dynamic", "dynamic campaign (paper Fig. 10): E1-E3 x planners x both inputs")
    dyn.add_argument("--quick", action="store_true", help="fewer iterations")
    dyn.add_argument("--db", default="hrieval.db", help="SQLite result file")
    dyn.add_argument("--out", default="report", help="folder for the dynamic report and figures")
    dyn.add_argument(
        "--resume",
        action="store_true",
        help="continue the dynamic campaign stored last in --db (finished runs are kept, a cut-off run is redone)",
    )
    dyn.add_argument("--resume-key", default=None, help="continue the dynamic campaign dynamic-KEY instead")
    dyn.add_argument(
        "--workers", type=int, default=1,
        help="runs at once, one process each (scene time: the same plans; wall times share the machine)",
    )  # fmt: skip
    dyn.set_defaults(func=_cmd_dynamic)

    srv = command("serve", "rosbridge v2 endpoint + phone app (/app) + dashboard (/)")
    srv.add_argument(
        "--host",
        default="127.0.0.1",
        help="bind address; any non-loopback address requires the access token ($HRIEVAL_TOKEN, else a random one "
        "printed at start): open the printed URLs, which carry it as ?token=..., or add ?token=TOKEN to the "
        "WebSocket URL (docs/rosbridge.md, Security)",
    )
    srv.add_argument("--port", type=int, default=9090, help="TCP port of the WebSocket and the pages")
    srv.add_argument("--experiment", "-e", default=None, help="run the live loop for this experiment (E1, E2, E3)")
    srv.add_argument("--planner", "-p", default="RRTConnect", help="planner of the live loop")
    srv.add_argument(
        "--input",
        choices=("depth", "pointcloud", "raw_pointcloud", "ground_truth"),
        default="depth",
        help="sensor of the live loop",
    )
    srv.add_argument("--db", default="hrieval.db", help="SQLite result file of the live loop and the dashboard")
    srv.add_argument("--report-dir", default="report", help="report folder the dashboard links to")
    srv.set_defaults(func=_cmd_serve)

    ros = command("ros", "the live loop as a ROS 1 node on a real cell (docs/ros.md)")
    ros.add_argument("--experiment", "-e", default="E1", help="E1, E2 or E3: the person's posture (a label)")
    ros.add_argument("--planner", "-p", default="RRTConnect", help=f"one of {', '.join(PLANNERS)}")
    ros.add_argument("--config", default=None, help="YAML file of topics, frames, input and stop rules")
    ros.add_argument("--topic", action="append", metavar="KEY:=/NAME", help="remap a topic (repeatable)")
    ros.add_argument(
        "--input", choices=("depth", "pointcloud", "body"), default=None, help="what the scene is built from (depth)"
    )
    ros.add_argument("--wait-for-app", action="store_true", help="wait for the app's /hu_app_user_tracking")
    ros.add_argument("--iterations", type=int, default=1_000_000, help="plans to make, then stop")
    ros.add_argument("--time-limit", type=float, default=1.0, help="planning time limit, seconds")
    ros.add_argument("--seed", type=int, default=0, help="seed of the planners")
    ros.add_argument("--db", default="hrieval.db", help="SQLite result file (a live campaign)")
    ros.add_argument(
        "--rosbridge",
        default=None,
        metavar="ws://HOST:PORT",
        help="no ROS here: subscribe and publish the same topics through the cell's rosbridge_server (roslibpy)",
    )
    ros.set_defaults(func=_cmd_ros)
    return p


#: Commands that have closed all they opened when they return, so the console script may end the process
#: without the interpreter's teardown: its final garbage collections over numba's and OMPL's objects are
#: ~0.25 s CPU of a one-off ``hrieval plan`` (benchmarks/bench_cli.py).
FAST_EXIT = frozenset({"plan"})

_last_command: list[str] = []


def main(argv: Sequence[str] | None = None) -> int:
    _quiet_native_leaks()
    parser = build_parser()
    args = parser.parse_args(argv)
    _last_command[:] = [args.command]
    try:
        return int(args.func(args) or 0)
    except HrievalError as exc:
        print(f"hrieval: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        while _OPEN_BARS:  # end the bar's line so the message starts on its own
            _OPEN_BARS.pop().close()
        print("hrieval: interrupted", file=sys.stderr)
        return 130


def run() -> None:
    """The ``hrieval`` console script: :func:`main` on ``sys.argv``, then the exit — at once, after flushing
    the output, for the commands of :data:`FAST_EXIT`."""
    code = main()
    if _last_command and _last_command[0] in FAST_EXIT:
        with contextlib.suppress(OSError, ValueError):  # a closed pipe: nothing more can be said
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    run()
