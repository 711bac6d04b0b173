"""Run a campaign: planners × experiments × queries × runs, stored as they finish, resumable.

:func:`run_campaign` validates the scenario, opens the result database, skips the runs it already holds,
builds every scene on the workers before the first run (so a bad scene fails before any run), then fans
the jobs out to the executor and writes each record in its own transaction as it arrives. Only this
(parent) process writes the database; a campaign killed at any point, even by SIGKILL, keeps every run it
had recorded and re-running the same command does the rest.

A campaign's identity is its scenario (planners, experiments, queries, time limit, seed, pipeline) plus the
roadmap-reuse flag: ``runs``, ``quick``, the experiment/planner selection, the executor and the worker
count do not change it, so ``--quick`` then a full run share their first five runs of each series.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from hrieval.campaign.executors import Executor, make_executor
from hrieval.campaign.jobs import iter_jobs
from hrieval.campaign.scenario import Scenario, load_scenario
from hrieval.errors import CampaignError, HrievalError, StoreError
from hrieval.planning.configs import WorkBudget
from hrieval.store.db import ResultStore, open_store
from hrieval.store.lock import campaign_lock
from hrieval.store.provenance import config_hash, provenance, usable_cpus
from hrieval.store.records import RunRecord

ExecutorKind = Literal["local", "dask"]
QUICK_RUNS = 5
DEFAULT_GRACE_S = 10.0


@dataclass(frozen=True)
class Progress:
    """Handed to the ``progress`` callback once before the first run and after every recorded run."""

    done: int
    """Runs recorded in this session."""
    total: int
    """Runs this session has to record."""
    failures: int
    """Recorded runs without an exact solution (timeouts, crashes, invalid goals, ...)."""
    skipped: int
    """Runs of the selection already in the database (not run again)."""
    elapsed_s: float
    eta_s: float | None
    """Estimated seconds to go (None before the first run)."""
    last: RunRecord | None = None
    status_counts: Mapping[str, int] = field(default_factory=dict)
    stage: Literal["compiling", "runs"] = "runs"
    """``"compiling"``: sent once, before the first ``"runs"`` one, when the workers' warm-up compiles the
    collision kernels (the first campaign after an install; :meth:`Executor.warm`); ``"runs"``: the runs
    (before the first one and after every recorded run)."""


@dataclass(frozen=True)
class CampaignSummary:
    campaign_id: int
    name: str
    config_hash: str
    db_path: Path
    source: str
    runs_per_series: int
    runs_total: int
    """Runs of the selected experiments × queries × planners × runs."""
    runs_recorded: int
    """Recorded by this session."""
    runs_skipped: int
    """Already in the database."""
    failures: int
    status_counts: Mapping[str, int]
    wall_time_s: float
    executor: str
    workers: int
    session_id: int | None


def _apply_overrides(
    scenario: Scenario, *, seed: int | None, time_limit: float | None, budget_states: int | None = None
) -> Scenario:
    changes: dict = {}
    if budget_states is not None:
        try:
            changes["budget"] = WorkBudget(states=budget_states)
        except HrievalError as exc:
            raise CampaignError(str(exc)) from exc
    if seed is not None:
        if seed < 0:
            raise CampaignError(f"seed must be >= 0; got {seed}")
        changes["seed"] = int(seed)
    if time_limit is not None:
        if not time_limit > 0:
            raise CampaignError(f"time_limit must be > 0 seconds; got {time_limit}")
        changes["time_limit"] = float(time_limit)
    return dataclasses.replace(scenario, **changes) if changes else scenario


@contextlib.contextmanager
def _kept_first_error(session_state: str) -> Iterator[None]:
    """Ending the session of a failed or interrupted campaign must not hide why it ended."""
    try:
        yield
    except StoreError:
        if session_state == "finished":
            raise


def _read_back(db_path: Path, session_id: int | None, recorded: int) -> None:
    """Count this session's runs through a new connection: what the summary reports is what the file holds."""
    if session_id is None:
        return
    with open_store(db_path, readonly=True) as check:
        stored = check.session_run_count(session_id)
    if stored != recorded:
        raise StoreError(
            f"result database {db_path} holds {stored} runs of session {session_id}, not the {recorded} it wrote; "
            "the file was changed or lost during the campaign — run the command again to record the missing runs"
        )


def campaign_hash(scenario: Scenario, *, reuse_roadmap: bool) -> str:
    return config_hash({"scenario": scenario.to_dict(), "reuse_roadmap": bool(reuse_roadmap)})


