"""Repeated plans of one planner on an experiment's manoeuvres: what ``hrieval plan`` runs."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from hrieval.collision.clearance import ExactClearance
from hrieval.errors import SceneError, unknown_name
from hrieval.metrics import ClearanceMetrics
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
    clearance: ClearanceMetrics | None = None
    """The labelled clearances of the final path (exact, person, static scene, bound); None without a path."""
    clearance_s: float = 0.0
    """Seconds the exact clearances took (not part of ``result.times``)."""

    def metrics_row(self) -> dict[str, float | int | bool] | None:
        """The plan's metrics as one row (what ``hrieval plan`` prints), or None without a path.

        ``clearance_mean`` / ``clearance_min`` are the exact distances (coal, robot meshes + phone vs every
        shape), ``clearance_person_*`` / ``clearance_static_*`` to the person / the static scene alone, and
        ``clearance_bound_*`` the planner's sphere-model bound; metres.
        """
        m = self.result.metrics
        if m is None:
            return None
        row: dict[str, float | int | bool] = {"length": m.length, "smoothness": m.smoothness}
        if self.clearance is not None:
            c = self.clearance.named()
            row["clearance_mean"] = c.pop("clearance")
            row["clearance_min"] = c.pop("clearance_min")
            row.update(c)
        else:
            row.update(clearance_bound=m.clearance_mean, clearance_bound_min=m.clearance_min)
        row.update(tcp_length_m=m.tcp_length_m, correct=m.correct, waypoints=m.waypoints)
        return row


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
    exact_clearance: bool = True,
    budget: WorkBudget | None = None,
) -> Iterator[RunRecord]:
    """Plan every chosen manoeuvre of ``experiment`` ``runs`` times; run k uses seed ``seed + k``.

    With ``exact_clearance`` every plan with a path gets its exact clearances
    (:class:`hrieval.collision.clearance.ExactClearance`, built once for the scene); ``budget``: a work budget
    per plan (:class:`~hrieval.planning.configs.WorkBudget`).
    """
    config = planner_config(planner) if isinstance(planner, str) else planner
    if runs < 1:
        raise SceneError(f"runs must be at least 1; got {runs}")
    setup = setup or setup_experiment(experiment, robot=robot, pipeline=pipeline)
    names = {q.name.split("/")[-1]: q for q in setup.queries}
    chosen = list(names) if not manoeuvres else list(manoeuvres)
    for m in chosen:
        if m not in names:
            raise SceneError(unknown_name("manoeuvre", m, names))
    exact = None
    context = setup.context
    resolution = context.pipeline.longest_valid_segment_fraction * context.extent
    for m in chosen:
        query = names[m]
        for k in range(runs):
            result = context.plan(
                query, config, time_limit=time_limit, seed=seed + k, reuse_roadmap=reuse_roadmap, budget=budget
            )
            clearance, spent = None, 0.0
            if exact_clearance and result.metrics is not None and len(result.path):
                if exact is None:
                    exact = ExactClearance(
                        setup.model, setup.spheres, setup.world, clearance_ignore=setup.checker.clearance_ignore
                    )
                t0 = time.perf_counter()
                bound = setup.checker.check(result.path).clearance
                clearance = exact.metrics(result.path, bound=bound, resolution_rad=resolution)
                spent = time.perf_counter() - t0
            record = RunRecord(setup.experiment.name, query.name, k, seed + k, result, clearance, spent)
            if on_result is not None:
                on_result(record)
            yield record
