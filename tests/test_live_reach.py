"""Reach point of the paper's Eqs. 6-7 and the mode-2 targets."""

import numpy as np
import pytest

from hrieval.errors import SceneError
from hrieval.live.reach import Workspace, lateral_target, person_left_axis, reach_point, track_target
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


def test_lateral_targets_aim_30cm_beside_the_person():
    head = np.array([1.05, 0.0, 0.45])
    left = lateral_target(head, "left")
    right = lateral_target(head, "right")
    np.testing.assert_allclose(left.monitored_m, (1.05, -0.30, 0.45))
    np.testing.assert_allclose(right.monitored_m, (1.05, 0.30, 0.45))
    for t in (left, right):
        assert np.isclose(np.linalg.norm(t.position), 0.5)
    assert left.position[1] < 0 < right.position[1]
    np.testing.assert_allclose(left.position, reach_point(np.array([1.05, -0.30, 0.45])))
    assert track_target(head).label == "track"
    with pytest.raises(SceneError, match="left"):
        lateral_target(head, "up")  # type: ignore[arg-type]


def test_reach_targets_of_the_default_scene_are_reachable_and_valid():
    from hrieval.live.session import _robot
    from hrieval.planning.backend import PipelineConfig
    from hrieval.scene.person import skeleton

    r = _robot("ur3", 0.015, PipelineConfig())
    head = skeleton("E1")["head"]
    for target in (track_target(head), lateral_target(head, "left"), lateral_target(head, "right")):
        from hrieval.planning.result import PoseGoal

        goals = r.context.goal_states(PoseGoal(target.position, target.orientation_xyzw), np.zeros(6))
        assert len(goals) > 0, target
