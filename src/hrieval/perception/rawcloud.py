"""The raw point-cloud input, the first row of the paper's update-rate comparison (§5.2: 0.4 Hz): the
sensor's cloud straight into the occupancy map, **no crop box and no voxel grid**.

- convert: PointCloud2 bytes (or an (N, 3) array) -> (N, 3) float32 (:func:`frames.cloud_to_xyz`);
- transform: every finite point that is not at the origin (a no-return) to the world frame;
- self filter: as the filtered input, on the cells of the points;
- insert: every point's cell that lies in the map is a hit (the table top and anything the crop box would
  remove included: no crop), and one ray per *point* (not per voxel) is traced from the sensor to it and
  clipped to the map; the cells it crosses are misses, its end cell only when the point is outside the map
  — OctoMap's ``insertPointCloud`` without ``discretize``, the cost the paper's filtered cloud avoids.

The map, the occupancy update and the distance field after it are the pipeline's, as for the other inputs.
"""

from __future__ import annotations

import numpy as np

from hrieval.perception import kernels
from hrieval.perception.frames import CloudFrame, cloud_to_xyz
from hrieval.perception.occupancy import OccupancyGrid
from hrieval.scene.field import GridSpec


class RawCloudInput:
    """Convert, transform and per-point insertion against a fixed grid (no crop, no voxel)."""

    name = "raw_pointcloud"

    def __init__(self, spec: GridSpec) -> None:
        self.spec = spec
        self._origin = np.asarray(spec.origin, dtype=np.float64)
        self._shape = np.asarray(spec.shape, dtype=np.int64)

    @staticmethod
    def convert(frame: CloudFrame) -> np.ndarray:
        return cloud_to_xyz(frame)

    def transform(self, xyz: np.ndarray, world_T_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(world points (N, 3) float64, their flat cells (N,) int64, -1 outside the map; in-map flags (N,))
        of the returns (finite, not at the origin) of ``xyz``."""
        p = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        ok = np.isfinite(p).all(axis=1) & (np.abs(p).sum(axis=1) > 0.0)
        p = p[ok]
        T = np.asarray(world_T_sensor, dtype=np.float64)
        world = p @ T[:3, :3].T + T[:3, 3]
        ijk = np.floor((world - self._origin) / float(self.spec.resolution) + 0.5).astype(np.int64)
        inside = ((ijk >= 0) & (ijk < self._shape)).all(axis=1)
        nx, ny, nz = (int(n) for n in self._shape)
        flat = np.where(inside, (ijk[:, 0] * ny + ijk[:, 1]) * nz + ijk[:, 2], -1)
        return np.ascontiguousarray(world), flat, inside

    def insert(
        self, grid: OccupancyGrid, eye: np.ndarray, world: np.ndarray, cells: np.ndarray, keep: np.ndarray
    ) -> int:
        """Flag the kept in-map points' cells as hits and trace one ray per point; returns the ray cell visits."""
        inside = cells >= 0
        hit_cells = cells[inside].astype(np.int32)
        kernels.mark_hits(hit_cells, keep[inside], grid.flags)
        excl = np.ascontiguousarray(inside)  # a point in the map: its own cell is a hit, not a miss
        eye = np.asarray(eye, dtype=np.float64)
        return int(
            kernels.trace_free(
                eye, world, excl, len(world), self._origin, float(self.spec.resolution), self._shape, grid.flags
            )  # fmt: skip
        )
