"""The OMPL plumbing shared by the roadmap planners written in Python (PRM/PRMstar and SPARS).

:class:`RoadmapPlanner` owns what OMPL's ``Planner`` contract asks of a multi-query roadmap planner: clearing
the roadmap or only the query, growing the roadmap without a query, and ``solve`` — turn the problem's start
and goal states into roadmap vertices, check for a solution, grow until one is found or ``ptc``, add the
path, and account the time to construction or query. A subclass supplies the roadmap itself through the
hooks below (``_reset_roadmap``, ``_reset_query``, ``_construct``, ``_check_solution``, ``_query_vertices``,
``_path_state``, ``stats``) and may refine the search through ``_begin_search``, ``_before_growing``,
``_finish_search``, ``_unsolved_status`` and ``_before_construct``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from hrieval.errors import PlanningError
from hrieval.planning.query_states import OmplStatus, query_states


class RoadmapPlanner(ob.Planner):
    """Base of the Python roadmap planners; see the module docstring for the hooks a subclass provides."""

    _name = "roadmap"
    """The planner's name in error messages (and OMPL's default name)."""
    _goal_samples = 100
    """Samples drawn from a sampleable goal region."""
    _best: tuple[float, list[int]] | None
    """(cost, vertices) of the best roadmap path of the current query, None before one is found."""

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

    def construct_roadmap(
        self, ptc: ob.PlannerTerminationCondition | float, *, max_iterations: int | None = None
    ) -> Any:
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
            path = og.PathGeometric(self._si)
            for v in self._best[1]:
                path.append(self._path_state(v))
            pdef.addSolutionPath(path, False, -1.0, self.getName())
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

    def _unsolved_status(self) -> OmplStatus:
        """OMPL status of a query that ended without a solution."""
        return ob.PlannerStatus.TIMEOUT

    def _before_construct(self) -> None:
        """Before growing the roadmap without a query."""

    # ---------------------------------------------------------------------------------------------- setup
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

    # ---------------------------------------------------------------------------------------------- query
    def _add_query_states(self, pdef: ob.ProblemDefinition) -> OmplStatus | None:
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
