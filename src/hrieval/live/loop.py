"""The paper's Algorithm 1: continuous operator tracking (mode 1) and the reaching task (mode 2), live.

Every control period (the UR's 8 ms by default) :meth:`LiveLoop.step`:

1. collects the sensor frames captured since the last step into a bounded :class:`~hrieval.live.clock.Mailbox`
   (newest kept, the rest dropped and counted);
2. reads the person's tracked points (Algorithm 1, line 2: "public TF user tracking");
3. when the scene is needed — every new frame while a trajectory executes or a plan is about to be made,
   every ``idle_update_period_s`` otherwise — takes the newest frame, updates the dynamic field and hands it
   to the checker; while executing, re-validates the *rest* of the trajectory against it, and if the
   person stepped into it, stops along the path and replans from where the robot stopped (recorded);
4. mode 1: when the robot is still and the reach point of the monitored point (Eqs. 6–7) has moved more than
   ``track_threshold_m`` from the last target — or the person came closer to the still robot than
   ``keep_clear_m`` — plans to it; the first time the person's hand reaches the phone the
   loop enters mode 2;
5. mode 2: moves the phone to the target 30 cm to the person's left, then right, then left, then right; each
   move starts when the exercise is reported done (:meth:`LiveLoop.exercise_done`, the app's
   ``/huro_app_circle``; in simulation the person's touch), the start state is clear of the person and the
   tracked hand has settled (a retracting hand sweeps the space beside the phone); after
   the fourth exercise it returns to mode 1; in both modes a target whose point is blocked in the newest
   scene (no collision-free IK solution, or the phone too close to the person) is replaced, right before
   planning, by the nearest acceptable point on the workspace sphere
   (:func:`~hrieval.live.reach.resolve_target`; nominal point, point used and offset are recorded);
6. every plan (Algorithm 1's CALCULATE_METRICS): its metrics, stored with its execution sequence, mode,
   experiment, planner, input and timestamps; a failed plan is recorded and the loop goes on;
7. executes the plan's time-parameterised trajectory sample by sample on the driver, recording the ground
   truth and the measured person–robot separation at every sample for the safety figures.

In scene time (:class:`~hrieval.live.clock.SimClock`) planning and perception take no time: every planner
sees the same person, frame for frame. With the wall clock they take what they take.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np

from hrieval.errors import HrievalError
from hrieval.live.clock import Clock, FrameTimer, Mailbox, SimClock
from hrieval.live.driver import Driver
from hrieval.live.reach import (
    ReachSearch,
    ReachTarget,
    Side,
    Workspace,
    displacement_fields,
    lateral_target,
    resolve_target,
    track_target,
)
from hrieval.live.reachable import GoalClearance
from hrieval.live.records import LivePlanRecord, RecordSink
from hrieval.live.safety import PlanSafety, SeparationMonitor, plan_safety
from hrieval.live.scene import SceneSource, SceneUpdate
from hrieval.live.trajectory import UR_CONTROL_PERIOD_S, TimedTrajectory, parameterize
from hrieval.metrics import DEFAULT_SSM, SSMParams
from hrieval.planning.backend import PlanningContext
from hrieval.planning.result import PlanResult, PoseGoal, Query
from hrieval.scene.field import DistanceGrid
from hrieval.scene.person import Placement

Mode2Sequence: tuple[Side, ...] = ("left", "right", "left", "right")
LoopState = Literal["waiting", "idle", "clearing", "executing", "stopping", "done"]


@dataclass(frozen=True)
class LoopConfig:
    """Settings of the live loop (stored with every run)."""

    planner: str = "RRTConnect"
    time_limit_s: float = 1.0
    """Planning time limit per plan, seconds (wall time)."""
    iterations: int = 100
    """Plans to make (the paper: 100 per experiment and planner)."""
    control_period_s: float = UR_CONTROL_PERIOD_S
    frame_rate_hz: float = 30.0
    """Sensor frame rate (Azure Kinect: 30 fps)."""
    idle_update_period_s: float = 0.2
    """Scene updates while nothing executes or is about to be planned."""
    track_threshold_m: float = 0.03
    """Mode 1 plans again when the reach point moved this far from the last target."""
    reach_tolerance_m: float = 0.08
    """The hand tip this close to the phone's screen centre reaches / touches it."""
    start_clearance_m: float = 0.15
    """A move starts only when the tracked hand is this far from the phone: the occupancy map's self filter
    removes what is within a few cm of the robot (a hand at the phone), so the map alone cannot tell."""
    settle_speed_mps: float = 0.05
    """A mode-2 move (and a replan after a stop) also waits until the tracked hand is still: slower than this
    over the last ``settle_window_s``. A hand retracting from the last touch moves back through the space
    beside the phone; a move (and its target search) started then would head into it."""
    settle_window_s: float = 0.2
    clear_timeout_s: float = 3.0
    """How long a move waits for its start state to be clear of the person before planning anyway."""
    retry_after_s: float = 0.5
    """After a failed plan, the next attempt waits this long (scene time)."""
    max_target_failures: int = 3
    """A mode-2 target whose plans failed this many times in a row is given up: the task goes on to the
    next target (recorded in the plans' outcomes; an unreachable lateral target must not stall the loop)."""
    max_scene_time_s: float = 0.0
    """Stop the run after this much scene time (0: 30 s per iteration)."""
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    monitored: str = "head"
    """Tracked point the line of Eq. 7 aims at."""
    hand: str = "hand_tip_right"
    """Tracked point that reaches / touches the phone."""
    simulated_touch: bool = True
    """A hand touch at a mode-2 target reports the exercise done (in place of the app)."""
    warmup_s: float = 0.5
    """Scene time of scene updates before the first plan: an occupancy map needs a few frames to mark the
    person occupied (log-odds), and a plan against an empty map would go through them."""
    wait_for_start: bool = False
    """Stay in "waiting" until :meth:`LiveLoop.start_tracking` (the app's /hu_app_user_tracking)."""
    ssm: SSMParams = DEFAULT_SSM
    workspace: Workspace = Workspace()
    keep_clear_m: float = 0.04
    """Mode 1 also plans (the target resolved again) when the person comes closer than this to the still
    robot, measured in the newest scene: below the reach search's ``min_clearance_m`` (hysteresis), well
    above the checker's margin (the grid's h·√3/2 ≈ 0.013 m), so the robot moves before its state is
    invalid."""
    reach_search: ReachSearch = ReachSearch()
    """What replaces a blocked reach point (:func:`hrieval.live.reach.resolve_target`); resolved right before
    each plan, against the newest scene."""
    placement: Placement = Placement()
    phone_screen_offset_m: float = 0.008
    """The phone's screen is this far along tool0 z from the flange."""


