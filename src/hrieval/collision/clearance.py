"""Exact clearance of a path on the real meshes (coal), to the person and to the static scene, per plan.

What a plan's clearance metrics need (docs/metrics.md §1): for every final waypoint, the exact distance from the moving
robot links (their collision meshes) and the attached phone to the person's shapes and, separately, to the
static scene (the table and any other shape that is not the person); and the minimum of both over the path's
segments as well, not just at its waypoints.

Exact means the coal distance between the link's mesh (a ``BVHModelOBBRSS``) and the world shape. coal's
mesh-vs-primitive query costs 0.1–30 ms (its traversal bounds the primitive by a box), so a shape is given to
coal as a mesh too: a capsule or sphere as its axis segment (a one-triangle mesh of width 1e-9 m) with the
radius subtracted, d(mesh, capsule) = d(mesh, segment) − r; a box as its 12 surface triangles (the same
distance outside the box). Mesh-vs-mesh costs 10–50 µs. Each state and category (person, static scene) is
resolved best first over lower bounds:

1. **Candidate pairs** (one compiled call for all states, :func:`clearance_bounds.candidates`): per (body,
   shape) pair the largest of the covering-sphere bound (the spheres' exact signed distance to the shape
   minus their radius), the bounding-sphere bound and the gap along one separating axis of a box enclosing
   the body; pairs whose bound reaches an upper bound of the category's distance are left out, the rest
   sorted by bound.
2. **Convex hull** (GJK against the primitive, ~1 µs): the distance to the body's convex hull, a tighter
   lower bound of the distance to its mesh.
3. **Witness on the mesh**: if the hull's closest point is a mesh vertex, or lies on a hull facet that is a
   mesh triangle (within :data:`ON_MESH_M`), the mesh attains the hull distance and that is the mesh
   distance (true for nearly every pair with the table, whose closest point is a vertex).
4. **Mesh** distance (mesh vs the shape's mesh form above; the BVH built on first use, its traversal started
   from the best distance found) for a pair whose hull distance is the smallest bound left.

The pair with the smallest bound is refined one step at a time until the smallest bound is an exact distance
(or reaches the cutoff): only pairs that can still be the minimum cost a coal query. The first step — the
best-bounded pair's hull distance and witness — is taken for all states in one batch.

Segments: each segment between consecutive waypoints is sampled at the motion-check resolution
(``resolution_rad``, joint-space L2; the states at fractions i/m of the segment, m = ceil(|Δq| / resolution)),
and a sample is resolved exactly only if its bound — here also the gap along a separating axis of the body's
convex hull — is below the waypoints' minimum of its category: elsewhere it cannot lower the minimum. Means
are over the waypoints (docs/metrics.md §1), minima over waypoints and samples.

The result equals coal's mesh distance for every pair (the tests compare with a plain coal computation to
1 mm); bodies of ``clearance_ignore`` (links that only spin about the first joint) and links that never
move do not count, as in :class:`hrieval.collision.checker.CollisionChecker`.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrieval.collision.clearance_bounds import candidates, segment_states, shape_table, step_poses
from hrieval.collision.clearance_bounds import on_mesh as _on_mesh
from hrieval.collision.clearance_geometry import (
    ON_MESH_M,
    HullFaces,
    box_corners,
    box_mesh,
    bvh_mesh,
    convex_hull,
    distance_below,
    enclosing_box,
    hull_arrays,
    segment_mesh,
)
from hrieval.collision.exact import _coal, _segment_frame, _transform
from hrieval.errors import SceneError
from hrieval.metrics.clearance import ClearanceMetrics, clearance_metrics
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.meshes import geometry_arrays
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import RobotSpheres, static_links
from hrieval.scene.person import person_shapes
from hrieval.scene.shapes import Box, Capsule, Shape, Sphere
from hrieval.scene.world import World

#: The poses of links at N states: link index -> its (N, 3, 3) rotations and (N, 3) positions.
Poses = dict[int, tuple[np.ndarray, np.ndarray]]
#: coal transforms of bodies at states: (state, body) -> coal.Transform3s (coal ships no types).
Transforms = dict[tuple[int, int], Any]
#: A best-first heap of hull distances whose witness is yet to be tested: (distance, body, shape, witness (3,)).
Pending = list[tuple[float, int, int, np.ndarray]]

#: Names of the person's shapes (:func:`hrieval.scene.person.body_shapes`; the same in every posture).
PERSON_SHAPE_NAMES = frozenset(s.name for s in person_shapes("E1"))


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


@dataclass(frozen=True)
class _Frames:
    """World poses of the links that carry spheres or bodies, at N states."""

    rot: np.ndarray
    """(L, N, 3, 3) rotations, links in :attr:`ExactClearance._links` order."""
    pos: np.ndarray
    """(L, N, 3) positions."""
    poses: Poses
    """Link index → its (N, 3, 3) rotations and (N, 3) positions (views of the above)."""


@dataclass(frozen=True)
class _Candidates:
    """Per state (rows lo … lo + n of a :class:`_Frames`) and category, the pairs that can attain its distance
    (:func:`hrieval.collision.clearance_bounds.candidates`)."""

    lo: int
    keys: np.ndarray
    """(K,) int64 pair keys ``body * W + shape``, sorted by bound within a state and category."""
    lbs: np.ndarray
    """(K + 1,) float64 their sphere bounds, then +inf."""
    offsets: np.ndarray
    """(n, 3) int64: state i's category-c pairs are ``offsets[i, c]:offsets[i, c + 1]``."""
    cat_min: np.ndarray
    """(n, 2) smallest bound per state and category (+inf: no pair below the cutoff)."""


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
        body_spheres, bounding = self._add_bodies(spheres, clearance_ignore)
        self._sphere_layout(spheres, body_spheres, bounding)
        self._add_world(world, person)
        self._identity = coal.Transform3s()
        self._req, self._res = coal.DistanceRequest(), coal.DistanceResult()  # reused: requests are read-only
        self._bvh: dict[int, object] = {}
        self._hull_layout()

    def _add_bodies(
        self, spheres: RobotSpheres, clearance_ignore: tuple[str, ...]
    ) -> tuple[list[np.ndarray], list[tuple[np.ndarray, float]]]:
        """The bodies that count (:attr:`_bodies`, :attr:`_faces`): every mesh of a moving, not ignored link
        and the attached boxes; per body the indices of its covering spheres and its bounding sphere."""
        coal, model = self._coal, self.model
        fixed = static_links(model)
        ignored = {model.link_index(n) for n in clearance_ignore}
        fine = spheres.fine
        #: per body: name, link index, mesh (vertices, triangles; None for a primitive), hull (or the primitive),
        #: link_T_geom
        self._bodies: list[tuple[str, int, tuple[np.ndarray, np.ndarray] | None, Any, np.ndarray]] = []
        body_spheres: list[np.ndarray] = []
        self._faces: list[HullFaces | None] = []
        bounding: list[tuple[np.ndarray, float]] = []  # per body: bounding sphere (link frame)
        for link, geoms in model.collision.items():
            li = model.link_index(link)
            if li in fixed or li in ignored:
                continue
            for g in geoms:
                vertices, faces = geometry_arrays(g)
                hull = convex_hull(coal, vertices)
                self._bodies.append((link, li, (vertices, faces), hull, np.eye(4)))
                self._faces.append(HullFaces(hull, vertices, faces))
                c = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
                bounding.append((c, float(np.linalg.norm(vertices - c, axis=1).max())))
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
        return body_spheres, bounding

    def _sphere_layout(
        self, spheres: RobotSpheres, body_spheres: list[np.ndarray], bounding: list[tuple[np.ndarray, float]]
    ) -> None:
        """The bounds' arrays: covering spheres sorted by body, the bodies' bounding spheres, the links that
        carry either (their slots in the link poses) and the compiled forward pass over them."""
        model, fine = self.model, spheres.fine
        self._identity_T = [bool(np.array_equal(b[4], np.eye(4))) for b in self._bodies]
        order = np.concatenate(body_spheres)
        self._sphere_link = fine.link[order]
        self._sphere_centre = fine.center[order]
        self._sphere_radius = fine.radius[order]
        self._starts = np.cumsum([0] + [len(i) for i in body_spheres[:-1]]).astype(np.int64)
        self._links = sorted({int(li) for li in self._sphere_link} | {b[1] for b in self._bodies})
        slot = {li: k for k, li in enumerate(self._links)}
        self._sphere_slot = np.array([slot[int(li)] for li in self._sphere_link], dtype=np.int64)
        self._body_slot = np.array([slot[b[1]] for b in self._bodies], dtype=np.int64)
        self._body_centre = np.array([c for c, _ in bounding])
        self._body_radius = np.array([r for _, r in bounding])
        self._kin = Kinematics(model, [model.link_names[i] for i in self._links])
        self._steps = self._kin.step_table()
        self._link_array = np.array(self._links, dtype=np.int64)

    def _add_world(self, world: World, person: frozenset[str]) -> None:
        """The world's shapes (:attr:`_world`) as coal primitives and mesh forms, their table for the bounds
        and their category (0: the person's, 1: the static scene)."""
        #: per shape: the shape, its coal primitive, the primitive's pose, its mesh form (world frame), the
        #: distance to subtract from the mesh form's (a capsule's radius)
        self._world: list[tuple[Shape, Any, Any, Any, float]] = []  # coal objects (untyped)
        person_idx: list[int] = []
        static_idx: list[int] = []
        for s in world.shapes:
            coal_form = _coal_shape(self._coal, s)
            if coal_form is None:
                raise SceneError(
                    f"exact clearance: shape {s.name!r} is a {type(s).__name__}; it measures the distance to boxes, "
                    "capsules and spheres only (exact_clearance_supports(world) says whether a world qualifies; "
                    "check other worlds with hrieval.collision.exact.ExactChecker)"
                )
            geom, T, form, offset = coal_form
            (person_idx if s.name in person else static_idx).append(len(self._world))
            self._world.append((s, geom, _transform(self._coal, T), form, offset))
        self._shape_kind, self._shape_par = shape_table([w[0] for w in self._world])
        self._categories = (np.array(person_idx, dtype=np.int64), np.array(static_idx, dtype=np.int64))
        self._shape_cat = np.ones(len(self._world), dtype=np.int64)
        self._shape_cat[self._categories[0]] = 0
        self._has_category = (len(person_idx) > 0, len(static_idx) > 0)
        self._geoms, self._places = [w[1] for w in self._world], [w[2] for w in self._world]

    def _hull_layout(self) -> None:
        """The bodies' hulls for coal, and for the compiled bounds and witness test: hull vertices (a box's
        corners), mesh-triangle facets, enclosing boxes, and the witness hints per (body, shape)."""
        self._hulls = [b[3] for b in self._bodies]
        self._primitive = np.array([b[2] is None for b in self._bodies])
        corners = [None if b[2] is not None else box_corners(b[3], b[4]) for b in self._bodies]
        self._hull_arrays = hull_arrays(self._faces, corners)
        starts = self._point_start = np.ascontiguousarray(self._hull_arrays[2][:, 0])
        self._body_box = np.array(
            [enclosing_box(self._hull_arrays[0][a:z]) for a, z in zip(starts[:-1], starts[1:], strict=True)]
        )
        self._one_item = np.zeros((1, 3), dtype=np.int64)
        self._hints = np.full((len(self._bodies), len(self._world), 2), -1, dtype=np.int64)

    @property
    def bodies(self) -> tuple[str, ...]:
        """Names of the bodies that count for clearance."""
        return tuple(b[0] for b in self._bodies)

    # -- bounds -------------------------------------------------------------------------------------------
    def _frames(self, q: np.ndarray) -> _Frames:
        rot, pos = step_poses(self._kin, self._steps, q, self._link_array)
        return _Frames(rot, pos, {li: (rot[k], pos[k]) for k, li in enumerate(self._links)})

    def _candidates(self, frames: _Frames, lo: int, hi: int, caps: tuple[float, float]) -> _Candidates:
        """The candidate pairs of states lo … hi of ``frames`` below ``caps`` (person, static)."""
        keys, lbs, offsets, cat_min = candidates(
            frames.rot,
            frames.pos,
            lo,
            hi,
            self._sphere_slot,
            self._sphere_centre,
            self._sphere_radius,
            self._starts,
            self._body_slot,
            self._body_centre,
            self._body_radius,
            self._body_box,
            self._hull_arrays[0],
            self._point_start,
            self._shape_kind,
            self._shape_par,
            self._shape_cat,
            np.array(caps, dtype=np.float64),
        )
        return _Candidates(lo, keys, lbs, offsets, cat_min)

    # -- exact --------------------------------------------------------------------------------------------
    def _transform(self, poses: Poses, n: int, b: int) -> Any:  # a coal.Transform3s
        li, T = self._bodies[b][1], self._bodies[b][4]
        R, p = poses[li]
        if self._identity_T[b]:
            return self._coal.Transform3s(R[n], p[n])
        return self._coal.Transform3s(R[n] @ T[:3, :3], R[n] @ T[:3, 3] + p[n])

    def _on_mesh(self, frames: _Frames, item: np.ndarray, xw: np.ndarray) -> np.ndarray:
        """(K,) whether the hull witnesses xw[k] (K, 3) of (body, shape, state) item[k] lie on the mesh
        (:func:`hrieval.collision.clearance_bounds.on_mesh`)."""
        points, facets, start = self._hull_arrays
        on: np.ndarray = _on_mesh(
            points, facets, start, item, xw, self._body_slot, frames.rot, frames.pos, ON_MESH_M, self._hints
        )
        return on

    def _resolve(
        self, frames: _Frames, cand: _Candidates, rows: np.ndarray, caps: tuple[float, float], count: _Counter
    ) -> np.ndarray:
        """(len(rows), 2) exact (person, static) distances of the candidate states ``rows``; a category's value
        is exact where it is below ``caps[c]``, else some value >= ``caps[c]`` (+inf: no shape of the kind).

        Best first per state and category: of the pairs not yet resolved, the one with the smallest lower
        bound is refined — a sphere bound by coal's hull distance, a hull distance by the witness test and,
        if the witness is not on the mesh, by the mesh distance — until the smallest lower bound is an exact
        distance or reaches the cap. The first step (the best-bounded pair's hull distance and witness) is
        taken for all states at once; the states it does not settle continue in :meth:`_settle`."""
        out = np.empty((len(rows), 2))
        parts = []  # per category: (category, row in out, index of the first candidate)
        for c in (0, 1):
            out[:, c] = caps[c] if self._has_category[c] else math.inf
            if self._has_category[c]:
                first, last = cand.offsets[rows, c], cand.offsets[rows, c + 1]
                sel = np.flatnonzero((first < last) & (cand.lbs[first] < caps[c]))
                parts.append((np.full(len(sel), c), sel, first[sel]))
        if not parts or sum(len(x[1]) for x in parts) == 0:
            return out
        cat, sel, first = (np.concatenate(x) for x in zip(*parts, strict=True))
        state = rows[sel] + cand.lo
        body, shape = np.divmod(cand.keys[first], len(self._world))
        last = cand.offsets[rows[sel], cat + 1]
        next_lb = np.where(first + 1 < last, cand.lbs[first + 1], np.inf)  # lbs ends with +inf
        cap = np.array(caps)[cat]
        h, xs, tfs = self._hull_distances(frames, state, body, shape)  # the first pair's, all at once
        count.hull += len(sel)
        primitive = self._primitive[body]
        on = primitive.copy()
        tested = ~primitive & (h > 0.0) & (h < cap) & (h <= next_lb)
        test = np.flatnonzero(tested)
        if len(test):
            item = np.stack([body[test], shape[test], state[test]], axis=1)
            on[test] = self._on_mesh(frames, item, np.array(xs)[test])
            count.witness += int(on[test].sum())
        value = np.where(on, h, np.inf)  # exact distances found
        # a first pair whose hull witness is off the mesh but whose hull distance is the smallest bound: its mesh
        off = np.flatnonzero(tested & ~on)
        for k, n, b, w, c in zip(
            off.tolist(), state[off].tolist(), body[off].tolist(), shape[off].tolist(), cap[off].tolist(), strict=True
        ):
            value[k] = self._mesh_distance(b, w, tfs[n, b], c)
        count.mesh += len(off)
        done = (value < cap) & (value <= next_lb)  # exact, and no other pair's bound is below it
        out[sel[done], cat[done]] = value[done]
        for k in np.flatnonzero(~done & ~((h >= cap) & (next_lb >= cap))).tolist():
            c = int(cat[k])
            best = min(caps[c], float(value[k]))
            pending = [] if value[k] < np.inf or h[k] >= best else [(float(h[k]), int(body[k]), int(shape[k]), xs[k])]
            n = int(state[k])
            out[sel[k], c] = self._settle(frames, cand, n, int(first[k]) + 1, int(last[k]), pending, best, tfs, count)
        return out

    def _hull_distances(
        self, frames: _Frames, state: np.ndarray, body: np.ndarray, shape: np.ndarray
    ) -> tuple[np.ndarray, list[np.ndarray], Transforms]:
        """coal's distances (K,) of the hulls of body[k] at state[k] to shape[k], their witnesses on the hulls
        (world frame), and the transforms made for them (one per (state, body))."""
        coal, req, res = self._coal, self._req, self._res
        hulls, poses = self._hulls, frames.poses
        width = len(self._bodies)
        pose_key, pose_of = np.unique(state * width + body, return_inverse=True)  # one transform per (state, body)
        pose_key = pose_key.tolist()
        transforms = [self._transform(poses, k // width, k % width) for k in pose_key]
        tfs: Transforms = {(k // width, k % width): t for k, t in zip(pose_key, transforms, strict=True)}
        geoms, places = self._geoms, self._places
        hs, xs = [], []
        for t, b, w in zip(pose_of.tolist(), body.tolist(), shape.tolist(), strict=True):
            res.clear()
            hs.append(coal.distance(hulls[b], transforms[t], geoms[w], places[w], req, res))
            xs.append(res.getNearestPoint1())
        return np.array(hs), xs, tfs

    def _settle(
        self,
        frames: _Frames,
        cand: _Candidates,
        n: int,
        i: int,
        end: int,
        pending: Pending,
        best: float,
        tfs: Transforms,
        count: _Counter,
    ) -> float:
        """Best-first resolution of one state and category from candidate i on (:meth:`_resolve`), given the
        value found so far (``best``: exact, or the cap) and the heap of hull distances below it whose witness
        is yet to be tested, ``pending`` = [(h, body, shape, witness)]."""
        coal, req, res = self._coal, self._req, self._res
        world, keys, lbs = self._world, cand.keys, cand.lbs
        width = len(world)
        poses = frames.poses
        item = self._one_item  # one witness, in the batch's array layout
        while True:
            nb = lbs[i] if i < end else math.inf
            if pending and pending[0][0] <= nb:  # the smallest lower bound is a hull distance
                h, b, w, x = heapq.heappop(pending)
                if h >= best:
                    break
                if h > 0.0:
                    item[0, 0], item[0, 1], item[0, 2] = b, w, n
                    if self._on_mesh(frames, item, x[None])[0]:
                        count.witness += 1
                        best = h  # exact, and no other pair can be below it
                        break
                count.mesh += 1
                d = self._mesh_distance(b, w, tfs[n, b], best)
                if d < best:
                    best = d
                continue
            if nb >= best:
                break
            b, w = divmod(int(keys[i]), width)
            i += 1
            tf = tfs.get((n, b))
            if tf is None:
                tf = tfs[n, b] = self._transform(poses, n, b)
            count.hull += 1
            res.clear()
            h = coal.distance(self._hulls[b], tf, world[w][1], world[w][2], req, res)
            if h >= best:
                continue
            if self._primitive[b]:  # a primitive (the phone's box): the distance is exact
                best = h
            else:  # the mesh is no closer than its hull; resolve it when its hull distance is the smallest
                heapq.heappush(pending, (h, b, w, res.getNearestPoint1()))
        return best

    def _mesh_distance(self, b: int, w: int, tf: Any, best: float) -> float:
        """coal's distance of body b's mesh (at tf) to shape w's mesh form, minus the shape's offset: exact if
        below ``best``, else some value >= ``best`` (:func:`~hrieval.collision.clearance_geometry.distance_below`:
        the traversal starts from ``best``)."""
        _, _, form, offset = self._world[w][1:]
        bvh = self._mesh_bvh(b)
        return distance_below(self._coal, bvh, tf, form, self._identity, best + offset, self._req, self._res) - offset

    def _mesh_bvh(self, b: int) -> Any:  # a coal.BVHModelOBBRSS
        """Body b's mesh as a coal BVH, built on first use (most plans need the mesh of one or two links)."""
        bvh = self._bvh.get(b)
        mesh = self._bodies[b][2]
        if bvh is None and mesh is not None:
            bvh = self._bvh[b] = bvh_mesh(self._coal, *mesh)
        return bvh

    def states(self, q: np.ndarray) -> StateClearance:
        """Exact person and static-scene distances of joint states q (N, dof)."""
        q = self.model.check_joint_array(q)
        frames = self._frames(q)
        cand = self._candidates(frames, 0, len(q), (math.inf, math.inf))
        vals = self._resolve(frames, cand, np.arange(len(q)), (math.inf, math.inf), _Counter())
        return StateClearance(person=vals[:, 0].copy(), static=vals[:, 1].copy())

    def path(self, path: np.ndarray, *, resolution_rad: float) -> PathClearance:
        """Exact clearance of an (N, dof) path: per waypoint, and the minima over the segment samples.

        A sample is resolved (below the waypoints' minimum of a category) only if its sphere bound is below
        that minimum; elsewhere it cannot lower it.

        Args:
            path: (N, dof) float64 waypoints, rad, N >= 1.
            resolution_rad: joint-space (L2) spacing of the segment samples, rad (the motion-check
                resolution, ``longest_valid_segment_fraction`` × the space's extent).
        """
        path = self.model.check_joint_array(path)
        if not resolution_rad > 0:
            raise ValueError(f"resolution_rad must be positive; got {resolution_rad}")
        count = _Counter()
        samples = segment_samples(path, resolution_rad)
        n = len(path)
        frames = self._frames(np.concatenate([path, samples]) if len(samples) else path)
        cand = self._candidates(frames, 0, n, (math.inf, math.inf))
        vals = self._resolve(frames, cand, np.arange(n), (math.inf, math.inf), count)
        way = StateClearance(person=vals[:, 0].copy(), static=vals[:, 1].copy())
        exact_states = n
        seg = [math.inf, math.inf]
        if len(samples):
            mins = (float(np.min(way.person)), float(np.min(way.static)))
            scand = self._candidates(frames, n, n + len(samples), mins)
            need = np.flatnonzero((scand.cat_min < np.array(mins)[None]).any(axis=1))
            if len(need):
                exact_states += len(need)
                d = self._resolve(frames, scand, need, mins, count)
                seg = [float(d[:, c].min()) if d[:, c].min() < mins[c] else math.inf for c in (0, 1)]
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


EXACT_SHAPES = (Box, Capsule, Sphere)
"""The shape kinds :class:`ExactClearance` measures to (a world with a Cylinder or Mesh is refused)."""


def exact_clearance_supports(world: World) -> bool:
    """Whether :class:`ExactClearance` can measure ``world``: every shape a box, capsule or sphere."""
    return all(isinstance(s, EXACT_SHAPES) for s in world.shapes)


def _coal_shape(coal: Any, s: Shape) -> tuple[Any, np.ndarray, Any, float] | None:
    """A world shape for coal: its primitive, the primitive's pose (4, 4), its mesh form (world frame) and the
    distance to subtract from the mesh form's (a capsule's radius); None for a kind the clearance skips."""
    if isinstance(s, Capsule):
        end_a, end_b = np.asarray(s.a, dtype=np.float64), np.asarray(s.b, dtype=np.float64)
        geom = coal.Capsule(float(s.radius), float(np.linalg.norm(end_b - end_a)))
        return geom, _segment_frame(end_a, end_b), segment_mesh(coal, end_a, end_b), float(s.radius)
    if isinstance(s, Box):
        geom = coal.Box(*(2 * np.asarray(s.half_extents, dtype=float)))
        T = np.eye(4)
        T[:3, :3] = s.rotation
        T[:3, 3] = s.center
        return geom, T, box_mesh(coal, T, np.asarray(s.half_extents, dtype=np.float64)), 0.0
    if isinstance(s, Sphere):  # see ExactChecker: coal's BVH-vs-Sphere is wrong, a point capsule is right
        geom = coal.Capsule(float(s.radius), 0.0)
        T = np.eye(4)
        T[:3, 3] = s.center
        c = np.asarray(s.center, dtype=np.float64)
        return geom, T, segment_mesh(coal, c, c), float(s.radius)
    return None


def segment_samples(path: np.ndarray, resolution_rad: float) -> np.ndarray:
    """(M, dof) states strictly inside the segments, at most ``resolution_rad`` apart (L2): segment k's states
    ``path[k] + (i / m_k) (path[k + 1] − path[k])``, i = 1 … m_k − 1, m_k = ceil(|Δq_k| / resolution)."""
    if len(path) < 2:
        return np.zeros((0, path.shape[1]))
    d = path[1:] - path[:-1]
    m = np.ceil(np.sqrt(np.einsum("ij,ij->i", d, d)) / resolution_rad).astype(np.int64)
    return segment_states(np.ascontiguousarray(path, dtype=np.float64), m)
