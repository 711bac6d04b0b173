"""``hrieval ros --rosbridge ws://HOST:9090``: the node's loop on a cell reached through its rosbridge_server
(roslibpy), for ROS 2 cells without ROS on the evaluation machine.

Same topics (:data:`hrieval.ros.config.DEFAULT_TOPICS`, remappable) and the same run as
:class:`hrieval.ros.node.RosNode`: the worker (:class:`hrieval.ros.worker.CellWorker`: loop, scene source,
tracked person, driver over ``/joint_states``, stop rules, storage) is shared; this module is the roslibpy
transport only. Messages are rosbridge JSON (dicts; ``uint8[]`` data base64), read through :class:`Msg` by the
node's own conversion (:mod:`hrieval.live.messages`). TF comes from ``/tf`` and ``/tf_static``
(:class:`hrieval.perception.bag.TfBuffer`).
Published: the JointTrajectory commands, ``/hrieval/plan_metrics``, ``/hrieval/loop_state`` and
``/hrieval/safety_events`` (no RViz markers).
"""

from __future__ import annotations

import base64
import logging
import threading
import time
from typing import Any
from urllib.parse import urlparse

import numpy as np

from hrieval.errors import HrievalError, MissingDependencyError
from hrieval.ros.config import RosConfig
from hrieval.ros.worker import CellWorker, WorkerHandle, joint_stamp, run_until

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


class RosbridgeTransport:
    """roslibpy's side of :class:`~hrieval.ros.worker.CellWorker`: topics through the server, TF from /tf."""

    def __init__(self, ros, config: RosConfig) -> None:
        import roslibpy

        from hrieval.perception.bag import TfBuffer

        self.ros = ros
        self.config = config
        self._Message = roslibpy.Message
        self.tf = TfBuffer()
        self._tf_lock = threading.Lock()
        t = config.topics
        self.topics: dict[str, Any] = {}
        for key, typ in (
            ("command", "trajectory_msgs/JointTrajectory"),
            ("plan_metrics", "std_msgs/String"),
            ("loop_state", "std_msgs/String"),
            ("safety", "std_msgs/String"),
        ):
            self.topics[key] = roslibpy.Topic(ros, t[key], typ, latch=key in ("plan_metrics", "loop_state"))
            self.topics[key].advertise()

    def on_tf(self, msg: dict[str, Any]) -> None:
        with self._tf_lock:
            self.tf.add(Msg(msg))

    def pose(self, frame_id: str) -> np.ndarray | None:
        with self._tf_lock:
            try:
                return self.tf.lookup(self.config.planning_frame, frame_id)
            except HrievalError:
                return None

    def publish_trajectory(self, joint_names, q, qd, time_s, *, offset_s: float = 0.0, start_s=None) -> None:
        t_from = np.asarray(time_s, dtype=float) - float(time_s[0]) + offset_s
        points = [
            {"positions": p, "velocities": v, "accelerations": [], "effort": [], "time_from_start": _time(t)}
            for p, v, t in zip(np.asarray(q).tolist(), np.asarray(qd).tolist(), t_from.tolist(), strict=True)
        ]
        msg = {
            "header": {"stamp": _time(time.time() if start_s is None else start_s), "frame_id": ""},
            "joint_names": list(joint_names),
            "points": points,
        }
        self.topics["command"].publish(self._Message(msg))

    def publish_string(self, key: str, text: str) -> None:
        if key in self.topics:
            self.topics[key].publish(self._Message({"data": text}))

    def log(self, level: str, text: str) -> None:
        log.log({"info": logging.INFO, "warn": logging.WARNING}.get(level, logging.ERROR), "%s", text)

    def tick(self) -> None:
        pass


