r"""PRM and PRM*, single-threaded, written in Python on OMPL's ``Planner`` API.

Why: OMPL's C++ ``PRM::solve`` starts a second thread (``checkForSolution``) that runs while the main thread
grows the roadmap. With a validity checker or motion validator written in Python both threads call into
Python, and the thread that holds the GIL (the main thread, inside ``ss.solve``: the nanobind bindings do not
release it) waits for the other one -- an intermittent deadlock. These planners do all their work, solution
checks included, on the thread that calls ``solve``.

They follow OMPL's ``src/ompl/geometric/planners/prm/src/PRM.cpp`` (Kavraki, Svestka, Latombe & Overmars 1996)
and ``PRMstar.cpp`` (Karaman & Frazzoli 2011):

* **addMilestone**: a new state becomes a node; it is connected to the nodes chosen by the connection
  strategy, with one motion check each (neighbour -> new node), *whether or not* they already share its
  component (OMPL's default ``connectionFilter_`` accepts every pair; the cycles this makes are what the
  shortest-path query needs). Every attempt counts in both nodes' ``total`` connection attempts, every valid
  motion also in their ``successful`` ones; edge weights are the L2 distance (``PathLengthOptimizationObjective::
  motionCost``); components are kept in a union-find structure.
* **connection strategy**: ``PRM`` -- ``KStrategy(max_nearest_neighbors)``, the k = 10 nearest nodes by default;
  ``PRMstar`` -- ``KStarStrategy``: :math:`k(n) = \lceil e (1 + 1/d) \log n \rceil` nearest, n the node count
  including the new node, d the state dimension.
* **growRoadmap**: sample a valid state uniformly in the bounds, add it as a milestone.
* **expandRoadmap**: pick a node with probability proportional to its failure ratio
  ``(total - successful) / total`` (the PDF is built once per expansion phase, as in OMPL), do a random bounce
  motion from it (``MAX_RANDOM_BOUNCE_STEPS`` = 5 uniform targets, each reached up to its last valid state, as
  ``SpaceInformation::randomBounceMotion``), add the bounce's end as a milestone, its intermediate states as
  plain nodes chained to the picked node, and the chain's last edge to the milestone.
* **constructRoadmap** alternates growing and expanding, growing twice as long as expanding.
* **solve**: the valid start and goal states become milestones (and stay in the roadmap); construction stops
  when a start and a goal share a component and the best path satisfies the optimisation objective, or on
  ``ptc``. The path is the shortest roadmap path over all start/goal pairs.
* **termination**: ``stop_on_first_solution=True`` (default) stops on the first start-goal connection. With
  ``False``, OMPL's rule: the problem's objective (``isSatisfied``) if it has one -- a cost threshold of +inf
  means first solution again, the default threshold of ``PathLengthOptimizationObjective`` is never met -- or,
  without one, first solution for ``PRM`` and "until ``ptc``" for ``PRMstar`` (OMPL's ``PRM::setup``).

Deviations from OMPL's C++ (deliberate):

* No second thread: connections are tested inline after every milestone or bounce with the union-find
  structure (O(1) per start/goal pair), so ``solve`` returns on the iteration that connects start and goal
  instead of up to 1 ms later; the shortest path is computed when they first connect. When construction goes
  on after that (optimising), the best path is recomputed whenever the roadmap has grown by 1/16 since the last
  computation, and once more at the end of ``solve``.
* Growing and expanding alternate by *iterations* (``GROW_ITERATIONS`` = 200 milestones, then
  ``EXPAND_ITERATIONS`` = 100 bounces), not by time (OMPL: 0.4 s then 0.2 s), so a run is reproducible from its
  seed whatever the machine's load. ``expansion=False`` keeps only the growth phase.
* The shortest path comes from one multi-source Dijkstra (``scipy.sparse.csgraph``) over all start and goal
  nodes, not one A* per pair; with several goals OMPL returns the first pair whose path satisfies the
  objective, here the shortest pair's path is returned.
* No approximate solutions: without a start-goal connection ``solve`` returns ``TIMEOUT`` (OMPL's
  ``constructApproximateSolution`` returns the roadmap node nearest the goal as ``APPROXIMATE_SOLUTION``).
* Every ``solve`` reads all the problem's start and goal states again (``getPlannerInputStates`` restarted);
  a state already in the roadmap (same coordinates) is reused, not added twice. OMPL adds each start/goal as a
  new milestone once per query (after ``clearQuery``) and samples ``GoalSampleableRegion`` goals lazily; here a
  sampleable region gives up to 100 samples up front.
* A bounce step's partial motion is found by checking the straight line at the space's validity-checking
  resolution (``si.getStateValidityCheckingResolution()`` x maximum extent) up to its first invalid state; the
  motion to the last valid state is then checked once more with the motion checker, so every roadmap edge has
  passed ``motion_fn`` / ``si.checkMotion``.
* Sampling draws uniformly inside the ``RealVectorBounds`` from ``numpy.random.default_rng(seed)`` (OMPL's
  ``RealVectorStateSampler::sampleUniform`` distribution) instead of OMPL's process-wide RNG, which cannot be
  re-seeded per planner. OMPL's valid-state sampler is also uniform rejection sampling.

Batching: ``valid_fn(Q) -> (N,) bool`` checks ``SAMPLE_BATCH`` = 64 uniform samples in one call (and all the
states of a bounce step); without it each state goes through ``si.isValid``. ``motion_fn(a, b) -> bool`` on two
(dof,) float64 arrays replaces ``si.checkMotion`` (``interpolated_motion_fn`` builds one from a batched
"all valid" function). Both modes draw the same sample stream, so with an equivalent checker they build the
same roadmap.

Binding limits (as for :mod:`hrieval.planning.spars`): ``Planner.params()`` cannot reach Python, so the
parameters are attributes (``config``); ``getPlannerData`` cannot be overridden, so use ``roadmap_states`` /
``roadmap_edges``; OMPL's ``Planner::clearQuery`` calls ``clear()``, so ``clearQuery`` here does not call it.
Start states are read with ``getPlannerInputStates().nextStart()`` (``ProblemDefinition.getStartState(i)``
hands Python an owning wrapper of the problem's own state, which later crashes).

Storage: states as an (M, dof) float64 array grown by doubling, brute-force numpy nearest-neighbour search
(fine to ~20k nodes), edges as parallel arrays. Only ``RealVectorStateSpace`` (L2 distance) is supported.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from ompl import base as ob
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from hrieval.errors import PlanningError
from hrieval.planning.roadmap import RoadmapPlanner, k_nearest

Termination = Literal["none", "solved", "ptc", "max_iterations"]
ValidFn = Callable[[np.ndarray], np.ndarray]
MotionFn = Callable[[np.ndarray, np.ndarray], bool]

DEFAULT_NEAREST_NEIGHBORS = 10
"""OMPL's ``magic::DEFAULT_NEAREST_NEIGHBORS`` (PRM's k)."""
MAX_RANDOM_BOUNCE_STEPS = 5
"""OMPL's ``magic::MAX_RANDOM_BOUNCE_STEPS`` (uniform targets per random bounce)."""
GROW_ITERATIONS = 200
"""Milestones per growth phase."""
EXPAND_ITERATIONS = 100
"""Random bounces per expansion phase (growth : expansion = 2 : 1, OMPL's ratio)."""
SAMPLE_BATCH = 64
"""Uniform samples drawn (and, with ``valid_fn``, checked) per batch."""
MAX_GOAL_SAMPLES = 100
"""Goal states taken from a sampleable goal region that is not a GoalState/GoalStates."""

