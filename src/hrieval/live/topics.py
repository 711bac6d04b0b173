"""The live loop's topics on the rosbridge endpoint: the phone app drives Algorithm 1, every plan is published.

Only topic wiring: parsing what comes in, building what goes out, and when. Planning, execution, the scene
update and storage are the loop's (:class:`~hrieval.live.loop.LiveLoop`, external goals through
:meth:`LiveLoop.handle_goal`).

:func:`attach_to_bridge` is what ``hrieval serve --experiment E1`` runs. It builds the live loop of the
experiment (:func:`~hrieval.live.session.build_live`, waiting for the app's "start tracking"), runs it on a
worker thread (``hrieval-live``) and wires it to the topics of ``docs/topics.md``:

==============================  =========  ==================================================================
topic                           direction  what happens
==============================  =========  ==================================================================
``/huro_app_circle``            in         ``{data: true}`` in mode 2: :meth:`LiveLoop.exercise_done` (the next
                                           reaching step). In mode 1 there is no exercise to finish: ignored.
``/hu_app_user_tracking``       in         ``true``: :meth:`LiveLoop.start_tracking` (or resume); ``false``:
                                           pause (the loop is not stepped once its current move ended; the
                                           robot holds still; goals are still served)
``huro_move_robot_metric``      in         plan to that ``tool0`` pose, evaluate, execute (below)
``/hrieval/goal_planner``       in         the planner (and time limit) of the goals that follow:
                                           ``std_msgs/String`` "RRTConnect", or JSON ``{"planner": "PRM",
                                           "time_limit": 0.5}``; "" (or ``{}``) back to the loop's own
``/hrieval/app_session``        in         who and what (``std_msgs/String`` JSON ``{"participant": "P07",
                                           "exercise": "touch"}``) of the app sessions stored (below)
``/hrieval/plan_metrics``       out        every plan's record (latched)
``/hrieval/loop_state``         out        mode, iteration, planner, experiment, status (latched, on change)
``/joint_states``               out        ~30 Hz while the robot moves, 1 Hz otherwise
``/hrieval/scene``              out        robot, person, occupied cells, ~2 Hz (latched)
``/hrieval/scene_rate``         out        1 / mean scene-update time of the last 30 updates, once a second
``/rosout``                     out        rejected input (``rosgraph_msgs/Log``, level WARN)
==============================  =========  ==================================================================

**Threads.** Bridge callbacks only parse and queue (they never block); everything else — stepping the
loop, planning, executing, publishing — happens on the worker thread, so the loop is never touched from
two threads.

**Goals from ``huro_move_robot_metric``.** The loop plans to targets it computes itself (Eqs. 6–7); an
external goal goes through the loop's one public entry for them, :meth:`LiveLoop.handle_goal`, on the same
worker thread: it waits until the loop is between moves (not executing or stopping, not waiting for the
person to clear), which pauses the loop while it runs. The loop updates the scene, plans with its planner
from the robot's current joint state, time-parameterises and validates the trajectory, executes it with its
own execution steps (re-validating the rest of it on every new frame, stopping along the path when the
person steps into it; no automatic replan: the client sends the goal again), and stores the record with its
next execution sequence, ``target: "external"``; this module publishes it. Frames
``base_link``, ``world`` and ``""`` are accepted (they coincide here); others are rejected with a
``/rosout`` warning. A goal that arrives while another waits replaces it (newest wins).

**App sessions.** The app's topics are also the person's side of the study: tracking on/off opens and
ends an app session, every ``/huro_app_circle`` is a repetition of the current exercise, stored as it
arrives in the run's database beside its plans (:mod:`hrieval.live.app_sessions`, :mod:`hrieval.store.app`).

**Clocks.** ``realtime=True``: the wall clock (planning and perception take the time they take).
``realtime=False``: :class:`PacedClock`, the simulated clock (computing costs no scene time, so the
person's script is deterministic) paced to the wall clock. The loop is not stepped until the app starts
tracking, so with the paced clock the person's script starts then.

The module never prints; it logs to ``logging.getLogger("hrieval.live.topics")``.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from hrieval.errors import HrievalError
from hrieval.live.clock import SimClock

if TYPE_CHECKING:  # the loop and what it needs are imported on the worker thread (a second or so)
    from hrieval.live.app_sessions import AppSessionRecorder
    from hrieval.live.loop import LiveEvent, LiveLoop, LoopConfig
    from hrieval.live.records import LivePlanRecord, RecordSink

log = logging.getLogger(__name__)

TOPIC_CIRCLE = "/huro_app_circle"
TOPIC_TRACKING = "/hu_app_user_tracking"
TOPIC_GOAL = "huro_move_robot_metric"
TOPIC_GOAL_PLANNER = "/hrieval/goal_planner"
TOPIC_APP_SESSION = "/hrieval/app_session"
TOPIC_METRICS = "/hrieval/plan_metrics"
TOPIC_LOOP = "/hrieval/loop_state"
TOPIC_SCENE = "/hrieval/scene"
TOPIC_SCENE_RATE = "/hrieval/scene_rate"
TOPIC_JOINTS = "/joint_states"
TOPIC_ROSOUT = "/rosout"

#: Frames a goal on ``huro_move_robot_metric`` may be given in: the robot base is the world origin.
GOAL_FRAMES = ("base_link", "world", "")
MESSAGE_VERSION = 1
NODE_NAME = "/hrieval_live"
_ROSOUT_WARN = 4
_MAX_OCCUPIED = 20_000
_SCENE_VOXEL_M = 0.05
_STATUS = {
    "waiting": "waiting for the app",
    "idle": "idle",
    "clearing": "waiting for the person to clear",
    "executing": "executing",
    "stopping": "stopping",
    "done": "finished",
}


@dataclass(frozen=True)
class PublishRates:
    """How often the bridge publishes what changes continuously (wall time)."""

    joint_states_hz: float = 30.0
    """``/joint_states`` while the robot moves."""
    idle_joint_states_hz: float = 1.0
    """``/joint_states`` while it holds still (so a page opened late shows the joints)."""
    scene_hz: float = 2.0
    """``/hrieval/scene``."""
    scene_rate_period_s: float = 1.0
    """``/hrieval/scene_rate`` (only when scene updates happened since the last one)."""


class PacedClock(SimClock):
    """The simulated clock (scene time advances only through :meth:`sleep_until`), paced to the wall clock.

    Computing costs no scene time, as with :class:`~hrieval.live.clock.SimClock`; ``sleep_until`` also waits
    until the wall clock has caught up (``speed`` scene seconds per wall second). When scene time lags the
    wall clock by more than ``max_lag_s`` (a plan took a while), the pacing restarts from now instead of
    running fast to catch up.
    """

    def __init__(self, speed: float = 1.0, *, max_lag_s: float = 0.1) -> None:
        if not speed > 0:
            raise HrievalError(f"clock speed must be > 0; got {speed}")
        super().__init__()
        self.speed = float(speed)
        self.max_lag_s = float(max_lag_s)
        self._w0 = time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        super().sleep_until(t_s)
        due = self._w0 + self.now() / self.speed
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -self.max_lag_s:
            self._w0 -= delay


@dataclass(frozen=True)
class GoalRequest:
    """A goal from ``huro_move_robot_metric``."""

    position: np.ndarray
    """(3,) float64 world position of tool0, metres."""
    orientation_xyzw: np.ndarray
    """(4,) float64 unit quaternion."""
    frame_id: str = ""
    stamp: dict[str, int] = field(default_factory=dict)
    seq: int | None = None
    planner: str | None = None
    """This goal's planner (OMPL name); None: the loop's."""
    time_limit_s: float | None = None
    """This goal's planning time limit, seconds; None: the loop's."""


@dataclass(frozen=True)
class GoalPlanner:
    """What ``/hrieval/goal_planner`` set for the goals that follow (None: the loop's own)."""

    planner: str | None = None
    time_limit_s: float | None = None


def parse_goal_planner(data: object) -> GoalPlanner:
    """The setting of a ``/hrieval/goal_planner`` message's ``data``: a planner name ("RRTConnect", an alias),
    or JSON ``{"planner": name, "time_limit": seconds}`` (both keys optional); "" or ``{}`` resets.

    Raises:
        ValueError: not a string, bad JSON, an unknown planner (the message lists the valid ones), unknown
            keys, or a time limit that is not a positive number of seconds (at most 600).
    """
    from hrieval.errors import PlanningError
    from hrieval.live.messages import string_data, string_json_object
    from hrieval.planning.configs import resolve_planner

    text = string_data(data).strip()
    spec: dict[str, Any]
    if text.startswith("{"):
        spec = string_json_object(text, ("planner", "time_limit"), "{planner, time_limit}")
    else:
        spec = {"planner": text} if text else {}
    planner = spec.get("planner")
    if planner is not None and not isinstance(planner, str):
        raise ValueError(f"planner must be a string; got {planner!r}")
    try:
        name = resolve_planner(planner) if planner else None
    except PlanningError as exc:
        raise ValueError(str(exc)) from None
    limit = spec.get("time_limit")
    if limit is not None:
        if isinstance(limit, bool) or not isinstance(limit, int | float) or not (0 < float(limit) <= 600):
            raise ValueError(f"time_limit must be a number of seconds in (0, 600]; got {limit!r}")
        limit = float(limit)
    return GoalPlanner(name, limit)


def parse_pose_stamped(msg: Mapping[str, Any]) -> GoalRequest:
    """The goal of a ``geometry_msgs/PoseStamped`` message (rosbridge JSON).

    Raises:
        ValueError: a field is missing or not finite, the quaternion is zero, or the frame is not one of
            :data:`GOAL_FRAMES`.
    """
    try:
        header = msg.get("header") or {}
        frame = str(header.get("frame_id") or "")
        pose = msg["pose"]
        p, o = pose["position"], pose["orientation"]
        position = np.array([float(p[k]) for k in "xyz"], dtype=np.float64)
        quat = np.array([float(o[k]) for k in "xyzw"], dtype=np.float64)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"not a geometry_msgs/PoseStamped: {exc!r}") from None
    if frame.lstrip("/") not in GOAL_FRAMES:
        accepted = ", ".join(repr(f) for f in GOAL_FRAMES)
        raise ValueError(f"frame_id {frame!r} is not accepted; give the pose in {accepted}")
    if not (np.isfinite(position).all() and np.isfinite(quat).all()):
        raise ValueError("the pose has a non-finite value")
    n = float(np.linalg.norm(quat))
    if n < 1e-6:
        raise ValueError("the orientation quaternion is zero")
    raw = header.get("stamp")
    stamp: dict[str, int] = dict(raw) if isinstance(raw, dict) else {}
    seq = header.get("seq")
    return GoalRequest(position, quat / n, frame, stamp, seq if isinstance(seq, int) else None)


