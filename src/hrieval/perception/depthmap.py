"""DepthMap input: update the occupancy map straight from the depth image (no point cloud in between).

Hits: every pixel whose depth falls inside its ray's stretch through the crop box (an interval
``[tmin, tmax]`` per pixel, computed once per camera pose) is back-projected, ``p = eye + d * ray``, and its
cell flagged as a hit unless the self filter marks it.

Free space, as MoveIt's depth-image updater does it, by projecting the map into the image rather than
casting rays: every cell centre in the camera's view is projected once per camera pose to its pixel and
depth ``z_c``; in a frame the cell is a miss when that pixel saw a surface beyond it,
``z_c < depth(pixel) - margin``. The margin (default ``h sqrt(3)/2``, half a cell's diagonal) keeps the cell
that holds the surface from being cleared. A pixel without a return says nothing about the cells it sees,
so no-returns never clear and never occupy. Cost per frame: one pass over the pixels and one gather per
cell in view.
"""

from __future__ import annotations

import math

import numpy as np

from hrieval.perception import kernels
from hrieval.perception.camera import CameraModel
from hrieval.perception.frames import DepthFrame, depth_to_metres
from hrieval.perception.occupancy import OccupancyGrid
from hrieval.scene.field import GridSpec

#: Camera poses whose precomputed rays and cell projections are kept.
POSE_CACHE = 3


class DepthMapInput:
    """Hits and free space of a depth image against a fixed grid."""

    name = "depth"

    def __init__(
        self,
        camera: CameraModel,
        spec: GridSpec,
        crop_lo: np.ndarray,
        crop_hi: np.ndarray,
        *,
        free_margin_m: float | None = None,
    ) -> None:
        self.spec = spec
        self.crop_lo = np.asarray(crop_lo, dtype=np.float64)
        self.crop_hi = np.asarray(crop_hi, dtype=np.float64)
        self.free_margin_m = spec.resolution * math.sqrt(3) / 2 if free_margin_m is None else float(free_margin_m)
        self._origin = np.asarray(spec.origin, dtype=np.float64)
        self._shape = np.asarray(spec.shape, dtype=np.int64)
        self._depth = np.empty(camera.shape[0] * camera.shape[1], dtype=np.float32)
        self._pose_key: bytes | None = None
        self._poses: dict[bytes, tuple] = {}
        self.set_camera(camera)

    def set_camera(self, camera: CameraModel) -> None:
        """Precompute rays, crop intervals and cell projections for a camera pose (once per pose; the last
        ``POSE_CACHE`` poses are kept, so frames alternating between poses do not recompute)."""
        key = camera.world_T_cam.tobytes() + repr(camera.intrinsics).encode()
        if key == self._pose_key:
            return
        cached = self._poses.pop(key, None)
        if cached is None:
            rays = np.ascontiguousarray(camera.world_rays(), dtype=np.float32)
            tmin, tmax = camera.depth_interval(self.crop_lo, self.crop_hi)
            rows, cols, z = camera.project(self.spec.centers())
            ok = (rows >= 0) & (z >= camera.min_depth_m) & (z <= camera.max_depth_m)
            cells = np.flatnonzero(ok).astype(np.int32)
            pix = (rows[ok] * camera.intrinsics.width + cols[ok]).astype(np.int32)
            cached = (camera, rays, camera.eye, tmin, tmax, cells, pix, z[ok].astype(np.float32))
        self._poses[key] = cached
        while len(self._poses) > POSE_CACHE:
            self._poses.pop(next(iter(self._poses)))
        self.camera, self._rays, self._eye, self._tmin, self._tmax, self._cells, self._pix, self._zc = cached
        self._pose_key = key

    def convert(self, frame: DepthFrame) -> np.ndarray:
        """Validate the frame and return (H*W,) float32 depth in metres, no-returns 0."""
        frame.validate(self.camera.shape)
        return depth_to_metres(frame, self._depth)

    def hits(self, depth_m: np.ndarray, grid: OccupancyGrid) -> tuple[int, int]:
        """Flag hit cells; returns (points in the crop box, points removed by the self filter)."""
        inside, removed = kernels.depth_hits(
            depth_m,
            self._rays,
            self._eye,
            self._tmin,
            self._tmax,
            self._origin,
            float(self.spec.resolution),
            self._shape,
            self.crop_lo,
            self.crop_hi,
            grid.mask,
            grid.flags,
        )
        return int(inside), int(removed)

    def free(self, depth_m: np.ndarray, grid: OccupancyGrid) -> int:
        """Flag cells seen through as misses; returns how many."""
        return int(
            kernels.depth_free(self._cells, self._pix, self._zc, depth_m, np.float32(self.free_margin_m), grid.flags)
        )
