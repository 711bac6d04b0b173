"""The OMPL plumbing shared by the roadmap planners written in Python (PRM/PRMstar and SPARS).

:class:`RoadmapPlanner` owns what OMPL's ``Planner`` contract asks of a multi-query roadmap planner: clearing
the roadmap or only the query, growing the roadmap without a query, and ``solve`` — turn the problem's start
and goal states into roadmap vertices, check for a solution, grow until one is found or ``ptc``, add the
path, and account the time to construction or query. A subclass supplies the roadmap itself through the
hooks below (``_setup_roadmap``, ``_reset_roadmap``, ``_construct``, ``_check_solution``, ``_query_vertices``,
``_path_state``, ``stats``), extends ``_reset_query`` with its own query state, and may refine the search
through ``_begin_search``, ``_before_growing``, ``_finish_search``, ``_unsolved_status`` and
``_before_construct``.

The base also holds the pieces both roadmaps are built from: the space read once (``_ensure_setup``), the
time accounting (``_reset_times``), state <-> array conversion (``_values``, ``_set_values``), the union-find
of the connected components over ``self._uf`` (``_find``, ``_union``), :func:`k_nearest`, and the best
path as an OMPL path (``_best_path``, ``_objective_met``).
"""

from __future__ import annotations

import math
import time

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from hrieval.errors import PlanningError
from hrieval.planning.query_states import query_states


def k_nearest(X: np.ndarray, x: np.ndarray, k: int) -> tuple[list[int], list[float]]:
    """The indices of the ``k`` rows of ``X`` (N, dof) nearest to ``x`` (dof,) in L2, nearest first, and their
    distances; all N rows when ``k >= N``. Ties keep ``np.argpartition``'s order (index order when k >= N):
    deterministic, so the same seed builds the same roadmap."""
    diff = X - x
    d2 = np.einsum("ij,ij->i", diff, diff)
    idx = np.argpartition(d2, k - 1)[:k] if k < len(d2) else np.arange(len(d2))
    idx = idx[np.argsort(d2[idx], kind="stable")]
    return idx.tolist(), np.sqrt(d2[idx]).tolist()


