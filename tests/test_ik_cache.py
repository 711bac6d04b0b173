"""IK of a query's pose goal is computed once per planning context and (goal, start), and still counted in ppt."""

from __future__ import annotations

import time

import numpy as np

from hrieval.planning.backend import PlanningContext
from hrieval.robot.ik import InverseKinematics


def test_goal_ik_computed_once_per_query_and_counted_in_every_run(setups, monkeypatch):
    setup = setups("E2")
    context = PlanningContext(setup.checker)
    query = setup.queries[0]
    expected_goals = len(context.goal_states(query.goal, query.start))
    calls: list[float] = []  # seconds of each IK solve
    solve = InverseKinematics.solve

    def counting(self, *args, **kw):
        t0 = time.perf_counter()
        out = solve(self, *args, **kw)
        calls.append(time.perf_counter() - t0)
        return out

    monkeypatch.setattr(InverseKinematics, "solve", counting)
    first = context.plan(query, "RRTConnect", seed=3)
    second = context.plan(query, "RRTConnect", seed=3)
    assert len(calls) == 1
    np.testing.assert_array_equal(first.path, second.path)  # the same goals, so the same same-seed path
    assert expected_goals == first.extra["goal_states"] == second.extra["goal_states"] > 0
    assert second.times.plan >= calls[0] > 0  # the cached run records the one computation's cost
    other = context.plan(setup.queries[1], "RRTConnect", seed=3)  # another query: its own IK
    assert len(calls) == 2
    assert other.status == first.status


def test_seed_zero_gives_the_same_plan_whatever_ran_before(setups):
    """OMPL's RNG.setSeed(0) does not reseed; seed 0 must still name one plan, as every other seed does."""
    setup = setups("E2")
    context = PlanningContext(setup.checker)
    query = setup.queries[0]
    paths = []
    for seed in (0, 5, 0, 7, 0):
        r = context.plan(query, "RRTConnect", seed=seed)
        if seed == 0:
            paths.append((r.extra["motion_checks"], r.raw_path, r.path))
    for checks, raw, path in paths[1:]:
        assert checks == paths[0][0]
        np.testing.assert_array_equal(raw, paths[0][1])
        np.testing.assert_array_equal(path, paths[0][2])
