"""Distance field of the occupancy map, and its hand-over to the collision checker.

After every frame the occupied cells are turned into a signed distance field on the map's grid: an exact
Euclidean distance transform between cell centres (three separable passes of Felzenszwalb & Huttenlocher's
lower-envelope algorithm, ``kernels.signed_distance``), then

    d(c) = h * EDT(c) - h/2   in free cells,        d(c) = -h/2   in occupied cells,

the distance to the nearest occupied cell's face when the two cells are aligned on an axis (the obstacle's
surface is somewhere inside its occupied cells, so the field is right to about half a cell). Nothing
occupied: ``far_m`` everywhere. The transform is skipped when no cell changed state in the frame.

Hand-over (:class:`CheckerLink`): the checker reads a :class:`~hrieval.scene.field.DistanceGrid` on its own
``spec`` and takes the cell-wise minimum with its static field (``checker.set_dynamic_field``).

- Aligned (map resolution = checker resolution, the map a sub-grid of the checker's): the field is copied
  into its box of a checker-sized buffer that is ``far_m`` elsewhere; the values at shared cell centres are
  identical. Below the map (it starts above the table top, where nothing is inserted) down to
  ``down_to_z``, a cell ``dz`` under the map's bottom cell ``b`` takes ``max(d(b) - dz, dz - h/2)``: both
  are lower bounds of its distance to the map's occupied cells, which all lie above.
- Otherwise: each checker cell within the map's box takes the value of its nearest map cell minus their
  distance, ``d(c) >= d(n(c)) - |c - n(c)|`` (distance functions are 1-Lipschitz), so the resampled field
  never overstates a clearance the map's field supports; cells outside the map's box are ``far_m``.
"""

from __future__ import annotations

import math

import numpy as np

from hrieval.collision.checker import CollisionChecker
from hrieval.perception import kernels
from hrieval.scene.field import DistanceGrid, GridSpec

FAR_M = 10.0
"""Distance reported where the map has no obstacle (no perceived obstacle within the map), metres."""


class DistanceField:
    """The signed distance of the map's occupied cells, recomputed when the occupied set changes."""

    def __init__(self, spec: GridSpec, *, far_m: float = FAR_M) -> None:
        self.spec = spec
        self.far_m = float(far_m)
        self.values = np.full(spec.shape, self.far_m, dtype=np.float32)
        self.occupied_count = 0

    def update(self, occupied_flat: np.ndarray) -> int:
        """Recompute from the flat uint8 occupied mask; returns the number of occupied cells."""
        occ = occupied_flat.reshape(self.spec.shape)
        self.occupied_count = int(
            kernels.signed_distance(occ, float(self.spec.resolution), np.float32(self.far_m), self.values)
        )
        return self.occupied_count

    def grid(self) -> DistanceGrid:
        """A copy of the field as a DistanceGrid on the map's grid."""
        return DistanceGrid(self.spec, self.values.copy())


def is_subgrid(spec: GridSpec, parent: GridSpec) -> tuple[int, int, int] | None:
    """Offset (i, j, k) of ``spec`` in ``parent`` if its cell centres are ``parent``'s, else None."""
    if not math.isclose(spec.resolution, parent.resolution, rel_tol=0, abs_tol=1e-12):
        return None
    off = (np.asarray(spec.origin) - np.asarray(parent.origin)) / parent.resolution
    idx = np.rint(off)
    if np.abs(off - idx).max() > 1e-6 or np.any(idx < 0) or np.any(idx + spec.shape > np.asarray(parent.shape)):
        return None
    i, j, k = (int(v) for v in idx)
    return i, j, k


class CheckerLink:
    """Hands the map's distance field to a collision checker in the checker's grid."""

    def __init__(
        self, checker: CollisionChecker, spec: GridSpec, *, far_m: float = FAR_M, down_to_z: float | None = None
    ) -> None:
        self.checker = checker
        self.spec = spec
        self.far_m = float(far_m)
        cs = checker.spec
        self._buffer = np.full(cs.shape, self.far_m, dtype=np.float32)
        self.offset = is_subgrid(spec, cs)
        bottom = spec.origin[2] if down_to_z is None else min(float(down_to_z), spec.origin[2])
        self._down_to_z = bottom
        if self.offset is None:
            self._prepare_resample()
        else:
            k = self.offset[2]
            k_lo = max(0, int(np.floor((bottom - cs.origin[2]) / cs.resolution)))
            self._k_lo = min(k_lo, k)
            h = cs.resolution
            self._dz = ((k - np.arange(self._k_lo, k)) * h).astype(np.float32)[None, None, :]
            self._dz_floor = self._dz - np.float32(h / 2)

    @property
    def aligned(self) -> bool:
        return self.offset is not None

    def _prepare_resample(self) -> None:
        cs, ms = self.checker.spec, self.spec
        o, h = np.asarray(cs.origin), cs.resolution
        lo = np.asarray(ms.origin) - ms.resolution
        lo[2] = min(lo[2], self._down_to_z)
        hi = np.asarray(ms.upper) + ms.resolution
        i0 = np.clip(np.ceil((lo - o) / h).astype(int), 0, np.asarray(cs.shape) - 1)
        i1 = np.clip(np.floor((hi - o) / h).astype(int), 0, np.asarray(cs.shape) - 1)
        self._box = tuple(slice(int(a), int(b) + 1) for a, b in zip(i0, i1, strict=True))
        axes = [o[a] + np.arange(i0[a], i1[a] + 1) * h for a in range(3)]
        idx, off2 = [], 0.0
        for a in range(3):
            k = np.clip(np.rint((axes[a] - ms.origin[a]) / ms.resolution).astype(np.int64), 0, ms.shape[a] - 1)
            err = axes[a] - (ms.origin[a] + k * ms.resolution)
            idx.append(k)
            off2 = np.add.outer(off2, err * err) if a else err * err
        nx, ny, nz = ms.shape
        flat = (idx[0][:, None, None] * ny + idx[1][None, :, None]) * nz + idx[2][None, None, :]
        self._gather = flat.astype(np.int32)
        self._lipschitz = np.sqrt(off2).astype(np.float32)

    def publish(self, field: DistanceField) -> None:
        """Merge the field into the checker (``checker.set_dynamic_field``)."""
        if self.offset is not None:
            i, j, k = self.offset
            nx, ny, nz = self.spec.shape
            self._buffer[i : i + nx, j : j + ny, k : k + nz] = field.values
            if self._k_lo < k:
                below = self._buffer[i : i + nx, j : j + ny, self._k_lo : k]
                np.subtract(field.values[:, :, :1], self._dz, out=below)
                np.maximum(below, self._dz_floor, out=below)
        else:
            vals = field.values.reshape(-1).take(self._gather)
            vals -= self._lipschitz
            self._buffer[self._box] = vals
        # The checker keeps min(static, this), a new array: the buffer can be reused next frame.
        self.checker.set_dynamic_field(DistanceGrid(self.checker.spec, self._buffer))

    def clear(self) -> None:
        self.checker.set_dynamic_field(None)
