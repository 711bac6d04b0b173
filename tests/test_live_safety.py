"""Person-robot separation (ground truth and through the field) and the per-plan safety figures."""

import json
from types import SimpleNamespace

import numpy as np

from hrieval.live.safety import SeparationMonitor, plan_safety
from hrieval.live.scene import truncated_field
from hrieval.live.session import planning_setup
from hrieval.scene.experiments import home
from hrieval.scene.person import person_shapes
from hrieval.scene.shapes import signed_distance


def _setup():
    model, spheres, checker, context = planning_setup("ur3")
    r = SimpleNamespace(model=model, spheres=spheres, checker=checker, context=context)
    return r, SeparationMonitor(r.model, r.spheres)


def test_tool0_and_sphere_centres_match_forward_kinematics():
    r, mon = _setup()
    q = home() + np.array([0.3, -0.2, 0.1, 0.2, -0.1, 0.4])
    centres, tcp = mon.centres(q)
    T = r.context.tcp(q[None])[0]
    np.testing.assert_allclose(tcp, T[:3, 3], atol=1e-12)
    # Every sphere centre of the phone is within the phone's extent of tool0.
    phone = np.array([b == "phone" for b in r.spheres.fine.body])
    assert np.all(np.linalg.norm(centres[phone] - tcp, axis=1) < 0.1)


def test_true_separation_is_the_sphere_to_capsule_distance():
    r, mon = _setup()
    shapes = person_shapes("E2")
    q = home()
    centres, _ = mon.centres(q)
    sep = mon.true_separation(centres, shapes)
    brute = np.min(signed_distance(shapes, centres) - r.spheres.fine.radius)
    assert np.isclose(sep, brute)
    assert mon.true_separation(centres, ()) == np.inf


def test_measured_separation_through_the_field_is_close_to_the_truth():
    r, mon = _setup()
    shapes = person_shapes("E3")
    field = truncated_field(r.checker.spec, shapes, truncation_m=1.0)
    for q in (home(), home() + 0.3):
        centres, _ = mon.centres(q)
        true = mon.true_separation(centres, shapes)
        meas = mon.measured_separation(centres, field)
        assert abs(meas - min(true, 1.0)) <= r.checker.spec.error_bound + 1e-9


def test_plan_safety_figures():
    t = np.arange(5) * 0.1
    tcp = np.c_[np.arange(5) * 0.1, np.zeros(5), np.zeros(5)]  # 1 m/s, then still at the last sample
    sep = np.array([0.9, 0.5, 0.2, 0.3, 0.05])
    ps = plan_safety(time_s=t, tcp_m=tcp, separation_true_m=sep, separation_measured_m=sep + 0.01, stops=1)
    f = ps.figures
    assert f.min_separation_m == 0.05 and np.isclose(ps.min_separation_measured_m, 0.06)
    # S_p at 1 m/s with the defaults: 1.6·0.4 + 0.04 + 1·(0.1 + 0.3) = 1.08 m; stationary at the last sample.
    assert np.isclose(f.protective_distance_max_m, 1.08)
    assert np.isclose(f.time_below_protective_s, 0.4) and f.stops == 1
    assert ps.stops == 1 and ps.collisions == 0
    none = plan_safety(time_s=t, tcp_m=tcp, separation_true_m=np.full(5, np.inf), separation_measured_m=sep)
    assert none.figures is None and none.measured is not None


def test_plan_safety_reports_ground_truth_contact_and_its_depth():
    t = np.arange(4) * 0.1
    tcp = np.zeros((4, 3))
    sep = np.array([0.05, -0.012, -0.049, 0.02])  # a hand came in faster than the robot could stop
    ps = plan_safety(time_s=t, tcp_m=tcp, separation_true_m=sep, separation_measured_m=sep)
    assert ps.contact and ps.collisions == 2
    assert np.isclose(ps.penetration_max_m, 0.049) and np.isclose(ps.min_separation_true_m, -0.049)
    free = plan_safety(time_s=t, tcp_m=tcp, separation_true_m=np.abs(sep) + 0.01, separation_measured_m=sep)
    assert not free.contact and free.penetration_max_m == 0.0
    unknown = plan_safety(time_s=t, tcp_m=tcp, separation_true_m=np.full(4, np.inf), separation_measured_m=sep)
    assert not unknown.contact and unknown.penetration_max_m == 0.0


def test_dynamic_report_tables_count_contact_plans_and_the_deepest_overlap(tmp_path):
    from hrieval.report.dynamic import write_dynamic_report

    def rec(seq, sep, rule="nominal", offset=0.0):
        s = np.array([0.1, sep, 0.1])
        safety = plan_safety(time_s=np.arange(3) * 0.1, tcp_m=np.zeros((3, 3)), separation_true_m=s,
                             separation_measured_m=s)  # fmt: skip
        return SimpleNamespace(sequence=seq, status="EXACT", safety=safety, goal_rule=rule, goal_offset_deg=offset,
                               metrics={"length": 1.0, "smoothness": 0.1, "clearance": 0.1}, times_s={"T": 0.01},
                               metrics_time_s=0.001)  # fmt: skip

    run = SimpleNamespace(
        input="ground_truth", experiment="E3", planner="RRTConnect", plans=3, solved=3, stops=1, replans=1,
        collisions=3, metrics_ms_mean=1.0, scene_updates=10, scene_update_ms_mean=2.0, frames_received=10,
        frames_dropped=0, records=(rec(0, 0.05), rec(1, -0.049, "nearest_valid", 17.5), rec(2, -0.01)),
        as_dict=lambda: {},
    )  # fmt: skip
    report = write_dynamic_report([run], out_dir=tmp_path)
    (row,) = json.loads((tmp_path / "dynamic_summary.json").read_text())["safety"]
    assert row["contact_plans"] == 2 and np.isclose(row["penetration_max_m"], 0.049)
    assert row["goal_moved_plans"] == 1 and row["goal_offset_deg_max"] == 17.5
    md = (tmp_path / "dynamic_safety.md").read_text()
    assert "| contact plans | max penetration (mm) |" in md and "| 2 | 49.0 |" in md
    assert "2 executed plan(s) touched the person, deepest overlap 49.0 mm" in md
    assert str(tmp_path / "dynamic_safety.md") in report.files
    assert "contact_plans" in (tmp_path / "dynamic_safety.csv").read_text()
