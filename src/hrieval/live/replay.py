"""Replay a session recorded on a cell: the live loop on a ROS 1 or ROS 2 bag of the node's topics (no ROS needed).

``hrieval live --bag session.bag`` reads, in log-time order (:func:`hrieval.perception.bag.read_messages`,
rosbags): depth ``sensor_msgs/Image`` + ``sensor_msgs/CameraInfo`` (input "depth") or
``sensor_msgs/PointCloud2`` (input "pointcloud"), ``/tf`` + ``/tf_static`` (the camera's and the body
markers' frames in the planning frame), ``/joint_states`` (the robot's start state: its first message), the
Azure Kinect driver's ``/body_tracking_data`` markers (the tracked person) and, when recorded, the app's
topics (``/huro_app_circle``, ``/hu_app_user_tracking``, the ``huro_move_robot_metric`` goal). The messages
are turned into frames and points by the node's own conversion (:mod:`hrieval.live.messages`) and fed to the
same :class:`~hrieval.live.loop.LiveLoop` and :class:`~hrieval.live.topic_sources.TopicScene` as the ROS
node's, on scene time = bag time since its first message (:class:`~hrieval.live.clock.SimClock`: planning
takes no scene time, so every planner sees the same recording frame for frame).

The robot is simulated (:class:`~hrieval.live.driver.SimulatedUR3`) from the recorded first joint state: the
planners are evaluated on the recorded person and scene, the recorded robot motion after the start is not
replayed (a planner's path differs from the one recorded). The perception's self filter removes the robot at
its *recorded* joint state (the newest ``/joint_states`` message): that is the robot the recorded frames show.
Goals recorded on the goal topic are served with
:meth:`LiveLoop.handle_goal` between the loop's own moves. Every plan is stored as ``hrieval live``'s
(campaign kind ``live``, run id ``bag-...``).

A bag without the topics the input needs is a one-line :class:`~hrieval.errors.PerceptionError` naming what
it has and what is accepted (the CLI exits 2).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.errors import HrievalError, PerceptionError
from hrieval.live.clock import SimClock
from hrieval.live.driver import SimulatedUR3
from hrieval.live.loop import LiveEvent, LiveLoop, LoopConfig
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
from hrieval.live.records import MemorySink, RecordSink
from hrieval.live.storage import StoreSink
from hrieval.live.topic_sources import TopicScene, TrackedPerson

#: The topics a replay reads by default (the ROS node's defaults, :data:`hrieval.ros.config.DEFAULT_TOPICS`).
REPLAY_TOPICS: dict[str, str] = {
    "depth": "/depth/image_raw",
    "camera_info": "/depth/camera_info",
    "points": "/points2",
    "joint_states": "/joint_states",
    "body": "/body_tracking_data",
    "circle": "/huro_app_circle",
    "tracking": "/hu_app_user_tracking",
    "goal": "huro_move_robot_metric",
}
TYPES: dict[str, str] = {
    "depth": "sensor_msgs/msg/Image",
    "camera_info": "sensor_msgs/msg/CameraInfo",
    "points": "sensor_msgs/msg/PointCloud2",
    "joint_states": "sensor_msgs/msg/JointState",
    "body": "visualization_msgs/msg/MarkerArray",
    "circle": "std_msgs/msg/Bool",
    "tracking": "std_msgs/msg/Bool",
    "goal": "geometry_msgs/msg/PoseStamped",
}
TF_TYPE = "tf2_msgs/msg/TFMessage"
REPLAY_INPUTS = ("depth", "pointcloud", "body")


def _norm(topic: str) -> str:
    return "/" + topic.lstrip("/")


@dataclass(frozen=True)
class ReplayPlan:
    """What a bag holds for a replay: the topics found (key -> topic) and their message counts."""

    topics: dict[str, str]
    counts: dict[str, int]


def check_bag(path: str | Path, *, input: str = "depth", topics: dict[str, str] | None = None) -> ReplayPlan:
    """The topics of ``path`` a replay with ``input`` uses; PerceptionError when one it needs is missing."""
    from hrieval.perception.bag import bag_contents

    if input not in REPLAY_INPUTS:
        raise HrievalError(f"unknown replay input {input!r}; accepted: {', '.join(REPLAY_INPUTS)}")
    names = {**REPLAY_TOPICS, **(topics or {})}
    contents = bag_contents(path)
    have = {_norm(t): (t, m) for t, m in contents.topics.items()}
    found: dict[str, str] = {}
    counts: dict[str, int] = {}
    for key, name in names.items():
        got = have.get(_norm(name))
        if got is None:
            continue
        topic, msgtype = got
        if msgtype != TYPES[key]:
            raise PerceptionError(
                f"bag {contents.path}: {topic} is {msgtype}; accepted: {TYPES[key]} (the {key} topic)"
            )
        found[key] = topic
        counts[key] = contents.counts.get(topic, 0)
    needed = ["joint_states", "body"] + {"depth": ["depth", "camera_info"], "pointcloud": ["points"]}.get(input, [])
    missing = [k for k in needed if not counts.get(k)]
    if missing:
        listing = ", ".join(f"{t} ({m})" for t, m in contents.topics.items()) or "no topics"
        want = ", ".join(f"{names[k]} ({TYPES[k]})" for k in missing)
        raise PerceptionError(
            f"bag {contents.path} has no {want} for a replay with input {input}; it has {listing}; accepted: a bag "
            f"of the node's topics (docs/ros.md, Replay)"
        )
    return ReplayPlan(found, counts)


class _Tf:
    """Latest transforms (static and dynamic), looked up into the planning frame."""

    def __init__(self, planning_frame: str) -> None:
        from hrieval.perception.bag import TfBuffer

        self.buffer = TfBuffer()
        self.planning_frame = planning_frame

    def pose(self, frame_id: str) -> np.ndarray | None:
        if frame_id.lstrip("/") in ("", self.planning_frame):
            return np.eye(4)
        try:
            return self.buffer.lookup(self.planning_frame, frame_id)
        except PerceptionError:
            return None


class BagReplay:
    """Feeds a bag's messages to a live loop as scene time passes (:meth:`feed_until`); goals are queued."""

    def __init__(
        self, path: str | Path, plan: ReplayPlan, *, planning_frame: str = "base_link", camera_frame: str = ""
    ) -> None:
        from hrieval.perception.bag import read_messages

        self.path = Path(path)
        self.plan = plan
        self.keys = {t: k for k, t in plan.topics.items()}
        self.tf = _Tf(planning_frame)
        self.camera_frame = camera_frame
        self._it: Iterator[tuple[str, str, float, Any]] = read_messages(
            path, [*plan.topics.values(), "/tf", "/tf_static", "tf", "tf_static"]
        )
        self._next: tuple[str, str, float, Any] | None = None
        self.t0: float | None = None
        self.exhausted = False
        self.loop: LiveLoop | None = None
        self.scene: TopicScene | None = None
        self.person = TrackedPerson()
        self.q0: np.ndarray | None = None
        self.q_recorded: np.ndarray | None = None
        """(dof,) the newest recorded joint state: the robot the recorded frames show."""
        self.joint_names: tuple[str, ...] = ()
        self.goals: list[tuple[np.ndarray, np.ndarray, dict[str, Any]]] = []
        self.frames = 0
        self.rejected: dict[str, int] = {}
        self.messages = 0

    def _peek(self) -> tuple[str, str, float, Any] | None:
        if self._next is None and not self.exhausted:
            self._next = next(self._it, None)
            if self._next is None:
                self.exhausted = True
            elif self.t0 is None:
                self.t0 = self._next[2]
        return self._next

    def first_joint_state(self, joint_names: tuple[str, ...]) -> np.ndarray:
        """(dof,) the first recorded joint state, in ``joint_names`` order; messages before it are applied."""
        self.joint_names = tuple(joint_names)
        while self.q0 is None:
            item = self._peek()
            if item is None:
                raise PerceptionError(
                    f"bag {self.path}: no {REPLAY_TOPICS['joint_states']} message with the joints "
                    f"{', '.join(joint_names)}; accepted: sensor_msgs/JointState naming every robot joint"
                )
            self._next = None
            self._apply(*item)
        return self.q0

    def feed_until(self, t_s: float) -> None:
        """Apply every message logged up to scene time ``t_s`` (seconds since the bag's first message)."""
        while True:
            item = self._peek()
            if item is None or item[2] - (self.t0 or 0.0) > t_s + 1e-9:
                return
            self._next = None
            self._apply(*item)

    def _reject(self, key: str) -> None:
        self.rejected[key] = self.rejected.get(key, 0) + 1

    def _apply(self, topic: str, msgtype: str, t_abs: float, msg: Any) -> None:
        """One logged message at bag time ``t_abs``: a transform into the tf buffer, the others to the handler
        of their kind (the key of their topic in the plan); messages of other topics are counted only."""
        self.messages += 1
        t = t_abs - (self.t0 or t_abs)
        if msgtype == TF_TYPE:
            self.tf.buffer.add(msg)
            return
        key = self.keys.get(topic)
        if key == "joint_states":
            self._on_joint_state(msg)
        elif key == "camera_info":
            self._on_camera_info(msg)
        elif key in ("depth", "points"):
            self._on_frame(key, msg, t)
        elif key == "body":
            self._on_body(msg)
        elif key in ("circle", "tracking"):
            self._on_app_flag(key, msg)
        elif key == "goal":
            self._on_goal(msg, t)

    def _on_joint_state(self, msg: Any) -> None:
        """The recorded joint state (the first one is the replay's start), once the robot's joints are known;
        a message that does not name every joint is rejected."""
        if not self.joint_names:
            return
        index = {str(n): i for i, n in enumerate(msg.name)}
        pos = np.asarray(msg.position, dtype=np.float64)
        if all(n in index and index[n] < len(pos) for n in self.joint_names):
            self.q_recorded = pos[[index[n] for n in self.joint_names]]
            if self.q0 is None:
                self.q0 = self.q_recorded.copy()
        else:
            self._reject("joint_states")

    def _on_camera_info(self, msg: Any) -> None:
        """The depth camera's intrinsics (ROS 1 ``K`` or ROS 2 ``k``) to the scene."""
        if self.scene is None:
            return
        K = getattr(msg, "K", None)
        K = msg.k if K is None else K
        self.scene.put_camera_info(np.asarray(K, dtype=float), msg.width, msg.height)

    def _on_frame(self, key: str, msg: Any, t: float) -> None:
        """A depth image (``key`` "depth") or point cloud ("points") in the camera's pose at scene time ``t``
        to the scene, and its (index, time) to the loop's frames; rejected without a pose or when it does not
        convert."""
        if self.scene is None:
            return
        pose = self.tf.pose(self.camera_frame or msg.header.frame_id)
        if pose is None:
            self._reject(key)
            return
        try:
            frame = depth_frame(msg, pose) if key == "depth" else cloud_frame(msg, pose)
        except HrievalError:
            self._reject(key)
            return
        self.scene.put(dataclasses.replace(frame, stamp_s=t))
        self.frames += 1
        if self.loop is not None:
            self.loop.frames.put((self.frames, t))

    def _on_body(self, msg: Any) -> None:
        """The tracked body nearest the camera, in the world, to the tracked person; rejected if there is none
        with a known pose."""
        got = nearest_body(tracked_bodies(msg), self.tf.pose)
        if got is None:
            self._reject("body")
            return
        body, pose = got
        self.person.put(to_world(body, pose), body_id=body.body_id, complete=body.complete())

    def _on_app_flag(self, key: str, msg: Any) -> None:
        """The app's ``/huro_app_circle`` (``key`` "circle": the exercise is done) or ``/hu_app_user_tracking``
        ("tracking": start tracking), when true."""
        if self.loop is None or not bool(msg.data):
            return
        if key == "circle":
            self.loop.exercise_done()
        else:
            self.loop.start_tracking()

    def _on_goal(self, msg: Any, t: float) -> None:
        """A goal pose, in the planning frame, queued with its frame, stamp and bag time; rejected when its
        frame has no known pose."""
        p, o = msg.pose.position, msg.pose.orientation
        frame = msg.header.frame_id.lstrip("/")
        T = transform_matrix(p, o)
        if frame not in ("", "world", self.tf.planning_frame):
            W = self.tf.pose(frame)
            if W is None:
                self._reject("goal")
                return
            T = W @ T
        extra = {"goal_frame": msg.header.frame_id, "goal_stamp_s": stamp_s(msg.header), "bag_time_s": t}
        self.goals.append((T[:3, 3].copy(), np.asarray(quaternion_xyzw(T[:3, :3])), extra))


