"""A synthetic Azure Kinect: rendered depth, the sensor's noise and no-returns, and its two outputs — the
depth image (``sensor_msgs/Image`` 16UC1 mm, as the Azure Kinect ROS driver publishes it, or 32FC1 m) and the
organised point cloud (``PointCloud2``, x y z float32 in the optical frame, NaN for no-returns).

Deterministic: frame k of a seed is the same every time; ``drop_rate`` drops whole frames (returned as
None) with a seeded draw, as a USB hiccup would.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from hrieval.errors import PerceptionError, unknown_name
from hrieval.perception.camera import CameraModel
from hrieval.perception.frames import DEPTH_ENCODINGS, CloudFrame, DepthFrame, cloud_from_depth
from hrieval.perception.noise import NoiseModel, clean
from hrieval.perception.render import SceneRenderer
from hrieval.scene.shapes import Shape


class SyntheticKinect:
    """Frames of a :class:`SceneRenderer` as the real sensor would deliver them."""

    def __init__(
        self,
        renderer: SceneRenderer,
        *,
        noise: NoiseModel | None = NoiseModel(),
        encoding: Literal["16UC1", "32FC1"] = "16UC1",
        drop_rate: float = 0.0,
        seed: int = 0,
    ) -> None:
        if encoding not in DEPTH_ENCODINGS:
            raise PerceptionError(unknown_name("depth encoding", encoding, DEPTH_ENCODINGS))
        self.renderer = renderer
        self.camera: CameraModel = renderer.camera
        self.noise = noise
        self.encoding = encoding
        self.drop_rate = float(drop_rate)
        self.seed = int(seed)
        self._rays_cam = self.camera.intrinsics.pixel_rays().astype(np.float32)

    def depth_m(self, k: int, q: np.ndarray | None, shapes: tuple[Shape, ...]) -> np.ndarray:
        """(H, W) float32 measured depth of frame k, metres, 0 for no-returns."""
        z = self.renderer.render(q, shapes)
        cam = self.camera
        if self.noise is None:
            return clean(z, min_m=cam.min_depth_m, max_m=cam.max_depth_m)
        return self.noise.apply(z, k, min_m=cam.min_depth_m, max_m=cam.max_depth_m)

    def dropped(self, k: int) -> bool:
        if self.drop_rate <= 0:
            return False
        return bool(np.random.default_rng((self.seed, int(k), 7)).random() < self.drop_rate)

    def encode(self, depth_m: np.ndarray, stamp_s: float) -> DepthFrame:
        if self.encoding == "16UC1":
            img = np.rint(np.clip(depth_m, 0, 65.535) * 1000.0).astype(np.uint16)
        else:
            img = np.where(depth_m > 0, depth_m, np.float32(np.nan)).astype(np.float32)
        return DepthFrame(img, self.encoding, stamp_s, self.camera.world_T_cam)

    def depth_frame(self, k: int, q: np.ndarray | None, shapes: tuple[Shape, ...]) -> DepthFrame | None:
        """Frame k (stamp k / fps) of the scene, or None if the sensor drops it."""
        if self.dropped(k):
            return None
        return self.encode(self.depth_m(k, q, shapes), k / self.camera.fps)

    def cloud_frame(self, frame: DepthFrame) -> CloudFrame:
        """The organised point cloud of a depth frame (what the driver's ``points2`` topic carries)."""
        return cloud_of_depth(frame, self.camera, rays_cam=self._rays_cam)


def cloud_of_depth(frame: DepthFrame, camera: CameraModel, *, rays_cam: np.ndarray | None = None) -> CloudFrame:
    """The organised PointCloud2-style cloud (x y z float32, point step 16, NaN for no-returns) of a depth
    frame seen by ``camera``."""
    frame.validate(camera.shape)
    _, scale = DEPTH_ENCODINGS[frame.encoding]
    d = frame.image.reshape(-1).astype(np.float32) * np.float32(scale)
    d[~np.isfinite(d) | (d < 0)] = 0.0
    rays = camera.intrinsics.pixel_rays().astype(np.float32) if rays_cam is None else rays_cam
    H, W = camera.shape
    return CloudFrame(
        cloud_from_depth(d, rays),
        height=H,
        width=W,
        point_step=16,
        stamp_s=frame.stamp_s,
        world_T_sensor=frame.world_T_sensor,
    )
