r"""AORRTC, written in Python on OMPL's ``Planner`` API (OMPL 2.0.1's C++ AORRTC is broken, see below).

Wilson, Thomason, Kingston & Gammell, "AORRTC: Almost-surely asymptotically optimal planning with
RRT-Connect", IEEE RA-L 10(12) 2025. This follows OMPL's ``src/ompl/geometric/planners/rrt/src/AORRTC.cpp``
(the outer loop) and ``AOXRRTConnect.cpp`` (one search), by the paper's first author, with their names and
defaults.

**Outer loop (AORRTC).** Run an AOX-RRT-Connect search; when it finds a path of cost :math:`c` better than
the best :math:`c_{best}`, keep it, shorten it with OMPL's ``PathSimplifier`` and start a new search bounded
by the new :math:`c_{best}`. A search that reaches ``max_internal_vertices`` tree vertices or
``max_internal_samples`` samples without a path is restarted with both limits raised by their initial value
(probabilistic completeness); a search that finds one resets them.

**One search (AOX-RRT-Connect).** RRT-Connect (a start tree and a goal tree, extended in turn by at most
``range``, each new vertex greedily connected from the other tree) in the state space augmented with cost.
Without a solution it is plain RRT-Connect. With one, a sample :math:`x` is drawn from the informed set of
:math:`c_{best}` (:mod:`hrieval.planning.informed`) with a cost

.. math:: c_{rand} \sim U[\hat g(x),\; c_{best} - \hat h(x)]

(:math:`\hat g`, :math:`\hat h`: straight-line distance to the nearest root of the grown and the other tree;
samples with :math:`\hat g + \hat h > c_{best}` are redrawn), and may only be joined to a vertex :math:`v`
with :math:`g(v) + \lVert v - x\rVert \le c_{rand}`; of those, the one nearest in the cost-augmented metric
:math:`\sqrt{\lVert v - x\rVert^2 + (c_{rand} - g(v))^2}` is extended. A new vertex then gets up to
``max_resample_attempts`` lower cost draws :math:`U[\hat g, g]` that look for a cheaper valid parent (cost
resampling). A connection from the other tree towards a new vertex :math:`u` has the budget
:math:`c_{best} - g(u)`, so every path a search returns costs at most :math:`c_{best}`. The first pass of a
search tries to connect the goal tree to the start itself (the straight-line check).

OMPL 2.0.1's C++ version (read from the ompl/ompl sources, confirmed on the 2.0.1 wheel; docs/planners.md):

1. ``AORRTC::solve`` loops ``do { ... } while (!ptc)`` and never asks the objective whether its cost
   threshold is met (``AOXRRTConnect::setPathCost`` even overwrites that threshold with its own best cost), so
   it always runs to the time limit: there is no first-solution mode.
2. ``AOXRRTConnect::solve``'s connect loop ``while (gsc == ADVANCED) gsc = growTree(...)`` checks neither
   ``ptc`` nor the vertex limit. Once there is a cost bound, ``findNeighbour`` can return the same vertex
   again and again (roots are accepted whatever their cost, and the cost test ``c_rand < g(v) + d`` is
   decided by rounding when an extension runs along a tight budget), so ``growTree`` re-adds the same state
   forever: ``solve()`` hangs (reproduced on E2/M2: one motion checked thousands of times).
3. Its straight-line pass takes ``addedMotion = tgi.xmotion``, which at that point is the *goal* tree's root,
   not the start: when the straight motion start-goal is free the "solution" runs from the goal back to the
   goal, ``AORRTC`` simplifies it to length 0 and returns ``INVALID_GOAL`` ("Zero-length path found"). Each
   restart repeats the pass with the next goal state.

Here: (1) ``stop_on_first_solution`` or the problem objective's ``isSatisfied`` end ``solve``, as for OMPL's
other optimizing planners; ``ptc`` is checked in every loop, the connect loop included. (2) A connection
accepts a vertex, a root included, only if it fits the budget (with a relative tolerance of 1e-9, so a
collinear extension stays admissible); no vertex fits -> TRAPPED. Each connect step then adds a vertex nearer
the target in the augmented metric than the nearest admissible vertex by more than ``range``, so the loop
ends, and ``ptc`` bounds it regardless. (3) The straight-line pass connects the
goal tree to the *start* root, so a free straight motion is the first solution, as its comment intends.

Deviations from OMPL's C++ (deliberate):

* :math:`\hat g`, :math:`\hat h` use the nearest root of a tree; OMPL uses the last root added (with several
  goal states the heuristic is then not a lower bound for the others).
* With a bound :math:`c_{best}`, goal states with :math:`\lVert x_g - x_s\rVert \ge c_{best}` do not join the goal
  tree (no better path can end there). OMPL adds them in ``GoalStates`` order; a search whose first goal is
  such a state then rejects every sample (:math:`\hat h` is measured to it) and, with its root exempt from the
  budget, loops (bug 2). When no goal is left the bound is optimal and the search waits for ``ptc``.
* One motion check per extension, from the tree vertex outwards (the space is symmetric; the checker covers
  both end states), where OMPL's goal tree calls ``isValid(new)`` and ``checkMotion(new, vertex)``.
* No approximate solutions: without a path ``solve`` returns ``TIMEOUT`` (OMPL's ``AORRTC::solve`` returns
  ``TIMEOUT`` too, although its search records an approximate path).
* When ``solve`` stops on its first solution it returns the path unsimplified (the plan pipeline simplifies
  it, timed as ``st``); OMPL simplifies inside ``solve`` also when it is about to stop, and at least once
  even after ``ptc`` (here the simplifier stops on ``ptc``).
* Sampling (``numpy.random.default_rng(seed)``, uniform in the ``RealVectorBounds`` without a bound) and
  goal order (``GoalStates`` order, cycling on across restarts as OMPL's ``GoalStates::sampleGoal`` does)
  make a run reproducible from its seed, except that ``ptc`` ends it on the wall clock.

Binding limits as for :mod:`hrieval.planning.prm`: parameters are attributes (``config``), ``stats()``
instead of ``getPlannerData``. Storage: each tree's states, costs and parents in numpy arrays grown by
doubling, brute-force nearest-vertex search (fine to the 10^4 vertices a search holds before it restarts).
Only ``RealVectorStateSpace`` (L2 distance, path-length cost) is supported.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from hrieval.errors import PlanningError
from hrieval.planning.informed import PathLengthInformedSampler
from hrieval.planning.query_states import query_states

MotionFn = Callable[[np.ndarray, np.ndarray], bool]
Termination = Literal["none", "first_solution", "objective", "ptc"]

TRAPPED, ADVANCED, REACHED = 0, 1, 2
RANGE_FRACTION = 0.2
"""OMPL's ``magic::MAX_MOTION_LENGTH_AS_SPACE_EXTENT_FRACTION``: range = 0.2 × max extent when unset."""
INFORMED_TRIES = 100
"""Attempts per informed sample (the ``maxNumberCalls`` AORRTC passes to ``allocInformedStateSampler``)."""
COST_TOLERANCE = 1e-9
"""Relative slack of the budget test g(v) + d <= c (rounding along a collinear extension)."""