class RecordedRobotScene:
    """The topic scene with the self filter at the *recorded* joint state: the recorded frames show the robot as
    it moved then, not where the simulated robot of the replay is (which is not in them)."""

    def __init__(self, scene: TopicScene, feed: BagReplay) -> None:
        self.scene = scene
        self.feed = feed
        self.input = scene.input

    def update(self, t_s: float, q_robot: np.ndarray):
        q = self.feed.q_recorded if self.feed.q_recorded is not None else q_robot
        return self.scene.update(t_s, q)


@dataclass(frozen=True)
class ReplayResult:
    summary: Any
    """The run's :class:`~hrieval.live.session.LiveSummary`."""
    frames: int
    messages: int
    goals: int
    """Goals of the goal topic served."""
    rejected: dict[str, int]


def replay_bag(
    path: str | Path,
    *,
    experiment: str = "E1",
    planner: str = "RRTConnect",
    input: str = "depth",
    iterations: int = 100,
    time_limit_s: float = 1.0,
    seed: int = 0,
    db_path: str | None = "hrieval.db",
    topics: dict[str, str] | None = None,
    planning_frame: str = "base_link",
    on_event: Callable[[LiveEvent], None] | None = None,
) -> ReplayResult:
    """Run the live loop on the recording at ``path`` until the bag ends (the move then under way completes)
    or ``iterations`` plans were made; every plan stored in ``db_path`` (None: memory only)."""
    from hrieval.live.session import planning_setup, summarize
    from hrieval.planning.configs import resolve_planner
    from hrieval.scene.experiments import get_experiment

    exp = get_experiment(experiment)
    name = resolve_planner(planner)
    if iterations < 1:
        raise HrievalError(f"iterations is {iterations}; expected at least 1 plan")
    plan = check_bag(path, input=input, topics=topics)
    model, spheres, checker, context = planning_setup()
    feed = BagReplay(path, plan, planning_frame=planning_frame)
    q0 = feed.first_joint_state(tuple(model.joint_names))
    feed.scene = TopicScene(checker, input=input, person=feed.person)
    driver = SimulatedUR3(q0, lower=model.lower, upper=model.upper)
    has_app = "circle" in plan.topics
    cfg = LoopConfig(
        planner=name,
        iterations=iterations,
        time_limit_s=time_limit_s,
        placement=exp.placement,
        simulated_touch=not has_app,
        wait_for_start="tracking" in plan.topics,
    )
    sink: RecordSink = StoreSink(db_path, source="hrieval live --bag") if db_path else MemorySink()
    clock = SimClock()
    run_id = f"bag-{exp.name}-{name}-{input}-s{seed}-{int(time.time() * 1000)}"
    loop = LiveLoop(
        context,
        RecordedRobotScene(feed.scene, feed),
        driver,
        feed.person.points,
        config=cfg,
        clock=clock,
        sink=sink,
        on_event=on_event,
        experiment=exp.name,
        run_id=run_id,
        seed=seed,
        spheres=spheres,
        frame_timer=False,
    )
    feed.loop = loop
    sink.begin_run(
        run_id,
        {
            "kind": "live",
            "source": "bag",
            "bag": str(Path(path).resolve()),
            "experiment": exp.name,
            "planner": name,
            "input": input,
            "seed": seed,
            "config": loop.config_dict(),
            "topics": plan.topics,
        },
    )
    w0 = time.perf_counter()
    served = 0

    def tick() -> None:
        feed.feed_until(clock.now())

    try:
        while loop.state != "done":
            tick()
            if feed.goals and loop.state not in ("executing", "stopping", "waiting"):
                pos, quat, extra = feed.goals.pop(0)
                loop.handle_goal(pos, quat, on_tick=tick, extra=extra)
                served += 1
                continue
            if feed.exhausted and loop.state not in ("executing", "stopping"):
                break
            loop.step()
    finally:
        summary = summarize(loop, wall_time_s=time.perf_counter() - w0, db_path=str(db_path or ""))
        sink.end_run(run_id, summary.as_dict())
        sink.close()
    return ReplayResult(summary, feed.frames, feed.messages, served, dict(feed.rejected))
