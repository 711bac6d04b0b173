"""The world check's sphere clusters skip look-ups, never change a result (validity, clearance, and the
discrete and certified motions built on them), and are off where their bound does not hold (a perceived
field)."""

from __future__ import annotations

import numpy as np
import pytest

from hrieval.collision.checker import CollisionChecker
from hrieval.collision.layout import world_clusters
from hrieval.robot.model import load_robot
from hrieval.robot.spheres import phone_at_tool0, robot_spheres
from hrieval.scene.field import DistanceGrid
from hrieval.scene.world import experiment_world


@pytest.fixture(scope="module")
def ur3():
    model = load_robot("ur3")
    return model, robot_spheres(model, attached=(phone_at_tool0(),))


def _boundary_states(checker: CollisionChecker, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random states and states on lines between a valid and an invalid one (near contact, world and self)."""
    m = checker.model
    q = rng.uniform(m.lower, m.upper, (4 * n, m.dof))
    ok = checker.check(q).valid
    good, bad = q[ok], q[~ok]
    k = min(len(good), len(bad), n)
    t = np.linspace(0.0, 1.0, 16)[None, :, None]
    line = good[:k, None, :] + (bad[:k, None, :] - good[:k, None, :]) * t
    return np.ascontiguousarray(np.vstack([q, line.reshape(-1, m.dof)]))


@pytest.mark.parametrize("posture", ["E1", "E2", "E3"])
@pytest.mark.parametrize("exact", [False, True])
def test_clusters_give_the_same_validity_and_clearance(ur3, posture, exact):
    model, spheres = ur3
    world = experiment_world(posture)
    on = CollisionChecker(model, spheres, world, exact_primitives=exact)
    off = CollisionChecker(model, spheres, world, exact_primitives=exact, sphere_clusters=False)
    q = _boundary_states(on, np.random.default_rng(7), 300)
    a, b = on.check(q), off.check(q)
    assert 0.2 < a.valid.mean() < 0.8  # both kinds of state, many near contact
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_array_equal(a.clearance, b.clearance)  # bit for bit: the same minimum
    # the planner's check (validity alone: clusters skip regardless of clearance)
    one = np.array([on.valid_one(np.ascontiguousarray(x)) for x in q[:400]])
    np.testing.assert_array_equal(one, b.valid[:400])


@pytest.mark.parametrize("posture", ["E2", "E3"])
def test_clusters_give_the_same_certified_motions(ur3, posture):
    model, spheres = ur3
    world = experiment_world(posture)
    on = CollisionChecker(model, spheres, world)
    off = CollisionChecker(model, spheres, world, sphere_clusters=False)
    rng = np.random.default_rng(11)
    q = rng.uniform(model.lower, model.upper, (6000, model.dof))
    free = q[on.check(q).valid]
    assert len(free) >= 600
    results = {True: [], False: []}
    for i in range(300):
        a = np.ascontiguousarray(free[i])
        d = rng.normal(size=model.dof)
        # short motions (a planner's 0.5 rad) and long ones to another free state
        b = np.ascontiguousarray(a + 0.5 * d / np.linalg.norm(d) if i % 2 else free[i + 300])
        for flag, checker in ((True, on), (False, off)):
            results[flag].append(checker.motion_free(a, b))
            results[flag].append(checker.segment_valid(a, b, 1.0 / 0.154))
    assert results[True] == results[False]  # (free, states checked) of every motion
    free_count = sum(ok for ok, _ in results[True][::2])
    assert 30 < free_count < 270  # both outcomes occur


def test_a_perceived_field_is_checked_sphere_by_sphere(ur3):
    """A perceived field is 'far' outside the map (no distance function): the cluster bound does not hold, so
    the checker looks every sphere up; the same results as without clusters."""
    model, spheres = ur3
    world = experiment_world("E2")
    on = CollisionChecker(model, spheres, world)
    off = CollisionChecker(model, spheres, world, sphere_clusters=False)
    values = np.full(on.spec.shape, 10.0, dtype=np.float32)  # far everywhere ...
    i, j, k = (s // 2 for s in on.spec.shape)
    values[i - 3 : i + 3, j - 3 : j + 3, k : k + 6] = -0.01  # ... but one occupied box, no distance around it
    field = DistanceGrid(on.spec, values)
    for c in (on, off):
        c.set_dynamic_field(field)
    q = _boundary_states(off, np.random.default_rng(5), 300)
    a, b = on.check(q), off.check(q)
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_array_equal(a.clearance, b.clearance)
    touched = off.check(q).valid != CollisionChecker(model, spheres, world).check(q).valid
    assert touched.any()  # the box is in reach: some states collide with it only


def test_cluster_bound_covers_its_spheres():
    """A cluster's bound: its farthest sphere's distance from the centre (grid units x h) plus that sphere's
    margin, plus the two look-ups' rounding (h sqrt(3)) and 1e-6 m; clusters never span two frames."""
    centres = np.random.default_rng(0).normal(size=(6, 3)) * 3.0
    wc = world_clusters(np.array([0, 0, 0, 1, 1, 1]), centres, np.full(6, 0.05), 0.015, size=2)
    assert len(wc.link) == 4 and set(wc.sphere_cluster[:3]) != set(wc.sphere_cluster[3:])  # never across frames
    for g in range(len(wc.link)):
        members = centres[wc.sphere_cluster == g]
        far = np.linalg.norm(members - wc.center[g], axis=1).max() * 0.015 + 0.05
        assert wc.bound[g] == pytest.approx(far + 0.015 * np.sqrt(3.0) + 1e-6)


def test_static_grid_is_a_distance_function_between_cells():
    """The bound needs |G(a) - G(b)| <= |a - b| between any two cell centres of a static grid."""
    model = load_robot("ur3")
    checker = CollisionChecker(model, robot_spheres(model, attached=(phone_at_tool0(),)), experiment_world("E2"))
    g = checker.field.values
    h = checker.spec.resolution
    rng = np.random.default_rng(1)
    a = rng.integers(0, g.shape, (200_000, 3))
    b = np.clip(a + rng.integers(-6, 7, a.shape), 0, np.asarray(g.shape) - 1)
    lhs = np.abs(g[tuple(a.T)].astype(float) - g[tuple(b.T)].astype(float))
    rhs = np.linalg.norm((a - b) * h, axis=1)
    assert np.all(lhs <= rhs + 1e-6)


def test_a_perceived_field_has_no_horizons_between_the_states_of_a_certified_motion(ur3):
    """A world sphere's horizon (how far an earlier state certified it) assumes a distance function; a perceived
    field is none at the map's edge, so while one is set every sphere is looked up at every state of a certified
    motion (``horizons`` off in the packed arrays, on again when the field is removed). A perceived box with no
    distance around it: every motion between two valid states through a state that touches only the box is
    rejected, and looking every sphere up never accepts a motion that horizons would reject."""
    from hrieval.collision import kernel

    model, spheres = ur3
    c = CollisionChecker(model, spheres, experiment_world("E2"))
    static = CollisionChecker(model, spheres, experiment_world("E2"))
    assert kernel.unpacked_fields(*c.kernel_args())["horizons"][0] == 1.0
    values = np.full(c.spec.shape, 10.0, dtype=np.float32)
    i, j, k = (s // 2 + 16 for s in c.spec.shape)  # a box 24 cm from the grid's centre (the base) on each axis
    values[i - 4 : i + 4, j - 4 : j + 4, k - 4 : k + 4] = -0.01
    c.set_dynamic_field(DistanceGrid(c.spec, values))
    fields = kernel.unpacked_fields(*c.kernel_args())
    assert fields["horizons"][0] == 0.0
    with_horizons = kernel.pack({**fields, "horizons": np.ones(1)})
    rng = np.random.default_rng(8)
    q = rng.uniform(model.lower, model.upper, (60000, model.dof))
    touching = q[~c.check(q).valid & static.check(q).valid][:400]  # touch the box and nothing else
    crossing = 0
    for x in touching:
        d = rng.normal(size=model.dof)
        d *= rng.uniform(0.2, 0.8) / np.linalg.norm(d)
        a, b = np.ascontiguousarray(x - d), np.ascontiguousarray(x + d)
        ends = np.stack([a, b])
        if not (np.all((ends >= model.lower) & (ends <= model.upper)) and c.check(ends).valid.all()):
            continue
        crossing += 1
        assert not c.motion_free(a, b)[0], "a certified motion through a perceived box"
        jump = 2.0 * c.field.error_bound
        assert not kernel.check_motion(a, b, 0.002, 1.0, jump, *with_horizons, c.field.values.ravel())[0]
    assert crossing >= 10, crossing
    c.set_dynamic_field(None)
    assert kernel.unpacked_fields(*c.kernel_args())["horizons"][0] == 1.0
