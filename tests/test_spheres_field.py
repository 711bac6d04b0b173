"""Conservative geometry: spheres and capsules contain the meshes; grid lookups are lower bounds."""

from __future__ import annotations

import numpy as np
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from hrieval.robot.spheres import fit_capsules, fit_spheres, geometry_mesh, robot_spheres
from hrieval.scene.field import GridSpec, grid_from_sdf
from hrieval.scene.shapes import Box, Capsule, signed_distance


def _surface_points(mesh, n=4000, seed=0):
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return np.vstack([pts, mesh.vertices])


def test_spheres_contain_every_link_surface(ur3, ur3_spheres):
    fine = ur3_spheres.fine
    body = np.array(fine.body)
    for link, geoms in ur3.collision.items():
        pts = _surface_points(trimesh.util.concatenate([geometry_mesh(g) for g in geoms]))
        c, r = fine.center[body == link], fine.radius[body == link]
        d = np.linalg.norm(pts[:, None] - c[None], axis=2) - r[None]
        assert d.min(axis=1).max() <= 1e-9, link


def test_spheres_and_capsules_contain_the_phone(ur3_spheres):
    phone = ur3_spheres.attached[0]
    box = trimesh.creation.box(extents=phone.size)
    box.apply_transform(phone.link_T_box)
    pts = _surface_points(box)
    body = np.array(ur3_spheres.fine.body)
    c, r = ur3_spheres.fine.center[body == "phone"], ur3_spheres.fine.radius[body == "phone"]
    assert (np.linalg.norm(pts[:, None] - c[None], axis=2) - r).min(axis=1).max() <= 1e-9
    k = ur3_spheres.bodies.index("phone")
    sel = ur3_spheres.capsule_body == k
    caps = [
        Capsule("c", a, b, rr)
        for a, b, rr in zip(
            ur3_spheres.capsule_a[sel], ur3_spheres.capsule_b[sel], ur3_spheres.capsule_radius[sel], strict=True
        )
    ]
    assert signed_distance(tuple(caps), pts).max() <= 1e-9


def test_capsules_contain_every_link_surface(ur3, ur3_spheres):
    for k, name in enumerate(ur3_spheres.bodies):
        if name not in ur3.collision:
            continue
        mesh = trimesh.util.concatenate([geometry_mesh(g) for g in ur3.collision[name]])
        sel = ur3_spheres.capsule_body == k
        caps = tuple(
            Capsule("c", a, b, r)
            for a, b, r in zip(
                ur3_spheres.capsule_a[sel], ur3_spheres.capsule_b[sel], ur3_spheres.capsule_radius[sel], strict=True
            )
        )
        assert signed_distance(caps, _surface_points(mesh)).max() <= 1e-9, name


def test_sphere_fit_of_a_box_is_conservative_and_tight():
    box = trimesh.creation.box(extents=(0.3, 0.09, 0.09))
    c, r = fit_spheres(np.asarray(box.vertices), np.asarray(box.faces))
    pts = _surface_points(box)
    assert (np.linalg.norm(pts[:, None] - c[None], axis=2) - r).min(axis=1).max() <= 1e-9
    assert r.max() <= 0.5 * 0.09 + 0.015 + 1e-9  # the bulge target


def test_capsule_fit_of_a_cylinder_hugs_it():
    cyl = trimesh.creation.cylinder(radius=0.04, height=0.3, sections=48)
    caps = fit_capsules(np.asarray(cyl.vertices), np.asarray(cyl.faces))
    assert len(caps) == 1 and 0.04 <= caps[0][2] <= 0.05


def test_sphere_cache_round_trip(ur3, tmp_path, monkeypatch):
    monkeypatch.setenv("HRIEVAL_CACHE", str(tmp_path))
    a = robot_spheres(ur3)  # no phone: not a fit shipped with hrieval (data/spheres), so it is fitted and cached
    assert list((tmp_path / "spheres").glob("*.npz"))
    b = robot_spheres(ur3)
    np.testing.assert_array_equal(a.fine.center, b.fine.center)
    np.testing.assert_array_equal(a.capsule_radius, b.capsule_radius)
    assert a.body_pairs.tolist() == b.body_pairs.tolist()


_SHAPES = (
    Capsule("arm", np.array([0.1, 0.0, 0.2]), np.array([0.5, 0.1, 0.3]), 0.05),
    Box("box", np.array([-0.2, 0.2, 0.1]), np.array([0.1, 0.05, 0.1])),
)
_SPEC = GridSpec.covering(np.array([-0.5, -0.5, -0.2]), np.array([0.7, 0.5, 0.6]), 0.02)
_GRID = grid_from_sdf(_SPEC, lambda p: signed_distance(_SHAPES, p))


@settings(max_examples=200, deadline=None)
@given(st.tuples(st.floats(-0.5, 0.7), st.floats(-0.5, 0.5), st.floats(-0.2, 0.6)))
def test_grid_lookup_is_within_its_error_bound(p):
    p = np.array([p])
    exact = signed_distance(_SHAPES, p)[0]
    looked = _GRID.lookup(p)[0]
    assert looked - _GRID.error_bound <= exact + 1e-6  # a lower bound after subtracting the bound
    assert abs(looked - exact) <= _GRID.error_bound + 1e-6


def test_grid_gradient_matches_finite_differences_of_the_sdf():
    """The sampled field's central differences (cell spacing) agree with the SDF's own gradient at the cell
    centres (central differences 1e-5 m apart): the grid samples the SDF where its cells are, axes in order."""
    v = _GRID.values.astype(np.float64)
    grid_grad = np.stack(np.gradient(v, _SPEC.resolution), axis=-1)[5:-5, 5:-5, 5:-5].reshape(-1, 3)
    centres = _SPEC.centers().reshape(*_SPEC.shape, 3)[5:-5, 5:-5, 5:-5].reshape(-1, 3)
    eps = 1e-5
    sdf_grad = np.stack(
        [
            (signed_distance(_SHAPES, centres + eps * e) - signed_distance(_SHAPES, centres - eps * e)) / (2 * eps)
            for e in np.eye(3)
        ],
        axis=1,
    )
    err = np.linalg.norm(grid_grad - sdf_grad, axis=1)
    assert np.median(err) < 0.01 and np.quantile(err, 0.9) < 0.05  # off only at kinks (medial axis, edges)
    assert abs(np.median(np.linalg.norm(grid_grad, axis=1)) - 1.0) < 0.02  # a distance field: unit gradient
