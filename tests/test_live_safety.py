"""Person-robot separation (ground truth and through the field) and the per-plan safety figures."""

import numpy as np

from hrieval.live.safety import SeparationMonitor, plan_safety
from hrieval.live.scene import truncated_field
from hrieval.live.session import _robot
from hrieval.planning.backend import PipelineConfig
from hrieval.scene.experiments import home
from hrieval.scene.person import person_shapes
from hrieval.scene.shapes import signed_distance


def _setup():
    r = _robot("ur3", 0.015, PipelineConfig())
    return r, SeparationMonitor(r.model, r.spheres)


def test_tool0_and_sphere_centres_match_forward_kinematics():
    r, mon = _setup()
    q = home() + np.array([0.3, -0.2, 0.1, 0.2, -0.1, 0.4])
    centres, tcp = mon.centres(q)
    T = r.context._tcp.poses(q[None], ["tool0"])[0, 0]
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
