"""PRM and PRM* (hrieval.planning.prm) on small 2-D problems: solving, reproducibility, multi-query reuse,
time-outs, several goals, PRM*'s k(n), batched checks, and that nothing runs on a second thread.

Every problem lives in the unit square [0, 1]^2, obstacles are axis-aligned boxes behind a plain Python
validity checker, motions are checked by OMPL's discrete motion validator at a resolution of 0.005 of the
extent (or, where said, by the batched numpy equivalents passed as valid_fn / motion_fn). Seeds are fixed.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Sequence

import numpy as np
import pytest
from ompl import base as ob

from _planar import RESOLUTION, RING, TWO_ROOMS, Box, PlanarProblem, path_xy, quiet_ompl, status_of  # noqa: F401
from hrieval.errors import PlanningError
from hrieval.planning.prm import PRM, PRMParameters, PRMstar, interpolated_motion_fn

NARROW: list[Box] = [(0.48, 0.0, 0.52, 0.48), (0.48, 0.52, 0.52, 1.0)]  # a 0.04-wide door
START, GOAL = (0.2, 0.15), (0.8, 0.2)  # the straight line hits the wall


class Problem(PlanarProblem):
    """The planar problem, plus batched numpy checks of the same boxes and the threads that ran checks."""

    def __init__(self, boxes: Sequence[Box]) -> None:
        self.threads: set[int] = set()
        self.max_os_threads = 0
        super().__init__(boxes)

    def _valid(self, s: ob.State) -> bool:
        self.threads.add(threading.get_ident())
        return super()._valid(s)

    def valid_fn(self, Q: np.ndarray) -> np.ndarray:
        """(N, 2) -> (N,) bool, the same test as _valid in one numpy call."""
        self.threads.add(threading.get_ident())
        if os.path.isdir("/proc/self/task"):
            self.max_os_threads = max(self.max_os_threads, len(os.listdir("/proc/self/task")))
        b = self.boxes
        x, y = Q[:, :1], Q[:, 1:2]
        inside = (b[:, 0] <= x) & (x <= b[:, 2]) & (b[:, 1] <= y) & (y <= b[:, 3])
        return ~inside.any(axis=1)

    def motion_fn(self):
        extent = float(self.si.getMaximumExtent())
        return interpolated_motion_fn(lambda P: bool(self.valid_fn(P).all()), RESOLUTION * extent)

    def planner(self, cls: type[PRM] = PRM, *, batched: bool = True, **kwargs: object) -> PRM:
        if batched:
            kwargs.setdefault("valid_fn", self.valid_fn)
            kwargs.setdefault("motion_fn", self.motion_fn())
        planner = cls(self.si, **kwargs)
        self.ss.setPlanner(planner)
        return planner


def assert_path_on_roadmap(planner: PRM, xy: np.ndarray) -> None:
    nodes = planner.roadmap_states()
    edges = {tuple(e) for e in planner.roadmap_edges().tolist()}
    index = [int(np.flatnonzero(np.all(nodes == p, axis=1))[0]) for p in xy]
    assert all((min(a, b), max(a, b)) in edges for a, b in zip(index, index[1:], strict=False))


# --------------------------------------------------------------------------------------------- solving
@pytest.mark.parametrize("cls", [PRM, PRMstar])
@pytest.mark.parametrize("batched", [True, False])
def test_solves_two_rooms_with_a_valid_path(cls: type[PRM], batched: bool) -> None:
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(cls, batched=batched, seed=1)
    result = problem.query(START, GOAL)
    assert status_of(result) == ob.PlannerStatus.EXACT_SOLUTION
    assert problem.ss.haveExactSolutionPath()
    path = problem.ss.getSolutionPath()
    assert path.check()
    xy = path_xy(path)
    np.testing.assert_allclose(xy[0], START)
    np.testing.assert_allclose(xy[-1], GOAL)
    assert_path_on_roadmap(planner, xy)
    stats = planner.stats()
    assert stats.last_termination == "solved"
    assert stats.best_cost == pytest.approx(path.length())
    assert problem.ss.getPlanner().getName() == cls.__name__
    # Every edge is a valid motion (OMPL's motion validator agrees with motion_fn).
    nodes = planner.roadmap_states()
    for a, b in planner.roadmap_edges().tolist():
        assert problem.sees(nodes[a], nodes[b])


def test_batched_and_per_state_checks_build_the_same_roadmap() -> None:
    """valid_fn / motion_fn change only how states are checked, not the sample stream or the result."""
    runs = []
    for batched in (True, False):
        problem = Problem(TWO_ROOMS)
        planner = problem.planner(batched=batched, seed=3)
        assert status_of(problem.query(START, GOAL)) == ob.PlannerStatus.EXACT_SOLUTION
        runs.append((planner.roadmap_states(), planner.roadmap_edges(), path_xy(problem.ss.getSolutionPath())))
        assert planner.config.batched_validity is batched and planner.config.custom_motion is batched
    for x, y in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(x, y)


def test_same_seed_same_roadmap_and_path() -> None:
    runs = []
    for seed in (8, 8, 9):
        problem = Problem(TWO_ROOMS)
        planner = problem.planner(seed=seed)
        assert status_of(problem.query(START, GOAL)) == ob.PlannerStatus.EXACT_SOLUTION
        runs.append((planner.roadmap_states(), planner.roadmap_edges(), path_xy(problem.ss.getSolutionPath())))
    for x, y in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(x, y)
    assert runs[0][0].shape != runs[2][0].shape or not np.array_equal(runs[0][0], runs[2][0])


# ---------------------------------------------------------------------------------------- multi-query
def test_second_query_reuses_the_roadmap() -> None:
    """Less work the second time (its wall time is in benchmarks/bench_timing.py, not asserted here)."""
    problem = Problem(NARROW)
    planner = problem.planner(seed=2)
    assert status_of(problem.query(START, GOAL)) == ob.PlannerStatus.EXACT_SOLUTION
    first = planner.stats()
    assert first.grow_iterations > 50  # this seed has to find the narrow door

    planner.clearQuery()
    assert status_of(problem.query((0.2, 0.85), (0.8, 0.15))) == ob.PlannerStatus.EXACT_SOLUTION
    second = planner.stats()
    assert second.nodes >= first.nodes + 2  # the old roadmap plus the new start and goal
    assert second.grow_iterations - first.grow_iterations < first.grow_iterations
    assert second.construction_time_s == pytest.approx(first.construction_time_s + second.last_construction_time_s)
    xy = path_xy(problem.ss.getSolutionPath())
    np.testing.assert_allclose(xy[0], (0.2, 0.85))
    np.testing.assert_allclose(xy[-1], (0.8, 0.15))
    assert_path_on_roadmap(planner, xy)

    # The same query again: its start and goal are found in the roadmap, not added twice.
    planner.clearQuery()
    assert status_of(problem.query((0.2, 0.85), (0.8, 0.15))) == ob.PlannerStatus.EXACT_SOLUTION
    assert planner.stats().nodes == second.nodes
    assert planner.stats().last_construction_time_s == 0.0


def test_clear_drops_the_roadmap_and_clear_query_keeps_it() -> None:
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=3)
    problem.query(START, GOAL)
    n = planner.node_count
    assert n > 2
    planner.clearQuery()
    assert planner.node_count == n
    assert not problem.ss.haveSolutionPath()
    problem.ss.clear()  # SimpleSetup.clear() calls the planner's clear()
    stats = planner.stats()
    assert (stats.nodes, stats.edges, stats.components, stats.milestones) == (0, 0, 0, 0)
    assert stats.construction_time_s == 0.0 and stats.query_time_s == 0.0
    assert status_of(problem.query(START, GOAL)) == ob.PlannerStatus.EXACT_SOLUTION


# ---------------------------------------------------------------------------------- timeout and goals
@pytest.mark.parametrize("cls", [PRM, PRMstar])
def test_timeout_with_tiny_time_limit_on_enclosed_goal(cls: type[PRM]) -> None:
    problem = Problem(RING)
    planner = problem.planner(cls, seed=4)
    t0 = time.perf_counter()
    result = problem.query((0.1, 0.1), (0.8, 0.8), time_s=0.2)
    assert time.perf_counter() - t0 < 1.0
    assert status_of(result) == ob.PlannerStatus.TIMEOUT
    assert not problem.ss.haveSolutionPath()
    stats = planner.stats()
    assert stats.last_termination == "ptc"
    assert stats.components >= 2
    assert stats.best_cost == math.inf


def test_goal_states_uses_every_goal_and_reaches_the_reachable_one() -> None:
    problem = Problem(RING)
    planner = problem.planner(seed=5)
    problem.ss.setStartState(problem.state((0.1, 0.1)))
    goals = ob.GoalStates(problem.si)
    goals.addState(problem.state((0.8, 0.8)))  # enclosed
    goals.addState(problem.state((0.3, 0.9)))  # reachable
    goals.addState(problem.state((0.95, 0.05)))  # reachable, nearer
    problem.ss.setGoal(goals)
    assert status_of(problem.ss.solve(10.0)) == ob.PlannerStatus.EXACT_SOLUTION
    xy = path_xy(problem.ss.getSolutionPath())
    np.testing.assert_allclose(xy[0], (0.1, 0.1))
    assert tuple(xy[-1]) in {(0.3, 0.9), (0.95, 0.05)}
    nodes = {tuple(p) for p in planner.roadmap_states().tolist()}
    assert {(0.8, 0.8), (0.3, 0.9), (0.95, 0.05), (0.1, 0.1)} <= nodes


def test_shortest_goal_is_chosen_when_several_are_connected() -> None:
    problem = Problem([])
    planner = problem.planner(seed=6)
    planner.construct_roadmap(10.0, max_iterations=150)
    problem.ss.setStartState(problem.state((0.1, 0.1)))
    goals = ob.GoalStates(problem.si)
    goals.addState(problem.state((0.9, 0.9)))
    goals.addState(problem.state((0.2, 0.15)))
    problem.ss.setGoal(goals)
    assert status_of(problem.ss.solve(10.0)) == ob.PlannerStatus.EXACT_SOLUTION
    np.testing.assert_allclose(path_xy(problem.ss.getSolutionPath())[-1], (0.2, 0.15))


def test_invalid_start_and_goal_are_reported() -> None:
    problem = Problem(TWO_ROOMS)
    problem.planner(seed=0)
    assert status_of(problem.query((0.5, 0.2), GOAL)) == ob.PlannerStatus.INVALID_START
    assert status_of(problem.query(START, (0.5, 0.8))) == ob.PlannerStatus.INVALID_GOAL


# ---------------------------------------------------------------------------------- strategy and phases
def test_prm_connects_to_its_k_nearest_and_prmstar_k_grows_with_log_n() -> None:
    problem = Problem([])
    prm = problem.planner(PRM, seed=7, max_nearest_neighbors=6, expansion=False)
    prm.construct_roadmap(10.0, max_iterations=60)
    assert prm.stats().last_k == 6 and prm.neighbors_for(3) == 2
    # In free space every attempt succeeds: node i (i >= 6) made exactly 6 connections on arrival.
    assert prm.stats().edges == sum(min(6, i) for i in range(60))

    problem = Problem([])
    star = problem.planner(PRMstar, seed=7, expansion=False)
    k_const = math.e * (1.0 + 1.0 / 2)
    ks = []
    for n in (10, 100, 500):
        star.construct_roadmap(30.0, max_iterations=n - star.node_count)
        stats = star.stats()
        assert stats.nodes == n
        assert stats.last_k == min(n - 1, math.ceil(k_const * math.log(n)))
        ks.append(stats.last_k)
    assert ks == [9, 19, 26]
    assert star.stats().edges == sum(star.neighbors_for(i + 1) for i in range(500))
    assert star.config == PRMParameters(
        strategy="kstar",
        max_nearest_neighbors=None,
        stop_on_first_solution=True,
        expansion=False,
        seed=7,
        batched_validity=True,
        custom_motion=True,
    )


def test_expansion_phase_bounces_from_poorly_connected_nodes() -> None:
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=9)
    stats = planner.construct_roadmap(10.0, max_iterations=400)  # 200 grown, 100 bounces, 100 grown
    assert stats.last_termination == "max_iterations"
    assert stats.grow_iterations == 300 and stats.expand_iterations == 100
    assert stats.nodes > stats.grow_iterations  # bounce end points and intermediate states
    att, succ = planner.connection_attempts()
    assert (att >= 1).all() and (succ < att).all()
    nodes = planner.roadmap_states()
    assert all(problem.free_xy(x, y) for x, y in nodes.tolist())
    for a, b in planner.roadmap_edges().tolist():
        assert problem.sees(nodes[a], nodes[b])


def test_growth_only_mode_never_expands() -> None:
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(seed=9, expansion=False)
    stats = planner.construct_roadmap(10.0, max_iterations=400)
    assert (stats.grow_iterations, stats.expand_iterations, stats.nodes) == (400, 0, 400)


# -------------------------------------------------------------------------------------- optimisation
def test_prmstar_keeps_improving_until_the_time_limit_when_not_stopping_at_first_solution() -> None:
    first = Problem(TWO_ROOMS)
    first.planner(PRMstar, seed=11)
    assert status_of(first.query(START, GOAL)) == ob.PlannerStatus.EXACT_SOLUTION
    first_cost = first.ss.getSolutionPath().length()

    problem = Problem(TWO_ROOMS)
    planner = problem.planner(PRMstar, seed=11, stop_on_first_solution=False)
    t0 = time.perf_counter()
    assert status_of(problem.query(START, GOAL, time_s=0.5)) == ob.PlannerStatus.EXACT_SOLUTION
    assert time.perf_counter() - t0 >= 0.45
    assert planner.stats().last_termination == "ptc"
    assert planner.stats().nodes > first.ss.getPlanner().stats().nodes
    # Same seed: the first run's roadmap is part of this one, so the path can only be shorter.
    assert problem.ss.getSolutionPath().length() <= first_cost + 1e-12
    assert problem.ss.getSolutionPath().check()


def test_objective_with_infinite_threshold_stops_at_first_solution() -> None:
    """What the backend sets for termination="first_solution": OMPL's rule then stops on the connection."""
    problem = Problem(TWO_ROOMS)
    planner = problem.planner(PRMstar, seed=11, stop_on_first_solution=False)
    objective = ob.PathLengthOptimizationObjective(problem.si)
    objective.setCostThreshold(ob.Cost(float("inf")))
    problem.ss.setOptimizationObjective(objective)
    assert status_of(problem.query(START, GOAL, time_s=5.0)) == ob.PlannerStatus.EXACT_SOLUTION
    assert planner.stats().last_termination == "solved"