# -- messages ---------------------------------------------------------------------------------------------


def _num(x: Any) -> float | None:
    """A finite float, else None (JSON has no NaN or infinity that browsers accept)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _compact(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if v is not None}


def _ros_time(unix_s: float) -> dict[str, int]:
    secs = int(unix_s)
    return {"secs": secs, "nsecs": int(round((unix_s - secs) * 1e9)) % 1_000_000_000}


def mode_name(mode: int) -> str:
    """``"tracking"`` (Algorithm 1 mode 1) or ``"reaching"`` (mode 2)."""
    return "reaching" if mode == 2 else "tracking"


def _safety_fields(safety: Any) -> dict[str, Any]:
    """The separation, stop and contact figures of an executed plan (none for a plan not executed)."""
    if safety is None:
        return {}
    figures, measured = safety.figures, safety.measured
    return {
        "min_separation_m": _num(figures.min_separation_m) if figures is not None else None,
        "min_separation_measured_m": _num(measured.min_separation_m) if measured is not None else None,
        "stops": int(safety.stops),
        "collisions": int(safety.collisions),
        "penetration_max_m": _num(safety.penetration_max_m),
    }


def _goal_fields(record: LivePlanRecord) -> dict[str, Any]:
    """Where the plan went: the goal pose, the nominal target it was moved from, and the rule."""
    nominal = record.goal_nominal_position
    return {
        "goal_position_m": [round(float(x), 4) for x in record.goal_position],
        "goal_orientation_xyzw": [round(float(x), 6) for x in record.goal_orientation_xyzw],
        "goal_nominal_position_m": [round(float(x), 4) for x in nominal] if nominal is not None else None,
        "goal_offset_deg": _num(record.goal_offset_deg),
        "goal_rule": record.goal_rule,
    }


def plan_metrics_message(record: LivePlanRecord, *, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The JSON object of ``/hrieval/plan_metrics`` for one plan record (``docs/topics.md``).

    Unknown figures (a plan not executed has no separation; TPIx needs other planners) are left out, and
    so is every non-finite number.
    """
    times = record.times_s or {}
    m = record.metrics or {}
    msg = {
        "version": MESSAGE_VERSION,
        "iteration": int(record.sequence),
        "mode": mode_name(record.mode),
        "target": record.target,
        "planner": record.planner,
        "experiment": record.experiment,
        "input": record.input,
        "run_id": record.run_id,
        "status": record.status,
        "reason": record.reason,
        "outcome": record.outcome,
        "planning_time_s": _num(times.get("T")),
        "times_s": _compact(
            {
                "plan": _num(times.get("ppt")),
                "interpolate": _num(times.get("it")),
                "simplify": _num(times.get("st")),
                "process": _num(times.get("pt")),
            }
        ),
        "length": _num(m.get("length")),
        "tcp_length_m": _num(m.get("tcp_length_m")),
        "smoothness": _num(m.get("smoothness")),
        "clearance_mean_m": _num(m.get("clearance")),
        "clearance_min_m": _num(m.get("clearance_min")),
        **_safety_fields(record.safety),
        "replan_of": record.replan_of,
        "trajectory_s": _num(record.trajectory_s),
        "executed_s": _num(record.executed_s),
        **_goal_fields(record),
        "scene_time_s": _num(record.scene_time_s),
        "stamp": _ros_time(record.wall_end or time.time()),
    }
    return _compact({**msg, **(extra or {})})


