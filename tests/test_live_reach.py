"""Reach point of the paper's Eqs. 6-7 and the mode-2 targets."""

from types import SimpleNamespace

import numpy as np
import pytest

from hrieval.errors import SceneError
from hrieval.live.reach import (
    Workspace,
    displacement_fields,
    lateral_target,
    person_left_axis,
    reach_point,
    track_target,
)
from hrieval.scene.person import Placement


@pytest.mark.parametrize(
    ("monitored", "expected"),
    [
        ((1.0, 0.0, 0.0), (0.5, 0.0, 0.0)),
        ((3.0, 4.0, 0.0), (0.3, 0.4, 0.0)),
        ((0.0, 0.0, -2.0), (0.0, 0.0, -0.5)),
        ((0.1, 0.0, 0.0), (0.5, 0.0, 0.0)),  # inside the sphere: the line still meets it at r
    ],
)
def test_reach_point_known_positions(monitored, expected):
    np.testing.assert_allclose(reach_point(np.array(monitored)), expected, atol=1e-12)


def test_reach_point_solves_eqs_6_and_7():
    ws = Workspace(center=(0.1, -0.2, 0.3), radius_m=0.5)
    p = np.array([1.05, 0.3, 0.75])
    r = reach_point(p, workspace=ws)
    c = np.array(ws.center)
    assert np.isclose(np.sum((r - c) ** 2), ws.radius_m**2)  # Eq. 6
    # Eq. 7 in the plane and in 3-D: r is on the line from the base to p, between them.
    u = np.cross(r - c, p - c)
    assert np.allclose(u, 0.0, atol=1e-12)
    assert np.dot(r - c, p - c) > 0
    m = (p[1] - c[1]) / (p[0] - c[0])
    assert np.isclose(r[1] - c[1], m * (r[0] - c[0]))


def test_reach_point_rejects_the_centre():
    with pytest.raises(SceneError, match="direction"):
        reach_point(np.zeros(3))


def test_person_left_is_world_minus_y_for_the_default_placement():
    np.testing.assert_allclose(person_left_axis(Placement()), (0.0, -1.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(person_left_axis(Placement(yaw=0.0)), (0.0, 1.0, 0.0), atol=1e-12)


def test_lateral_targets_move_the_phone_30cm_along_the_sphere():
    head = np.array([1.05, 0.0, 0.45])
    ref = reach_point(head)
    left = lateral_target(head, "left")
    right = lateral_target(head, "right")
    for t in (left, right):
        assert np.isclose(np.linalg.norm(t.position), 0.5)  # on the workspace sphere
        assert np.isclose(t.position[2], ref[2])  # turned about the vertical: same height
        np.testing.assert_allclose(t.reference_m, ref)
        f = displacement_fields(t)
        assert abs(f["goal_displacement_m"] - 0.30) <= 0.01, f
        assert f["goal_displacement_reason"] == ""
    assert left.position[1] < 0 < right.position[1]  # the person's left is world -y
    np.testing.assert_allclose(
        np.linalg.norm(left.position - right.position), 2 * 0.30 * np.sqrt(1 - 0.15**2 / np.hypot(*ref[:2]) ** 2)
    )
    assert track_target(head).label == "track"
    assert displacement_fields(track_target(head)) == {"goal_displacement_m": None, "goal_displacement_reason": ""}
    with pytest.raises(SceneError, match="left"):
        lateral_target(head, "up")  # type: ignore[arg-type]
    with pytest.raises(SceneError, match="chord"):
        lateral_target(head, "left", lateral="sideways")  # type: ignore[arg-type]


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("head", [(1.05, 0.0, 0.45), (0.6, 0.4, 0.1), (0.8, 0.3, 0.6), (0.9, -0.2, -0.3)])
def test_the_chord_rule_moves_30cm_wherever_the_reach_point_is(head, side):
    """Persons in front of the base (x > 0), wherever their head is."""
    t = lateral_target(np.array(head), side, placement=Placement())
    assert abs(np.linalg.norm(t.position - t.reference_m) - 0.30) <= 1e-9
    axis = person_left_axis(Placement()) * (1 if side == "left" else -1)
    assert float((t.position - t.reference_m) @ axis) > 0  # towards the side asked for


def test_no_30cm_chord_near_the_vertical_is_reported_with_the_reason():
    t = lateral_target(np.array([0.05, 0.0, 1.0]), "left")  # reach point 0.025 m from the base's vertical
    f = displacement_fields(t)
    assert f["goal_displacement_m"] < 0.29
    assert "vertical through the base" in f["goal_displacement_reason"]


def test_the_aim_shift_rule_is_kept_as_an_option_and_moves_0_128m():
    head = np.array([1.05, 0.0, 0.45])
    left = lateral_target(head, "left", lateral="aim_shift")
    np.testing.assert_allclose(left.monitored_m, (1.05, -0.30, 0.45))
    np.testing.assert_allclose(left.position, reach_point(np.array([1.05, -0.30, 0.45])))
    f = displacement_fields(left)
    assert abs(f["goal_displacement_m"] - 0.128) < 0.001
    assert "aim_shift" in f["goal_displacement_reason"]


def test_a_blocked_30cm_point_records_the_displacement_used_and_why():
    from hrieval.live.reach import resolve_target

    head = np.array([1.05, 0.0, 0.45])
    nominal = lateral_target(head, "left")
    blocked_near = lambda pos, _o: np.where(np.linalg.norm(pos - nominal.position, axis=1) < 0.05, -np.inf, 1.0)  # noqa: E731
    t = resolve_target(nominal, blocked_near)
    assert t.rule == "nearest_valid"
    f = displacement_fields(t)
    assert np.isclose(f["goal_displacement_m"], np.linalg.norm(t.position - reach_point(head)))
    assert "blocked" in f["goal_displacement_reason"]


def test_the_record_stores_the_displacement_as_a_metric():
    from hrieval.live.records import LivePlanRecord

    head = np.array([1.05, 0.0, 0.45])
    fields = displacement_fields(lateral_target(head, "right"))
    rec = LivePlanRecord(
        run_id="r", sequence=0, mode=2, target="right", experiment="E1", planner="RRTConnect", input="depth",
        seed=1, scene_time_s=0.0, wall_start=0.0, wall_end=0.0, start=(0.0,) * 6, goal_position=(0.0, 0.0, 0.0),
        goal_orientation_xyzw=(0.0, 0.0, 0.0, 1.0), status="EXACT", reason="", times_s={}, metrics={},
        metrics_time_s=0.0, outcome="completed", **fields,
    )  # fmt: skip
    assert dict(rec.metric_rows())["goal_displacement"] == pytest.approx(0.30, abs=0.01)
    assert rec.run_row()["goal_displacement_reason"] == ""


def test_reach_targets_of_the_default_scene_are_reachable_and_valid():
    from hrieval.live.session import planning_setup
    from hrieval.scene.person import skeleton

    model, spheres, checker, context = planning_setup("ur3")
    r = SimpleNamespace(model=model, spheres=spheres, checker=checker, context=context)
    head = skeleton("E1")["head"]
    for target in (track_target(head), lateral_target(head, "left"), lateral_target(head, "right")):
        from hrieval.planning.result import PoseGoal

        goals = r.context.goal_states(PoseGoal(target.position, target.orientation_xyzw), np.zeros(6))
        assert len(goals) > 0, target


# -- the rule for a blocked reach point (resolve_target) ---------------------------------------------------


def _angle_deg(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))))


