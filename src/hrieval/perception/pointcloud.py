"""PointCloud input, the paper's PCL chain: type conversion -> crop box -> voxel grid -> insertion with
free-space clearing along the rays.

- convert: PointCloud2 bytes (or an (N, 3) array) -> (N, 3) float32 x, y, z (:func:`frames.cloud_to_xyz`);
- crop: points to the world frame (``world_T_sensor``) and split at the crop box; non-finite points and
  points at the origin are no-returns and vanish here. The points outside the crop box still show that
  the space in front of them is empty: in the same pass they are reduced to one ray end per cell (where
  their ray leaves the map, or their own cell if they lie in the map);
- voxel: PCL's VoxelGrid, one centroid per occupied cell of the map's grid;
- insert: hit cells (those the self filter keeps) are flagged, then a 3-D DDA walks every ray from the
  sensor to each centroid and each ray end and flags the cells it crosses as misses — OctoMap's
  ``insertPointCloud`` with ``discretize=true``, with rays clipped to the map.

The self filter runs between voxel and insert, on the centroids' cells.
"""

from __future__ import annotations

import numpy as np

from hrieval.perception import kernels
from hrieval.perception.frames import CloudFrame, cloud_to_xyz
from hrieval.perception.occupancy import OccupancyGrid
from hrieval.scene.field import GridSpec


class PointCloudInput:
    """The four stages of the point-cloud input against a fixed grid."""

    name = "pointcloud"

    def __init__(self, spec: GridSpec, crop_lo: np.ndarray, crop_hi: np.ndarray) -> None:
        self.spec = spec
        self.crop_lo = np.asarray(crop_lo, dtype=np.float64)
        self.crop_hi = np.asarray(crop_hi, dtype=np.float64)
        self._origin = np.asarray(spec.origin, dtype=np.float64)
        self._shape = np.asarray(spec.shape, dtype=np.int64)
        self._scratch = np.full(int(np.prod(spec.shape)), -1, dtype=np.int32)
        self._alloc(0)

    def _alloc(self, n: int) -> None:
        self._inside = np.empty((n, 3), dtype=np.float32)
        self._cells = np.empty(n, dtype=np.int32)
        self._centroids = np.empty((n, 3), dtype=np.float64)
        self._ends = np.empty((n, 3), dtype=np.float64)
        self._excl = np.empty(n, dtype=np.bool_)

    @staticmethod
    def convert(frame: CloudFrame) -> np.ndarray:
        return cloud_to_xyz(frame)

    def crop(self, xyz: np.ndarray, world_T_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """(inside world points, clear-ray ends (K, 3), end-excluded flags (K,), points outside the crop)."""
        n = xyz.shape[0]
        if self._inside.shape[0] < n:
            self._alloc(n)
        R = np.ascontiguousarray(world_T_sensor[:3, :3], dtype=np.float64)
        t = np.ascontiguousarray(world_T_sensor[:3, 3], dtype=np.float64)
        n_in, k, n_out = kernels.cloud_crop(
            xyz, R, t, self.crop_lo, self.crop_hi, self._origin, float(self.spec.resolution), self._shape,
            self._scratch, self._inside, self._ends, self._excl,
        )  # fmt: skip
        return self._inside[:n_in], self._ends[:k], self._excl[:k], int(n_out)

    def voxel(self, inside: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(hit cells (M,), centroids (M, 3)) of the points inside the crop box."""
        m = kernels.voxel_centroids(
            inside, inside.shape[0], self._origin, float(self.spec.resolution), self._shape, self._scratch,
            self._cells, self._centroids,
        )  # fmt: skip
        return self._cells[:m], self._centroids[:m]

    def insert(
        self,
        grid: OccupancyGrid,
        eye: np.ndarray,
        cells: np.ndarray,
        keep: np.ndarray,
        centroids: np.ndarray,
        ends: np.ndarray,
        excl: np.ndarray,
    ) -> int:
        """Flag hits (cells[keep]) and trace all rays; returns the number of cell visits of the rays."""
        kernels.mark_hits(cells, keep, grid.flags)
        eye = np.asarray(eye, dtype=np.float64)
        h = float(self.spec.resolution)
        hit_excl = np.ones(len(centroids), dtype=np.bool_)
        v1 = kernels.trace_free(eye, centroids, hit_excl, len(centroids), self._origin, h, self._shape, grid.flags)
        v2 = kernels.trace_free(eye, ends, excl, len(ends), self._origin, h, self._shape, grid.flags)
        return int(v1 + v2)
