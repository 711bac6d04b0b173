"""The OMPL backend. ``ompl`` is imported only inside :mod:`hrieval.planning`: here, in the planners written
on its ``Planner`` API (``roadmap``, ``prm``, ``spars``, ``aorrtc``) and in ``query_states``.

One :class:`PlanningContext` per (robot, world): a ``RealVectorStateSpace`` of the robot's active joints
bounded by their limits, a state validity checker and a *batched* motion validator on the
:class:`CollisionChecker`, and the planners of :mod:`hrieval.planning.configs` (SPARS, PRM, PRMstar and
AORRTC from :mod:`hrieval.planning.spars`, ``prm`` and ``aorrtc``).

A plan follows MoveIt's OMPL pipeline, each stage timed on its own (T = ppt + it + st + pt, paper Eq. 1):

1. **ppt** — IK of a pose goal (all valid solutions become goal states), then ``solve()``;
2. **st** — OMPL's ``PathSimplifier.simplify`` (shortcutting, B-spline smoothing) with the remaining time;
3. **it** — ``PathGeometric.interpolate(max(10, round(L / (extent / 100))))``, MoveIt's waypoint rule;
4. **pt** — one batched validity + clearance call on the final waypoints, tool0 FK and the metrics.

Motion checking is certified rather than discrete: conservative advancement steps along the motion by the
distance the robot may move before it could touch anything (clearance / the joints' reach), so that every
state on a certified motion passes the state check and the waypoints interpolated in step 3 are valid
(docs/conventions.md, "Motion checking"). ``motion_check="discrete"`` checks every longest valid segment
(``longest_valid_segment_fraction`` × the max extent, MoveIt's 0.005) instead.
"""

from __future__ import annotations

import contextlib
import math
import operator
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from hrieval.collision.checker import CollisionChecker
from hrieval.collision.clearance_bounds import step_poses
from hrieval.errors import PlanningError
from hrieval.metrics import evaluate_path
from hrieval.planning.configs import (
    AORRTCConfig,
    BFMTConfig,
    BITstarConfig,
    BKPIECE1Config,
    FMTConfig,
    KPIECE1Config,
    LBKPIECE1Config,
    PlannerConfig,
    PRMConfig,
    PRMstarConfig,
    RRTstarConfig,
    SPARSConfig,
    WorkBudget,
    planner_config,
)
from hrieval.planning.result import JointGoal, PlanResult, PlanStatus, PlanTimes, PoseGoal, Query
from hrieval.robot.ik import InverseKinematics, pose_matrix
from hrieval.robot.kinematics import Kinematics

ou.setLogLevel(ou.LOG_WARN)


@dataclass(frozen=True)
class PipelineConfig:
    """The parts of the plan pipeline around the planner."""

    simplify: bool = True
    """Run OMPL's path simplifier after solving."""
    interpolate: bool = True
    """Densify the final path with MoveIt's waypoint rule."""
    longest_valid_segment_fraction: float = 0.005
    """Motion-check resolution as a fraction of the space's maximum extent (MoveIt's default)."""
    motion_check: Literal["certified", "discrete"] = "certified"
    """"certified": conservative advancement, no state between checks touches the world (default);
    "discrete": MoveIt/OMPL's fixed-resolution check at the longest valid segment (faster, can miss)."""
    min_waypoints: int = 10
    """MoveIt's minimum_waypoint_count."""
    max_segment_fraction: float = 0.01
    """Interpolated waypoint spacing as a fraction of the max extent (MoveIt: extent / 100)."""
    distance: Literal["l2", "l1"] = "l2"
    """Joint-space distance of the length and smoothness metrics (l1 reproduces MoveIt's numbers)."""
    smoothness: Literal["moveit", "ompl"] = "moveit"


def _values(state: Any, dof: int) -> np.ndarray:
    return np.fromiter((state[i] for i in range(dof)), dtype=np.float64, count=dof)


