"""The dynamic campaign behind the paper's Fig. 10: E1–E3 × RRT, KPIECE, SPARS, PRM, RRTConnect × 100
iterations × both scene inputs (DepthMap, PointCloud), every plan stored, then reported.

Each (experiment, planner, input) is one live run of Algorithm 1 in scene time with the same operator
script (the same person motion, frame for frame, for every planner) and seed. Every plan goes to the
result database as it is made (one campaign of kind ``dynamic`` per invocation, :mod:`hrieval.live.storage`),
so ``hrieval report`` and ``hrieval export`` read the campaign like a static one. Reported
(:mod:`hrieval.report.dynamic`): TPIx per iteration per planner per experiment (Fig. 10 style; the paper's
Eq. 5 over time, length, smoothness and clearance of the planners' i-th plans, and the clearly named
variant ``tpix_with_separation`` that adds the minimum person–robot separation), the scene update rate per
input, the metric computation time, and the safety figures.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from hrieval.errors import HrievalError
from hrieval.live.loop import LoopConfig
from hrieval.live.session import LiveSummary, build_live, summarize
from hrieval.live.storage import StoreSink
from hrieval.planning.configs import PAPER_PLANNERS

EXPERIMENTS = ("E1", "E2", "E3")
CAMPAIGN_INPUTS = ("depth", "pointcloud")


@dataclass(frozen=True)
class DynamicCampaign:
    """What the dynamic campaign runs."""

    experiments: tuple[str, ...] = EXPERIMENTS
    planners: tuple[str, ...] = ("RRT", "KPIECE1", "SPARS", "PRM", "RRTConnect")
    inputs: tuple[str, ...] = CAMPAIGN_INPUTS
    iterations: int = 100
    seed: int = 0
    scenario_seed: int = 0
    config: LoopConfig = field(default_factory=lambda: replace(LoopConfig(), idle_update_period_s=0.5))
    rate_comparison_s: float = 0.0
    """Scene time per input of the three-input update-rate comparison (raw cloud, filtered cloud, depth map;
    :func:`hrieval.perception.rates.measure_update_rates`), seconds; 0: not measured (``hrieval dynamic``:
    20 s, ``--quick``: 5 s)."""


@dataclass(frozen=True)
class DynamicSummary:
    runs: tuple[LiveSummary, ...] = field(repr=False)
    db_path: str
    out_dir: str
    files: tuple[str, ...]
    """Report files written (figure, tables)."""
    wall_time_s: float
    tpix: dict[str, dict[str, dict[str, list[float | None]]]] = field(repr=False, default_factory=dict)
    """input → experiment → planner → TPIx per iteration (None where the planner had no solved plan)."""
    update_rates: dict[str, dict[str, float]] = field(default_factory=dict)
    """input → {updates, mean_ms, median_run_ms, hz, frames_received, frames_dropped}."""

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["runs"] = [r.as_dict() for r in self.runs]
        return d


def quick_campaign() -> DynamicCampaign:
    """``--quick``: the same grid, 3 iterations each, shorter planning limits."""
    return DynamicCampaign(
        iterations=3, config=replace(DynamicCampaign().config, time_limit_s=0.5), rate_comparison_s=5.0
    )


def latest_dynamic_key(db_path: str) -> str | None:
    """The key (invocation stamp) of the dynamic campaign stored last in ``db_path``; None: none stored."""
    if not Path(db_path).is_file():
        return None
    from hrieval.store.db import open_store

    with open_store(db_path, readonly=True) as store:
        row = store.conn.execute(
            "SELECT name FROM campaigns WHERE kind = 'dynamic' AND name LIKE 'dynamic-%' ORDER BY id DESC LIMIT 1"
        ).fetchone()
    return None if row is None else str(row[0]).split("-", 1)[1]


def _stored_runs(db_path: str, run_ids: list[str]) -> tuple[dict[str, LiveSummary], list[str]]:
    """(finished runs by run id as summaries, unfinished run ids) of the given runs stored in ``db_path``; an
    unfinished run (killed mid-way) is removed with its plans so that it runs again from its start."""
    from hrieval.report.live_runs import read_records, summary_of
    from hrieval.store.db import open_store
    from hrieval.store.schema import transaction

    done: dict[str, LiveSummary] = {}
    redo: list[str] = []
    with open_store(db_path) as store:
        conn = store.conn
        for key in run_ids:
            row = conn.execute("SELECT id, state FROM dynamic_runs WHERE run_key = ?", (key,)).fetchone()
            if row is None:
                continue
            rid, state = int(row[0]), str(row[1])
            if state == "finished":
                done[key] = summary_of(store.dynamic_run(rid), [], db_path=db_path)
                continue
            redo.append(key)
            with transaction(conn) as c:
                c.execute("DELETE FROM runs WHERE id IN (SELECT run_id FROM dynamic_plans WHERE dynamic_run_id = ?)",
                          (rid,))  # fmt: skip
                c.execute("DELETE FROM dynamic_runs WHERE id = ?", (rid,))
    for key, s in done.items():
        done[key] = replace(s, records=tuple(read_records(db_path, key)))
    return done, redo


def run_dynamic(
    *,
    quick: bool = False,
    db_path: str = "hrieval.db",
    progress: Callable[[str, int, int], None] | None = None,
    out_dir: str = "report",
    campaign: DynamicCampaign | None = None,
    resume: bool | str = False,
    workers: int = 1,
) -> DynamicSummary:
    """Run the dynamic campaign, store every plan in ``db_path`` and write the report to ``out_dir``.

    ``progress(label, done, total)`` is called after every run (and with done = 0 at the start).

    ``resume``: continue a campaign that was stopped (killed, interrupted) instead of starting a new one —
    True: the dynamic campaign stored last in ``db_path``; a string: the campaign of that key (the stamp in
    its name ``dynamic-<key>``). Runs (experiment × planner × input) that finished are read back, not run
    again; a run that was cut off mid-way is removed with its plans and run again from its start (the same
    seed and scene give the same plans), so every plan is stored once. The campaign's grid must be the same
    (the campaign's identity includes it: a changed grid is stored as a new campaign).

    ``workers``: runs at once, each in its own process writing into the same campaign of ``db_path``. The runs
    are in scene time (:class:`~hrieval.live.clock.SimClock`), so parallel runs store the same plans as one
    after the other; only the measured wall times (planning, perception) share the machine. Keep ``workers``
    at or below the cores (one per core on an idle machine).
    """
    from hrieval.report.dynamic import write_dynamic_report

    if workers < 1:
        raise HrievalError(f"workers is {workers}; expected at least 1")
    c = campaign or (quick_campaign() if quick else DynamicCampaign(rate_comparison_s=20.0))
    grid = [(e, p, i) for i in c.inputs for e in c.experiments for p in c.planners]
    total = len(grid)
    if progress is not None:
        progress("dynamic campaign", 0, total)
    stamp = _campaign_stamp(db_path, resume)
    # One campaign per invocation, in the project's result database: hrieval report / export read it.
    where = _Campaign(db_path, stamp, _scenario(c, total), "hrieval dynamic" + (" --quick" if quick else ""))
    t0 = time.perf_counter()
    run_ids = [f"dynamic-{stamp}-{exp}-{planner}-{inp}-s{c.seed}" for exp, planner, inp in grid]
    finished, _ = _stored_runs(db_path, run_ids) if resume else ({}, [])
    if workers == 1:
        runs = _run_in_turn(c, where, grid, run_ids, finished, progress)
    else:
        runs = _run_in_parallel(c, where, grid, run_ids, finished, progress, workers)
    report = write_dynamic_report(runs, out_dir=out_dir, comparison=_rate_comparison(c))
    return DynamicSummary(
        runs=tuple(runs),
        db_path=db_path,
        out_dir=out_dir,
        files=tuple(str(Path(f)) for f in report.files),
        wall_time_s=time.perf_counter() - t0,
        tpix=report.tpix,
        update_rates=report.update_rates,
    )


def _campaign_stamp(db_path: str, resume: bool | str) -> int | str:
    """The key of the campaign: the one to resume (True: stored last in ``db_path``; a string: that key), else
    a new one (now, Unix seconds); StoreError when there is nothing to resume."""
    if not resume:
        return int(time.time())
    key = latest_dynamic_key(db_path) if resume is True else str(resume)
    if key is None:
        from hrieval.errors import StoreError

        raise StoreError(f"no dynamic campaign in {db_path} to resume; run hrieval dynamic without --resume")
    return key


def _scenario(c: DynamicCampaign, total: int) -> dict[str, Any]:
    """The campaign's scenario as stored (its identity: a changed grid is a new campaign)."""
    return {
        "experiments": list(c.experiments),
        "planners": [{"planner": p} for p in c.planners],
        "inputs": list(c.inputs),
        "iterations": c.iterations,
        "runs_requested": c.iterations * total,
        "seed": c.seed,
        "scenario_seed": c.scenario_seed,
        "loop": asdict(c.config),
    }


@dataclass(frozen=True)
class _Campaign:
    """Where the runs of one invocation are stored: its database and campaign (the same in every worker)."""

    db_path: str
    stamp: int | str
    scenario: dict[str, Any]
    source: str

    def sink(self) -> StoreSink:
        return StoreSink(
            self.db_path, kind="dynamic", campaign=f"dynamic-{self.stamp}", campaign_key=str(self.stamp),
            scenario=self.scenario, source=self.source,
        )  # fmt: skip


Progress = Callable[[str, int, int], None] | None
Grid = list[tuple[str, str, str]]


def _run_in_turn(
    c: DynamicCampaign, where: _Campaign, grid: Grid, run_ids: list[str], finished: dict[str, LiveSummary],
    progress: Progress,
) -> list[LiveSummary]:  # fmt: skip
    """The grid's runs one after the other in this process (the finished ones read back)."""
    runs: list[LiveSummary] = []
    sink = where.sink()
    try:
        for k, (exp, planner, inp) in enumerate(grid):
            run_id = run_ids[k]
            if run_id in finished:
                runs.append(finished[run_id])
                label = f"{exp} {planner} {inp} (stored)"
            else:
                s, name = _run_one(c, sink, where.db_path, exp, planner, inp, run_id)
                runs.append(s)
                label = f"{exp} {name} {inp}"
            if progress is not None:
                progress(label, k + 1, len(grid))
    finally:
        sink.close()
    return runs


def _run_in_parallel(
    c: DynamicCampaign, where: _Campaign, grid: Grid, run_ids: list[str], finished: dict[str, LiveSummary],
    progress: Progress, workers: int,
) -> list[LiveSummary]:  # fmt: skip
    """The grid's runs in ``workers`` worker processes (fresh interpreters: no numba, OMPL or SQLite state is
    shared), each run storing into the same campaign; then every run read back from the database, in grid
    order."""
    from concurrent.futures import ThreadPoolExecutor, as_completed

    from hrieval.store.db import open_store

    done = 0
    for k, run_id in enumerate(run_ids):
        if run_id in finished:
            done += 1
            if progress is not None:
                exp, planner, inp = grid[k]
                progress(f"{exp} {planner} {inp} (stored)", done, len(grid))
    todo = [(k, rid) for k, rid in enumerate(run_ids) if rid not in finished]
    if todo:
        with open_store(where.db_path):  # created (schema) before the workers open it
            pass
        with ThreadPoolExecutor(max_workers=min(workers, len(todo))) as pool:
            futures = {pool.submit(_run_in_process, (c, where, *grid[k], rid)): k for k, rid in todo}
            for fut in as_completed(futures):
                name = fut.result()
                done += 1
                if progress is not None:
                    exp, _, inp = grid[futures[fut]]
                    progress(f"{exp} {name} {inp}", done, len(grid))
    stored, missing = _stored_runs(where.db_path, run_ids)
    if missing or len(stored) != len(run_ids):
        raise HrievalError(f"dynamic runs not finished in {where.db_path}: {', '.join(missing) or 'some'}")
    return [stored[rid] for rid in run_ids]


def _run_in_process(job: tuple[Any, ...]) -> str:
    """One run (``_worker_run``'s arguments) in a fresh ``python -m hrieval.live.dynamic``; the planner's name."""
    import pickle
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "hrieval.live.dynamic"], input=pickle.dumps(job), capture_output=True, check=False
    )
    if r.returncode != 0:
        lines = r.stderr.decode(errors="replace").strip().splitlines() or [f"exit code {r.returncode}"]
        raise HrievalError(f"dynamic run {job[-1]} failed in its worker process: {lines[-1]}")
    return r.stdout.decode().strip().splitlines()[-1]


