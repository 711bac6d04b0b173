"""Analytic obstacle shapes with exact signed distance functions (negative inside), vectorised over points.

All positions are in the world frame (the robot's ``base_link`` frame, z up, table top at z = 0), metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Capsule:
    """Segment a–b swept by a sphere of ``radius`` (a body segment of the person)."""

    name: str
    a: np.ndarray
    """(3,) float64 segment start, world frame."""
    b: np.ndarray
    """(3,) float64 segment end, world frame."""
    radius: float

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(M,) signed distance of points (M, 3): |p - closest point on a–b| - radius."""
        ab = self.b - self.a
        denom = float(ab @ ab)
        ap = points - self.a
        t = np.zeros(len(points)) if denom == 0.0 else np.clip(ap @ ab / denom, 0.0, 1.0)
        d = ap - t[:, None] * ab
        sd: np.ndarray = np.sqrt(np.einsum("ij,ij->i", d, d)) - self.radius
        return sd


@dataclass(frozen=True)
class Box:
    """Oriented box (the table, or any user box)."""

    name: str
    center: np.ndarray
    """(3,) float64 box centre, world frame."""
    half_extents: np.ndarray
    """(3,) float64 half edge lengths."""
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    """(3, 3) float64 world_R_box."""

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(M,) exact box SDF: outside, distance to the surface; inside, minus the distance to the nearest face."""
        local = (points - self.center) @ self.rotation
        q = np.abs(local) - self.half_extents
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        inside = np.minimum(q.max(axis=1), 0.0)
        sd: np.ndarray = outside + inside
        return sd


@dataclass(frozen=True)
class Sphere:
    name: str
    center: np.ndarray
    """(3,) float64 centre, world frame."""
    radius: float

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        sd: np.ndarray = np.linalg.norm(points - self.center, axis=1) - self.radius
        return sd


def signed_distance(shapes: tuple[Shape, ...], points: np.ndarray) -> np.ndarray:
    """(M,) minimum signed distance of points (M, 3) to a set of shapes (+inf when there are none)."""
    out = np.full(len(points), np.inf)
    for shape in shapes:
        np.minimum(out, shape.signed_distance(points), out=out)
    return out


@dataclass(frozen=True)
class Cylinder:
    """Solid cylinder along its local z axis (a MoveIt ``cylinder`` primitive: height, radius)."""

    name: str
    center: np.ndarray
    """(3,) float64 centre, world frame."""
    radius: float
    height: float
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    """(3, 3) float64 world_R_cylinder (the axis is its third column)."""

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(M,) exact signed distance: radial and axial excess combined as for a box in (r, z)."""
        local = (points - self.center) @ self.rotation
        dr = np.hypot(local[:, 0], local[:, 1]) - self.radius
        dz = np.abs(local[:, 2]) - self.height / 2.0
        outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
        sd: np.ndarray = outside + np.minimum(np.maximum(dr, dz), 0.0)
        return sd


@dataclass(frozen=True)
class Mesh:
    """Triangle mesh obstacle (a MoveIt ``mesh``), world-frame vertices; closed meshes have a sign inside."""

    name: str
    vertices: np.ndarray
    """(V, 3) float64 world positions."""
    faces: np.ndarray
    """(F, 3) int64 vertex indices."""

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(M,) distance to the surface, negative inside a watertight mesh (trimesh's sign convention flipped)."""
        import trimesh

        mesh = trimesh.Trimesh(self.vertices, self.faces, process=False)
        if mesh.is_watertight:
            inside_positive: np.ndarray = trimesh.proximity.signed_distance(mesh, points)
            return -inside_positive
        _, dist, _ = trimesh.proximity.closest_point(mesh, points)
        unsigned: np.ndarray = dist
        return unsigned


Shape = Capsule | Box | Sphere | Cylinder | Mesh


def shape_bounds(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """(3,), (3,) float64 corners of an axis-aligned box containing ``shape`` (world frame, metres)."""
    if isinstance(shape, Capsule):
        ends = np.stack([shape.a, shape.b])
        return ends.min(axis=0) - shape.radius, ends.max(axis=0) + shape.radius
    if isinstance(shape, Sphere):
        return shape.center - shape.radius, shape.center + shape.radius
    if isinstance(shape, Mesh):
        return shape.vertices.min(axis=0), shape.vertices.max(axis=0)
    if isinstance(shape, Box):
        half = np.abs(shape.rotation) @ shape.half_extents
    else:
        half = np.abs(shape.rotation) @ np.array([shape.radius, shape.radius, shape.height / 2.0])
    return shape.center - half, shape.center + half
