"""The three labelled clearances of a plan: exact (coal on the meshes), to the person alone and to the static
scene alone, and the planner's bound; checked against coal computed here directly from the URDF meshes."""

from __future__ import annotations

import math

import numpy as np
import pytest

coal = pytest.importorskip("coal")

from _coal_reference import moving_bodies  # noqa: E402
from hrieval.collision.checker import CollisionChecker  # noqa: E402
from hrieval.collision.clearance import PERSON_SHAPE_NAMES, ExactClearance  # noqa: E402
from hrieval.metrics import CLEARANCE_METRICS, clearance_metrics  # noqa: E402
from hrieval.robot.kinematics import Kinematics  # noqa: E402
from hrieval.scene.person import Placement  # noqa: E402
from hrieval.scene.shapes import Box, Capsule, Sphere  # noqa: E402
from hrieval.scene.world import experiment_world  # noqa: E402

MM = 1e-3
#: How far a value computed in a campaign worker may be from the same computation in the test process (m).
CROSS_PROCESS_M = 1e-10


class Independent:
    """coal written out plainly: every moving link mesh (from the URDF) and the phone against every shape."""

    def __init__(self, model, spheres, world, *, ignore):
        self.model = model
        self.kin = Kinematics(model)
        self.bodies = moving_bodies(coal, model, spheres, ignore=ignore)  # (link index, geometry, link_T_geom)
        self.shapes = []  # (name, geometry, transform)
        for s in world.shapes:
            T = np.eye(4)
            if isinstance(s, Capsule):
                z = (s.b - s.a) / np.linalg.norm(s.b - s.a)
                x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
                x /= np.linalg.norm(x)
                T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
                T[:3, 3] = (s.a + s.b) / 2
                geom = coal.Capsule(s.radius, float(np.linalg.norm(s.b - s.a)))
            elif isinstance(s, Sphere):
                T[:3, 3] = s.center
                geom = coal.Capsule(s.radius, 0.0)  # coal's mesh-vs-Sphere is wrong on these meshes
            else:
                assert isinstance(s, Box)
                T[:3, :3], T[:3, 3] = s.rotation, s.center
                geom = coal.Box(*(2 * s.half_extents))
            self.shapes.append((s.name, geom, coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy())))

    def distance(self, q, names) -> float:
        poses = self.kin.poses(q[None], self.model.link_names)[0]
        best = math.inf
        for li, geom, T in self.bodies:
            M = poses[li] @ T
            tf = coal.Transform3s(M[:3, :3].copy(), M[:3, 3].copy())
            for name, sgeom, stf in self.shapes:
                if name in names:
                    d = coal.distance(geom, tf, sgeom, stf, coal.DistanceRequest(), coal.DistanceResult())
                    best = min(best, d)
        return best


@pytest.fixture(scope="module")
def scene(ur3, ur3_spheres):
    world = experiment_world("E3")
    checker = CollisionChecker(ur3, ur3_spheres, world)
    exact = ExactClearance(ur3, ur3_spheres, world, clearance_ignore=checker.clearance_ignore)
    ref = Independent(ur3, ur3_spheres, world, ignore=checker.clearance_ignore)
    return world, checker, exact, ref