def _reader(dof: int) -> Callable[[Any], np.ndarray]:
    """state -> (dof,) float64: the joint values of an OMPL state (one C-level itemgetter call, ~1 µs)."""
    get = operator.itemgetter(*range(dof))
    if dof == 1:
        return lambda state: np.array((get(state),), dtype=np.float64)
    return lambda state: np.array(get(state), dtype=np.float64)


class _ValidityChecker(ob.StateValidityChecker):
    def __init__(self, si: Any, checker: CollisionChecker, dof: int) -> None:
        super().__init__(si)
        self._checker = checker
        self._read = _reader(dof)
        self.calls = 0
        """isValid calls so far (a :class:`WorkBudget` counts them)."""

    def isValid(self, state: Any) -> bool:
        self.calls += 1
        return self._checker.valid_one(self._read(state))

    def clearance(self, state: Any) -> float:
        return float(self._checker.check(self._read(state)[None]).clearance[0])


class _BatchMotionValidator(ob.MotionValidator):
    """checkMotion(a, b): one compiled call per straight motion.

    Certified (default): conservative advancement (:meth:`CollisionChecker.check_motion`) steps by the world
    clearance of every sphere and the gap of every self pair over how fast they can shrink, so no state
    between the checked ones touches the world or the robot itself (in the sphere/capsule model). Discrete:
    MoveIt/OMPL's states every longest valid segment.
    """

    def __init__(self, si: Any, checker: CollisionChecker, dof: int, resolution: float, certified: bool = True) -> None:
        super().__init__(si)
        self._certified = certified
        self._checker = checker
        self._read = _reader(dof)
        self._inv_resolution = 1.0 / resolution
        self.calls = 0
        self.states = 0

    def checkMotion(self, s1: Any, s2: Any) -> bool:
        return self.check_arrays(self._read(s1), self._read(s2))

    def check_arrays(self, a: np.ndarray, b: np.ndarray) -> bool:
        """The same check on (dof,) float64 arrays (the Python planners call it directly)."""
        self.calls += 1
        if not self._certified:  # s1 is valid already (OMPL's contract); s2 is included
            ok, n = self._checker.segment_valid(a, b, self._inv_resolution)  # one compiled call, no allocation
            self.states += n
            return ok
        # Certified: conservative advancement, steps as long as the world and self gaps allow; every state
        # in between passes the state check, so interpolating the path later adds only valid waypoints.
        ok, checked = self._checker.motion_free(a, b)
        self.states += checked
        return ok


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        yield
    finally:
        ou.setLogLevel(level)


def seed_ompl(seed: int) -> None:
    """Seed OMPL's global generator; planners and samplers created afterwards draw their seeds from it."""
    # OMPL's setSeed(0) does not reseed (the generator carries on from wherever earlier plans left it), so a
    # seed of 0 maps to 2**31 - 1, which no other seed maps to (the mask keeps 31 bits of the others).
    value = int(seed) & 0x7FFFFFFF
    with _quiet():  # OMPL warns that re-seeding after first use is not deterministic; it is, per new planner
        ou.RNG.setSeed(value or 0x7FFFFFFF)


@dataclass(frozen=True)
class PoseStates:
    """The IK solutions of a pose (:meth:`PlanningContext.ik`) and which of them are valid states."""

    solutions: np.ndarray
    """(K, dof) float64 every solution within the joint limits, nearest the reference first (K may be 0)."""
    valid: np.ndarray
    """(K,) bool: the solution passes the state check (no collision with the world or itself)."""

    @property
    def states(self) -> np.ndarray:
        """(V, dof) the valid solutions, nearest the reference first."""
        out: np.ndarray = self.solutions[self.valid]
        return out


def _planner_stats(planner: Any) -> dict[str, Any]:
    """The counters a planner reports through ``stats()`` (a dict, or an object's int/float/str fields); {}
    for a planner without them."""
    if not hasattr(planner, "stats"):
        return {}
    st = planner.stats()
    if isinstance(st, dict):
        return st
    return {k: v for k, v in vars(st).items() if isinstance(v, int | float | str)} if hasattr(st, "__dict__") else {}


