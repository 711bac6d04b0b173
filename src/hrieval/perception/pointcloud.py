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

A sensor that stays put (a fixed camera: the same ``world_T_sensor`` on two frames in a row) gets a
:class:`RayCache`: a table from ray direction (bins in the sensor's tangent plane, half a cell wide at the
map's far corner) to the cell where that ray leaves the map, and the cells of the ray from the sensor to
each such exit cell, traced once. The crop then finds a point's ray end with one division and a lookup,
and insert marks the cells those rays cross — cell by cell through inverse lists, so a cell crossed by
many rays is written once — instead of stepping a DDA per ray. The traced ray of a bin is its central
ray, within half a cell of the point's own ray where it leaves the map — the same approximation as
tracing to the exit cell's centre, which the uncached path does too.
"""

from __future__ import annotations

import numpy as np

from hrieval.perception import kernels
from hrieval.perception.frames import CloudFrame, cloud_to_xyz
from hrieval.perception.occupancy import OccupancyGrid
from hrieval.scene.field import GridSpec


class RayCache:
    """Per-pose tables of the clear-only rays of a fixed sensor (see the module docstring)."""

    MAX_BINS = 4_000_000

    def __init__(self, spec: GridSpec, world_T_sensor: np.ndarray, crop_lo: np.ndarray, crop_hi: np.ndarray):
        self.pose = np.array(world_T_sensor, dtype=np.float64)
        R, eye = self.pose[:3, :3], self.pose[:3, 3]
        h = spec.resolution
        corners = np.array([[x, y, z] for x in (crop_lo[0], crop_hi[0]) for y in (crop_lo[1], crop_hi[1])
                            for z in (crop_lo[2], crop_hi[2])])  # fmt: skip
        local = (corners - eye) @ R
        if np.any(local[:, 2] <= 0.05):
            raise ValueError("the map is not wholly in front of the sensor")
        u, v = local[:, 0] / local[:, 2], local[:, 1] / local[:, 2]
        b = 0.5 * h / float(np.linalg.norm(corners - eye, axis=1).max())
        while (np.ptp(u) / b + 2) * (np.ptp(v) / b + 2) > self.MAX_BINS:
            b *= 1.5
        self.u0, self.v0, self.inv_bin = float(u.min() - b), float(v.min() - b), 1.0 / b
        nu = int(np.ceil(np.ptp(u) / b)) + 2
        nv = int(np.ceil(np.ptp(v) / b)) + 2
        uc = self.u0 + (np.arange(nu) + 0.5) * b
        vc = self.v0 + (np.arange(nv) + 0.5) * b
        d = np.stack(np.broadcast_arrays(uc[None, :], vc[:, None], 1.0), axis=-1).reshape(-1, 3) @ R.T
        lo, hi = np.asarray(spec.origin) - h / 2, np.asarray(spec.upper) + h / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - eye) / d, (hi - eye) / d
        t_in = np.nanmax(np.minimum(t1, t2), axis=1)
        t_out = np.nanmin(np.maximum(t1, t2), axis=1)
        ok = t_out > np.maximum(t_in, 0.0)
        exit_pt = eye + (t_out - 1e-6)[:, None] * d
        ijk = np.clip(np.floor((exit_pt - np.asarray(spec.origin)) / h + 0.5).astype(np.int64), 0,
                      np.asarray(spec.shape) - 1)  # fmt: skip
        nx, ny, nz = spec.shape
        flat = (ijk[:, 0] * ny + ijk[:, 1]) * nz + ijk[:, 2]
        self.cell = np.where(ok, flat, -1).astype(np.int32).reshape(nv, nu)
        self.cexit = np.where(ok, t_out, np.inf).astype(np.float32).reshape(nv, nu)
        cells = np.unique(flat[ok]).astype(np.int64)
        origin = np.asarray(spec.origin, dtype=np.float64)
        shape = np.asarray(spec.shape, dtype=np.int64)
        self.offsets = np.zeros(len(cells) + 1, dtype=np.int64)
        total = kernels.trace_lists(eye, cells, origin, h, shape, self.offsets, np.zeros(0, np.int64))
        self.data = np.empty(int(total), dtype=np.int32)
        kernels.trace_lists(eye, cells, origin, h, shape, self.offsets, self.data)
        self.list_of = np.full(nx * ny * nz, -1, dtype=np.int32)
        self.list_of[cells] = np.arange(len(cells), dtype=np.int32)
        # Inverse lists (the rays crossing each cell), so a frame marks every cell once.
        ray_of = np.repeat(np.arange(len(cells), dtype=np.int32), np.diff(self.offsets))
        order = np.argsort(self.data, kind="stable")
        self.inv_rays = ray_of[order]
        self.inv_offsets = np.zeros(nx * ny * nz + 1, dtype=np.int64)
        np.cumsum(np.bincount(self.data, minlength=nx * ny * nz), out=self.inv_offsets[1:])
        self.active = np.zeros(len(cells), dtype=np.uint8)
        del self.data

    def matches(self, world_T_sensor: np.ndarray) -> bool:
        return np.array_equal(self.pose, world_T_sensor)


class PointCloudInput:
    """The four stages of the point-cloud input against a fixed grid."""

    name = "pointcloud"

    def __init__(self, spec: GridSpec, crop_lo: np.ndarray, crop_hi: np.ndarray, *, ray_cache: bool = True) -> None:
        self.spec = spec
        self.crop_lo = np.asarray(crop_lo, dtype=np.float64)
        self.crop_hi = np.asarray(crop_hi, dtype=np.float64)
        self._origin = np.asarray(spec.origin, dtype=np.float64)
        self._shape = np.asarray(spec.shape, dtype=np.int64)
        self._scratch = np.full(int(np.prod(spec.shape)), -1, dtype=np.int32)
        self._alloc(0)
        self.ray_cache = ray_cache
        self.cache: RayCache | None = None
        self._last_pose: np.ndarray | None = None

    def _alloc(self, n: int) -> None:
        self._inside = np.empty((n, 3), dtype=np.float32)
        self._cells = np.empty(n, dtype=np.int32)
        self._centroids = np.empty((n, 3), dtype=np.float64)
        self._ends = np.empty((n, 3), dtype=np.float64)
        self._excl = np.empty(n, dtype=np.bool_)
        self._end_cells = np.empty(n, dtype=np.int64)

    @staticmethod
    def convert(frame: CloudFrame) -> np.ndarray:
        return cloud_to_xyz(frame)

    def _use_cache(self, world_T_sensor: np.ndarray) -> bool:
        if not self.ray_cache:
            return False
        if self.cache is not None and self.cache.matches(world_T_sensor):
            return True
        if self._last_pose is not None and np.array_equal(self._last_pose, world_T_sensor):
            try:
                self.cache = RayCache(self.spec, world_T_sensor, self.crop_lo, self.crop_hi)
                return True
            except ValueError:
                return False
        self._last_pose = np.array(world_T_sensor, dtype=np.float64)
        return False

    def crop(self, xyz: np.ndarray, world_T_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """(inside world points, clear-ray ends, end-excluded flags, points outside the crop). Ray ends are
        (K, 3) points, or (K,) cell indices when the sensor's ray cache is used."""
        n = xyz.shape[0]
        if self._inside.shape[0] < n:
            self._alloc(n)
        R = np.ascontiguousarray(world_T_sensor[:3, :3], dtype=np.float64)
        t = np.ascontiguousarray(world_T_sensor[:3, 3], dtype=np.float64)
        if self._use_cache(world_T_sensor):
            c = self.cache
            n_in, k, n_out = kernels.cloud_crop_cached(
                xyz, R, t, self.crop_lo, self.crop_hi, self._inside, c.cell, c.cexit, c.u0, c.v0, c.inv_bin,
                self._scratch, self._end_cells,
            )  # fmt: skip
            return self._inside[:n_in], self._end_cells[:k], self._excl[:0], int(n_out)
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
        """Flag hits (cells[keep]) and trace all rays; returns the cell visits of the rays (with the ray cache:
        the cells its rays marked)."""
        kernels.mark_hits(cells, keep, grid.flags)
        eye = np.asarray(eye, dtype=np.float64)
        h = float(self.spec.resolution)
        hit_excl = np.ones(len(centroids), dtype=np.bool_)
        v1 = kernels.trace_free(eye, centroids, hit_excl, len(centroids), self._origin, h, self._shape, grid.flags)
        if ends.ndim == 1:  # cell indices from the ray cache
            c = self.cache
            v2 = kernels.mark_rays(ends, len(ends), c.list_of, c.active, c.inv_offsets, c.inv_rays, grid.flags)
        else:
            v2 = kernels.trace_free(eye, ends, excl, len(ends), self._origin, h, self._shape, grid.flags)
        return int(v1 + v2)