_RECHECK_GROWTH = 16
"""When optimising, recompute the best path once the roadmap has grown by 1/_RECHECK_GROWTH."""


def interpolated_motion_fn(all_valid: Callable[[np.ndarray], bool], resolution: float) -> MotionFn:
    """A ``motion_fn`` that checks the states at ``t = 1/n, ..., 1`` of the straight line a -> b, with
    ``n = ceil(|b - a| / resolution)``, in one call of ``all_valid((n, dof) array) -> bool`` (a is valid
    already, OMPL's contract) -- what the project's batched motion validator does."""
    if not resolution > 0.0:
        raise PlanningError(f"motion resolution must be > 0, got {resolution!r}")
    res = float(resolution)
    steps: dict[int, np.ndarray] = {}

    def motion(a: np.ndarray, b: np.ndarray) -> bool:
        delta = b - a
        n = max(1, math.ceil(math.sqrt(float(delta @ delta)) / res))
        t = steps.get(n)
        if t is None:
            t = steps[n] = (np.arange(1, n + 1) / n)[:, None]
        return bool(all_valid(a + delta * t))

    return motion


@dataclass(frozen=True)
class PRMParameters:
    """The resolved parameters of one PRM / PRM* planner (saved with every run)."""

    strategy: Literal["k", "kstar"]
    """Connection strategy: k nearest (PRM) or k(n) = ceil(e (1 + 1/d) log n) nearest (PRM*)."""
    max_nearest_neighbors: int | None
    """k of PRM (None for PRM*)."""
    stop_on_first_solution: bool
    """Return on the first start-goal connection (True) or apply OMPL's objective rule (False)."""
    expansion: bool
    """Alternate growth with random-bounce expansion (OMPL) or only grow."""
    seed: int | None
    """Seed of the numpy Generators."""
    batched_validity: bool
    """A valid_fn was given (batched sample checks) rather than si.isValid."""
    custom_motion: bool
    """A motion_fn was given rather than si.checkMotion."""


