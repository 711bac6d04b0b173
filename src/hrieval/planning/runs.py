"""Repeated plans of one planner on an experiment's manoeuvres: what ``hrieval plan`` runs."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

from hrieval.errors import SceneError, unknown_name
from hrieval.planning.backend import PipelineConfig
from hrieval.planning.configs import PlannerConfig, WorkBudget, planner_config
from hrieval.planning.experiment import ExperimentSetup, setup_experiment
from hrieval.planning.result import PlanResult


@dataclass(frozen=True)
class RunRecord:
    """One plan of a repeated-plan session."""

    experiment: str
    query: str
    run: int
    seed: int
    result: PlanResult


def plan_runs(
    experiment: str,
    planner: str | PlannerConfig,
    *,
    runs: int = 5,
    manoeuvres: tuple[str, ...] | None = None,
    time_limit: float = 5.0,
    seed: int = 0,
    pipeline: PipelineConfig = PipelineConfig(),
    robot: str = "ur3",
    reuse_roadmap: bool = False,
    setup: ExperimentSetup | None = None,
    on_result: Callable[[RunRecord], None] | None = None,
    budget: WorkBudget | None = None,
) -> Iterator[RunRecord]:
    """Plan every chosen manoeuvre of ``experiment`` ``runs`` times; run k uses seed ``seed + k``; ``budget``: a
    work budget per plan (:class:`~hrieval.planning.configs.WorkBudget`)."""
    config = planner_config(planner) if isinstance(planner, str) else planner
    if runs < 1:
        raise SceneError(f"runs must be at least 1; got {runs}")
    setup = setup or setup_experiment(experiment, robot=robot, pipeline=pipeline)
    names = {q.name.split("/")[-1]: q for q in setup.queries}
    chosen = list(names) if not manoeuvres else list(manoeuvres)
    for m in chosen:
        if m not in names:
            raise SceneError(unknown_name("manoeuvre", m, names))
    for m in chosen:
        query = names[m]
        for k in range(runs):
            result = setup.context.plan(
                query, config, time_limit=time_limit, seed=seed + k, reuse_roadmap=reuse_roadmap, budget=budget
            )
            record = RunRecord(setup.experiment.name, query.name, k, seed + k, result)
            if on_result is not None:
                on_result(record)
            yield record