def _scene_dict(scenario: Scenario, name: str) -> dict:
    spec = scenario.experiment(name)
    world = {k: v for k, v in spec.to_dict().items() if k in ("obstacles", "scene", "problem")}
    return {
        "person": dataclasses.asdict(spec.person) if spec.person is not None else None,
        "description": spec.description,
        "robot": scenario.robot,
        "attached": [dataclasses.asdict(a) for a in scenario.attached],
        "resolution": scenario.resolution,
        "pipeline": dataclasses.asdict(scenario.pipeline),
        **scenario.to_dict_world(),  # srdf, self spheres, table, shared obstacles: absent for the paper's scenes
        **world,  # the experiment's obstacles, scene file and problem (scene + request identity)
    }


def _resolved_queries(ex: Executor, scenario: Scenario, names: Sequence[str]) -> dict[str, list[dict]]:
    """The resolved queries of the experiments ``names``: every scene built on the workers before the first run
    (a bad scene fails the campaign then), except a problem set's (:func:`~hrieval.campaign.worker.problem_resolved`:
    its jobs build them; an invalid start is one of its runs)."""
    from hrieval.campaign.worker import problem_resolved

    wanted = set(names)
    out = {}
    for e in scenario.experiments:
        if e.name in wanted and (resolved := problem_resolved(e)) is not None:
            out[e.name] = resolved
    todo = [name for name in names if name not in out]
    return out | (ex.scenes(scenario, todo) if todo else {})


def _posture(scenario: Scenario, name: str) -> str:
    person = scenario.experiment(name).person
    return person.posture if person is not None else ""


def run_campaign(
    scenario_or_path: str | Path | Scenario = "paper_static",
    *,
    db_path: str | Path = "hrieval.db",
    runs: int | None = None,
    quick: bool = False,
    workers: int | None = None,
    executor: ExecutorKind = "local",
    scheduler: str | None = None,
    progress: Callable[[Progress], None] | None = None,
    reuse_roadmap: bool = False,
    experiments: Sequence[str] | None = None,
    planners: Sequence[str] | None = None,
    seed: int | None = None,
    time_limit: float | None = None,
    grace_s: float = DEFAULT_GRACE_S,
    budget_states: int | None = None,
) -> CampaignSummary:
    """Run (or resume) a static evaluation campaign and store every run in ``db_path``.

    Args:
        scenario_or_path: a built-in scenario name (``paper_static``), a .yaml/.toml path, or a Scenario.
        db_path: the SQLite result database (created if missing).
        runs: runs per (experiment, query, planner); default the scenario's ``runs``.
        quick: :data:`QUICK_RUNS` runs per series instead (what the README's first command runs).
        workers: worker processes (local) or LocalCluster workers (dask without scheduler); default one
            per usable core — see :mod:`hrieval.campaign.executors` on timing fairness.
        executor: ``"local"`` (a process pool) or ``"dask"``.
        scheduler: a Dask scheduler address (``tcp://host:8786``); None with dask starts a LocalCluster.
        progress: called with a :class:`Progress` before the first run and after every recorded run; first
            with ``stage="compiling"`` if the workers compile their kernels (outside every run's timing).
        reuse_roadmap: PRM / SPARS / PRMstar keep their roadmap across the queries of a scene (one job per
            run index over all queries; records say whether they built or reused the roadmap).
        experiments, planners: run only these (names / labels); the campaign stays the same.
        seed, time_limit: override the scenario's (this makes a different campaign).
        grace_s: seconds beyond ``time_limit`` a run may take before its worker is killed (TIMEOUT).
        budget_states: a work budget per planner run, states checked (the scenario's ``budget: {states: N}``;
            this makes a different campaign): the same plans under any machine load.
    """
    t_start = time.perf_counter()
    if executor not in ("local", "dask"):
        raise CampaignError(f"unknown executor {executor!r}; valid executors: dask, local")
    if grace_s <= 0:
        raise CampaignError(f"grace_s must be > 0; got {grace_s}")
    n_workers = usable_cpus() if workers is None else int(workers)
    if n_workers < 1:
        raise CampaignError(f"workers must be at least 1; got {n_workers}")
    # A local pool's workers start now: they import while this process reads the scenario and the store.
    early = make_executor(executor, workers=n_workers, scheduler=scheduler) if executor == "local" else None
    try:
        if early is not None:
            early.start()
        return _run_campaign(
            scenario_or_path,
            db_path=db_path,
            runs=runs,
            quick=quick,
            n_workers=n_workers,
            executor=executor,
            scheduler=scheduler,
            progress=progress,
            reuse_roadmap=reuse_roadmap,
            experiments=experiments,
            planners=planners,
            seed=seed,
            time_limit=time_limit,
            grace_s=grace_s,
            budget_states=budget_states,
            started=early,
            t_start=t_start,
        )
    finally:
        if early is not None:
            early.close()