class PlanningContext:
    """Plans for one robot in one world; reuses its roadmap planners across queries when asked."""

    def __init__(self, checker: CollisionChecker, *, pipeline: PipelineConfig = PipelineConfig()) -> None:
        self.checker = checker
        self.model = checker.model
        self.pipeline = pipeline
        dof = self.model.dof
        self.dof = dof
        self.space = ob.RealVectorStateSpace(dof)
        bounds = ob.RealVectorBounds(dof)
        for j in range(dof):
            bounds.setLow(j, float(self.model.lower[j]))
            bounds.setHigh(j, float(self.model.upper[j]))
        self.space.setBounds(bounds)
        self.ss = og.SimpleSetup(self.space)
        self.si = self.ss.getSpaceInformation()
        self._svc = _ValidityChecker(self.si, checker, dof)
        self.ss.setStateValidityChecker(self._svc)
        self.extent = float(self.si.getMaximumExtent())
        self.si.setStateValidityCheckingResolution(pipeline.longest_valid_segment_fraction)
        self._mv = _BatchMotionValidator(
            self.si,
            checker,
            dof,
            pipeline.longest_valid_segment_fraction * self.extent,
            certified=pipeline.motion_check == "certified",
        )
        self.si.setMotionValidator(self._mv)
        self.si.setup()  # not ss.setup(): with no goal yet, it would pick a default planner for a null goal
        self._ik = InverseKinematics(self.model, link=self.model.tip_link)
        self._tcp = Kinematics(self.model, [self.model.tip_link])
        self._tcp_steps = self._tcp.step_table()  # None: a chain the compiled pass does not cover (NumPy then)
        self._projections: dict[tuple[int, ...], Any] = {}  # OMPL projection evaluators
        self._reusable: dict[str, Any] = {}  # OMPL planners
        self._goal_cache: dict[tuple[str, bytes, bytes, bytes], tuple[np.ndarray, str, float]] = {}
        """(pose goal, reference) -> (goal states, why, seconds the one IK computation took)."""

    # -- public -------------------------------------------------------------------------------------
    def plan(
        self,
        query: Query,
        config: PlannerConfig | str,
        *,
        time_limit: float = 5.0,
        seed: int | None = None,
        reuse_roadmap: bool = False,
        budget: WorkBudget | None = None,
    ) -> PlanResult:
        """Plan ``query`` with ``config`` (a config or a planner name) within ``time_limit`` seconds, and within
        ``budget`` (states checked) if given: the same seed and budget then give the same plan under any load.

        Three stages: set-up (check the input, the start and goal states, the planner), solve (OMPL's
        ``solve`` and its counts), post-process (simplify, interpolate, evaluate: :meth:`_post_process`)."""
        config, start = self._checked_input(query, config, time_limit)
        if seed is not None:
            seed_ompl(seed)
        t0 = time.perf_counter()
        bad = self._diagnose(start[None])
        if bad:
            return self._failure(config, PlanStatus.INVALID_START, f"start state invalid: {bad}", t0, seed)
        goals, why, ik_s = self._cached_goal_states(query.goal, start)
        t0 -= ik_s  # a cached IK still counts in ppt: every run records the measured cost of the one computation
        if len(goals) == 0:
            return self._failure(config, PlanStatus.INVALID_GOAL, why, t0, seed)
        planner = self._set_up(config, start, goals, reuse_roadmap, seed)

        calls0, states0, valid0 = self._mv.calls, self._mv.states, self._svc.calls
        work0 = self._work()
        try:
            status = PlanStatus(int(self.ss.solve(self._termination(time_limit, budget)).getStatus().value))
        except Exception as exc:  # a planner that throws is a crashed run, recorded, not raised
            return self._failure(config, PlanStatus.CRASH, f"planner raised {type(exc).__name__}: {exc}", t0, seed)
        t_plan = time.perf_counter() - t0
        extra = {
            "motion_checks": self._mv.calls - calls0,
            "motion_states": self._mv.states - states0,
            "state_checks": self._svc.calls - valid0,
            "goal_states": len(goals),
        }
        if budget is not None:
            extra["budget_states"] = budget.states
        extra.update(_planner_stats(planner))
        if status not in (PlanStatus.EXACT, PlanStatus.APPROXIMATE) or not self.ss.haveSolutionPath():
            reason = self._unsolved_reason(status, time_limit, budget, self._work() - work0)
            return self._failure(config, status, reason, t0, seed, plan_time=t_plan, extra=extra)
        result = self._post_process(config, status, query, seed, time_limit=time_limit, t_plan=t_plan)
        return replace(result, extra={**extra, **result.extra})

    @staticmethod
    def _unsolved_reason(status: PlanStatus, time_limit: float, budget: WorkBudget | None, work: int) -> str:
        """Why a solve with ``status`` gave no path: the time limit, the work budget (``work`` states checked by
        the solve) or OMPL's status."""
        if status == PlanStatus.TIMEOUT and budget is not None and work >= budget.states:
            return f"no solution within the budget of {budget.states} checked states"
        return {PlanStatus.TIMEOUT: f"no solution within {time_limit:g} s"}.get(status, status.ompl_string)

    def _checked_input(
        self, query: Query, config: PlannerConfig | str, time_limit: float
    ) -> tuple[PlannerConfig, np.ndarray]:
        """The planner config of ``config`` and the start of ``query`` as a (dof,) array; PlanningError for a
        time limit that is not a positive number or a start of the wrong shape."""
        if isinstance(config, str):
            config = planner_config(config)
        if time_limit <= 0 or not math.isfinite(time_limit):
            raise PlanningError(f"time_limit must be a positive number of seconds; got {time_limit}")
        start = np.asarray(query.start, dtype=np.float64)
        if start.shape != (self.dof,):
            raise PlanningError(f"query start must have shape ({self.dof},); got {start.shape}")
        return config, start

    def _set_up(
        self, config: PlannerConfig, start: np.ndarray, goals: np.ndarray, reuse_roadmap: bool, seed: int | None
    ) -> Any:
        """The planner of ``config`` (a kept roadmap if ``reuse_roadmap``) set on the simple setup, with the
        start state, the goal states and the objective; returns the planner."""
        planner, fresh = self._planner(config, reuse_roadmap, seed)
        self.ss.clear() if fresh else planner.clearQuery()
        self.ss.setPlanner(planner)
        self.ss.clearStartStates()
        s = self.space.allocState()
        for j in range(self.dof):
            s[j] = float(start[j])
        self.ss.setStartState(s)
        goal = ob.GoalStates(self.si)
        for g in goals:
            gs = self.space.allocState()
            for j in range(self.dof):
                gs[j] = float(g[j])
            goal.addState(gs)
        self.ss.setGoal(goal)
        self.ss.setOptimizationObjective(self._objective(config))
        return planner

    def _post_process(
        self,
        config: PlannerConfig,
        status: PlanStatus,
        query: Query,
        seed: int | None,
        *,
        time_limit: float,
        t_plan: float,
    ) -> PlanResult:
        """The result of the solved path: simplified (exact solutions, with the time left) and interpolated as
        the pipeline says, then evaluated; each stage timed in ``times``."""
        path = self.ss.getSolutionPath()
        raw = self._path_array(path)
        t_simp = 0.0
        if self.pipeline.simplify and status == PlanStatus.EXACT:
            t1 = time.perf_counter()
            remaining = max(0.0, time_limit - t_plan)
            self.ss.simplifySolution(remaining)
            t_simp = time.perf_counter() - t1
            path = self.ss.getSolutionPath()
        t_interp = 0.0
        if self.pipeline.interpolate:
            t1 = time.perf_counter()
            count = max(
                self.pipeline.min_waypoints,
                int(math.floor(0.5 + path.length() / (self.pipeline.max_segment_fraction * self.extent))),
            )
            path.interpolate(count)
            t_interp = time.perf_counter() - t1
        t1 = time.perf_counter()
        final = self._path_array(path)
        result = self._evaluate(config, status, final, raw, seed, query)
        t_proc = time.perf_counter() - t1
        return replace(result, times=PlanTimes(plan=t_plan, interpolate=t_interp, simplify=t_simp, process=t_proc))

    def _work(self) -> int:
        """States checked so far: single validity checks plus the states of the motion checks."""
        return self._svc.calls + self._mv.states

    def _termination(self, time_limit: float, budget: WorkBudget | None) -> Any:
        """OMPL's wall-clock limit, or-ed with the work budget (a condition on :meth:`_work`) if there is one."""
        timed = ob.timedPlannerTerminationCondition(float(time_limit))
        if budget is None:
            return timed
        limit = self._work() + budget.states
        spent = ob.PlannerTerminationCondition(lambda: self._work() >= limit)
        return ob.plannerOrTerminationCondition(timed, spent)

    def evaluate(self, path: np.ndarray) -> dict[str, Any]:
        """Validity (N,), clearance (N,), tool0 positions (N, 3) and metrics of an (N, dof) path."""
        check = self.checker.check(path)
        tcp = self.tcp(path)[:, :3, 3]
        metrics = evaluate_path(
            path,
            clearance=check.clearance,
            tcp_xyz=tcp,
            valid=check.valid,
            within_bounds=self.model.within_bounds(path),
            distance=self.pipeline.distance,
            smoothness_variant=self.pipeline.smoothness,
        )
        return {"valid": check.valid, "clearance": check.clearance, "tcp": tcp, "metrics": metrics}

    def goal_states(self, goal: JointGoal | PoseGoal, reference: np.ndarray) -> np.ndarray:
        """(K, dof) valid goal joint states for a goal (all valid IK solutions of a pose goal)."""
        return self._goal_states(goal, reference)[0]

    def ik(
        self,
        position: np.ndarray,
        orientation_xyzw: np.ndarray,
        *,
        link: str | None = None,
        reference: np.ndarray | None = None,
    ) -> PoseStates:
        """The joint states that put ``link`` (default the tip link, tool0) at a pose of the robot base frame:
        every IK solution within the joint limits, nearest ``reference`` first (L2; None: the zero state),
        and which of them are valid states (no collision). The one place that solves IK and checks it."""
        link = self.model.tip_link if link is None else link
        ik = self._ik if link == self.model.tip_link else InverseKinematics(self.model, link=link)
        target = pose_matrix(np.asarray(position, float), np.asarray(orientation_xyzw, float))
        q = ik.solve(target, reference=reference).q
        valid = self.checker.check(q).valid if len(q) else np.zeros(0, dtype=bool)
        return PoseStates(q, valid)

    def start_state(
        self,
        position: np.ndarray,
        orientation_xyzw: np.ndarray,
        *,
        link: str | None = None,
        reference: np.ndarray | None = None,
    ) -> np.ndarray:
        """(dof,) the valid IK solution of a pose nearest ``reference`` (a query's start from a pose).

        Raises:
            PlanningError: no IK solution of the pose is a valid state.
        """
        states = self.ik(position, orientation_xyzw, link=link, reference=reference)
        if not states.valid.any():
            raise PlanningError(
                f"pose {[float(x) for x in position]} has no valid IK solution ({len(states.solutions)} solutions, "
                "all in collision or outside the joint limits)"
            )
        first: np.ndarray = states.solutions[np.flatnonzero(states.valid)[0]].copy()
        return first

    def tcp(self, q: np.ndarray, link: str | None = None) -> np.ndarray:
        """(N, 4, 4) ``root_T_link`` of ``link`` (default the tip link, tool0) at the joint states q (N, dof): in
        one compiled call when the chain allows it (:func:`~hrieval.collision.clearance_bounds.step_poses`), the
        same bits as :meth:`Kinematics.poses`."""
        name = self.model.tip_link if link is None else link
        q = self.model.check_joint_array(q)
        wanted = np.array([self.model.link_index(name)], dtype=np.int64)
        rot, pos = step_poses(self._tcp, self._tcp_steps, q, wanted)
        out = np.zeros((q.shape[0], 4, 4))
        out[:, :3, :3] = rot[0]
        out[:, :3, 3] = pos[0]
        out[:, 3, 3] = 1.0
        return out

    @property
    def motion_states(self) -> int:
        """States the motion checks of this context have checked so far (every plan's solve and
        simplification): a work figure for benchmarks."""
        return self._mv.states

    def diagnose(self, q: np.ndarray) -> str:
        """Why the joint state q ((dof,) or (1, dof)) is invalid, or '' if it is valid: the joint outside its
        limits, the body in collision with the world, or self-collision."""
        return self._diagnose(np.asarray(q, dtype=np.float64).reshape(1, -1))

    # -- internals ----------------------------------------------------------------------------------
    def _evaluate(
        self,
        config: PlannerConfig,
        status: PlanStatus,
        final: np.ndarray,
        raw: np.ndarray,
        seed: int | None,
        query: Query,
    ) -> PlanResult:
        ev = self.evaluate(final)
        metrics = ev["metrics"]
        reason = ""
        if isinstance(query.goal, PoseGoal) and len(final):
            T = self.tcp(final[-1:], query.goal.link)[0]
            target = pose_matrix(query.goal.position, query.goal.orientation_xyzw)
            dp = float(np.linalg.norm(T[:3, 3] - target[:3, 3]))
            if dp > query.goal.position_tolerance:
                metrics = replace(metrics, correct=False)
                reason = f"final tool0 position {dp:.4f} m from the goal (tolerance {query.goal.position_tolerance} m)"
        if not metrics.correct and not reason:
            bad = int(np.flatnonzero(~ev["valid"])[0]) if not ev["valid"].all() else -1
            reason = (
                f"waypoint {bad} of {len(final)} invalid: {self._diagnose(final[bad : bad + 1])}" if bad >= 0 else ""
            )
        if status == PlanStatus.APPROXIMATE:
            reason = reason or "approximate solution: the goal was not reached"
        return PlanResult(
            planner=config.planner,
            status=status,
            reason=reason,
            times=PlanTimes(),
            path=final,
            raw_path=raw,
            metrics=metrics,
            tcp_path=ev["tcp"],
            seed=seed,
            config=config.settings(),
        )

    def _failure(
        self,
        config: PlannerConfig,
        status: PlanStatus,
        reason: str,
        t0: float,
        seed: int | None,
        *,
        plan_time: float | None = None,
        extra: dict[str, Any] | None = None,
    ) -> PlanResult:
        empty = np.zeros((0, self.dof))
        t = time.perf_counter() - t0 if plan_time is None else plan_time
        return PlanResult(
            planner=config.planner,
            status=status,
            reason=reason,
            times=PlanTimes(plan=t),
            path=empty,
            raw_path=empty,
            metrics=None,
            tcp_path=np.zeros((0, 3)),
            seed=seed,
            config=config.settings(),
            extra=extra or {},
        )

    def _diagnose(self, q: np.ndarray) -> str:
        """Why the state q (1, dof) is invalid, or '' if it is valid."""
        m = self.model
        if not m.within_bounds(q)[0]:
            j = int(np.flatnonzero((q[0] < m.lower) | (q[0] > m.upper))[0])
            return f"joint {m.joint_names[j]} = {q[0, j]:.4f} outside [{m.lower[j]:.4f}, {m.upper[j]:.4f}]"
        check = self.checker.check(q)
        if check.valid[0]:
            return ""
        d, bodies = self.checker.sphere_distances(q)
        k = int(np.argmin(d[0]))
        if d[0, k] <= 0:
            return f"{bodies[k]} in collision with the world (distance bound {d[0, k]:.3f} m)"
        return "self-collision"

    def _cached_goal_states(self, goal: JointGoal | PoseGoal, reference: np.ndarray) -> tuple[np.ndarray, str, float]:
        """The goal states of a pose goal, IK computed once per (goal, start) and context.

        Returns (goal states, why, seconds): for a cache hit the seconds the one computation took, which the
        caller adds to ppt, so every run of a query records the same IK cost and the first run is not
        disfavoured; 0.0 for a fresh computation (already inside the caller's timer) and for a joint goal.
        """
        if not isinstance(goal, PoseGoal):
            goals, why = self._goal_states(goal, reference)
            return goals, why, 0.0
        key = (
            goal.link,
            np.asarray(goal.position, float).tobytes(),
            np.asarray(goal.orientation_xyzw, float).tobytes(),
            np.asarray(reference, float).tobytes(),
        )
        hit = self._goal_cache.get(key)
        if hit is not None:
            return hit
        t0 = time.perf_counter()
        goals, why = self._goal_states(goal, reference)
        goals.setflags(write=False)
        self._goal_cache[key] = (goals, why, time.perf_counter() - t0)
        return goals, why, 0.0

    def _goal_states(self, goal: JointGoal | PoseGoal, reference: np.ndarray) -> tuple[np.ndarray, str]:
        if isinstance(goal, JointGoal):
            q = np.asarray(goal.q, dtype=np.float64).reshape(1, -1)
            if q.shape[1] != self.dof:
                raise PlanningError(f"joint goal must have {self.dof} values; got {q.shape[1]}")
            bad = self._diagnose(q)
            return (np.zeros((0, self.dof)), f"goal state invalid: {bad}") if bad else (q, "")
        if isinstance(goal, PoseGoal):
            states = self.ik(goal.position, goal.orientation_xyzw, link=goal.link, reference=reference)
            q, valid = states.solutions, states.valid
            if len(q) == 0:
                return np.zeros((0, self.dof)), (
                    f"goal pose unreachable: no IK solution for {goal.link} at position "
                    f"{np.round(goal.position, 4).tolist()} within the joint limits"
                )
            if not valid.any():
                why = self._diagnose(q[:1])
                return np.zeros((0, self.dof)), f"all {len(q)} IK solutions of the goal pose are invalid ({why})"
            return q[valid], ""
        raise PlanningError(f"goal must be a JointGoal or a PoseGoal; got {type(goal).__name__}")

    def _objective(self, config: PlannerConfig) -> Any:
        obj = ob.PathLengthOptimizationObjective(self.si)
        if getattr(config, "termination", "time_limit") == "first_solution":
            obj.setCostThreshold(ob.Cost(float("inf")))
        return obj

    def _planner(self, config: PlannerConfig, reuse: bool, seed: int | None) -> tuple[Any, bool]:
        key = repr(config.settings())
        if reuse and config.multi_query and key in self._reusable:
            return self._reusable[key], False
        planner = self._make_planner(config, seed)
        if config.multi_query:
            self._reusable = {key: planner}
        return planner, True

    def _make_planner(self, config: PlannerConfig, seed: int | None = None) -> Any:
        si = self.si
        name = config.planner
        if isinstance(config, SPARSConfig):
            from hrieval.planning.spars import SPARS

            return SPARS(
                si,
                stretch_factor=config.stretch_factor,
                sparse_delta_fraction=config.sparse_delta_fraction,
                dense_delta_fraction=config.dense_delta_fraction,
                max_failures=config.max_failures,
                stop_on_first_solution=config.termination == "first_solution",
                seed=seed,
            )
        if isinstance(config, PRMConfig | PRMstarConfig):
            # OMPL's C++ PRM/PRM* call back into Python from a second thread while solve() holds the GIL
            # (the nanobind bindings do not release it), which deadlocks: they run as single-threaded planners
            # on OMPL's Planner API instead (hrieval.planning.prm, following OMPL's PRM.cpp).
            from hrieval.planning.prm import PRM, PRMstar

            kw: dict[str, Any] = dict(
                stop_on_first_solution=config.termination == "first_solution",
                seed=seed,
                valid_fn=lambda Q: self.checker.check(Q).valid,
                motion_fn=self._motion_fn(),
            )
            if isinstance(config, PRMConfig):
                return PRM(si, max_nearest_neighbors=config.max_nearest_neighbors, **kw)
            return PRMstar(si, **kw)
        if isinstance(config, AORRTCConfig):
            # OMPL 2.0.1's C++ AORRTC ignores the first-solution objective, can hang in solve() and returns
            # INVALID_GOAL when the straight motion is free (docs/planners.md): this one follows its source
            # with the three bugs fixed (hrieval.planning.aorrtc).
            from hrieval.planning.aorrtc import AORRTC

            return AORRTC(
                si,
                range=config.range,
                stop_on_first_solution=config.termination == "first_solution",
                max_resample_attempts=config.max_resample_attempts,
                max_internal_vertices=config.max_internal_vertices,
                max_internal_samples=config.max_internal_samples,
                seed=seed,
                motion_fn=self._motion_fn(),
            )
        planner = getattr(og, name)(si)
        if hasattr(config, "range") and config.range > 0:
            planner.setRange(config.range)
        if hasattr(config, "goal_bias") and hasattr(planner, "setGoalBias"):
            planner.setGoalBias(config.goal_bias)
        if isinstance(config, KPIECE1Config | BKPIECE1Config | LBKPIECE1Config):
            planner.setBorderFraction(config.border_fraction)
            planner.setMinValidPathFraction(config.min_valid_path_fraction)
            if hasattr(config, "failed_expansion_score_factor"):
                planner.setFailedExpansionCellScoreFactor(config.failed_expansion_score_factor)
            planner.setProjectionEvaluator(self._projection(config.projection))
        if isinstance(config, RRTstarConfig):
            planner.setRewireFactor(config.rewire_factor)
        if isinstance(config, BITstarConfig):
            planner.setSamplesPerBatch(config.samples_per_batch)
            planner.setRewireFactor(config.rewire_factor)
        if isinstance(config, FMTConfig | BFMTConfig):
            planner.setNumSamples(config.num_samples)
            planner.setNearestK(config.nearest_k)
            planner.setRadiusMultiplier(config.radius_multiplier)
        return planner

    def _motion_fn(self) -> Callable[[np.ndarray, np.ndarray], bool]:
        """motion(a, b) -> bool on (dof,) arrays for the Python planners: the motion validator's own check (and
        its counts of calls and states)."""
        return self._mv.check_arrays

    def _projection(self, joints: tuple[int, ...]) -> Any:
        if any(j < 0 or j >= self.dof for j in joints):
            raise PlanningError(f"projection joints {joints} must be indices in [0, {self.dof})")
        if joints not in self._projections:
            # Cell size: 1/20 of each joint's range, as OMPL's default projections choose.
            cells = [float(self.model.upper[j] - self.model.lower[j]) / 20.0 for j in joints]
            self._projections[joints] = ob.RealVectorOrthogonalProjectionEvaluator(self.space, cells, list(joints))
        return self._projections[joints]

    def _path_array(self, path: Any) -> np.ndarray:
        n = path.getStateCount()
        out = np.empty((n, self.dof))
        for i in range(n):
            s = path.getState(i)
            for j in range(self.dof):
                out[i, j] = s[j]
        return out
