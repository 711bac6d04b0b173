"""Exact reference checker on the real meshes with PyPI ``coal`` (FCL's successor), for tests and benchmarks.

Robot links are coal BVH models of their collision meshes (``BVHModelOBBRSS``), the phone a ``coal.Box``,
and the world's analytic shapes coal primitives (``Capsule``, ``Box``, ``Sphere``). It answers what the
sphere model approximates: the exact distance from the moving robot (and the phone) to the world, and
whether any self-collision pair that the sphere model tests (the same body pairs) is in contact.

coal is a core dependency (the exact clearance metrics of every plan use it, :mod:`hrieval.collision.clearance`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from hrieval.collision.clearance_geometry import bvh_mesh
from hrieval.errors import MissingDependencyError
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.meshes import geometry_arrays
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import RobotSpheres, static_links
from hrieval.scene.shapes import Box, Capsule, Cylinder, Mesh, Shape, Sphere
from hrieval.scene.world import World


def _coal() -> Any:  # the coal module (it ships no types)
    try:
        import coal
    except ImportError as exc:  # pragma: no cover - coal is a core dependency, imported when first needed
        raise MissingDependencyError("the exact checker needs coal, a dependency of hrieval: pip install coal") from exc
    return coal


@dataclass(frozen=True)
class ContactResult:
    contact: np.ndarray
    """(N,) bool: some moving body touches the world or some tested body pair touches (exact, coal)."""
    body: tuple[str, ...]
    """(N,) what touches: a body name, "A/B" for a self-contact, or ""."""


@dataclass(frozen=True)
class ExactResult:
    distance: np.ndarray
    """(N,) float64 exact minimum distance of the clearance bodies (robot+phone, less ``clearance_ignore``)
    to the world, metres."""
    contact: np.ndarray
    """(N,) bool: some moving body touches the world."""
    self_collision: np.ndarray
    """(N,) bool: some tested body pair is in contact."""
    closest_body: tuple[str, ...]
    """(N,) body closest to the world."""


def _transform(coal: ModuleType, T: np.ndarray) -> Any:  # a coal.Transform3s
    return coal.Transform3s(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def _segment_frame(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose whose z axis runs from a to b, centred at their midpoint (coal capsules lie along z)."""
    z = b - a
    n = np.linalg.norm(z)
    z = np.array([0.0, 0.0, 1.0]) if n < 1e-12 else z / n
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = (a + b) / 2
    return T


def _world_geometry(coal: Any, s: Shape) -> tuple[Any, np.ndarray] | None:
    """A world shape as a coal geometry and its pose (4, 4); None for a kind coal is not given."""
    T = np.eye(4)
    if isinstance(s, Capsule):
        geom = coal.Capsule(float(s.radius), float(np.linalg.norm(s.b - s.a)))
        return geom, _segment_frame(np.asarray(s.a), np.asarray(s.b))
    if isinstance(s, Sphere):
        # A zero-length capsule is the same point set; coal 3.0.3's BVH-vs-Sphere distance returns -r for the
        # (non-watertight) UR3 meshes, while BVH-vs-Capsule is right.
        T[:3, 3] = s.center
        return coal.Capsule(float(s.radius), 0.0), T
    if isinstance(s, Mesh):
        return bvh_mesh(coal, s.vertices, s.faces), T
    if isinstance(s, Box | Cylinder):
        T[:3, :3] = s.rotation
        T[:3, 3] = s.center
        if isinstance(s, Box):
            return coal.Box(*(2 * np.asarray(s.half_extents, dtype=float))), T
        return coal.Cylinder(float(s.radius), float(s.height)), T
    return None  # pragma: no cover - World holds only these