def _near_states(checker, ur3, n, seed):
    """Valid random states, the ones nearest the scene first (where the bounds prune least)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(ur3.lower, ur3.upper, (4000, 6))
    r = checker.check(q)
    q, c = q[r.valid], r.clearance[r.valid]
    return q[np.argsort(c)][:n]


def test_exact_person_and_static_match_plain_coal(scene, ur3):
    world, checker, exact, ref = scene
    person = {s.name for s in world.shapes if s.name in PERSON_SHAPE_NAMES}
    static = {s.name for s in world.shapes} - person
    assert static == {"table"} and "hand_right" in person and "head" in person
    q = _near_states(checker, ur3, 12, seed=5)
    ours = exact.states(q)
    for k in range(len(q)):
        assert ours.person[k] == pytest.approx(ref.distance(q[k], person), abs=MM * 1e-3)
        assert ours.static[k] == pytest.approx(ref.distance(q[k], static), abs=MM * 1e-3)
    assert np.array_equal(ours.distance, np.minimum(ours.person, ours.static))
    # above the bound the planner uses, by the margin the issue measured (centimetres, not noise)
    bound = checker.check(q).clearance
    assert np.all(ours.distance >= bound) and np.median(ours.distance - bound) > 0.01


def test_segment_minimum_is_the_minimum_over_the_samples(scene, ur3):
    """The path's minimum covers the states between waypoints at the motion resolution, not only waypoints."""
    from hrieval.collision.clearance import segment_samples

    world, checker, exact, _ = scene
    res = 0.05
    rng = np.random.default_rng(9)
    for q0 in _near_states(checker, ur3, 200, seed=9):  # a free 3-waypoint path close to the scene
        d = rng.normal(size=6)
        path = q0 + np.outer([0.0, 1.0, 2.0], 0.3 * d / np.linalg.norm(d))
        samples = segment_samples(path, res)
        if checker.check(np.vstack([path, samples])).valid.all():
            break
    else:
        pytest.fail("no free path found")
    pc = exact.path(path, resolution_rad=res)
    assert pc.samples == len(samples) >= 10
    dense = exact.states(np.vstack([path, samples]))
    assert min(pc.waypoints.person.min(), pc.segment_person_min) == pytest.approx(dense.person.min(), abs=1e-12)
    assert min(pc.waypoints.static.min(), pc.segment_static_min) == pytest.approx(dense.static.min(), abs=1e-12)
    assert np.array_equal(pc.waypoints.person, dense.person[:3])


def test_clearance_metrics_labels_and_tolerance():
    m = clearance_metrics(
        person=np.array([0.2, 0.1, 0.3]),
        static=np.array([0.05, 0.2, 1e-12]),
        bound=np.array([0.01, 0.02, 0.0]),
        person_segment_min=0.08,
    )
    named = m.named()
    assert tuple(named) == CLEARANCE_METRICS
    assert named["clearance"] == pytest.approx((0.05 + 0.1 + 0.0) / 3)
    assert named["clearance_min"] == 0.0  # 1e-12 m is contact, below the tolerance
    assert named["clearance_person"] == pytest.approx(0.2) and named["clearance_person_min"] == 0.08
    assert named["clearance_static_min"] == 0.0 and named["clearance_bound_min"] == 0.0
    no_person = clearance_metrics(person=np.full(2, np.inf), static=np.array([0.1, 0.2]), bound=np.zeros(2))
    assert math.isinf(no_person.person_mean) and no_person.mean == pytest.approx(0.15)


