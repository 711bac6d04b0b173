"""AORRTC (hrieval.planning.aorrtc) and its informed sampler: every manoeuvre solved within the time limit, in
both termination modes, and the three OMPL 2.0.1 bugs it works around (docs/planners.md) do not come back."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hrieval.planning.configs import planner_config
from hrieval.planning.informed import PathLengthInformedSampler
from hrieval.planning.result import JointGoal, PlanStatus, Query

MARGIN_S = 0.5
"""Allowed overrun of the time limit by solve() (one extension, or one simplifier pass, past ptc)."""


def _check(setup, query, result):
    assert result.status == PlanStatus.EXACT, result.reason
    assert result.metrics is not None and result.metrics.correct, result.reason
    np.testing.assert_allclose(result.path[0], query.start, atol=1e-9)
    np.testing.assert_allclose(result.raw_path[0], query.start, atol=1e-9)
    goals = setup.context.goal_states(query.goal, query.start)
    assert np.min(np.linalg.norm(goals - result.raw_path[-1], axis=1)) < 1e-9
    dense = np.concatenate([np.linspace(a, b, 8) for a, b in zip(result.path[:-1], result.path[1:], strict=True)])
    assert setup.checker.exact_free(dense).all()  # the sphere model against the exact world, between waypoints


@pytest.fixture(scope="module")
def warm(setups):
    """The setups with the checker's kernels compiled, so that no timed plan pays for the compilation."""
    s = setups("E1")
    s.context.plan(s.queries[0], "RRTConnect", seed=0)
    return setups


@pytest.mark.parametrize("experiment", ["E1", "E2", "E3"])
def test_first_solution_on_every_manoeuvre(warm, experiment):
    s = warm(experiment)
    for q in s.queries:
        for seed in range(3):
            t0 = time.perf_counter()
            r = s.context.plan(q, "AORRTC", seed=seed, time_limit=5.0)
            wall = time.perf_counter() - t0
            _check(s, q, r)
            assert r.extra["last_termination"] == "first_solution" and r.extra["searches"] == 1
            assert r.times.plan < 5.0 and wall < 5.0 + MARGIN_S


@pytest.mark.parametrize("experiment", ["E1", "E2", "E3"])
def test_time_limit_mode_improves_and_stops_on_the_limit(warm, experiment):
    """termination="time_limit": OMPL 2.0.1's AORRTC hung here (E2/M2); this one returns on the limit, with a
    path no longer than its first one."""
    s = warm(experiment)
    limit = 1.0
    config = planner_config("AORRTC", termination="time_limit")
    for q in s.queries:
        t0 = time.perf_counter()
        r = s.context.plan(q, config, seed=0, time_limit=limit)
        wall = time.perf_counter() - t0
        _check(s, q, r)
        x = r.extra
        assert x["last_termination"] == "ptc"
        assert limit <= r.times.plan < limit + MARGIN_S and wall < limit + 2 * MARGIN_S
        assert x["best_cost"] <= x["initial_cost"] and x["restarts"] == 0


def test_free_straight_motion_is_the_first_solution(warm):
    """OMPL 2.0.1 reports INVALID_GOAL ("Zero-length path found") here: its straight-line pass joins the goal
    tree to itself. Here the pass joins it to the start: the raw path is the straight motion."""
    s = warm("E1")
    for q in s.queries:
        goal = s.context.goal_states(q.goal, q.start)[0]
        assert s.checker.check_motion(q.start, goal, max_step=0.01)[0]
        r = s.context.plan(q, "AORRTC", seed=0)
        _check(s, q, r)
        raw = r.raw_path  # the goal tree's steps of at most `range` along the straight motion
        np.testing.assert_allclose(raw[[0, -1]], np.stack([q.start, goal]), atol=1e-12)
        straight = float(np.linalg.norm(goal - q.start))
        assert np.linalg.norm(np.diff(raw, axis=0), axis=1).sum() == pytest.approx(straight, rel=1e-12)
        assert r.extra["searches"] == 1 and r.extra["initial_cost"] == pytest.approx(straight, rel=1e-12)


def test_optimal_bound_waits_for_the_limit(warm):
    """When the bound equals the straight-line distance no goal can improve it; the search idles to ptc."""
    s = warm("E1")
    q = s.queries[1]
    goal = s.context.goal_states(q.goal, q.start)[0]
    r = s.context.plan(Query(q.start, JointGoal(goal)), planner_config("AORRTC", termination="time_limit"), seed=0,
                       time_limit=0.3)  # fmt: skip
    assert r.status == PlanStatus.EXACT and r.extra["best_cost"] == pytest.approx(np.linalg.norm(goal - q.start))
    assert 0.3 <= r.times.plan < 0.3 + MARGIN_S


