"""Assemble everything one experiment needs: robot + phone, the scene, the checker, the planning context and
the manoeuvres as queries. This is the entry point the CLI and the campaigns call.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrieval.collision.checker import CollisionChecker
from hrieval.errors import PlanningError, SceneError
from hrieval.planning.backend import PipelineConfig, PlanningContext
from hrieval.planning.result import PoseGoal, Query
from hrieval.robot.model import RobotModel, load_robot
from hrieval.robot.spheres import AttachedBox, RobotSpheres, phone_at_tool0, robot_spheres
from hrieval.scene.experiments import Experiment, Manoeuvre, get_experiment, home
from hrieval.scene.world import World, experiment_world


@dataclass
class ExperimentSetup:
    experiment: Experiment
    model: RobotModel
    spheres: RobotSpheres
    world: World
    checker: CollisionChecker
    context: PlanningContext
    queries: tuple[Query, ...]


def manoeuvre_query(context: PlanningContext, m: Manoeuvre, *, experiment: str = "") -> Query:
    """The query of a manoeuvre: start = the valid IK solution of the start pose closest to HOME."""
    try:
        start = context.start_state(np.asarray(m.start_position), np.asarray(m.orientation_xyzw), reference=home())
    except PlanningError as exc:
        raise SceneError(f"manoeuvre {experiment}/{m.name}: start {exc}") from exc
    goal = PoseGoal(position=np.asarray(m.goal_position), orientation_xyzw=np.asarray(m.orientation_xyzw))
    return Query(start=start, goal=goal, name=f"{experiment}/{m.name}" if experiment else m.name)


def setup_experiment(
    experiment: str | Experiment,
    *,
    robot: str | Path = "ur3",
    attached: tuple[AttachedBox, ...] | None = None,
    resolution: float = 0.015,
    pipeline: PipelineConfig = PipelineConfig(),
) -> ExperimentSetup:
    """Build the robot (with the phone at tool0 unless ``attached`` says otherwise), scene and queries."""
    exp = get_experiment(experiment) if isinstance(experiment, str) else experiment
    model = load_robot(robot)
    bodies = (phone_at_tool0(),) if attached is None else attached
    spheres = robot_spheres(model, attached=bodies)
    world = experiment_world(exp.posture, placement=exp.placement)
    checker = CollisionChecker(model, spheres, world, resolution=resolution)
    context = PlanningContext(checker, pipeline=pipeline)
    queries = tuple(manoeuvre_query(context, m, experiment=exp.name) for m in exp.manoeuvres)
    return ExperimentSetup(exp, model, spheres, world, checker, context, queries)
