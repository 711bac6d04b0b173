"""Exact clearance of a path on the real meshes (coal), to the person and to the static scene, per plan.

What a plan's clearance metrics need (docs/metrics.md §1): for every final waypoint, the exact distance from the moving
robot links (their collision meshes) and the attached phone to the person's shapes and, separately, to the
static scene (the table and any other shape that is not the person); and the minimum of both over the path's
segments as well, not just at its waypoints.

Exact means the coal distance between the link's mesh (a ``BVHModelOBBRSS``) and the world shape. coal's
mesh-vs-primitive query costs 0.1–30 ms (its traversal bounds the primitive by a box), so a shape is given to
coal as a mesh too: a capsule or sphere as its axis segment (a one-triangle mesh of width 1e-9 m) with the
radius subtracted, d(mesh, capsule) = d(mesh, segment) − r; a box as its 12 surface triangles (the same
distance outside the box). Mesh-vs-mesh costs 10–50 µs. Each state is then resolved by bounds, in this order:

1. **Sphere bound** (vectorised over all states): for each (body, shape) pair, the smallest exact signed
   distance of the body's covering spheres to the shape minus their radius, a lower bound of the pair's
   distance. Pairs are visited in increasing bound; the visit stops when the bound reaches the best exact
   distance found so far.
2. **Convex hull** (GJK against the primitive, ~5 µs): the distance to the body's convex hull is a lower
   bound of the distance to its mesh; a pair whose hull distance is not below the best is skipped.
3. **Witness on the mesh**: if the hull's closest point is a mesh vertex, or lies on a hull facet that is a
   mesh triangle (within :data:`_ON_MESH_M`), the mesh attains the hull distance and that is the mesh
   distance (a few µs of NumPy; true for nearly every pair with the table, whose closest point is a vertex).
4. **Mesh** distance (mesh vs the shape's mesh form above) for the pairs left.

Segments: each segment between consecutive waypoints is sampled at the motion-check resolution
(``resolution_rad``, joint-space L2; the states at fractions i/m of the segment, m = ceil(|Δq| / resolution)),
and a sample is resolved exactly only if its sphere bound is below the current path minimum of its category
— elsewhere it cannot lower the minimum. Means are over the waypoints (docs/metrics.md §1), minima over waypoints and
samples.

The result equals coal's mesh distance for every pair (the tests compare with a plain coal computation to
1 mm); bodies of ``clearance_ignore`` (links that only spin about the first joint) and links that never
move do not count, as in :class:`hrieval.collision.checker.CollisionChecker`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from hrieval.collision.clearance_bounds import bounds, shape_table
from hrieval.collision.clearance_bounds import on_mesh as _on_mesh
from hrieval.collision.exact import _coal, _segment_frame, _transform
from hrieval.metrics.clearance import ClearanceMetrics, clearance_metrics
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import RobotSpheres, geometry_mesh, static_links
from hrieval.scene.person import person_shapes
from hrieval.scene.shapes import Box, Capsule, Shape, Sphere
from hrieval.scene.world import World

if TYPE_CHECKING:
    import trimesh

#: The poses of the needed links for N states: link index -> ((N, 3, 3) rotations, (N, 3) positions).
Poses = dict[int, tuple[np.ndarray, np.ndarray]]
#: Per category (person, static): the (body, shape) pairs of every state sorted by bound (see ``_orders``).
Orders = list[tuple[list[list[int]], list[list[float]]] | None]

#: Names of the person's shapes (:func:`hrieval.scene.person.body_shapes`; the same in every posture).
PERSON_SHAPE_NAMES = frozenset(s.name for s in person_shapes("E1"))

#: A hull witness this close to a mesh vertex or mesh triangle (m) lies on the mesh (GJK's own tolerance
#: is 1e-6 m).
_ON_MESH_M = 1e-6

#: Width of the one-triangle mesh that stands for a capsule's axis segment (m): the distance error it adds.
_SLIVER_M = 1e-9


@dataclass(frozen=True)
class StateClearance:
    """Exact distances of N joint states, metres (+inf when the scene has no shape of that kind)."""

    person: np.ndarray
    """(N,) float64 distance of the clearance bodies to the person's shapes."""
    static: np.ndarray
    """(N,) float64 distance to every other shape (the table, user obstacles)."""

    @property
    def distance(self) -> np.ndarray:
        """(N,) float64 distance to everything."""
        nearest: np.ndarray = np.minimum(self.person, self.static)
        return nearest