def _run_campaign(
    scenario_or_path: str | Path | Scenario,
    *,
    db_path: str | Path,
    runs: int | None,
    quick: bool,
    n_workers: int,
    executor: ExecutorKind,
    scheduler: str | None,
    progress: Callable[[Progress], None] | None,
    reuse_roadmap: bool,
    experiments: Sequence[str] | None,
    planners: Sequence[str] | None,
    seed: int | None,
    time_limit: float | None,
    grace_s: float,
    budget_states: int | None,
    started: Executor | None,
    t_start: float,
) -> CampaignSummary:
    full = _apply_overrides(
        load_scenario(scenario_or_path), seed=seed, time_limit=time_limit, budget_states=budget_states
    )
    selected = full.select(experiments=experiments, planners=planners)
    n_runs = QUICK_RUNS if quick else (full.runs if runs is None else int(runs))
    if n_runs < 1:
        raise CampaignError(f"runs must be at least 1; got {n_runs}")
    digest = campaign_hash(full, reuse_roadmap=reuse_roadmap)
    runs_total = sum(len(e.queries) for e in selected.experiments) * len(selected.planners) * n_runs

    with open_store(db_path) as store:
        campaign_id = store.ensure_campaign(
            name=full.name,
            config_hash=digest,
            scenario=full.to_dict(),
            source=full.source,
            seed=full.seed,
            reuse_roadmap=reuse_roadmap,
            runs_requested=n_runs,
        )
        with campaign_lock(db_path, campaign_id, holder=lambda: _holder(store, campaign_id)):
            store.mark_stale_sessions(campaign_id)  # we hold the lock: no live process owns them
            return _run_session(
                store,
                campaign_id,
                full=full,
                selected=selected,
                digest=digest,
                db_path=Path(db_path),
                n_runs=n_runs,
                runs_total=runs_total,
                quick=quick,
                n_workers=n_workers,
                executor=executor,
                scheduler=scheduler,
                progress=progress,
                reuse_roadmap=reuse_roadmap,
                grace_s=grace_s,
                t_start=t_start,
                started=started,
            )


def _holder(store: ResultStore, campaign_id: int) -> str:
    """Who runs the campaign, from its ``running`` session (for the refusal message)."""
    running = store.running_sessions(campaign_id)
    if not running:
        return "another process"
    s = running[0]
    pid = f"pid {s['pid']} on " if s["pid"] else ""
    return f"session {s['id']} ({pid}{s['hostname']}, started {s['started_at']})"


def _stored_runs(store: ResultStore, known_ids: Mapping[str, int], selected: Scenario, n_runs: int) -> int:
    """Runs of the selection (``n_runs`` per series) the store holds already; ``known_ids``: experiment name ->
    id of the campaign's stored experiments."""
    return sum(
        store.count_stored(known_ids[e.name], q.name, p.label, n_runs)
        for e in selected.experiments
        if e.name in known_ids
        for q in e.queries
        for p in selected.planners
    )


def _register_experiments(
    store: ResultStore, campaign_id: int, ex: Executor, selected: Scenario, prov: dict[str, Any]
) -> dict[str, int]:
    """Experiment name -> id for the selection: the stored ones, and the others stored now with the queries their
    scenes resolve to (built on the workers)."""
    known = {e.name: e for e in store.experiments(campaign_id)}
    missing = [e.name for e in selected.experiments if e.name not in known]
    resolved = _resolved_queries(ex, selected, missing)
    experiment_ids = {name: known[name].id for name in known}
    for name in missing:
        experiment_ids[name] = store.ensure_experiment(
            campaign_id,
            name=name,
            posture=_posture(selected, name),
            robot=selected.robot,
            time_limit=selected.time_limit,
            scene=_scene_dict(selected, name),
            queries=resolved[name],
            provenance=prov,
        )
    return experiment_ids