def _string(data: Mapping[str, Any]) -> dict[str, str]:
    return {"data": json.dumps(data, allow_nan=False, separators=(",", ":"))}


# -- the bridge -------------------------------------------------------------------------------------------


class LiveBridge:
    """The live loop of one experiment wired to a :class:`~hrieval.server.bridge.BridgeServer`.

    :meth:`start` builds the loop on the worker thread and subscribes (raises when the loop cannot be
    built); :meth:`close` stops the worker (the robot is stopped, the run's summary stored) and
    unsubscribes. :func:`attach_to_bridge` is the blocking form.
    """

    def __init__(
        self,
        bridge: Any,
        *,
        experiment: str,
        planner: str,
        input: str = "depth",
        db_path: str | None = "hrieval.db",
        stop: threading.Event | None = None,
        realtime: bool = True,
        seed: int = 0,
        config: LoopConfig | None = None,
        iterations: int = 1_000_000,
        rates: PublishRates = PublishRates(),
        clock_speed: float = 1.0,
        **options: Any,
    ) -> None:
        # Nothing heavy here: start() subscribes before the loop (and its imports) is built, and a wrong
        # experiment, planner or input fails the build, which start() raises.
        self.experiment = experiment
        self.planner = planner
        self.bridge = bridge
        self.input = input
        self.db_path = db_path
        self.stop_event = stop if stop is not None else threading.Event()
        self.realtime = bool(realtime)
        self.seed = int(seed)
        self._config = config
        self.config: LoopConfig | None = None
        """The loop's settings, once built (``config`` with ``wait_for_start``)."""
        self.iterations = int(iterations)
        self.rates = rates
        self.clock_speed = float(clock_speed)
        self.options = options
        self._loop: LiveLoop | None = None
        self.operator: Any = None
        self._sink: RecordSink | None = None
        self.error: BaseException | None = None
        self.circles = 0
        """``{data: true}`` messages received on /huro_app_circle."""
        self._commands: queue.Queue[tuple[str, Any, float]] = queue.Queue(maxsize=1000)  # kind, value, Unix time
        self._halt = threading.Event()
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self._subs: list[Any] = []
        self._subs_lock = threading.Lock()
        self._needs_warmup = False  # perceive before the loop's first plans after a start or resume
        self._started = False  # the app asked to start tracking
        self._paused = False  # ... and then to stop
        self._goal: GoalRequest | None = None
        self._goal_planner = GoalPlanner()  # what /hrieval/goal_planner set for the goals that follow
        self._activity = ""  # what an external goal is doing, for the loop state
        self._awaiting: str | None = None  # in mode 2, the robot waits for the exercise (at this target)
        self._scene_goal: list[float] | None = None
        self._last_state: dict[str, Any] | None = None
        self._joint_seq = 0
        self._next_joints = 0.0
        self._next_scene = 0.0
        self._next_rate = 0.0
        self._rate_updates = 0
        self._wall_start = 0.0
        self._links: list[str] = []
        self._kin: Any = None
        self.app: AppSessionRecorder | None = None
        """The app sessions of the run (once built)."""

    @property
    def loop(self) -> LiveLoop:
        """The live loop (once :meth:`start` returned). Touch it only from its thread, or read it."""
        if self._loop is None:
            raise HrievalError("the live loop is not built yet")
        return self._loop

    @property
    def sink(self) -> RecordSink:
        if self._sink is None:
            raise HrievalError("the live loop is not built yet")
        return self._sink

    # -- lifecycle ------------------------------------------------------------------------------------
    def start(self, timeout_s: float = 120.0) -> LiveBridge:
        """Subscribe, build the loop (on the worker thread), publish the first state; raises on failure.

        The subscriptions come first, so that what a client sends while the loop is being built (a second
        or two) waits in the queue instead of being lost.
        """
        if self._thread is not None:
            raise HrievalError("the live bridge is already started")
        for topic, type_ in (
            (TOPIC_METRICS, "std_msgs/String"),
            (TOPIC_LOOP, "std_msgs/String"),
            (TOPIC_SCENE, "std_msgs/String"),
            (TOPIC_SCENE_RATE, "std_msgs/Float32"),
            (TOPIC_JOINTS, "sensor_msgs/JointState"),
            (TOPIC_ROSOUT, "rosgraph_msgs/Log"),
        ):
            self.bridge.advertise(topic, type=type_)
        try:
            for topic, type_, callback in (
                (TOPIC_CIRCLE, "std_msgs/Bool", self._on_circle),
                (TOPIC_TRACKING, "std_msgs/Bool", self._on_tracking),
                (TOPIC_GOAL, "geometry_msgs/PoseStamped", self._on_goal),
                (TOPIC_GOAL_PLANNER, "std_msgs/String", self._on_goal_planner),
                (TOPIC_APP_SESSION, "std_msgs/String", self._on_app_session),
            ):
                sub = self.bridge.subscribe(topic, callback, type=type_)
                with self._subs_lock:
                    self._subs.append(sub)
        except BaseException:
            self._unsubscribe()
            raise
        self._thread = threading.Thread(target=self._run, name="hrieval-live", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            self.close(0.0)
            raise HrievalError(f"the live loop was not built within {timeout_s:g} s")
        if self.error is not None:
            self.close(5.0)
            raise HrievalError(f"the live loop could not be built: {self.error}") from self.error
        return self

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop the worker and unsubscribe; safe to call twice. Raises nothing; see :attr:`error`."""
        self._halt.set()
        self._unsubscribe()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.error("the live loop did not stop within %.1f s", timeout_s)

    def _stopping(self) -> bool:
        return self._halt.is_set() or self.stop_event.is_set()

    def _unsubscribe(self) -> None:
        with self._subs_lock:
            subs, self._subs = self._subs, []
        for sub in subs:
            try:
                sub.unsubscribe()
            except Exception:  # the bridge may already be stopped
                log.debug("unsubscribe failed", exc_info=True)

    # -- bridge callbacks (callback thread: parse and queue, never block) ---------------------------------
    def _put(self, command: tuple[str, Any]) -> None:
        try:
            self._commands.put_nowait((*command, time.time()))  # when it arrived: the app sessions' times
        except queue.Full:
            log.warning("live bridge: command queue full, %s dropped", command[0])

    def _on_circle(self, msg: dict[str, Any]) -> None:
        if msg.get("data") is True:
            self._put(("circle", True))

    def _on_tracking(self, msg: dict[str, Any]) -> None:
        data = msg.get("data")
        if isinstance(data, bool):
            self._put(("tracking", data))

    def _on_app_session(self, msg: dict[str, Any]) -> None:
        from hrieval.live.app_sessions import parse_app_setting

        try:
            setting = parse_app_setting(msg.get("data"))
        except ValueError as exc:
            self._warn(f"{TOPIC_APP_SESSION}: rejected (the sessions keep the participant and exercise): {exc}")
            return
        self._put(("app_session", setting))

    def _on_goal(self, msg: dict[str, Any]) -> None:
        try:
            goal = parse_pose_stamped(msg)
        except ValueError as exc:
            self._warn(f"{TOPIC_GOAL}: goal rejected: {exc}")
            return
        self._put(("goal", goal))

    def _on_goal_planner(self, msg: dict[str, Any]) -> None:
        try:
            setting = parse_goal_planner(msg.get("data"))
        except ValueError as exc:
            self._warn(f"{TOPIC_GOAL_PLANNER}: rejected (the goals keep the planner set before): {exc}")
            return
        self._put(("goal_planner", setting))

    def _warn(self, text: str) -> None:
        log.warning("%s", text)
        now = time.time()
        self.bridge.publish(
            TOPIC_ROSOUT,
            {
                "header": {"seq": 0, "stamp": _ros_time(now), "frame_id": ""},
                "level": _ROSOUT_WARN,
                "name": NODE_NAME,
                "msg": text,
                "file": __name__,
                "function": "",
                "line": 0,
                "topics": [TOPIC_GOAL],
            },
            type="rosgraph_msgs/Log",
        )

    # -- the worker -----------------------------------------------------------------------------------
    def _build(self) -> None:
        from hrieval.live.loop import LoopConfig
        from hrieval.live.records import MemorySink
        from hrieval.live.session import build_live
        from hrieval.live.storage import StoreSink

        # The app's taps report the exercises in mode 2, so the simulated person's touch does not (unless a
        # config says otherwise); the loop waits for "start tracking".
        self.config = replace(self._config or LoopConfig(simulated_touch=False), wait_for_start=True)
        sink: RecordSink = StoreSink(self.db_path, source="hrieval serve") if self.db_path else MemorySink()
        self._sink = sink
        options = dict(self.options)
        loop, operator = build_live(
            self.experiment,
            self.planner,
            input=self.input,
            iterations=self.iterations,
            seed=self.seed,
            sink=sink,
            on_event=self._on_event,
            realtime=self.realtime,
            config=self.config,
            **options,
        )
        if not self.realtime:
            loop.clock = PacedClock(self.clock_speed)
        self._loop, self.operator = loop, operator
        self.experiment, self.planner = loop.experiment, loop.config.planner
        from hrieval.robot.kinematics import Kinematics

        model = loop.model
        chain, i = [], model.link_index("tool0")
        while i >= 0 and int(model.link_parent[i]) >= 0:  # tool0 up to (not including) the root
            chain.append(model.link_names[i])
            i = int(model.link_parent[i])
        self._links = chain[::-1]
        self._kin = Kinematics(model, self._links)
        info = {
            "kind": "live",
            "source": "serve",
            "experiment": loop.experiment,
            "planner": loop.config.planner,
            "input": self.input,
            "seed": self.seed,
            "realtime": self.realtime,
            "config": loop.config_dict(),
        }
        sink.begin_run(loop.run_id, info)
        from hrieval.live.app_sessions import AppSessionRecorder
        from hrieval.live.storage import StoreSink as _Sink

        self.app = AppSessionRecorder(
            self.db_path,
            campaign_id=sink.campaign_of(loop.run_id) if isinstance(sink, _Sink) else None,
            info={"run_id": loop.run_id, "experiment": loop.experiment, "source": "hrieval serve"},
        )

    def _run(self) -> None:
        try:
            self._build()
        except BaseException as exc:  # reported by start()
            self.error = exc
            if self._sink is not None:
                self._sink.close()
            self._ready.set()
            return
        self._wall_start = time.perf_counter()
        self._ready.set()
        try:
            self._tick(force=True)
            while not self._stopping():
                self._drain(0.0)
                loop = self.loop
                if self._goal is not None and self._between_moves():
                    goal, self._goal = self._goal, None
                    self._move_to(goal)
                elif self._steppable():
                    if self._needs_warmup:
                        self._needs_warmup = False
                        loop.warm_up(should_stop=self._stopping, on_tick=lambda: self._tick(moving=False))
                    loop.step()
                else:
                    self._drain(0.02)
                self._tick()
        except Exception as exc:
            self.error = exc
            log.exception("the live loop failed")
        finally:
            self._shutdown()

    def _between_moves(self) -> bool:
        """Whether a goal may be served now: the loop is not moving the robot, nor about to (clearing)."""
        state = self.loop.state
        return state in ("waiting", "idle", "done") or (state == "clearing" and not self._steppable())

    def _steppable(self) -> bool:
        state = self.loop.state
        if state == "done" or not self._started:
            return False
        # Paused: the current move ends first.
        return not self._paused or state in ("executing", "stopping")

    def _drain(self, block_s: float) -> None:
        try:
            command = self._commands.get(timeout=block_s) if block_s > 0 else self._commands.get_nowait()
        except queue.Empty:
            return
        while True:
            self._command(*command)
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return

    def _command(self, kind: str, value: Any, at: float) -> None:
        """One queued message (``at``: the Unix time it arrived), on the worker thread."""
        self._record_app(kind, value, at)
        if kind == "circle":
            self._circle()
        elif kind == "tracking":
            self._tracking(bool(value))
        elif kind == "goal_planner":
            self._goal_planner = value
        elif kind == "goal":
            if self._goal is not None:
                log.info("%s: a newer goal replaces the waiting one", TOPIC_GOAL)
            gp = self._goal_planner
            self._goal = replace(value, planner=gp.planner, time_limit_s=gp.time_limit_s)

    def _circle(self) -> None:
        loop = self.loop
        self.circles += 1
        if loop.mode == 2:
            loop.exercise_done()
            self._awaiting = None
        else:
            log.debug("circle in mode 1 ignored: there is no exercise to finish")

    def _tracking(self, on: bool) -> None:
        loop = self.loop
        if on:
            if not self._started or self._paused:
                # The loop's own warm-up happens only in the first warmup_s of scene time: after a
                # wait on the wall clock (or a pause) the map must be refreshed before it plans.
                late = loop.clock.now() >= loop.config.warmup_s
                self._needs_warmup = late and (self.realtime or not self._started)
            loop.start_tracking()
            self._started, self._paused = True, False
        elif self._started:
            self._paused = True

    def _record_app(self, kind: str, value: Any, at: float) -> None:
        """The person's side of an app message (:mod:`hrieval.live.app_sessions`); a store error is a warning
        on ``/rosout`` (the loop goes on)."""
        app = self.app
        if app is None:
            return
        try:
            if kind == "circle":
                app.repetition(at)
            elif kind == "tracking":
                app.tracking(bool(value), at)
            elif kind == "app_session":
                app.setting(value, at)
        except HrievalError as exc:
            self._warn(f"app session not stored: {exc}")

    def _close_app(self) -> None:
        """At shutdown: store the app's messages still queued (the loop no longer acts on them), end the
        open session."""
        while True:
            try:
                kind, value, at = self._commands.get_nowait()
            except queue.Empty:
                break
            self._record_app(kind, value, at)
        if self.app is not None:
            try:
                self.app.end(time.time())
            except HrievalError as exc:
                log.warning("the app session could not be ended: %s", exc)

    def _on_event(self, e: LiveEvent) -> None:
        if e.kind == "plan":
            self._publish_plan(e.data["record"], e.data.get("extra"))
        elif e.kind == "exercise_ready":
            self._awaiting = str(e.data.get("target", ""))
            pos = e.data.get("position")
            if pos is not None:
                self._scene_goal = [round(float(x), 4) for x in pos]
        elif e.kind == "mode":
            # Mode 2 begins with the person at the phone: the first exercise is theirs to do.
            self._awaiting = "" if e.data.get("mode") == 2 else None
        elif e.kind == "execute" and not e.data.get("external"):
            self._awaiting = None

    def _shutdown(self) -> None:
        self._unsubscribe()
        loop = self._loop
        try:
            if loop is not None:
                if loop.state in ("executing", "stopping"):
                    loop.driver.stop(float(np.max(loop.model.acceleration_limit)))
                from hrieval.live.session import summarize

                summary = summarize(
                    loop, wall_time_s=time.perf_counter() - self._wall_start, db_path=str(self.db_path or "")
                )
                self.sink.end_run(loop.run_id, summary.as_dict())
                self._publish_state(status="stopped")
        except Exception:
            log.exception("the live run could not be closed cleanly")
        finally:
            try:
                self._close_app()
            except Exception:
                log.exception("the app sessions could not be closed")
            if self._sink is not None:
                self._sink.close()
            if loop is not None:
                loop.driver.close()

    # -- publishing -----------------------------------------------------------------------------------
    def _publish_plan(self, record: LivePlanRecord, extra: Mapping[str, Any] | None = None) -> None:
        self._scene_goal = [round(float(x), 4) for x in record.goal_position]
        if record.outcome != "not_executed":
            self._publish_joints()  # where the move ended, before its metrics
        msg = plan_metrics_message(record, extra=extra)
        self.bridge.publish(TOPIC_METRICS, _string(msg), type="std_msgs/String", latch=True)

    def _status(self) -> str:
        loop = self.loop
        if self._activity:
            return self._activity
        if loop.state == "waiting":
            return "starting" if self._started else _STATUS["waiting"]
        if self._paused and loop.state not in ("executing", "stopping"):
            return "paused (tracking stopped)"
        if loop.state == "idle" and loop.mode == 2 and self._awaiting is not None:
            return "waiting for the exercise" + (f" ({self._awaiting})" if self._awaiting else "")
        return _STATUS.get(loop.state, loop.state)

    def _state(self, status: str | None = None) -> dict[str, Any]:
        loop = self.loop
        return _compact(
            {
                "version": MESSAGE_VERSION,
                "mode": mode_name(loop.mode),
                "iteration": loop.sequence - 1 if loop.sequence > 0 else None,
                "planner": loop.config.planner,
                "experiment": loop.experiment,
                "input": self.input,
                "status": status or self._status(),
                "run_id": loop.run_id,
            }
        )

    def _publish_state(self, status: str | None = None) -> None:
        state = self._state(status)
        if state != self._last_state:
            self._last_state = state
            self.bridge.publish(TOPIC_LOOP, _string(state), type="std_msgs/String", latch=True)

    def _tick(self, *, moving: bool | None = None, force: bool = False) -> None:
        """Publish what is due: the loop state (on change), joint states, the scene and its rate."""
        loop = self.loop
        now = time.monotonic()
        self._publish_state()
        if moving is None:
            moving = loop.state in ("executing", "stopping")
        if force or now >= self._next_joints:
            hz = self.rates.joint_states_hz if moving else self.rates.idle_joint_states_hz
            self._next_joints = now + 1.0 / hz
            self._publish_joints()
        elif moving and self._next_joints - now > 1.0 / self.rates.joint_states_hz:
            self._next_joints = now  # started moving: publish at the fast rate from now on
        if force or now >= self._next_scene:
            self._next_scene = now + 1.0 / self.rates.scene_hz
            self._publish_scene()
        if now >= self._next_rate:
            self._next_rate = now + self.rates.scene_rate_period_s
            costs = loop.stats.scene_update_s[-30:]
            if loop.stats.scene_updates > self._rate_updates and costs:
                self._rate_updates = loop.stats.scene_updates
                hz = 1.0 / max(float(np.mean(costs)), 1e-9)
                self.bridge.publish(TOPIC_SCENE_RATE, {"data": round(hz, 3)}, type="std_msgs/Float32")

    def _publish_joints(self) -> None:
        st = self.loop.driver.state()
        self._joint_seq += 1
        msg = {
            "header": {"seq": self._joint_seq, "stamp": _ros_time(time.time()), "frame_id": ""},
            "name": list(self.loop.model.joint_names),
            "position": [float(x) for x in st.q],
            "velocity": [float(x) for x in st.qd],
            "effort": [],
        }
        self.bridge.publish(TOPIC_JOINTS, msg, type="sensor_msgs/JointState")

    def scene_message(self) -> dict[str, Any]:
        """The JSON object of ``/hrieval/scene`` now (robot, person, occupied cells, table, goal)."""
        from hrieval.scene.world import Table

        loop = self.loop
        t = loop.clock.now()
        q = loop.driver.state().q
        robot = self._kin.poses(q[None, :], self._links)[0, :, :3, 3]
        shapes = tuple(loop.person_shapes(t)) if loop.person_shapes is not None else ()
        capsules = []
        for s in shapes:
            a = getattr(s, "a", getattr(s, "center", None))
            if a is None:
                continue
            b = getattr(s, "b", a)
            a, b = np.round(a, 3).tolist(), np.round(b, 3).tolist()
            capsules.append({"name": s.name, "a": a, "b": b, "r": round(float(s.radius), 4)})
        table = Table()
        msg = {
            "version": MESSAGE_VERSION,
            "frame": "world",
            "stamp": _ros_time(time.time()),
            "robot_points": np.round(robot, 3).tolist(),
            "person_capsules": capsules,
            "occupied": np.round(self._occupied(shapes), 3).tolist(),
            "voxel_m": _SCENE_VOXEL_M,
            "table": {"x": list(table.x_range), "y": list(table.y_range), "z_top": 0.0, "thickness": table.thickness},
            "goal": self._scene_goal,
            "scene_time_s": round(float(t), 3),
        }
        return _compact(msg)

    def _occupied(self, shapes: tuple) -> np.ndarray:
        """(M, 3) centres of the occupied 5 cm cells: the occupancy map (perception) or the person (ground truth)."""
        v = _SCENE_VOXEL_M
        pipeline = getattr(self.loop.scene, "pipeline", None)
        if pipeline is not None:
            centres = pipeline.occupancy.occupied_centres()
            if len(centres) == 0:
                return np.zeros((0, 3))
            cells = np.unique(np.floor(centres / v).astype(np.int64), axis=0)
        else:
            from hrieval.scene.shapes import signed_distance

            if not shapes:
                return np.zeros((0, 3))
            spec = self.loop.checker.spec
            lo = np.asarray(spec.origin, float)
            hi = lo + np.asarray(spec.shape) * spec.resolution
            z_min = getattr(self.loop.scene, "z_min_m", None)
            if z_min is not None:
                lo[2] = max(lo[2], float(z_min))
            k0, k1 = np.floor(lo / v).astype(np.int64), np.ceil(hi / v).astype(np.int64)
            axes = [np.arange(k0[a], k1[a]) for a in range(3)]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
            inside = signed_distance(shapes, (grid + 0.5) * v) <= 0.0
            cells = grid[inside]
        return (cells[:_MAX_OCCUPIED] + 0.5) * v

    def _publish_scene(self) -> None:
        self.bridge.publish(TOPIC_SCENE, _string(self.scene_message()), type="std_msgs/String", latch=True)

    # -- goals from huro_move_robot_metric ------------------------------------------------------------------
    def _move_to(self, goal: GoalRequest) -> None:
        """Plan, evaluate, execute and publish one goal from ``huro_move_robot_metric`` (the loop paused):
        :meth:`LiveLoop.handle_goal`, which stores it and emits the ``plan`` event this module publishes."""
        loop = self.loop
        self._scene_goal = [round(float(x), 4) for x in goal.position]
        self._activity = "planning (goal)"
        self._tick(moving=False)

        def tick() -> None:
            if loop.state == "executing":
                self._activity = "executing (goal)"
            elif loop.state == "stopping":
                self._activity = "stopping (goal)"
            self._tick(moving=loop.state in ("executing", "stopping"))

        try:
            perceiving = self._started and not self._paused and loop.state != "waiting"
            extra: dict[str, Any] = {
                "goal_frame": goal.frame_id,
                "goal_stamp": goal.stamp or None,
                "goal_seq": goal.seq,
            }
            if goal.time_limit_s is not None:
                extra["goal_time_limit_s"] = goal.time_limit_s
            loop.handle_goal(
                goal.position,
                goal.orientation_xyzw,
                perceive=perceiving,
                should_stop=self._stopping,
                on_tick=tick,
                extra=extra,
                planner=goal.planner,
                time_limit_s=goal.time_limit_s,
            )
        finally:
            self._activity = ""
            self._tick(moving=False)


def attach_to_bridge(
    bridge: Any,
    *,
    experiment: str,
    planner: str,
    input: str = "depth",
    db_path: str | None = "hrieval.db",
    stop: threading.Event,
    realtime: bool = True,
    seed: int = 0,
    **options: Any,
) -> None:
    """Run the live loop of ``experiment`` behind ``bridge`` until ``stop`` is set (blocking).

    Args:
        bridge: a started :class:`~hrieval.server.bridge.BridgeServer` (``hrieval.server.app.serve()``).
        experiment: E1, E2 or E3 (the simulated person's posture).
        planner: an OMPL planner name (RRTConnect, RRT, KPIECE, PRM, SPARS, ...).
        input: "depth", "pointcloud" or "raw_pointcloud" (the perception pipeline on synthetic frames) or
            "ground_truth".
        db_path: SQLite file for the plan records (the ``live_*`` tables; None: in memory).
        stop: set it to stop: the robot is stopped, the run's summary stored, the subscriptions removed.
        realtime: the wall clock; False: the simulated clock paced to the wall clock (:class:`PacedClock`).
        seed: OMPL seed base.
        **options: :class:`LiveBridge` settings (``config=`` a :class:`~hrieval.live.loop.LoopConfig`,
            ``iterations=``, ``rates=``, ``clock_speed=``) or :func:`~hrieval.live.session.build_live`
            options (``script=``, ``scenario_seed=``, ``driver=``, ...).

    Raises:
        HrievalError: the loop could not be built (unknown experiment, planner or input), or it failed.

    A Ctrl-C while it waits sets ``stop`` and returns after the clean shutdown.
    """
    live = LiveBridge(
        bridge,
        experiment=experiment,
        planner=planner,
        input=input,
        db_path=db_path,
        stop=stop,
        realtime=realtime,
        seed=seed,
        **options,
    )
    live.start()
    try:
        while not stop.wait(0.25) and live.alive:
            pass
    except KeyboardInterrupt:
        stop.set()
    finally:
        live.close()
    if live.error is not None:
        raise HrievalError(f"the live loop failed: {live.error}") from live.error
