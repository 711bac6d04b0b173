"""A campaign cut into jobs: what a worker runs, in order, on one scene.

Every run is a pure function of (scenario, planner config, query, seed); its seed comes from a stable hash
of (campaign seed, experiment, query, planner label, run index), so it is the same on any machine, in any
order, with any executor, and a resumed campaign gives a missing run the seed it would have had.

A job is usually one run. With roadmap reuse, a multi-query planner's job is one run index over *all* the
queries of the scene, in the scenario's order: the first query builds the roadmap, the others reuse it
(paper §3.3: PRM and SPARS are multi-query planners). If such a job is cut short, it is run again whole
and only its missing records are stored, so every stored record is the one of an uninterrupted job.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass

from hrieval.campaign.scenario import Scenario
from hrieval.planning.configs import PlannerConfig
from hrieval.store.records import RunKey


def run_seed(campaign_seed: int, experiment: str, query: str, planner: str, run: int) -> int:
    """A seed in [1, 2**31 - 1] from sha256 of the run's identity (OMPL refuses the seed 0)."""
    text = f"hrieval-run|{campaign_seed}|{experiment}|{query}|{planner}|{run}".encode()
    value = int.from_bytes(hashlib.sha256(text).digest()[:4], "little") & 0x7FFFFFFF
    return value or 1


@dataclass(frozen=True)
class RunSpec:
    key: RunKey
    seed: int
    reuse_roadmap: bool
    """Plan with the roadmap the previous run of this job left (False for a job's first run)."""


@dataclass(frozen=True)
class Job:
    """Runs of one planner on one scene, executed in order by one worker with one planning context."""

    id: int
    scenario: Scenario
    experiment: str
    planner: str
    """Planner label."""
    config: PlannerConfig
    runs: tuple[RunSpec, ...]
    roadmap_job: bool = False
    """A multi-query planner with roadmap reuse: records say whether they built or reused the roadmap."""

    @property
    def time_limit(self) -> float:
        return self.scenario.time_limit


def make_jobs(
    scenario: Scenario,
    *,
    runs: int,
    reuse_roadmap: bool = False,
    skip: Iterable[RunKey] = (),
) -> tuple[list[Job], int]:
    """The jobs still to run and how many of their runs are new (not in ``skip``).

    Jobs are ordered by experiment (a worker reuses the scene it built), then run index, then planner,
    so a campaign cut short has an even sample of every planner.
    """
    done = set(skip)
    jobs: list[Job] = []
    new_runs = 0
    for e in scenario.experiments:
        for k in range(runs):
            for p in scenario.planners:
                keys = [RunKey(e.name, q.name, p.label, k) for q in e.queries]
                pending = [key for key in keys if key not in done]
                if not pending:
                    continue
                new_runs += len(pending)
                if reuse_roadmap and p.config.multi_query and len(keys) > 1:
                    specs = tuple(
                        RunSpec(key, run_seed(scenario.seed, e.name, key.query, p.label, k), i > 0)
                        for i, key in enumerate(keys)
                    )
                    jobs.append(Job(len(jobs), scenario, e.name, p.label, p.config, specs, roadmap_job=True))
                    continue
                for key in pending:
                    spec = RunSpec(key, run_seed(scenario.seed, e.name, key.query, p.label, k), False)
                    jobs.append(
                        Job(
                            len(jobs),
                            scenario,
                            e.name,
                            p.label,
                            p.config,
                            (spec,),
                            roadmap_job=reuse_roadmap and p.config.multi_query,
                        )
                    )
    return jobs, new_runs