@dataclass(frozen=True)
class AORRTCParameters:
    """The resolved parameters of one AORRTC planner (saved with every run)."""

    range: float
    """Maximum extension length, rad (the default: 0.2 × the space's maximum extent)."""
    stop_on_first_solution: bool
    """Return the first path (True) or improve until the objective is satisfied or ptc (False)."""
    max_resample_attempts: int
    """Cost-resampling draws per new vertex (OMPL's ``maxResampleAttempts_``)."""
    max_internal_vertices: int
    """Vertices of both trees at which a search without a path restarts; also the raise per restart."""
    max_internal_samples: int
    """Samples at which a search without a path restarts; also the raise per restart."""
    seed: int | None
    """Seed of the numpy Generator."""


@dataclass(frozen=True)
class AORRTCStats:
    """Counts and times of the last ``solve``."""

    searches: int
    """AOX-RRT-Connect searches started."""
    restarts: int
    """Searches abandoned at the vertex or sample limit without a path."""
    solutions: int
    """Paths that improved the best cost (simplified ones included)."""
    vertices: int
    """Tree vertices created over all searches."""
    samples: int
    """Informed samples drawn (including misses)."""
    motion_checks: int
    """Motion checks of extensions, connections and cost resampling."""
    initial_cost: float
    """Length of the first path (inf without one)."""
    best_cost: float
    """Length of the best path (inf without one)."""
    first_solution_time_s: float
    """Time from the start of solve to the first path (inf without one)."""
    last_termination: Termination
    """What ended the last solve."""


