"""What the loop reads on a real cell, fed by the node's subscriber callbacks (no rospy here).

- :class:`TopicScene`: the loop's :class:`~hrieval.live.scene.SceneSource` over the newest depth image (or
  cloud) that arrived: the perception pipeline of :mod:`hrieval.perception`, built when the first frame and
  its CameraInfo are there (intrinsics from CameraInfo, pose from TF per frame); input "body" turns the tracked
  body's capsules into the field instead (no depth needed).
- :class:`TrackedPerson`: the newest tracked skeleton (world frame): the loop's person points (the monitored
  point of Eqs. 6–7, the hand) and the person model's capsules.
- :class:`TopicDriver`: the loop's :class:`~hrieval.live.driver.Driver` over /joint_states; it keeps the
  commanded sample so the node can tell when the robot does not follow.
- :class:`Watchdog`: the stop rules (:class:`~hrieval.ros.config.StopRules`) over the arrival times.

Callbacks run on rospy's threads, the loop on the node's worker: every shared value is behind a lock.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from hrieval.errors import HrievalError
from hrieval.live.driver import JointState
from hrieval.live.scene import GroundTruthScene, SceneUpdate
from hrieval.perception.camera import CameraModel
from hrieval.perception.frames import CloudFrame, DepthFrame
from hrieval.ros.config import StopRules
from hrieval.scene.field import DistanceGrid
from hrieval.scene.person import body_shapes
from hrieval.scene.shapes import Capsule, Sphere


class TrackedPerson:
    """The newest tracked skeleton, world frame; ``points(t)`` / ``shapes(t)`` for the loop (t is ignored)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._points: dict[str, np.ndarray] = {}
        self._shapes: tuple[Capsule | Sphere, ...] = ()
        self.last_wall = -np.inf
        """time.monotonic() of the last body seen."""
        self.body_id: int | None = None
        self.messages = 0

    def put(self, points: dict[str, np.ndarray], *, body_id: int, complete: bool) -> None:
        shapes = body_shapes(points) if complete else ()
        with self._lock:
            self._points = {k: np.asarray(v, dtype=np.float64) for k, v in points.items()}
            self._shapes = shapes
            self.body_id = body_id
            self.last_wall = time.monotonic()
            self.messages += 1

    def points(self, t_s: float = 0.0) -> dict[str, np.ndarray]:
        with self._lock:
            return dict(self._points)

    def shapes(self, t_s: float = 0.0) -> tuple[Capsule | Sphere, ...]:
        with self._lock:
            return self._shapes


class TopicScene:
    """The loop's scene source over the frames the node received (newest first, older ones dropped)."""

    def __init__(self, checker, *, input: str = "depth", person: TrackedPerson | None = None) -> None:
        self.input = input
        self.checker = checker
        self.pipeline = None
        self._lock = threading.Lock()
        self._frame: DepthFrame | CloudFrame | None = None
        self._info: tuple[np.ndarray, int, int] | None = None
        self.last_wall = -np.inf
        """time.monotonic() of the last frame that arrived."""
        self.frames_received = 0
        self._body = GroundTruthScene(checker.spec, person.shapes) if input == "body" and person else None
        self._empty = DistanceGrid(checker.spec, np.full(checker.spec.shape, 0.25, dtype=np.float32))

    def put_camera_info(self, K: np.ndarray, width: int, height: int) -> None:
        with self._lock:
            self._info = (np.asarray(K, dtype=float).reshape(3, 3), int(width), int(height))

    def put(self, frame: DepthFrame | CloudFrame) -> None:
        with self._lock:
            self._frame = frame
            self.last_wall = time.monotonic()
            self.frames_received += 1

    @property
    def ready(self) -> bool:
        """A frame can be perceived (and, for depth, its camera is known)."""
        if self._body is not None:
            return True
        with self._lock:
            return self._frame is not None and (self.input != "depth" or self._info is not None)

    def _build(self, frame: DepthFrame | CloudFrame) -> None:
        from hrieval.perception.pipeline import PerceptionPipeline

        pose = frame.world_T_sensor
        if pose is None:
            raise HrievalError("a frame arrived without a camera pose (no TF from the planning frame?)")
        if self.input == "depth":
            K, w, h = self._info
            camera = CameraModel.from_camera_info(K, w, h, pose)
        else:
            camera = CameraModel.azure_kinect(world_T_cam=pose)
        self.pipeline = PerceptionPipeline(self.checker, camera, input=self.input)

    def update(self, t_s: float, q_robot: np.ndarray) -> SceneUpdate:
        if self._body is not None:
            return self._body.update(t_s, q_robot)
        with self._lock:
            frame = self._frame
        if frame is None or (self.input == "depth" and self._info is None):
            return SceneUpdate(self._empty, float(t_s), 0.0)
        if self.pipeline is None:
            self._build(frame)
        st = self.pipeline.update(frame, q_robot)
        f = self.pipeline.field
        return SceneUpdate(
            grid=DistanceGrid(f.spec, f.values),
            frame_time_s=float(frame.stamp_s),
            process_time_s=float(st.total_s),
            stages_s=dict(st.stages),
            points=int(st.counts.get("points_in_crop", 0)),
            published=True,
        )


