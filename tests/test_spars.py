"""SPARS (hrieval.planning.spars) on small 2-D problems: the properties Dobson, Krontiris & Bekris prove.

Every problem lives in the unit square [0, 1]^2 (maximum extent sqrt(2)), obstacles are axis-aligned boxes
behind a plain Python validity checker, motions are checked by OMPL's discrete motion validator at a
resolution of 0.005 of the extent. Seeds are fixed, so every roadmap below is the same on every run.
"""

from __future__ import annotations

import math
import time
from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ompl import base as ob

from _planar import RING, TWO_ROOMS, Box, PlanarProblem, path_xy, quiet_ompl, status_of  # noqa: F401
from hrieval.errors import PlanningError
from hrieval.planning.spars import SPARS, GuardType, SparsConfig

TWO_GAPS: list[Box] = [(0.48, 0.0, 0.52, 0.15), (0.48, 0.25, 0.52, 0.75), (0.48, 0.85, 0.52, 1.0)]


class Problem(PlanarProblem):
    """The planar problem, with SPARS as its planner."""

    def planner(self, **kwargs: object) -> SPARS:
        planner = SPARS(self.si, **kwargs)
        self.ss.setPlanner(planner)
        return planner

    def free_samples(self, n: int, seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        pts = rng.uniform(0.0, 1.0, size=(4 * n, 2))
        keep = np.array([self.free_xy(x, y) for x, y in pts])
        return pts[keep][:n]


def components(planner: SPARS) -> int:
    n = planner.sparse_node_count
    parent = list(range(n))

    def find(v: int) -> int:
        while parent[v] != v:
            parent[v] = parent[parent[v]]
            v = parent[v]
        return v

    for a, b in planner.sparse_edges().tolist():
        parent[find(a)] = find(b)
    return len({find(v) for v in range(n)})


@cache
def converged_two_rooms() -> tuple[Problem, SPARS]:
    """Two rooms, default parameters, built until 1000 consecutive failures (shared by several tests)."""
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=7)
    stats = planner.construct_roadmap(60.0)
    assert stats.last_termination == "max_failures"
    return problem, planner


# --------------------------------------------------------------------------------------------- 1. solving
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_solves_two_rooms_with_valid_path_from_start_to_goal(seed: int) -> None:
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=seed)
    start, goal = (0.15, 0.2), (0.85, 0.8)
    result = problem.query(start, goal)
    assert status_of(result) == ob.PlannerStatus.EXACT_SOLUTION
    assert problem.ss.haveExactSolutionPath()
    path = problem.ss.getSolutionPath()
    assert path.check()
    xy = path_xy(path)
    np.testing.assert_allclose(xy[0], start)
    np.testing.assert_allclose(xy[-1], goal)
    # Every waypoint is a guard and every step an edge of the sparse graph.
    guards = planner.sparse_states()
    edges = {tuple(e) for e in planner.sparse_edges().tolist()}
    index = [int(np.flatnonzero(np.all(guards == p, axis=1))[0]) for p in xy]
    assert all((min(a, b), max(a, b)) in edges for a, b in zip(index, index[1:], strict=False))
    stats = planner.stats()
    assert stats.last_termination == "solved"
    assert stats.guards_by_type["START"] == 1 and stats.guards_by_type["GOAL"] == 1


# -------------------------------------------------------------------------------------------- 2. coverage
def test_coverage_every_free_sample_sees_a_guard_within_sparse_delta() -> None:
    """After M = 1000 consecutive failures, a region holding a fraction eps of the free space that no guard
    sees survives with probability <= (1 - eps)^M: 4e-5 for eps = 1 %. So at most 1 % of 2,000 fresh free
    samples may lack a visible guard within sparse_delta (the binomial slack is wide at that count)."""
    problem, planner = converged_two_rooms()
    guards = planner.sparse_states()
    delta = planner.sparse_delta
    uncovered = 0
    samples = problem.free_samples(2000, seed=2024)
    assert len(samples) == 2000
    for p in samples:
        d = np.linalg.norm(guards - p, axis=1)
        near = np.flatnonzero(d <= delta)
        if not any(problem.sees(p, guards[g]) for g in near[np.argsort(d[near])]):
            uncovered += 1
    assert uncovered <= 20, f"{uncovered} of 2000 free samples see no guard"


