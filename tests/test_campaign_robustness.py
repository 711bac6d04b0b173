"""A campaign that never loses a run silently (issue 16) and starts at once for any size (issue 11): a lost
database stops it, a second runner of the same campaign is refused, a killed one's session is marked, jobs
are generated lazily, planner parameters are range-checked."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import pytest

from hrieval.campaign import load_scenario, loads_scenario, run_campaign
from hrieval.campaign.jobs import CHUNK_RUNS, iter_jobs
from hrieval.errors import CampaignError, StoreError
from hrieval.store import open_store
from hrieval.store.lock import campaign_lock, lock_path
from test_campaign_runner import TINY


def test_a_database_deleted_mid_campaign_stops_it_at_once(tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    seen = []

    def progress(p):
        seen.append(p.done)
        if p.done == 2:
            shutil.rmtree(folder)  # the folder goes while the campaign writes to it

    scenario = loads_scenario(TINY, filename="tiny.yaml")
    with pytest.raises(StoreError, match="was deleted") as info:
        run_campaign(scenario, db_path=folder / "r.db", runs=3, workers=1, progress=progress)
    assert "\n" not in str(info.value)
    assert max(seen) == 2  # not one more run was counted after the file went (12 were to run)


def test_a_second_runner_of_a_campaign_is_refused_and_a_killed_ones_session_is_marked(tmp_path):
    db = tmp_path / "r.db"
    scen = tmp_path / "tiny.yaml"
    scen.write_text(TINY)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parents[1] / "src"), *sys.path]))
    first = subprocess.Popen(
        [sys.executable, "-m", "hrieval.cli", "bench", str(scen), "--db", str(db), "--runs", "200", "--workers", "1"]
        + ["--no-progress", "--no-report"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # until its first run index (4 runs) is stored
            if db.exists():
                try:
                    with open_store(db, readonly=True) as store:
                        if store.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] >= 4:
                            break
                except StoreError:
                    pass
            time.sleep(0.2)
        else:
            pytest.fail("the first bench stored fewer than 4 runs in 120 s")
        scenario = loads_scenario(TINY, filename=str(scen))
        with pytest.raises(StoreError, match=rf"being run by session \d+ \(pid {first.pid} on") as info:
            run_campaign(scenario, db_path=db, runs=200, workers=1)
        assert "another --db" in str(info.value) and "\n" not in str(info.value)
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    with open_store(db, readonly=True) as store:
        cid = store.campaign().id
        assert [s["state"] for s in store.sessions(cid)] == ["running"]  # what SIGKILL leaves
        stored = store.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    s = run_campaign(scenario, db_path=db, runs=1, workers=1)  # its runs are all stored: no new session
    assert s.runs_skipped == 4 and s.runs_recorded == 0
    with open_store(db, readonly=True) as store:
        assert [x["state"] for x in store.sessions(cid)] == ["interrupted"]
        assert store.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == stored
    assert not lock_path(db, cid).exists()


def test_the_lock_is_per_campaign_and_released_on_exit(tmp_path):
    db = tmp_path / "r.db"
    with campaign_lock(db, 1):
        refused = pytest.raises(StoreError, match="being run by session 7")
        with refused, campaign_lock(db, 1, holder=lambda: "session 7"):
            pass
        with campaign_lock(db, 2):  # another campaign of the same file may run
            pass
    with campaign_lock(db, 1):
        pass
    assert not lock_path(db, 1).exists()


def test_jobs_are_generated_lazily_with_bounded_memory():
    scenario = load_scenario("paper_static", check_reach=False)
    runs = 1_000_000
    total = sum(len(e.queries) for e in scenario.experiments) * len(scenario.planners) * runs
    tracemalloc.start()
    try:
        jobs = iter_jobs(scenario, runs=runs)
        first = [next(jobs) for _ in range(3)]
        for _ in range(50_000):  # as the executor draws them: each dropped once run
            last = next(jobs)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert total > 10_000_000
    assert peak < 20e6, f"{peak / 1e6:.1f} MB to generate 50,000 of {total} jobs"
    assert [j.id for j in first] == [0, 1, 2] and last.id == 50_002
    assert first[0].runs[0].key.run == 0 and last.runs[0].key.run > 0


def test_lazy_jobs_skip_the_stored_runs_across_chunk_boundaries():
    scenario = load_scenario("paper_static", check_reach=False).select(experiments=["E1"], planners=["RRT"])
    runs = CHUNK_RUNS + 5
    stored_idx = {0, 3, CHUNK_RUNS - 1, CHUNK_RUNS, CHUNK_RUNS + 4}
    asked = []

    def stored(experiment, query, planner, start, stop):
        asked.append((start, stop))
        return {k for k in stored_idx if start <= k < stop} if query == "M1" else set()

    keys = [spec.key for job in iter_jobs(scenario, runs=runs, stored=stored) for spec in job.runs]
    m1 = sorted(k.run for k in keys if k.query == "M1")
    assert m1 == sorted(set(range(runs)) - stored_idx)
    assert len([k for k in keys if k.query == "M2"]) == runs
    assert set(asked) == {(0, CHUNK_RUNS), (CHUNK_RUNS, runs)}  # asked per chunk, never for all runs


@pytest.mark.slow
def test_a_huge_campaign_starts_at_once_with_bounded_memory(tmp_path):
    """``hrieval bench --runs 1000000 --time-limit 0.001``: runs are stored within seconds, RSS stays low."""
    import psutil

    db = tmp_path / "r.db"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parents[1] / "src"), *sys.path]))
    proc = subprocess.Popen(
        [sys.executable, "-m", "hrieval.cli", "bench", "--runs", "1000000", "--time-limit", "0.001"]
        + ["--db", str(db), "--workers", "1", "--no-report", "--no-progress"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    peak, stored = 0, 0
    try:
        p = psutil.Process(proc.pid)
        end = time.monotonic() + 60
        while time.monotonic() < end and stored < 20:
            peak = max(peak, p.memory_info().rss)
            if db.exists():
                try:
                    with open_store(db, readonly=True) as store:
                        stored = store.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
                except StoreError:
                    pass
            time.sleep(0.25)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
    assert stored >= 20
    assert peak < 500e6, f"parent RSS {peak / 1e6:.0f} MB"


@pytest.mark.parametrize(
    ("param", "value", "expected"),
    [
        ("range", -1, ">= 0"),
        ("goal_bias", 1.5, "[0, 1]"),
        ("range", ".nan", "finite"),
        ("max_nearest_neighbors", 0, ">= 1"),
    ],
)
def test_planner_parameters_out_of_range_are_refused(param, value, expected):
    text = TINY.replace("planners: [RRTConnect, RRT]", f"planners: [{{planner: RRT, {param}: {value}}}]")
    if param == "max_nearest_neighbors":
        text = text.replace("planner: RRT,", "planner: PRM,")
    with pytest.raises(CampaignError, match=rf"{param} of (RRT|PRM).*{expected}.*got"):
        loads_scenario(text, filename="bad.yaml", check_reach=False)


def test_planner_parameters_in_range_are_accepted():
    text = TINY.replace("planners: [RRTConnect, RRT]", "planners: [{planner: RRT, range: 0.5, goal_bias: 1.0}]")
    assert loads_scenario(text, filename="ok.yaml", check_reach=False).planners[0].config.range == 0.5