def _run_session(
    store: ResultStore,
    campaign_id: int,
    *,
    full: Scenario,
    selected: Scenario,
    digest: str,
    db_path: Path,
    n_runs: int,
    runs_total: int,
    quick: bool,
    n_workers: int,
    executor: ExecutorKind,
    scheduler: str | None,
    progress: Callable[[Progress], None] | None,
    reuse_roadmap: bool,
    grace_s: float,
    t_start: float,
    started: Executor | None = None,
) -> CampaignSummary:
    """One session of a campaign whose lock the caller holds: the missing runs, generated lazily; on
    ``started`` if given (an executor whose workers are starting), else on a new executor."""
    known_ids = {e.name: e.id for e in store.experiments(campaign_id)}
    stored_before = _stored_runs(store, known_ids, selected, n_runs)
    new_runs = runs_total - stored_before
    skipped = stored_before
    counts: Counter[str] = Counter()
    state = {"done": 0, "failures": 0}
    runs_started: list[float] = []  # when the first run was handed out: the ETA leaves out warm-up and scenes

    def report(last: RunRecord | None) -> None:
        if progress is None:
            return
        elapsed = time.perf_counter() - t_start
        done = state["done"]
        if not runs_started:
            runs_started.append(time.perf_counter())
        eta = (time.perf_counter() - runs_started[0]) / done * (new_runs - done) if done else None
        progress(Progress(done, new_runs, state["failures"], skipped, elapsed, eta, last, dict(counts)))

    if new_runs <= 0:
        report(None)
        return CampaignSummary(
            campaign_id,
            full.name,
            digest,
            Path(db_path),
            full.source,
            n_runs,
            runs_total,
            0,
            skipped,
            0,
            {},
            time.perf_counter() - t_start,
            executor,
            n_workers,
            None,
        )

    ex: Executor = started if started is not None else make_executor(executor, workers=n_workers, scheduler=scheduler)
    session_id = None
    session_state = "failed"
    try:
        prov = provenance() | {
            "executor": executor,
            "workers": ex.workers,
            "scheduler": getattr(ex, "scheduler", None),
            "grace_s": grace_s,
            "runs": n_runs,
            "quick": quick,
            "pid": os.getpid(),
        }
        session_id = store.begin_session(
            executor=executor, workers=ex.workers, provenance=prov, campaign_id=campaign_id
        )

        def compiling() -> None:
            if progress is not None:
                elapsed = time.perf_counter() - t_start
                progress(Progress(0, new_runs, 0, skipped, elapsed, None, None, {}, stage="compiling"))

        ex.warm(selected, on_slow=compiling)  # before any timed run, outside the run watchdog
        experiment_ids = _register_experiments(store, campaign_id, ex, selected, prov)
        planner_ids = {
            p.label: store.ensure_planner(p.config.planner, {"label": p.label, **p.config.settings()})
            for p in selected.planners
        }

        def stored(experiment: str, query: str, planner: str, start: int, stop: int) -> set[int]:
            if experiment not in known_ids:  # registered by this session: nothing of it is stored
                return set()
            return store.stored_run_indices(experiment_ids[experiment], query, planner, start, stop)

        jobs = iter_jobs(selected, runs=n_runs, reuse_roadmap=reuse_roadmap, stored=stored)

        def emit(record: RunRecord) -> None:
            run_id = store.add_run(
                record,
                campaign_id=campaign_id,
                experiment_id=experiment_ids[record.key.experiment],
                planner_config_id=planner_ids[record.key.planner],
                session_id=session_id,
            )
            store.check_file()  # a deleted or replaced file stops the campaign at once
            if run_id is None:
                return  # a re-run job's record of a run already stored
            state["done"] += 1
            counts[record.status_name] += 1
            if not record.solved:
                state["failures"] += 1
            report(record)

        report(None)
        ex.run(jobs, emit, grace_s=grace_s)
        session_state = "finished"
    except KeyboardInterrupt:
        session_state = "interrupted"
        raise
    finally:
        ex.close()
        if session_id is not None:
            with _kept_first_error(session_state):
                store.end_session(session_id, state=session_state, runs_recorded=state["done"])
    _read_back(db_path, session_id, state["done"])
    return CampaignSummary(
        campaign_id=campaign_id,
        name=full.name,
        config_hash=digest,
        db_path=Path(db_path),
        source=full.source,
        runs_per_series=n_runs,
        runs_total=runs_total,
        runs_recorded=state["done"],
        runs_skipped=skipped,
        failures=state["failures"],
        status_counts=dict(counts),
        wall_time_s=time.perf_counter() - t_start,
        executor=executor,
        workers=ex.workers,
        session_id=session_id,
    )
