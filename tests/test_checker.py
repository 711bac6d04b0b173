"""The batched checker: compiled kernel = NumPy reference; conservative against coal on the real meshes."""

from __future__ import annotations

import numpy as np
import pytest

from hrieval.collision.checker import CollisionChecker, first_joint_links
from hrieval.errors import RobotModelError
from hrieval.scene.field import DistanceGrid, grid_from_sdf
from hrieval.scene.shapes import Box
from hrieval.scene.world import experiment_world

#: Documented margin of the sphere model's clearance below coal's exact distance (docs/conventions.md):
#: sphere bulge <= 1.5 cm beyond a link's thickness (2 cm on the thin phone), plus the grid bound
#: h*sqrt(3)/2 = 1.3 cm at 1.5 cm, plus k-means spheres whose centres sit near the shell.
CLEARANCE_MARGIN_M = 0.065


@pytest.fixture(scope="module", params=["E1", "E2", "E3"])
def checker(request, ur3, ur3_spheres):
    return CollisionChecker(ur3, ur3_spheres, experiment_world(request.param))


def test_kernel_equals_numpy_reference(checker, ur3):
    q = np.random.default_rng(5).uniform(ur3.lower, ur3.upper, (5000, 6))
    a, b = checker.check(q), checker.check_reference(q)
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_allclose(a.clearance, b.clearance, atol=1e-5)
    assert 0.05 < a.valid.mean() < 0.6  # the random states are a real mix of valid and invalid


def test_clearance_is_zero_exactly_where_invalid(checker, ur3):
    r = checker.check(np.random.default_rng(6).uniform(ur3.lower, ur3.upper, (2000, 6)))
    assert np.all(r.clearance[~r.valid] == 0.0)
    assert np.all(r.clearance[r.valid] > 0.0)


def test_outside_joint_limits_is_invalid(checker, ur3):
    q = np.random.default_rng(8).uniform(ur3.lower, ur3.upper, (500, 6))
    ok = q[checker.check(q).valid][0]
    out = ok.copy()
    out[2] = ur3.upper[2] + 0.01  # the same state with the elbow just beyond its limit
    assert checker.check(np.stack([ok, out])).valid.tolist() == [True, False]


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_every_joint_limit_is_checked_by_check_and_check_motion(checker, ur3, side):
    """For every joint that has valid states at its limit: a state 1e-3 rad inside the limit is valid, the same
    state 1e-3 rad beyond it is not, and a motion to it is rejected (both bounds of the kernel's limit tests)."""
    rng = np.random.default_rng(9)
    q = rng.uniform(ur3.lower, ur3.upper, (4000, 6))
    tested = 0
    for j in range(ur3.dof):
        limit, inward = (ur3.lower[j], 1.0) if side == "lower" else (ur3.upper[j], -1.0)
        near = q.copy()
        near[:, j] = limit + inward * 1e-3
        ok = near[checker.check(near).valid]
        if not len(ok):  # the shoulder lift at +-pi lays the arm on the table: no valid state there
            continue
        tested += 1
        inside = ok[0]
        beyond = inside.copy()
        beyond[j] = limit - inward * 1e-3
        assert checker.check(np.stack([inside, beyond])).valid.tolist() == [True, False], (side, j)
        assert checker.check_reference(np.stack([inside, beyond])).valid.tolist() == [True, False], (side, j)
        assert not checker.check_motion(inside, beyond)[0], (side, j)
    assert tested >= 4


def test_rejects_wrong_shape(checker):
    with pytest.raises(RobotModelError, match="shape"):
        checker.check(np.zeros((4, 7)))


def test_all_valid_matches_check(checker, ur3):
    q = np.random.default_rng(7).uniform(ur3.lower, ur3.upper, (40, 6))
    assert checker.all_valid(q) == bool(checker.check(q).valid.all())
    good = np.tile(q[checker.check(q).valid][:1], (30, 1)) if checker.check(q).valid.any() else None
    if good is not None:
        assert checker.all_valid(good)


def test_shoulder_counts_for_validity_not_clearance(ur3):
    assert first_joint_links(ur3) == ("shoulder_link",)