# --------------------------------------------------------------------------------------------- threads
@pytest.mark.parametrize("cls", [PRM, PRMstar])
def test_everything_runs_on_the_calling_thread(cls: type[PRM]) -> None:
    problem = Problem(RING)
    motion = problem.motion_fn()
    motion_threads: set[int] = set()

    def traced_motion(a: np.ndarray, b: np.ndarray) -> bool:
        motion_threads.add(threading.get_ident())
        return motion(a, b)

    problem.planner(cls, seed=12, motion_fn=traced_motion)
    before_py = threading.active_count()
    before_os = len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else 0
    # An explicit ptc: OMPL's Planner::solve(seconds) with seconds >= 1 evaluates its time condition on a
    # thread of its own (C++ only, it never calls Python); that thread is OMPL's, not the planner's.
    problem.ss.setStartAndGoalStates(problem.state((0.1, 0.1)), problem.state((0.3, 0.9)))
    result = problem.ss.solve(ob.timedPlannerTerminationCondition(5.0))
    assert status_of(result) == ob.PlannerStatus.EXACT_SOLUTION
    status_of(problem.query((0.1, 0.1), (0.8, 0.8), time_s=0.1))  # runs to the time limit
    main = threading.get_ident()
    assert problem.threads == {main}
    assert motion_threads == {main}
    assert threading.active_count() == before_py
    assert problem.max_os_threads <= before_os  # no OS thread appeared while the checks ran


# ------------------------------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (PRM, {"max_nearest_neighbors": 0}, "max_nearest_neighbors"),
        (PRM, {"max_nearest_neighbors": 2.5}, "max_nearest_neighbors"),
        (PRM, {"max_nearest_neighbors": None}, "max_nearest_neighbors"),
        (PRMstar, {"max_nearest_neighbors": 10}, "KStarStrategy"),
    ],
)
def test_bad_parameters_are_rejected(cls: type[PRM], kwargs: dict, match: str) -> None:
    problem = Problem([])
    with pytest.raises(PlanningError, match=match):
        cls(problem.si, **kwargs)


def test_defaults_follow_ompl() -> None:
    problem = Problem([])
    assert PRM(problem.si).config == PRMParameters(
        strategy="k",
        max_nearest_neighbors=10,
        stop_on_first_solution=True,
        expansion=True,
        seed=None,
        batched_validity=False,
        custom_motion=False,
    )
    assert PRMstar(problem.si).getName() == "PRMstar"
    assert PRM(problem.si).getName() == "PRM"