class TopicDriver:
    """The robot as /joint_states report it; commands are kept (the node publishes the trajectories).

    :meth:`divergence` compares the newest measured state with the sample that was commanded for the
    measurement's time (its header stamp; the arrival time when it has none), so the transport delay of
    the joint states does not count as divergence.
    """

    realtime = True

    def __init__(
        self,
        joint_names: tuple[str, ...],
        *,
        period_s: float = 0.008,
        lag_s: float = 0.0,
        keep_s: float = 1.0,
        clock=time.time,
    ) -> None:
        self.joint_names = tuple(joint_names)
        self.lag_s = float(lag_s)
        """A measurement also matches the samples commanded up to this long before it: the controller starts
        a move when the message has arrived (a 250-point trajectory takes a while to build and deliver)."""
        self.clock = clock
        """Unix time now (the joint states' stamps are ROS time: the same clock on one machine)."""
        self.dof = len(self.joint_names)
        self.period_s = float(period_s)
        """The loop commands the sample due one control period ahead."""
        self.keep_s = float(keep_s)
        self.loop_clock = None
        """The loop's clock (wall time), once the loop is built: maps a sample's loop time to unix time."""
        self._lock = threading.Lock()
        self._q: np.ndarray | None = None
        self._qd = np.zeros(self.dof)
        self._stamp = 0.0
        self.last_wall = -np.inf
        self._commanded: list[tuple[float, np.ndarray]] = []  # (unix time the sample is due, q)
        self._got = threading.Event()
        self.rejected = 0
        """Joint state messages without all of the robot's joints."""

    def put(self, names, position, velocity=(), *, stamp_s: float = 0.0) -> None:
        """A joint state (by joint name); ``stamp_s``: its header stamp, unix seconds (0: now)."""
        index = {str(n): i for i, n in enumerate(names)}
        try:
            idx = [index[n] for n in self.joint_names]
        except KeyError:
            self.rejected += 1
            return
        pos = np.asarray(position, dtype=np.float64)
        vel = np.asarray(velocity, dtype=np.float64)
        with self._lock:
            self._q = pos[idx]
            self._qd = vel[idx] if len(vel) == len(pos) else np.zeros(self.dof)
            self._stamp = float(stamp_s) if stamp_s > 0 else self.clock()
            self.last_wall = time.monotonic()
        self._got.set()

    def wait(self, timeout_s: float) -> bool:
        """Whether a joint state arrived within ``timeout_s``."""
        return self._got.wait(timeout_s)

    def state(self) -> JointState:
        with self._lock:
            if self._q is None:
                raise HrievalError("no /joint_states received yet")
            return JointState(self._q.copy(), self._qd.copy(), self.last_wall)

    def command(self, q: np.ndarray, qd: np.ndarray, time_s: float) -> None:
        """Keep sample q (the loop's sample of loop time ``time_s``; with :attr:`loop_clock` set, it is due at
        that time, else one period from now)."""
        now = self.clock()
        due = now + self.period_s if self.loop_clock is None else now - (self.loop_clock.now() - time_s)
        with self._lock:
            self._commanded.append((due, np.asarray(q, dtype=np.float64).copy()))
            while len(self._commanded) > 1 and self._commanded[0][0] < now - self.keep_s:
                self._commanded.pop(0)

    def stop(self, deceleration_rad_s2: float) -> None:
        with self._lock:
            self._commanded = []

    def divergence(self) -> float:
        """Largest |measured − commanded| joint difference, rad, against the best of the samples commanded for
        the measurement's time or up to ``lag_s`` before it (0 when nothing is commanded, or the measurement
        is older than every command or newer than the last one)."""
        with self._lock:
            if not self._commanded or self._q is None or self._stamp < self._commanded[0][0] - self.period_s:
                return 0.0
            due = np.array([t for t, _ in self._commanded])
            if self._stamp > due[-1] + self.period_s:
                return 0.0  # the loop has not commanded that far yet (it was busy): nothing to compare with
            near = int(np.argmin(np.abs(due - self._stamp)))
            window = [k for k in range(len(due)) if self._stamp - self.lag_s <= due[k] <= self._stamp]
            return float(min(np.max(np.abs(self._q - self._commanded[k][1])) for k in [near, *window]))

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class Watchdog:
    """The stop rules over the sources' arrival times."""

    rules: StopRules
    scene: TopicScene
    person: TrackedPerson
    driver: TopicDriver
    needs_frames: bool = True

    def check(self, now: float | None = None) -> str | None:
        """Why the robot must stop now, or None."""
        now = time.monotonic() if now is None else now
        r = self.rules
        age = now - self.driver.last_wall
        if age > r.max_joint_age_s:
            return f"no /joint_states for {_age(age)} (limit {r.max_joint_age_s * 1e3:.0f} ms)"
        if self.needs_frames:
            age = now - self.scene.last_wall
            if age > r.max_depth_age_s:
                return f"no depth frame for {_age(age)} (limit {r.max_depth_age_s * 1e3:.0f} ms)"
        age = now - self.person.last_wall
        if age > r.max_body_gap_s:
            return f"no tracked body for {_age(age)} (limit {r.max_body_gap_s * 1e3:.0f} ms)"
        d = self.driver.divergence()
        if d > r.max_divergence_rad:
            return (
                f"/joint_states diverge from the commanded trajectory by {d:.3f} rad (limit {r.max_divergence_rad:g})"
            )
        return None


def _age(age_s: float) -> str:
    return "ever" if not np.isfinite(age_s) else f"{age_s * 1e3:.0f} ms"
