"""``hrieval ros --rosbridge ws://HOST:9090``: the node's loop on a cell reached through its rosbridge_server
(roslibpy), for ROS 2 cells without ROS on the evaluation machine.

Same topics (:data:`hrieval.ros.config.DEFAULT_TOPICS`, remappable), same loop, scene source, tracked person,
driver over ``/joint_states``, stop rules and storage as :class:`hrieval.ros.node.RosNode`; messages are
rosbridge JSON (dicts; ``uint8[]`` data base64), read through :class:`Msg` by the node's own conversion
(:mod:`hrieval.live.messages`). TF comes from ``/tf`` and ``/tf_static`` (:class:`hrieval.perception.bag.TfBuffer`).
Published: the JointTrajectory commands, ``/hrieval/plan_metrics``, ``/hrieval/loop_state`` and
``/hrieval/safety_events`` (no RViz markers).
"""

from __future__ import annotations

import base64
import json
import logging
import queue
import threading
import time
from typing import Any
from urllib.parse import urlparse

import numpy as np

from hrieval.errors import HrievalError, MissingDependencyError
from hrieval.live.messages import (
    cloud_frame,
    depth_frame,
    nearest_body,
    quaternion_xyzw,
    to_world,
    tracked_bodies,
    transform_matrix,
)
from hrieval.ros.config import RosConfig

log = logging.getLogger(__name__)


class Msg:
    """Attribute access to a rosbridge JSON message (``msg.header.stamp.secs``); ``data`` of base64 text is bytes."""

    def __init__(self, d: dict[str, Any]) -> None:
        self._d = d

    def __getattr__(self, name: str) -> Any:
        try:
            v = self._d[name]
        except KeyError:
            raise AttributeError(name) from None
        return _wrap(name, v)


def _wrap(name: str, v: Any) -> Any:
    if isinstance(v, dict):
        return Msg(v)
    if isinstance(v, list):
        return [Msg(x) if isinstance(x, dict) else x for x in v]
    if name == "data" and isinstance(v, str):
        return base64.b64decode(v)
    return v


def parse_url(url: str) -> tuple[str, int]:
    """(host, port) of ``ws://HOST:PORT``; HrievalError saying what is accepted."""
    u = urlparse(url)
    if u.scheme not in ("ws", "wss") or not u.hostname:
        raise HrievalError(
            f"--rosbridge {url!r} is not a WebSocket URL; accepted: ws://HOST:PORT (e.g. ws://cell:9090)"
        )
    return u.hostname, int(u.port or 9090)


def _time(unix_s: float) -> dict[str, int]:
    secs = int(unix_s)
    return {"secs": secs, "nsecs": int(round((unix_s - secs) * 1e9)) % 1_000_000_000}