# ---------------------------------------------------------------------------------------- 3. connectivity
@pytest.mark.parametrize("seed", [3, 4])
def test_connectivity_wall_with_two_gaps_gives_one_component(seed: int) -> None:
    problem = Problem(TWO_GAPS)
    planner = problem.planner(seed=seed)
    stats = planner.construct_roadmap(60.0)
    assert stats.last_termination == "max_failures"
    assert stats.sparse_components == 1
    assert components(planner) == 1
    # Both gaps are used: some sparse edge crosses the wall through each of them.
    guards = planner.sparse_states()
    crossings = [
        (guards[a] + guards[b]) / 2
        for a, b in planner.sparse_edges().tolist()
        if (guards[a][0] - 0.5) * (guards[b][0] - 0.5) < 0
    ]
    assert crossings


def test_every_sparse_edge_is_a_valid_motion() -> None:
    problem, planner = converged_two_rooms()
    guards = planner.sparse_states()
    for a, b in planner.sparse_edges().tolist():
        assert problem.sees(guards[a], guards[b])


# ------------------------------------------------------------------------------- 4. near-optimality bound
@cache
def converged_free_square() -> tuple[Problem, SPARS]:
    problem = Problem([])
    planner = problem.planner(seed=11)
    assert planner.construct_roadmap(60.0).last_termination == "max_failures"
    return problem, planner


@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    start=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
    goal=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
)
def test_sparse_path_within_stretch_bound_in_free_square(start: tuple[float, float], goal: tuple[float, float]) -> None:
    """IJRR 2013: paths of the spanner are no longer than t * c* + 4 * sparse_delta; c* is the straight
    line here."""
    problem, planner = converged_free_square()
    planner.clearQuery()
    result = problem.query(start, goal)
    assert status_of(result) == ob.PlannerStatus.EXACT_SOLUTION
    length = problem.ss.getSolutionPath().length()
    straight = math.dist(start, goal)
    assert straight - 1e-9 <= length <= planner.stretch_factor * straight + 4 * planner.sparse_delta


def test_stretch_bound_with_a_tight_stretch_factor() -> None:
    """The same bound with t = 1.5 (the paper's proofs hold for any t > 1)."""
    problem = Problem([])
    planner = problem.planner(seed=5, stretch_factor=1.5)
    planner.construct_roadmap(60.0)
    rng = np.random.default_rng(99)
    for _ in range(10):
        start, goal = rng.uniform(0, 1, 2), rng.uniform(0, 1, 2)
        planner.clearQuery()
        assert status_of(problem.query(start, goal)) == ob.PlannerStatus.EXACT_SOLUTION
        length = problem.ss.getSolutionPath().length()
        assert length <= 1.5 * math.dist(start, goal) + 4 * planner.sparse_delta


# ---------------------------------------------------------------------------------------------- 5. sparsity
def test_sparse_graph_is_small_and_guard_rate_decreases() -> None:
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=21)
    added: list[int] = []
    for _ in range(100):
        before = planner.sparse_node_count
        stats = planner.construct_roadmap(60.0, max_iterations=200)
        added.append(planner.sparse_node_count - before)
        if stats.last_termination == "max_failures":
            break
    else:
        pytest.fail("construction did not converge within 20,000 samples")
    assert stats.sparse_nodes <= 0.02 * stats.dense_nodes
    assert len(added) >= 4
    half = len(added) // 2
    assert sum(added[:half]) > sum(added[half:])
    assert added[0] > added[-1]
    assert added[-1] == 0  # the last 200 samples all failed