class _Tree:
    """One tree: states (n, dof), cost-to-root g (n,), parent index (n,; -1 at a root)."""

    def __init__(self, dof: int) -> None:
        self.X = np.empty((256, dof))
        self.g = np.empty(256)
        self.parent = np.empty(256, dtype=np.int64)
        self.n = 0
        self.roots: list[int] = []

    def add(self, x: np.ndarray, g: float, parent: int) -> int:
        n = self.n
        if n == len(self.g):
            self.X = np.concatenate([self.X, np.empty_like(self.X)])
            self.g = np.concatenate([self.g, np.empty_like(self.g)])
            self.parent = np.concatenate([self.parent, np.empty_like(self.parent)])
        self.X[n], self.g[n], self.parent[n] = x, g, parent
        if parent < 0:
            self.roots.append(n)
        self.n = n + 1
        return n

    def distances(self, x: np.ndarray) -> np.ndarray:
        diff = self.X[: self.n] - x
        d: np.ndarray = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        return d

    def root_distance(self, x: np.ndarray) -> float:
        diff = self.X[self.roots] - x
        return float(np.sqrt(np.einsum("ij,ij->i", diff, diff)).min())

    def chain(self, i: int) -> list[int]:
        """Vertex indices from i to its root."""
        out = [i]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return out