@dataclass(frozen=True)
class LiveEvent:
    """What the loop reports as it goes (to a progress display, the dashboard, the app bridge)."""

    kind: str
    """"state", "mode", "plan", "execute", "stop", "exercise_ready", "exercise_done", "scene", "done"."""
    time_s: float
    """Scene time."""
    data: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Execution:
    record: dict[str, Any]
    traj: TimedTrajectory
    index: int = 0
    stopping: TimedTrajectory | None = None
    t0: float = 0.0
    stop_t0: float = 0.0
    samples_t: list[float] = field(default_factory=list)
    samples_tcp: list[np.ndarray] = field(default_factory=list)
    sep_true: list[float] = field(default_factory=list)
    sep_measured: list[float] = field(default_factory=list)
    updates: int = 0
    stops: int = 0
    stop_reason: str = ""
    """Why the last stop along the path began (stored with the record)."""
    external: bool = False
    """A goal of :meth:`LiveLoop.handle_goal` (no replan after a stop, the task's target unchanged)."""
    extra: dict[str, Any] | None = None


@dataclass(frozen=True)
class ExternalTarget:
    """A goal from outside the loop (the app's ``huro_move_robot_metric``, a ROS client): a tool0 pose."""

    position: np.ndarray
    """(3,) float64 world position of tool0, metres."""
    orientation_xyzw: np.ndarray
    """(4,) float64 unit quaternion."""
    label: str = "external"


@dataclass
class LoopStats:
    scene_updates: int = 0
    scene_update_s: list[float] = field(default_factory=list)
    """Wall time of each scene update (perception + merge into the checker), bounded window."""
    merge_s: list[float] = field(default_factory=list)
    frame_wall_s: list[float] = field(default_factory=list)
    """Wall time of each update including producing the frame (rendering, in simulation)."""
    revalidate_s: list[float] = field(default_factory=list)
    frame_to_plan_s: list[float] = field(default_factory=list)
    """Wall time from taking a frame to an evaluated, validated plan (frames taken right before a plan)."""
    stops: int = 0
    replans: int = 0
    plan_failures: int = 0
    mode2_targets: list[str] = field(default_factory=list)
    """Targets of the mode-2 moves, in order."""
    steps: int = 0


def subdivide(path: np.ndarray, factor: int) -> np.ndarray:
    """(factor·(N−1)+1, dof) the polyline with ``factor − 1`` evenly spaced points inserted in each segment."""
    if len(path) < 2 or factor <= 1:
        return path
    t = (np.arange(factor) / factor)[None, :, None]
    seg = path[:-1, None, :] + t * (path[1:] - path[:-1])[:, None, :]
    return np.vstack([seg.reshape(-1, path.shape[1]), path[-1:]])


_WINDOW = 20000  # figures kept per list; older ones are dropped (bounded memory in long runs)


def _push(values: list[float], x: float) -> None:
    values.append(x)
    if len(values) > _WINDOW:
        del values[: len(values) - _WINDOW]


def _goal_planner(planner: str | None, time_limit_s: float | None) -> str | None:
    """The OMPL name of an external goal's planner (None: the loop's); HrievalError for an unknown planner or a
    time limit that is not a positive number of seconds."""
    if planner is not None:
        from hrieval.planning.configs import resolve_planner

        planner = resolve_planner(planner)
    if time_limit_s is not None and not (np.isfinite(time_limit_s) and time_limit_s > 0):
        raise HrievalError(f"a goal's time limit must be a positive number of seconds; got {time_limit_s!r}")
    return planner


