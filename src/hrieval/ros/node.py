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

This module is the rospy transport only (publishers, subscribers, TF, /rosout, RViz markers): the run itself
(scene update, stop rules, planning through the loop, storage, what is published when) is
:class:`hrieval.ros.worker.CellWorker`, shared with the rosbridge client.

**Threads.** rospy's callbacks convert and store the newest data (:mod:`hrieval.ros.sources`) and queue the
app's commands; one worker thread (``hrieval-ros``) steps the loop on the wall clock, serves goals, perceives
every new frame once (the newest), checks the stop rules and publishes.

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

import functools
import threading
import time
from typing import Any

import numpy as np

from hrieval.live.messages import transform_matrix
from hrieval.ros import import_rospy
from hrieval.ros.config import RosConfig
from hrieval.ros.worker import CellWorker, WorkerHandle, joint_stamp, run_until

NODE_NAME = "hrieval"
DEPTH_BUFF_SIZE = 2**24
"""rospy's receive buffer of the image and cloud subscribers, bytes: a few whole 640x576 16UC1 images (737 kB)
or 1024x1024 clouds, so a frame is read in one piece and queue_size=1 keeps only the newest."""


class RosTransport:
    """rospy's side of :class:`~hrieval.ros.worker.CellWorker`: TF, publishers, /rosout, RViz markers."""

    def __init__(self, rospy, config: RosConfig) -> None:
        import tf2_ros
        from std_msgs.msg import Header, String
        from trajectory_msgs.msg import JointTrajectory
        from visualization_msgs.msg import MarkerArray

        self.rospy = rospy
        self.config = config
        self._String, self._Header = String, Header
        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self._tf_listener = tf2_ros.TransformListener(self.tf)
        t = config.topics
        self.pubs = {
            "command": rospy.Publisher(t["command"], JointTrajectory, queue_size=10, tcp_nodelay=True),
            "plan_metrics": rospy.Publisher(t["plan_metrics"], String, queue_size=100, latch=True),
            "loop_state": rospy.Publisher(t["loop_state"], String, queue_size=10, latch=True),
            "markers": rospy.Publisher(t["markers"], MarkerArray, queue_size=2),
            "safety": rospy.Publisher(t["safety"], String, queue_size=100),
        }
        self.worker: CellWorker | None = None
        self._next_markers = 0.0

    def pose(self, frame_id: str) -> np.ndarray | None:
        rospy = self.rospy
        try:
            tr = self.tf.lookup_transform(
                self.config.planning_frame, frame_id, rospy.Time(0), rospy.Duration(self.config.tf_timeout_s)
            )
        except Exception:  # tf2 lookup, connectivity or extrapolation errors
            return None
        return transform_matrix(tr.transform.translation, tr.transform.rotation)

    def publish_trajectory(self, joint_names, q, qd, time_s, *, offset_s: float = 0.0, start_s=None) -> None:
        rospy = self.rospy
        header = self._Header(stamp=rospy.Time.now() if start_s is None else rospy.Time.from_sec(start_s))
        t_from = np.asarray(time_s, dtype=float) - float(time_s[0]) + offset_s
        self.pubs["command"].publish(packed_trajectory(header, list(joint_names), points_bytes(q, qd, t_from)))

    def publish_string(self, key: str, text: str) -> None:
        self.pubs[key].publish(self._String(data=text))

    def log(self, level: str, text: str) -> None:
        {"info": self.rospy.loginfo, "warn": self.rospy.logwarn}.get(level, self.rospy.logerr)(text)

    def tick(self) -> None:
        now = time.monotonic()
        pub = self.pubs["markers"]
        if self.worker is not None and now >= self._next_markers and pub.get_num_connections() > 0:
            self._next_markers = now + 1.0 / self.config.markers_hz
            from hrieval.ros.markers import scene_markers

            pub.publish(scene_markers(self.worker, self.rospy))


def points_bytes(q: np.ndarray, qd: np.ndarray, time_from_start_s: np.ndarray) -> bytes:
    """The ``points`` of a ``trajectory_msgs/JointTrajectory`` in ROS 1's wire format (count, then per point
    positions, velocities, empty accelerations and effort, ``time_from_start``), packed by NumPy at once:
    building a JointTrajectoryPoint per sample and serializing them in Python took a few ms per 250-point
    move on an idle machine and tens of ms on a loaded one, on the way from the plan to the controller."""
    q = np.asarray(q, dtype="<f8")
    n, dof = q.shape
    rec = np.zeros(
        n,
        dtype=[("np", "<u4"), ("p", "<f8", dof), ("nv", "<u4"), ("v", "<f8", dof), ("na", "<u4"), ("ne", "<u4"),
               ("s", "<i4"), ("ns", "<i4")],
    )  # fmt: skip
    rec["np"] = rec["nv"] = dof
    rec["p"] = q
    rec["v"] = np.asarray(qd, dtype="<f8")
    t = np.asarray(time_from_start_s, dtype=np.float64)
    secs = np.trunc(t)  # as genpy's Duration.from_sec
    rec["s"] = secs
    rec["ns"] = ((t - secs) * 1e9).astype(np.int64)
    return np.uint32(n).astype("<u4").tobytes() + rec.tobytes()


