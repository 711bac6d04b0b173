"""One live run, assembled: the robot with the phone, a table-only static world (the person is perceived),
the simulated operator, a scene source for the chosen input, the driver and the clock — then Algorithm 1.

:func:`run_live` is what ``hrieval live`` calls; :func:`build_live` returns the assembled loop without
running it (tests, the server, the dynamic campaign).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hrieval.collision.checker import CollisionChecker
from hrieval.errors import HrievalError, PlanningError, unknown_name
from hrieval.live.clock import SimClock, WallClock
from hrieval.live.driver import Driver, SimulatedUR3
from hrieval.live.loop import LiveEvent, LiveLoop, LoopConfig
from hrieval.live.operator import OperatorScript, SimulatedOperator
from hrieval.live.records import MemorySink, RecordSink
from hrieval.live.scene import GroundTruthScene, SceneSource
from hrieval.live.storage import StoreSink
from hrieval.planning.backend import PipelineConfig, PlanningContext
from hrieval.planning.configs import resolve_planner
from hrieval.planning.result import PoseGoal
from hrieval.report.live_runs import LiveSummary
from hrieval.robot.model import RobotModel, load_robot
from hrieval.robot.spheres import RobotSpheres, phone_at_tool0, robot_spheres
from hrieval.scene.experiments import FACING_PERSON_XYZW, get_experiment, home
from hrieval.scene.world import Table, World

Input = Literal["depth", "pointcloud", "raw_pointcloud", "ground_truth"]

#: Where the run starts: tool0 at this world position facing the person, the phone held back over the base
#: (HOME would put the phone inside the extended right hand of E2 / E3, whose fingertips are 0.30 m from
#: the base; from here the person is ≥ 0.12 m away in every posture).
READY_POSITION = (0.22, 0.0, 0.42)
#: The scene inputs of a live run: the three scene-update paths of the paper's rate comparison (§5.2: the
#: depth map, the PCL-filtered cloud, the raw cloud with no crop box and no voxel grid) and the ground truth.
INPUTS: tuple[str, ...] = ("depth", "pointcloud", "raw_pointcloud", "ground_truth")


@dataclass
class _Robot:
    model: RobotModel
    spheres: RobotSpheres
    checker: CollisionChecker
    context: PlanningContext


_ROBOTS: dict[tuple, _Robot] = {}


def _robot(robot: str, resolution: float, pipeline: PipelineConfig) -> _Robot:
    """Robot, checker and planning context on the table-only world (cached: one per process and setting)."""
    key = (robot, resolution, pipeline)
    if key not in _ROBOTS:
        model = load_robot(robot)
        spheres = robot_spheres(model, attached=(phone_at_tool0(),))
        table = Table()
        world = World(shapes=(table.shape(),), description={"table_x": list(table.x_range), "person": "perceived"})
        checker = CollisionChecker(model, spheres, world, resolution=resolution)
        _ROBOTS.clear()  # one at a time: a checker holds a 2M-cell grid
        _ROBOTS[key] = _Robot(model, spheres, checker, PlanningContext(checker, pipeline=pipeline))
    r = _ROBOTS[key]
    r.checker.set_dynamic_field(None)
    return r


def planning_setup(
    robot: str = "ur3", *, resolution: float = 0.015, pipeline: PipelineConfig = PipelineConfig()
) -> tuple[RobotModel, RobotSpheres, CollisionChecker, PlanningContext]:
    """Robot model (with the phone), its spheres, the checker on the table-only world and the planning
    context of a live run (what :func:`build_live` uses; for a loop assembled elsewhere, e.g. the ROS node)."""
    r = _robot(robot, resolution, pipeline)
    return r.model, r.spheres, r.checker, r.context


def ready_state(context: PlanningContext) -> np.ndarray:
    """(dof,) the valid IK solution of :data:`READY_POSITION` (facing the person) closest to HOME."""
    goal = PoseGoal(np.asarray(READY_POSITION, float), np.asarray(FACING_PERSON_XYZW, float))
    q = context.goal_states(goal, home())
    if len(q) == 0:
        return home()
    return q[int(np.argmin(np.linalg.norm(q - home(), axis=1)))]


def make_scene(
    input: str, checker: CollisionChecker, operator: SimulatedOperator, *, seed: int = 0, noise: bool = True
) -> SceneSource:
    """The scene source for ``input``: the perception pipeline ("depth", "pointcloud", "raw_pointcloud": see
    :mod:`hrieval.perception.pipeline`) or the ground truth."""
    if input not in INPUTS:
        raise HrievalError(unknown_name("scene input", input, INPUTS))
    if input == "ground_truth":
        return GroundTruthScene(checker.spec, operator.shapes)
    from hrieval.live.perception_scene import PerceptionScene

    return PerceptionScene(checker, operator.shapes, input=input, seed=seed, noise=noise)


def build_live(
    experiment: str,
    planner: str,
    *,
    input: str = "depth",
    iterations: int = 100,
    seed: int = 0,
    scenario_seed: int = 0,
    sink: RecordSink | None = None,
    on_event: Callable[[LiveEvent], None] | None = None,
    realtime: bool = False,
    config: LoopConfig | None = None,
    script: OperatorScript = OperatorScript(),
    driver: Driver | None = None,
    robot: str = "ur3",
    resolution: float = 0.015,
    pipeline: PipelineConfig = PipelineConfig(),
    run_id: str | None = None,
    noise: bool = True,
) -> tuple[LiveLoop, SimulatedOperator]:
    """The loop of one live run and its simulated operator, not yet run."""
    limit = (config or LoopConfig()).time_limit_s
    if not (isinstance(limit, int | float) and math.isfinite(limit) and limit > 0):
        raise PlanningError(f"the live loop's time_limit_s must be a finite number of seconds > 0; got {limit!r}")
    exp = get_experiment(experiment)
    name = resolve_planner(planner)
    r = _robot(robot, resolution, pipeline)
    operator = SimulatedOperator(exp.posture, placement=exp.placement, script=script, seed=scenario_seed)
    scene = make_scene(input, r.checker, operator, seed=scenario_seed, noise=noise)
    cfg = replace(config or LoopConfig(), planner=name, iterations=iterations, placement=exp.placement)
    cfg = replace(cfg, monitored=script.monitored, reach_tolerance_m=script.touch_tolerance_m)
    drv = driver or SimulatedUR3(ready_state(r.context), lower=r.model.lower, upper=r.model.upper)
    rid = run_id or f"live-{exp.name}-{name}-{input}-s{seed}-{int(time.time() * 1000)}"
    loop = LiveLoop(
        r.context,
        scene,
        drv,
        operator.points,
        config=cfg,
        clock=WallClock() if realtime else SimClock(),
        sink=sink,
        person_shapes=operator.shapes,
        on_event=on_event,
        experiment=exp.name,
        run_id=rid,
        seed=seed,
        spheres=r.spheres,
    )
    # The person reaches for the phone where the robot presents it (the goal of the loop's latest move).
    operator.phone_goal = lambda: None if loop.presented_target is None else loop.presented_target.position
    return loop, operator


def _safety_totals(recs: list) -> dict[str, Any]:
    """The run's safety figures over its executed plans (those with a safety record)."""
    safe = [r.safety for r in recs if r.safety is not None]
    mins = [s.min_separation_true_m for s in safe]
    return {
        "collisions": sum(s.collisions for s in safe),
        "contact_plans": sum(1 for s in safe if s.contact),
        "penetration_max_m": max((s.penetration_max_m for s in safe), default=0.0),
        "min_separation_m": float(min(mins)) if mins else float("inf"),
    }


