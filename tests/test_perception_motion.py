"""Person motion: minimum-jerk profile, bone lengths kept, reaches end at their target, steps and leaving,
determinism for a seed; the camera model's modes and projections."""

from __future__ import annotations

import numpy as np
import pytest

from hrieval.errors import PerceptionError, SceneError
from hrieval.perception.camera import AZURE_KINECT_MODES, CameraModel, depth_mode
from hrieval.perception.motion import MotionStep, PersonMotion, PersonScript, default_script, min_jerk
from hrieval.scene.person import FOREARM, UPPER_ARM, skeleton


def test_min_jerk_profile():
    t = np.linspace(0, 1, 101)
    s = np.array([min_jerk(v) for v in t])
    assert s[0] == 0 and s[-1] == 1 and np.all(np.diff(s) >= 0)
    assert abs(min_jerk(0.5) - 0.5) < 1e-12 and min_jerk(-1) == 0 and min_jerk(2) == 1
    v = np.gradient(s, t)
    assert abs(v[0]) < 1e-2 and abs(v[-1]) < 1e-2  # starts and ends at rest


def _bones(P, tag):
    return (
        np.linalg.norm(P[f"elbow_{tag}"] - P[f"shoulder_{tag}"]),
        np.linalg.norm(P[f"wrist_{tag}"] - P[f"elbow_{tag}"]),
    )


def test_reach_tracks_the_phone_and_keeps_bones():
    phone = np.array([0.35, 0.1, 0.3])
    script = PersonScript("E1", steps=(MotionStep("hold", 0.5), MotionStep("reach", 2.0, target="phone")))
    m = PersonMotion(script)
    start = m.skeleton(0.0, phone=lambda t: phone)
    np.testing.assert_allclose(start["hand_tip_right"], skeleton("E1")["hand_tip_right"])
    for t in np.linspace(0.5, 2.5, 9):
        P = m.skeleton(t, phone=lambda t: phone)
        up, fo = _bones(P, "right")
        assert abs(up - UPPER_ARM) < 0.02 and abs(fo - FOREARM) < 0.02
    end = m.skeleton(2.5, phone=lambda t: phone)
    gap = np.linalg.norm(end["hand_tip_right"] - phone)
    assert abs(gap - script.steps[1].stop_short_m) < 1e-6
    with pytest.raises(SceneError, match="phone"):
        m.skeleton(1.0)


def test_posture_switch_step_and_leave():
    script = PersonScript(
        "E1",
        steps=(
            MotionStep("posture", 1.0, posture="E3"),
            MotionStep("step", 1.0, distance_m=0.2),
            MotionStep("leave", 1.0),
        ),
    )
    m = PersonMotion(script)
    e3 = skeleton("E3")
    np.testing.assert_allclose(m.skeleton(1.0)["hand_tip_left"], e3["hand_tip_left"], atol=1e-9)
    moved = m.skeleton(2.0)
    np.testing.assert_allclose(moved["pelvis"] - e3["pelvis"], [-0.2, 0.0, 0.0], atol=1e-9)  # towards the robot
    assert m.present(2.9) and not m.present(3.0)
    assert m.skeleton(3.5) == {} and m.shapes(3.5) == ()
    assert len(m.shapes(0.5)) == 12


def test_scripts_from_dicts_and_determinism():
    d = {"posture": "E2", "sway_m": 0.01, "seed": 4, "steps": [{"do": "hold", "duration_s": 1.0}]}
    a = PersonMotion(PersonScript.from_dict(d)).skeleton(0.7)
    b = PersonMotion(PersonScript.from_dict(d)).skeleton(0.7)
    c = PersonMotion(PersonScript.from_dict({**d, "seed": 5})).skeleton(0.7)
    np.testing.assert_array_equal(a["head"], b["head"])
    assert not np.allclose(a["head"], c["head"])
    with pytest.raises(SceneError, match="valid motion steps"):
        MotionStep.from_dict({"do": "dance", "duration_s": 1})
    with pytest.raises(SceneError, match="unknown keys"):
        MotionStep.from_dict({"do": "hold", "duration_s": 1, "speed": 3})
    assert default_script("E2").duration_s == pytest.approx(10.0)


def test_camera_modes_and_projection():
    assert set(AZURE_KINECT_MODES) == {"NFOV_UNBINNED", "NFOV_2X2BINNED", "WFOV_2X2BINNED", "WFOV_UNBINNED"}
    m = depth_mode("nfov_unbinned")
    assert (m.width, m.height, m.fps) == (640, 576, 30.0)
    with pytest.raises(PerceptionError, match="valid depth modes"):
        depth_mode("QVGA")
    cam = CameraModel.azure_kinect()
    intr = cam.intrinsics
    assert 2 * np.degrees(np.arctan(intr.width / 2 / intr.fx)) == pytest.approx(75.0)
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(0, 576, 50), rng.integers(0, 640, 50)
    d = rng.uniform(0.6, 3.0, 50)
    pts = cam.eye + d[:, None] * cam.world_rays()[rows * 640 + cols]
    r2, c2, z = cam.project(pts)
    np.testing.assert_array_equal(r2, rows)
    np.testing.assert_array_equal(c2, cols)
    np.testing.assert_allclose(z, d)
    # The default pose sees the robot base, the phone's workspace and the person's hands.
    for p in ([0, 0, 0.1], [0.3, 0.0, 0.45], [0.3, 0.2, 0.29], [0.3, -0.2, 0.29]):
        r, c, z = cam.project(np.array([p]))
        assert r[0] >= 0 and cam.min_depth_m < z[0] < cam.max_depth_m
