"""The live loop as a ROS 1 node on a real cell (``hrieval ros``): camera, tracked person, joint states and the
app in; trajectories, plan metrics, the loop state and RViz markers out; every plan stored.

Topics (names: :data:`hrieval.ros.config.DEFAULT_TOPICS`, remappable; ``docs/ros.md``):

=====================  ===============================  ===  ================================================
key                    type                             dir  what happens
=====================  ===============================  ===  ================================================
depth / camera_info    sensor_msgs/Image / CameraInfo   in   16UC1 (mm) or 32FC1 (m); pose from TF per frame
points                 sensor_msgs/PointCloud2          in   (input "pointcloud") float32 x, y, z
joint_states           sensor_msgs/JointState           in   the robot's state (the loop's driver)
body                   visualization_msgs/MarkerArray   in   Azure Kinect body tracking → person model
circle / tracking      std_msgs/Bool                    in   the app (as ``hrieval serve``)
goal                   geometry_msgs/PoseStamped        in   :meth:`LiveLoop.handle_goal`
goal_planner           std_msgs/String                  in   planner (and time limit) of the goals that follow
command                trajectory_msgs/JointTrajectory  out  each move whole; a stop along the path; a hold
plan_metrics           std_msgs/String (JSON)           out  every plan (latched), as ``docs/topics.md``
loop_state             std_msgs/String (JSON)           out  mode, iteration, status (latched, on change)
markers                visualization_msgs/MarkerArray   out  occupied cells, person capsules, tool path, target
safety                 std_msgs/String (JSON)           out  every safety stop and resume (also /rosout)
=====================  ===============================  ===  ================================================

**Threads.** rospy's callbacks convert and store the newest data (:mod:`hrieval.ros.sources`) and queue the
app's commands; one worker thread (``hrieval-ros``) steps the loop on the wall clock, serves goals, checks the
stop rules and publishes.

**Stop rules** (:class:`~hrieval.ros.config.StopRules`): no depth frame or no joint state for longer than
``max_*_age_s``, no tracked body for ``max_body_gap_s``, or /joint_states away from the commanded sample by
``max_divergence_rad`` → the node publishes a hold (one trajectory point at the measured position), the loop
ends the move as stopped (:meth:`LiveLoop.halt`) and nothing is planned until the data are fresh again; the
event goes to /rosout (WARN), to the safety topic, into the result database as it happens (a
``dynamic_events`` row, :func:`hrieval.live.storage.read_events`; a killed node keeps it) and into the run's
stored summary. The person stepping into
the rest of a trajectory stops the robot along its path and replans, as in the simulated loop.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from typing import Any

import numpy as np

from hrieval.errors import HrievalError
from hrieval.live.messages import (
    cloud_frame,
    depth_frame,
    nearest_body,
    quaternion_xyzw,
    to_world,
    tracked_bodies,
    transform_matrix,
)
from hrieval.ros import import_rospy
from hrieval.ros.config import RosConfig

log = logging.getLogger(__name__)
NODE_NAME = "hrieval"
_GOAL_FRAMES = ("", "world")


class RosNode:
    """One live run on a ROS 1 cell. :meth:`start` (raises when it cannot), :meth:`close`, or :func:`run_node`."""

    def __init__(
        self,
        *,
        experiment: str,
        planner: str,
        config: RosConfig = RosConfig(),
        db_path: str | None = "hrieval.db",
        iterations: int = 1_000_000,
        time_limit_s: float = 1.0,
        seed: int = 0,
        node_name: str = NODE_NAME,
    ) -> None:
        self.experiment = experiment
        self.planner = planner
        self.config = config
        self.db_path = db_path
        self.iterations = int(iterations)
        self.time_limit_s = float(time_limit_s)
        self.seed = int(seed)
        self.node_name = node_name
        self.loop: Any = None
        self.error: BaseException | None = None
        self.events: list[dict[str, Any]] = []
        """Safety stops and resumes: {"time", "kind", "reason", "sequence"}."""
        self._halt = threading.Event()
        self._commands: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=1000)
        self._goal: tuple[np.ndarray, np.ndarray, dict] | None = None
        from hrieval.live.topics import GoalPlanner

        self._goal_planner = GoalPlanner()
        self._halted: str | None = None
        self._fresh_once = False
        self._started = not config.wait_for_app
        self._paused = False
        self._thread: threading.Thread | None = None
        self._frame_seq = 0
        self._last_state: str | None = None
        self._next_markers = 0.0
        self.tool_path_q: np.ndarray | None = None
        self.target_position: list[float] | None = None
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []

    # -- lifecycle ------------------------------------------------------------------------------------
    def start(self, *, timeout_s: float = 60.0) -> RosNode:
        """Init the node, subscribe, wait for the first joint state, build the loop, start the worker."""
        rospy = import_rospy()
        import tf2_ros
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2
        from std_msgs.msg import Bool, String
        from trajectory_msgs.msg import JointTrajectory
        from visualization_msgs.msg import MarkerArray

        from hrieval.live.clock import WallClock
        from hrieval.live.loop import LiveLoop, LoopConfig
        from hrieval.live.records import MemorySink
        from hrieval.live.session import planning_setup
        from hrieval.live.storage import StoreSink
        from hrieval.planning.configs import resolve_planner
        from hrieval.ros.sources import TopicDriver, TopicScene, TrackedPerson, Watchdog
        from hrieval.scene.experiments import get_experiment

        self.rospy = rospy
        cfg = self.config
        exp = get_experiment(self.experiment)
        name = resolve_planner(self.planner)
        model, spheres, checker, context = planning_setup()
        rospy.init_node(self.node_name, anonymous=False, disable_signals=True)
        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self._tf_listener = tf2_ros.TransformListener(self.tf)
        self.person = TrackedPerson()
        self.scene = TopicScene(checker, input=cfg.input, person=self.person)
        self.driver = TopicDriver(tuple(model.joint_names), lag_s=cfg.stop.divergence_lag_s)
        self.watchdog = Watchdog(cfg.stop, self.scene, self.person, self.driver, needs_frames=cfg.input != "body")
        t = cfg.topics
        self._pubs = {
            "command": rospy.Publisher(t["command"], JointTrajectory, queue_size=10),
            "plan_metrics": rospy.Publisher(t["plan_metrics"], String, queue_size=100, latch=True),
            "loop_state": rospy.Publisher(t["loop_state"], String, queue_size=10, latch=True),
            "markers": rospy.Publisher(t["markers"], MarkerArray, queue_size=2),
            "safety": rospy.Publisher(t["safety"], String, queue_size=100),
        }
        self._subs = [
            rospy.Subscriber(t["joint_states"], JointState, self._on_joints, queue_size=10, tcp_nodelay=True),
            rospy.Subscriber(t["body"], MarkerArray, self._on_body, queue_size=2, tcp_nodelay=True),
            rospy.Subscriber(t["circle"], Bool, lambda m: self._put(("circle", bool(m.data)))),
            rospy.Subscriber(t["tracking"], Bool, lambda m: self._put(("tracking", bool(m.data)))),
            rospy.Subscriber(t["goal"], PoseStamped, self._on_goal, queue_size=5),
            rospy.Subscriber(t["goal_planner"], String, self._on_goal_planner, queue_size=5),
        ]
        if cfg.input == "depth":
            self._subs += [
                rospy.Subscriber(t["camera_info"], CameraInfo, self._on_info, queue_size=2),
                rospy.Subscriber(t["depth"], Image, self._on_depth, queue_size=1, buff_size=2**24, tcp_nodelay=True),
            ]
        elif cfg.input == "pointcloud":
            self._subs.append(rospy.Subscriber(t["points"], PointCloud2, self._on_cloud, queue_size=1, buff_size=2**25))
        if not self.driver.wait(timeout_s):
            self.close()
            raise HrievalError(f"no {t['joint_states']} within {timeout_s:g} s: is the robot driver running?")
        loop_cfg = LoopConfig(
            planner=name,
            iterations=self.iterations,
            time_limit_s=self.time_limit_s,
            placement=exp.placement,
            simulated_touch=not cfg.wait_for_app,
            wait_for_start=cfg.wait_for_app,
            warmup_s=0.0,
        )
        sink = StoreSink(self.db_path, source="hrieval ros") if self.db_path else MemorySink()
        self.sink = sink
        run_id = f"ros-{exp.name}-{name}-{cfg.input}-s{self.seed}-{int(time.time() * 1000)}"
        self.loop = LiveLoop(
            context,
            self.scene,
            self.driver,
            self.person.points,
            config=loop_cfg,
            clock=WallClock(),
            sink=sink,
            on_event=self._on_event,
            experiment=exp.name,
            run_id=run_id,
            seed=self.seed,
            spheres=spheres,
            frame_timer=False,
        )
        self.driver.loop_clock = self.loop.clock
        sink.begin_run(
            run_id,
            {
                "kind": "live",
                "source": "ros",
                "experiment": exp.name,
                "planner": name,
                "input": cfg.input,
                "seed": self.seed,
                "realtime": True,
                "config": self.loop.config_dict(),
                "ros": {"topics": dict(cfg.topics), "planning_frame": cfg.planning_frame},
            },
        )
        self._wall_start = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="hrieval-ros", daemon=True)
        self._thread.start()
        rospy.loginfo(f"hrieval: {exp.name} {name}, input {cfg.input}, commands on {t['command']}")
        return self

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop the worker (a moving robot is held), store the run's summary, unsubscribe."""
        self._halt.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        for sub in self._subs:
            sub.unregister()
        self._subs = []

    # -- callbacks (rospy threads: convert, store, queue) ---------------------------------------------
    def _put(self, command: tuple[str, Any]) -> None:
        try:
            self._commands.put_nowait(command)
        except queue.Full:
            log.warning("command queue full; %s dropped", command[0])

    def _pose(self, frame_id: str) -> np.ndarray | None:
        """(4, 4) planning_frame ← frame_id (latest TF), None when unknown (warned, throttled)."""
        target = self.config.planning_frame
        if frame_id.lstrip("/") in ("", target):
            return np.eye(4)
        try:
            tr = self.tf.lookup_transform(
                target, frame_id.lstrip("/"), self.rospy.Time(0), self.rospy.Duration(self.config.tf_timeout_s)
            )
        except Exception as exc:  # tf2 lookup, connectivity or extrapolation errors
            self.rospy.logwarn_throttle(2.0, f"hrieval: no TF {target} <- {frame_id}: {exc}")
            return None
        return transform_matrix(tr.transform.translation, tr.transform.rotation)

    def _on_joints(self, msg) -> None:
        self.driver.put(msg.name, msg.position, msg.velocity, stamp_s=msg.header.stamp.to_sec())

    def _on_info(self, msg) -> None:
        self.scene.put_camera_info(np.asarray(msg.K, dtype=float), msg.width, msg.height)

    def _frame_arrived(self, frame) -> None:
        self.scene.put(frame)
        self._frame_seq += 1
        if self.loop is not None:
            self.loop.frames.put((self._frame_seq, self.loop.clock.now()))

    def _on_depth(self, msg) -> None:
        pose = self._pose(self.config.camera_frame or msg.header.frame_id)
        if pose is None:
            return
        try:
            self._frame_arrived(depth_frame(msg, pose))
        except HrievalError as exc:
            self.rospy.logwarn_throttle(2.0, f"hrieval: depth frame rejected: {exc}")

    def _on_cloud(self, msg) -> None:
        pose = self._pose(self.config.camera_frame or msg.header.frame_id)
        if pose is not None:
            self._frame_arrived(cloud_frame(msg, pose))

    def _on_body(self, msg) -> None:
        bodies = tracked_bodies(msg)
        if not bodies:
            return
        got = nearest_body(bodies, self._pose, body_id=self.config.body_id)
        if got is not None:
            body, pose = got
            self.person.put(to_world(body, pose), body_id=body.body_id, complete=body.complete())

    def _on_goal_planner(self, msg) -> None:
        from hrieval.live.topics import parse_goal_planner

        try:
            self._put(("goal_planner", parse_goal_planner(msg.data)))
        except ValueError as exc:
            self.rospy.logwarn(
                f"hrieval: {self.config.topics['goal_planner']} rejected (the planner set before stays): {exc}"
            )

    def _on_goal(self, msg) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        pos = np.array([p.x, p.y, p.z], dtype=float)
        quat = np.array([o.x, o.y, o.z, o.w], dtype=float)
        frame = msg.header.frame_id.lstrip("/")
        n = float(np.linalg.norm(quat))
        if not (np.isfinite(pos).all() and np.isfinite(quat).all()) or n < 1e-6:
            self.rospy.logwarn(f"hrieval: goal on {self.config.topics['goal']} rejected: not a finite pose")
            return
        if frame not in _GOAL_FRAMES:
            T = self._pose(frame)
            if T is None:
                self.rospy.logwarn(f"hrieval: goal rejected: no TF from {self.config.planning_frame} to {frame!r}")
                return
            world = T @ transform_matrix(p, o)
            pos, quat = world[:3, 3].copy(), np.asarray(quaternion_xyzw(world[:3, :3]))
        extra = {"goal_frame": msg.header.frame_id, "goal_seq": int(msg.header.seq)}
        self._put(("goal", (pos, quat / np.linalg.norm(quat), extra)))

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
                    time.sleep(0.005)
                    continue
                self._fresh_once = True
                if self._halted is not None:
                    self._resume()
                if self._goal is not None and loop.state in ("waiting", "idle", "clearing", "done"):
                    pos, quat, extra = self._goal
                    self._goal = None
                    planner, limit = extra.pop("goal_planner", None), extra.get("goal_time_limit_s")
                    if limit is None:
                        extra.pop("goal_time_limit_s", None)
                    loop.handle_goal(
                        pos,
                        quat,
                        should_stop=self._halt.is_set,
                        on_tick=self._goal_tick,
                        extra=extra,
                        planner=planner,
                        time_limit_s=limit,
                    )
                elif self._steppable():
                    loop.step()
                else:
                    time.sleep(0.005)
                self._tick()
        except Exception as exc:
            self.error = exc
            log.exception("the ROS node's loop failed")
            self.rospy.logerr(f"hrieval: the live loop failed: {exc}")
        finally:
            self._shutdown()

    def _goal_tick(self) -> None:
        """Every control period of a goal's move: the stop rules hold the robot at once (the loop's
        :meth:`~hrieval.live.loop.LiveLoop.halt` ends the move), then publish."""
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
                pos, quat, extra = value
                gp = self._goal_planner
                self._goal = (pos, quat, {**extra, "goal_planner": gp.planner, "goal_time_limit_s": gp.time_limit_s})

    def _safety_stop(self, reason: str) -> None:
        if self._halted is not None:
            return
        self._halted = reason
        loop = self.loop
        moving = loop.state in ("executing", "stopping")
        q = self.driver.state().q
        self._publish_hold(q)
        rec = loop.halt(reason) if moving else None
        self._event("stop", reason, sequence=rec.sequence if rec is not None else None, moving=moving)
        self.rospy.logwarn(f"hrieval: safety stop ({'robot held' if moving else 'robot still'}): {reason}")

    def _resume(self) -> None:
        reason, self._halted = self._halted, None
        self._event("resume", f"fresh data again after: {reason}")
        self.rospy.loginfo(f"hrieval: data fresh again, planning resumes (after: {reason})")

    def _event(self, kind: str, reason: str, **data: Any) -> None:
        ev = {"time": time.time(), "kind": kind, "reason": reason, **data}
        self.events.append(ev)
        del self.events[:-10_000]
        store_event = getattr(getattr(self, "sink", None), "event", None)
        if store_event is not None and self.loop is not None:
            try:  # stored as it happens (its own transaction): a killed node keeps its stop events
                store_event(self.loop.run_id, ev)
            except Exception:
                log.exception("a safety event could not be stored")
        self._string("safety", ev)

    def _shutdown(self) -> None:
        loop = self.loop
        try:
            if loop.state in ("executing", "stopping"):
                self._publish_hold(self.driver.state().q)
                loop.halt("the node stopped")
            from hrieval.live.session import summarize

            notes = tuple(json.dumps(e, separators=(",", ":")) for e in self.events)
            summary = summarize(
                loop, wall_time_s=time.perf_counter() - self._wall_start, db_path=str(self.db_path or ""), notes=notes
            )
            self.sink.end_run(loop.run_id, {**summary.as_dict(), "safety_events": self.events})
            self._publish_state(force=True, status="stopped")
        except Exception:
            log.exception("the ROS run could not be closed cleanly")
        finally:
            self.sink.close()

    # -- events of the loop (worker thread) -----------------------------------------------------------
    def _on_event(self, e) -> None:
        if e.kind == "execute":
            traj = e.data["trajectory"]
            self.tool_path_q = traj.q
            self._publish_trajectory(traj.q, traj.qd, traj.time_s, start_s=self._unix(e.time_s))
        elif e.kind == "stop" and "trajectory" in e.data:
            stop = e.data["trajectory"]
            self._publish_trajectory(stop.q, stop.qd, stop.time_s, start_s=self._unix(e.time_s))
            self._event("person_stop", e.data.get("reason", ""), sequence=e.data.get("sequence"))
            self.rospy.loginfo(f"hrieval: stop along the path: {e.data.get('reason', '')}")
        elif e.kind == "plan":
            from hrieval.live.topics import plan_metrics_message

            rec = e.data["record"]
            self.target_position = [float(x) for x in rec.goal_position]
            self._string("plan_metrics", plan_metrics_message(rec, extra=e.data.get("extra")))

    # -- publishing -----------------------------------------------------------------------------------
    def _string(self, key: str, data: dict[str, Any]) -> None:
        from std_msgs.msg import String

        self._pubs[key].publish(String(data=json.dumps(data, allow_nan=False, default=_json_default)))

    def _unix(self, t_loop: float) -> float:
        """Unix time of loop time ``t_loop`` (the loop runs on the wall clock)."""
        return time.time() - (self.loop.clock.now() - t_loop)

    def _publish_trajectory(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        time_s: np.ndarray,
        *,
        offset_s: float = 0.0,
        start_s: float | None = None,
    ) -> None:
        """``q``/``qd`` (N, dof) at ``time_s`` (N,) as one JointTrajectory; its header stamp is ``start_s``
        (unix; default now): when the loop started the move, so a controller skips the time the message took
        to build and travel, and the robot is where the loop's samples say."""
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        rospy = self.rospy
        msg = JointTrajectory()
        msg.header.stamp = rospy.Time.now() if start_s is None else rospy.Time.from_sec(start_s)
        msg.joint_names = list(self.driver.joint_names)
        t0 = float(time_s[0])
        points = []
        for k in range(len(q)):
            pt = JointTrajectoryPoint()
            pt.positions = [float(x) for x in q[k]]
            pt.velocities = [float(x) for x in qd[k]]
            pt.time_from_start = rospy.Duration.from_sec(float(time_s[k]) - t0 + offset_s)
            points.append(pt)
        msg.points = points
        self._pubs["command"].publish(msg)

    def _publish_hold(self, q: np.ndarray) -> None:
        """One point at ``q``, zero velocity: the controller holds the position (the stop command)."""
        hold = self.config.stop.hold_time_s
        self._publish_trajectory(np.asarray(q)[None], np.zeros((1, len(q))), np.zeros(1), offset_s=hold)

    def _status(self) -> str:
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
            "status": status or self._status(),
            "run_id": loop.run_id,
        }
        text = json.dumps(state, sort_keys=True)
        if force or text != self._last_state:
            self._last_state = text
            self._string("loop_state", state)

    def _tick(self) -> None:
        self._publish_state()
        now = time.monotonic()
        if now >= self._next_markers and self._pubs["markers"].get_num_connections() > 0:
            self._next_markers = now + 1.0 / self.config.markers_hz
            from hrieval.ros.markers import scene_markers

            self._pubs["markers"].publish(scene_markers(self))


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not JSON")


def run_node(
    *,
    experiment: str,
    planner: str,
    config: RosConfig,
    db_path: str | None,
    stop: threading.Event,
    **options: Any,
) -> RosNode:
    """Run the node until ``stop`` is set, ROS shuts down or the loop fails (blocking); returns the node.

    Raises:
        HrievalError: it could not start (no joint states, unknown experiment or planner) or the loop failed.
    """
    node = RosNode(experiment=experiment, planner=planner, config=config, db_path=db_path, **options)
    node.start()
    rospy = node.rospy
    try:
        while not stop.wait(0.2) and node.alive and not rospy.is_shutdown():
            pass
    except KeyboardInterrupt:
        stop.set()
    finally:
        node.close()
        rospy.signal_shutdown("hrieval ros stopped")
    if node.error is not None:
        raise HrievalError(f"the live loop failed: {node.error}") from node.error
    return node
