"""Signed distance grids: the precomputed field the batched collision checker reads.

A :class:`DistanceGrid` stores the signed distance (metres, negative inside obstacles) at the centres of a
regular grid. Looking up the nearest cell centre ``g`` of a point ``p`` gives ``d(g)``; since a distance
function is 1-Lipschitz, ``d(p) >= d(g) - |p - g| >= d(g) - h·sqrt(3)/2``. The checker subtracts that bound
(:attr:`DistanceGrid.error_bound`), so a grid lookup never calls a point farther from obstacles than it is.

The perception stage produces grids of the same type from the occupancy map (Euclidean distance transform),
and :meth:`DistanceGrid.minimum` merges them with the static scene's grid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hrieval.errors import SceneError


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a regular grid: cell (i, j, k) has its centre at ``origin + (i, j, k) * resolution``."""

    origin: tuple[float, float, float]
    """World position of the centre of cell (0, 0, 0), metres."""
    shape: tuple[int, int, int]
    resolution: float
    """Cell edge, metres."""

    @classmethod
    def covering(cls, lo: np.ndarray, hi: np.ndarray, resolution: float) -> GridSpec:
        """The smallest grid of this resolution whose cell centres span the box [lo, hi]."""
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        if resolution <= 0 or not np.all(hi > lo):
            raise SceneError(f"grid needs resolution > 0 and hi > lo; got resolution={resolution}, lo={lo}, hi={hi}")
        nx, ny, nz = (int(s) for s in np.ceil((hi - lo) / resolution).astype(int) + 1)
        return cls(tuple(lo.tolist()), (nx, ny, nz), float(resolution))

    @property
    def error_bound(self) -> float:
        """Largest distance from a point inside the grid to its nearest cell centre: h·sqrt(3)/2."""
        return self.resolution * float(np.sqrt(3.0)) / 2.0

    @property
    def upper(self) -> np.ndarray:
        """World position of the centre of the last cell."""
        last: np.ndarray = np.asarray(self.origin) + (np.asarray(self.shape) - 1) * self.resolution
        return last

    def centers(self) -> np.ndarray:
        """(nx*ny*nz, 3) float64 cell centres in C order."""
        axes = [self.origin[a] + np.arange(self.shape[a]) * self.resolution for a in range(3)]
        X, Y, Z = np.meshgrid(*axes, indexing="ij")
        return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


@dataclass(frozen=True)
class DistanceGrid:
    """Signed distance sampled at cell centres, (nx, ny, nz) float32, metres."""

    spec: GridSpec
    values: np.ndarray

    def __post_init__(self) -> None:
        if self.values.shape != self.spec.shape:
            raise SceneError(f"grid values have shape {self.values.shape}; the grid spec says {self.spec.shape}")

    @property
    def error_bound(self) -> float:
        return self.spec.error_bound

    def lookup(self, points: np.ndarray) -> np.ndarray:
        """(M,) value at the nearest cell centre of each point (M, 3); points outside are clamped to the grid."""
        spec = self.spec
        idx = np.rint((points - np.asarray(spec.origin)) / spec.resolution).astype(np.intp)
        np.clip(idx, 0, np.asarray(spec.shape) - 1, out=idx)
        nearest: np.ndarray = self.values[idx[:, 0], idx[:, 1], idx[:, 2]]
        return nearest

    def minimum(self, other: DistanceGrid) -> DistanceGrid:
        """Cell-wise minimum with a grid of the same spec (the union of both obstacle sets)."""
        if other.spec != self.spec:
            raise SceneError(f"cannot merge grids of different geometry: {self.spec} vs {other.spec}")
        return DistanceGrid(self.spec, np.minimum(self.values, other.values))