def _worker_run(c: DynamicCampaign, where: _Campaign, exp: str, planner: str, inp: str, run_id: str) -> str:
    """One run in a worker process, stored through its own sink; the planner's resolved name."""
    sink = where.sink()
    try:
        _, name = _run_one(c, sink, where.db_path, exp, planner, inp, run_id)
    finally:
        sink.close()
    return name


def _run_one(
    c: DynamicCampaign, sink: StoreSink, db_path: str, exp: str, planner: str, inp: str, run_id: str
) -> tuple[LiveSummary, str]:
    """One live run of the grid (experiment ``exp``, ``planner``, input ``inp``) stored through ``sink``: its
    summary and the planner's resolved name."""
    loop, _ = build_live(
        exp,
        planner,
        input=inp,
        iterations=c.iterations,
        seed=c.seed,
        scenario_seed=c.scenario_seed,
        sink=sink,
        config=c.config,
        run_id=run_id,
    )
    sink.begin_run(
        run_id,
        {
            "kind": "dynamic",
            "experiment": exp,
            "planner": loop.config.planner,
            "input": inp,
            "seed": c.seed,
            "config": loop.config_dict(),
        },
    )
    w0 = time.perf_counter()
    loop.run()
    s = summarize(loop, wall_time_s=time.perf_counter() - w0, db_path=db_path)
    sink.end_run(run_id, s.as_dict())
    return s, loop.config.planner


def _rate_comparison(c: DynamicCampaign) -> list[dict[str, Any]]:
    """The three-input update-rate comparison over ``rate_comparison_s`` per input, [] if it is 0."""
    if not c.rate_comparison_s > 0:
        return []
    from hrieval.perception.rates import measure_update_rates

    return [r.as_dict() for r in measure_update_rates(duration_s=c.rate_comparison_s, seed=c.seed)]


__all__ = ["PAPER_PLANNERS", "DynamicCampaign", "DynamicSummary", "quick_campaign", "run_dynamic"]


if __name__ == "__main__":  # a worker of run_dynamic(workers > 1): one pickled job on stdin, its planner on stdout
    import pickle
    import sys

    print(_worker_run(*pickle.loads(sys.stdin.buffer.read())), flush=True)
