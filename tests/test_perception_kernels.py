"""The compiled kernels against plain references: the EDT against scipy, the DDA against dense sampling of
the ray, the rasteriser and the analytic casts against closed-form depths."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from hrieval.errors import PerceptionError
from hrieval.perception import kernels
from hrieval.perception.camera import CameraModel, look_at
from hrieval.perception.distance import CheckerLink, DistanceField
from hrieval.perception.render import SceneRenderer
from hrieval.scene.field import GridSpec
from hrieval.scene.shapes import Box, Capsule, Cylinder, Sphere


@pytest.mark.parametrize("seed", range(6))
def test_signed_distance_matches_scipy_edt(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(int(v) for v in rng.integers(5, 40, size=3))
    occ = (rng.random(shape) < rng.choice([0.001, 0.01, 0.1])).astype(np.uint8)
    occ[tuple(rng.integers(0, s) for s in shape)] = 1
    out = np.empty(shape, np.float32)
    h = 0.02
    n = kernels.signed_distance(occ, h, np.float32(10.0), out)
    ref = h * ndimage.distance_transform_edt(occ == 0) - h / 2
    ref[occ == 1] = -h / 2
    assert n == occ.sum()
    np.testing.assert_allclose(out, ref, atol=1e-6)


def test_signed_distance_is_far_without_obstacles_and_1_lipschitz():
    field = DistanceField(GridSpec((0, 0, 0), (12, 9, 7), 0.05), far_m=3.0)
    occ = np.zeros(12 * 9 * 7, np.uint8)
    assert field.update(occ) == 0 and np.all(field.values == 3.0)
    occ[(5 * 9 + 4) * 7 + 3] = 1
    field.update(occ)
    for axis in range(3):
        assert np.abs(np.diff(field.values, axis=axis)).max() <= 0.05 + 1e-6


def _dda_cells(eye, end, spec):
    flags = np.zeros(int(np.prod(spec.shape)), np.uint8)
    kernels.trace_free(
        np.asarray(eye, float), np.asarray([end], float), np.array([False]), 1,
        np.asarray(spec.origin, float), spec.resolution, np.asarray(spec.shape, np.int64), flags,
    )  # fmt: skip
    return set(np.flatnonzero(flags).tolist())


def test_dda_visits_exactly_the_cells_the_segment_crosses():
    spec = GridSpec((0.0, 0.0, 0.0), (20, 18, 16), 0.1)
    rng = np.random.default_rng(1)
    lo, hi = np.asarray(spec.origin) - 0.05, np.asarray(spec.upper) + 0.05
    nx, ny, nz = spec.shape
    for _ in range(20):
        eye = rng.uniform(lo - 1.0, hi + 1.0)
        end = rng.uniform(lo + 0.01, hi - 0.01)
        got = _dda_cells(eye, end, spec)
        t = np.linspace(0, 1, 8001)[:, None]
        pts = eye + t * (end - eye)
        inside = np.all((pts > lo + 1e-9) & (pts < hi - 1e-9), axis=1)
        ijk = np.floor((pts[inside] - spec.origin) / spec.resolution + 0.5).astype(int)
        ref = set(((ijk[:, 0] * ny + ijk[:, 1]) * nz + ijk[:, 2]).tolist())
        # Dense sampling can miss a cell the segment only clips at a corner; it never invents one.
        assert ref <= got
        assert len(got - ref) <= 2


def _camera(eye=(0.0, -2.0, 0.5), target=(0.0, 0.0, 0.5)) -> CameraModel:
    return CameraModel.azure_kinect("NFOV_2X2BINNED", world_T_cam=look_at(np.array(eye), np.array(target)))


def _ray_sphere_depth(cam, c, r):
    rays = cam.world_rays()
    o = cam.eye
    a = (rays * rays).sum(1)
    b = 2 * rays @ (o - c)
    cc = (o - c) @ (o - c) - r * r
    disc = b * b - 4 * a * cc
    t = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    return t.reshape(cam.shape)


def test_analytic_sphere_capsule_and_box_depths():
    cam = _camera()
    c, r = np.array([0.1, 0.0, 0.45]), 0.2
    z = SceneRenderer(cam).render(None, (Sphere("s", c, r),))
    ref = _ray_sphere_depth(cam, c, r)
    both = np.isfinite(z) & np.isfinite(ref)
    assert both.sum() > 1000 and np.abs(z[both] - ref[both]).max() < 1e-5
    assert (np.isfinite(z) != np.isfinite(ref)).sum() < 0.01 * both.sum()
    # A zero-length capsule is the same sphere.
    zc = SceneRenderer(cam).render(None, (Capsule("c", c, c.copy(), r),))
    np.testing.assert_allclose(zc[both], z[both], atol=1e-5)
    # The front face of an axis-aligned box seen head-on is at y = -0.1: depth 1.9 everywhere on it.
    zb = SceneRenderer(cam).render(None, (Box("b", np.array([0.0, 0.0, 0.5]), np.array([0.1, 0.1, 0.1])),))
    hit = np.isfinite(zb)
    assert hit.sum() > 500 and np.allclose(zb[hit], 1.9, atol=1e-5)


def test_shapes_the_renderer_cannot_draw_are_refused():
    """A cylinder was drawn as a sphere of its radius (and a mesh raised AttributeError): both are refused."""
    cam = _camera()
    cyl = Cylinder("cyl", np.array([0.0, 0.0, 0.5]), 0.05, 0.3)
    with pytest.raises(PerceptionError, match=r"cannot render shape 'cyl' \(Cylinder\); accepted: capsules"):
        SceneRenderer(cam).render(None, (cyl,))
    with pytest.raises(PerceptionError, match="Cylinder"):
        SceneRenderer(cam, static_shapes=(cyl,))


def test_rasterised_mesh_matches_ray_cast_sphere():
    import trimesh

    cam = _camera()
    c, r = np.array([0.0, 0.0, 0.5]), 0.2
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=r)
    V = (np.asarray(mesh.vertices) + c - cam.eye) @ cam.world_T_cam[:3, :3]
    zbuf = np.full(cam.shape, np.inf, np.float32)
    intr = cam.intrinsics
    kernels.raster_triangles(V, np.asarray(mesh.faces, np.int32), intr.fx, intr.fy, intr.cx, intr.cy, 0.05, zbuf)
    ref = _ray_sphere_depth(cam, c, r)
    both = np.isfinite(zbuf) & np.isfinite(ref)
    # The faceted sphere lies inside the true one by about a millimetre (more at grazing rays on the rim).
    err = np.abs(zbuf[both] - ref[both])
    assert both.sum() > 1000 and np.median(err) < 1.5e-3 and err.max() < 5e-3


def test_checker_link_resampling_is_a_lower_bound():
    """A map at 2 cm handed to a 1.5 cm checker grid never reports more than the true distance."""
    from _perception_util import checker

    chk = checker(resolution=0.015)
    spec = GridSpec((-0.3, -0.3, 0.05), (30, 30, 20), 0.02)
    link = CheckerLink(chk, spec)
    assert not link.aligned
    occ = np.zeros(spec.shape, np.uint8)
    occ[15, 15, 10] = 1
    field = DistanceField(spec)
    field.update(occ.reshape(-1))
    link.publish(field)
    o = np.asarray(spec.origin) + np.array([15, 15, 10]) * 0.02
    pts = o + np.random.default_rng(0).uniform(-0.25, 0.25, size=(2000, 3))
    pts = pts[(pts[:, 2] > 0.05) & (pts[:, 2] < 0.4)]
    got = chk.field.lookup(pts)
    true = np.linalg.norm(pts - o, axis=1) - 0.01  # the field's convention: centre distance - h/2
    cells = np.rint((pts - np.asarray(chk.spec.origin)) / chk.spec.resolution)
    snapped = np.asarray(chk.spec.origin) + cells * chk.spec.resolution
    true_at_cell = np.linalg.norm(snapped - o, axis=1) - 0.01
    assert np.all(got <= true_at_cell + 1e-5)
    assert np.median(true - got) < 0.03
    link.clear()