@dataclass(frozen=True)
class PRMStats:
    """A snapshot of the roadmap and of the time spent building and querying it."""

    nodes: int
    """Roadmap nodes (milestones, bounce states, start and goal states)."""
    edges: int
    """Undirected roadmap edges (each one a checked motion)."""
    components: int
    """Connected components of the roadmap."""
    milestones: int
    """Nodes added through addMilestone (connected to their nearest neighbours)."""
    grow_iterations: int
    """Valid samples added as milestones since the last clear()."""
    expand_iterations: int
    """Random bounces tried since the last clear()."""
    samples: int
    """Uniform samples drawn for growth (valid or not) since the last clear()."""
    connection_attempts: int
    """Motion checks of candidate edges (addMilestone) since the last clear()."""
    motion_checks: int
    """All motion checks (connections and bounces) since the last clear()."""
    last_k: int
    """Neighbours asked for by the last milestone (PRM*: grows with log n)."""
    best_cost: float
    """Length of the last solution path (inf when there is none)."""
    construction_time_s: float
    """Total time spent sampling and growing the roadmap since the last clear()."""
    query_time_s: float
    """Total time spent adding query states and extracting solutions since the last clear()."""
    last_construction_time_s: float
    """Construction time of the last solve() or construct_roadmap()."""
    last_query_time_s: float
    """Query time of the last solve()."""
    last_termination: Termination
    """Which rule ended the last construction."""