def test_dynamic_field_obstacle_sets_the_expected_clearance(ur3, ur3_spheres):
    checker = CollisionChecker(ur3, ur3_spheres, experiment_world("E1"))
    home = np.array([[0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]])
    base = checker.check(home).clearance[0]
    # A box placed 5 cm beyond the phone's surface along tool0 z (towards the person).
    centres = checker.sphere_centres_world(home)[0]
    radii = checker.env_radii
    phone = np.array([b == "phone" for b in checker.env_bodies])
    front = centres[phone][:, 0].max() + radii[phone].max()
    box = Box("obstacle", np.array([front + 0.05 + 0.1, 0.0, centres[phone][:, 2].mean()]), np.array([0.1, 0.3, 0.3]))
    grid = grid_from_sdf(checker.spec, box.signed_distance)
    checker.set_dynamic_field(grid)
    near = checker.check(home).clearance[0]
    assert near < base
    # The sphere model reports at most 5 cm (and at least 5 cm - one grid bound - the sphere bulge).
    assert 0.05 - 2 * grid.error_bound - 0.03 <= near <= 0.05 + 1e-6
    checker.set_dynamic_field(None)
    assert checker.check(home).clearance[0] == pytest.approx(base)


def test_dynamic_field_must_match_the_spec(ur3, ur3_spheres):
    from hrieval.errors import SceneError
    from hrieval.scene.field import GridSpec

    checker = CollisionChecker(ur3, ur3_spheres, experiment_world("E1"))
    other = GridSpec((0.0, 0.0, 0.0), (2, 2, 2), 0.5)
    with pytest.raises(SceneError, match="different geometry"):
        checker.set_dynamic_field(DistanceGrid(other, np.zeros((2, 2, 2), dtype=np.float32)))


@pytest.mark.parametrize("posture", ["E1", "E2", "E3"])
def test_sphere_model_never_calls_a_contact_free(ur3, ur3_spheres, posture):
    """>= 10,000 random states per scene: every state the spheres call free is free for coal on the meshes."""
    from hrieval.collision.exact import ExactChecker

    world = experiment_world(posture)
    checker = CollisionChecker(ur3, ur3_spheres, world)
    exact = ExactChecker(ur3, ur3_spheres, world, clearance_ignore=checker.clearance_ignore)
    rng = np.random.default_rng(11)
    q = rng.uniform(ur3.lower, ur3.upper, (10_000, 6))
    free = checker.check(q).valid
    assert free.sum() > 500
    contact = exact.contact(q[free])
    assert not contact.contact.any(), f"spheres call {contact.contact.sum()} contact states free: {contact.body}"


def test_clearance_is_below_coal_within_the_documented_margin(ur3, ur3_spheres):
    from hrieval.collision.exact import ExactChecker

    world = experiment_world("E2")
    checker = CollisionChecker(ur3, ur3_spheres, world)
    exact = ExactChecker(ur3, ur3_spheres, world, clearance_ignore=checker.clearance_ignore)
    q = np.random.default_rng(12).uniform(ur3.lower, ur3.upper, (3000, 6))
    r = checker.check(q)
    q = q[r.valid][:150]
    ours = r.clearance[r.valid][:150]
    e = exact.check(q)
    assert np.all(ours <= e.distance + 1e-9)
    assert np.all(e.distance - ours <= CLEARANCE_MARGIN_M)


def _random_motions(checker, ur3, n, rng, *, length):
    """n pairs (a, b) of valid states about ``length`` apart (radians, Euclidean)."""
    out = []
    while len(out) < n:
        a = rng.uniform(ur3.lower, ur3.upper, (256, 6))
        a = a[checker.check(a).valid]
        d = rng.normal(size=a.shape)
        b = np.clip(a + length * d / np.linalg.norm(d, axis=1, keepdims=True), ur3.lower, ur3.upper)
        ok = checker.check(b).valid
        out += list(zip(a[ok], b[ok], strict=True))
    return out[:n]


@pytest.mark.parametrize("posture", ["E1", "E3"])
def test_certified_motion_is_free_between_its_states(posture, ur3, ur3_spheres):
    checker = CollisionChecker(ur3, ur3_spheres, experiment_world(posture))
    rng = np.random.default_rng(11)
    accepted = rejected_touching = 0
    t = np.linspace(0.0, 1.0, 400)[:, None]
    for a, b in _random_motions(checker, ur3, 300, rng, length=2.5):
        ok, states = checker.check_motion(a, b)
        dense = a + t * (b - a)
        free = checker.exact_free(dense)
        if ok:
            accepted += 1
            assert free.all(), "a certified motion touches the world or itself between its states"
        elif not free.all():
            rejected_touching += 1
        assert states >= 1
    assert accepted > 50 and rejected_touching > 10, (accepted, rejected_touching)  # both outcomes happen


