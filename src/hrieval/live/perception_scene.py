"""The perception pipeline as the live loop's scene source: synthetic Azure Kinect frames of the simulated
scene, through the DepthMap or PointCloud input of :mod:`hrieval.perception`.

Frame k is rendered at its capture time from the person's shapes and the robot at the joint state it had
then (the sensor sees the arm; the pipeline's self filter removes it), with the sensor's noise model; the
pipeline updates its occupancy map (free-space clearing included) and distance field and publishes the field
to the checker. Imported only when a perception input is chosen.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, cast

import numpy as np

from hrieval.collision.checker import CollisionChecker
from hrieval.live.scene import SceneUpdate
from hrieval.scene.field import DistanceGrid

if TYPE_CHECKING:
    from hrieval.perception.frames import CloudFrame, DepthFrame
    from hrieval.perception.pipeline import InputKind


class PerceptionScene:
    """``update(t, q)``: render the frame of scene time t, run the pipeline, publish to the checker."""

    def __init__(
        self,
        checker: CollisionChecker,
        shapes_at: Callable[[float], tuple],
        *,
        input: str = "depth",
        static_shapes: tuple = (),
        noise: bool = True,
        seed: int = 0,
        mode: str = "NFOV_UNBINNED",
    ) -> None:
        from hrieval.perception.camera import CameraModel
        from hrieval.perception.noise import NoiseModel
        from hrieval.perception.pipeline import PerceptionPipeline
        from hrieval.perception.render import SceneRenderer
        from hrieval.perception.sensor import SyntheticKinect

        self.input = input
        self.checker = checker
        self.shapes_at = shapes_at
        camera = CameraModel.azure_kinect(mode)
        renderer = SceneRenderer(
            camera, model=checker.model, attached=checker.spheres.attached, static_shapes=static_shapes
        )
        self.sensor = SyntheticKinect(renderer, noise=NoiseModel() if noise else None, seed=seed)
        self.pipeline = PerceptionPipeline(checker, camera, input=cast("InputKind", input))  # it checks the name
        self.fps = float(camera.fps)
        self.render_s = 0.0
        self.last_depth: DepthFrame | None = None
        """The depth frame of the latest update (None before the first), for :meth:`write_figure`."""

    def write_figure(self, path, *, title: str = ""):
        """Fig. 11 of the latest frame (:func:`hrieval.perception.fig11.write_frame_figure`) and the map after
        it, titled ``title`` and the frame's stamp; None before the first frame."""
        from hrieval.perception.fig11 import write_frame_figure

        if self.last_depth is None:
            return None
        title = f"{title or 'live run'} ({self.input}, frame at {self.last_depth.stamp_s:.2f} s; Fig. 11)"
        return write_frame_figure(self.pipeline.camera, self.last_depth, self.pipeline.occupancy, path, title=title)

    def update(self, t_s: float, q_robot: np.ndarray) -> SceneUpdate:
        k = int(round(t_s * self.fps))
        w0 = time.perf_counter()
        depth = self.sensor.depth_frame(k, q_robot, self.shapes_at(t_s))
        frame: DepthFrame | CloudFrame | None = depth
        if depth is not None:
            self.last_depth = depth
        if depth is not None and self.input in ("pointcloud", "raw_pointcloud"):
            frame = self.sensor.cloud_frame(depth)
        w1 = time.perf_counter()
        self.render_s = w1 - w0  # the sensor's work, not the perception's
        st = self.pipeline.update(frame, q_robot)
        field = self.pipeline.field
        return SceneUpdate(
            grid=DistanceGrid(field.spec, field.values),
            frame_time_s=float(t_s),
            process_time_s=float(st.total_s),
            stages_s=dict(st.stages),
            points=int(st.counts.get("points_in_crop", 0)),
            published=True,
        )
