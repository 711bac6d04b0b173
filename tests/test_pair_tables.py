"""Pair tables: a conservative and usable self model for the Panda's near pairs (link5 against link7, the hand
and the fingers), decided from the meshes' exact distance over the two wrist joints; states and certified
motions alike, the kernel as the NumPy reference."""

from __future__ import annotations

import numpy as np
import pytest

from _mbm_data import robot_dir

pytest.importorskip("coal")

STEP = 0.1  # coarser than the default (0.05 rad) to keep the test quick


@pytest.fixture(scope="module")
def panda(tmp_path_factory):
    from hrieval.campaign.problems import load_problem_robot
    from hrieval.collision.pair_tables import with_pair_tables

    with pytest.MonkeyPatch.context() as mp:  # the tables in a cache of this module's own
        mp.setenv("HRIEVAL_CACHE", str(tmp_path_factory.mktemp("cache")))
        d = robot_dir("panda")
        model, fitted = load_problem_robot(d / "panda.urdf", d / "panda.srdf")
        yield model, fitted, with_pair_tables(model, fitted, step=STEP)


def test_the_near_pairs_of_the_panda_get_tables(panda):
    model, fitted, tabled = panda
    names = {(tabled.bodies[t.body_a], tabled.bodies[t.body_b]) for t in tabled.pair_tables}
    assert names == {("panda_link5", b) for b in ("panda_link7", "panda_hand", "panda_leftfinger", "panda_rightfinger")}
    for t in tabled.pair_tables:
        assert t.joints == (5, 6) and t.free.shape == t.count
        assert 0.5 < t.free.mean() < 1.0  # most cells free, the folded wrist not
        assert t.step[0] <= STEP and t.count[0] * t.step[0] == pytest.approx(model.upper[5] - model.lower[5])
    np.testing.assert_array_equal(tabled.body_pairs, fitted.body_pairs)  # the exact checker still tests all


def test_tables_are_conservative_and_usable_against_coal(panda):
    from hrieval.collision.checker import CollisionChecker
    from hrieval.collision.exact import ExactChecker
    from hrieval.scene.world import World

    model, fitted, tabled = panda
    q = np.random.default_rng(2).uniform(model.lower, model.upper, (2000, model.dof))
    world = World(())
    valid = CollisionChecker(model, tabled, world).check(q).valid
    before = CollisionChecker(model, fitted, world).check(q).valid
    exact = ExactChecker(model, fitted, world).contact(q[valid])
    assert int(exact.contact.sum()) == 0  # 0 false-free: no state the model calls valid touches in coal
    coal_free = ~ExactChecker(model, fitted, world).contact(q[:500]).contact
    assert valid.mean() > 0.6 and before.mean() < 0.05  # usable, where the capsules alone reject nearly all
    assert valid[:500].sum() >= 0.75 * coal_free.sum()


def test_kernel_and_reference_agree_and_motions_are_walked_cell_by_cell(panda):
    from hrieval.collision.checker import CollisionChecker, table_free_reference
    from hrieval.scene.world import World

    model, _, tabled = panda
    checker = CollisionChecker(model, tabled, World(()))
    rng = np.random.default_rng(4)
    q = rng.uniform(model.lower, model.upper, (3000, model.dof))
    np.testing.assert_array_equal(checker.check(q).valid, checker.check_reference(q).valid)
    free = q[checker.check(q).valid]
    passed = 0
    for i in range(150):
        a = np.ascontiguousarray(free[i])
        b = np.ascontiguousarray(np.clip(a + rng.normal(size=model.dof) * 0.6, model.lower, model.upper))
        ok, _ = checker.motion_free(a, b)
        if not ok:
            continue
        passed += 1
        dense = a + (b - a) * np.linspace(0.0, 1.0, 400)[:, None]
        for t in tabled.pair_tables:
            assert table_free_reference(t, dense).all()  # every state of a certified motion is in a free cell
    assert passed > 30
    # a motion over a cell that is not free, between two free ones along one joint, is rejected
    found = None
    for t in tabled.pair_tables:
        for axis in (0, 1):
            f = t.free if axis == 0 else t.free.T
            for j in range(f.shape[1]):
                col = f[:, j]
                starts = np.flatnonzero(col[:-1] & ~col[1:])  # free, then not
                ends = np.flatnonzero(~col[:-1] & col[1:])  # not, then free
                pairs = [(s0 + 1, e) for s0 in starts for e in ends if e > s0][:1]
                if pairs:
                    found = (t, axis, j, *pairs[0])
                    break
            if found:
                break
        if found:
            break
    assert found is not None
    t, axis, j, first, last = found  # cells first..last not free, their neighbours free
    other = 1 - axis
    base = free[0].copy()
    base[t.joints[other]] = t.lower[other] + (j + 0.5) * t.step[other]
    a, b = base.copy(), base.copy()
    a[t.joints[axis]] = t.lower[axis] + (first - 0.5) * t.step[axis]
    b[t.joints[axis]] = t.lower[axis] + (last + 1.5) * t.step[axis]
    assert table_free_reference(t, np.stack([a, b])).all()
    mid = a.copy()
    mid[t.joints[axis]] = t.lower[axis] + (first + 0.5) * t.step[axis]
    assert not table_free_reference(t, mid[None]).any()
    assert checker.motion_free(np.ascontiguousarray(a), np.ascontiguousarray(b)) == (False, 0)


