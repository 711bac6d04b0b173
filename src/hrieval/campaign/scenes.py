"""The scene of an experiment that is more than the paper's table and person: any URDF (+ SRDF) robot, the
scenario's and the experiment's obstacles, a MoveIt scene file, the person optional.

The paper's scenes (E1–E3: the UR3, the table, the person) keep being built by
:func:`hrieval.planning.experiment.setup_experiment`, so their grids and paths stay what they were; a scenario
whose :attr:`~hrieval.campaign.scenario.Scenario.custom_world` is true gets :func:`custom_setup`. Its distance
grid covers only where the robot's reach and the obstacles overlap (``CollisionChecker(fit_grid=True)``): a
MotionBenchMaker shelf needs a fraction of the cells of the whole reach of a UR5 on its pedestal.

The robot (model and spheres) is loaded once per process and kept (:func:`scenario_robot`): a problem set's
hundreds of experiments share it.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from hrieval.campaign.scenario import ExperimentSpec, Scenario, scenario_model
from hrieval.errors import CampaignError, HrievalError


def scenario_robot(scenario: Scenario) -> tuple[Any, Any]:
    """(:class:`~hrieval.robot.model.RobotModel`, :class:`~hrieval.robot.spheres.RobotSpheres`) of the
    scenario: spheres fitted to the collision meshes (with the attached bodies), or those of the spherized URDF
    ``spheres``, against the world and, with ``self_spheres``, that spherized URDF's spheres between links
    (:func:`hrieval.robot.spherized.with_self_model`); with ``pair_tables``, the near self pairs decided by their
    tables (:func:`hrieval.collision.pair_tables.with_pair_tables`)."""
    return _robot(
        scenario.robot, scenario.srdf, scenario.spheres, scenario.self_spheres, tuple(scenario.attached),
        scenario.pair_tables,
    )  # fmt: skip


@lru_cache(maxsize=4)
def _robot(
    robot: str, srdf: str, spheres_urdf: str, self_spheres: str, attached: tuple, pair_tables: bool = False
) -> tuple[Any, Any]:
    from dataclasses import replace

    from hrieval.robot.spheres import robot_spheres
    from hrieval.robot.spherized import spheres_from_urdf

    model = scenario_model(replace(_BARE, robot=robot, srdf=srdf))
    if spheres_urdf:
        if attached:
            raise CampaignError(
                f"spheres {spheres_urdf}: a spherized robot model takes no attached bodies (attached: [])"
            )
        spheres = spheres_from_urdf(model, spheres_urdf)
    else:
        spheres = robot_spheres(model, attached=tuple(a.box() for a in attached))
    if self_spheres:
        from hrieval.robot.spherized import with_self_model

        spheres = with_self_model(spheres, spheres_from_urdf(model, self_spheres))
    if pair_tables:
        from hrieval.collision.pair_tables import with_pair_tables

        spheres = with_pair_tables(model, spheres)
    return model, spheres


_BARE = Scenario(name="robot", planners=(), experiments=())


def experiment_world(scenario: Scenario, spec: ExperimentSpec, robot_links: tuple[str, ...]) -> Any:
    """The :class:`~hrieval.scene.world.World` of an experiment: the table (unless ``table: false``), the person
    (unless ``person: none``), the scenario's and the experiment's obstacles, the scene file's objects."""
    from hrieval.scene.person import person_shapes
    from hrieval.scene.world import Table, World

    shapes: list[Any] = [Table().shape()] if scenario.table else []
    description: dict[str, Any] = {"table": scenario.table}
    if spec.person is not None:
        shapes += person_shapes(spec.person.posture, placement=spec.person.placement())
        description |= {"posture": spec.person.posture, "person_x": spec.person.x, "person_y": spec.person.y}
        description |= {"person_yaw": spec.person.yaw, "floor_z": spec.person.floor_z}
    shapes += [o.shape() for o in (*scenario.obstacles, *spec.obstacles)]
    description["obstacles"] = [o.name for o in (*scenario.obstacles, *spec.obstacles)]
    if spec.scene is not None:
        scene = spec.scene.load().world(robot_links=robot_links)
        shapes += scene.shapes
        description["scene"] = spec.scene.to_dict()
    return World(shapes=tuple(shapes), description=description)


def custom_setup(scenario: Scenario, spec: ExperimentSpec) -> Any:
    """The :class:`~hrieval.planning.experiment.ExperimentSetup` of an experiment of a custom-world scenario
    (no queries: the campaign's worker resolves them). Raises :class:`CampaignError` naming the experiment."""
    from hrieval.collision.checker import CollisionChecker
    from hrieval.planning.backend import PlanningContext
    from hrieval.planning.experiment import ExperimentSetup
    from hrieval.scene.experiments import Experiment

    try:
        model, spheres = scenario_robot(scenario)
        world = experiment_world(scenario, spec, model.link_names)
        checker = CollisionChecker(
            model, spheres, world, resolution=scenario.resolution, fit_grid=True,
            exact_primitives=scenario.exact_primitives,
        )  # fmt: skip
    except HrievalError as exc:
        raise CampaignError(f"{scenario.source}: experiment {spec.name}: cannot build the scene: {exc}") from exc
    context = PlanningContext(checker, pipeline=scenario.pipeline)
    posture = spec.person.posture if spec.person is not None else ""
    exp = Experiment(spec.name, posture, (), description=spec.description)
    return ExperimentSetup(exp, model, spheres, world, checker, context, ())


__all__ = ["custom_setup", "experiment_world", "scenario_robot"]