class RosbridgeNode:
    """One live run through a rosbridge server. :meth:`start` (raises when it cannot), :meth:`close`."""

    def __init__(
        self,
        url: str,
        *,
        experiment: str,
        planner: str,
        config: RosConfig = RosConfig(),
        db_path: str | None = "hrieval.db",
        iterations: int = 1_000_000,
        time_limit_s: float = 1.0,
        seed: int = 0,
    ) -> None:
        self.host, self.port = parse_url(url)
        self.url = url
        self.experiment, self.planner, self.config = experiment, planner, config
        self.db_path, self.iterations, self.time_limit_s, self.seed = db_path, int(iterations), time_limit_s, seed
        self.loop: Any = None
        self.sink: Any = None
        self.error: BaseException | None = None
        self.events: list[dict[str, Any]] = []
        self._halt = threading.Event()
        self._commands: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=1000)
        self._goal: tuple | None = None
        self._halted: str | None = None
        self._fresh_once = False
        self._started = not config.wait_for_app
        self._frame_seq = 0
        self._last_state: str | None = None
        self._thread: threading.Thread | None = None
        self._topics: dict[str, Any] = {}
        self._subs: list[Any] = []

    def start(self, *, timeout_s: float = 60.0) -> RosbridgeNode:
        try:
            import roslibpy
        except ImportError as exc:
            raise MissingDependencyError("--rosbridge needs roslibpy: pip install 'hrieval[rosbridge]'") from exc
        from hrieval.live.clock import WallClock
        from hrieval.live.loop import LiveLoop, LoopConfig
        from hrieval.live.records import MemorySink
        from hrieval.live.session import planning_setup
        from hrieval.live.storage import StoreSink
        from hrieval.live.topics import GoalPlanner
        from hrieval.perception.bag import TfBuffer
        from hrieval.planning.configs import resolve_planner
        from hrieval.ros.sources import TopicDriver, TopicScene, TrackedPerson, Watchdog
        from hrieval.scene.experiments import get_experiment

        cfg = self.config
        exp = get_experiment(self.experiment)
        name = resolve_planner(self.planner)
        self._goal_planner = GoalPlanner()
        self.ros = roslibpy.Ros(host=self.host, port=self.port)
        try:
            self.ros.run(timeout=10)
        except Exception as exc:
            raise HrievalError(
                f"cannot connect to the rosbridge server at {self.url} ({type(exc).__name__}: {exc})"
            ) from None
        model, spheres, checker, context = planning_setup()
        self.tf = TfBuffer()
        self._tf_lock = threading.Lock()
        self.person = TrackedPerson()
        self.scene = TopicScene(checker, input=cfg.input, person=self.person)
        self.driver = TopicDriver(tuple(model.joint_names), lag_s=cfg.stop.divergence_lag_s)
        self.watchdog = Watchdog(cfg.stop, self.scene, self.person, self.driver, needs_frames=cfg.input != "body")
        t = cfg.topics
        for key, typ in (
            ("command", "trajectory_msgs/JointTrajectory"),
            ("plan_metrics", "std_msgs/String"),
            ("loop_state", "std_msgs/String"),
            ("safety", "std_msgs/String"),
        ):
            self._topics[key] = roslibpy.Topic(self.ros, t[key], typ, latch=key in ("plan_metrics", "loop_state"))
            self._topics[key].advertise()
        subs = [
            (t["joint_states"], "sensor_msgs/JointState", self._on_joints),
            (t["body"], "visualization_msgs/MarkerArray", self._on_body),
            (t["circle"], "std_msgs/Bool", lambda m: self._put(("circle", bool(m.get("data"))))),
            (t["tracking"], "std_msgs/Bool", lambda m: self._put(("tracking", bool(m.get("data"))))),
            (t["goal"], "geometry_msgs/PoseStamped", self._on_goal),
            (t["goal_planner"], "std_msgs/String", self._on_goal_planner),
            ("/tf", "tf2_msgs/TFMessage", self._on_tf),
            ("/tf_static", "tf2_msgs/TFMessage", self._on_tf),
        ]
        if cfg.input == "depth":
            subs += [
                (t["camera_info"], "sensor_msgs/CameraInfo", self._on_info),
                (t["depth"], "sensor_msgs/Image", self._on_depth),
            ]
        elif cfg.input == "pointcloud":
            subs.append((t["points"], "sensor_msgs/PointCloud2", self._on_cloud))
        for topic, typ, cb in subs:
            sub = roslibpy.Topic(self.ros, topic, typ, queue_length=2)
            sub.subscribe(self._guard(cb))
            self._subs.append(sub)
        if not self.driver.wait(timeout_s):
            self.close()
            raise HrievalError(f"no {t['joint_states']} through {self.url} within {timeout_s:g} s")
        loop_cfg = LoopConfig(
            planner=name,
            iterations=self.iterations,
            time_limit_s=self.time_limit_s,
            placement=exp.placement,
            simulated_touch=not cfg.wait_for_app,
            wait_for_start=cfg.wait_for_app,
            warmup_s=0.0,
        )
        self.sink = StoreSink(self.db_path, source="hrieval ros --rosbridge") if self.db_path else MemorySink()
        run_id = f"rosbridge-{exp.name}-{name}-{cfg.input}-s{self.seed}-{int(time.time() * 1000)}"
        self.loop = LiveLoop(
            context,
            self.scene,
            self.driver,
            self.person.points,
            config=loop_cfg,
            clock=WallClock(),
            sink=self.sink,
            on_event=self._on_event,
            experiment=exp.name,
            run_id=run_id,
            seed=self.seed,
            spheres=spheres,
            frame_timer=False,
        )
        self.driver.loop_clock = self.loop.clock
        self.sink.begin_run(
            run_id,
            {
                "kind": "live",
                "source": "rosbridge",
                "url": self.url,
                "experiment": exp.name,
                "planner": name,
                "input": cfg.input,
                "seed": self.seed,
                "realtime": True,
                "config": self.loop.config_dict(),
            },
        )
        self._wall_start = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="hrieval-rosbridge", daemon=True)
        self._thread.start()
        return self

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def close(self, timeout_s: float = 30.0) -> None:
        self._halt.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        for sub in self._subs:
            try:
                sub.unsubscribe()
            except Exception:
                log.debug("unsubscribe failed", exc_info=True)
        self._subs = []
        try:
            self.ros.close()
        except Exception:
            log.debug("close failed", exc_info=True)

    # -- callbacks (roslibpy's thread) ------------------------------------------------------------------
    def _guard(self, cb):
        def wrapped(msg: dict[str, Any]) -> None:
            try:
                cb(msg)
            except Exception as exc:  # a malformed message must not kill the client's thread
                log.warning("hrieval rosbridge: message rejected: %s", exc)

        return wrapped

    def _put(self, command: tuple[str, Any]) -> None:
        try:
            self._commands.put_nowait(command)
        except queue.Full:
            log.warning("command queue full, %s dropped", command[0])

    def _pose(self, frame_id: str) -> np.ndarray | None:
        frame = frame_id.lstrip("/")
        if frame in ("", self.config.planning_frame):
            return np.eye(4)
        with self._tf_lock:
            try:
                return self.tf.lookup(self.config.planning_frame, frame)
            except HrievalError:
                return None

    def _on_tf(self, msg: dict[str, Any]) -> None:
        with self._tf_lock:
            self.tf.add(Msg(msg))

    def _on_joints(self, msg: dict[str, Any]) -> None:
        m = Msg(msg)
        st = m.header.stamp
        stamp = float(getattr(st, "secs", getattr(st, "sec", 0))) + 1e-9 * float(
            getattr(st, "nsecs", getattr(st, "nanosec", 0))
        )
        self.driver.put(m.name, m.position, m.velocity, stamp_s=stamp)

    def _on_info(self, msg: dict[str, Any]) -> None:
        K = msg.get("K", msg.get("k"))
        self.scene.put_camera_info(np.asarray(K, dtype=float), msg["width"], msg["height"])

    def _frame_arrived(self, frame) -> None:
        self.scene.put(frame)
        self._frame_seq += 1
        if self.loop is not None:
            self.loop.frames.put((self._frame_seq, self.loop.clock.now()))

    def _on_depth(self, msg: dict[str, Any]) -> None:
        m = Msg(msg)
        pose = self._pose(self.config.camera_frame or m.header.frame_id)
        if pose is not None:
            self._frame_arrived(depth_frame(m, pose))

    def _on_cloud(self, msg: dict[str, Any]) -> None:
        m = Msg(msg)
        pose = self._pose(self.config.camera_frame or m.header.frame_id)
        if pose is not None:
            self._frame_arrived(cloud_frame(m, pose))

    def _on_body(self, msg: dict[str, Any]) -> None:
        got = nearest_body(tracked_bodies(Msg(msg)), self._pose, body_id=self.config.body_id)
        if got is not None:
            body, pose = got
            self.person.put(to_world(body, pose), body_id=body.body_id, complete=body.complete())

    def _on_goal_planner(self, msg: dict[str, Any]) -> None:
        from hrieval.live.topics import parse_goal_planner

        try:
            self._put(("goal_planner", parse_goal_planner(msg.get("data"))))
        except ValueError as exc:
            log.warning("%s rejected: %s", self.config.topics["goal_planner"], exc)

    def _on_goal(self, msg: dict[str, Any]) -> None:
        m = Msg(msg)
        p, o = m.pose.position, m.pose.orientation
        T = transform_matrix(p, o)
        frame = m.header.frame_id.lstrip("/")
        if frame not in ("", "world"):
            W = self._pose(frame)
            if W is None:
                log.warning("goal rejected: no TF from %s to %r", self.config.planning_frame, frame)
                return
            T = W @ T
        self._put(("goal", (T[:3, 3].copy(), np.asarray(quaternion_xyzw(T[:3, :3])), {"goal_frame": frame})))

    # -- the worker ---------------------------------------------------------------------------------------
    def _drain(self) -> None:
        while True:
            try:
                kind, value = self._commands.get_nowait()
            except queue.Empty:
                return
            loop = self.loop
            if kind == "circle" and value and loop.mode == 2:
                loop.exercise_done()
            elif kind == "tracking" and value:
                loop.start_tracking()
                self._started = True
            elif kind == "goal_planner":
                self._goal_planner = value
            elif kind == "goal":
                self._goal = (*value, self._goal_planner)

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
                    self._publish_state()
                    time.sleep(0.005)
                    continue
                self._fresh_once = True
                if self._halted is not None:
                    self._event("resume", f"fresh data again after: {self._halted}")
                    self._halted = None
                if self._goal is not None and loop.state in ("waiting", "idle", "clearing", "done"):
                    pos, quat, extra, gp = self._goal
                    self._goal = None
                    loop.handle_goal(
                        pos,
                        quat,
                        should_stop=self._halt.is_set,
                        on_tick=self._goal_tick,
                        extra=extra,
                        planner=gp.planner,
                        time_limit_s=gp.time_limit_s,
                    )
                elif self._started and loop.state != "done":
                    loop.step()
                else:
                    time.sleep(0.005)
                self._publish_state()
        except Exception as exc:
            self.error = exc
            log.exception("the rosbridge client's loop failed")
        finally:
            self._shutdown()

    def _goal_tick(self) -> None:
        reason = self.watchdog.check()
        if reason is not None:
            self._safety_stop(reason)
        self._publish_state()

    def _safety_stop(self, reason: str) -> None:
        if self._halted is not None:
            return
        self._halted = reason
        loop = self.loop
        moving = loop.state in ("executing", "stopping")
        self._publish_hold(self.driver.state().q)
        rec = loop.halt(reason) if moving else None
        self._event("stop", reason, sequence=rec.sequence if rec is not None else None, moving=moving)

    def _event(self, kind: str, reason: str, **data: Any) -> None:
        ev = {"time": time.time(), "kind": kind, "reason": reason, **data}
        self.events.append(ev)
        try:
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
                loop.halt("the client stopped")
            summary = summarize(
                loop, wall_time_s=time.perf_counter() - self._wall_start, db_path=str(self.db_path or "")
            )
            self.sink.end_run(loop.run_id, {**summary.as_dict(), "safety_events": self.events})
        except Exception:
            log.exception("the rosbridge run could not be closed cleanly")
        finally:
            self.sink.close()

    def _on_event(self, e) -> None:
        if e.kind == "execute":
            traj = e.data["trajectory"]
            self._publish_trajectory(traj.q, traj.qd, traj.time_s)
        elif e.kind == "stop" and "trajectory" in e.data:
            stop = e.data["trajectory"]
            self._publish_trajectory(stop.q, stop.qd, stop.time_s)
            self._event("person_stop", e.data.get("reason", ""), sequence=e.data.get("sequence"))
        elif e.kind == "plan":
            from hrieval.live.topics import plan_metrics_message

            self._string("plan_metrics", plan_metrics_message(e.data["record"], extra=e.data.get("extra")))

    # -- publishing ---------------------------------------------------------------------------------------
    def _string(self, key: str, data: dict[str, Any]) -> None:
        import roslibpy

        text = json.dumps(data, allow_nan=False, default=lambda x: x.tolist() if hasattr(x, "tolist") else str(x))
        self._topics[key].publish(roslibpy.Message({"data": text}))

    def _publish_trajectory(self, q, qd, time_s, *, offset_s: float = 0.0) -> None:
        import roslibpy

        t0 = float(time_s[0])
        points = [
            {
                "positions": [float(x) for x in q[k]],
                "velocities": [float(x) for x in qd[k]],
                "accelerations": [],
                "effort": [],
                "time_from_start": _time(float(time_s[k]) - t0 + offset_s),
            }
            for k in range(len(q))
        ]
        msg = {
            "header": {"stamp": _time(time.time()), "frame_id": ""},
            "joint_names": list(self.driver.joint_names),
            "points": points,
        }
        self._topics["command"].publish(roslibpy.Message(msg))

    def _publish_hold(self, q) -> None:
        self._publish_trajectory(
            np.asarray(q)[None], np.zeros((1, len(q))), np.zeros(1), offset_s=self.config.stop.hold_time_s
        )

    def _publish_state(self, *, force: bool = False) -> None:
        loop = self.loop
        status = (
            f"stopped: {self._halted}" if self._halted else ("waiting for data" if not self._fresh_once else loop.state)
        )
        state = {
            "version": 1,
            "mode": "reaching" if loop.mode == 2 else "tracking",
            "planner": loop.config.planner,
            "experiment": loop.experiment,
            "input": self.config.input,
            "status": status,
            "run_id": loop.run_id,
        }
        text = json.dumps(state, sort_keys=True)
        if force or text != self._last_state:
            self._last_state = text
            self._string("loop_state", state)


def run_rosbridge(url: str, *, stop: threading.Event, **options: Any) -> RosbridgeNode:
    """Run the client until ``stop`` is set or its loop ends or fails (blocking); returns the node.
    ``options``: :class:`RosbridgeNode`'s (experiment, planner, config, db_path, iterations, ...)."""
    node = RosbridgeNode(url, **options).start()
    try:
        while not stop.wait(0.2) and node.alive:
            pass
    except KeyboardInterrupt:
        stop.set()
    finally:
        node.close()
    if node.error is not None:
        raise HrievalError(f"the live loop failed: {node.error}") from node.error
    return node
