"""What the loop reads on a real cell, fed by the node's subscriber callbacks (no rospy here).

- :class:`TopicScene` and :class:`TrackedPerson` (:mod:`hrieval.live.topic_sources`, shared with the bag
  replay): the loop's scene source over the newest depth image (or cloud) that arrived, and the newest
  tracked skeleton (world frame).
- :class:`FrameScene`: the node's scene source, a :class:`TopicScene` that takes every frame that arrived
  into the map once, at most (the newest; older ones that were never taken are dropped and counted).
- :class:`TopicDriver`: the loop's :class:`~hrieval.live.driver.Driver` over /joint_states; it keeps the
  commanded sample so the node can tell when the robot does not follow.
- :class:`Watchdog`: the stop rules (:class:`~hrieval.ros.config.StopRules`) over the arrival times.

Callbacks run on rospy's threads, the loop on the node's worker: every shared value is behind a lock.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from hrieval.errors import HrievalError
from hrieval.live.driver import JointState
from hrieval.live.scene import SceneUpdate
from hrieval.live.topic_sources import TopicScene, TrackedPerson
from hrieval.ros.config import StopRules


class FrameScene:
    """The node's scene source: the newest frame that arrived, taken into the map once (a :class:`TopicScene`).

    The node's worker perceives a frame as soon as it arrives; the loop also asks for scene updates on its own
    timer (every frame period of a goal's move, and before a goal's plan). An update with no new frame since
    the last one returns the map as it is (the field the checker already has; ``process_time_s`` 0) instead
    of integrating the same frame again: that would cost a whole perception pass and count the frame's
    hits twice in the occupancy map's log-odds. Frames that arrive faster than they are taken are dropped
    (only the newest is kept, :attr:`dropped`). With ``input="body"`` every update is the tracked body's.

    ``q_at(stamp_s)``: the robot's joint state when a frame was taken (:meth:`TopicDriver.q_at`), for the self
    filter: the frame shows the robot there, not where the newest joint state has it (a moving arm would
    leave occupied cells behind it). Without it (or None from it), the joint state the loop passes.
    """

    def __init__(
        self,
        checker,
        *,
        input: str = "depth",
        person: TrackedPerson | None = None,
        q_at: Callable[[float], np.ndarray | None] | None = None,
    ) -> None:
        self.inner = TopicScene(checker, input=input, person=person)
        self.q_at = q_at
        self.input = input
        self._lock = threading.Lock()
        self._frame = None
        self._info = False
        self._received = 0
        self._taken = 0
        self._last: SceneUpdate | None = None
        self.last_wall = -np.inf
        """time.monotonic() of the last frame that arrived (the depth-age stop rule)."""
        self.integrated = 0
        """Frames taken into the map."""
        self.integrate_s = 0.0
        """Their total perception time (wall), seconds."""
        self.on_hits: Callable[[np.ndarray], None] | None = None
        """Called with the (M, 3) world centres of the cells a frame hit (after the self filter), while it is
        being taken into the map: before the map's distance field is updated (the stop's fast path)."""

    @property
    def checker(self):
        return self.inner.checker

    @property
    def pipeline(self):
        """The perception pipeline (None before the first frame)."""
        return self.inner.pipeline

    @property
    def frames_received(self) -> int:
        with self._lock:
            return self._received

    @property
    def dropped(self) -> int:
        """Frames that arrived and were never taken into the map (a newer one had arrived)."""
        with self._lock:
            return self._received - self.integrated - (self._received > self._taken)

    @property
    def fresh(self) -> bool:
        """A frame arrived that is not in the map yet (and, for depth, the camera is known)."""
        with self._lock:
            return self._received > self._taken and (self.input != "depth" or self._info)

    @property
    def ready(self) -> bool:
        if self.input == "body":
            return True
        with self._lock:
            return self._frame is not None and (self.input != "depth" or self._info)

    def _observed(self, grid) -> None:
        if self.on_hits is None:
            return
        cells = np.flatnonzero(grid.flags == 2)
        spec = grid.spec
        ijk = np.column_stack(np.unravel_index(cells, spec.shape))
        self.on_hits(np.asarray(spec.origin, dtype=np.float64) + ijk * float(spec.resolution))

    def put_camera_info(self, K: np.ndarray, width: int, height: int) -> None:
        self.inner.put_camera_info(K, width, height)
        with self._lock:
            self._info = True

    def put(self, frame) -> None:
        with self._lock:
            self._frame = frame
            self._received += 1
            self.last_wall = time.monotonic()

    def update(self, t_s: float, q_robot: np.ndarray) -> SceneUpdate:
        if self.input == "body":
            return self.inner.update(t_s, q_robot)
        with self._lock:
            frame, n = self._frame, self._received
        if self._last is not None and (n == self._taken or frame is None):
            return replace(self._last, process_time_s=0.0, stages_s={})
        if frame is not None:
            self.inner.put(frame)
            q_frame = self.q_at(float(frame.stamp_s)) if self.q_at is not None else None
            q_robot = q_robot if q_frame is None else q_frame
        upd = self.inner.update(t_s, q_robot)
        if upd.published:  # a frame went into the map (else: no camera info yet, nothing perceived)
            self._taken = n
            self._last = upd
            self.integrated += 1
            self.integrate_s += upd.process_time_s
            pipeline = self.inner.pipeline
            assert pipeline is not None  # built by the first published frame
            if pipeline.observed is None:
                pipeline.observed = self._observed
        return upd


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
        self._history: deque[tuple[float, np.ndarray]] = deque(maxlen=4096)  # (stamp, q): 8 s at 500 Hz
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
            if not self._history or self._stamp > self._history[-1][0]:
                self._history.append((self._stamp, self._q))
        self._got.set()

    def wait(self, timeout_s: float) -> bool:
        """Whether a joint state arrived within ``timeout_s``."""
        return self._got.wait(timeout_s)

    def state(self) -> JointState:
        with self._lock:
            if self._q is None:
                raise HrievalError("no /joint_states received yet")
            return JointState(self._q.copy(), self._qd.copy(), self.last_wall)

    def q_at(self, stamp_s: float) -> np.ndarray | None:
        """(dof,) the joint state at unix time ``stamp_s`` (a frame's stamp), interpolated between the joint
        states kept (the last 4096); the oldest or newest one outside them; None before the first."""
        with self._lock:
            hist = list(self._history)
        if not hist:
            return None
        t = np.array([h[0] for h in hist])
        k = int(np.searchsorted(t, stamp_s))
        if k <= 0:
            return hist[0][1].copy()
        if k >= len(hist):
            return hist[-1][1].copy()
        (t0, q0), (t1, q1) = hist[k - 1], hist[k]
        w = (stamp_s - t0) / (t1 - t0)
        return q0 + w * (q1 - q0)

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
    scene: TopicScene | FrameScene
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


__all__ = ["FrameScene", "TopicDriver", "TopicScene", "TrackedPerson", "Watchdog"]
