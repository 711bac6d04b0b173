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
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass

from hrieval.campaign.scenario import ExperimentSpec, PlannerSpec, Scenario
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


#: Stored(experiment, query, planner label, start, stop) -> the run indices in [start, stop) already stored.
Stored = Callable[[str, str, str, int, int], set[int]]

#: Run indices looked up in the store at once per experiment (bounds what job generation holds in memory).
CHUNK_RUNS = 512


def iter_jobs(
    scenario: Scenario, *, runs: int, reuse_roadmap: bool = False, stored: Stored | None = None
) -> Iterator[Job]:
    """The jobs still to run, generated lazily (memory bounded for any ``runs``).

    ``stored`` tells which run indices of a series are already stored; it is asked one chunk of
    :data:`CHUNK_RUNS` run indices at a time, so resuming a campaign never loads all its keys. Jobs are
    ordered by experiment (a worker reuses the scene it built), then run index, then planner, so a
    campaign cut short has an even sample of every planner.
    """
    job_id = 0
    for e in scenario.experiments:
        for start in range(0, runs, CHUNK_RUNS):
            stop = min(runs, start + CHUNK_RUNS)
            done = {
                (q.name, p.label): stored(e.name, q.name, p.label, start, stop) if stored is not None else set()
                for q in e.queries
                for p in scenario.planners
            }
            for k in range(start, stop):
                for p in scenario.planners:
                    for specs, roadmap_job in _run_specs(scenario, e, p, k, done, reuse_roadmap=reuse_roadmap):
                        yield Job(job_id, scenario, e.name, p.label, p.config, specs, roadmap_job=roadmap_job)
                        job_id += 1


def _run_specs(
    scenario: Scenario,
    e: ExperimentSpec,
    p: PlannerSpec,
    k: int,
    done: Mapping[tuple[str, str], set[int]],
    *,
    reuse_roadmap: bool,
) -> Iterator[tuple[tuple[RunSpec, ...], bool]]:
    """(runs, roadmap job) of every job for run index ``k`` of planner ``p`` on experiment ``e`` that
    ``done`` (query, planner label) -> stored run indices leaves to do: one job over all the queries for a
    multi-query planner with roadmap reuse, else one job per query not stored."""
    keys = [RunKey(e.name, q.name, p.label, k) for q in e.queries]
    pending = [key for key in keys if k not in done[(key.query, p.label)]]
    if not pending:
        return
    if reuse_roadmap and p.config.multi_query and len(keys) > 1:
        specs = tuple(
            RunSpec(key, run_seed(scenario.seed, e.name, key.query, p.label, k), i > 0) for i, key in enumerate(keys)
        )
        yield specs, True
        return
    for key in pending:
        spec = RunSpec(key, run_seed(scenario.seed, e.name, key.query, p.label, k), False)
        yield (spec,), reuse_roadmap and p.config.multi_query


def make_jobs(
    scenario: Scenario,
    *,
    runs: int,
    reuse_roadmap: bool = False,
    skip: Iterable[RunKey] = (),
) -> tuple[list[Job], int]:
    """The jobs still to run, as a list, and how many of their runs are new (not in ``skip``); for small
    campaigns and tests — a campaign uses :func:`iter_jobs`."""
    done = set(skip)

    def stored(experiment: str, query: str, planner: str, start: int, stop: int) -> set[int]:
        return {k for k in range(start, stop) if RunKey(experiment, query, planner, k) in done}

    jobs = list(iter_jobs(scenario, runs=runs, reuse_roadmap=reuse_roadmap, stored=stored))
    new_runs = sum(1 for j in jobs for spec in j.runs if spec.key not in done)
    return jobs, new_runs
