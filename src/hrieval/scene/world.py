"""The world a collision checker reads: the table, the person and any user obstacle, plus dynamic fields.

World frame = the robot's ``base_link`` frame: x towards the person, z up, the table top at z = 0 (the
robot stands on it). A :class:`World` is immutable; a new scene (the person moved, a new occupancy map)
is a new World or a new dynamic field handed to the checker.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hrieval.scene.field import DistanceGrid, GridSpec, grid_from_sdfs
from hrieval.scene.person import Placement, person_shapes
from hrieval.scene.shapes import Box, Capsule, Cylinder, Shape, Sphere, shape_bounds, signed_distance


@dataclass(frozen=True)
class Table:
    """The table the robot stands on; its top is the plane z = 0."""

    x_range: tuple[float, float] = (-0.40, 0.60)
    y_range: tuple[float, float] = (-0.60, 0.60)
    thickness: float = 0.04

    def shape(self) -> Box:
        c = np.array([sum(self.x_range) / 2, sum(self.y_range) / 2, -self.thickness / 2])
        h = np.array(
            [
                (self.x_range[1] - self.x_range[0]) / 2,
                (self.y_range[1] - self.y_range[0]) / 2,
                self.thickness / 2,
            ]
        )
        return Box("table", c, h)


@dataclass(frozen=True)
class World:
    """Static obstacles as analytic shapes; the checker samples them into a distance grid once."""

    shapes: tuple[Shape, ...]
    description: dict[str, Any] = field(default_factory=dict, compare=False)
    """Scene parameters for provenance (posture, placement, table)."""

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(M,) exact signed distance of points (M, 3) to the world's obstacles."""
        return signed_distance(self.shapes, points)

    def bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(3,), (3,) corners of an axis-aligned box containing every obstacle; None for an empty world."""
        if not self.shapes:
            return None
        boxes = [shape_bounds(s) for s in self.shapes]
        return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)

    def fingerprint(self) -> str:
        h = hashlib.sha256()
        for s in self.shapes:
            h.update(type(s).__name__.encode() + s.name.encode())
            for v in vars(s).values():
                if isinstance(v, np.ndarray | float | int):
                    h.update(np.asarray(v, dtype=float).tobytes())
        return h.hexdigest()[:16]

    def grid(self, spec: GridSpec) -> DistanceGrid:
        return _grid_cache(self, spec)


_GRIDS: dict[tuple[str, GridSpec], DistanceGrid] = {}
GRID_VERSION = 1


def _grid_cache(world: World, spec: GridSpec) -> DistanceGrid:
    """The world's grid for ``spec``: from memory, from the disk cache, or sampled (:func:`grid_from_sdfs`: about
    a second for ~2M cells)."""
    key = (world.fingerprint(), spec)
    if key in _GRIDS:
        return _GRIDS[key]
    from hrieval.robot.model import cache_dir

    digest = hashlib.sha256(repr((GRID_VERSION, key)).encode()).hexdigest()[:24]
    path = cache_dir() / "grids" / f"{digest}.npy"
    grid = None
    if path.is_file():
        values = np.load(path, allow_pickle=False)
        if values.shape == spec.shape:
            grid = DistanceGrid(spec, values)
    if grid is None:
        exact = (Box, Capsule, Cylinder, Sphere)  # exact signed distances: 1-Lipschitz
        sdfs = [s.signed_distance for s in world.shapes]
        grid = grid_from_sdfs(spec, sdfs, lipschitz=[isinstance(s, exact) for s in world.shapes])
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npy")
        np.save(tmp, grid.values)
        os.replace(tmp, path)
    if len(_GRIDS) > 8:
        _GRIDS.pop(next(iter(_GRIDS)))
    _GRIDS[key] = grid
    return grid


def experiment_world(
    posture: str, *, placement: Placement = Placement(), table: Table = Table(), extra: tuple[Shape, ...] = ()
) -> World:
    """The paper's scene: the table and the seated person in ``posture`` (E1, E2 or E3)."""
    shapes = (table.shape(), *person_shapes(posture, placement=placement), *extra)
    return World(
        shapes=shapes,
        description={
            "posture": posture,
            "person_x": placement.x,
            "person_y": placement.y,
            "person_yaw": placement.yaw,
            "floor_z": placement.floor_z,
            "table_x": list(table.x_range),
            "table_y": list(table.y_range),
        },
    )
