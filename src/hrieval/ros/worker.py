"""The live run on a cell, whatever carries the topics: shared by the rospy node (:mod:`hrieval.ros.node`) and
the rosbridge client (:mod:`hrieval.ros.rosbridge_client`), which keep only their transport.

:class:`CellWorker` turns the messages into the loop's inputs (:mod:`hrieval.ros.sources`: the newest frame,
the tracked person, the joint states), runs the stop rules (:class:`~hrieval.ros.sources.Watchdog`), plans
and executes through the :class:`~hrieval.live.loop.LiveLoop`'s public methods, stores every plan and event
and publishes through a :class:`Transport`.

**Threads.** The transport's callbacks call the ``on_*`` methods: they convert and store the newest data,
queue the app's commands and wake the worker. One worker thread steps the loop, serves goals, checks the
stop rules every control period and publishes.

**Latency.** Before the first frame the worker warms up (:meth:`CellWorker.warm_up`: numba kernels loaded
or compiled, one plan and one time parameterisation made, so their imports and first-call costs are paid;
then ``gc.freeze``, so the collector does not walk the long-lived objects during a move). A frame is taken
into the map once at most, the newest only (:class:`~hrieval.ros.sources.FrameScene`; the robot filtered
out where the joint states had it at the frame's stamp): during a move at once, so the rest of the move is
re-validated against every new frame when it arrives (:meth:`LiveLoop.revalidate`), not on the loop's own
frame timer; when a goal arrives, before it is planned; otherwise at the loop's idle rate. The frame's hit
cells also stop a move on their own when they lie on the rest of it (:mod:`hrieval.ros.intrusion`): the
occupancy map needs up to three frames to mark a cell it has seen free.
"""

from __future__ import annotations

import gc
import json
import logging
import queue
import threading
import time
from typing import Any, Protocol

import numpy as np

from hrieval.errors import HrievalError
from hrieval.live.messages import (
    cloud_frame,
    depth_frame,
    nearest_body,
    quaternion_xyzw,
    stamp_s,
    to_world,
    tracked_bodies,
    transform_matrix,
)
from hrieval.ros.config import RosConfig

log = logging.getLogger(__name__)
_GOAL_FRAMES = ("", "world")
_EVENTS_KEPT = 10_000


class Transport(Protocol):
    """What the worker needs from the connection to the cell (rospy, or roslibpy through rosbridge)."""

    def pose(self, frame_id: str) -> np.ndarray | None:
        """(4, 4) planning frame ← ``frame_id`` (the newest TF), None when unknown."""
        ...

    def publish_trajectory(
        self,
        joint_names: tuple[str, ...],
        q: np.ndarray,
        qd: np.ndarray,
        time_s: np.ndarray,
        *,
        offset_s: float = 0.0,
        start_s: float | None = None,
    ) -> None:
        """``q``/``qd`` (N, dof) at ``time_s`` (N,) as one JointTrajectory on the command topic; header stamp
        ``start_s`` (unix seconds; None: now), ``time_from_start`` = ``time_s - time_s[0] + offset_s``."""
        ...

    def publish_string(self, key: str, text: str) -> None:
        """``std_msgs/String`` on the topic of config key ``key`` (plan_metrics, loop_state, safety)."""
        ...

    def log(self, level: str, text: str) -> None:
        """``level``: "info", "warn" or "error" (the rospy node: to /rosout)."""
        ...

    def tick(self) -> None:
        """Called every worker iteration (the rospy node publishes its RViz markers there)."""
        ...