def test_same_seed_same_first_solution(warm):
    s = warm("E3")
    q = s.queries[0]
    a, b = (s.context.plan(q, "AORRTC", seed=7) for _ in range(2))
    np.testing.assert_array_equal(a.raw_path, b.raw_path)


def test_ompl_cpp_aorrtc_still_has_the_zero_length_bug(warm):
    """The reason hrieval does not use ``ompl.geometric.AORRTC``: on a free straight motion OMPL 2.0.1 stores a
    path that starts at the goal, simplifies it to length 0 and returns INVALID_GOAL. If this fails, OMPL has
    changed: re-check docs/planners.md before switching back to it."""
    from ompl import base as ob
    from ompl import geometric as og

    s = warm("E1")
    q = s.queries[0]
    goal = s.context.goal_states(q.goal, q.start)[0]
    assert s.context.plan(Query(q.start, JointGoal(goal)), "RRTConnect", seed=0).solved  # sets start and goal
    ss = s.context.ss
    ss.clear()
    ss.setPlanner(og.AORRTC(s.context.si))
    pdef = ss.getProblemDefinition()
    # First solution or 1 s: OMPL's own loop would otherwise run on (and can hang once it has a bound).
    ptc = ob.plannerOrTerminationCondition(
        ob.timedPlannerTerminationCondition(1.0), ob.exactSolnPlannerTerminationCondition(pdef)
    )
    status = PlanStatus(int(ss.solve(ptc).getStatus().value))
    assert status == PlanStatus.INVALID_GOAL
    stored = ss.getSolutionPath()
    first = np.array([stored.getState(0)[j] for j in range(6)])
    np.testing.assert_allclose(first, goal, atol=1e-12)
    assert stored.length() == 0.0


# ------------------------------------------------------------------------------------------ informed sampler
def test_informed_samples_are_uniform_in_one_prolate_hyperspheroid():
    rng = np.random.default_rng(0)
    n, c = 6, 5.0
    s, g = np.zeros(n), np.r_[4.0, np.zeros(n - 1)]
    sampler = PathLengthInformedSampler(s[None], g[None], -10 * np.ones(n), 10 * np.ones(n), rng)
    X = np.array([sampler.sample(c) for _ in range(4000)])
    f = np.linalg.norm(X - s, axis=1) + np.linalg.norm(X - g, axis=1)
    assert (f <= c + 1e-9).all()
    np.testing.assert_allclose(X.mean(axis=0), (s + g) / 2, atol=0.06)
    # Uniform: the share inside the PHS scaled by r about its centre is r^n.
    semi = np.r_[c / 2, np.full(n - 1, np.sqrt(c**2 - 16.0) / 2)]
    inner = np.linalg.norm((X - (s + g) / 2) / semi, axis=1) <= 0.8
    assert inner.mean() == pytest.approx(0.8**n, abs=0.03)


def test_informed_union_of_two_goals_is_uniform():
    """Two overlapping ellipses: the overlap's share of the samples equals its share of the union's area."""
    rng = np.random.default_rng(1)
    s, goals = np.zeros(2), np.array([[2.0, 0.0], [1.2, 1.6]])
    c = 2.6
    sampler = PathLengthInformedSampler(s[None], goals, np.full(2, -3.0), np.full(2, 3.0), rng)
    X = np.array([sampler.sample(c) for _ in range(6000)])
    f = np.linalg.norm(X[:, None] - s, axis=2) + np.linalg.norm(X[:, None] - goals, axis=2)
    assert (f.min(axis=1) <= c + 1e-9).all()
    U = rng.uniform(-3, 3, size=(400_000, 2))
    fu = np.linalg.norm(U[:, None] - s, axis=2) + np.linalg.norm(U[:, None] - goals, axis=2)
    in_any, in_both = (fu <= c).any(axis=1), (fu <= c).all(axis=1)
    expected = in_both.sum() / in_any.sum()
    assert (f <= c).all(axis=1).mean() == pytest.approx(expected, abs=0.025)


def test_informed_sampler_edge_cases():
    rng = np.random.default_rng(2)
    s, g = np.zeros(3), np.ones(3)
    sampler = PathLengthInformedSampler(s[None], g[None], np.full(3, -1.0), np.full(3, 2.0), rng)
    assert sampler.sample(np.sqrt(3.0)) is None  # c = c_min: an empty set
    x = sampler.sample(np.inf)
    assert x.shape == (3,) and (x >= -1).all() and (x <= 2).all()
    big = sampler.sample(100.0)  # the PHS is larger than the box: rejection from the box
    assert big is not None and (big >= -1).all() and (big <= 2).all()