def _timing_figures(loop: LiveLoop) -> dict[str, Any]:
    """Scene-update, metrics and frame-to-plan figures of the run."""
    st, recs = loop.stats, loop.records
    upd = np.asarray(st.scene_update_s) if st.scene_update_s else np.zeros(1)
    return {
        "scene_updates": st.scene_updates,
        "scene_update_ms_mean": float(upd.mean() * 1e3),
        "scene_update_hz": float(1.0 / max(upd.mean(), 1e-12)),
        "metrics_ms_mean": float(np.mean([r.metrics_time_s for r in recs]) * 1e3) if recs else 0.0,
        "frame_to_plan_ms_p50": float(np.median(st.frame_to_plan_s) * 1e3) if st.frame_to_plan_s else float("nan"),
    }


def summarize(loop: LiveLoop, *, wall_time_s: float, db_path: str = "", notes: tuple[str, ...] = ()) -> LiveSummary:
    """The :class:`LiveSummary` of ``loop``'s run so far (counts, safety, rates; its records)."""
    recs = loop.records
    st = loop.stats
    mb = loop.frames.stats
    return LiveSummary(
        run_id=loop.run_id,
        experiment=loop.experiment,
        planner=loop.config.planner,
        input=getattr(loop.scene, "input", ""),
        seed=loop.seed,
        plans=len(recs),
        solved=sum(r.status == "EXACT" for r in recs),
        completed=sum(r.outcome == "completed" for r in recs),
        stops=st.stops,
        replans=st.replans,
        failures=sum(r.outcome == "not_executed" for r in recs),
        mode2_targets=tuple(st.mode2_targets),
        frames_received=mb.received,
        frames_dropped=mb.dropped,
        scene_time_s=float(loop.clock.now()),
        wall_time_s=float(wall_time_s),
        db_path=db_path,
        records=tuple(recs),
        notes=notes,
        **_safety_totals(recs),
        **_timing_figures(loop),
    )