@dataclass(frozen=True)
class PathClearance:
    """Exact clearance of a path: per waypoint, and the minimum over the segment samples."""

    waypoints: StateClearance
    """Distances at the N waypoints."""
    segment_person_min: float
    """Minimum person distance over the samples that could lower the waypoints' minimum (+inf if none)."""
    segment_static_min: float
    """The same for the static scene."""
    samples: int
    """Segment samples between the waypoints (at ``resolution_rad``)."""
    exact_states: int
    """Waypoints + samples that needed at least one coal query."""
    queries: tuple[int, int, int]
    """(hull distances, hull witnesses found on the mesh, mesh distances)."""


class _Counter:
    __slots__ = ("hull", "mesh", "witness")

    def __init__(self) -> None:
        self.hull = self.mesh = self.witness = 0


class ExactClearance:
    """Exact distances of the robot's collision meshes + attached boxes to the world's shapes (coal).

    The coal objects are built once (BVH of each mesh, its convex hull, the world's primitives at their
    poses); a query only updates the link transforms.
    """

    def __init__(
        self,
        model: RobotModel,
        spheres: RobotSpheres,
        world: World,
        *,
        clearance_ignore: tuple[str, ...] = (),
        person: frozenset[str] = PERSON_SHAPE_NAMES,
    ) -> None:
        coal = _coal()
        self._coal = coal
        self.model = model
        fixed = static_links(model)
        ignored = {model.link_index(n) for n in clearance_ignore}
        fine = spheres.fine
        #: per body: name, link index, mesh (BVH, or None for a primitive), hull (or the primitive), link_T_geom
        self._bodies: list[tuple[str, int, Any, Any, np.ndarray]] = []  # coal objects (untyped)
        body_spheres: list[np.ndarray] = []
        self._faces: list[_HullFaces | None] = []
        bounding: list[tuple[np.ndarray, float]] = []  # per body: bounding sphere (link frame)
        for link, geoms in model.collision.items():
            li = model.link_index(link)
            if li in fixed or li in ignored:
                continue
            for g in geoms:
                mesh = geometry_mesh(g)
                bvh = _mesh(coal, mesh.vertices, mesh.faces)
                bvh.buildConvexHull(True, "Qt")
                self._bodies.append((link, li, bvh, bvh.convex, np.eye(4)))
                self._faces.append(_HullFaces(bvh.convex, mesh))
                c = (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0)) / 2
                bounding.append((c, float(np.linalg.norm(mesh.vertices - c, axis=1).max())))
                body_spheres.append(np.flatnonzero(np.asarray(fine.body) == link))
        for a in spheres.attached:
            li = model.link_index(a.link)
            if li in ignored:
                continue
            self._bodies.append((a.name, li, None, coal.Box(*a.size), np.asarray(a.link_T_box, dtype=np.float64)))
            self._faces.append(None)
            T = np.asarray(a.link_T_box, dtype=np.float64)
            bounding.append((T[:3, 3].copy(), 0.5 * float(np.linalg.norm(a.size))))
            body_spheres.append(np.flatnonzero(np.asarray(fine.body) == a.name))
        for (name, *_), idx in zip(self._bodies, body_spheres, strict=True):
            if len(idx) == 0:  # pragma: no cover - robot_spheres covers every body with geometry
                raise ValueError(f"body {name} has no covering sphere")
        self._identity_T = [bool(np.array_equal(b[4], np.eye(4))) for b in self._bodies]
        # Spheres sorted by body.
        order = np.concatenate(body_spheres)
        self._sphere_link = fine.link[order]
        self._sphere_centre = fine.center[order]
        self._sphere_radius = fine.radius[order]
        self._starts = np.cumsum([0] + [len(i) for i in body_spheres[:-1]])
        self._links = sorted({int(li) for li in self._sphere_link} | {b[1] for b in self._bodies})
        body_link = np.array([b[1] for b in self._bodies], dtype=np.int64)
        self._by_link = [
            (li, np.flatnonzero(self._sphere_link == li), np.flatnonzero(body_link == li)) for li in self._links
        ]
        self._body_centre = np.array([c for c, _ in bounding])
        self._body_radius = np.array([r for _, r in bounding])
        self._kin = Kinematics(model, [model.link_names[i] for i in self._links])
        #: per shape: the shape, its coal primitive, the primitive's pose, its mesh form (world frame), the
        #: distance to subtract from the mesh form's (a capsule's radius)
        self._world: list[tuple[Shape, Any, Any, Any, float]] = []  # coal objects (untyped)
        person_idx: list[int] = []
        static_idx: list[int] = []
        for s in world.shapes:
            if isinstance(s, Capsule):
                end_a, end_b = np.asarray(s.a, dtype=np.float64), np.asarray(s.b, dtype=np.float64)
                geom = coal.Capsule(float(s.radius), float(np.linalg.norm(end_b - end_a)))
                T = _segment_frame(end_a, end_b)
                form, offset = _segment_mesh(coal, end_a, end_b), float(s.radius)
            elif isinstance(s, Box):
                geom = coal.Box(*(2 * np.asarray(s.half_extents, dtype=float)))
                T = np.eye(4)
                T[:3, :3] = s.rotation
                T[:3, 3] = s.center
                form, offset = _box_mesh(coal, T, np.asarray(s.half_extents, dtype=np.float64)), 0.0
            elif isinstance(s, Sphere):  # see ExactChecker: coal's BVH-vs-Sphere is wrong, a point capsule is right
                geom = coal.Capsule(float(s.radius), 0.0)
                T = np.eye(4)
                T[:3, 3] = s.center
                c = np.asarray(s.center, dtype=np.float64)
                form, offset = _segment_mesh(coal, c, c), float(s.radius)
            else:  # pragma: no cover - World holds only these
                continue
            (person_idx if s.name in person else static_idx).append(len(self._world))
            self._world.append((s, geom, _transform(coal, T), form, offset))
        self._shape_kind, self._shape_par = shape_table([w[0] for w in self._world])
        self._categories = (np.array(person_idx, dtype=np.int64), np.array(static_idx, dtype=np.int64))
        self._identity = coal.Transform3s()

    @property
    def bodies(self) -> tuple[str, ...]:
        """Names of the bodies that count for clearance."""
        return tuple(b[0] for b in self._bodies)

    # -- bounds -------------------------------------------------------------------------------------------
    def _poses(self, q: np.ndarray) -> Poses:
        R, p = self._kin.forward(q)
        return {i: (np.transpose(R[i], (2, 1, 0)), p[i].T) for i in self._links}  # (N, 3, 3) row-major, (N, 3)

    def _sphere_bounds(self, poses: Poses, n: int) -> np.ndarray:
        """(N, B, W) lower bound of each (body, shape) distance from the covering and bounding spheres."""
        centres = np.empty((n, len(self._sphere_radius), 3))
        pieces = np.empty((n, len(self._bodies), 3))
        for li, sel, bsel in self._by_link:
            R, p = poses[li]
            centres[:, sel] = np.matmul(R, self._sphere_centre[sel].T).transpose(0, 2, 1) + p[:, None, :]
            pieces[:, bsel] = np.matmul(R, self._body_centre[bsel].T).transpose(0, 2, 1) + p[:, None, :]
        return bounds(
            centres, self._sphere_radius, self._starts, pieces, self._body_radius, self._shape_kind, self._shape_par
        )

    # -- exact --------------------------------------------------------------------------------------------
    def _pair(self, b: int, tf: Any, w: int, best: float, count: _Counter) -> float:
        """Exact distance of body b (at tf) to world shape w, or a value >= ``best`` if it is not below it."""
        coal = self._coal
        _, _, mesh, hull, _ = self._bodies[b]
        _, wgeom, wtf, form, offset = self._world[w]
        count.hull += 1
        res = coal.DistanceResult()
        h: float = coal.distance(hull, tf, wgeom, wtf, coal.DistanceRequest(), res)
        if mesh is None or h >= best:
            return h  # a primitive (the phone's box) is exact already; else the mesh is no closer than its hull
        faces = self._faces[b]
        if h > 0.0 and faces is not None:
            x = np.asarray(res.getNearestPoint1()) - tf.getTranslation()
            if faces.on_mesh(x @ tf.getRotation(), w):  # the witness in the link frame
                count.witness += 1
                return h
        count.mesh += 1
        d: float = coal.distance(mesh, tf, form, self._identity, coal.DistanceRequest(), coal.DistanceResult())
        return d - offset

    def _orders(self, lb: np.ndarray) -> Orders:
        """Per category: the (body, shape) pairs of every state sorted by bound, as flat indices and values."""
        out: Orders = []
        for cat in self._categories:
            if len(cat) == 0:
                out.append(None)
                continue
            flat = lb[:, :, cat].reshape(len(lb), lb.shape[1] * len(cat))  # -1 is ambiguous for 0 states
            order = np.argsort(flat, axis=1)
            out.append((order.tolist(), np.take_along_axis(flat, order, axis=1).tolist()))
        return out

    def _state(
        self, poses: Poses, n: int, orders: Orders, thresholds: tuple[float, float], count: _Counter
    ) -> list[float]:
        """Exact (person, static) distance of state n, each resolved only below its threshold."""
        coal = self._coal
        tfs: dict[int, object] = {}
        out = []
        for cat, sorted_pairs, thr in zip(self._categories, orders, thresholds, strict=True):
            if sorted_pairs is None:
                out.append(math.inf)
                continue
            best = thr
            width = len(cat)
            for k, bound in zip(sorted_pairs[0][n], sorted_pairs[1][n], strict=True):
                if bound >= best:
                    break
                b = k // width
                tf = tfs.get(b)
                if tf is None:
                    li, T = self._bodies[b][1], self._bodies[b][4]
                    R, p = poses[li]
                    if self._identity_T[b]:
                        tf = coal.Transform3s(R[n], p[n])
                    else:
                        tf = coal.Transform3s(R[n] @ T[:3, :3], R[n] @ T[:3, 3] + p[n])
                    tfs[b] = tf
                d = self._pair(b, tf, int(cat[k % width]), best, count)
                if d < best:
                    best = d
            out.append(best)
        return out

    def states(self, q: np.ndarray) -> StateClearance:
        """Exact person and static-scene distances of joint states q (N, dof)."""
        q = self.model.check_joint_array(q)
        poses = self._poses(q)
        lb = self._sphere_bounds(poses, len(q))
        count = _Counter()
        orders = self._orders(lb)
        vals = np.array([self._state(poses, n, orders, (math.inf, math.inf), count) for n in range(len(q))])
        vals = vals.reshape(len(q), 2)
        return StateClearance(person=vals[:, 0].copy(), static=vals[:, 1].copy())

    def path(self, path: np.ndarray, *, resolution_rad: float) -> PathClearance:
        """Exact clearance of an (N, dof) path: per waypoint, and the minima over the segment samples.

        Args:
            path: (N, dof) float64 waypoints, rad, N >= 1.
            resolution_rad: joint-space (L2) spacing of the segment samples, rad (the motion-check
                resolution, ``longest_valid_segment_fraction`` × the space's extent).
        """
        path = self.model.check_joint_array(path)
        if not resolution_rad > 0:
            raise ValueError(f"resolution_rad must be positive; got {resolution_rad}")
        count = _Counter()
        poses = self._poses(path)
        lb = self._sphere_bounds(poses, len(path))
        orders = self._orders(lb)
        vals = np.array([self._state(poses, n, orders, (math.inf, math.inf), count) for n in range(len(path))])
        vals = vals.reshape(len(path), 2)
        way = StateClearance(person=vals[:, 0].copy(), static=vals[:, 1].copy())
        exact_states = len(path)
        samples = segment_samples(path, resolution_rad)
        seg = [math.inf, math.inf]
        if len(samples):
            mins = [float(np.min(way.person)), float(np.min(way.static))]
            sposes = self._poses(samples)
            slb = self._sphere_bounds(sposes, len(samples))
            cat_lb = np.stack(
                [slb[:, :, c].min(axis=(1, 2)) if len(c) else np.full(len(samples), np.inf) for c in self._categories],
                axis=1,
            )
            need = np.flatnonzero((cat_lb < np.array(mins)[None]).any(axis=1))
            need = need[np.argsort(cat_lb[need].min(axis=1))]
            sorders = self._orders(slb[need])
            sub = {li: (R[need], p[need]) for li, (R, p) in sposes.items()}
            for i, n in enumerate(need.tolist()):
                thr = (min(mins[0], seg[0]), min(mins[1], seg[1]))
                if cat_lb[n, 0] >= thr[0] and cat_lb[n, 1] >= thr[1]:
                    continue
                exact_states += 1
                d = self._state(sub, i, sorders, thr, count)
                seg = [min(seg[0], d[0]) if d[0] < thr[0] else seg[0], min(seg[1], d[1]) if d[1] < thr[1] else seg[1]]
        return PathClearance(
            waypoints=way,
            segment_person_min=seg[0],
            segment_static_min=seg[1],
            samples=len(samples),
            exact_states=exact_states,
            queries=(count.hull, count.witness, count.mesh),
        )

    def metrics(self, path: np.ndarray, *, bound: np.ndarray, resolution_rad: float) -> ClearanceMetrics:
        """The three labelled clearances of an (N, dof) path; ``bound`` (N,) is the planner's clearance bound
        at the waypoints (:meth:`hrieval.collision.checker.CollisionChecker.check`), metres."""
        pc = self.path(path, resolution_rad=resolution_rad)
        return clearance_metrics(
            person=pc.waypoints.person,
            static=pc.waypoints.static,
            bound=bound,
            person_segment_min=pc.segment_person_min,
            static_segment_min=pc.segment_static_min,
        )


