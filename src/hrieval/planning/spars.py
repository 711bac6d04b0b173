r"""SPARS, the SPArse Roadmap Spanner, written in Python on OMPL's ``Planner`` API.

Dobson, Krontiris & Bekris, "Sparse Roadmap Spanners", WAFR 2012 / IJRR 32(1) 2013. OMPL ships SPARS in C++
but its Python bindings do not expose it, so this module re-implements it, following the structure, names
and defaults of OMPL's ``src/ompl/geometric/planners/prm/src/SPARS.cpp``.

Two graphs are grown from the same stream of valid samples:

* the **dense** graph ``D``: every sample, joined to its ``k(n) = ceil((e + e/d) log n)`` nearest neighbours
  (OMPL's ``KStarStrategy``, PRM*-like), used to measure "true" path lengths;
* the **sparse** roadmap spanner ``S``: few guards, visibility radius :math:`\Delta` (``sparse_delta``).

Each dense sample ``q`` is offered to ``S`` under four criteria, in this order (the first that fires wins;
if none fires the sample counts as a failure):

1. *coverage*: no guard within :math:`\Delta` is visible from ``q`` -> ``q`` becomes a guard;
2. *connectivity*: ``q`` sees guards of two different components of ``S`` -> ``q`` becomes a guard joined
   to them;
3. *interface*: ``q``'s two nearest guards are both visible and not adjacent -> join them directly, or
   through ``q`` when they cannot see each other;
4. *quality*: ``q`` lies on the interface (dense neighbours closer than :math:`\delta`, ``dense_delta``,
   with another representative) of guards ``v``/``v'``; for every ``v''`` adjacent to ``v`` but not to
   ``v'``, if :math:`s_{max} > t\,d_{min}` -- :math:`s_{max} = \max_x (d(x, v) + d(v, v'))/2` over the
   midpoint paths through ``v``, :math:`d_{min}` the shortest dense path from ``q`` to the interface of
   ``v``/``v''`` -- the dense path (shortcut) is added to ``S`` as QUALITY guards.

Each dense node's *representative* is its nearest visible guard; the interface lists ("interface support")
are kept up to date as guards and samples arrive. Construction stops after ``max_failures`` consecutive
failures; the paper proves that the converged ``S`` covers the free space, keeps its connectivity, and that
its paths are no longer than :math:`t \cdot c^* + 4\Delta` (asymptotic near-optimality).

Deviations from OMPL's C++ (all deliberate, none changes a criterion):

* The quality check compares, for each ``v''``, its own :math:`s_{max}` with its own :math:`d_{min}` (the
  paper's rule). OMPL's ``checkAddPath`` nests a second loop over all ``v''`` that reuses the outer
  :math:`s_{max}` and a running :math:`d_{min}`, which can pair a ``q''`` with the wrong ``v''`` (and then
  throws "Vertex has no interface neighbor").
* OMPL's ``addPathToSpanner(path, vpp, vp)`` joins the path's first state to ``v''`` and its last to ``v'``
  without a motion check; here the first state (represented by ``v'``) is joined to ``v'`` and the last to
  ``v''``, so every sparse edge is a checked motion.
* :math:`d_{min}` comes from one Dijkstra from ``q`` to the nearest interface node, cut off at
  :math:`s_{max}/t` (a longer dense path cannot violate the spanner property), instead of one A* per node.
* The dense path is shortcut greedily with ``checkMotion`` (at most ``2n`` checks, like the ``2n`` steps
  OMPL gives ``PathSimplifier::reduceVertices``) instead of OMPL's randomised ``reduceVertices``; a path
  state that already is a guard (typically the twin of ``v'``) is reused. OMPL adds a second guard at
  distance 0, which never takes over a representative, so the same interface fires again and again.
* A representative changes only when a new guard is nearer than the current one and visible, so a new
  guard re-examines just those dense nodes (and their interface neighbours) instead of every node within
  :math:`\Delta + \delta`; the representatives and interface lists come out the same.
* Solutions are checked inline after every change of the sparse graph, not by a second thread sleeping
  1 ms between checks, so ``solve`` returns on the iteration that connects start and goal.
* ``stop_on_first_solution=True`` (default) returns the first connecting path, like OMPL 1.0. OMPL 2.x
  instead keeps building until the problem's optimisation objective is satisfied -- never, for the default
  path-length objective with threshold 0 -- i.e. until ``ptc`` or ``max_failures``; that is how MoveIt
  runs SPARS (and why the paper reports ~10 s, its whole time budget). Pass ``False`` for that behaviour.
* A failure limit reached without a solution returns ``INFEASIBLE`` (the converged roadmap does not connect
  start and goal) rather than OMPL's ``TIMEOUT``; ``stats().last_termination`` says which rule stopped.

Sampling: ``sampler="ompl"`` uses ``si.allocStateSampler()``, which honours custom samplers but draws from
OMPL's process-wide RNG; that RNG can only be seeded by ``ompl.util.RNG.setSeed`` *before* OMPL creates its
first RNG (later calls log "Random number generation already started" and change nothing), so per-planner
seeds are impossible with it. ``sampler="numpy"`` draws uniformly inside the ``RealVectorBounds`` (the same
distribution as OMPL's ``RealVectorStateSampler::sampleUniform``) from ``numpy.random.default_rng(seed)``.
``"auto"`` (default) means ``"numpy"`` when a seed is given and ``"ompl"`` otherwise. With the numpy sampler
and a deterministic validity checker a run is reproducible from its seed.

About ``dense_delta``: interfaces exist only where dense samples lie closer than :math:`\delta`, so with
the default 0.001 of the extent the quality criterion needs a very dense graph and rarely fires. Raising it
makes quality paths fire early, but each one puts guards on an interface, which creates new interfaces: in
2-D at 0.01 of the extent and above the spanner keeps growing towards the size of the dense graph. That is
the criterion as published (and as in OMPL), not a bookkeeping error; the tests check the bookkeeping
against a recomputation from scratch.

Binding limits met: ``Planner.params()`` cannot be returned to Python (``ParamSet`` is not bound), so the
parameters are Python attributes (``config``); ``getPlannerData`` cannot be overridden (nanobind aborts
when C++ calls the override), so ``ss.getPlannerData`` sees an empty graph -- use ``sparse_states`` /
``sparse_edges``; OMPL's ``Planner::clearQuery`` calls ``clear()``, so ``clearQuery`` here does not call it.

Storage: states as (M, dof) float64 arrays grown by doubling; nearest-neighbour and radius queries are
brute-force numpy over all nodes (fine to ~20k nodes); adjacency as one ``dict`` per node. Edges are checked
with one ``si.checkMotion(a, b)`` per edge, states with ``si.isValid``. Only ``RealVectorStateSpace`` (L2
distance) is supported. The roadmap persists across ``solve`` calls (multi-query); start and goal states are
added as guards, as OMPL does, and stay in the roadmap after ``clearQuery``.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numpy as np
from ompl import base as ob

from hrieval.errors import PlanningError
from hrieval.planning.query_states import OmplStatus
from hrieval.planning.roadmap import RoadmapPlanner, k_nearest

SamplerKind = Literal["auto", "numpy", "ompl"]
Termination = Literal["none", "solved", "ptc", "max_failures", "max_iterations"]

_SAMPLE_BATCH = 256
"""Uniform samples drawn per call to the numpy Generator (amortises its call overhead)."""

# Binding hazard: ProblemDefinition.getStartState(i) hands Python an *owning* wrapper of the problem's own
# state, so the state is freed with the wrapper and the next read crashes (and keeping the wrapper alive
# crashes once the problem is destroyed). Start states are read through PlannerInputStates.nextStart(),
# which returns a non-owning reference (and, like OMPL, skips states out of bounds or invalid).


class GuardType(IntEnum):
    """Why a sparse node was added (OMPL's ``SPARS::GuardType``)."""

    START = 0
    GOAL = 1
    COVERAGE = 2
    CONNECTIVITY = 3
    INTERFACE = 4
    QUALITY = 5


@dataclass(frozen=True)
class SparsConfig:
    """The resolved parameters of one SPARS planner (saved with every run)."""

    stretch_factor: float
    """t > 1: sparse paths may be up to t times the dense path (plus 4 sparse_delta)."""
    sparse_delta_fraction: float
    """Guard visibility radius as a fraction of the space's maximum extent."""
    dense_delta_fraction: float
    """Interface radius as a fraction of the space's maximum extent."""
    max_failures: int
    """Consecutive samples that add nothing before construction stops."""
    seed: int | None
    """Seed of the numpy Generator (used by the numpy sampler)."""
    sampler: Literal["numpy", "ompl"]
    """Where samples come from (see the module docstring)."""
    stop_on_first_solution: bool
    """Return on the first start-goal connection (True) or build on until ptc / max_failures (False)."""


@dataclass(frozen=True)
class SparsStats:
    """A snapshot of the roadmap and of the time spent building and querying it."""

    sparse_nodes: int
    """Guards in the sparse roadmap spanner."""
    sparse_edges: int
    """Undirected edges of the sparse roadmap spanner."""
    sparse_components: int
    """Connected components of the sparse roadmap spanner."""
    dense_nodes: int
    """Samples in the dense graph."""
    dense_edges: int
    """Undirected edges of the dense graph."""
    guards_by_type: dict[str, int]
    """Guard count per GuardType name."""
    additions_by_criterion: dict[str, int]
    """Samples that changed the spanner, per criterion (an interface edge adds no guard but counts)."""
    iterations: int
    """Samples processed since the last clear()."""
    consecutive_failures: int
    """Current run of samples that added nothing."""
    construction_time_s: float
    """Total time spent sampling and growing the graphs since the last clear()."""
    query_time_s: float
    """Total time spent adding query states and extracting solutions since the last clear()."""
    last_construction_time_s: float
    """Construction time of the last solve() or construct_roadmap()."""
    last_query_time_s: float
    """Query time of the last solve()."""
    last_termination: Termination
    """Which rule ended the last construction."""


class SPARS(RoadmapPlanner):
    """Sparse Roadmap Spanner (Dobson, Krontiris & Bekris 2013) as a Python OMPL planner.

    Use it like any OMPL planner (``ss.setPlanner(SPARS(ss.getSpaceInformation()))``). See the module
    docstring for the algorithm and how it differs from OMPL's C++ version.
    """

    _dX: np.ndarray  # (capacity, dof) dense samples, the first _nd in use
    _sX: np.ndarray  # (capacity, dof) guards, the first _ns in use

    _name = "SPARS"

    def __init__(
        self,
        si: ob.SpaceInformation,
        *,
        stretch_factor: float = 3.0,
        sparse_delta_fraction: float = 0.25,
        dense_delta_fraction: float = 0.001,
        max_failures: int = 1000,
        seed: int | None = None,
        sampler: SamplerKind = "auto",
        stop_on_first_solution: bool = True,
        name: str = "SPARS",
    ) -> None:
        super().__init__(si, name)
        if not stretch_factor > 1.0:
            raise PlanningError(f"SPARS stretch_factor must be > 1 (valid: (1, inf)), got {stretch_factor!r}")
        for label, value in (
            ("sparse_delta_fraction", sparse_delta_fraction),
            ("dense_delta_fraction", dense_delta_fraction),
        ):
            if not 0.0 < value <= 1.0:
                raise PlanningError(f"SPARS {label} must be in (0, 1], got {value!r}")
        if int(max_failures) != max_failures or max_failures < 1:
            raise PlanningError(f"SPARS max_failures must be an integer >= 1, got {max_failures!r}")
        if sampler not in ("auto", "numpy", "ompl"):
            raise PlanningError(f"unknown SPARS sampler {sampler!r}; valid samplers: auto, numpy, ompl")
        resolved: Literal["numpy", "ompl"] = ("numpy" if seed is not None else "ompl") if sampler == "auto" else sampler
        self._t = float(stretch_factor)
        self._sparse_fraction = float(sparse_delta_fraction)
        self._dense_fraction = float(dense_delta_fraction)
        self._max_failures = int(max_failures)
        self._seed = seed
        self._sampler_kind = resolved
        self._stop_on_first = bool(stop_on_first_solution)
        self._rng = np.random.default_rng(seed)
        self._reset_roadmap()
        self._reset_query()

    # ----------------------------------------------------------------------------------------- parameters
    @property
    def config(self) -> SparsConfig:
        """The resolved parameters."""
        return SparsConfig(
            stretch_factor=self._t,
            sparse_delta_fraction=self._sparse_fraction,
            dense_delta_fraction=self._dense_fraction,
            max_failures=self._max_failures,
            seed=self._seed,
            sampler=self._sampler_kind,
            stop_on_first_solution=self._stop_on_first,
        )

    @property
    def stretch_factor(self) -> float:
        """t, the allowed stretch of sparse paths over dense paths."""
        return self._t

    @property
    def max_failures(self) -> int:
        """Consecutive non-adding samples that end construction."""
        return self._max_failures

    @property
    def sparse_delta(self) -> float:
        """Delta, the guard visibility radius (state-space units; needs a set-up SpaceInformation)."""
        self._ensure_setup()
        return self._delta

    @property
    def dense_delta(self) -> float:
        """delta, the interface radius (state-space units; needs a set-up SpaceInformation)."""
        self._ensure_setup()
        return self._ddelta

    # ------------------------------------------------------------------------------------------ read-outs
    @property
    def sparse_node_count(self) -> int:
        """Guards in the sparse roadmap."""
        return self._ns

    @property
    def construction_time_s(self) -> float:
        """Total construction time since the last clear()."""
        return self._t_construct

    @property
    def query_time_s(self) -> float:
        """Total query time since the last clear()."""
        return self._t_query

    def stats(self) -> SparsStats:
        """A snapshot of sizes and times."""
        kinds = np.bincount(np.asarray(self._s_kind, dtype=np.int64), minlength=len(GuardType))
        roots = {self._find(v) for v in range(self._ns)}
        return SparsStats(
            sparse_nodes=self._ns,
            sparse_edges=self._s_edges,
            sparse_components=len(roots),
            dense_nodes=self._nd,
            dense_edges=self._d_edges,
            guards_by_type={g.name: int(kinds[g]) for g in GuardType},
            additions_by_criterion=dict(self._added),
            iterations=self._iterations,
            consecutive_failures=self._failures,
            **self._time_stats(),
        )

    def sparse_states(self) -> np.ndarray:
        """(N, dof) float64 copy of the guards' states."""
        return self._sX[: self._ns].copy()

    def sparse_edges(self) -> np.ndarray:
        """(E, 2) int64 guard index pairs (i < j) of the sparse edges."""
        pairs = [(a, b) for a, nbrs in enumerate(self._s_adj) for b in nbrs if a < b]
        return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)

    def sparse_guard_types(self) -> np.ndarray:
        """(N,) int64 GuardType of each guard."""
        return np.asarray(self._s_kind, dtype=np.int64)

    def dense_states(self) -> np.ndarray:
        """(M, dof) float64 copy of the dense samples."""
        return self._dX[: self._nd].copy()

    def representatives(self) -> np.ndarray:
        """(M,) int64 copy: the representative guard (sparse node) of each dense sample, -1 for none."""
        return self._rep[: self._nd].copy()

    def dense_neighbours(self) -> list[list[int]]:
        """Per dense sample, the dense samples closer than ``dense_delta`` (a copy)."""
        return [list(close) for close in self._d_close[: self._nd]]

    def interface_support(self) -> dict[tuple[int, int], set[int]]:
        """(guard v, guard v'') -> the dense samples represented by v next to one represented by v'' (a copy;
        the bookkeeping the interface and quality criteria read)."""
        return {k: set(v) for k, v in self._iface.items()}

    # ------------------------------------------------------------------------------------ OMPL interface
    def construct_roadmap(
        self, ptc: ob.PlannerTerminationCondition | float, *, max_iterations: int | None = None
    ) -> SparsStats:
        """Grow the roadmap without a query until ``max_failures`` consecutive failures, ``ptc`` (or a time
        limit in seconds) or ``max_iterations`` samples (OMPL's ``constructRoadmap(ptc, true)``).

        The failure count carries over from an interrupted call, so construction can be run in batches; it
        restarts from zero (as in OMPL) only after a call that ended on ``max_failures``."""
        stats: SparsStats = super().construct_roadmap(ptc, max_iterations=max_iterations)
        return stats

    # --------------------------------------------------------------------------- RoadmapPlanner hooks
    def _before_construct(self) -> None:
        if self._last_termination == "max_failures":
            self._failures = 0

    def _begin_search(self, pdef: ob.ProblemDefinition) -> None:
        super()._begin_search(pdef)
        self._best_version = -1

    def _before_growing(self) -> None:
        self._failures = 0

    def _unsolved_status(self) -> OmplStatus:
        if self._last_termination == "max_failures":
            return ob.PlannerStatus.INFEASIBLE
        return ob.PlannerStatus.TIMEOUT

    def _path_state(self, v: int) -> ob.State:
        return self._s_states[v]

    def _query_vertices(self, states: list[ob.State], *, goal: bool) -> list[int]:
        return self._query_guards(states, GuardType.GOAL if goal else GuardType.START)

    # ---------------------------------------------------------------------------------------------- setup
    def _setup_roadmap(self, extent: float) -> None:
        self._delta = self._sparse_fraction * extent
        self._ddelta = self._dense_fraction * extent
        self._ompl_sampler = self._si.allocStateSampler() if self._sampler_kind == "ompl" else None
        self._sample_buf = np.empty((0, self._dof))
        self._sample_pos = 0
        if self._dX.shape[1] != self._dof:
            self._dX = np.empty((64, self._dof))
            self._sX = np.empty((64, self._dof))

    def _reset_roadmap(self) -> None:
        dof = getattr(self, "_dof", 1)
        self._dX = np.empty((64, dof))
        self._nd = 0
        self._d_states: list[ob.State] = []
        self._d_adj: list[dict[int, float]] = []
        self._d_close: list[list[int]] = []  # dense neighbours closer than dense_delta
        self._d_edges = 0
        self._rep = np.full(64, -1, dtype=np.int64)  # representative guard of each dense node, -1: none
        self._d_guard = np.full(64, -1, dtype=np.int64)  # the guard made from each dense node, -1: none
        self._iface_rec: list[tuple[int, tuple[int, ...]]] = []  # (rep, other reps) as last recorded
        self._iface: dict[tuple[int, int], set[int]] = {}  # (v, v'') -> dense q, rep v, next to rep v''
        self._sX = np.empty((64, dof))
        self._ns = 0
        self._s_states: list[ob.State] = []
        self._s_adj: list[dict[int, float]] = []
        self._s_kind: list[int] = []
        self._s_edges = 0
        self._uf: list[int] = []
        self._failures = 0
        self._iterations = 0
        self._added = dict.fromkeys(("coverage", "connectivity", "interface", "quality"), 0)
        self._reset_times()
        self._sparse_version = 0

    def _reset_query(self) -> None:
        super()._reset_query()
        self._query_guard: dict[tuple[int, tuple[float, ...]], int] = {}
        self._best_version = -1

    # ---------------------------------------------------------------------------------------------- query
    def _query_guards(self, states: list[ob.State], kind: GuardType) -> list[int]:
        out: list[int] = []
        si = self._si
        for st in states:
            x = self._values(st)
            key = (int(kind), tuple(x.tolist()))
            if key in self._query_guard:
                out.append(self._query_guard[key])
                continue
            if not (si.satisfiesBounds(st) and si.isValid(st)):
                continue
            own = si.cloneState(st)
            q, _nbrs, _vis = self._add_milestone(x, own)
            v = self._add_guard(q, kind)
            self._query_guard[key] = v
            out.append(v)
        return out

    def _check_solution(self) -> bool:
        """True when construction may stop: start and goal connected (and the objective, if any, met)."""
        t0 = time.perf_counter()
        try:
            if self._best_version == self._sparse_version:
                return False
            self._best_version = self._sparse_version
            for s in self._starts:
                rs = self._find(s)
                for g in self._goals:
                    if self._find(g) != rs:
                        continue
                    found = self._sparse_astar(s, g)
                    if found is not None and (self._best is None or found[0] < self._best[0]):
                        self._best = found
            if self._best is None:
                return False
            if self._stop_on_first:
                return True
            if self._objective is None:
                return False
            return self._objective_met()
        finally:
            self._check_time += time.perf_counter() - t0

    def _sparse_astar(self, s: int, g: int) -> tuple[float, list[int]] | None:
        """Shortest sparse path s -> g (A* with the straight-line heuristic); (length, guard indices)."""
        X = self._sX
        goal_x = X[g]
        dist = {s: 0.0}
        prev: dict[int, int] = {}
        heap = [(float(np.linalg.norm(X[s] - goal_x)), 0.0, s)]
        closed: set[int] = set()
        while heap:
            _f, d, u = heapq.heappop(heap)
            if u in closed:
                continue
            if u == g:
                path = [u]
                while u in prev:
                    u = prev[u]
                    path.append(u)
                return d, path[::-1]
            closed.add(u)
            for w, wt in self._s_adj[u].items():
                nd = d + wt
                if nd < dist.get(w, math.inf):
                    dist[w] = nd
                    prev[w] = u
                    heapq.heappush(heap, (nd + float(np.linalg.norm(X[w] - goal_x)), nd, w))
        return None

    # --------------------------------------------------------------------------------------- construction
    def _construct(
        self, ptc: ob.PlannerTerminationCondition, *, check_solution: bool, max_iterations: int | None
    ) -> Termination:
        done = 0
        while True:
            if ptc():
                return "ptc"
            if self._failures >= self._max_failures:
                return "max_failures"
            if max_iterations is not None and done >= max_iterations:
                return "max_iterations"
            sample = self._sample_valid(ptc)
            if sample is None:
                return "ptc"
            self._iterations += 1
            done += 1
            self._step(*sample)
            if check_solution and self._check_solution():
                return "solved"

    def _sample_valid(self, ptc: ob.PlannerTerminationCondition) -> tuple[np.ndarray, ob.State] | None:
        """A valid sample as (dof,) float64 and an OMPL state the caller now owns; None on ptc."""
        si = self._si
        work = self._work
        dof = self._dof
        tries = 0
        while True:
            if self._ompl_sampler is not None:
                self._ompl_sampler.sampleUniform(work)
                x = self._values(work)
            else:
                if self._sample_pos >= len(self._sample_buf):
                    self._sample_buf = self._rng.uniform(self._low, self._high, size=(_SAMPLE_BATCH, dof))
                    self._sample_pos = 0
                x = self._sample_buf[self._sample_pos]
                self._sample_pos += 1
                self._set_values(work, x)
            if si.isValid(work):
                self._work = si.allocState()
                return x.copy(), work
            tries += 1
            if tries % self._ptc_check_every == 0 and ptc():
                return None

    def _step(self, x: np.ndarray, st: ob.State) -> None:
        """Offer one valid sample to the dense graph, then to the spanner under the four criteria."""
        q, nbrs, vis = self._add_milestone(x, st)
        if not vis:  # coverage
            self._add_guard(q, GuardType.COVERAGE)
            self._added["coverage"] += 1
            return
        if self._check_connectivity(q, vis):
            return
        if self._check_interface(q, nbrs, vis):
            return
        neigh = self._interface_neighbourhood(q)
        if not neigh or not self._check_quality(q, neigh):
            self._failures += 1

    def _add_milestone(self, x: np.ndarray, st: ob.State) -> tuple[int, list[int], list[int]]:
        """Add a dense node joined to its k nearest neighbours; set its representative and interfaces.

        Returns the node, the guards within sparse_delta (nearest first) and those of them it can see."""
        check = self._si.checkMotion
        n = self._nd
        if n == len(self._dX):
            self._dX = np.concatenate([self._dX, np.empty_like(self._dX)])
            grown = np.full(len(self._rep), -1, dtype=np.int64)
            self._rep = np.concatenate([self._rep, grown])
            self._d_guard = np.concatenate([self._d_guard, grown])
        self._dX[n] = x
        self._nd = n + 1
        self._d_states.append(st)
        adj: dict[int, float] = {}
        close: list[int] = []
        self._d_adj.append(adj)
        self._d_close.append(close)
        self._iface_rec.append((-1, ()))
        if n:
            # OMPL counts its internal query vertex and the new milestone in n.
            k = min(n, math.ceil(self._k_const * math.log(n + 2)))
            for j, dj in zip(*k_nearest(self._dX[:n], x, k), strict=True):
                if check(st, self._d_states[j]):
                    adj[j] = dj
                    self._d_adj[j][n] = dj
                    self._d_edges += 1
                    if dj < self._ddelta:
                        close.append(j)
                        self._d_close[j].append(n)
        nbrs = self._sparse_near(x)
        vis = [v for v in nbrs if check(st, self._s_states[v])]
        self._rep[n] = vis[0] if vis else -1
        self._refresh_interfaces(n)
        rep_n = self._rep[n]
        for qp in close:
            if self._rep[qp] != rep_n:
                self._refresh_interfaces(qp)
        return n, nbrs, vis

    def _sparse_near(self, x: np.ndarray) -> list[int]:
        """Guards within sparse_delta of x, nearest first."""
        if not self._ns:
            return []
        diff = self._sX[: self._ns] - x
        d2 = np.einsum("ij,ij->i", diff, diff)
        idx = np.flatnonzero(d2 <= self._delta * self._delta)
        near: list[int] = idx[np.argsort(d2[idx], kind="stable")].tolist()
        return near

    def _add_guard(self, q: int, kind: GuardType) -> int:
        """Make dense node q a guard; update the representatives it takes over; reset the failures."""
        v = self._ns
        if v == len(self._sX):
            self._sX = np.concatenate([self._sX, np.empty_like(self._sX)])
        self._sX[v] = self._dX[q]
        self._ns = v + 1
        self._d_guard[q] = v
        self._s_states.append(self._d_states[q])
        self._s_adj.append({})
        self._s_kind.append(int(kind))
        self._uf.append(v)
        self._sparse_version += 1
        self._update_representatives(v)
        self._failures = 0
        return v

    def _update_representatives(self, v: int) -> None:
        """Dense nodes within sparse_delta that see v and are closer to it than to their representative
        switch to v (OMPL re-scans all nodes within sparse_delta + dense_delta; this gives the same lists)."""
        n = self._nd
        xv = self._sX[v]
        diff = self._dX[:n] - xv
        d2 = np.einsum("ij,ij->i", diff, diff)
        cand = np.flatnonzero(d2 <= self._delta * self._delta)
        if not len(cand):
            return
        reps = self._rep[cand]
        cur = np.full(len(cand), np.inf)
        has = reps >= 0
        if has.any():
            dr = self._dX[cand[has]] - self._sX[reps[has]]
            cur[has] = np.einsum("ij,ij->i", dr, dr)
        better = cand[d2[cand] < cur]
        check = self._si.checkMotion
        sv = self._s_states[v]
        changed = [q for q in better.tolist() if check(self._d_states[q], sv)]
        if not changed:
            return
        self._rep[changed] = v
        affected = set(changed)
        for q in changed:
            affected.update(self._d_close[q])
        for q in sorted(affected):
            self._refresh_interfaces(q)

    def _refresh_interfaces(self, q: int) -> None:
        """Re-file q under (rep(q), rep(n)) for each dense neighbour n closer than dense_delta with another
        representative (OMPL's removeFromRepresentatives + addToRepresentatives)."""
        old_rep, old = self._iface_rec[q]
        for o in old:
            self._iface[(old_rep, o)].discard(q)
        r = int(self._rep[q])
        new: tuple[int, ...] = ()
        if r >= 0 and self._d_close[q]:
            others = {int(x) for x in self._rep[self._d_close[q]].tolist()}
            others.discard(r)
            others.discard(-1)
            new = tuple(sorted(others))
            for o in new:
                self._iface.setdefault((r, o), set()).add(q)
        self._iface_rec[q] = (r, new)

    def _interface_neighbourhood(self, q: int) -> list[int]:
        r = self._rep[q]
        return [n for n in self._d_close[q] if self._rep[n] != r and self._rep[n] >= 0]

    def _connect(self, a: int, b: int) -> None:
        if a == b or b in self._s_adj[a]:
            return
        w = float(np.linalg.norm(self._sX[a] - self._sX[b]))
        self._s_adj[a][b] = w
        self._s_adj[b][a] = w
        self._s_edges += 1
        self._union(a, b)
        self._sparse_version += 1

    def _check_connectivity(self, q: int, vis: list[int]) -> bool:
        """Criterion 2: q sees guards of different components -> q becomes a guard joining them."""
        roots = [self._find(v) for v in vis]
        links: list[int] = []
        for i in range(len(vis)):
            for j in range(i + 1, len(vis)):
                if roots[i] != roots[j]:
                    links += (vis[i], vis[j])
        if not links:
            return False
        g = self._add_guard(q, GuardType.CONNECTIVITY)
        for link in links:
            if link not in self._s_adj[g] and self._find(link) != self._find(g):
                self._connect(g, link)
        self._added["connectivity"] += 1
        return True

    def _check_interface(self, q: int, nbrs: list[int], vis: list[int]) -> bool:
        """Criterion 3: q's two nearest guards are visible and not adjacent -> join them (through q if they
        cannot see each other)."""
        if len(vis) < 2 or nbrs[0] != vis[0] or nbrs[1] != vis[1]:
            return False
        a, b = vis[0], vis[1]
        if b in self._s_adj[a]:
            return False
        self._added["interface"] += 1
        if self._si.checkMotion(self._s_states[a], self._s_states[b]):
            self._connect(a, b)
            self._failures = 0
            return True
        v = self._add_guard(q, GuardType.INTERFACE)
        self._connect(v, a)
        self._connect(v, b)
        return True

    def _check_quality(self, q: int, neigh: list[int]) -> bool:
        """Criterion 4 (OMPL's checkAddPath): add a dense path where the sparse one through rep(q) breaks
        the stretch factor."""
        v = int(self._rep[q])
        adj_v = self._s_adj[v]
        X = self._sX
        for vp in sorted({int(self._rep[n]) for n in neigh}):
            adj_vp = self._s_adj[vp]
            d_v_vp = float(np.linalg.norm(X[v] - X[vp]))
            for vpp in [c for c in adj_v if c != vp and c not in adj_vp]:
                path = self._stretch_path(q, v, vp, vpp, d_v_vp)
                if path is not None:
                    self._add_path_to_spanner(path, vp, vpp)
                    return True
        return False

    def _stretch_path(self, q: int, v: int, vp: int, vpp: int, d_v_vp: float) -> list[int] | None:
        """The dense path (interface node of ``vp``, ..., interface node of ``vpp``) through ``q`` that the
        spanner lacks when the sparse path vp - v - vpp (v = rep(q), ``d_v_vp`` = |v - vp|) is more than the
        stretch factor longer than the dense one; None if the spanner is good enough there."""
        targets = self._iface.get((v, vpp))
        if not targets:
            return None
        adj_v, adj_vp = self._s_adj[v], self._s_adj[vp]
        X = self._sX
        xs = [cx for cx in self._s_adj[vpp] if cx in adj_v and cx not in adj_vp and self._iface.get((vpp, cx))]
        xs.append(vpp)
        s_max = max((float(np.linalg.norm(X[x] - X[v])) + d_v_vp) / 2.0 for x in xs)
        if q in targets:
            d_min, dense_path = 0.0, [q]
        else:
            found = self._dense_shortest(q, targets, s_max / self._t)
            if found is None:
                return None
            d_min, dense_path = found
        if not s_max > self._t * d_min:
            return None
        na = self._interface_neighbour(q, vp)
        nb = self._interface_neighbour(dense_path[-1], vpp)
        if na is None or nb is None:  # cannot happen with consistent interface lists
            return None
        return [na, *dense_path, nb]

    def _interface_neighbour(self, q: int, rep: int) -> int | None:
        for n in self._d_close[q]:
            if self._rep[n] == rep:
                return n
        return None

    def _dense_shortest(self, src: int, targets: set[int], cutoff: float) -> tuple[float, list[int]] | None:
        """Dijkstra on the dense graph from src to its nearest node in targets, if nearer than cutoff."""
        dist = {src: 0.0}
        prev: dict[int, int] = {}
        heap = [(0.0, src)]
        closed: set[int] = set()
        while heap:
            d, u = heapq.heappop(heap)
            if d >= cutoff:
                return None
            if u in closed:
                continue
            if u in targets:
                path = [u]
                while u in prev:
                    u = prev[u]
                    path.append(u)
                return d, path[::-1]
            closed.add(u)
            for w, wt in self._d_adj[u].items():
                nd = d + wt
                if nd < cutoff and nd < dist.get(w, math.inf):
                    dist[w] = nd
                    prev[w] = u
                    heapq.heappush(heap, (nd, w))
        return None

    def _add_path_to_spanner(self, dense_path: list[int], vp: int, vpp: int) -> None:
        """Shortcut the dense path and add its states as QUALITY guards chained from v' to v''."""
        check = self._si.checkMotion
        S = self._d_states
        path = [dense_path[0]]
        for n in dense_path[1:]:
            if n != path[-1]:
                path.append(n)
        reduced = [path[0]]
        budget = 2 * len(path)
        i = 0
        while i < len(path) - 1:
            j = len(path) - 1
            while j > i + 1 and budget > 0:
                budget -= 1
                if check(S[path[i]], S[path[j]]):
                    break
                j -= 1
            else:
                j = i + 1
            reduced.append(path[j])
            i = j
        previous = vp
        for n in reduced:
            # A dense node that already is a guard (e.g. the twin of v') is reused, not duplicated: a second
            # guard at distance 0 would never take over any representative and the interface would fire
            # again forever (OMPL adds the duplicate).
            g = int(self._d_guard[n])
            if g < 0:
                g = self._add_guard(n, GuardType.QUALITY)
            self._connect(previous, g)
            previous = g
        self._connect(previous, vpp)
        self._added["quality"] += 1