def packed_trajectory(header, joint_names: list[str], packed_points: bytes):
    """A ``trajectory_msgs/JointTrajectory`` (rospy) with the points :func:`points_bytes` packed."""
    return _packed_class()(header, joint_names, packed_points)


@functools.cache
def _packed_class():
    from trajectory_msgs.msg import JointTrajectory

    class PackedTrajectory(JointTrajectory):
        """A JointTrajectory whose points are already in wire format (:func:`points_bytes`)."""

        # No __slots__ of its own: genpy checks constructor keywords against ``__slots__``, which stays the base's
        # (the fields of JointTrajectory), and ``packed_points`` lives in the instance's __dict__.

        def __init__(self, header, joint_names, packed_points: bytes) -> None:
            super().__init__(header=header, joint_names=joint_names, points=[])
            self.packed_points = packed_points

        def serialize(self, buff) -> None:
            super().serialize(buff)  # header, joint names and, last, the empty point list: a 4-byte count
            buff.seek(buff.tell() - 4)
            buff.write(self.packed_points)

    return PackedTrajectory


class RosNode(WorkerHandle):
    """One live run on a ROS 1 cell. :meth:`start` (raises when it cannot), :meth:`close`, or :func:`run_node`."""

    def __init__(
        self,
        *,
        experiment: str,
        planner: str,
        config: RosConfig = RosConfig(),
        node_name: str = NODE_NAME,
        **options: Any,
    ) -> None:
        """``options``: the run's (:class:`~hrieval.ros.worker.CellWorker`: db_path, iterations, time_limit_s, seed)."""
        self.experiment, self.planner, self.config = experiment, planner, config
        self.options = options
        self.node_name = node_name
        self._subs: list[Any] = []

    def start(self, *, timeout_s: float = 60.0) -> RosNode:
        """Init the node, subscribe, wait for the first joint state, build the loop, warm up, start the worker."""
        rospy = import_rospy()
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2
        from std_msgs.msg import Bool, String
        from visualization_msgs.msg import MarkerArray

        self.rospy = rospy
        cfg = self.config
        meta = {"ros": {"topics": dict(cfg.topics), "planning_frame": cfg.planning_frame}}
        self.worker = w = CellWorker(
            None, experiment=self.experiment, planner=self.planner, config=cfg, **self.options, run_meta=meta
        )
        w.prepare()
        rospy.init_node(self.node_name, anonymous=False, disable_signals=True)
        w.transport = transport = RosTransport(rospy, cfg)
        transport.worker = w
        t = cfg.topics
        sub = rospy.Subscriber
        self._subs = [
            sub(t["joint_states"], JointState, self._on_joints, queue_size=10, tcp_nodelay=True),
            sub(t["body"], MarkerArray, w.on_body, queue_size=1, tcp_nodelay=True),
            sub(t["circle"], Bool, lambda m: w.on_circle(m.data)),
            sub(t["tracking"], Bool, lambda m: w.on_tracking(m.data)),
            sub(t["goal"], PoseStamped, w.on_goal, queue_size=5, tcp_nodelay=True),
            sub(t["goal_planner"], String, lambda m: w.on_goal_planner(m.data), queue_size=5),
        ]
        if cfg.input == "depth":
            self._subs += [
                sub(t["camera_info"], CameraInfo, lambda m: w.on_camera_info(m.K, m.width, m.height), queue_size=1),
                sub(t["depth"], Image, w.on_depth, queue_size=1, buff_size=DEPTH_BUFF_SIZE, tcp_nodelay=True),
            ]
        elif cfg.input == "pointcloud":
            self._subs.append(
                sub(t["points"], PointCloud2, w.on_cloud, queue_size=1, buff_size=2 * DEPTH_BUFF_SIZE, tcp_nodelay=True)
            )
        try:
            w.start(timeout_s=timeout_s)
        except BaseException:
            self.close()
            raise
        rospy.loginfo(f"hrieval: {w.exp.name} {w.planner}, input {cfg.input}, commands on {t['command']}")
        return self

    def _on_joints(self, msg) -> None:
        assert self.worker is not None  # subscribed after the worker is made
        self.worker.on_joints(msg.name, msg.position, msg.velocity, joint_stamp(msg.header))

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop the worker (a moving robot is held), store the run's summary, unsubscribe."""
        if self.worker is not None:
            self.worker.close(timeout_s)
        for s in self._subs:
            s.unregister()
        self._subs = []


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
        run_until(node, stop, shutdown=rospy.is_shutdown)
    finally:
        rospy.signal_shutdown("hrieval ros stopped")
    return node
