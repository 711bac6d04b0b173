"""Geometry that :mod:`hrieval.collision.clearance` gives coal and its compiled bounds: the bodies' convex
hulls with the facets that are mesh triangles, enclosing boxes and corners, and the world shapes' mesh forms
(a capsule as its axis segment, a box as its 12 triangles)."""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import numpy as np

from hrieval.robot.meshes import box_arrays

#: A hull witness this close to a mesh vertex or mesh triangle (m) lies on the mesh (GJK's own tolerance
#: is 1e-6 m).
ON_MESH_M = 1e-6

#: Width of the one-triangle mesh that stands for a capsule's axis segment (m): the distance error it adds.
SLIVER_M = 1e-9


class HullFaces:
    """A convex hull's vertices and facets (mesh frame), with which facets are triangles of the mesh."""

    def __init__(self, hull: Any, vertices: np.ndarray, faces: np.ndarray) -> None:  # hull: a coal.ConvexBase
        self.points = np.asarray(hull.points(), dtype=np.float64)
        tri = np.array([[t[0], t[1], t[2]] for t in map(hull.polygons, range(hull.num_polygons))], dtype=np.int64)
        on = mesh_facets(self.points, tri, np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))
        tri = tri[on]
        a, b, c = self.points[tri[:, 0]], self.points[tri[:, 1]], self.points[tri[:, 2]]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n, axis=1)
        keep = norm > 1e-15
        self.a, self.e1, self.e2 = a[keep], (b - a)[keep], (c - a)[keep]
        self.normal = n[keep] / norm[keep, None]
        self.offset = np.einsum("ij,ij->i", self.normal, self.a)
        d11 = np.einsum("ij,ij->i", self.e1, self.e1)
        d12 = np.einsum("ij,ij->i", self.e1, self.e2)
        d22 = np.einsum("ij,ij->i", self.e2, self.e2)
        self.gram = np.ascontiguousarray(np.stack([d11, d12, d22], axis=1))
        self.slack = ON_MESH_M / np.maximum(1e-9, np.sqrt(np.minimum(d11, d22)))


def enclosing_box(points: np.ndarray) -> np.ndarray:
    """(15,) a box enclosing the points (P, 3), along their principal axes: centre, half extents and the axes
    as the columns of a row-major 3×3."""
    mean = points.mean(axis=0)
    axes = np.linalg.svd(points - mean, full_matrices=False)[2].T  # columns: principal directions
    local = (points - mean) @ axes
    lo, hi = local.min(axis=0), local.max(axis=0)
    centre = mean + axes @ ((lo + hi) / 2)
    return np.concatenate([centre, (hi - lo) / 2 + 1e-9, axes.ravel()])


def box_corners(box: Any, link_T_box: np.ndarray) -> np.ndarray:  # box: a coal.Box
    """(8, 3) corners of a coal.Box in its link's frame."""
    half = np.asarray(box.halfSide, dtype=np.float64)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    corners: np.ndarray = (signs * half) @ link_T_box[:3, :3].T + link_T_box[:3, 3]
    return corners


def _rows(a: np.ndarray) -> np.ndarray:
    """(N,) one opaque value per row of a (N, 3) float64 array rounded to 1e-12 (-0.0 made 0.0), for matching."""
    a = np.ascontiguousarray(np.round(a, 12) + 0.0)
    return a.view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).ravel()