def run_live(
    experiment: str,
    planner: str,
    *,
    input: str = "depth",
    iterations: int = 100,
    seed: int = 0,
    db_path: str | None = "hrieval.db",
    on_event: Callable[[LiveEvent], None] | None = None,
    realtime: bool = False,
    figure_dir: str | Path | None = None,
    figure_every: int = 0,
    **options: Any,
) -> LiveSummary:
    """Run Algorithm 1 for ``iterations`` plans of ``planner`` on ``experiment`` and store every plan.

    Args:
        experiment: E1, E2 or E3 (the person's posture).
        planner: an OMPL planner name (RRT, KPIECE, SPARS, PRM, RRTConnect, ...).
        input: "depth", "pointcloud" (crop box + voxel grid) or "raw_pointcloud" (no crop, no voxel grid, a
            ray per point): the perception pipeline on synthetic Azure Kinect frames; or "ground_truth" (the
            person's capsules straight into the field).
        iterations: plans to make.
        seed: OMPL seed base (plan k uses a seed derived from it and k); the person's motion does not
            depend on it (``scenario_seed=`` sets that).
        db_path: the result database for the records (a campaign of kind "live" of its own, see
            :mod:`hrieval.live.storage`; None: keep them in memory only).
        on_event: called with every :class:`~hrieval.live.loop.LiveEvent` (mode, plan, scene rate, ...).
        realtime: pace the loop by the wall clock instead of scene time.
        figure_dir: write the paper's Fig. 11 (depth image, occupancy map, overlay) of the frame the first
            plan was made from, of every frame that stopped a move and of the last frame into this folder
            (:class:`~hrieval.live.figures.LiveFigures`; perception inputs only). The summary's ``notes``
            name the files (``figure: PATH ...``).
        figure_every: with ``figure_dir``, also draw every ``figure_every``-th plan's frame (0: none).
        **options: passed to :func:`build_live` (``config=``, ``script=``, ``driver=``, ``scenario_seed=``...).
    """
    sink: RecordSink = StoreSink(db_path) if db_path else MemorySink()
    loop, _ = build_live(
        experiment,
        planner,
        input=input,
        iterations=iterations,
        seed=seed,
        sink=sink,
        on_event=on_event,
        realtime=realtime,
        **options,
    )
    info = {
        "kind": "live",
        "experiment": loop.experiment,
        "planner": loop.config.planner,
        "input": input,
        "seed": seed,
        "config": loop.config_dict(),
    }
    figures = None
    if figure_dir is not None:
        from hrieval.live.figures import LiveFigures

        label = f"{loop.experiment}-{loop.config.planner}-{input}"
        figures = LiveFigures(loop.scene, figure_dir, label=label, every=figure_every, on_event=loop.on_event)
        loop.on_event = figures
    sink.begin_run(loop.run_id, info)
    t0 = time.perf_counter()
    state = "failed"  # what the store says of a run that raised
    try:
        loop.run()
        state = "finished"
        if figures is not None:
            figures.finish()
    except KeyboardInterrupt:
        state = "interrupted"
        raise
    finally:
        wall = time.perf_counter() - t0
        notes = tuple(
            f"figure: {f.path} (Fig. 11 at {f.stamp_s:.2f} s, {f.occupied_cells} occupied cells)"
            for f in (figures.written if figures is not None else ())
        )
        summary = summarize(loop, wall_time_s=wall, db_path=str(db_path or ""), notes=notes)
        sink.end_run(loop.run_id, summary.as_dict(), state=state)
        sink.close()
        loop.driver.close()
    return summary