class _HullFaces:
    """A convex hull's vertices and facets (mesh frame), with which facets are triangles of the mesh."""

    def __init__(self, hull: Any, mesh: trimesh.Trimesh) -> None:  # hull: a coal ConvexBase
        self.points = np.asarray(hull.points(), dtype=np.float64)
        self.last: dict[int, tuple[int, int]] = {}
        tri = np.array([[t[0], t[1], t[2]] for t in (hull.polygons(i) for i in range(hull.num_polygons))])
        index = {tuple(np.round(v, 12)): i for i, v in enumerate(np.asarray(mesh.vertices))}
        to_mesh = np.array([index.get(tuple(np.round(v, 12)), -1) for v in self.points])
        faces = {frozenset(f) for f in np.asarray(mesh.faces).tolist()}
        on = np.array([frozenset(to_mesh[t].tolist()) in faces and (to_mesh[t] >= 0).all() for t in tri], dtype=bool)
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
        self.slack = _ON_MESH_M / np.maximum(1e-9, np.sqrt(np.minimum(d11, d22)))

    def on_mesh(self, x: np.ndarray, key: int) -> bool:
        """Whether the point x (3,) on the hull (mesh frame) is a mesh vertex or on a mesh-triangle facet.

        The vertex and facet found last for ``key`` (the shape) are tried first: along a path the closest
        feature to a shape rarely changes."""
        vertex, facet = self.last.get(key, (0, 0))
        found, vertex, facet = _on_mesh(
            self.points,
            self.normal,
            self.offset,
            self.a,
            self.e1,
            self.e2,
            self.gram,
            self.slack,
            np.ascontiguousarray(x),
            _ON_MESH_M,
            vertex,
            facet,
        )
        self.last[key] = (vertex, facet)
        return bool(found)


