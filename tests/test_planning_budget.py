"""A work budget per planner run (states checked) gives the same plan under any machine load; OMPL's own
termination is wall-clock, so a planner that grows until its limit plans differently on a loaded machine."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from hrieval.errors import CampaignError, PlanningError
from hrieval.planning.configs import WorkBudget, planner_config


def _busy(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def test_same_seed_and_budget_give_the_same_path_under_cpu_load(setups):
    """RRT* set to improve until it is stopped (``termination: time_limit``): the budget stops it, not the clock.
    (Without the budget, 0.5 s quiet and under this load gave 34k and 10k checked states and different paths.)"""
    setup = setups("E2")
    query = setup.queries[0]
    config = planner_config("RRTstar", termination="time_limit")
    budget = WorkBudget(states=10_000)

    def plan():
        return setup.context.plan(query, config, time_limit=60.0, seed=11, budget=budget)

    quiet = plan()
    procs = _busy(3)
    try:
        loaded = plan()
    finally:
        for p in procs:
            p.kill()
            p.wait()
    assert quiet.status.name == loaded.status.name == "EXACT"
    assert quiet.times.plan < 60.0 and loaded.times.plan < 60.0  # stopped by the budget
    np.testing.assert_array_equal(quiet.path, loaded.path)
    for r in (quiet, loaded):
        spent = r.extra["motion_states"] + r.extra["state_checks"]
        assert r.extra["budget_states"] == 10_000 and 10_000 <= spent < 11_000  # stops at the first check past it


def test_a_budget_too_small_to_solve_is_a_timeout_that_says_so(setups):
    setup = setups("E3")
    r = setup.context.plan(setup.queries[0], "RRT", time_limit=30.0, seed=1, budget=WorkBudget(states=5))
    assert r.status.name in ("TIMEOUT", "APPROXIMATE")
    if r.status.name == "TIMEOUT":
        assert r.reason == "no solution within the budget of 5 checked states"


def test_budget_values_are_validated(tmp_path):
    from hrieval.campaign import loads_scenario
    from hrieval.campaign.runner import run_campaign
    from hrieval.cli import main
    from test_campaign_runner import TINY

    for bad in (0, -3, 2.5, True):
        with pytest.raises(PlanningError, match="budget states must be an integer >= 1"):
            WorkBudget(states=bad)  # type: ignore[arg-type]
    with pytest.raises(CampaignError, match=r"t.yaml: budget: unknown field\(s\) iterations; accepted fields: states"):
        loads_scenario(TINY + "budget: {iterations: 3}\n", filename="t.yaml")
    with pytest.raises(CampaignError, match="budget states must be an integer >= 1"):
        run_campaign("paper_static", db_path=tmp_path / "r.db", budget_states=0)
    assert main(["plan", "-e", "E1", "-n", "1", "--budget-states", "0"]) == 2


def test_a_scenario_budget_reaches_every_run_and_makes_another_campaign(tmp_path):
    from hrieval.campaign import loads_scenario, run_campaign
    from hrieval.campaign.runner import campaign_hash
    from hrieval.store import open_store
    from test_campaign_runner import TINY

    plain = loads_scenario(TINY, filename="tiny.yaml")
    budgeted = loads_scenario(TINY + "budget: {states: 4000}\n", filename="tiny.yaml")
    assert budgeted.budget == WorkBudget(states=4000) and plain.budget is None
    assert "budget" not in plain.to_dict() and budgeted.to_dict()["budget"] == {"states": 4000}
    assert campaign_hash(plain, reuse_roadmap=False) != campaign_hash(budgeted, reuse_roadmap=False)
    s = run_campaign(budgeted, db_path=tmp_path / "r.db", runs=1, workers=1, planners=["RRT"])
    assert s.runs_recorded == 2
    with open_store(tmp_path / "r.db", readonly=True) as store:
        rows = store.run_rows(store.campaign().id)
    assert [r["extra"]["budget_states"] for r in rows] == [4000, 4000]