class LiveLoop:
    """Algorithm 1 over a planning context, a scene source, a person tracker and a driver.

    ``person_points(t)`` returns the tracked skeleton points (world, metres) at scene time t;
    ``person_shapes(t)`` (simulation only) the ground-truth body for the safety figures.
    """

    def __init__(
        self,
        context: PlanningContext,
        scene: SceneSource,
        driver: Driver,
        person_points: Callable[[float], dict[str, np.ndarray]],
        *,
        config: LoopConfig = LoopConfig(),
        clock: Clock | None = None,
        sink: RecordSink | None = None,
        person_shapes: Callable[[float], tuple] | None = None,
        on_event: Callable[[LiveEvent], None] | None = None,
        experiment: str = "",
        run_id: str = "live",
        seed: int = 0,
        spheres=None,
        frame_timer: bool = True,
    ) -> None:
        if config.iterations < 1:
            raise HrievalError(f"iterations must be >= 1; got {config.iterations}")
        self.context = context
        self.checker = context.checker
        self.model = context.model
        self.scene = scene
        self.driver = driver
        self.person_points = person_points
        self.person_shapes = person_shapes
        self.config = config
        self.clock = clock or SimClock()
        self.sink = sink
        self.on_event = on_event
        self.experiment = experiment
        self.run_id = run_id
        self.seed = int(seed)
        self.monitor = SeparationMonitor(self.model, spheres if spheres is not None else self.checker.spheres)
        self.goal_score = GoalClearance(context, self.monitor)
        self.reference_q = np.asarray(driver.state().q, dtype=np.float64).copy()
        """(dof,) the joint state the run starts in (the ready pose): the reach search's IK branch reference,
        so a resolved target depends on the scene only, not on where a planner's last path left the arm."""
        self.frames: Mailbox[tuple[int, float]] = Mailbox(1)
        self._timer = FrameTimer(config.frame_rate_hz) if frame_timer else None
        """Frames at the configured rate (simulation); without it, frames are what a caller puts into
        :attr:`frames` as ``(index, capture time)`` (a ROS node, when a depth frame arrives)."""
        self.state: LoopState = "waiting" if config.wait_for_start else "idle"
        self.mode = 1
        self.sequence = 0
        self.stats = LoopStats()
        self.records: list[LivePlanRecord] = []
        self._target: ReachTarget | None = None
        self._mode2_index = -1  # index into Mode2Sequence of the current mode-2 target
        self._exercise_done = threading.Event()
        self._start_tracking = threading.Event()
        self._exec: _Execution | None = None
        self._pending: tuple[ReachTarget, int | None] | None = None  # (target, replan_of) to plan next
        self._clear_since: float | None = None
        self._hand_track: list[tuple[float, np.ndarray]] = []  # (t, tracked hand) over the settle window
        self._retry_at = 0.0
        self._failures = 0
        self._last_update_t = -np.inf
        self._field: DistanceGrid | None = None
        self._touching = False
        self._arrived = False
        dt = config.control_period_s
        self._max_time = config.max_scene_time_s or 30.0 * config.iterations
        self._dt = dt

    # -- external events (the app through the bridge) ------------------------------------------------
    def exercise_done(self) -> None:
        """The app reports the exercise done (a touch on the green circle, /huro_app_circle)."""
        self._exercise_done.set()

    def start_tracking(self) -> None:
        """The app asks to start tracking the user (/hu_app_user_tracking)."""
        self._start_tracking.set()

    # -- running ------------------------------------------------------------------------------------
    def run(self) -> list[LivePlanRecord]:
        """Step until ``iterations`` plans were made and the last one finished executing."""
        while self.state != "done":
            self.step()
        return self.records

    def step(self) -> None:
        cfg = self.config
        t = self.clock.now()
        self.stats.steps += 1
        for frame in self._timer.due(t) if self._timer is not None else ():
            self.frames.put(frame)
        if self.state == "waiting":
            if self._start_tracking.is_set() or not cfg.wait_for_start:
                self._set_state("idle", t)
            self._advance(t)
            return
        points = self.person_points(t)
        self._track_hand(t, points)
        if self._needs_scene(t, points):
            self._scene_update(t)
        if self.state == "executing":
            self._execute_step(t)
        elif self.state == "stopping":
            self._stop_step(t)
        elif self.state in ("idle", "clearing"):
            self._idle(t, points)
        if t > self._max_time and self.state not in ("executing", "stopping"):
            self._finish(t, reason=f"scene time limit {self._max_time:g} s reached")
        self._advance(t)

    def _needs_scene(self, t: float, points: dict[str, np.ndarray]) -> bool:
        """A scene update is due: every new frame while a trajectory executes (or stops, or the warm-up runs)
        or a plan is about to be made, every ``idle_update_period_s`` otherwise."""
        executing = self.state in ("executing", "stopping") or t < self.config.warmup_s
        about_to_plan = self.state in ("idle", "clearing") and self._wants_plan(t, points)
        return executing or about_to_plan or t - self._last_update_t >= self.config.idle_update_period_s

    def _advance(self, t: float) -> None:
        self.clock.sleep_until(t + self._dt)

    def _emit(self, kind: str, t: float, **data: Any) -> None:
        if self.on_event is not None:
            self.on_event(LiveEvent(kind, t, data))

    def _set_state(self, state: LoopState, t: float) -> None:
        if state != self.state:
            self.state = state
            self._emit("state", t, state=state, mode=self.mode, sequence=self.sequence)

    def _finish(self, t: float, *, reason: str = "") -> None:
        self._set_state("done", t)
        self._emit("done", t, plans=self.sequence, reason=reason)

    # -- scene --------------------------------------------------------------------------------------
    def _scene_update(self, t: float) -> None:
        frame = self.frames.take()
        if frame is None:
            return
        _, t_frame = frame
        self.update_scene(t, frame_time_s=t_frame)

    def update_scene(self, t: float | None = None, *, frame_time_s: float | None = None) -> SceneUpdate:
        """Take the scene source's frame of ``frame_time_s`` (default: now) into the checker, counted in the stats.

        The loop calls it for the frames of its own timer; a caller that serves goals (:meth:`handle_goal`) or
        feeds frames from outside (a ROS node) calls it when a new frame is there. While a trajectory
        executes, the next :meth:`step` re-validates the rest of it against this scene.
        """
        t = self.clock.now() if t is None else float(t)
        w0 = time.perf_counter()
        upd: SceneUpdate = self.scene.update(t if frame_time_s is None else frame_time_s, self.driver.state().q)
        w1 = time.perf_counter()
        if not upd.published:
            self.checker.set_dynamic_field(upd.grid)
        w2 = time.perf_counter()
        self._field = upd.grid
        self._last_update_t = t
        self.stats.scene_updates += 1
        # The update's cost is the perception's (not the sensor's rendering) plus the merge into the checker.
        _push(self.stats.scene_update_s, upd.process_time_s + (w2 - w1))
        _push(self.stats.merge_s, w2 - w1)
        _push(self.stats.frame_wall_s, w2 - w0)
        if self._exec is not None:
            self._exec.updates += 1
        if self.stats.scene_updates % 30 == 0:
            rate = 1.0 / max(float(np.mean(self.stats.scene_update_s[-30:])), 1e-9)
            self._emit("scene", t, updates=self.stats.scene_updates, rate_hz=rate, dropped=self.frames.stats.dropped)
        return upd

    def warm_up(
        self, *, should_stop: Callable[[], bool] | None = None, on_tick: Callable[[], None] | None = None
    ) -> None:
        """Scene updates at the frame rate over ``warmup_s`` of (scene) time, when the loop has not been
        perceiving (not started, paused): an occupancy map needs a few frames to mark the person."""
        cfg = self.config
        t_end = self.clock.now() + cfg.warmup_s
        period = 1.0 / cfg.frame_rate_hz
        while not (should_stop is not None and should_stop()):
            self.update_scene()
            t = self.clock.now()
            if t >= t_end:
                return
            self.clock.sleep_until(t + period)
            if on_tick is not None:
                on_tick()

    # -- deciding what to plan ------------------------------------------------------------------------
    def _phone_screen(self, q: np.ndarray) -> np.ndarray:
        _, tcp = self.monitor.centres(q)
        T = self.context.tcp(q[None], "tool0")[0]
        return tcp + self.config.phone_screen_offset_m * T[:3, 2]

    def _track_hand(self, t: float, points: dict[str, np.ndarray]) -> None:
        hand = points.get(self.config.hand)
        if hand is None:
            self._hand_track.clear()
            return
        self._hand_track.append((t, np.asarray(hand, dtype=np.float64).copy()))
        while len(self._hand_track) > 2 and t - self._hand_track[1][0] >= self.config.settle_window_s:
            self._hand_track.pop(0)

    def _hand_settled(self) -> bool:
        """The tracked hand moved slower than ``settle_speed_mps`` over the last ``settle_window_s``."""
        if len(self._hand_track) < 2:
            return True
        (t0, p0), (t1, p1) = self._hand_track[0], self._hand_track[-1]
        if t1 - t0 <= 0.0:
            return True
        return float(np.linalg.norm(p1 - p0)) / (t1 - t0) <= self.config.settle_speed_mps

    def _hand_at_phone(self, points: dict[str, np.ndarray], q: np.ndarray) -> bool:
        hand = points.get(self.config.hand)
        if hand is None:
            return False
        return float(np.linalg.norm(hand - self._phone_screen(q))) <= self.config.reach_tolerance_m

    def _wants_plan(self, t: float, points: dict[str, np.ndarray]) -> bool:
        if t < max(self._retry_at, self.config.warmup_s) or self.sequence >= self.config.iterations:
            return False
        if self._pending is not None:
            return True
        if self.mode == 1:
            target = self._track_target(points)
            return target is not None and (self._moved(target) or self._crowded(points))
        return self._exercise_done.is_set()

    def _crowded(self, points: dict[str, np.ndarray]) -> bool:
        """Mode 1: the person moved closer than ``keep_clear_m`` to the robot holding still (in the newest
        scene; the hand not at the phone): the target is resolved again so the robot keeps clear of a swaying
        body instead of waiting, parked, until it is touched."""
        if self._field is None or self.state not in ("idle", "clearing") or self._target is None:
            return False
        q = self.driver.state().q
        hand = points.get(self.config.hand)
        if hand is not None and float(np.linalg.norm(hand - self._phone_screen(q))) < self.config.start_clearance_m:
            return False
        centres, _ = self.monitor.centres(q)
        return self.monitor.measured_separation(centres, self._field) < self.config.keep_clear_m

    def _track_target(self, points: dict[str, np.ndarray]) -> ReachTarget | None:
        p = points.get(self.config.monitored)
        if p is None:
            return None
        return track_target(p, workspace=self.config.workspace)

    def _moved(self, target: ReachTarget) -> bool:
        # The nominal points (Eqs. 6–7) are compared: the person moved, not the search's choice.
        if self._target is None:
            return True
        return float(np.linalg.norm(target.nominal - self._target.nominal)) > self.config.track_threshold_m

    def resolve(self, target: ReachTarget) -> ReachTarget:
        """``target`` as planned to: its nominal point, or the nearest acceptable one when that is blocked in
        the current scene (:func:`hrieval.live.reach.resolve_target`; IK branch near :attr:`reference_q`)."""
        search = self.config.reach_search
        self.goal_score.prepare(
            field=self._field, reference=self.reference_q, max_joint_distance_rad=search.max_joint_distance_rad
        )
        return resolve_target(target, self.goal_score, workspace=self.config.workspace, search=search)

    @property
    def presented_target(self) -> ReachTarget | None:
        """The target of the last plan that was executed (where the robot holds, or is taking, the phone)."""
        return self._target

    @property
    def trajectory(self) -> TimedTrajectory | None:
        """The trajectory being executed (or stopped along), None between moves."""
        return None if self._exec is None else self._exec.traj

    @property
    def executing_sequence(self) -> int | None:
        """Execution sequence of the plan being executed (or stopped), None between moves."""
        return None if self._exec is None else int(self._exec.record["sequence"])

    @property
    def pending_target(self) -> ReachTarget | None:
        """The target the loop plans next (a stopped move's replan, a task's next target), None if none waits."""
        return None if self._pending is None else self._pending[0]

    def _idle(self, t: float, points: dict[str, np.ndarray]) -> None:
        """Between moves: finish after the last plan, follow the person's touches, choose the next target
        (unless one is pending) and plan to it once the retry pause and the warm-up are over."""
        q = self.driver.state().q
        if self.sequence >= self.config.iterations:
            self._finish(t)
            return
        self._follow_touch(t, points, q)
        if self._pending is None:
            self._choose_target(t, points)
        if self._pending is None or t < max(self._retry_at, self.config.warmup_s):
            return
        target, replan_of = self._pending
        self._pending = None
        self._plan_and_start(t, q, target, replan_of, points)

    def _follow_touch(self, t: float, points: dict[str, np.ndarray], q: np.ndarray) -> None:
        """Touch detection while the robot holds the phone still at its target: the hand reaches the phone
        (rising edge: in mode 1 the reaching task begins) and withdraws (falling edge: in simulation, the
        exercise is reported done, as the app would after the touch; the next move starts then)."""
        touching = self._arrived and self._hand_at_phone(points, q)
        touched, released = touching and not self._touching, self._touching and not touching
        self._touching = touching
        if touched and self.mode == 1:
            self.mode = 2
            self._mode2_index = -1
            self._emit("mode", t, mode=2, reason="the person reached the target")
        if released and self.mode == 2 and self.config.simulated_touch:
            self._exercise_done.set()
            self._emit("exercise_done", t, target=self._target.label if self._target else "")

    def _choose_target(self, t: float, points: dict[str, np.ndarray]) -> None:
        """Make the next target pending: mode 2, once the exercise is done, the next exercise's (or back to
        mode 1 after the last); mode 1, after the retry pause, the tracked reach point if the person moved
        from the last one or came too close."""
        if self.mode == 2 and self._exercise_done.is_set():
            self._next_exercise(t, points)
        if self.mode == 1 and t >= self._retry_at:
            target = self._track_target(points)
            if target is not None and (self._moved(target) or self._crowded(points)):
                self._pending = (target, None)

    def _next_exercise(self, t: float, points: dict[str, np.ndarray]) -> None:
        """The exercise is done: the next mode-2 target becomes pending, or mode 1 returns after the last."""
        cfg = self.config
        self._exercise_done.clear()
        if self._mode2_index + 1 >= len(Mode2Sequence):
            self.mode = 1
            self._mode2_index = -1
            self._emit("mode", t, mode=1, reason="reaching task complete")
            return
        self._mode2_index += 1
        label = Mode2Sequence[self._mode2_index]
        p = points.get(cfg.monitored)
        if p is not None:
            target = lateral_target(p, label, placement=cfg.placement, workspace=cfg.workspace)
            self._pending = (target, None)
            self.stats.mode2_targets.append(label)

    # -- planning -----------------------------------------------------------------------------------
    def _plan_and_start(
        self, t: float, q: np.ndarray, target: ReachTarget, replan_of: int | None, points: dict[str, np.ndarray]
    ) -> None:
        """Plan from q to ``target`` against the newest frame once the start is clear, then start the move, or
        record the failure (:meth:`_plan_failed`)."""
        # The newest frame before planning (a plan is made against the scene as it is now).
        self._scene_update(t)
        if self._wait_for_clear_start(t, q, replan_of, points):
            self._pending = (target, replan_of)
            self._set_state("clearing", t)
            return
        w_frame = time.perf_counter()
        target = self.resolve(target)
        seq, wall_start, result, traj, t_param, outcome_reason = self._plan(q, target)
        if traj is not None:
            _push(self.stats.frame_to_plan_s, time.perf_counter() - w_frame + self._last_update_cost())
        rec = self._record_base(seq, t, wall_start, q, target, result, replan_of, t_param)
        if replan_of is not None:
            self.stats.replans += 1
        if traj is None:
            reason = "; ".join(r for r in (result.reason, outcome_reason) if r)
            self._plan_failed(t, target, replan_of, {**rec, "reason": reason})
            return
        self._failures = 0
        self._target = target
        self._arrived = False
        self._touching = False
        # The move starts now: on the wall clock planning took time (on the simulated clock it took none).
        t = max(t, self.clock.now())
        self._exec = _Execution(record=rec, traj=traj, t0=t)
        self._set_state("executing", t)
        self._emit("execute", t, sequence=seq, duration_s=traj.duration_s, target=target.label, trajectory=traj)

    def _wait_for_clear_start(
        self, t: float, q: np.ndarray, replan_of: int | None, points: dict[str, np.ndarray]
    ) -> bool:
        """The start must be clear of the person (a hand at the phone withdraws first; in mode 2 and for a
        replan the hand has settled too): True while it is not and ``clear_timeout_s`` has not passed since it
        first was not; after that the plan is made anyway and its INVALID_START is recorded."""
        cfg = self.config
        hand = points.get(cfg.hand)
        near = hand is not None and float(np.linalg.norm(hand - self._phone_screen(q))) < cfg.start_clearance_m
        if (self.mode == 2 or replan_of is not None) and not self._hand_settled():
            near = True
        if near or not self.checker.check(q[None]).valid[0]:
            if self._clear_since is None:
                self._clear_since = t
            if t - self._clear_since < cfg.clear_timeout_s:
                return True
        self._clear_since = None
        return False

    def _plan_failed(self, t: float, target: ReachTarget, replan_of: int | None, rec: dict[str, Any]) -> None:
        """Record a plan that is not executed (``rec``: its record fields with the reason) and go on: a stopped
        move or a mode-2 move is tried again after a pause (a mode-2 target given up after
        ``max_target_failures``); mode 1 tries again when it next sees the (same or a new) reach point, since
        the target did not change."""
        cfg = self.config
        self.stats.plan_failures += 1
        self._store(LivePlanRecord(**rec, outcome="not_executed", safety=None, wall_end=time.time()))
        self._retry_at = t + cfg.retry_after_s
        self._failures += 1
        if replan_of is not None or self.mode == 2:
            self._pending = (target, replan_of)
            if self.mode == 2 and self._failures >= cfg.max_target_failures:
                self._pending = None  # give the target up: the next exercise follows
                self._exercise_done.set()
                self._emit("skip", t, target=target.label, failures=self._failures)
        self._set_state("idle", t)

    def _plan(
        self,
        q: np.ndarray,
        target: ReachTarget | ExternalTarget,
        *,
        planner: str | None = None,
        time_limit_s: float | None = None,
    ) -> tuple:
        """Plan from q to target with the next execution sequence (the loop's planner and time limit unless
        given): (seq, wall start, result, validated trajectory or None, its compute time, why not)."""
        cfg = self.config
        seq = self.sequence
        self.sequence += 1
        goal = PoseGoal(position=target.position, orientation_xyzw=target.orientation_xyzw)
        query = Query(start=q.copy(), goal=goal, name=f"{self.experiment}/{target.label}/{seq}")
        wall_start = time.time()
        result = self.context.plan(
            query,
            planner or cfg.planner,
            time_limit=cfg.time_limit_s if time_limit_s is None else time_limit_s,
            seed=self.seed * 100_003 + seq,
        )
        traj, t_param, why = None, 0.0, ""
        if result.solved and result.metrics is not None and result.metrics.correct:
            traj, t_param, why = self.timed_trajectory(result.path)
        elif result.solved and result.metrics is not None:
            why = result.reason or "the plan is not correct"
        return seq, wall_start, result, traj, t_param, why

    def handle_goal(
        self,
        position: np.ndarray,
        orientation_xyzw: np.ndarray,
        *,
        perceive: bool = True,
        should_stop: Callable[[], bool] | None = None,
        on_tick: Callable[[], None] | None = None,
        extra: dict[str, Any] | None = None,
        planner: str | None = None,
        time_limit_s: float | None = None,
    ) -> LivePlanRecord:
        """Plan to an external tool0 pose from the current joint state, evaluate, execute, store (blocking).

        ``planner`` / ``time_limit_s``: this goal's planner (an OMPL name or alias) and planning time limit,
        seconds, instead of the loop's (issue 17: an app or script compares planners in one session).

        The one entry for goals that do not come from the loop's own targets (the app's
        ``huro_move_robot_metric``, a ROS client). Call it between moves (not executing or stopping). The scene
        is updated first (``perceive=False``: :meth:`warm_up` first, for a loop that has not been perceiving);
        the trajectory is executed on the driver sample by sample with the loop's own execution steps: the
        rest of it is re-validated against every new frame (at the frame rate) and the robot stops along the
        path when the person steps into it, or when ``should_stop()`` turns true. No automatic replan; the
        task's target and mode are unchanged. The record (target ``"external"``) is stored and emitted as a
        ``plan`` event with ``extra`` (extra fields for the published message). ``on_tick`` is called every
        control period.
        """
        if self._exec is not None:
            raise HrievalError("a goal can be served only between moves (the loop is executing one)")
        planner = _goal_planner(planner, time_limit_s)
        prior = self.state
        if perceive:
            self.update_scene()
        else:
            self.warm_up(should_stop=should_stop, on_tick=on_tick)
        target = ExternalTarget(
            np.asarray(position, dtype=np.float64).copy(), np.asarray(orientation_xyzw, dtype=np.float64).copy()
        )
        t = self.clock.now()
        q = np.asarray(self.driver.state().q, dtype=np.float64).copy()
        seq, wall_start, result, traj, t_param, why = self._plan(q, target, planner=planner, time_limit_s=time_limit_s)
        rec = self._record_base(seq, t, wall_start, q, target, result, None, t_param)
        if traj is not None and should_stop is not None and should_stop():
            traj, why = None, "stopped before the move"
        if traj is None:
            reason = "; ".join(r for r in (result.reason, why) if r)
            record = LivePlanRecord(
                **{**rec, "reason": reason}, outcome="not_executed", safety=None, wall_end=time.time()
            )
            self._store(record, extra)
            return record
        t = max(t, self.clock.now())
        self._exec = _Execution(record=rec, traj=traj, t0=t, external=True, extra=extra)
        self._set_state("executing", t)
        self._emit(
            "execute", t, sequence=seq, duration_s=traj.duration_s, target=target.label, external=True, trajectory=traj
        )
        try:
            self._execute_external(t, should_stop, on_tick)
        finally:
            self._exec = None
            self._set_state(prior, self.clock.now())
        return self.records[-1]

    def _execute_external(
        self, t: float, should_stop: Callable[[], bool] | None, on_tick: Callable[[], None] | None
    ) -> None:
        """Execute (and stop along) the trajectory of :meth:`handle_goal` started at ``t``, a control period a
        step, with a scene update at the frame rate, until the execution ends; a stop when ``should_stop()``."""
        assert self._exec is not None
        traj = self._exec.traj
        frame_period = 1.0 / self.config.frame_rate_hz
        last_update = t
        while self._exec is not None:
            t = self.clock.now()
            if self.state == "executing":
                if should_stop is not None and should_stop():
                    self._begin_stop(t, min(self._exec.index + 1, len(traj) - 1), reason="stop requested")
                else:
                    if t - last_update >= frame_period:
                        self.update_scene(t)
                        last_update = t
                    self._execute_step(t)
            else:
                self._stop_step(t)
            if on_tick is not None:
                on_tick()
            self.clock.sleep_until(t + self._dt)

    def halt(self, reason: str) -> LivePlanRecord | None:
        """Stop now, without a stop along the path (the robot is held where it is by the caller: a ROS node's
        safety stop on stale data); the move is recorded as stopped and, for the loop's own targets, replanned
        from where the robot is once the loop is stepped again. Returns the stored record, None when idle."""
        ex = self._exec
        if ex is None:
            return None
        t = self.clock.now()
        ex.stops += 1
        self.stats.stops += 1
        self._emit("stop", t, sequence=ex.record["sequence"], reason=reason, hold=True)
        self.driver.stop(float(np.max(self.model.acceleration_limit)))
        self._end_execution(t, "stopped", reason=reason)
        return self.records[-1]

    @property
    def executing_index(self) -> int | None:
        """Index of the sample of the executing trajectory commanded last (None: no move, or stopping)."""
        ex = self._exec
        return ex.index if ex is not None and self.state == "executing" else None

    def stop_along_path(self, reason: str, *, blocked_index: int | None = None) -> bool:
        """Begin the stop along the path now (the loop's decelerating samples; for its own targets a replan
        follows), as when the rest of the trajectory is blocked in the scene: for a caller with evidence of its
        own (a ROS node: the newest frame's hits on the rest of the path). ``blocked_index``: the first
        blocked sample, if known. True when a stop began (False: no move executing)."""
        ex = self._exec
        if ex is None or self.state != "executing":
            return False
        last = len(ex.traj) - 1
        blocked = min(ex.index + 1, last) if blocked_index is None else int(np.clip(blocked_index, 0, last))
        self._begin_stop(self.clock.now(), blocked, reason=reason)
        return True

    def revalidate(self) -> bool:
        """Re-validate the rest of the executing trajectory against the current scene now and, when the person
        stepped into it, begin the stop along the path, as a control step does after a scene update. For a
        caller that takes frames into the scene as they arrive (:meth:`update_scene`, a ROS node), so the stop
        does not wait for the next step. True when a stop began (False: nothing executes, or the rest is clear)."""
        ex = self._exec
        if ex is None or self.state != "executing" or ex.index >= len(ex.traj) - 1:
            return False
        w0 = time.perf_counter()
        valid = self.checker.check(ex.traj.q[ex.index + 1 :]).valid
        _push(self.stats.revalidate_s, time.perf_counter() - w0)
        if valid.all():
            return False
        self._begin_stop(self.clock.now(), ex.index + 1 + int(np.flatnonzero(~valid)[0]))
        return True

    def timed_trajectory(self, path: np.ndarray) -> tuple[TimedTrajectory | None, float, str]:
        """The validated time-parameterised trajectory of a path, its compute time, and why not if None.

        The spline through the waypoints may cut a corner of the validated polyline (≈ 0.01 rad); when a
        sample is invalid, or TOPP-RA finds no parameterisation of the spline, the polyline is subdivided
        (×4, then ×16) so the spline hugs it, and tried again.
        """
        cfg = self.config
        total = 0.0
        reason = ""
        for factor in (1, 4, 16):
            dense = path if factor == 1 else subdivide(path, factor)
            w0 = time.perf_counter()
            try:
                traj = parameterize(
                    dense,
                    velocity_limit=self.model.velocity_limit,
                    acceleration_limit=self.model.acceleration_limit,
                    period_s=cfg.control_period_s,
                    velocity_scale=cfg.velocity_scale,
                    acceleration_scale=cfg.acceleration_scale,
                    gridpoints=max(100, min(400, len(dense))),
                )
            except HrievalError as exc:
                # TOPP-RA can fail on a badly conditioned spline (a sharp corner); the subdivided path
                # gives a tamer one. A path none of them parameterises is not executed (recorded).
                total += time.perf_counter() - w0
                reason = f"time parameterisation failed (path subdivided x{factor}): {exc}"
                continue
            total += traj.compute_time_s
            valid = self.checker.check(traj.q).valid
            if valid.all():
                return traj, total, ""
            bad = int(np.flatnonzero(~valid)[0])
            reason = f"time-parameterised sample {bad} of {len(traj)} is invalid (path subdivided x{factor})"
        return None, total, reason

    def _last_update_cost(self) -> float:
        return self.stats.scene_update_s[-1] if self.stats.scene_update_s else 0.0

    def _record_base(self, seq, t, wall_start, q, target, result: PlanResult, replan_of, t_param) -> dict:
        m = result.metrics
        metrics = {}
        if m is not None:
            metrics = {
                "length": m.length,
                "smoothness": m.smoothness,
                "clearance": m.clearance_mean,
                "clearance_min": m.clearance_min,
                "tcp_length_m": m.tcp_length_m,
                "correct": float(m.correct),
                "waypoints": float(m.waypoints),
            }
        times = result.times
        nominal = getattr(target, "nominal", None)  # an external goal (the bridge) has none
        return {
            "run_id": self.run_id,
            "sequence": seq,
            "mode": self.mode,
            "target": target.label,
            "experiment": self.experiment,
            "planner": result.planner,
            "input": getattr(self.scene, "input", ""),
            "seed": int(result.seed or 0),
            "scene_time_s": float(t),
            "wall_start": wall_start,
            "start": tuple(float(x) for x in q),
            "goal_position": tuple(float(x) for x in target.position),
            "goal_orientation_xyzw": tuple(float(x) for x in target.orientation_xyzw),
            "goal_nominal_position": tuple(float(x) for x in nominal) if nominal is not None else None,
            "goal_offset_deg": float(getattr(target, "offset_deg", 0.0)),
            "goal_rule": str(getattr(target, "rule", "external")),
            **displacement_fields(target),
            "status": result.status.name,
            "reason": result.reason,
            "times_s": {
                "ppt": times.plan,
                "it": times.interpolate,
                "st": times.simplify,
                "pt": times.process,
                "T": times.total,
            },
            "metrics": metrics,
            "metrics_time_s": times.process,
            "replan_of": replan_of,
            "trajectory_s": 0.0,
            "parameterize_time_s": t_param,
            "path": result.path,
        }

    # -- executing ----------------------------------------------------------------------------------
    def _sample(self, t: float, q: np.ndarray) -> None:
        ex = self._exec
        assert ex is not None  # called only while a trajectory executes
        centres, tcp = self.monitor.centres(q)
        ex.samples_t.append(t)
        ex.samples_tcp.append(tcp)
        shapes = self.person_shapes(t) if self.person_shapes is not None else ()
        ex.sep_true.append(self.monitor.true_separation(centres, shapes) if shapes else np.inf)
        ex.sep_measured.append(self.monitor.measured_separation(centres, self._field))

    def _next_index(self, t: float, start_t: float, index: int, n: int) -> int:
        """The sample due at t + dt: one step on in scene time, more if a wall-clock loop fell behind."""
        due = int(round((t + self._dt - start_t) / self._dt))
        return min(n - 1, max(index + 1, due))

    def _execute_step(self, t: float) -> None:
        ex = self._exec
        assert ex is not None  # called only while a trajectory executes
        traj = ex.traj
        if ex.index == 0 and not ex.samples_t:
            self._sample(t, self.driver.state().q)
        # Re-validate the rest of the trajectory against the newest scene.
        if self._last_update_t == t and ex.index < len(traj) - 1:
            w0 = time.perf_counter()
            valid = self.checker.check(traj.q[ex.index + 1 :]).valid
            _push(self.stats.revalidate_s, time.perf_counter() - w0)
            if not valid.all():
                first = ex.index + 1 + int(np.flatnonzero(~valid)[0])
                self._begin_stop(t, first)
                return
        if ex.index >= len(traj) - 1:
            self._end_execution(t, "completed")
            return
        ex.index = self._next_index(t, ex.t0, ex.index, len(traj))
        self.driver.command(traj.q[ex.index], traj.qd[ex.index], t + self._dt)
        self._sample(t + self._dt, traj.q[ex.index])
        if ex.index == len(traj) - 1:
            self._end_execution(t + self._dt, "completed")

    def _begin_stop(self, t: float, blocked_index: int, *, reason: str = "the person stepped into it") -> None:
        ex = self._exec
        assert ex is not None  # called only while a trajectory executes
        ex.stopping = ex.traj.stop_from(ex.index)
        ex.stops += 1
        ex.stop_reason = reason
        self.stats.stops += 1
        ex.index = 0
        ex.stop_t0 = t
        self._set_state("stopping", t)
        self._emit(
            "stop",
            t,
            sequence=ex.record["sequence"],
            blocked_at_s=float(ex.traj.time_s[blocked_index]),
            stop_duration_s=ex.stopping.duration_s,
            reason=reason,
            trajectory=ex.stopping,
        )
        self._stop_step(t)

    def _stop_step(self, t: float) -> None:
        ex = self._exec
        assert ex is not None  # called only while a trajectory executes
        stop = ex.stopping
        assert stop is not None  # set by _begin_stop
        if ex.index >= len(stop) - 1:
            self.driver.stop(float(np.max(stop.acceleration_limit)))
            self._end_execution(t, "stopped")
            return
        ex.index = self._next_index(t, ex.stop_t0, ex.index, len(stop))
        self.driver.command(stop.q[ex.index], stop.qd[ex.index], t + self._dt)
        self._sample(t + self._dt, stop.q[ex.index])
        if ex.index == len(stop) - 1:
            self.driver.stop(float(np.max(stop.acceleration_limit)))
            self._end_execution(t + self._dt, "stopped")

    def _end_execution(self, t: float, outcome: str, *, reason: str | None = None) -> None:
        ex = self._exec
        assert ex is not None  # called only while a trajectory executes
        self._exec = None
        safety: PlanSafety = plan_safety(
            time_s=np.asarray(ex.samples_t),
            tcp_m=np.asarray(ex.samples_tcp),
            separation_true_m=np.asarray(ex.sep_true),
            separation_measured_m=np.asarray(ex.sep_measured),
            stops=ex.stops,
            replans=1 if ex.record["replan_of"] is not None else 0,
            params=self.config.ssm,
        )
        rec = {**ex.record, "trajectory_s": ex.traj.duration_s}
        if reason:
            rec["reason"] = "; ".join(r for r in (rec["reason"], f"halted: {reason}") if r)
        elif outcome == "stopped" and ex.stop_reason:
            rec["reason"] = "; ".join(r for r in (rec["reason"], f"stopped: {ex.stop_reason}") if r)
        self._store(
            LivePlanRecord(
                **rec,
                outcome=outcome,
                executed_s=float(t - ex.t0),
                scene_updates=ex.updates,
                safety=safety,
                wall_end=time.time(),
            ),
            ex.extra,
        )
        if ex.external:
            return  # handle_goal restores the state; the task's target and mode are unchanged
        assert self._target is not None  # the loop's own moves execute self._target
        if outcome == "stopped":
            # Replan to the same target from where the robot stopped.
            self._pending = (self._target, ex.record["sequence"])
            self._set_state("idle", t)
            return
        self._arrived = True
        self._set_state("idle", t)
        if self.mode == 2:
            self._emit("exercise_ready", t, target=self._target.label, position=self._target.position.tolist())

    def _store(self, record: LivePlanRecord, extra: dict[str, Any] | None = None) -> None:
        self.records.append(record)
        if len(self.records) > _WINDOW:
            del self.records[: len(self.records) - _WINDOW]
        if self.sink is not None:
            self.sink.write(record)
        self._emit("plan", record.scene_time_s, record=record, extra=extra)

    def config_dict(self) -> dict[str, Any]:
        d = asdict(self.config)
        d["ssm"] = asdict(self.config.ssm)
        return d
