"""Scene updates of the live loop: the newest sensor frame becomes the checker's dynamic distance field.

The loop talks to perception through one small interface, :class:`SceneSource`: ``update(t_s, q_robot)``
turns the frame captured at scene time ``t_s`` (the robot at ``q_robot`` then) into a
:class:`SceneUpdate` — the dynamic :class:`~hrieval.scene.field.DistanceGrid` on the checker's grid and the
time the update took. Two kinds:

- :class:`GroundTruthScene`: the simulated person's capsules straight into a distance field (no sensor,
  no occupancy map). Exact up to the truncation: the field stores ``min(d(x), truncation_m)``, which only
  under-reports distances (safe), computed only in the box where the person's distance is below the
  truncation (numba, a few ms on the UR3's grid).
- :class:`~hrieval.live.perception_scene.PerceptionScene`: a synthetic Azure Kinect frame rendered from the
  same scene (person and robot at the frame's time) through the depth-map or point-cloud pipeline of
  :mod:`hrieval.perception` (occupancy map with free-space clearing, self filter, distance transform).

Both need only the operator's shapes at time t and the robot's joint state, so any person source works.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numba
import numpy as np

from hrieval.scene.field import DistanceGrid, GridSpec
from hrieval.scene.shapes import Capsule, Sphere


@dataclass(frozen=True)
class SceneUpdate:
    """One scene update, as the loop records it."""

    grid: DistanceGrid | None
    """Dynamic obstacles on the checker's grid (None: none seen)."""
    frame_time_s: float
    """Scene time the frame was captured."""
    process_time_s: float
    """Wall time from the frame to the field, seconds (perception only; the checker merge is extra)."""
    stages_s: dict[str, float] = field(default_factory=dict)
    """Wall time of each stage, seconds (crop, conversion, voxel grid, occupancy, distance transform, ...)."""
    points: int = 0
    """Points or pixels that went into the update."""
    published: bool = False
    """True when the source already handed the field to the checker (the perception pipeline does)."""


class SceneSource(Protocol):
    """Anything that turns the frame of scene time t into a dynamic field."""

    input: str
    """Name of the input kind ("depth", "pointcloud", "ground_truth")."""

    def update(self, t_s: float, q_robot: np.ndarray) -> SceneUpdate: ...


ShapesAt = Callable[[float], tuple[Capsule | Sphere, ...]]
"""Person shapes (world frame) at scene time t."""


@numba.njit(cache=True, fastmath=True, nogil=True)
def _capsule_field(  # pragma: no cover - compiled
    out: np.ndarray,
    origin: np.ndarray,
    res: float,
    A: np.ndarray,
    B: np.ndarray,
    R: np.ndarray,
    trunc: float,
    k_min: int,
) -> None:
    """out = min(out, |x − seg_c| − r_c) over each capsule c's own box (its AABB grown by r_c + trunc)."""
    nx, ny, nz = out.shape
    for c in range(A.shape[0]):
        ax, ay, az = A[c, 0], A[c, 1], A[c, 2]
        bx, by, bz = B[c, 0] - ax, B[c, 1] - ay, B[c, 2] - az
        den = bx * bx + by * by + bz * bz
        inv = 1.0 / den if den > 0.0 else 0.0
        grow = R[c] + trunc
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        for a, n in ((0, nx), (1, ny), (2, nz)):
            m0 = min(A[c, a], B[c, a]) - grow
            m1 = max(A[c, a], B[c, a]) + grow
            lo[a] = min(n, max(0, int(np.floor((m0 - origin[a]) / res))))
            hi[a] = min(n, max(0, int(np.ceil((m1 - origin[a]) / res)) + 1))
        lo[2] = max(lo[2], k_min)
        for i in range(lo[0], hi[0]):
            px = origin[0] + i * res - ax
            for j in range(lo[1], hi[1]):
                py = origin[1] + j * res - ay
                for k in range(lo[2], hi[2]):
                    pz = origin[2] + k * res - az
                    t = (px * bx + py * by + pz * bz) * inv
                    t = min(1.0, max(0.0, t))
                    dx, dy, dz = px - t * bx, py - t * by, pz - t * bz
                    d = np.sqrt(dx * dx + dy * dy + dz * dz) - R[c]
                    if d < out[i, j, k]:
                        out[i, j, k] = d


def capsule_arrays(shapes: tuple[Capsule | Sphere, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C, 3) segment starts, (C, 3) ends, (C,) radii of capsules and spheres (a sphere is a = b)."""
    A = np.array([s.a if isinstance(s, Capsule) else s.center for s in shapes], dtype=np.float64).reshape(-1, 3)
    B = np.array([s.b if isinstance(s, Capsule) else s.center for s in shapes], dtype=np.float64).reshape(-1, 3)
    R = np.array([s.radius for s in shapes], dtype=np.float64)
    return A, B, R


def truncated_field(
    spec: GridSpec,
    shapes: tuple[Capsule | Sphere, ...],
    *,
    truncation_m: float = 0.25,
    z_min_m: float | None = None,
    out: np.ndarray | None = None,
) -> DistanceGrid:
    """``min(d(x), truncation_m)`` of the shapes at every cell centre of ``spec`` (d: exact signed distance).

    Each shape is evaluated only in its own bounding box grown by its radius and the truncation: outside it
    the shape is farther than the truncation, so the minimum is unchanged. Cells below ``z_min_m`` (when
    given) are left at the truncation: for a robot on a table, what lies under the table top (the person's
    legs) is behind the table, which the static field holds.
    """
    vals = np.empty(spec.shape, dtype=np.float32) if out is None else out
    vals.fill(truncation_m)
    if shapes:
        A, B, R = capsule_arrays(shapes)
        origin = np.asarray(spec.origin, dtype=np.float64)
        k_min = 0 if z_min_m is None else max(0, int(np.floor((z_min_m - origin[2]) / spec.resolution)))
        _capsule_field(vals, origin, float(spec.resolution), A, B, R, float(truncation_m), k_min)
    return DistanceGrid(spec, vals)


class GroundTruthScene:
    """The simulated person's capsules as the dynamic field (no sensor model)."""

    input = "ground_truth"

    def __init__(
        self, spec: GridSpec, shapes_at: ShapesAt, *, truncation_m: float = 0.25, z_min_m: float | None = -0.06
    ) -> None:
        self.spec = spec
        self.shapes_at = shapes_at
        self.truncation_m = float(truncation_m)
        self.z_min_m = z_min_m

    def update(self, t_s: float, q_robot: np.ndarray) -> SceneUpdate:
        t0 = time.perf_counter()
        shapes = self.shapes_at(t_s)
        grid = truncated_field(self.spec, shapes, truncation_m=self.truncation_m, z_min_m=self.z_min_m)
        dt = time.perf_counter() - t0
        return SceneUpdate(grid, float(t_s), dt, {"field": dt}, points=len(shapes))
