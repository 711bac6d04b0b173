"""The first campaign after an install is like every later one: the workers compile the collision kernels and
fit the sphere model before any timed run (hrieval.campaign.warmup), outside the run watchdog."""

from __future__ import annotations

import json
import statistics
import time

import pytest

from hrieval.campaign import loads_scenario, run_campaign
from hrieval.campaign.warmup import TASKS, share
from hrieval.store import open_store
from test_campaign_runner import TINY


def test_warm_up_tasks_are_shared_out_longest_first():
    assert [sorted(ts) for ts in share(1)] == [sorted(TASKS)]
    assert share(2) == [["spheres", "clearance"], ["check_states", "check_motion"]]  # each its cheapest first
    assert share(5)[4] == [] and sorted(t for ts in share(5) for t in ts) == sorted(TASKS)


def test_a_stored_sphere_model_is_cheap_to_warm_and_the_shares_follow(tmp_path, monkeypatch):
    """The built-in scenarios' sphere model ships with hrieval: on an empty cache loading it costs next to nothing;
    a robot whose fit is not stored is fitted (seconds). The clearance kernels are the longest task: the spheres go
    with them either way (loads 12.1 against 15.5 s, and 16 against 15.5 s)."""
    from hrieval.campaign.warmup import COST_S, costs

    monkeypatch.setenv("HRIEVAL_CACHE", str(tmp_path / "cache"))
    shipped = costs(loads_scenario(TINY, filename="tiny.yaml"))
    assert shipped["spheres"] < 1.0
    assert share(2, cost=shipped) == [["spheres", "clearance"], ["check_states", "check_motion"]]
    unstored = costs(loads_scenario(TINY + "attached: []\n", filename="bare.yaml"))
    assert unstored == COST_S
    assert share(2, cost=unstored) == [["spheres", "clearance"], ["check_states", "check_motion"]]


def test_a_campaign_on_empty_caches_times_no_compilation(tmp_path, monkeypatch):
    """Empty NUMBA_CACHE_DIR and HRIEVAL_CACHE (a fresh install): no run is TIMEOUT / APPROXIMATE / CRASH and the
    first run of every worker takes no longer than 3 x its planner's median (compiling check_motion inside the
    first solve() took 4-10 s; a run here takes milliseconds)."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    monkeypatch.setenv("HRIEVAL_CACHE", str(tmp_path / "cache"))
    db = tmp_path / "r.db"
    seen = []
    t0 = time.time()
    s = run_campaign(loads_scenario(TINY, filename="tiny.yaml"), db_path=db, runs=3, workers=2, progress=seen.append)
    assert s.runs_recorded == 12
    stages = [p.stage for p in seen]
    assert stages[0] == "compiling" and stages.count("compiling") == 1 and set(stages[1:]) == {"runs"}
    assert seen[1].done == 0  # the bar starts after the warm-up
    with open_store(db, readonly=True) as store:
        rows = store.run_rows(store.campaign().id)
    assert {r["status_name"] for r in rows} == {"EXACT"}
    by_planner: dict[str, list[float]] = {}
    for r in rows:
        by_planner.setdefault(r["planner"], []).append(r["time_total"])
    first: dict[str, dict] = {}
    for r in rows:
        if r["worker"] not in first or r["started_at"] < first[r["worker"]]["started_at"]:
            first[r["worker"]] = r
    assert len(first) == 2
    for r in first.values():
        median = statistics.median(by_planner[r["planner"]])
        # 3 x the median, plus 50 ms for the scheduling noise of a loaded 2-core machine on millisecond runs
        assert r["time_total"] <= 3.0 * median + 0.05, (r["planner"], r["time_total"], median)
    for r in rows:  # every run carries the machine load it ran under, and its real start time
        extra = json.loads(r["extra"]) if isinstance(r["extra"], str) else r["extra"]
        assert extra["load_avg_1m"] >= 0.0 and extra["cpus"] >= 1
        assert t0 - 1.0 <= r["started_at"] <= time.time()


@pytest.mark.slow  # ~20-30 s: compiles / runs a campaign twice
def test_kernels_cached_reads_numba_s_cache_index(tmp_path):
    """What decides the "compiling kernels (first run only)" line before any worker has started."""
    import os
    import subprocess
    import sys

    code = (
        "from hrieval.campaign.warmup import kernels_cached, warm\n"
        "from hrieval.campaign.scenario import load_scenario\n"
        "before = kernels_cached()\n"
        "done = warm(load_scenario('paper_static', check_reach=False), ('check_motion',))\n"
        "print(before, done['check_motion']['built'])\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "HRIEVAL_CACHE": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True"]  # empty cache: not cached, compiled
    again = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert again.stdout.split() == ["False", "False"]  # check_states still missing; check_motion loaded


def test_warm_up_signatures_match_the_kernels_parameters():
    """The warm-up compiles the kernels for explicit signatures: one per parameter of each kernel."""
    import importlib
    import inspect

    from hrieval.campaign import warmup

    signatures = warmup.kernel_signatures()
    for task, kernels in warmup.KERNELS.items():
        assert task in TASKS
        for module, name in kernels:
            params = inspect.signature(getattr(importlib.import_module(module), name).py_func).parameters
            assert len(signatures[name]) == len(params), name


@pytest.mark.slow  # ~10-60 s: loads (or, on an empty cache, compiles) the kernels in a new process
def test_a_warmed_worker_compiles_nothing_in_its_runs():
    """After the warm-up, building a scene, planning and measuring the exact clearance of the path use the
    specialisations the warm-up compiled: no kernel gets a second one (that would be compiled inside a run)."""
    import subprocess
    import sys

    code = (
        "import importlib\n"
        "from hrieval.campaign import warmup\n"
        "from hrieval.campaign.scenario import load_scenario\n"
        "from hrieval.campaign.worker import scene\n"
        "sc = load_scenario('paper_static', check_reach=False)\n"
        "warmup.warm(sc)\n"
        "kernels = [getattr(importlib.import_module(m), n) for ks in warmup.KERNELS.values() for m, n in ks]\n"
        "warmed = {k.py_func.__name__: list(k.signatures) for k in kernels}\n"
        "s = scene(sc, 'E3')\n"
        "context = s.setup.context\n"
        "for p, q in zip(sc.planners, list(s.queries.values()) * 5):  # every planner of the quick campaign\n"
        "    r = context.plan(q, p.config, time_limit=5.0, seed=1)\n"
        "    if len(r.path):\n"
        "        s.clearance(r.path)\n"
        "after = {k.py_func.__name__: list(k.signatures) for k in kernels}\n"
        "print(all(len(v) == 1 for v in warmed.values()), after == warmed)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["True", "True"]