class AORRTC(ob.Planner):
    """AORRTC as a Python OMPL planner (``ss.setPlanner(AORRTC(si, seed=1))``); see the module docstring."""

    _termination: Termination
    """Why the last ``solve`` stopped."""

    def __init__(
        self,
        si: ob.SpaceInformation,
        *,
        range: float = 0.0,  # OMPL's parameter name
        stop_on_first_solution: bool = True,
        max_resample_attempts: int = 100,
        max_internal_vertices: int = 10_000,
        max_internal_samples: int = 10_000_000,
        seed: int | None = None,
        motion_fn: MotionFn | None = None,
        name: str = "AORRTC",
    ) -> None:
        super().__init__(si, name)
        if not (range >= 0.0 and math.isfinite(range)):
            raise PlanningError(f"AORRTC range must be a finite number >= 0 (0: default), got {range!r}")
        for label, value, low in (
            ("max_resample_attempts", max_resample_attempts, 0),
            ("max_internal_vertices", max_internal_vertices, 2),  # a start and a goal root
            ("max_internal_samples", max_internal_samples, 1),
        ):
            if int(value) != value or value < low:
                raise PlanningError(f"AORRTC {label} must be an integer >= {low}, got {value!r}")
        self._si = si
        self._range_setting = float(range)
        self._stop_on_first = bool(stop_on_first_solution)
        self._resample = int(max_resample_attempts)
        self._max_vertices = int(max_internal_vertices)
        self._max_samples = int(max_internal_samples)
        self._seed = seed
        self._motion_fn = motion_fn
        self._rng = np.random.default_rng(seed)
        self._range = self._range_setting
        self._reset_stats()

    # ----------------------------------------------------------------------------------------- parameters
    @property
    def config(self) -> AORRTCParameters:
        return AORRTCParameters(
            range=self._resolved_range(),
            stop_on_first_solution=self._stop_on_first,
            max_resample_attempts=self._resample,
            max_internal_vertices=self._max_vertices,
            max_internal_samples=self._max_samples,
            seed=self._seed,
        )

    def stats(self) -> AORRTCStats:
        return AORRTCStats(
            searches=self._searches,
            restarts=self._restarts,
            solutions=self._solutions,
            vertices=self._vertices,
            samples=self._samples,
            motion_checks=self._motion_checks,
            initial_cost=self._initial_cost,
            best_cost=self._best_cost,
            first_solution_time_s=self._first_time,
            last_termination=self._termination,
        )

    def clear(self) -> None:
        super().clear()
        self._reset_stats()

    # ------------------------------------------------------------------------------------ OMPL interface
    def solve(self, ptc: ob.PlannerTerminationCondition) -> ob.PlannerStatus:
        """Search, improve and restart (the module docstring) until the stop rule or ``ptc``."""
        t0 = time.perf_counter()
        self._reset_stats()
        self._ptc = ptc
        si = self._si
        space = si.getStateSpace()
        if not isinstance(space, ob.RealVectorStateSpace):
            raise PlanningError(f"AORRTC supports RealVectorStateSpace only (L2 distance), got {type(space).__name__}")
        self._dof = int(si.getStateDimension())
        self._range = self._resolved_range()
        pdef = self.getProblemDefinition()
        found = query_states(self, pdef, si)
        if found is None:
            return ob.PlannerStatus(ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE)
        starts = self._valid_arrays(found[0])
        if not len(starts):
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        goals = self._valid_arrays(found[1])
        if not len(goals):
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_GOAL)
        objective = pdef.getOptimizationObjective() if pdef.hasOptimizationObjective() else None
        bounds = space.getBounds()
        sampler = PathLengthInformedSampler(
            starts, goals, np.asarray(list(bounds.low)), np.asarray(list(bounds.high)), self._rng,
            max_tries=INFORMED_TRIES,
        )  # fmt: skip
        self._goal_cursor = 0
        vertex_limit, sample_limit = self._max_vertices, self._max_samples
        best = math.inf
        while True:
            self._searches += 1
            outcome, path = self._search(ptc, starts, goals, sampler, best, vertex_limit, sample_limit)
            if outcome == "ptc":
                self._termination = "ptc"
                break
            if outcome == "restart":
                self._restarts += 1
                vertex_limit += self._max_vertices
                sample_limit += self._max_samples
                continue
            assert path is not None  # "solved" comes with its path
            best = self._offer(pdef, path, best, t0)
            if self._done(objective, best):
                break
            best = self._offer(pdef, self._simplified(path, ptc), best, t0)
            if self._done(objective, best):
                break
            vertex_limit, sample_limit = self._max_vertices, self._max_samples
            if ptc():
                self._termination = "ptc"
                break
        self._best_cost = best
        status = ob.PlannerStatus.EXACT_SOLUTION if math.isfinite(best) else ob.PlannerStatus.TIMEOUT
        return ob.PlannerStatus(status)

    # ----------------------------------------------------------------------------------------- the search
    def _search(
        self,
        ptc: ob.PlannerTerminationCondition,
        starts: np.ndarray,
        goals: np.ndarray,
        sampler: PathLengthInformedSampler,
        best: float,
        vertex_limit: int,
        sample_limit: int,
    ) -> tuple[Literal["solved", "restart", "ptc"], np.ndarray | None]:
        """One AOX-RRT-Connect search bounded by ``best``: ("solved", (m, dof) path), ("restart", None) or
        ("ptc", None). Each pass adds a goal root while the goal tree grows, connects the other tree towards
        the vertex added last (:meth:`_connect`), and extends the tree in turn towards a sample (:meth:`_draw`)."""
        ts, tg, goals = self._trees(starts, goals, best)
        if not len(goals):  # the bound is the straight-line distance to the nearest goal: optimal
            while not ptc():
                time.sleep(1e-3)
            return "ptc", None
        goals_added, samples0, grow_start = 0, self._samples, True
        gs, added = REACHED, (ts, ts.roots[-1])  # the straight-line pass: connect the goal tree to the start
        while True:
            if ptc():
                return "ptc", None
            if ts.n + tg.n >= vertex_limit or self._samples - samples0 >= sample_limit:
                return "restart", None
            tree, other = (ts, tg) if grow_start else (tg, ts)
            goals_added += self._add_goal_root(tg, goals, goals_added)
            if gs != TRAPPED:
                outcome, path = self._connect(ptc, ts, tg, added, best)
                if outcome != "open":
                    return outcome, path
            if abs(tree.n - other.n) / tree.n < 1.0:  # OMPL's balanced RRT-Connect swap
                grow_start = not grow_start
            tree, other = (ts, tg) if grow_start else (tg, ts)
            drawn = self._draw(ptc, tree, other, sampler, best)
            if drawn is None:
                return "ptc", None
            gs, node = self._grow(tree, drawn[0], drawn[1], connecting=False, best=best)
            if gs != TRAPPED:
                added = (tree, node)

    def _trees(self, starts: np.ndarray, goals: np.ndarray, best: float) -> tuple[_Tree, _Tree, np.ndarray]:
        """A start tree with the start roots, an empty goal tree, and the goal states that may join it: only
        those that can improve on the bound ``best`` (see the module docstring)."""
        ts, tg = _Tree(self._dof), _Tree(self._dof)
        for s in starts:
            ts.add(s, 0.0, -1)
        reach = np.min(np.linalg.norm(goals[:, None, :] - starts[None, :, :], axis=2), axis=1)
        return ts, tg, goals[reach < best]

    def _add_goal_root(self, tg: _Tree, goals: np.ndarray, goals_added: int) -> int:
        """Goal roots join as the goal tree grows: add the next goal state (round robin over the searches) as
        a root of ``tg`` while the roots are fewer than half its vertices; 1 if one was added, else 0."""
        if (tg.n == 0 or goals_added < tg.n // 2) and goals_added < len(goals):
            tg.add(goals[self._goal_cursor % len(goals)], 0.0, -1)
            self._goal_cursor += 1
            return 1
        return 0

    def _connect(
        self, ptc: ob.PlannerTerminationCondition, ts: _Tree, tg: _Tree, added: tuple[_Tree, int], best: float
    ) -> tuple[Literal["solved", "ptc", "open"], np.ndarray | None]:
        """Grow the tree other than ``added``'s (tree, vertex) towards that vertex, within the budget
        ``best - g(vertex)``: ("solved", start-to-goal path) if it reaches it, ("ptc", None) if ``ptc`` ends
        the connection, ("open", None) if it is trapped."""
        at, ai = added
        to = tg if at is ts else ts
        target, budget = at.X[ai].copy(), best - at.g[ai]
        gsc, node = self._grow(to, target, budget, connecting=True, best=best)
        while gsc == ADVANCED:
            if ptc():
                return "ptc", None
            gsc, node = self._grow(to, target, budget, connecting=True, best=best)
        if gsc != REACHED:
            return "open", None
        s_i, g_i = (ai, node) if at is ts else (node, ai)
        return "solved", np.concatenate([ts.X[ts.chain(s_i)[::-1]], tg.X[tg.chain(g_i)[1:]]])

    def _draw(
        self,
        ptc: ob.PlannerTerminationCondition,
        tree: _Tree,
        other: _Tree,
        sampler: PathLengthInformedSampler,
        best: float,
    ) -> tuple[np.ndarray, float] | None:
        """A sample x of the informed set of ``best`` (redrawn while g_hat + h_hat > best) and its cost
        c_rand ~ U[g_hat, best - h_hat] (inf without a bound), g_hat and h_hat measured to ``tree``'s and
        ``other``'s roots; None if ``ptc`` ends the drawing."""
        while True:
            x = sampler.sample(best)
            self._samples += 1
            if x is not None:
                g_hat, h_hat = tree.root_distance(x), other.root_distance(x)
                c_range = best - (g_hat + h_hat)
                if c_range >= 0.0 or not math.isfinite(best):
                    break
            if ptc():
                return None
        return x, (g_hat + self._rng.random() * c_range if math.isfinite(best) else math.inf)

    def _grow(self, tree: _Tree, x: np.ndarray, cost: float, *, connecting: bool, best: float) -> tuple[int, int]:
        """Extend ``tree`` towards ``x`` with cost bound ``cost``: (TRAPPED/ADVANCED/REACHED, new vertex)."""
        n = tree.n
        d = tree.distances(x)
        bounded = math.isfinite(best)
        if bounded:
            parent = self._admissible_nearest(tree, d, cost, roots_free=not connecting)
            if parent < 0:
                return TRAPPED, -1
        else:
            parent = int(np.argmin(d))
        X, g = tree.X[:n], tree.g[:n]
        dist = float(d[parent])
        if dist > self._range:
            new = X[parent] + (x - X[parent]) * (self._range / dist)
            reach = False
        else:
            new = x.copy()
            reach = True
        if not self._motion(X[parent], new):
            return TRAPPED, -1
        if bounded and not connecting and self._resample:
            # Cost resampling: draw lower costs U[g_hat, g(new)] and move to a cheaper valid parent.
            d_new = tree.distances(new)
            g_hat = tree.root_distance(new)
            g_new = float(d_new[parent] + g[parent])
            for _ in range(self._resample):
                c_range = g_new - g_hat
                if c_range <= 0.0 or self._ptc():
                    break
                alt = self._admissible_nearest(tree, d_new, g_hat + self._rng.random() * c_range, roots_free=True)
                if alt < 0:
                    break
                g_alt = float(d_new[alt] + g[alt])
                if g_new <= g_alt or not self._motion(X[alt], new):
                    break
                parent, g_new, reach = alt, g_alt, True
        node = tree.add(new, float(np.linalg.norm(new - tree.X[parent]) + tree.g[parent]), parent)
        self._vertices += 1
        return (REACHED if reach else ADVANCED), node

    @staticmethod
    def _admissible_nearest(tree: _Tree, d: np.ndarray, cost: float, *, roots_free: bool) -> int:
        """The vertex v with g(v) + d(v) <= cost nearest in sqrt(d² + (cost - g)²), or -1 if there is none.
        ``roots_free``: roots count as admissible (for sampled costs, c_rand >= g_hat makes the nearest root so;
        OMPL exempts roots always, which loops when a connection's budget is too small)."""
        g = tree.g[: tree.n]
        ok = g + d <= cost + COST_TOLERANCE * max(1.0, abs(cost))
        if roots_free:
            ok[tree.roots] = True
        if not ok.any():
            return -1
        key = np.where(ok, d * d + (cost - g) ** 2, np.inf)
        return int(np.argmin(key))

    # --------------------------------------------------------------------------------------------- helpers
    def _offer(self, pdef: ob.ProblemDefinition, path: np.ndarray, best: float, t0: float) -> float:
        """Add ``path`` (m, dof) as a solution if it is shorter than ``best``; the new best cost."""
        cost = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        if not cost < best:
            return best
        if not math.isfinite(best):
            self._initial_cost = cost
            self._first_time = time.perf_counter() - t0
        self._solutions += 1
        self._best_cost = cost
        pdef.addSolutionPath(self._geometric(path), False, 0.0, self.getName())
        return cost

    def _done(self, objective: Any, best: float) -> bool:  # objective: an OMPL OptimizationObjective or None
        if not math.isfinite(best):
            return False
        if self._stop_on_first:
            self._termination = "first_solution"
            return True
        if objective is not None and objective.isSatisfied(ob.Cost(best)):
            self._termination = "objective"
            return True
        return False

    def _simplified(self, path: np.ndarray, ptc: ob.PlannerTerminationCondition) -> np.ndarray:
        """OMPL's PathSimplifier on ``path`` within ``ptc`` (AORRTC tightens its bound with it)."""
        geometric = self._geometric(path)
        og.PathSimplifier(self._si).simplify(geometric, ptc, False)  # not "at least once": ptc is the limit
        m = geometric.getStateCount()
        return np.array([[geometric.getState(i)[j] for j in range(self._dof)] for i in range(m)])

    def _geometric(self, path: np.ndarray) -> og.PathGeometric:
        out = og.PathGeometric(self._si)
        st = self._si.allocState()
        for row in path.tolist():
            for j, value in enumerate(row):
                st[j] = value
            out.append(st)  # append copies the state
        return out

    def _motion(self, a: np.ndarray, b: np.ndarray) -> bool:
        self._motion_checks += 1
        if self._motion_fn is not None:
            return bool(self._motion_fn(a, b))
        sa, sb = self._si.allocState(), self._si.allocState()
        for j in range(self._dof):
            sa[j], sb[j] = float(a[j]), float(b[j])
        return bool(self._si.checkMotion(sa, sb))

    def _valid_arrays(self, states: list[Any]) -> np.ndarray:  # states: ompl.base.State
        si, dof = self._si, int(self._si.getStateDimension())
        rows = [[st[j] for j in range(dof)] for st in states if si.satisfiesBounds(st) and si.isValid(st)]
        return np.asarray(rows, dtype=np.float64).reshape(-1, dof)

    def _resolved_range(self) -> float:
        if self._range_setting > 0.0:
            return self._range_setting
        return RANGE_FRACTION * float(self._si.getMaximumExtent())

    def _reset_stats(self) -> None:
        self._searches = self._restarts = self._solutions = 0
        self._vertices = self._samples = self._motion_checks = 0
        self._initial_cost = self._best_cost = self._first_time = math.inf
        self._termination = "none"