@pytest.mark.parametrize("posture", ["E2", "E3"])
def test_certified_motion_keeps_every_state_in_between_valid_near_contact(posture, ur3, ur3_spheres):
    """The certified check's promise in its own model: every state of an accepted motion passes the state
    check, not only the states it measured. Motions start within 3 cm of the world or of the robot itself,
    where the bounds of how fast a sphere or a capsule pair can approach (``layout.axis_reach``) decide."""
    checker = CollisionChecker(ur3, ur3_spheres, experiment_world(posture))
    rng = np.random.default_rng(21)
    q = rng.uniform(ur3.lower, ur3.upper, (20000, 6))
    r = checker.check(q)
    near = q[r.valid & (r.clearance < 0.03)][:250]
    d = rng.normal(size=near.shape)
    ends = np.clip(
        near + rng.uniform(0.1, 1.0, (len(near), 1)) * d / np.linalg.norm(d, axis=1, keepdims=True),
        ur3.lower,
        ur3.upper,
    )
    t = np.linspace(0.0, 1.0, 1500)[:, None]
    accepted = rejected = 0
    for a, b in zip(near, ends, strict=True):
        if checker.check_motion(a, b)[0]:
            accepted += 1
            dense = a + t * (b - a)
            assert checker.check(dense).valid.all(), "a certified motion passes through a state the check rejects"
        else:
            rejected += 1
    assert accepted > 60 and rejected > 30, (accepted, rejected)


def test_certified_motion_rejects_every_one_joint_sweep_through_contact(ur3, ur3_spheres):
    """A motion of one joint moves the sphere and capsule points the fastest its bounds allow (all of the
    motion on one term of ``axis_reach @ |dq|``): every such sweep between two valid states that passes a
    state the check rejects is rejected, so the bounds and the horizons kept between states are not too
    long. The sweeps cross a rejected stretch of 0.03-3 rad (the world of E2, or the robot itself), found
    on lines of 100 states along one joint from random valid states."""
    checker = CollisionChecker(ur3, ur3_spheres, experiment_world("E2"))
    rng = np.random.default_rng(22)
    q = rng.uniform(ur3.lower, ur3.upper, (12000, 6))
    starts = q[checker.check(q).valid][:2000]
    offsets = np.linspace(0.0, 3.0, 100)
    pairs = []
    for qa in starts:
        j = int(rng.integers(0, 6))
        line = np.repeat(qa[None], len(offsets), axis=0)
        line[:, j] += rng.choice([-1.0, 1.0]) * offsets
        outside = np.flatnonzero(~np.all((line >= ur3.lower) & (line <= ur3.upper), axis=1))
        line = line[: outside[0]] if len(outside) else line
        valid = checker.check(line).valid
        blocked = np.flatnonzero(~valid)
        if len(blocked) and valid[blocked[0] :].any():
            pairs.append((qa, line[blocked[0] + int(np.argmax(valid[blocked[0] :]))]))
        if rng.random() < 0.05:  # and some sweeps that end before the first rejected state on the line
            pairs.append((qa, line[blocked[0] - 1] if len(blocked) else line[-1]))
    t = np.linspace(0.0, 1.0, 2000)[:, None]
    through = accepted = 0
    for qa, qb in pairs:
        if not checker.check(qb[None]).valid[0]:
            continue
        ok = checker.check_motion(qa, qb)[0]
        accepted += ok
        if not checker.check(qa + t * (qb - qa)).valid.all():
            through += 1
            assert not ok, "a one-joint sweep through contact was certified"
    assert through > 100 and accepted > 30, (through, accepted)


def test_certified_motion_catches_self_collision_between_states(ur3, ur3_spheres):
    """Motions whose end states are free but which pass through a self-collision are rejected, however long."""
    checker = CollisionChecker(ur3, ur3_spheres, experiment_world("E1"))
    rng = np.random.default_rng(12)
    t = np.linspace(0.0, 1.0, 400)[:, None]
    caught = 0
    for a, b in _random_motions(checker, ur3, 400, rng, length=2.5):
        dense = a + t * (b - a)
        if checker.self_colliding(dense).any():
            assert not checker.check_motion(a, b, max_step=1.0)[0]
            caught += 1
    assert caught > 10