def test_sphere_rings_are_at_their_offset_in_a_fixed_order():
    from hrieval.live.reach import sphere_rings

    u = np.array([1.05, 0.0, 0.45])
    rings = list(sphere_rings(u, step_deg=5.0, max_offset_deg=20.0))
    assert [th for th, _ in rings] == [5.0, 10.0, 15.0, 20.0]
    for th, ring in rings:
        assert np.allclose(np.linalg.norm(ring, axis=1), 1.0)
        assert all(abs(_angle_deg(d, u) - th) < 1e-9 for d in ring)
        # Arc spacing about the step: n = max(6, ceil(360 sin θ / step)).
        assert len(ring) == max(6, int(np.ceil(360.0 * np.sin(np.radians(th)) / 5.0 - 1e-9)))
    # The first candidate of each ring is "up" (towards world +z).
    assert all(ring[0][2] > u[2] / np.linalg.norm(u) for _, ring in rings)
    again = list(sphere_rings(u, step_deg=5.0, max_offset_deg=20.0))
    assert all(np.array_equal(a[1], b[1]) for a, b in zip(rings, again, strict=True))
    vertical = list(sphere_rings(np.array([0.0, 0.0, 1.0]), step_deg=10.0, max_offset_deg=10.0))
    assert len(vertical) == 1 and np.isfinite(vertical[0][1]).all()
    with pytest.raises(SceneError):
        list(sphere_rings(np.zeros(3)))


def test_resolve_target_keeps_an_acceptable_nominal_point():
    from hrieval.live.reach import ReachSearch, resolve_target

    head = np.array([1.05, 0.0, 0.45])
    calls = []

    def everywhere(positions, orientation):
        calls.append(len(positions))
        return np.full(len(positions), 1.0)

    t = resolve_target(track_target(head), everywhere)
    assert t.rule == "nominal" and t.offset_deg == 0.0 and calls == [1]
    np.testing.assert_array_equal(t.position, reach_point(head))
    np.testing.assert_array_equal(t.nominal, reach_point(head))
    # Disabled: the nominal point whatever the score says.
    off = resolve_target(track_target(head), lambda p, o: np.full(len(p), -np.inf), search=ReachSearch(enabled=False))
    assert off.rule == "nominal"