class RoadmapPlanner(ob.Planner):
    """Base of the Python roadmap planners; see the module docstring for the hooks a subclass provides."""

    _name = "roadmap"
    """The planner's name in error messages (and OMPL's default name)."""
    _goal_samples = 100
    """Samples drawn from a sampleable goal region."""
    _ptc_check_every = 8
    """Invalid samples drawn between two termination checks while looking for a valid one."""

    def __init__(self, si: ob.SpaceInformation, name: str) -> None:
        super().__init__(si, name)
        self._si = si
        self._ready = False

    # ------------------------------------------------------------------------------------ OMPL interface
    def clear(self) -> None:
        """Drop the roadmap, the query and the statistics."""
        super().clear()
        self._reset_roadmap()
        self._reset_query()

    def clearQuery(self) -> None:  # noqa: N802 (OMPL's name)
        """Forget the current query (and its solutions); the roadmap, start and goal vertices included, stays."""
        # Not super().clearQuery(): OMPL's default implementation calls clear(), i.e. drops the roadmap.
        self.getPlannerInputStates().restart()
        pdef = self.getProblemDefinition()
        if pdef is not None:
            pdef.clearSolutionPaths()
        self._reset_query()

    def construct_roadmap(self, ptc: ob.PlannerTerminationCondition | float, *, max_iterations: int | None = None):
        """Grow the roadmap without a query until ``ptc`` (or a time limit in seconds), ``max_iterations`` or
        the planner's own stopping rule (OMPL's ``constructRoadmap(ptc)``); returns ``stats()``."""
        self._ensure_setup()
        if not isinstance(ptc, ob.PlannerTerminationCondition):
            ptc = ob.timedPlannerTerminationCondition(float(ptc))
        self._before_construct()
        t0 = time.perf_counter()
        self._last_termination = self._construct(ptc, check_solution=False, max_iterations=max_iterations)
        self._last_construct = time.perf_counter() - t0
        self._t_construct += self._last_construct
        return self.stats()

    def solve(self, ptc: ob.PlannerTerminationCondition) -> ob.PlannerStatus:
        """Add the start and goal states as vertices, grow the roadmap until a start and a goal are connected
        (or ``ptc``, or the planner's own stopping rule), and add the roadmap path as the solution."""
        t0 = time.perf_counter()
        self._ensure_setup()
        self._last_construct = 0.0
        self._last_termination = "none"
        pdef = self.getProblemDefinition()
        status = self._add_query_states(pdef)
        if status is not None:
            self._last_query = time.perf_counter() - t0
            self._t_query += self._last_query
            return ob.PlannerStatus(status)

        self._best = None
        self._begin_search(pdef)
        self._check_time = 0.0
        if self._check_solution():
            self._last_termination = "solved"
        else:
            self._before_growing()
            self._check_time = 0.0
            t1 = time.perf_counter()
            self._last_termination = self._construct(ptc, check_solution=True, max_iterations=None)
            # Solution checks inside the loop are query work, not construction.
            self._last_construct = time.perf_counter() - t1 - self._check_time
        self._finish_search()
        if self._best is not None:
            pdef.addSolutionPath(self._best_path(), False, -1.0, self.getName())
            result = ob.PlannerStatus.EXACT_SOLUTION
        else:
            result = self._unsolved_status()
        self._last_query = (time.perf_counter() - t0) - self._last_construct
        self._t_construct += self._last_construct
        self._t_query += self._last_query
        return ob.PlannerStatus(result)

    # ----------------------------------------------------------------------------------- refinable hooks
    def _begin_search(self, pdef: ob.ProblemDefinition) -> None:
        """Before the first solution check of a query: take the objective (if any)."""
        self._objective = pdef.getOptimizationObjective() if pdef.hasOptimizationObjective() else None

    def _before_growing(self) -> None:
        """Before the roadmap grows for a query that the roadmap does not solve yet."""

    def _finish_search(self) -> None:
        """After the search, before the solution path is added."""

    def _unsolved_status(self):
        """OMPL status of a query that ended without a solution."""
        return ob.PlannerStatus.TIMEOUT

    def _before_construct(self) -> None:
        """Before growing the roadmap without a query."""

    def _reset_query(self) -> None:
        """Forget the query: its start and goal vertices, the best path and the objective (extend it)."""
        self._starts: list[int] = []
        self._goals: list[int] = []
        self._best: tuple[float, list[int]] | None = None
        self._objective = None
        self._check_time = 0.0

    def _reset_times(self) -> None:
        """Zero the construction and query times and the last termination (part of ``_reset_roadmap``)."""
        self._t_construct = 0.0
        self._t_query = 0.0
        self._last_construct = 0.0
        self._last_query = 0.0
        self._last_termination = "none"

    def _time_stats(self) -> dict[str, float | str]:
        """The time and termination fields of ``stats()`` (the same names in every roadmap planner's stats)."""
        return {
            "construction_time_s": self._t_construct,
            "query_time_s": self._t_query,
            "last_construction_time_s": self._last_construct,
            "last_query_time_s": self._last_query,
            "last_termination": self._last_termination,
        }

    # ---------------------------------------------------------------------------------------------- setup
    def _ensure_setup(self) -> None:
        """Read the space on first use (the SpaceInformation is set up by then), then ``_setup_roadmap``."""
        if self._ready:
            return
        self._setup_roadmap(self._setup_space())
        self._ready = True

    def _setup_roadmap(self, extent: float) -> None:
        """Size the roadmap to the space (``self._dof``; ``extent``: the space's maximum extent)."""

    def _setup_space(self) -> float:
        """Read the state space once (dof, bounds, OMPL's k* constant, two work states); returns its extent."""
        si = self._si
        space = si.getStateSpace()
        if not isinstance(space, ob.RealVectorStateSpace):
            raise PlanningError(
                f"{self._name} supports RealVectorStateSpace only (L2 distance), got {type(space).__name__}"
            )
        self._dof = int(si.getStateDimension())
        extent = float(si.getMaximumExtent())
        if not math.isfinite(extent) or extent <= 0.0:
            raise PlanningError(f"{self._name} needs finite state-space bounds; maximum extent is {extent!r}")
        # OMPL's KStarStrategy: k(n) = ceil(kPRM log n) with kPRM = e (1 + 1/d).
        self._k_const = math.e + math.e / self._dof
        bounds = space.getBounds()
        self._low = np.asarray(list(bounds.low), dtype=np.float64)
        self._high = np.asarray(list(bounds.high), dtype=np.float64)
        self._work = si.allocState()
        self._scratch = si.allocState()
        return extent

    # ------------------------------------------------------------------------------------ shared pieces
    def _values(self, st: ob.State) -> np.ndarray:
        """(dof,) float64 values of an OMPL state."""
        return np.array([st[i] for i in range(self._dof)], dtype=np.float64)

    @staticmethod
    def _set_values(st: ob.State, x: np.ndarray) -> None:
        """Write (dof,) values into an OMPL state."""
        for i, value in enumerate(x.tolist()):
            st[i] = value

    def _find(self, v: int) -> int:
        """Root of vertex ``v``'s component (union-find over ``self._uf``, path halving)."""
        uf = self._uf
        while uf[v] != v:
            uf[v] = uf[uf[v]]
            v = uf[v]
        return v

    def _union(self, a: int, b: int) -> bool:
        """Join the components of ``a`` and ``b``; True if they were apart."""
        ra, rb = self._find(a), self._find(b)
        if ra == rb:
            return False
        self._uf[ra] = rb
        return True

    def _best_path(self) -> og.PathGeometric:
        """The best roadmap path found (``self._best``) as an OMPL path."""
        path = og.PathGeometric(self._si)
        for v in self._best[1]:
            path.append(self._path_state(v))
        return path

    def _objective_met(self) -> bool:
        """The best path satisfies the query's optimization objective."""
        return bool(self._objective.isSatisfied(self._best_path().cost(self._objective)))

    # ---------------------------------------------------------------------------------------------- query
    def _add_query_states(self, pdef: ob.ProblemDefinition) -> int | None:
        """Turn the problem's start and goal states into vertices; an error status, or None when fine."""
        found = query_states(self, pdef, self._si, max_samples=self._goal_samples)
        if found is None:
            return ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE
        starts, goal_states = found
        self._starts = self._query_vertices(starts, goal=False)
        if not self._starts:
            return ob.PlannerStatus.INVALID_START
        self._goals = self._query_vertices(goal_states, goal=True)
        if not self._goals:
            return ob.PlannerStatus.INVALID_GOAL
        return None