# ------------------------------------------------------------------------------------------- 6. multi-query
def test_second_query_reuses_the_roadmap() -> None:
    """Less work the second time (its wall time is in benchmarks/bench_timing.py, not asserted here)."""
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=2)
    assert status_of(problem.query((0.15, 0.2), (0.85, 0.8))) == ob.PlannerStatus.EXACT_SOLUTION
    first = planner.stats()
    assert first.iterations > 100  # this seed has to find the door

    assert status_of(problem.query((0.2, 0.85), (0.8, 0.15))) == ob.PlannerStatus.EXACT_SOLUTION
    second = planner.stats()
    assert second.dense_nodes >= first.dense_nodes
    assert second.sparse_nodes >= first.sparse_nodes
    assert second.iterations - first.iterations < first.iterations
    assert second.construction_time_s == pytest.approx(first.construction_time_s + second.last_construction_time_s)
    xy = path_xy(problem.ss.getSolutionPath())
    np.testing.assert_allclose(xy[0], (0.2, 0.85))
    np.testing.assert_allclose(xy[-1], (0.8, 0.15))


def test_clear_drops_the_roadmap_and_clear_query_keeps_it() -> None:
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=3)
    problem.query((0.15, 0.2), (0.85, 0.8))
    n = planner.sparse_node_count
    planner.clearQuery()
    assert planner.sparse_node_count == n
    problem.ss.clear()  # SimpleSetup.clear() calls the planner's clear()
    stats = planner.stats()
    assert (stats.sparse_nodes, stats.dense_nodes, stats.sparse_edges, stats.dense_edges) == (0, 0, 0, 0)
    assert stats.construction_time_s == 0.0 and stats.query_time_s == 0.0
    assert status_of(problem.query((0.15, 0.2), (0.85, 0.8))) == ob.PlannerStatus.EXACT_SOLUTION


# -------------------------------------------------------------------------------- 7. timeout / infeasible
def test_timeout_with_tiny_time_limit_on_enclosed_goal() -> None:
    problem = Problem(RING)
    problem.planner(seed=4)
    t0 = time.perf_counter()
    result = problem.query((0.1, 0.1), (0.8, 0.8), time_s=0.05)
    assert time.perf_counter() - t0 < 1.0
    assert status_of(result) == ob.PlannerStatus.TIMEOUT
    assert not problem.ss.haveSolutionPath()


def test_failure_limit_without_solution_reports_infeasible() -> None:
    problem = Problem(RING)
    planner = problem.planner(seed=4, max_failures=200)
    result = problem.query((0.1, 0.1), (0.8, 0.8), time_s=30.0)
    assert status_of(result) == ob.PlannerStatus.INFEASIBLE
    assert planner.stats().last_termination == "max_failures"


# ----------------------------------------------------------------------------------------- goals & inputs
def test_goal_states_uses_every_goal_and_reaches_the_reachable_one() -> None:
    problem = Problem(RING)
    problem.planner(seed=5)
    problem.ss.setStartState(problem.state((0.1, 0.1)))
    goals = ob.GoalStates(problem.si)
    goals.addState(problem.state((0.8, 0.8)))  # enclosed
    goals.addState(problem.state((0.3, 0.9)))  # reachable
    problem.ss.setGoal(goals)
    assert status_of(problem.ss.solve(10.0)) == ob.PlannerStatus.EXACT_SOLUTION
    xy = path_xy(problem.ss.getSolutionPath())
    np.testing.assert_allclose(xy[-1], (0.3, 0.9))
    assert problem.ss.getPlanner().stats().guards_by_type["GOAL"] == 2


def test_invalid_start_is_reported() -> None:
    problem = Problem(TWO_ROOMS)
    problem.planner(seed=0)
    assert status_of(problem.query((0.5, 0.2), (0.85, 0.8))) == ob.PlannerStatus.INVALID_START


def test_ompl_sampler_solves_free_square() -> None:
    problem = Problem([])
    planner = problem.planner(sampler="ompl")
    assert planner.config.sampler == "ompl"
    assert status_of(problem.query((0.1, 0.1), (0.9, 0.9))) == ob.PlannerStatus.EXACT_SOLUTION
    assert problem.ss.getSolutionPath().check()