class RosbridgeNode(WorkerHandle):
    """One live run through a rosbridge server. :meth:`start` (raises when it cannot), :meth:`close`."""

    def __init__(
        self, url: str, *, experiment: str, planner: str, config: RosConfig = RosConfig(), **options: Any
    ) -> None:
        """``options``: the run's (:class:`~hrieval.ros.worker.CellWorker`: db_path, iterations, time_limit_s, seed)."""
        self.host, self.port = parse_url(url)
        self.url = url
        self.experiment, self.planner, self.config = experiment, planner, config
        self.options = options
        self.ros: Any = None
        self._subs: list[Any] = []

    def start(self, *, timeout_s: float = 60.0) -> RosbridgeNode:
        try:
            import roslibpy
        except ImportError as exc:
            raise MissingDependencyError("--rosbridge needs roslibpy: pip install 'hrieval[rosbridge]'") from exc
        cfg = self.config
        self.worker = w = CellWorker(
            None,
            experiment=self.experiment,
            planner=self.planner,
            config=cfg,
            **self.options,
            source="rosbridge",
            run_meta={"url": self.url},
            thread_name="hrieval-rosbridge",
        )
        self.ros = roslibpy.Ros(host=self.host, port=self.port)
        try:
            self.ros.run(timeout=10)
        except Exception as exc:
            raise HrievalError(
                f"cannot connect to the rosbridge server at {self.url} ({type(exc).__name__}: {exc})"
            ) from None
        w.prepare()
        w.transport = transport = RosbridgeTransport(self.ros, cfg)
        t = cfg.topics
        subs = [
            (t["joint_states"], "sensor_msgs/JointState", self._on_joints),
            (t["body"], "visualization_msgs/MarkerArray", lambda m: w.on_body(Msg(m))),
            (t["circle"], "std_msgs/Bool", lambda m: w.on_circle(m.get("data"))),
            (t["tracking"], "std_msgs/Bool", lambda m: w.on_tracking(m.get("data"))),
            (t["goal"], "geometry_msgs/PoseStamped", lambda m: w.on_goal(Msg(m))),
            (t["goal_planner"], "std_msgs/String", lambda m: w.on_goal_planner(m.get("data"))),
            ("/tf", "tf2_msgs/TFMessage", transport.on_tf),
            ("/tf_static", "tf2_msgs/TFMessage", transport.on_tf),
        ]
        if cfg.input == "depth":
            subs += [
                (t["camera_info"], "sensor_msgs/CameraInfo", self._on_info),
                (t["depth"], "sensor_msgs/Image", lambda m: w.on_depth(Msg(m))),
            ]
        elif cfg.input == "pointcloud":
            subs.append((t["points"], "sensor_msgs/PointCloud2", lambda m: w.on_cloud(Msg(m))))
        for topic, typ, cb in subs:
            sub = roslibpy.Topic(self.ros, topic, typ, queue_length=1)
            sub.subscribe(_guard(cb))
            self._subs.append(sub)
        try:
            w.start(timeout_s=timeout_s, what=f" through {self.url}")
        except BaseException:
            self.close()
            raise
        return self

    def _on_joints(self, msg: dict[str, Any]) -> None:
        m = Msg(msg)
        assert self.worker is not None  # subscribed after the worker is made
        self.worker.on_joints(m.name, m.position, m.velocity, joint_stamp(m.header))

    def _on_info(self, msg: dict[str, Any]) -> None:
        assert self.worker is not None  # subscribed after the worker is made
        self.worker.on_camera_info(msg.get("K", msg.get("k")), msg["width"], msg["height"])

    def close(self, timeout_s: float = 30.0) -> None:
        if self.worker is not None:
            self.worker.close(timeout_s)
        for sub in self._subs:
            try:
                sub.unsubscribe()
            except Exception:
                log.debug("unsubscribe failed", exc_info=True)
        self._subs = []
        try:
            if self.ros is not None:
                self.ros.close()
        except Exception:
            log.debug("close failed", exc_info=True)


def _guard(cb):
    """``cb`` that logs and drops a message it cannot take (a malformed message must not kill roslibpy's thread)."""

    def wrapped(msg: dict[str, Any]) -> None:
        try:
            cb(msg)
        except Exception as exc:
            log.warning("hrieval rosbridge: message rejected: %s", exc)

    return wrapped


def run_rosbridge(url: str, *, stop: threading.Event, **options: Any) -> RosbridgeNode:
    """Run the client until ``stop`` is set or its loop ends or fails (blocking); returns the node.
    ``options``: :class:`RosbridgeNode`'s (experiment, planner, config, db_path, iterations, ...)."""
    node = RosbridgeNode(url, **options).start()
    run_until(node, stop)
    return node
