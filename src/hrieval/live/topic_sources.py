"""The newest frame and tracked person that arrived on topics (a ROS node's callbacks, a bag being replayed) as
the loop's scene source and person points; shared by :mod:`hrieval.ros` and :mod:`hrieval.live.replay`.

Callbacks may run on other threads than the loop: every shared value is behind a lock.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, cast

import numpy as np

from hrieval.errors import HrievalError
from hrieval.live.scene import GroundTruthScene, SceneUpdate
from hrieval.perception.camera import CameraModel
from hrieval.perception.frames import CloudFrame, DepthFrame
from hrieval.scene.field import DistanceGrid
from hrieval.scene.person import body_shapes
from hrieval.scene.shapes import Capsule, Sphere

if TYPE_CHECKING:
    from hrieval.perception.pipeline import InputKind, PerceptionPipeline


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
        self.pipeline: PerceptionPipeline | None = None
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
            assert self._info is not None  # update builds a depth pipeline only once the camera is known
            K, w, h = self._info
            camera = CameraModel.from_camera_info(K, w, h, pose)
        else:
            camera = CameraModel.azure_kinect(world_T_cam=pose)
        self.pipeline = PerceptionPipeline(self.checker, camera, input=cast("InputKind", self.input))  # it checks

    def update(self, t_s: float, q_robot: np.ndarray) -> SceneUpdate:
        if self._body is not None:
            return self._body.update(t_s, q_robot)
        with self._lock:
            frame = self._frame
        if frame is None or (self.input == "depth" and self._info is None):
            return SceneUpdate(self._empty, float(t_s), 0.0)
        if self.pipeline is None:
            self._build(frame)
        assert self.pipeline is not None  # _build made it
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