class CellWorker:
    """One live run on a cell over a :class:`Transport`: :meth:`prepare`, subscribe, :meth:`start`, :meth:`close`.

    ``transport`` may be set later (:attr:`transport`), before the first message arrives.
    """

    def __init__(
        self,
        transport: Transport | None,
        *,
        experiment: str,
        planner: str,
        config: RosConfig = RosConfig(),
        db_path: str | None = "hrieval.db",
        iterations: int = 1_000_000,
        time_limit_s: float = 1.0,
        seed: int = 0,
        source: str = "ros",
        run_meta: dict[str, Any] | None = None,
        thread_name: str = "hrieval-ros",
    ) -> None:
        from hrieval.live.topics import GoalPlanner
        from hrieval.planning.configs import resolve_planner
        from hrieval.scene.experiments import get_experiment

        self._transport = transport
        self.exp = get_experiment(experiment)
        self.planner = resolve_planner(planner)
        self.config = config
        self.db_path = db_path
        self.iterations = int(iterations)
        self.time_limit_s = float(time_limit_s)
        self.seed = int(seed)
        self.source = source
        self.run_meta = dict(run_meta or {})
        self.thread_name = thread_name
        self.loop: Any = None
        self.sink: Any = None
        self.error: BaseException | None = None
        self.events: list[dict[str, Any]] = []
        """Safety stops, resumes and stops along the path: {"time", "kind", "reason", ...}."""
        self.warmup_s: dict[str, float] = {}
        """Seconds of each warm-up step (:meth:`warm_up`)."""
        self.tool_path_q: np.ndarray | None = None
        """(N, dof) the last trajectory commanded (RViz)."""
        self.target_position: list[float] | None = None
        self._halt = threading.Event()
        self._wake = threading.Event()
        self._commands: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=1000)
        self._goal: tuple[np.ndarray, np.ndarray, dict] | None = None
        self._goal_planner = GoalPlanner()
        self._halted: str | None = None
        self._fresh_once = False
        self._started = not config.wait_for_app
        self._paused = False
        self._thread: threading.Thread | None = None
        self._frame_seq = 0
        self._last_state: str | None = None
        self._throttled: dict[str, float] = {}
        self._swept: Any = None  # the executing move's SweptPath (the stop's fast path)
        self._perceived = -np.inf  # time.monotonic() of the last frame taken by the worker
        self._in_perceive = False
        self._pending_hits: np.ndarray | None = None
        self._timing: dict[str, Any] | None = None  # the goal being served: its times so far
        self.fast_stops = 0
        """Stops along the path made by the fast path (the newest frame's hits, :mod:`hrieval.ros.intrusion`)."""

    # -- lifecycle ------------------------------------------------------------------------------------
    def prepare(self) -> None:
        """Build what the callbacks feed (scene, person, driver, stop rules): before subscribing."""
        from hrieval.live.session import planning_setup
        from hrieval.ros.sources import FrameScene, TopicDriver, TrackedPerson, Watchdog

        cfg = self.config
        self.model, self.spheres, self.checker, self.context = planning_setup()
        self.person = TrackedPerson()
        self.driver = TopicDriver(tuple(self.model.joint_names), lag_s=cfg.stop.divergence_lag_s)
        self.scene = FrameScene(self.checker, input=cfg.input, person=self.person, q_at=self.driver.q_at)
        self.scene.on_hits = self._frame_hits
        self.watchdog = Watchdog(cfg.stop, self.scene, self.person, self.driver, needs_frames=cfg.input != "body")

    def start(self, *, timeout_s: float = 60.0, what: str = "") -> None:
        """Wait for the first joint state, build the loop, warm up, start the worker thread.

        Raises:
            HrievalError: no joint state within ``timeout_s`` (``what``: where they were expected from).
        """
        from hrieval.live.clock import WallClock
        from hrieval.live.loop import LiveLoop, LoopConfig
        from hrieval.live.records import MemorySink
        from hrieval.live.storage import StoreSink

        cfg = self.config
        if not self.driver.wait(timeout_s):
            raise HrievalError(
                f"no {cfg.topics['joint_states']}{what} within {timeout_s:g} s: is the robot driver running?"
            )
        loop_cfg = LoopConfig(
            planner=self.planner,
            iterations=self.iterations,
            time_limit_s=self.time_limit_s,
            placement=self.exp.placement,
            simulated_touch=not cfg.wait_for_app,
            wait_for_start=cfg.wait_for_app,
            warmup_s=0.0,
        )
        label = "hrieval ros" if self.source == "ros" else f"hrieval ros --{self.source}"
        self.sink = StoreSink(self.db_path, source=label) if self.db_path else MemorySink()
        run_id = f"{self.source}-{self.exp.name}-{self.planner}-{cfg.input}-s{self.seed}-{int(time.time() * 1000)}"
        self.loop = LiveLoop(
            self.context,
            self.scene,
            self.driver,
            self.person.points,
            config=loop_cfg,
            clock=WallClock(),
            sink=self.sink,
            on_event=self._on_event,
            experiment=self.exp.name,
            run_id=run_id,
            seed=self.seed,
            spheres=self.spheres,
            frame_timer=False,
        )
        self.driver.loop_clock = self.loop.clock
        self.warm_up()
        self.sink.begin_run(
            run_id,
            {
                "kind": "live",
                "source": self.source,
                **self.run_meta,
                "experiment": self.exp.name,
                "planner": self.planner,
                "input": cfg.input,
                "seed": self.seed,
                "realtime": True,
                "config": self.loop.config_dict(),
                "warmup_s": dict(self.warmup_s),
            },
        )
        self._wall_start = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name=self.thread_name, daemon=True)
        self._thread.start()

    def warm_up(self) -> None:
        """Pay the first-call costs before the first frame is perceived and the first goal planned: the
        collision kernels (loaded from numba's cache, or compiled), one plan of the run's planner from the
        current joint state (OMPL's set-up, IK, the metrics), one time parameterisation (TOPP-RA's imports);
        then a full collection and ``gc.freeze()``: the long-lived objects made so far are left out of later
        collections, so a collection during a move is short. Nothing is recorded. (The perception
        pipeline is built by the first frame, before anything is planned: :meth:`_run`.)"""
        from hrieval.campaign.warmup import warm
        from hrieval.live.session import READY_POSITION
        from hrieval.planning.result import PoseGoal, Query
        from hrieval.scene.experiments import FACING_PERSON_XYZW

        t0 = time.perf_counter()
        warm(None, ("check_states", "check_motion"))
        t1 = time.perf_counter()
        q = np.asarray(self.driver.state().q, dtype=np.float64)
        goal = PoseGoal(np.asarray(READY_POSITION, float) + (0.03, 0.05, -0.03), np.asarray(FACING_PERSON_XYZW))
        try:
            self.context.plan(Query(q.copy(), goal, "warm-up"), self.planner, time_limit=0.2, seed=0)
        except HrievalError as exc:  # the warm-up's own goal; the run's goals are unaffected
            log.info("warm-up plan failed: %s", exc)
        t2 = time.perf_counter()
        lower, upper = self.model.lower, self.model.upper
        step = np.clip(q + 0.05, lower, upper)
        self.loop.timed_trajectory(np.stack([q, step, q]))
        t3 = time.perf_counter()
        gc.collect()
        gc.freeze()
        self.warmup_s = {"kernels": t1 - t0, "plan": t2 - t1, "parameterize": t3 - t2, "gc": time.perf_counter() - t3}

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop the worker (a moving robot is held) and store the run's summary."""
        self._halt.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    @property
    def transport(self) -> Transport:
        """The node's transport (rospy or roslibpy); set before the first message arrives."""
        assert self._transport is not None, "CellWorker.transport is set before the first message arrives"
        return self._transport

    @transport.setter
    def transport(self, value: Transport) -> None:
        self._transport = value

    # -- inputs (the transport's threads: convert, store, queue, wake) ---------------------------------
    def _put(self, command: tuple[str, Any]) -> None:
        try:
            self._commands.put_nowait(command)
        except queue.Full:
            log.warning("command queue full; %s dropped", command[0])
        self._wake.set()

    def _warn_throttled(self, key: str, text: str, period_s: float = 2.0) -> None:
        now = time.monotonic()
        if now >= self._throttled.get(key, -np.inf):
            self._throttled[key] = now + period_s
            self.transport.log("warn", text)

    def pose(self, frame_id: str) -> np.ndarray | None:
        """(4, 4) planning frame ← ``frame_id``; None (a throttled warning) when TF does not know it."""
        frame = frame_id.lstrip("/")
        if frame in ("", self.config.planning_frame):
            return np.eye(4)
        T = self.transport.pose(frame)
        if T is None:
            self._warn_throttled("tf", f"hrieval: no TF {self.config.planning_frame} <- {frame}")
        return T

    def on_joints(self, names, position, velocity, stamp: float) -> None:
        """A ``sensor_msgs/JointState``: names, positions, velocities, header stamp (unix seconds)."""
        self.driver.put(names, position, velocity, stamp_s=stamp)

    def on_camera_info(self, K, width: int, height: int) -> None:
        self.scene.put_camera_info(np.asarray(K, dtype=float), width, height)

    def _frame_arrived(self, frame) -> None:
        self.scene.put(frame)
        self._frame_seq += 1
        if self.loop is not None:
            self.loop.frames.put((self._frame_seq, self.loop.clock.now()))
        self._wake.set()

    def on_depth(self, msg) -> None:
        """A ``sensor_msgs/Image`` (any message object with its fields)."""
        self._on_frame(msg, depth_frame, "depth frame")

    def on_cloud(self, msg) -> None:
        """A ``sensor_msgs/PointCloud2``."""
        self._on_frame(msg, cloud_frame, "point cloud")

    def _on_frame(self, msg, convert, what: str) -> None:
        pose = self.pose(self.config.camera_frame or msg.header.frame_id)
        if pose is None:
            return
        try:
            self._frame_arrived(convert(msg, pose))
        except HrievalError as exc:
            self._warn_throttled(what, f"hrieval: {what} rejected: {exc}")

    def on_body(self, msg) -> None:
        """The Azure Kinect driver's ``visualization_msgs/MarkerArray``."""
        bodies = tracked_bodies(msg)
        if not bodies:
            return
        got = nearest_body(bodies, self.pose, body_id=self.config.body_id)
        if got is not None:
            body, pose = got
            self.person.put(to_world(body, pose), body_id=body.body_id, complete=body.complete())

    def on_circle(self, value: bool) -> None:
        self._put(("circle", bool(value)))

    def on_tracking(self, value: bool) -> None:
        self._put(("tracking", bool(value)))

    def on_goal_planner(self, data: Any) -> None:
        """A ``/hrieval/goal_planner`` String's data (:func:`hrieval.live.topics.parse_goal_planner`)."""
        from hrieval.live.topics import parse_goal_planner

        try:
            self._put(("goal_planner", parse_goal_planner(data)))
        except ValueError as exc:
            self.transport.log(
                "warn", f"hrieval: {self.config.topics['goal_planner']} rejected (the planner set before stays): {exc}"
            )

    def on_goal(self, msg) -> None:
        """A ``geometry_msgs/PoseStamped``: tool0 there, in any frame TF knows."""
        p, o = msg.pose.position, msg.pose.orientation
        pos = np.array([p.x, p.y, p.z], dtype=float)
        quat = np.array([o.x, o.y, o.z, o.w], dtype=float)
        frame = msg.header.frame_id.lstrip("/")
        if not (np.isfinite(pos).all() and np.isfinite(quat).all()) or np.linalg.norm(quat) < 1e-6:
            self.transport.log("warn", f"hrieval: goal on {self.config.topics['goal']} rejected: not a finite pose")
            return
        if frame not in _GOAL_FRAMES:
            T = self.transport.pose(frame)
            if T is None:
                self.transport.log(
                    "warn", f"hrieval: goal rejected: no TF from {self.config.planning_frame} to {frame!r}"
                )
                return
            world = T @ transform_matrix(p, o)
            pos, quat = world[:3, 3].copy(), np.asarray(quaternion_xyzw(world[:3, :3]))
        extra: dict[str, Any] = {"goal_frame": msg.header.frame_id}
        seq = getattr(msg.header, "seq", None)
        if seq is not None:
            extra["goal_seq"] = int(seq)
        self._put(("goal", (pos, quat / np.linalg.norm(quat), extra, time.perf_counter())))

    # -- the worker -----------------------------------------------------------------------------------
    def _run(self) -> None:
        loop = self.loop
        try:
            self._publish_state(force=True)
            while not self._halt.is_set():
                self._drain()
                reason = self.watchdog.check()
                if reason is not None:
                    if self._fresh_once:
                        self._safety_stop(reason)
                    self._tick()
                    self._wait()
                    continue
                if not self._fresh_once:
                    self._perceive()  # the first frame builds the perception pipeline: before any plan
                    self._fresh_once = True
                if self._halted is not None:
                    self._resume()
                if self._goal is not None and loop.state in ("waiting", "idle", "clearing", "done"):
                    self._serve_goal()
                elif self._steppable():
                    loop.step()  # takes the newest frame (loop.frames) and re-validates a move against it
                    self._judge_hits()
                else:
                    self._perceive(idle=True)
                    self._wait()
                self._tick()
        except Exception as exc:
            self.error = exc
            log.exception("the live loop on the cell failed")
            self.transport.log("error", f"hrieval: the live loop failed: {exc}")
        finally:
            self._shutdown()

    def _wait(self, timeout_s: float = 0.005) -> None:
        """Until a frame, a command or a goal arrives, at most ``timeout_s``."""
        self._wake.wait(timeout_s)
        self._wake.clear()

    def _perceive(self, *, idle: bool = False) -> bool:
        """Take the newest frame into the map now, if one arrived; while a move executes, re-validate the
        rest of it against the map (the person stepping into it stops the robot along its path). ``idle``
        (nothing moves, nothing to plan): at most every ``idle_update_period_s``, as the loop's own idle
        updates (a goal takes the newest frame before it is planned)."""
        now = time.monotonic()
        if idle and now - self._perceived < self.loop.config.idle_update_period_s:
            return False
        if self.loop.frames.take() is None and not self.scene.fresh:
            return False
        self._perceived = now
        self._in_perceive = True
        try:
            self.loop.update_scene()
        finally:
            self._in_perceive = False
        self.loop.revalidate()
        return True

    def _frame_hits(self, points: np.ndarray) -> None:
        """A frame's hit cells (world centres), while the frame is being taken into the map. Judged at once
        when the worker itself takes the frame (:meth:`_perceive`: before the map's distance field is
        updated); when the loop takes it in its own step, right after the step (the loop is in the middle of
        a control step then, and must finish it before a stop begins)."""
        self._pending_hits = points
        if self._in_perceive:
            self._judge_hits()

    def _judge_hits(self) -> bool:
        """The newest frame's hits on the rest of the executing move stop it along its path
        (:mod:`hrieval.ros.intrusion`); True when a stop began."""
        points, self._pending_hits = self._pending_hits, None
        swept = self._swept
        if points is None or swept is None:
            return False
        index = self.loop.executing_index
        if index is None:
            return False
        count, first = swept.hits(points, index)
        if count < self.config.stop.frame_hits:
            return False
        stopped = self.loop.stop_along_path(
            f"the newest frame hit {count} cells on the rest of the path", blocked_index=first
        )
        self.fast_stops += int(stopped)
        return stopped

    def _serve_goal(self) -> None:
        assert self._goal is not None  # called when a goal is pending
        pos, quat, extra = self._goal
        self._goal = None
        planner, limit = extra.pop("goal_planner", None), extra.pop("goal_time_limit_s", None)
        t_in = extra.pop("_received")
        self._timing = {"extra": extra, "t": [t_in, time.perf_counter()], "cpu": time.thread_time()}
        self._perceive()
        self._timing["t"].append(time.perf_counter())
        self.loop.handle_goal(
            pos,
            quat,
            should_stop=self._halt.is_set,
            on_tick=self._goal_tick,
            extra=extra,
            planner=planner,
            time_limit_s=limit,
        )
        self._timing = None

    def _goal_tick(self) -> None:
        """Every control period of a goal's move: a new frame is perceived at once (and the rest of the move
        re-validated), the stop rules hold the robot (the loop's :meth:`~hrieval.live.loop.LiveLoop.halt`
        ends the move), then publish."""
        self._judge_hits()  # of a frame the loop's own frame timer took
        self._perceive()
        reason = self.watchdog.check()
        if reason is not None:
            self._safety_stop(reason)
        self._tick()

    def _steppable(self) -> bool:
        state = self.loop.state
        if state == "done" or not self._started:
            return False
        return not self._paused or state in ("executing", "stopping")

    def _drain(self) -> None:
        while True:
            try:
                kind, value = self._commands.get_nowait()
            except queue.Empty:
                return
            loop = self.loop
            if kind == "circle" and value and loop.mode == 2:
                loop.exercise_done()
            elif kind == "tracking":
                if value:
                    loop.start_tracking()
                    self._started, self._paused = True, False
                elif self._started:
                    self._paused = True
            elif kind == "goal_planner":
                self._goal_planner = value
            elif kind == "goal":
                pos, quat, extra, received = value
                gp = self._goal_planner
                self._goal = (
                    pos,
                    quat,
                    {**extra, "goal_planner": gp.planner, "goal_time_limit_s": gp.time_limit_s, "_received": received},
                )

    def _safety_stop(self, reason: str) -> None:
        if self._halted is not None:
            return
        self._halted = reason
        loop = self.loop
        moving = loop.state in ("executing", "stopping")
        self._publish_hold(self.driver.state().q)
        rec = loop.halt(reason) if moving else None
        self._event("stop", reason, sequence=rec.sequence if rec is not None else None, moving=moving)
        self.transport.log("warn", f"hrieval: safety stop ({'robot held' if moving else 'robot still'}): {reason}")

    def _resume(self) -> None:
        reason, self._halted = self._halted, None
        self._event("resume", f"fresh data again after: {reason}")
        self.transport.log("info", f"hrieval: data fresh again, planning resumes (after: {reason})")

    def _event(self, kind: str, reason: str, **data: Any) -> None:
        ev = {"time": time.time(), "kind": kind, "reason": reason, **data}
        self.events.append(ev)
        del self.events[:-_EVENTS_KEPT]
        if self.sink is not None and self.loop is not None:
            try:  # stored as it happens (its own transaction): a killed node keeps its stop events
                self.sink.event(self.loop.run_id, ev)
            except Exception:
                log.exception("a safety event could not be stored")
        self._string("safety", ev)

    def _shutdown(self) -> None:
        from hrieval.live.session import summarize

        loop = self.loop
        try:
            if loop.state in ("executing", "stopping"):
                self._publish_hold(self.driver.state().q)
                loop.halt(f"the {self.source} node stopped")
            notes = tuple(json.dumps(e, separators=(",", ":")) for e in self.events)
            summary = summarize(
                loop, wall_time_s=time.perf_counter() - self._wall_start, db_path=str(self.db_path or ""), notes=notes
            )
            scene = self.scene
            perception = {
                "fast_stops": self.fast_stops,
                "frames_received": scene.frames_received,
                "frames_integrated": scene.integrated,
                "frames_dropped": scene.dropped,
                "integrate_ms_mean": 1e3 * scene.integrate_s / max(scene.integrated, 1),
            }
            self.sink.end_run(
                loop.run_id, {**summary.as_dict(), "safety_events": self.events, "perception": perception}
            )
            self._publish_state(force=True, status="stopped")
        except Exception:
            log.exception("the run on the cell could not be closed cleanly")
        finally:
            self.sink.close()

    # -- events of the loop (worker thread) -----------------------------------------------------------
    def _on_event(self, e) -> None:
        if e.kind == "execute":
            traj = e.data["trajectory"]
            self.tool_path_q = traj.q
            timing, self._timing = self._timing, None
            if timing is not None:
                timing["t"].append(time.perf_counter())
            self._publish_trajectory(traj.q, traj.qd, traj.time_s, start_s=self._unix(e.time_s))
            if timing is not None:  # a goal's move: where the time went, published with its plan's metrics
                t = timing["t"] + [time.perf_counter()]
                names = ("queued", "perceive", "plan", "publish")
                latency = {k: round((t[i + 1] - t[i]) * 1e3, 2) for i, k in enumerate(names)}
                latency["cpu"] = round((time.thread_time() - timing["cpu"]) * 1e3, 2)
                timing["extra"]["node_latency_ms"] = latency
            self._swept = None
            if self.config.stop.frame_hits > 0 and self.config.input != "body":
                from hrieval.ros.intrusion import SweptPath

                self._swept = SweptPath(self.model, self.spheres, traj.q, margin_m=self.config.stop.hit_margin_m)
        elif e.kind == "stop" and "trajectory" in e.data:
            stop = e.data["trajectory"]
            self._publish_trajectory(stop.q, stop.qd, stop.time_s, start_s=self._unix(e.time_s))
            self._event("person_stop", e.data.get("reason", ""), sequence=e.data.get("sequence"))
            self.transport.log("info", f"hrieval: stop along the path: {e.data.get('reason', '')}")
        elif e.kind == "plan":
            from hrieval.live.topics import plan_metrics_message

            rec = e.data["record"]
            self.target_position = [float(x) for x in rec.goal_position]
            self._string("plan_metrics", plan_metrics_message(rec, extra=e.data.get("extra")))

    # -- publishing -----------------------------------------------------------------------------------
    def _string(self, key: str, data: dict[str, Any]) -> None:
        self.transport.publish_string(key, json.dumps(data, allow_nan=False, default=_json_default))

    def _unix(self, t_loop: float) -> float:
        """Unix time of loop time ``t_loop`` (the loop runs on the wall clock)."""
        return time.time() - (self.loop.clock.now() - t_loop)

    def _publish_trajectory(self, q, qd, time_s, *, offset_s: float = 0.0, start_s: float | None = None) -> None:
        self.transport.publish_trajectory(
            self.driver.joint_names,
            np.asarray(q),
            np.asarray(qd),
            np.asarray(time_s),
            offset_s=offset_s,
            start_s=start_s,
        )

    def _publish_hold(self, q: np.ndarray) -> None:
        """One point at ``q``, zero velocity: the controller holds the position (the stop command)."""
        hold = self.config.stop.hold_time_s
        self._publish_trajectory(np.asarray(q)[None], np.zeros((1, len(q))), np.zeros(1), offset_s=hold)

    def status(self) -> str:
        """What the loop-state topic says the node is doing."""
        if self._halted is not None:
            return f"stopped: {self._halted}"
        if not self._fresh_once:
            return "waiting for data"
        if self._paused:
            return "paused (tracking stopped)"
        return {"waiting": "waiting for the app", "clearing": "waiting for the person to clear"}.get(
            self.loop.state, self.loop.state
        )

    def _publish_state(self, *, force: bool = False, status: str | None = None) -> None:
        loop = self.loop
        state = {
            "version": 1,
            "mode": "reaching" if loop.mode == 2 else "tracking",
            "iteration": loop.sequence - 1 if loop.sequence > 0 else None,
            "planner": loop.config.planner,
            "experiment": loop.experiment,
            "input": self.config.input,
            "status": status or self.status(),
            "run_id": loop.run_id,
        }
        text = json.dumps(state, sort_keys=True)
        if force or text != self._last_state:
            self._last_state = text
            self._string("loop_state", state)

    def _tick(self) -> None:
        self._publish_state()
        self.transport.tick()