class ExactChecker:
    """coal distances between the real link meshes (+ attached boxes) and the world's shapes."""

    def __init__(
        self, model: RobotModel, spheres: RobotSpheres, world: World, *, clearance_ignore: tuple[str, ...] = ()
    ) -> None:
        coal = _coal()
        self._coal = coal
        self.model = model
        fixed = static_links(model)
        self._bodies: list[tuple[str, int, object, np.ndarray]] = []  # name, link, geometry, link_T_geom
        for link, geoms in model.collision.items():
            li = model.link_index(link)
            for g in geoms:
                self._bodies.append((link, li, bvh_mesh(coal, *geometry_arrays(g)), np.eye(4)))  # link frame
        for a in spheres.attached:
            self._bodies.append((a.name, model.link_index(a.link), coal.Box(*a.size), np.asarray(a.link_T_box)))
        self._moving = [i for i, b in enumerate(self._bodies) if b[1] not in fixed]
        ignored = {model.link_index(n) for n in clearance_ignore}
        self._counts = {i for i in self._moving if self._bodies[i][1] not in ignored}
        names = [b[0] for b in self._bodies]
        self._pairs = [
            (names.index(spheres.bodies[a]), names.index(spheres.bodies[b]))
            for a, b in spheres.body_pairs
            if spheres.bodies[a] in names and spheres.bodies[b] in names
        ]
        self._world = []
        for s in world.shapes:
            placed = _world_geometry(coal, s)
            if placed is not None:
                self._world.append((s.name, placed[0], _transform(coal, placed[1])))
        self._kin = Kinematics(model)
        self._bound = self._bounding_spheres(spheres)
        self._shapes = world.shapes

    def _bounding_spheres(self, spheres: RobotSpheres) -> list[tuple[np.ndarray, float]]:
        """Bounding sphere (centre, radius) of each body in its link frame, to skip far world shapes in contact
        tests."""
        bound = []
        for name, _, _, T in self._bodies:
            if name in {a.name for a in spheres.attached}:
                size = next(a.size for a in spheres.attached if a.name == name)
                bound.append((T[:3, 3].copy(), 0.5 * float(np.linalg.norm(size))))
            else:
                verts = np.vstack([geometry_arrays(g)[0] for g in self.model.collision[name]])
                c = (verts.min(axis=0) + verts.max(axis=0)) / 2
                bound.append((c, float(np.linalg.norm(verts - c, axis=1).max())))
        return bound

    def contact(self, q: np.ndarray) -> ContactResult:
        """Exact contact test (coal ``collide``) of joint states q (N, dof); faster than :meth:`check`."""
        coal = self._coal
        q = self.model.check_joint_array(q)
        poses = self._kin.poses(q, self.model.link_names)
        out = np.zeros(len(q), dtype=bool)
        who = [""] * len(q)
        for n in range(len(q)):
            tfs = [_transform(coal, poses[n, li] @ T) for _, li, _, T in self._bodies]
            for i in self._moving:
                _, li, geom, _ = self._bodies[i]
                c_local, rad = self._bound[i]
                centre = poses[n, li, :3, :3] @ c_local + poses[n, li, :3, 3]
                for shape, (_, wgeom, wtf) in zip(self._shapes, self._world, strict=True):
                    if shape.signed_distance(centre[None])[0] > rad:
                        continue
                    if coal.collide(geom, tfs[i], wgeom, wtf, coal.CollisionRequest(), coal.CollisionResult()):
                        out[n], who[n] = True, self._bodies[i][0]
                        break
                if out[n]:
                    break
            if out[n]:
                continue
            for i, j in self._pairs:
                if coal.collide(
                    self._bodies[i][2],
                    tfs[i],
                    self._bodies[j][2],
                    tfs[j],
                    coal.CollisionRequest(),
                    coal.CollisionResult(),
                ):
                    out[n], who[n] = True, f"{self._bodies[i][0]}/{self._bodies[j][0]}"
                    break
        return ContactResult(out, tuple(who))

    def check(self, q: np.ndarray) -> ExactResult:
        """Exact world distance and self-contact of joint states q (N, dof)."""
        coal = self._coal
        q = self.model.check_joint_array(q)
        poses = self._kin.poses(q, self.model.link_names)
        dist = np.empty(len(q))
        contact = np.zeros(len(q), dtype=bool)
        selfc = np.zeros(len(q), dtype=bool)
        closest = []
        for n in range(len(q)):
            tfs = [_transform(coal, poses[n, li] @ T) for _, li, _, T in self._bodies]
            best, who = np.inf, ""
            for i in self._moving:
                _, _, geom, _ = self._bodies[i]
                for _, wgeom, wtf in self._world:
                    res = coal.DistanceResult()
                    d = coal.distance(geom, tfs[i], wgeom, wtf, coal.DistanceRequest(), res)
                    if d <= 0.0:
                        contact[n] = True
                    if i in self._counts and d < best:
                        best, who = d, self._bodies[i][0]
            dist[n] = best
            closest.append(who)
            for i, j in self._pairs:
                req = coal.CollisionRequest()
                res = coal.CollisionResult()
                if coal.collide(self._bodies[i][2], tfs[i], self._bodies[j][2], tfs[j], req, res):
                    selfc[n] = True
                    break
        return ExactResult(dist, contact, selfc, tuple(closest))
