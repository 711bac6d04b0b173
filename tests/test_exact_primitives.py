"""``CollisionChecker(exact_primitives=True)``: in a world of analytic shapes, the spheres the distance grid
calls touching are measured exactly against the shapes, by states and by the certified motion check alike.

What must hold: nothing the grid alone calls free becomes a collision; every state it adds is free of the shapes
in the sphere model's exact geometry; the NumPy reference agrees with the kernel; a certified motion is free at
every state in between; a world with a mesh, or a perceived field, falls back to the grid alone."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hrieval.collision.checker import CollisionChecker
from hrieval.scene.shapes import Box, Mesh
from hrieval.scene.world import World, experiment_world


@pytest.fixture(scope="module")
def pair(ur3, ur3_spheres):
    world = experiment_world("E2")  # the table (a box), the person's capsules, the head's sphere
    return (
        world,
        CollisionChecker(ur3, ur3_spheres, world),
        CollisionChecker(ur3, ur3_spheres, world, exact_primitives=True),
    )


def test_exact_primitives_only_add_states_that_are_free_in_the_exact_sphere_model(pair, ur3):
    world, grid, exact = pair
    assert exact.exact_world and not grid.exact_world
    q = np.random.default_rng(1).uniform(ur3.lower, ur3.upper, (20000, 6))
    a, b = grid.check(q), exact.check(q)
    assert np.all(b.valid[a.valid])  # nothing free becomes a collision
    added = b.valid & ~a.valid
    assert added.sum() > 50  # the grid's error band holds real states
    assert exact.exact_free(q[added]).all()
    # Their clearance is the exact margin of the sphere model, not more than the exact distance of the spheres.
    centres = exact.sphere_centres_world(q[added])
    d = world.signed_distance(centres.reshape(-1, 3)).reshape(centres.shape[:2]) - exact.env_radii
    assert np.all(b.clearance[added] <= d.min(axis=1) + 1e-5)
    assert np.all(b.clearance[added] > 0.0)


def test_the_numpy_reference_agrees_with_the_kernel(pair, ur3):
    _, _, exact = pair
    q = np.random.default_rng(2).uniform(ur3.lower, ur3.upper, (5000, 6))
    a, b = exact.check(q), exact.check_reference(q)
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_allclose(a.clearance, b.clearance, atol=1e-5)


def test_certified_motions_are_free_at_every_state_in_between(pair, ur3):
    """Certified motions from states near the obstacles (half of them inside the grid's error band): every state in
    between keeps an exact sphere margin above the check's 2 mm (``min_margin``), not just above 0."""
    world, grid, exact = pair
    rng = np.random.default_rng(3)
    q = rng.uniform(ur3.lower, ur3.upper, (30000, 6))
    a, b = grid.check(q), exact.check(q)
    near = q[b.valid & ~a.valid][:200]
    start = np.concatenate([near, q[b.valid & a.valid][:200]])
    passed = passed_grid = 0
    for qa in start:
        d = rng.normal(size=6)
        qb = qa + d * (0.3 / np.linalg.norm(d))
        ok, _ = exact.check_motion(qa, qb)
        passed_grid += grid.check_motion(qa, qb)[0]
        if not ok:
            continue
        passed += 1
        dense = qa + np.linspace(0.0, 1.0, 400)[:, None] * (qb - qa)
        assert exact.check(dense).valid.all()
        centres = exact.sphere_centres_world(dense)
        margin = world.signed_distance(centres.reshape(-1, 3)).reshape(centres.shape[:2]) - exact.env_radii
        assert margin.min() > 0.002 - 1e-6
    assert passed >= passed_grid > 50  # the exact distances certify at least what the grid does


def test_a_state_millimetres_from_a_box_is_valid_only_with_exact_primitives(ur3, ur3_spheres):
    """A box whose face is 4 mm from the nearest sphere of the home state: the grid (error bound 1.3 cm) calls
    it touching, the exact distance does not."""
    home = np.array([0.0, -1.57, 1.2, -1.2, -1.57, 0.0])
    probe = CollisionChecker(ur3, ur3_spheres, World(()))
    centres, radii = probe.sphere_centres_world(home[None])[0], probe.env_radii
    top = int(np.argmax(centres[:, 2] + radii))  # the highest point of the robot
    face = float(centres[top, 2] + radii[top]) + 0.004
    box = Box("lid", np.array([centres[top, 0], centres[top, 1], face + 0.01]), np.array([0.05, 0.05, 0.01]))
    world = World((box,))
    grid = CollisionChecker(ur3, ur3_spheres, world)
    exact = CollisionChecker(ur3, ur3_spheres, world, exact_primitives=True)
    assert not grid.check(home[None]).valid[0]
    r = exact.check(home[None])
    assert r.valid[0] and 0.0 < r.clearance[0] <= 0.004 + 1e-6
    lowered = dataclasses.replace(box, center=box.center - np.array([0.0, 0.0, 0.006]))  # now 2 mm inside
    assert not CollisionChecker(ur3, ur3_spheres, World((lowered,)), exact_primitives=True).check(home[None]).valid[0]


def test_a_mesh_or_a_perceived_field_means_the_grid_alone(pair, ur3, ur3_spheres):
    tri = Mesh("m", np.array([[0.6, 0.6, 0.6], [0.7, 0.6, 0.6], [0.6, 0.7, 0.6]]), np.array([[0, 1, 2]]))
    world, grid, exact = pair
    with_mesh = CollisionChecker(ur3, ur3_spheres, World((*world.shapes, tri)), exact_primitives=True)
    assert not with_mesh.exact_world
    q = np.random.default_rng(4).uniform(ur3.lower, ur3.upper, (3000, 6))
    exact.set_dynamic_field(exact.field)  # a perceived field (here: the static one again)
    try:
        np.testing.assert_array_equal(exact.check(q).valid, grid.check(q).valid)
    finally:
        exact.set_dynamic_field(None)
    assert (exact.check(q).valid & ~grid.check(q).valid).any()


def test_the_scenario_field_is_a_boolean_and_part_of_the_identity():
    from hrieval.campaign.scenario import loads_scenario
    from hrieval.errors import CampaignError

    text = (
        "name: c\nrobot: ur3\ntable: false\nattached: []\nplanners: [RRTConnect]\n"
        "obstacles:\n  - {name: b, type: box, size: [0.2, 0.2, 0.2], position: [0.4, 0.0, 0.3]}\n"
        "experiments:\n  - name: A\n    person: none\n    queries:\n"
        "      - {name: q, start: {joints: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]},\n"
        "         goal: {joints: [0.5, -1.2, 1.2, -1.5708, -1.5708, 0.0]}}\n"
    )
    off = loads_scenario(text, check_reach=False)
    on = loads_scenario(text + "exact_primitives: true\n", check_reach=False)
    assert not off.exact_primitives and on.exact_primitives
    assert "exact_primitives" not in off.to_dict() and on.to_dict()["exact_primitives"] is True
    with pytest.raises(CampaignError, match="exact_primitives.*true or false|true or false.*exact_primitives"):
        loads_scenario(text + "exact_primitives: maybe\n", check_reach=False)


def test_a_motion_under_a_lid_is_certified_only_when_it_keeps_the_margin(ur3, ur3_spheres):
    """The base turns the arm under a small lid (6 cm) above its highest sphere. 6 mm of margin under it: the
    certified check passes and every state keeps > 2 mm; 1 mm: the check must see the narrowest point (a step
    across the lid would miss it) and refuse, though both ends are far from the lid."""
    home = np.array([0.0, -1.57, 1.2, -1.2, -1.57, 0.0])
    probe = CollisionChecker(ur3, ur3_spheres, World(()))
    centres, radii = probe.sphere_centres_world(home[None])[0], probe.env_radii
    top = int(np.argmax(centres[:, 2] + radii))
    qa, qb = home - np.array([0.45, 0, 0, 0, 0, 0]), home + np.array([0.75, 0, 0, 0, 0, 0])
    for gap, expect in ((0.006, True), (0.001, False)):
        face = float(centres[top, 2] + radii[top]) + gap
        lid = Box("lid", np.array([centres[top, 0], centres[top, 1], face + 0.01]), np.array([0.03, 0.03, 0.01]))
        world = World((lid,))
        exact = CollisionChecker(ur3, ur3_spheres, world, exact_primitives=True)
        assert exact.check(np.stack([qa, qb])).valid.all()
        ok, states = exact.check_motion(qa, qb)
        assert ok is expect, (gap, states)
        if ok:
            dense = qa + np.linspace(0.0, 1.0, 600)[:, None] * (qb - qa)
            c = exact.sphere_centres_world(dense)
            margin = world.signed_distance(c.reshape(-1, 3)).reshape(c.shape[:2]) - exact.env_radii
            assert margin.min() > 0.002 - 1e-6


def test_the_kernel_distance_of_every_shape_kind_is_the_shapes_signed_distance():
    """Boxes and cylinders at random orientations, spheres, capsules: the compiled exact distance equals the
    NumPy SDF of :mod:`hrieval.scene.shapes` at points inside, near and far."""
    from scipy.spatial.transform import Rotation

    from hrieval.collision.kernel import exact_world_distance
    from hrieval.collision.layout import primitive_table
    from hrieval.scene.shapes import Capsule, Cylinder, Sphere

    rng = np.random.default_rng(7)
    for k in range(20):
        rot = Rotation.random(random_state=k).as_matrix()
        c = rng.uniform(-0.3, 0.3, 3)
        shape = (
            Box("b", c, rng.uniform(0.01, 0.2, 3), rot),
            Cylinder("c", c, float(rng.uniform(0.01, 0.1)), float(rng.uniform(0.02, 0.4)), rot),
            Sphere("s", c, float(rng.uniform(0.01, 0.2))),
            Capsule("k", c, c + rng.uniform(-0.2, 0.2, 3), float(rng.uniform(0.01, 0.1))),
        )[k % 4]
        kinds, rows = primitive_table((shape,))
        pts = c + rng.normal(scale=0.2, size=(300, 3))
        got = np.array([exact_world_distance(x, y, z, kinds, rows) for x, y, z in pts])
        np.testing.assert_allclose(got, shape.signed_distance(pts), atol=1e-12, err_msg=type(shape).__name__)