class WorkerHandle:
    """What a node over a :class:`CellWorker` shows (the rospy node, the rosbridge client)."""

    worker: CellWorker | None = None

    @property
    def loop(self):
        """The :class:`~hrieval.live.loop.LiveLoop` (None before :meth:`start`)."""
        return None if self.worker is None else self.worker.loop

    @property
    def error(self) -> BaseException | None:
        """Why the loop failed (None: it did not)."""
        return None if self.worker is None else self.worker.error

    @property
    def events(self) -> list[dict[str, Any]]:
        """Safety stops, resumes and stops along the path."""
        return [] if self.worker is None else self.worker.events

    @property
    def alive(self) -> bool:
        return self.worker is not None and self.worker.alive


def joint_stamp(header) -> float:
    """Unix seconds of a header's stamp (ROS 1 ``secs``/``nsecs`` or ROS 2 ``sec``/``nanosec``); 0 without one."""
    try:
        return stamp_s(header)
    except AttributeError:
        return 0.0


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not JSON")


def run_until(node: Any, stop: threading.Event, *, shutdown: Any = None) -> None:
    """Block until ``stop`` is set, ``shutdown()`` is true or ``node``'s worker ends; then close it.

    Raises:
        HrievalError: the loop failed.
    """
    try:
        while not stop.wait(0.2) and node.alive and not (shutdown is not None and shutdown()):
            pass
    except KeyboardInterrupt:
        stop.set()
    finally:
        node.close()
    if node.error is not None:
        raise HrievalError(f"the live loop failed: {node.error}") from node.error