def test_tables_are_read_back_from_the_cache(panda):
    from hrieval.collision.pair_tables import pair_tables

    model, fitted, tabled = panda
    again = pair_tables(model, fitted, step=STEP)
    for x, y in zip(again, tabled.pair_tables, strict=True):
        assert (x.body_a, x.body_b, x.joints, x.count, x.lower, x.step) == (y.body_a, y.body_b, y.joints, y.count,
                                                                          y.lower, y.step)  # fmt: skip
        np.testing.assert_array_equal(x.free, y.free)


def test_a_scenario_asks_for_pair_tables_and_its_robot_has_them(panda, tmp_path):
    from hrieval.campaign.scenario import load_scenario
    from hrieval.campaign.scenes import scenario_robot
    from hrieval.errors import CampaignError

    d = robot_dir("panda")
    start = "[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]"
    text = f"""
robot: {d / "panda.urdf"}
srdf: {d / "panda.srdf"}
pair_tables: true
table: false
attached: []
planners: [RRTConnect]
experiments:
  - name: A
    person: none
    queries: [{{name: q, start: {{joints: {start}}}, goal: {{joints: {start}}}}}]
"""
    (tmp_path / "panda.yaml").write_text(text)
    s = load_scenario(tmp_path / "panda.yaml")
    assert s.pair_tables and s.to_dict()["pair_tables"] is True and s.custom_world
    _, spheres = scenario_robot(s)
    assert len(spheres.pair_tables) == 4
    (tmp_path / "bad.yaml").write_text(text.replace("pair_tables: true", "pair_tables: yes please"))
    with pytest.raises(CampaignError, match=r"bad.yaml: pair_tables: expected true or false"):
        load_scenario(tmp_path / "bad.yaml")


@pytest.mark.slow
def test_a_free_cell_is_free_everywhere_inside_ur5_base_and_upper_arm(tmp_path, monkeypatch):
    """The UR5's base and upper arm are 1-2 cm apart: only the pointwise bound (the upper arm's far end moves
    fast but is far) frees their cells, at the default 0.05 rad (about a minute to build). Configurations
    drawn inside free cells are apart in coal."""
    from hrieval.campaign.problems import load_problem_robot
    from hrieval.collision.exact import ExactChecker
    from hrieval.collision.pair_tables import pair_tables
    from hrieval.scene.world import World

    monkeypatch.setenv("HRIEVAL_CACHE", str(tmp_path))
    d = robot_dir("ur5")
    model, fitted = load_problem_robot(d / "ur5.urdf", d / "ur5.srdf")
    (t,) = pair_tables(model, fitted, only={("base_link", "upper_arm_link")})
    assert t.joints == (0, 1) and t.free.mean() > 0.5
    rng = np.random.default_rng(0)
    # free cells next to one that is not: where the meshes come closest within a free cell
    f = t.free
    edge = f & ~(np.roll(f, 1, 0) & np.roll(f, -1, 0) & np.roll(f, 1, 1) & np.roll(f, -1, 1))
    assert edge.sum() >= 50
    cells = np.argwhere(edge)[rng.choice(int(edge.sum()), min(300, int(edge.sum())), replace=False)]
    q = np.tile(rng.uniform(model.lower, model.upper, (1, model.dof)), (len(cells) * 10, 1))
    for k in range(2):
        lo = t.lower[k] + np.repeat(cells[:, k], 10) * t.step[k]
        q[:, t.joints[k]] = lo + rng.uniform(0.0, t.step[k], len(lo))
    a, b = fitted.bodies.index("base_link"), fitted.bodies.index("upper_arm_link")
    from dataclasses import replace

    only_pair = replace(fitted, body_pairs=np.array([[a, b]]))
    assert not ExactChecker(model, only_pair, World(())).contact(q).contact.any()