class PRM(RoadmapPlanner):
    """Probabilistic RoadMap (OMPL's ``PRM``, KStrategy) as a single-threaded Python OMPL planner.

    Use it like any OMPL planner (``ss.setPlanner(PRM(ss.getSpaceInformation(), seed=1))``). See the module
    docstring for the algorithm and how it differs from OMPL's C++ version.
    """

    _star = False
    _name = "PRM"

    def __init__(
        self,
        si: ob.SpaceInformation,
        *,
        max_nearest_neighbors: int | None = DEFAULT_NEAREST_NEIGHBORS,
        stop_on_first_solution: bool = True,
        seed: int | None = None,
        valid_fn: ValidFn | None = None,
        motion_fn: MotionFn | None = None,
        expansion: bool = True,
        name: str | None = None,
    ) -> None:
        super().__init__(si, name or self._name)
        if self._star:
            if max_nearest_neighbors is not None:
                # OMPL: "Cannot set the maximum nearest neighbors for PRMstar".
                raise PlanningError(
                    f"{self._name} chooses k itself (KStarStrategy); max_nearest_neighbors must be None, "
                    f"got {max_nearest_neighbors!r}"
                )
            k = None
        else:
            if max_nearest_neighbors is None or int(max_nearest_neighbors) != max_nearest_neighbors:
                raise PlanningError(f"PRM max_nearest_neighbors must be an integer >= 1, got {max_nearest_neighbors!r}")
            k = int(max_nearest_neighbors)
            if k < 1:
                raise PlanningError(f"PRM max_nearest_neighbors must be an integer >= 1, got {max_nearest_neighbors!r}")
        self._k = k
        self._stop_on_first = bool(stop_on_first_solution)
        self._expansion = bool(expansion)
        self._seed = seed
        self._valid_fn = valid_fn
        self._motion_fn = motion_fn
        sample_seq, expand_seq = np.random.SeedSequence(seed).spawn(2)
        self._rng = np.random.default_rng(sample_seq)
        self._rng_expand = np.random.default_rng(expand_seq)
        self._reset_roadmap()
        self._reset_query()

    # ----------------------------------------------------------------------------------------- parameters
    @property
    def config(self) -> PRMParameters:
        """The resolved parameters."""
        return PRMParameters(
            strategy="kstar" if self._star else "k",
            max_nearest_neighbors=self._k,
            stop_on_first_solution=self._stop_on_first,
            expansion=self._expansion,
            seed=self._seed,
            batched_validity=self._valid_fn is not None,
            custom_motion=self._motion_fn is not None,
        )

    @property
    def node_count(self) -> int:
        return self._n

    def neighbors_for(self, nodes: int) -> int:
        """k asked of the connection strategy when the roadmap holds ``nodes`` nodes, the new one included."""
        existing = max(0, int(nodes) - 1)
        if not self._star:
            return min(self._k, existing)
        self._ensure_setup()
        if nodes <= 1:
            return 0
        return min(existing, math.ceil(self._k_const * math.log(nodes)))

    def stats(self) -> PRMStats:
        """A snapshot of sizes and times."""
        return PRMStats(
            nodes=self._n,
            edges=self._ne,
            components=self._components,
            milestones=self._milestones,
            grow_iterations=self._grow_it,
            expand_iterations=self._expand_it,
            samples=self._samples,
            connection_attempts=self._attempts_total,
            motion_checks=self._motion_checks,
            last_k=self._last_k,
            best_cost=self._best[0] if self._best is not None else math.inf,
            **self._time_stats(),
        )

    def roadmap_states(self) -> np.ndarray:
        """(N, dof) float64 copy of the nodes' states."""
        return self._X[: self._n].copy()

    def roadmap_edges(self) -> np.ndarray:
        """(E, 2) int64 node index pairs (i < j) of the edges."""
        a, b = self._ea[: self._ne], self._eb[: self._ne]
        return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)

    def connection_attempts(self) -> tuple[np.ndarray, np.ndarray]:
        """(N,) total and successful connection attempts per node (OMPL's vertex properties)."""
        return self._att[: self._n].copy(), self._succ[: self._n].copy()

    # ------------------------------------------------------------------------------------ OMPL interface
    # --------------------------------------------------------------------------- RoadmapPlanner hooks
    _goal_samples = MAX_GOAL_SAMPLES

    def _begin_search(self, pdef: ob.ProblemDefinition) -> None:
        self._objective = None
        if not self._stop_on_first and pdef.hasOptimizationObjective():
            self._objective = pdef.getOptimizationObjective()
        self._next_check = 0

    def _finish_search(self) -> None:
        if self._connected() and self._best_nodes != self._n:
            self._update_best()  # the final roadmap's shortest path when construction went on

    def _path_state(self, v: int) -> ob.State:
        return self._state_of(v)

    def _query_vertices(self, states: list[ob.State], *, goal: bool) -> list[int]:
        return self._query_nodes(states)

    # ---------------------------------------------------------------------------------------------- setup
    def _setup_roadmap(self, extent: float) -> None:
        self._resolution = float(self._si.getStateValidityCheckingResolution()) * extent
        if self._X.shape[1] != self._dof:
            self._X = np.empty((64, self._dof))

    def _reset_roadmap(self) -> None:
        dof = getattr(self, "_dof", 1)
        self._X = np.empty((64, dof))
        self._n = 0
        self._states: list[ob.State] = []  # one per node, kept only when si.checkMotion checks the edges
        self._att = np.zeros(64, dtype=np.int64)
        self._succ = np.zeros(64, dtype=np.int64)
        self._ea = np.empty(64, dtype=np.int64)
        self._eb = np.empty(64, dtype=np.int64)
        self._ew = np.empty(64, dtype=np.float64)
        self._ne = 0
        self._uf: list[int] = []
        self._components = 0
        self._milestones = 0
        self._grow_it = 0
        self._expand_it = 0
        self._samples = 0
        self._attempts_total = 0
        self._motion_checks = 0
        self._last_k = 0
        self._query_node: dict[tuple[float, ...], int] = {}
        self._sample_buf = np.empty((0, dof))
        self._sample_pos = 0
        self._reset_times()

    def _reset_query(self) -> None:
        super()._reset_query()
        self._best_nodes = -1
        self._next_check = 0

    # ---------------------------------------------------------------------------------------------- query
    def _query_nodes(self, states: list[ob.State]) -> list[int]:
        out: list[int] = []
        si = self._si
        for st in states:
            x = self._values(st)
            key = tuple(x.tolist())
            v = self._query_node.get(key)
            if v is None:
                if not (si.satisfiesBounds(st) and si.isValid(st)):
                    continue
                v = self._add_milestone(x)
                self._query_node[key] = v
            if v not in out:
                out.append(v)
        return out

    def _connected(self) -> bool:
        find = self._find
        goal_roots = {find(g) for g in self._goals}
        return any(find(s) in goal_roots for s in self._starts)

    def _check_solution(self) -> bool:
        """True when construction may stop: a start and a goal connected (and the objective, if any, met)."""
        if not self._connected():
            return False
        if self._stop_on_first:
            self._update_best()
            return True
        if self._n < self._next_check:
            return False
        self._update_best()
        self._next_check = self._n + max(1, self._n // _RECHECK_GROWTH)
        if self._objective is None:
            return not self._star  # OMPL's PRM::setup: PRM's default objective is met by any path
        return self._objective_met()

    def _update_best(self) -> None:
        """Shortest roadmap path from any start to any goal (one multi-source Dijkstra)."""
        t0 = time.perf_counter()
        n, ne = self._n, self._ne
        graph = coo_matrix((self._ew[:ne], (self._ea[:ne], self._eb[:ne])), shape=(n, n)).tocsr()
        dist, pred, _src = dijkstra(
            graph, directed=False, indices=self._starts, min_only=True, return_predecessors=True
        )
        goals = np.asarray(self._goals)
        g = int(goals[np.argmin(dist[goals])])
        if math.isfinite(dist[g]):
            path = [g]
            while pred[path[-1]] >= 0:
                path.append(int(pred[path[-1]]))
            self._best = (float(dist[g]), path[::-1])
        self._best_nodes = n
        self._check_time += time.perf_counter() - t0

    def _state_of(self, v: int) -> ob.State:
        if self._states:
            return self._states[v]
        st = self._si.allocState()
        self._set_values(st, self._X[v])
        return st

    # --------------------------------------------------------------------------------------- construction
    def _construct(
        self, ptc: ob.PlannerTerminationCondition, *, check_solution: bool, max_iterations: int | None
    ) -> Termination:
        done = 0
        grow = True
        while True:
            if ptc():
                return "ptc"
            budget = GROW_ITERATIONS if grow else EXPAND_ITERATIONS
            if max_iterations is not None:
                budget = min(budget, max_iterations - done)
                if budget <= 0:
                    return "max_iterations"
            if grow:
                ran, why = self._grow(ptc, budget, check_solution)
            else:
                ran, why = self._expand(ptc, budget, check_solution)
            done += ran
            if why is not None:
                return why
            if self._expansion and self._n:
                grow = not grow

    def _grow(self, ptc: ob.PlannerTerminationCondition, budget: int, check: bool) -> tuple[int, Termination | None]:
        """OMPL's growRoadmap: add valid uniform samples as milestones."""
        for i in range(budget):
            if ptc():
                return i, "ptc"
            x = self._sample_valid(ptc)
            if x is None:
                return i, "ptc"
            self._grow_it += 1
            self._add_milestone(x)
            if check and self._solution_check():
                return i + 1, "solved"
        return budget, None

    def _expand(self, ptc: ob.PlannerTerminationCondition, budget: int, check: bool) -> tuple[int, Termination | None]:
        """OMPL's expandRoadmap: random bounce motions from nodes that failed many connection attempts."""
        n = self._n
        att = self._att[:n]
        weights = (att - self._succ[:n]) / att
        cum = np.cumsum(weights)
        total = float(cum[-1])
        if total <= 0.0:
            return 0, None
        rng = self._rng_expand
        for i in range(budget):
            if ptc():
                return i, "ptc"
            self._expand_it += 1
            v = min(int(np.searchsorted(cum, rng.random() * total, side="right")), n - 1)
            targets = rng.uniform(self._low, self._high, size=(MAX_RANDOM_BOUNCE_STEPS, self._dof))
            bounce: list[np.ndarray] = []
            prev = self._X[v]
            for target in targets:
                reached = self._bounce_step(prev, target)
                if reached is not None:
                    bounce.append(reached)
                    prev = reached
            if not bounce:
                continue
            last = self._add_milestone(bounce[-1])
            for x in bounce[:-1]:
                m = self._add_node(x)
                self._add_edge(v, m)
                v = m
            if len(bounce) > 1 or self._find(v) != self._find(last):
                self._add_edge(v, last)
            if check and self._solution_check():
                return i + 1, "solved"
        return budget, None

    def _solution_check(self) -> bool:
        t0 = time.perf_counter()
        saved = self._check_time
        done = self._check_solution()
        # _update_best adds its own time; count the whole check once.
        self._check_time = saved + (time.perf_counter() - t0)
        return done

    def _sample_valid(self, ptc: ob.PlannerTerminationCondition) -> np.ndarray | None:
        """The next valid uniform sample, or None on ptc. The stream of uniform samples is the same with and
        without valid_fn (batches of SAMPLE_BATCH from the same Generator)."""
        valid_fn = self._valid_fn
        tries = 0
        while True:
            if self._sample_pos >= len(self._sample_buf):
                batch = self._rng.uniform(self._low, self._high, size=(SAMPLE_BATCH, self._dof))
                self._samples += SAMPLE_BATCH
                if valid_fn is not None:
                    ok = np.asarray(valid_fn(batch), dtype=bool).reshape(-1)
                    if ok.shape != (SAMPLE_BATCH,):
                        raise PlanningError(f"valid_fn must return ({SAMPLE_BATCH},) booleans, got shape {ok.shape}")
                    self._sample_buf = batch[ok]
                else:
                    self._sample_buf = batch
                self._sample_pos = 0
                if valid_fn is not None and not len(self._sample_buf) and ptc():
                    return None
                continue
            x = self._sample_buf[self._sample_pos]
            self._sample_pos += 1
            if valid_fn is not None or self._is_valid(x):
                return x.copy()
            tries += 1
            if tries % self._ptc_check_every == 0 and ptc():
                return None

    def _is_valid(self, x: np.ndarray) -> bool:
        self._set_values(self._scratch, x)
        return bool(self._si.isValid(self._scratch))

    def _check_motion(self, a: int, b: int) -> bool:
        """Motion from node a to node b."""
        self._motion_checks += 1
        if self._motion_fn is not None:
            return bool(self._motion_fn(self._X[a], self._X[b]))
        return bool(self._si.checkMotion(self._states[a], self._states[b]))

    def _check_motion_x(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Motion between two states given as arrays."""
        self._motion_checks += 1
        if self._motion_fn is not None:
            return bool(self._motion_fn(a, b))
        self._set_values(self._work, a)
        self._set_values(self._scratch, b)
        return bool(self._si.checkMotion(self._work, self._scratch))

    def _bounce_step(self, a: np.ndarray, target: np.ndarray) -> np.ndarray | None:
        """Where a straight motion a -> target ends: target if it is valid, else the last valid state along it
        (at the validity-checking resolution), or None if not even the first step is valid."""
        if self._check_motion_x(a, target):
            return target.copy()
        delta = target - a
        n = math.ceil(math.sqrt(float(delta @ delta)) / self._resolution)
        if n <= 1:
            return None
        pts = a + delta * (np.arange(1, n + 1) / n)[:, None]
        if self._valid_fn is not None:
            ok = np.asarray(self._valid_fn(pts), dtype=bool).reshape(-1)
            bad = np.flatnonzero(~ok)
            first_bad = int(bad[0]) if len(bad) else n - 1
        else:
            first_bad = n - 1
            for i in range(n):
                if not self._is_valid(pts[i]):
                    first_bad = i
                    break
        if first_bad == 0:
            return None
        reached = pts[first_bad - 1]
        # Re-check with the motion checker so that the edge passes the same test as every other edge.
        return reached.copy() if self._check_motion_x(a, reached) else None

    def _add_node(self, x: np.ndarray) -> int:
        n = self._n
        if n == len(self._X):
            self._X = np.concatenate([self._X, np.empty_like(self._X)])
            self._att = np.concatenate([self._att, np.zeros_like(self._att)])
            self._succ = np.concatenate([self._succ, np.zeros_like(self._succ)])
        self._X[n] = x
        self._att[n] = 1
        self._succ[n] = 0
        self._n = n + 1
        self._uf.append(n)
        self._components += 1
        if self._motion_fn is None:
            st = self._si.allocState()
            self._set_values(st, x)
            self._states.append(st)
        return n

    def _add_edge(self, a: int, b: int, w: float | None = None) -> None:
        e = self._ne
        if e == len(self._ea):
            self._ea = np.concatenate([self._ea, np.empty_like(self._ea)])
            self._eb = np.concatenate([self._eb, np.empty_like(self._eb)])
            self._ew = np.concatenate([self._ew, np.empty_like(self._ew)])
        self._ea[e] = a
        self._eb[e] = b
        self._ew[e] = float(np.linalg.norm(self._X[a] - self._X[b])) if w is None else w
        self._ne = e + 1
        if self._union(a, b):
            self._components -= 1

    def _add_milestone(self, x: np.ndarray) -> int:
        """OMPL's addMilestone: a new node, connected to the connection strategy's nearest neighbours."""
        m = self._add_node(x)
        self._milestones += 1
        k = self.neighbors_for(m + 1)
        self._last_k = k
        if not k:
            return m
        att, succ = self._att, self._succ
        for j, dj in zip(*k_nearest(self._X[:m], self._X[m], k), strict=True):
            att[m] += 1
            att[j] += 1
            self._attempts_total += 1
            if self._check_motion(j, m):
                succ[m] += 1
                succ[j] += 1
                self._add_edge(j, m, dj)
        return m


class PRMstar(PRM):
    """PRM* (OMPL's ``PRMstar``: PRM with KStarStrategy, k(n) = ceil(e (1 + 1/d) log n)) as a single-threaded
    Python OMPL planner. With ``stop_on_first_solution=False`` and no objective threshold it keeps growing
    (and shortening its path) until ``ptc``, like OMPL's."""

    _star = True
    _name = "PRMstar"

    def __init__(
        self,
        si: ob.SpaceInformation,
        *,
        max_nearest_neighbors: int | None = None,
        stop_on_first_solution: bool = True,
        seed: int | None = None,
        valid_fn: ValidFn | None = None,
        motion_fn: MotionFn | None = None,
        expansion: bool = True,
        name: str | None = None,
    ) -> None:
        super().__init__(
            si,
            max_nearest_neighbors=max_nearest_neighbors,
            stop_on_first_solution=stop_on_first_solution,
            seed=seed,
            valid_fn=valid_fn,
            motion_fn=motion_fn,
            expansion=expansion,
            name=name,
        )
