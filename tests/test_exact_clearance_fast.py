"""The fast exact clearance (best-first pairs, batched first step, compiled bounds) gives the plain answer.

Each test compares a shortcut of :mod:`hrieval.collision.clearance` with the computation it replaces: the
minimum over *every* (body, shape) pair with plain coal, the dense minimum over every segment sample, coal
without the preset bound, NumPy's kinematics and sample formula, trimesh's meshes.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

coal = pytest.importorskip("coal")

from _coal_reference import bvh as coal_bvh  # noqa: E402
from _coal_reference import moving_bodies  # noqa: E402
from hrieval.collision.checker import CollisionChecker  # noqa: E402
from hrieval.collision.clearance import PERSON_SHAPE_NAMES, ExactClearance, segment_samples  # noqa: E402
from hrieval.collision.clearance_bounds import link_poses  # noqa: E402
from hrieval.collision.clearance_geometry import distance_below, mesh_facets  # noqa: E402
from hrieval.robot.kinematics import Kinematics  # noqa: E402
from hrieval.scene.shapes import Box, Capsule, Sphere  # noqa: E402
from hrieval.scene.world import experiment_world  # noqa: E402


def _sliver(a: np.ndarray, b: np.ndarray):
    """The segment a–b as one coal triangle 1e-9 m wide (coal's mesh-vs-capsule query is slow)."""
    d = b - a
    side = np.cross(d, [0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 * np.linalg.norm(d) else np.cross(d, [1.0, 0.0, 0.0])
    side = np.array([1e-9, 0.0, 0.0]) if not np.any(side) else side / np.linalg.norm(side) * 1e-9
    if not np.any(d):
        b = a + np.array([0.0, 1e-9, 0.0])
    return coal_bvh(coal, np.array([a, b, a + side]), np.array([[0, 1, 2]]))


class BruteForce:
    """Every moving body against every shape with plain coal: link meshes as BVHs (trimesh), capsules and
    spheres as their axis (minus the radius), boxes as their 12 triangles, the phone as a coal.Box."""

    def __init__(self, model, spheres, world, *, ignore):
        import trimesh

        self.model = model
        self.kin = Kinematics(model)
        self.bodies = moving_bodies(coal, model, spheres, ignore=ignore)  # (link index, geometry, link_T_geom)
        self.shapes = []  # (name, mesh geometry, its offset, primitive, its pose)
        for s in world.shapes:
            if isinstance(s, Capsule | Sphere):
                a, b = (s.a, s.b) if isinstance(s, Capsule) else (s.center, s.center)
                a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
                T = np.eye(4)
                z = b - a
                n = np.linalg.norm(z)
                z = np.array([0.0, 0.0, 1.0]) if n < 1e-12 else z / n
                x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
                x /= np.linalg.norm(x)
                T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
                T[:3, 3] = (a + b) / 2
                prim = coal.Capsule(float(s.radius), float(n))
                self.shapes.append((s.name, _sliver(a, b), float(s.radius), prim, T))
            else:
                assert isinstance(s, Box)
                box = trimesh.creation.box(extents=2 * np.asarray(s.half_extents))
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = s.rotation, s.center
                box.apply_transform(T)
                prim = coal.Box(*(2 * np.asarray(s.half_extents, dtype=float)))
                self.shapes.append((s.name, coal_bvh(coal, box.vertices, box.faces), 0.0, prim, T))

    def distance(self, q: np.ndarray, names: set[str]) -> float:
        poses = self.kin.poses(q[None], self.model.link_names)[0]
        best = math.inf
        identity = coal.Transform3s()
        for li, geom, T in self.bodies:
            M = poses[li] @ T
            tf = coal.Transform3s(M[:3, :3].copy(), M[:3, 3].copy())
            for name, form, offset, prim, S in self.shapes:
                if name not in names:
                    continue
                if isinstance(geom, coal.Box):
                    stf = coal.Transform3s(S[:3, :3].copy(), S[:3, 3].copy())
                    d = coal.distance(geom, tf, prim, stf, coal.DistanceRequest(), coal.DistanceResult())
                else:
                    d = coal.distance(geom, tf, form, identity, coal.DistanceRequest(), coal.DistanceResult()) - offset
                best = min(best, d)
        return best


@pytest.fixture(scope="module", params=["E2", "E3"])
def scene(request, ur3, ur3_spheres):
    world = experiment_world(request.param)
    checker = CollisionChecker(ur3, ur3_spheres, world)
    exact = ExactClearance(ur3, ur3_spheres, world, clearance_ignore=checker.clearance_ignore)
    return world, checker, exact


def _states(checker, model, n: int, seed: int) -> np.ndarray:
    """Valid random states: half of them the ones nearest the scene (where most pairs compete)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(model.lower, model.upper, (3000, model.dof))
    r = checker.check(q)
    q, c = q[r.valid], r.clearance[r.valid]
    return np.vstack([q[np.argsort(c)][: n // 2], q[: n - n // 2]])


def test_states_equal_the_minimum_over_every_pair_with_plain_coal(scene, ur3, ur3_spheres):
    """Best-first resolution, pruning and the batched first step find the same minimum as trying every pair
    (to 1e-6 m: a hull distance found on the mesh is GJK's figure, the mesh distance coal's triangles')."""
    world, checker, exact = scene
    ref = BruteForce(ur3, ur3_spheres, world, ignore=checker.clearance_ignore)
    person = {s.name for s in world.shapes if s.name in PERSON_SHAPE_NAMES}
    static = {s.name for s in world.shapes} - person
    q = _states(checker, ur3, 40, seed=11)
    ours = exact.states(q)
    for k in range(len(q)):
        assert ours.person[k] == pytest.approx(ref.distance(q[k], person), abs=1e-6)
        assert ours.static[k] == pytest.approx(ref.distance(q[k], static), abs=1e-6)


def test_path_minima_equal_the_dense_minima_over_many_paths(scene, ur3):
    """The samples skipped by the sphere bound and the separation bound cannot lower the minimum of a free
    path (the checker's model is conservative: a free path is free in exact geometry)."""
    world, checker, exact = scene
    rng = np.random.default_rng(3)
    tried = 0
    for q0 in _states(checker, ur3, 200, seed=5):
        d = rng.normal(size=6)
        path = np.clip(q0 + np.outer(np.arange(4.0), 0.2 * d / np.linalg.norm(d)), ur3.lower, ur3.upper)
        res = float(rng.choice([0.03, 0.077]))
        if not checker.check(np.vstack([path, segment_samples(path, res)])).valid.all():
            continue
        tried += 1
        pc = exact.path(path, resolution_rad=res)
        dense = exact.states(np.vstack([path, segment_samples(path, res)]))
        assert min(pc.waypoints.person.min(), pc.segment_person_min) == dense.person.min()
        assert min(pc.waypoints.static.min(), pc.segment_static_min) == dense.static.min()
        assert np.array_equal(pc.waypoints.person, dense.person[: len(path)])
        assert np.array_equal(pc.waypoints.static, dense.static[: len(path)])
        if tried == 20:
            break
    assert tried == 20


def test_a_preset_bound_leaves_coal_mesh_distances_unchanged(scene, ur3, ur3_spheres):
    """coal's BVH traversal started from a bound returns the plain distance below it (what the exact
    clearance's mesh distances rely on, :func:`distance_below`), and something at or above the bound otherwise."""
    world, checker, _ = scene
    ref = BruteForce(ur3, ur3_spheres, world, ignore=checker.clearance_ignore)
    q = _states(checker, ur3, 30, seed=8)
    identity = coal.Transform3s()
    request, result = coal.DistanceRequest(), coal.DistanceResult()  # reused, as the exact clearance does
    checked = 0
    for n in range(len(q)):
        poses = ref.kin.poses(q[n][None], ur3.link_names)[0]
        for li, bvh, T in ref.bodies:
            if isinstance(bvh, coal.Box):
                continue
            M = poses[li] @ T
            tf = coal.Transform3s(M[:3, :3].copy(), M[:3, 3].copy())
            for _, form, _, _, _ in ref.shapes:
                plain = coal.distance(bvh, tf, form, identity, coal.DistanceRequest(), coal.DistanceResult())
                for best in (math.inf, plain + 0.01, plain + 1e-6, plain - 0.01):
                    got = distance_below(coal, bvh, tf, form, identity, best, request, result)
                    if plain < best:
                        assert got == plain
                    else:
                        assert got >= best - 1e-15
                    checked += 1
    assert checked > 1000


def test_compiled_link_poses_repeat_kinematics_bit_for_bit(ur3):
    kin = Kinematics(ur3)
    table = kin.step_table()
    assert table is not None
    wanted = np.arange(len(ur3.link_names), dtype=np.int64)
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 33, 100):
        q = rng.uniform(ur3.lower, ur3.upper, (n, ur3.dof))
        R, p = kin.forward(q)
        qT = np.ascontiguousarray(q.T)
        cos = np.array([np.cos(qT[j]) for j in range(ur3.dof)])
        sin = np.array([np.sin(qT[j]) for j in range(ur3.dof)])
        keys = ("index", "parent", "joint", "code", "axis_sign", "has_perm", "perm", "sign", "trans", "trans_mask")
        rot, pos = link_poses(cos, sin, *(getattr(table, k) for k in keys), table.root, table.links, wanted)
        for li in R:
            assert np.array_equal(rot[li], np.transpose(R[li], (2, 1, 0)))
            assert np.array_equal(pos[li], p[li].T)


def test_segment_samples_are_the_numpy_expression_bit_for_bit():
    rng = np.random.default_rng(1)
    for _ in range(300):
        path = rng.normal(size=(int(rng.integers(1, 7)), 6)) * rng.choice([0.01, 0.3, 2.0])
        if len(path) > 2:
            path[2] = path[1]  # a zero-length segment
        res = float(rng.choice([0.01, 0.077, 0.5]))
        got = segment_samples(path, res)
        if len(path) < 2:
            assert got.shape == (0, 6)
            continue
        d = path[1:] - path[:-1]
        m = np.ceil(np.sqrt(np.einsum("ij,ij->i", d, d)) / res).astype(np.int64)
        parts = [path[k] + np.outer(np.arange(1, mk) / mk, d[k]) for k, mk in enumerate(m) if mk > 1]
        want = np.concatenate(parts) if parts else np.zeros((0, 6))
        assert got.shape == want.shape and np.array_equal(got, want)


def test_mesh_facets_are_the_hull_facets_that_are_mesh_triangles(ur3):
    """The vectorised matching equals the plain one (sets of vertex indices) on every UR3 link."""
    from hrieval.robot.meshes import geometry_arrays

    for geoms in ur3.collision.values():
        for g in geoms:
            vertices, faces = geometry_arrays(g)
            points = coal.StdVec_Vec3s()
            points.extend(vertices)
            hull = coal.Convex.convexHull(points, True, "Qt")
            pts = np.asarray(hull.points())
            tri = np.array([[t[0], t[1], t[2]] for t in map(hull.polygons, range(hull.num_polygons))])
            index = {tuple(np.round(v, 12) + 0.0): i for i, v in enumerate(vertices)}
            to_mesh = [index.get(tuple(np.round(v, 12) + 0.0), -1) for v in pts]
            mesh_faces = {frozenset(f) for f in faces.tolist()}
            want = [min(to_mesh[k] for k in t) >= 0 and frozenset(to_mesh[k] for k in t) in mesh_faces for t in tri]
            assert mesh_facets(pts, tri, vertices, faces).tolist() == want
            assert any(want)


def test_cached_meshes_equal_trimesh_and_a_warm_process_does_not_import_it(ur3, tmp_path, monkeypatch):
    from hrieval.robot.meshes import geometry_arrays
    from hrieval.robot.spheres import geometry_mesh

    monkeypatch.setenv("HRIEVAL_CACHE", str(tmp_path))
    for geoms in ur3.collision.values():
        for g in geoms:
            mesh = geometry_mesh(g)
            for _ in range(2):  # built, then read back
                v, f = geometry_arrays(g)
                assert np.array_equal(v, np.asarray(mesh.vertices)) and v.dtype == np.float64
                assert np.array_equal(f, np.asarray(mesh.faces)) and f.dtype == np.int64
    assert len(list((tmp_path / "meshes").glob("*.npz"))) == sum(len(g) for g in ur3.collision.values())
    probe = (
        "import os, sys\n"
        "from hrieval.planning.experiment import setup_experiment\n"
        "from hrieval.collision.clearance import ExactClearance\n"
        "s = setup_experiment('E2')\n"
        "os.environ['HRIEVAL_CACHE'] = sys.argv[1]\n"
        "before = 'trimesh' in sys.modules\n"
        "e = ExactClearance(s.model, s.spheres, s.world, clearance_ignore=s.checker.clearance_ignore)\n"
        "e.path(s.queries[0].start[None].repeat(2, axis=0), resolution_rad=0.05)\n"
        "print(before, 'trimesh' in sys.modules)\n"
    )
    run = [sys.executable, "-c", probe, str(tmp_path)]
    subprocess.run(run, capture_output=True, text=True, check=True)  # warms the table's box too
    warm = subprocess.run(run, capture_output=True, text=True, check=True)
    assert warm.stdout.split()[-2:] == ["False", "False"]
