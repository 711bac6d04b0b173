"""Exact clearance of a path on the real meshes (coal), to the person and to the static scene, per plan.

What a plan's clearance metrics need (SPEC §2): for every final waypoint, the exact distance from the moving
robot links (their collision meshes) and the attached phone to the person's shapes and, separately, to the
static scene (the table and any other shape that is not the person); and the minimum of both over the path's
segments as well, not just at its waypoints.

Exact means the coal distance between the link's mesh (a ``BVHModelOBBRSS``) and the world shape. A mesh
query costs 0.1–10 ms, so each state is resolved by bounds that coal's fast queries give, in this order:

1. **Sphere bound** (vectorised over all states): for each (body, shape) pair, the smallest exact signed
   distance of the body's covering spheres to the shape minus their radius, a lower bound of the pair's
   distance. Pairs are visited in increasing bound; the visit stops when the bound reaches the best exact
   distance found so far.
2. **Convex hull** (GJK, ~5 µs): the distance to the body's convex hull is a lower bound of the distance to
   its mesh; a pair whose hull distance is not below the best is skipped.
3. **Witness on the mesh**: the hull's closest point is tested against the mesh (a point query, tens of µs);
   if it lies on the mesh, the mesh distance equals the hull distance (both are attained there), else the
   mesh distance itself is computed (the slow query, only where the hull bridges a concavity).

Segments: each segment between consecutive waypoints is sampled at the motion-check resolution
(``resolution_rad``, joint-space L2; the states at fractions i/m of the segment, m = ceil(|Δq| / resolution)),
and a sample is resolved exactly only if its sphere bound is below the current path minimum of its category
— elsewhere it cannot lower the minimum. Means are over the waypoints (SPEC §2), minima over waypoints and
samples.

The result equals coal's mesh distance for every pair (the tests compare with a plain coal computation to
1 mm); bodies of ``clearance_ignore`` (links that only spin about the first joint) and links that never
move do not count, as in :class:`hrieval.collision.checker.CollisionChecker`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrieval.collision.exact import _coal, _segment_frame, _transform
from hrieval.metrics.clearance import ClearanceMetrics, clearance_metrics
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import RobotSpheres, _geometry_mesh, static_links
from hrieval.scene.person import person_shapes
from hrieval.scene.shapes import Box, Capsule, Sphere
from hrieval.scene.world import World

#: Names of the person's shapes (:func:`hrieval.scene.person.body_shapes`; the same in every posture).
PERSON_SHAPE_NAMES = frozenset(s.name for s in person_shapes("E1"))

#: A hull witness this close to the mesh (m) lies on it: the mesh distance is the hull distance.
_ON_MESH_M = 1e-7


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
        return np.minimum(self.person, self.static)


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
    """coal queries: (hull distances, witness point tests, full mesh distances)."""


class _Counter:
    __slots__ = ("hull", "mesh", "witness")

    def __init__(self) -> None:
        self.hull = self.witness = self.mesh = 0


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
        self._bodies: list[tuple[str, int, object | None, object, np.ndarray]] = []
        body_spheres: list[np.ndarray] = []
        for link, geoms in model.collision.items():
            li = model.link_index(link)
            if li in fixed or li in ignored:
                continue
            for g in geoms:
                mesh = _geometry_mesh(g)
                bvh = coal.BVHModelOBBRSS()
                bvh.beginModel(len(mesh.faces), len(mesh.vertices))
                bvh.addVertices(np.ascontiguousarray(mesh.vertices, dtype=np.float64))
                bvh.addTriangles(np.ascontiguousarray(mesh.faces, dtype=np.int64))
                bvh.endModel()
                bvh.buildConvexHull(True, "Qt")
                self._bodies.append((link, li, bvh, bvh.convex, np.eye(4)))
                body_spheres.append(np.flatnonzero(np.asarray(fine.body) == link))
        for a in spheres.attached:
            li = model.link_index(a.link)
            if li in ignored:
                continue
            self._bodies.append((a.name, li, None, coal.Box(*a.size), np.asarray(a.link_T_box, dtype=np.float64)))
            body_spheres.append(np.flatnonzero(np.asarray(fine.body) == a.name))
        for (name, *_), idx in zip(self._bodies, body_spheres, strict=True):
            if len(idx) == 0:  # pragma: no cover - robot_spheres covers every body with geometry
                raise ValueError(f"body {name} has no covering sphere")
        # Spheres sorted by body, for one reduceat per shape.
        order = np.concatenate(body_spheres)
        self._sphere_link = fine.link[order]
        self._sphere_centre = fine.center[order]
        self._sphere_radius = fine.radius[order]
        self._starts = np.cumsum([0] + [len(i) for i in body_spheres[:-1]])
        self._links = sorted({int(li) for li in self._sphere_link} | {b[1] for b in self._bodies})
        self._kin = Kinematics(model, [model.link_names[i] for i in self._links])
        self._world: list[tuple[object, object, object]] = []  # shape, coal geometry, transform
        person_idx, static_idx = [], []
        for s in world.shapes:
            if isinstance(s, Capsule):
                geom = coal.Capsule(float(s.radius), float(np.linalg.norm(s.b - s.a)))
                T = _segment_frame(np.asarray(s.a), np.asarray(s.b))
            elif isinstance(s, Box):
                geom = coal.Box(*(2 * np.asarray(s.half_extents, dtype=float)))
                T = np.eye(4)
                T[:3, :3] = s.rotation
                T[:3, 3] = s.center
            elif isinstance(s, Sphere):  # see ExactChecker: coal's BVH-vs-Sphere is wrong, a point capsule is right
                geom = coal.Capsule(float(s.radius), 0.0)
                T = np.eye(4)
                T[:3, 3] = s.center
            else:  # pragma: no cover - World holds only these
                continue
            (person_idx if s.name in person else static_idx).append(len(self._world))
            self._world.append((s, geom, _transform(coal, T)))
        self._categories = (np.array(person_idx, dtype=np.int64), np.array(static_idx, dtype=np.int64))
        self._point = coal.Capsule(0.0, 0.0)

    @property
    def bodies(self) -> tuple[str, ...]:
        """Names of the bodies that count for clearance."""
        return tuple(b[0] for b in self._bodies)

    # -- bounds -------------------------------------------------------------------------------------------
    def _poses(self, q: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        R, p = self._kin.forward(q)
        return {i: (np.transpose(R[i], (2, 1, 0)), p[i].T) for i in self._links}  # (N, 3, 3) row-major, (N, 3)

    def _sphere_bounds(self, poses, n: int) -> np.ndarray:
        """(N, B, W) lower bound of each (body, shape) distance from the covering spheres."""
        centres = np.empty((n, len(self._sphere_radius), 3))
        for li in np.unique(self._sphere_link):
            sel = np.flatnonzero(self._sphere_link == li)
            R, p = poses[int(li)]
            centres[:, sel] = np.einsum("nij,sj->nsi", R, self._sphere_centre[sel]) + p[:, None, :]
        flat = centres.reshape(-1, 3)
        out = np.empty((n, len(self._bodies), len(self._world)))
        for w, (shape, _, _) in enumerate(self._world):
            d = shape.signed_distance(flat).reshape(n, -1) - self._sphere_radius
            out[:, :, w] = np.minimum.reduceat(d, self._starts, axis=1)
        return out

    # -- exact --------------------------------------------------------------------------------------------
    def _pair(self, b: int, tf, w: int, best: float, count: _Counter) -> float:
        """Exact distance of body b (at tf) to world shape w, or a value >= ``best`` if it is not below it."""
        coal = self._coal
        _, _, mesh, hull, _ = self._bodies[b]
        _, wgeom, wtf = self._world[w]
        res = coal.DistanceResult()
        count.hull += 1
        h = coal.distance(hull, tf, wgeom, wtf, coal.DistanceRequest(), res)
        if mesh is None:
            return h  # a primitive (the phone's box): exact already
        if h >= best:
            return h
        if h > 0.0:
            count.witness += 1
            ptf = coal.Transform3s(np.eye(3), np.asarray(res.getNearestPoint1()))
            on = coal.distance(mesh, tf, self._point, ptf, coal.DistanceRequest(), coal.DistanceResult())
            if on <= _ON_MESH_M:
                return h
        count.mesh += 1
        return coal.distance(mesh, tf, wgeom, wtf, coal.DistanceRequest(), coal.DistanceResult())

    def _state(self, poses, n: int, lb: np.ndarray, thresholds: tuple[float, float], count: _Counter):
        """Exact (person, static) distance of state n, each resolved only below its threshold."""
        coal = self._coal
        tfs: dict[int, object] = {}
        out = []
        for cat, thr in zip(self._categories, thresholds, strict=True):
            if len(cat) == 0:
                out.append(math.inf)
                continue
            bounds = lb[:, cat]  # (B, Wc)
            order = np.argsort(bounds, axis=None)
            best = thr
            for k in order:
                b, wc = divmod(int(k), len(cat))
                if bounds[b, wc] >= best:
                    break
                if b not in tfs:
                    li, T = self._bodies[b][1], self._bodies[b][4]
                    R, p = poses[li]
                    M = np.eye(4)
                    M[:3, :3], M[:3, 3] = R[n], p[n]
                    tfs[b] = _transform(coal, M @ T)
                best = min(best, self._pair(b, tfs[b], int(cat[wc]), best, count))
            out.append(best)
        return out

    def states(self, q: np.ndarray) -> StateClearance:
        """Exact person and static-scene distances of joint states q (N, dof)."""
        q = self.model.check_joint_array(q)
        poses = self._poses(q)
        lb = self._sphere_bounds(poses, len(q))
        count = _Counter()
        vals = np.array([self._state(poses, n, lb[n], (math.inf, math.inf), count) for n in range(len(q))])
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
        vals = np.array([self._state(poses, n, lb[n], (math.inf, math.inf), count) for n in range(len(path))])
        vals = vals.reshape(len(path), 2)
        way = StateClearance(person=vals[:, 0].copy(), static=vals[:, 1].copy())
        exact_states = len(path)
        samples = _segment_samples(path, resolution_rad)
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
            for n in need[np.argsort(cat_lb[need].min(axis=1))]:
                thr = (min(mins[0], seg[0]), min(mins[1], seg[1]))
                if cat_lb[n, 0] >= thr[0] and cat_lb[n, 1] >= thr[1]:
                    continue
                exact_states += 1
                d = self._state(sposes, int(n), slb[n], thr, count)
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


def _segment_samples(path: np.ndarray, resolution_rad: float) -> np.ndarray:
    """(M, dof) states strictly inside the segments, at most ``resolution_rad`` apart (L2)."""
    if len(path) < 2:
        return np.zeros((0, path.shape[1]))
    d = path[1:] - path[:-1]
    m = np.ceil(np.sqrt(np.einsum("ij,ij->i", d, d)) / resolution_rad).astype(np.int64)
    parts = [path[k] + np.outer(np.arange(1, mk) / mk, d[k]) for k, mk in enumerate(m) if mk > 1]
    return np.concatenate(parts) if parts else np.zeros((0, path.shape[1]))
