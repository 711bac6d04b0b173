"""Per-goal planner choice (issue 17): ``/hrieval/goal_planner`` sets the planner (and time limit) of the goals
on ``huro_move_robot_metric`` that follow; over the served bridge with roslibpy, stored with the planner."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest

from _bridge_util import wait_until
from hrieval.live.storage import read_runs
from hrieval.live.topics import GoalPlanner, parse_goal_planner
from test_serve_live import METRICS, goal_message, live_server


def test_parse_goal_planner_accepts_names_aliases_and_json():
    assert parse_goal_planner("RRTConnect") == GoalPlanner("RRTConnect", None)
    assert parse_goal_planner(" prm ") == GoalPlanner("PRM", None)
    assert parse_goal_planner('{"planner": "KPIECE", "time_limit": 0.25}') == GoalPlanner("KPIECE1", 0.25)
    assert parse_goal_planner('{"time_limit": 2}') == GoalPlanner(None, 2.0)
    assert parse_goal_planner("") == GoalPlanner() == parse_goal_planner("{}")
    for bad, why in (
        ("NoSuchPlanner", "NoSuchPlanner"),
        ('{"planner": "PRM", "limit": 1}', "unknown key"),
        ('{"time_limit": -1}', "time_limit"),
        ('{"time_limit": true}', "time_limit"),
        ("{not json", "not JSON"),
        (3, "string"),
    ):
        with pytest.raises(ValueError, match=why):
            parse_goal_planner(bad)


def test_two_goals_with_different_planners_are_stored_with_their_planners(tmp_path):
    roslibpy = pytest.importorskip("roslibpy")
    with live_server(tmp_path, realtime=True) as bridge:
        ros = roslibpy.Ros(host="127.0.0.1", port=bridge.port)
        ros.run(timeout=10)
        try:
            plans, logs = [], []
            roslibpy.Topic(ros, METRICS, "std_msgs/String").subscribe(lambda m: plans.append(json.loads(m["data"])))
            roslibpy.Topic(ros, "/rosout", "rosgraph_msgs/Log").subscribe(logs.append)
            choose = roslibpy.Topic(ros, "/hrieval/goal_planner", "std_msgs/String")
            goal = roslibpy.Topic(ros, "huro_move_robot_metric", "geometry_msgs/PoseStamped")
            choose.advertise()
            goal.advertise()
            wait_until(lambda: bridge.subscriber_count(METRICS) >= 1, what="roslibpy subscription")

            def ours(stamp):
                return [p for p in plans if p.get("goal_stamp") == stamp]

            choose.publish(roslibpy.Message({"data": "NoSuchPlanner"}))  # rejected, with a /rosout warning
            choose.publish(roslibpy.Message({"data": "PRM"}))
            first = {"secs": 1, "nsecs": 1}
            goal.publish(roslibpy.Message(goal_message("base_link", first)))
            wait_until(lambda: ours(first), timeout_s=30, what="the first goal's plan")
            choose.publish(roslibpy.Message({"data": json.dumps({"planner": "RRT", "time_limit": 0.3})}))
            second = {"secs": 2, "nsecs": 2}
            goal.publish(roslibpy.Message(goal_message("base_link", second, xyz=(0.25, 0.08, 0.38))))
            wait_until(lambda: ours(second), timeout_s=30, what="the second goal's plan")
            p1, p2 = ours(first)[0], ours(second)[0]
            assert p1["planner"] == "PRM" and p2["planner"] == "RRT"
            assert p1["status"] == "EXACT" and p2["status"] == "EXACT"
            assert p2["goal_time_limit_s"] == 0.3 and "goal_time_limit_s" not in p1
            wait_until(lambda: any("NoSuchPlanner" in m.get("msg", "") for m in logs), what="the rejection warning")
        finally:
            ros.close()
    db = tmp_path / "live.db"
    (run,) = read_runs(db)
    assert run.planner == "RRTConnect"  # the loop's own planner
    ext = [r for r in run.records if r.target == "external"]
    assert [r.planner for r in ext] == ["PRM", "RRT"]
    with sqlite3.connect(db) as c:
        rows = c.execute(
            "SELECT r.planner, pc.planner FROM runs r JOIN planner_configs pc ON pc.id = r.planner_config_id "
            "JOIN dynamic_plans p ON p.run_id = r.id WHERE p.target = 'external' ORDER BY p.sequence"
        ).fetchall()
        metrics = c.execute(
            "SELECT DISTINCT planner FROM dynamic_metrics_long WHERE target = 'external' ORDER BY planner"
        ).fetchall()
    assert rows == [("PRM", "PRM"), ("RRT", "RRT")]
    assert metrics == [("PRM",), ("RRT",)]
    assert np.isfinite([r.times_s["ppt"] for r in ext]).all()