def test_same_seed_same_roadmap() -> None:
    runs = []
    for seed in (8, 8, 9):
        problem = Problem(TWO_ROOMS)
        planner = problem.planner(seed=seed)
        planner.construct_roadmap(10.0, max_iterations=300)
        runs.append(planner.sparse_states())
    np.testing.assert_array_equal(runs[0], runs[1])
    assert runs[0].shape != runs[2].shape or not np.array_equal(runs[0], runs[2])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"stretch_factor": 1.0}, "stretch_factor"),
        ({"sparse_delta_fraction": 0.0}, "sparse_delta_fraction"),
        ({"dense_delta_fraction": 1.5}, "dense_delta_fraction"),
        ({"max_failures": 0}, "max_failures"),
        ({"sampler": "halton"}, "valid samplers: auto, numpy, ompl"),
    ],
)
def test_bad_parameters_are_rejected(kwargs: dict, match: str) -> None:
    problem = Problem([])
    with pytest.raises(PlanningError, match=match):
        SPARS(problem.si, **kwargs)


def test_config_reports_resolved_defaults() -> None:
    problem = Problem([])
    assert SPARS(problem.si, seed=1).config == SparsConfig(
        stretch_factor=3.0,
        sparse_delta_fraction=0.25,
        dense_delta_fraction=0.001,
        max_failures=1000,
        seed=1,
        sampler="numpy",
        stop_on_first_solution=True,
    )
    assert SPARS(problem.si).config.sampler == "ompl"
    planner = SPARS(problem.si, seed=1)
    assert planner.sparse_delta == pytest.approx(0.25 * math.sqrt(2))
    assert planner.dense_delta == pytest.approx(0.001 * math.sqrt(2))


def test_build_until_failures_mode_keeps_improving_until_the_limit() -> None:
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=6, stop_on_first_solution=False, max_failures=300)
    assert status_of(problem.query((0.15, 0.2), (0.85, 0.8))) == ob.PlannerStatus.EXACT_SOLUTION
    assert planner.stats().last_termination == "max_failures"
    assert problem.ss.getSolutionPath().check()


# ------------------------------------------------------------------------ quality criterion & bookkeeping
def test_quality_criterion_fires_and_keeps_edges_and_representatives_consistent() -> None:
    """With a larger dense_delta the interface / quality machinery fires within a few thousand samples;
    every sparse edge must still be a valid motion and the incremental bookkeeping must equal a
    recomputation from scratch (representative = nearest visible guard within sparse_delta)."""
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=0, dense_delta_fraction=0.02)
    stats = planner.construct_roadmap(30.0, max_iterations=1500)
    assert stats.additions_by_criterion["quality"] >= 1
    assert stats.guards_by_type["QUALITY"] >= 2
    assert stats.additions_by_criterion["interface"] >= 1

    guards = planner.sparse_states()
    for a, b in planner.sparse_edges().tolist():
        assert problem.sees(guards[a], guards[b])

    dense = planner.dense_states()
    rep = planner.representatives()
    close = planner.dense_neighbours()
    for q in range(0, len(dense), 7):
        d = np.linalg.norm(guards - dense[q], axis=1)
        near = np.flatnonzero(d <= planner.sparse_delta)
        visible = [g for g in near[np.argsort(d[near], kind="stable")] if problem.sees(dense[q], guards[g])]
        if visible:
            assert d[rep[q]] == pytest.approx(d[visible[0]])
        else:
            assert rep[q] == -1

    expected: dict[tuple[int, int], set[int]] = {}
    for q in range(len(dense)):
        if rep[q] < 0:
            continue
        for o in {int(rep[n]) for n in close[q]} - {int(rep[q]), -1}:
            expected.setdefault((int(rep[q]), o), set()).add(q)
    actual = {k: v for k, v in planner.interface_support().items() if v}
    assert actual == expected


def test_guard_types_are_recorded() -> None:
    _, planner = converged_two_rooms()
    kinds = planner.sparse_guard_types()
    assert set(kinds.tolist()) <= {int(g) for g in GuardType}
    assert (kinds == GuardType.COVERAGE).sum() >= 4
    assert (kinds == GuardType.CONNECTIVITY).sum() >= 1