def grid_from_sdf(spec: GridSpec, sdf: Callable[[np.ndarray], np.ndarray], *, chunk: int = 1 << 18) -> DistanceGrid:
    """Sample a signed distance function (M, 3) -> (M,) at every cell centre of ``spec``."""
    axes = [spec.origin[a] + np.arange(spec.shape[a]) * spec.resolution for a in range(3)]
    nx, ny, nz = spec.shape
    out = np.empty(nx * ny * nz, dtype=np.float32)
    # Walk the grid in x-slabs so memory stays bounded on large grids.
    per_slab = ny * nz
    Y, Z = np.meshgrid(axes[1], axes[2], indexing="ij")
    yz = np.stack([Y.ravel(), Z.ravel()], axis=1)
    slabs = max(1, chunk // per_slab)
    for i0 in range(0, nx, slabs):
        xs = axes[0][i0 : i0 + slabs]
        pts = np.empty((len(xs) * per_slab, 3))
        pts[:, 0] = np.repeat(xs, per_slab)
        pts[:, 1:] = np.tile(yz, (len(xs), 1))
        out[i0 * per_slab : (i0 + len(xs)) * per_slab] = sdf(pts)
    return DistanceGrid(spec, out.reshape(spec.shape))


#: Cells per edge of the blocks :func:`grid_from_sdfs` decides per shape whether to sample.
BLOCK_CELLS = 4


def grid_from_sdfs(
    spec: GridSpec,
    sdfs: Sequence[Callable[[np.ndarray], np.ndarray]],
    *,
    lipschitz: Sequence[bool],
    block: int = BLOCK_CELLS,
) -> DistanceGrid:
    """The grid of a union of shapes, ``grid_from_sdf(spec, min of sdfs)``, sampling each shape only where it
    can be the nearest: the same values in a fraction of the time.

    The cells are taken in blocks of ``block``³. An exact signed distance (1-Lipschitz: ``lipschitz[s]``) is
    within r of its value at a block's centre on every cell of the block (r: the half diagonal of the block's
    cell centres), so the block's minimum is at most ``U = min_s (d_s + r)`` and a shape with ``d_s - r > U``
    is never the nearest there: it is not sampled in that block. The other shapes are sampled at the same
    points as :func:`grid_from_sdf` and the minimum is taken in float64, then stored as float32.
    """
    if not sdfs:
        return DistanceGrid(spec, np.full(spec.shape, np.inf, dtype=np.float32))
    counts = tuple(-(-n // block) for n in spec.shape)
    padded = [c * block for c in counts]
    # cell centres as grid_from_sdf computes them (the axes run on past the grid to fill the last blocks)
    axes = [spec.origin[a] + np.arange(padded[a]) * spec.resolution for a in range(3)]
    first = np.stack(np.unravel_index(np.arange(int(np.prod(counts))), counts), axis=1) * block  # (nb, 3)
    half = (block - 1) * spec.resolution / 2.0
    centres = np.stack([axes[a][first[:, a]] for a in range(3)], axis=1) + half
    radius = half * np.sqrt(3.0) + 1e-9  # + the rounding of the centres
    at_centre = [np.asarray(f(centres), dtype=np.float64) for f in sdfs]
    bound = [d + radius if ok else np.full(len(d), np.inf) for d, ok in zip(at_centre, lipschitz, strict=True)]
    upper = np.minimum.reduce(bound)
    offsets = np.stack(np.unravel_index(np.arange(block**3), (block,) * 3), axis=1)  # (b³, 3), C order
    out = np.full((len(first), block**3), np.inf)  # per block, its cells in C order
    for f, d, ok in zip(sdfs, at_centre, lipschitz, strict=True):
        blocks = np.flatnonzero(d - radius <= upper) if ok else np.arange(len(first))
        if len(blocks) == 0:
            continue
        idx = first[blocks][:, None, :] + offsets[None, :, :]  # (k, b³, 3) cell indices
        pts = np.stack([axes[a][idx[..., a]] for a in range(3)], axis=-1).reshape(-1, 3)
        out[blocks] = np.minimum(out[blocks], np.asarray(f(pts), dtype=np.float64).reshape(len(blocks), -1))
    nx, ny, nz = spec.shape
    cells = out.reshape(*counts, block, block, block).transpose(0, 3, 1, 4, 2, 5).reshape(padded)
    return DistanceGrid(spec, np.ascontiguousarray(cells[:nx, :ny, :nz], dtype=np.float32))