@pytest.mark.slow
def test_stored_runs_carry_exact_person_static_and_bound_clearances(tmp_path, ur3, ur3_spheres):
    """20+ stored runs of a small campaign: exact clearance >= the bound and within 1 mm of plain coal; person
    clearance is the distance to the person's shapes alone; E1's straight paths store smoothness 0 exactly.

    The worker's stored figures and this process's recomputation agree to ``CROSS_PROCESS_M`` (1e-10 m), not
    1e-12: with bit-identical inputs (path, meshes, convex-hull arrays) coal's distances differ by up to a few
    1e-12 m depending on the coal queries a process made before (measured: 3.8e-12 m on run 24 of this
    campaign, E3, between a fresh process and one that had measured the E1/E2 paths first; main was flaky the
    same way). That is six orders below coal's GJK tolerance (1e-6 m), which the comparisons with plain coal
    below use (1 mm, 1 µm)."""
    from hrieval.campaign import run_campaign
    from hrieval.report import analyse
    from hrieval.store import open_store

    db = tmp_path / "c.db"
    run_campaign("paper_static", db_path=db, runs=2, workers=1, planners=["RRTConnect", "KPIECE1"], seed=3)
    with open_store(db, readonly=True) as store:
        info = store.campaign()
        rows = [r for r in store.run_rows(info.id, paths=True) if r["solved"]]
        long = {(run, m): v for *_, m, v, run in store.metrics_long(info.id)}
    assert len(rows) >= 20
    refs: dict[str, tuple] = {}
    for r in rows:
        world = experiment_world(r["experiment"], placement=Placement())
        if r["experiment"] not in refs:
            checker = CollisionChecker(ur3, ur3_spheres, world)
            refs[r["experiment"]] = (
                world,
                ExactClearance(ur3, ur3_spheres, world, clearance_ignore=checker.clearance_ignore),
                Independent(ur3, ur3_spheres, world, ignore=checker.clearance_ignore),
            )
        world, exact, ref = refs[r["experiment"]]
        parts = r["clearance_parts"]
        assert set(parts) == set(CLEARANCE_METRICS) - {"clearance", "clearance_min"}
        assert all(long[(r["id"], m)] is not None for m in CLEARANCE_METRICS)
        # exact >= bound, mean and minimum; the bound is what the runs stored before (centimetres below)
        assert r["clearance_mean"] >= parts["clearance_bound"] and r["clearance_min"] >= parts["clearance_bound_min"]
        path = r["joint_path"]
        ours = exact.states(path)
        assert r["clearance_mean"] == pytest.approx(np.maximum(ours.distance, 0).mean(), abs=CROSS_PROCESS_M)
        assert parts["clearance_person"] == pytest.approx(np.maximum(ours.person, 0).mean(), abs=CROSS_PROCESS_M)
        assert parts["clearance_static"] == pytest.approx(np.maximum(ours.static, 0).mean(), abs=CROSS_PROCESS_M)
        assert r["clearance_min"] <= ours.distance.min() + CROSS_PROCESS_M
        # plain coal at the waypoint closest to the person and at the middle one
        person = {s.name for s in world.shapes if s.name in PERSON_SHAPE_NAMES}
        static = {s.name for s in world.shapes} - person
        for k in {int(np.argmin(ours.person)), len(path) // 2}:
            assert ours.person[k] == pytest.approx(ref.distance(path[k], person), abs=MM)
            assert ours.static[k] == pytest.approx(ref.distance(path[k], static), abs=MM)
        assert parts["clearance_person_min"] <= ref.distance(path[int(np.argmin(ours.person))], person) + MM
    assert all(r["extra"]["exact_clearance_s"] > 0 for r in rows)  # kept out of T
    # the new names flow to the CSV export (the paper's long format)
    from hrieval.store.export import export

    (csv_path,) = export(db, fmt="csv", out=tmp_path / "m.csv")
    names = {line.split(",")[5] for line in csv_path.read_text().splitlines()[1:]}
    assert set(CLEARANCE_METRICS) <= names
    e1 = [r for r in rows if r["experiment"] == "E1" and r["planner"] == "RRTConnect"]
    assert e1 and all(r["smoothness"] == 0.0 for r in e1)
    report = analyse(db)
    t1 = {row.planner: row for e in report.experiments if e.name == "E1" for row in e.table1}
    smooth = {p: row.means["smoothness"] for p, row in t1.items()}
    if max(smooth.values()) == 0.0:  # every E1 path straight: the column is defined, all equal
        assert all(row.v["smoothness"] == 1.0 for row in t1.values())
    assert all(math.isfinite(row.person["min"]) and row.person["min"] > 0 for row in t1.values())


def test_a_path_whose_segment_samples_need_no_exact_distance_is_measured():
    """An unsimplified KPIECE1 path of the static_nosimplify ablation: no segment sample lies below the
    waypoints' minimum, so none needs coal (was a reshape error, stored as CRASH)."""
    from hrieval.planning.backend import PipelineConfig
    from hrieval.planning.runs import plan_runs

    (rec,) = plan_runs(
        "E2", "KPIECE1", runs=1, manoeuvres=("M1",), seed=718863713, pipeline=PipelineConfig(simplify=False)
    )
    row = rec.metrics_row()
    assert rec.result.status.name == "EXACT"
    assert 0 < row["clearance_min"] <= row["clearance_mean"]