def test_resolve_target_takes_the_nearest_acceptable_point_on_the_sphere():
    """A blocked cone of 12° around the nominal direction (an E3-like pocket): the target moves to the first
    ring outside it, stays on the sphere, and the record keeps the nominal point and the offset."""
    from hrieval.live.reach import ReachSearch, resolve_target

    head = np.array([1.05, 0.0, 0.45])
    nominal = reach_point(head)

    def cone(positions, orientation):
        ang = np.array([_angle_deg(p, nominal) for p in positions])
        score = np.where(ang > 12.0 + 1e-9, 0.10, -np.inf)
        return score + 0.01 * (positions[:, 2] < nominal[2])  # below the nominal point: farther from the person

    search = ReachSearch(step_deg=2.5, max_offset_deg=40.0, min_clearance_m=0.06)
    t = resolve_target(track_target(head), cone, search=search)
    assert t.rule == "nearest_valid" and t.offset_deg == 12.5
    assert np.isclose(np.linalg.norm(t.position), 0.5)
    assert abs(_angle_deg(t.position, nominal) - 12.5) < 1e-9
    assert t.position[2] < nominal[2]  # within the ring, the candidate farthest from the person
    np.testing.assert_array_equal(t.nominal_m, nominal)
    assert resolve_target(track_target(head), cone, search=search).position.tolist() == t.position.tolist()
    # Resolving a resolved target starts again from its nominal point.
    assert resolve_target(t, lambda p, o: np.full(len(p), 1.0)).rule == "nominal"
    # Nothing acceptable within the maximum offset: the nominal point, marked blocked.
    blocked = resolve_target(track_target(head), lambda p, o: np.full(len(p), -np.inf), search=search)
    assert blocked.rule == "blocked" and blocked.offset_deg == 0.0
    np.testing.assert_array_equal(blocked.position, nominal)
    # A clearance below the threshold is not acceptable.
    near = resolve_target(track_target(head), lambda p, o: np.full(len(p), 0.05), search=search)
    assert near.rule == "blocked"


def _scene_score(posture):
    from hrieval.live.reachable import GoalClearance
    from hrieval.live.safety import SeparationMonitor
    from hrieval.live.scene import truncated_field
    from hrieval.live.session import planning_setup, ready_state
    from hrieval.scene.person import person_shapes

    model, spheres, checker, context = planning_setup("ur3")
    r = SimpleNamespace(model=model, spheres=spheres, checker=checker, context=context)
    field = truncated_field(r.checker.spec, person_shapes(posture), truncation_m=0.25, z_min_m=-0.06)
    r.checker.set_dynamic_field(field)
    score = GoalClearance(r.context, SeparationMonitor(r.model, r.spheres))
    score.prepare(field=field, reference=ready_state(r.context), max_joint_distance_rad=2.5)
    return r, score


@pytest.mark.parametrize(
    ("posture", "label", "moved", "max_offset"),
    [
        ("E1", "track", False, 0.0),
        ("E1", "left", False, 0.0),
        ("E1", "right", True, 10.0),  # the 30 cm chord to the right has no IK solution near the ready state
        ("E2", "left", False, 0.0),
        ("E2", "right", True, 25.0),  # 30 cm to the right: beside the extended right forearm
        ("E3", "track", True, 25.0),  # the head's reach point lies between the two extended forearms
        ("E3", "left", True, 25.0),
        ("E3", "right", True, 25.0),
    ],
)
def test_reach_rule_in_the_experiments_static_postures(posture, label, moved, max_offset):
    from hrieval.live.reach import ReachSearch, resolve_target
    from hrieval.planning.result import PoseGoal
    from hrieval.scene.person import skeleton

    r, score = _scene_score(posture)
    try:
        head = skeleton(posture)["head"]
        nominal = track_target(head) if label == "track" else lateral_target(head, label)
        search = ReachSearch()
        t = resolve_target(nominal, score, search=search)
        assert t.rule == ("nearest_valid" if moved else "nominal"), (t.rule, t.offset_deg)
        assert 0.0 < t.offset_deg <= max_offset if moved else t.offset_deg == 0.0
        assert np.isclose(np.linalg.norm(t.position), 0.5)
        assert abs(_angle_deg(t.position, t.nominal) - t.offset_deg) < 1e-6
        if label != "track":  # the mode-2 move: 0.30 m where reachable, else the reason recorded
            f = displacement_fields(t)
            if moved:
                assert "blocked" in f["goal_displacement_reason"], f
            else:
                assert abs(f["goal_displacement_m"] - 0.30) <= 0.01 and f["goal_displacement_reason"] == "", f
        # What the planner is given: a valid goal state on the ready pose's branch, 6 cm from the person.
        goals = r.context.goal_states(PoseGoal(t.position, t.orientation_xyzw), score.reference)
        near = goals[np.linalg.norm(goals - score.reference, axis=1) <= search.max_joint_distance_rad]
        assert len(near) > 0
        assert score(t.position[None], t.orientation_xyzw)[0] >= search.min_clearance_m
        if moved:  # the nominal point itself is not acceptable
            assert score(t.nominal[None], t.orientation_xyzw)[0] < search.min_clearance_m
        again = resolve_target(nominal, score, search=search)
        np.testing.assert_array_equal(again.position, t.position)  # deterministic
    finally:
        r.checker.set_dynamic_field(None)
