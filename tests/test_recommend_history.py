"""Recommend for a new scene from the nearest measured scenes: the distance and the chosen evidence."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from hrieval.errors import StoreError
from hrieval.report.history import POSTURE_M, recommend_for_scene, scene_distance
from hrieval.report.recommend import RecommendError
from test_recommend import make_db  # noqa: E402  (tests/ is on sys.path under pytest)

POSE = {"orientation_xyzw": [0.0, 0.7071, 0.0, 0.7071]}


def _scene(posture="E2", x=1.05, y=0.0, goal_y=-0.22, robot="ur3", obstacles=()):
    return {
        "robot": robot,
        "person": {"posture": posture, "x": x, "y": y, "yaw": math.pi},
        "obstacles": [{"name": n} for n in obstacles],
        "queries": [
            {
                "name": "M1",
                "start": {"position": [0.28, 0.22, 0.45], **POSE},
                "goal": {"position": [0.28, goal_y, 0.45], **POSE},
            }
        ],
    }


def test_distance_terms():
    base = _scene()
    assert scene_distance(base, base)[0] == 0.0
    d, parts = scene_distance(_scene(x=1.35, y=0.4, goal_y=-0.12), base)
    assert parts["position"] == pytest.approx(0.5) and parts["queries"] == pytest.approx(0.1)
    assert d == pytest.approx(0.6)
    assert scene_distance(_scene(posture="E3"), base)[1]["posture"] == POSTURE_M
    assert scene_distance(_scene(obstacles=("box", "shelf")), _scene(obstacles=("box",)))[1]["obstacles"] == 0.25
    assert scene_distance(_scene(robot="ur5"), base)[0] == math.inf


def test_nearest_measured_scene_is_used_and_its_distance_reported(tmp_path):
    db1 = make_db(tmp_path / "a.db", experiments=("E1",), name="first", digest="aaaa", runs=10)
    db2 = make_db(tmp_path / "b.db", experiments=("E2",), name="second", digest="bbbb", runs=10)
    new = {"robot": "ur3", "person": {"posture": "E2", "x": 0.3}, "queries": [{"name": "M1"}]}
    res = recommend_for_scene(new, [db1, db2], objective="time", resamples=300)
    assert [(d.campaign, d.experiment) for d in res.nearest] == [("second", "E2"), ("first", "E1")]
    assert res.nearest[0].distance_m == pytest.approx(0.3)
    assert res.nearest[1].distance_m == pytest.approx(0.3 + POSTURE_M)
    (scene,) = res.recommendation.scenes
    assert (scene.campaign, scene.experiment, scene.best.config) == ("second", "E2", "Best")
    assert res.advice.startswith("from second/E2 at distance 0.30 m (position 0.30): Best: best time")
    with pytest.raises(RecommendError, match="no measured scene with robot 'ur10'; measured robots: ur3"):
        recommend_for_scene({**new, "robot": "ur10"}, [db1])
    with pytest.raises(StoreError, match="no result database"):
        recommend_for_scene(new, [tmp_path / "none.db"])


def test_cli_for_scene(tmp_path):
    db = make_db(tmp_path / "a.db", experiments=("E2",), runs=10)
    scen = tmp_path / "cell.yaml"
    scen.write_text(
        "name: cell\nplanners: [RRT]\nexperiments:\n  - name: N1\n    person: {posture: E2, x: 1.2}\n"
        "    queries:\n      - name: M1\n        start: {joints: [0, -1.57, 1.2, -1.2, -1.57, 0]}\n"
        "        goal: {joints: [0.5, -1.57, 1.2, -1.2, -1.57, 0]}\n"
    )
    out = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "recommend", str(db), "--for-scene", str(scen), "--objective", "time"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "nearest measured scenes" in out.stdout and "advice for the new scene: from synthetic/E2" in out.stdout
    two = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "recommend", str(db), str(db)], capture_output=True, text=True
    )
    assert two.returncode == 2 and "only with --for-scene" in two.stderr