def mesh_facets(points: np.ndarray, tri: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(H,) whether each hull facet tri[h] (indices into the hull's points (P, 3)) is a triangle of the mesh
    (vertices (V, 3), faces (F, 3)): its corners are mesh vertices (equal to 1e-12) forming a mesh face."""
    keys, first = np.unique(_rows(vertices[::-1]), return_index=True)  # the last mesh vertex of equal ones
    last = len(vertices) - 1 - first
    wanted = _rows(points)
    at = np.minimum(np.searchsorted(keys, wanted), len(keys) - 1)
    to_mesh = np.where(keys[at] == wanted, last[at], -1)
    ids = np.sort(to_mesh[tri], axis=1)
    corners = np.sort(faces, axis=1)
    corners = corners[(corners[:, 0] != corners[:, 1]) & (corners[:, 1] != corners[:, 2])]  # three corners
    n = len(vertices) + 1
    face_key = (corners[:, 0] * n + corners[:, 1]) * n + corners[:, 2]
    distinct = (ids[:, 0] >= 0) & (ids[:, 0] != ids[:, 1]) & (ids[:, 1] != ids[:, 2])
    on: np.ndarray = distinct & np.isin((ids[:, 0] * n + ids[:, 1]) * n + ids[:, 2], face_key)
    return on


def hull_arrays(
    faces: list[HullFaces | None], corners: list[np.ndarray | None]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bodies' hull vertices (P, 3; a box body's 8 corners), link frame, and mesh-triangle facets (F, 17)
    stacked, with each body's first rows (B + 1, 2), for :mod:`hrieval.collision.clearance_bounds`."""
    hulls = [f for f in faces if f is not None]
    vertices: list[np.ndarray] = []
    for f, c in zip(faces, corners, strict=True):
        v = f.points if f is not None else c
        vertices.append(np.zeros((0, 3)) if v is None else v)
    points = np.concatenate(vertices)
    facets = np.concatenate([np.column_stack([f.normal, f.offset, f.a, f.e1, f.e2, f.gram, f.slack]) for f in hulls])
    sizes = [(len(v), 0 if f is None else len(f.offset)) for f, v in zip(faces, vertices, strict=True)]
    start = np.cumsum([(0, 0), *sizes], axis=0).astype(np.int64)
    return np.ascontiguousarray(points), np.ascontiguousarray(facets), start


def convex_hull(coal: ModuleType, vertices: np.ndarray) -> Any:  # a coal.Convex
    """coal's convex hull (qhull "Qt", triangles kept) of the vertices (V, 3) — what
    ``BVHModel.buildConvexHull`` makes of the same vertices, without building the BVH."""
    points = coal.StdVec_Vec3s()
    points.extend(np.ascontiguousarray(vertices, dtype=np.float64))
    return coal.Convex.convexHull(points, True, "Qt")


def bvh_mesh(coal: ModuleType, vertices: np.ndarray, faces: np.ndarray) -> Any:  # a coal.BVHModelOBBRSS
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(faces), len(vertices))
    bvh.addVertices(np.ascontiguousarray(vertices, dtype=np.float64))
    bvh.addTriangles(np.ascontiguousarray(faces, dtype=np.int64))
    bvh.endModel()
    return bvh


def distance_below(
    coal: ModuleType, mesh: Any, tf: Any, form: Any, form_tf: Any, best: float, request: Any, result: Any
) -> float:
    """coal's distance of ``mesh`` (a BVH at ``tf``) to ``form`` (at ``form_tf``): exact if below ``best``, else
    some value >= ``best``. ``result`` (a reused coal.DistanceResult) is cleared first.

    coal's BVH traversal prunes with the result's ``min_distance`` and keeps it when no triangle pair is
    closer, so a result preset to ``best`` visits fewer nodes and returns the same minimum below it
    (tests/test_exact_clearance_fast.py)."""
    result.clear()
    if best < math.inf:
        result.min_distance = best
    d: float = coal.distance(mesh, tf, form, form_tf, request, result)
    return d


def segment_mesh(coal: ModuleType, a: np.ndarray, b: np.ndarray) -> Any:  # a coal.BVHModelOBBRSS
    """The segment a–b (world frame) as one triangle of width :data:`SLIVER_M`."""
    d = b - a
    side = np.cross(d, [0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 * np.linalg.norm(d) else np.cross(d, [1.0, 0.0, 0.0])
    n = float(np.linalg.norm(side))
    side = np.array([SLIVER_M, 0.0, 0.0]) if n == 0.0 else side / n * SLIVER_M
    if not np.any(d):  # a point (a sphere's centre)
        b = a + np.array([0.0, SLIVER_M, 0.0])
    return bvh_mesh(coal, np.array([a, b, a + side]), np.array([[0, 1, 2]]))


def box_mesh(coal: ModuleType, world_T_box: np.ndarray, half: np.ndarray) -> Any:  # a coal.BVHModelOBBRSS
    """A box's 12 surface triangles in the world frame."""
    return bvh_mesh(coal, *box_arrays(2 * half, world_T_box))