def _mesh(coal: ModuleType, vertices: np.ndarray, faces: np.ndarray) -> Any:  # a coal.BVHModelOBBRSS
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(faces), len(vertices))
    bvh.addVertices(np.ascontiguousarray(vertices, dtype=np.float64))
    bvh.addTriangles(np.ascontiguousarray(faces, dtype=np.int64))
    bvh.endModel()
    return bvh


def _segment_mesh(coal: ModuleType, a: np.ndarray, b: np.ndarray) -> Any:
    """The segment a–b (world frame) as one triangle of width :data:`_SLIVER_M`."""
    d = b - a
    side = np.cross(d, [0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 * np.linalg.norm(d) else np.cross(d, [1.0, 0.0, 0.0])
    n = float(np.linalg.norm(side))
    side = np.array([_SLIVER_M, 0.0, 0.0]) if n == 0.0 else side / n * _SLIVER_M
    if not np.any(d):  # a point (a sphere's centre)
        b = a + np.array([0.0, _SLIVER_M, 0.0])
    return _mesh(coal, np.array([a, b, a + side]), np.array([[0, 1, 2]]))


def _box_mesh(coal: ModuleType, world_T_box: np.ndarray, half: np.ndarray) -> Any:
    """A box's 12 surface triangles in the world frame."""
    import trimesh

    box = trimesh.creation.box(extents=2 * half, transform=world_T_box)
    return _mesh(coal, np.asarray(box.vertices), np.asarray(box.faces))


def segment_samples(path: np.ndarray, resolution_rad: float) -> np.ndarray:
    """(M, dof) states strictly inside the segments, at most ``resolution_rad`` apart (L2)."""
    if len(path) < 2:
        return np.zeros((0, path.shape[1]))
    d = path[1:] - path[:-1]
    m = np.ceil(np.sqrt(np.einsum("ij,ij->i", d, d)) / resolution_rad).astype(np.int64)
    parts = [path[k] + np.outer(np.arange(1, mk) / mk, d[k]) for k, mk in enumerate(m) if mk > 1]
    return np.concatenate(parts) if parts else np.zeros((0, path.shape[1]))
