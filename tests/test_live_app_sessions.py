"""App sessions written from the bridge (issue 17): the phone app's topics (``/hu_app_user_tracking``,
``/huro_app_circle``, and who / what on ``/hrieval/app_session``) sent by a real rosbridge client (roslibpy)
to ``hrieval serve``'s live loop become app sessions and repetitions in the run's database, beside its plans."""

from __future__ import annotations

import json
import sqlite3
import time

import pytest

from _bridge_util import wait_until
from hrieval.live.app_sessions import AppSessionRecorder, AppSetting, parse_app_setting
from hrieval.store.app import read_app_sessions
from test_serve_live import live_server


def test_parse_app_setting():
    assert parse_app_setting('{"participant": "P07", "exercise": "hold"}') == AppSetting("P07", "hold")
    assert parse_app_setting('{"exercise": "swipe"}') == AppSetting(None, "swipe")
    assert parse_app_setting("{}") == AppSetting()
    for bad, why in (
        ('{"participant": "jane.doe@example.org"}', "anonymous"),
        ('{"participant": "Jane Doe"}', "anonymous"),
        ('{"exercise": ""}', "exercise"),
        ('{"name": "x"}', "unknown key"),
        ("P07", "not JSON"),
        ("[1]", "object"),
        (True, "string"),
    ):
        with pytest.raises(ValueError, match=why):
            parse_app_setting(bad)


def test_the_recorder_opens_counts_and_ends_sessions(tmp_path):
    db = tmp_path / "a.db"
    app = AppSessionRecorder(db, info={"run_id": "r"})
    assert app.participant.startswith("anon-")
    app.repetition(10.0)  # a repetition without tracking opens a session
    app.tracking(True, 10.5)  # already open: nothing new
    app.setting(AppSetting(exercise="hold"), 11.0)
    assert [app.repetition(t) for t in (12.0, 13.0)] == [1, 2]  # counted per exercise
    app.tracking(False, 14.0)
    app.setting(AppSetting(participant="P2"), 15.0)
    app.tracking(True, 16.0)
    app.setting(AppSetting(participant="P3"), 17.0)  # a new participant ends the session
    got = read_app_sessions(db)
    assert [(s.started_at, s.ended_at) for s in got] == [(10.0, 14.0), (16.0, 17.0)]
    assert got[0].participant.startswith("anon-") and got[1].participant == "P2" and got[0].info == {"run_id": "r"}
    assert [(r.exercise, r.count, r.at) for r in got[0].repetitions] == [
        ("touch", 1, 10.0), ("hold", 1, 12.0), ("hold", 2, 13.0)
    ]  # fmt: skip
    assert got[1].repetitions == () and app.session_key is None


def test_app_sessions_from_roslibpy_are_stored_beside_the_plans(tmp_path):
    roslibpy = pytest.importorskip("roslibpy")
    t0 = time.time()
    with live_server(tmp_path, realtime=True) as bridge:
        ros = roslibpy.Ros(host="127.0.0.1", port=bridge.port)
        ros.run(timeout=10)
        try:
            logs = []
            roslibpy.Topic(ros, "/rosout", "rosgraph_msgs/Log").subscribe(logs.append)
            who = roslibpy.Topic(ros, "/hrieval/app_session", "std_msgs/String")
            tracking = roslibpy.Topic(ros, "/hu_app_user_tracking", "std_msgs/Bool")
            circle = roslibpy.Topic(ros, "/huro_app_circle", "std_msgs/Bool")
            for topic in (who, tracking, circle):
                topic.advertise()
            wait_until(
                lambda: all(bridge.subscriber_count(t) >= 1 for t in ("/hrieval/app_session", "/huro_app_circle")),
                what="the live loop's subscriptions",
            )
            who.publish(roslibpy.Message({"data": json.dumps({"participant": "P07", "exercise": "touch"})}))
            tracking.publish(roslibpy.Message({"data": True}))
            for _ in range(3):
                circle.publish(roslibpy.Message({"data": True}))
            circle.publish(roslibpy.Message({"data": False}))  # not a repetition
            who.publish(roslibpy.Message({"data": json.dumps({"exercise": "hold"})}))
            circle.publish(roslibpy.Message({"data": True}))
            tracking.publish(roslibpy.Message({"data": False}))  # the session ends
            who.publish(roslibpy.Message({"data": json.dumps({"participant": "jane.doe@example.org"})}))  # refused
            tracking.publish(roslibpy.Message({"data": True}))  # a second session, still P07's
            circle.publish(roslibpy.Message({"data": True}))

            def stored():
                s = read_app_sessions(tmp_path / "live.db") if (tmp_path / "live.db").exists() else []
                return len(s) == 2 and len(s[1].repetitions) == 1

            wait_until(stored, timeout_s=30, what="the app sessions in the store")
            wait_until(lambda: logs, what="the /rosout warning of the refused participant")
            assert "anonymous" in logs[0]["msg"] and "/hrieval/app_session" in logs[0]["msg"]
        finally:
            ros.close()
    t1 = time.time()

    db = tmp_path / "live.db"
    first, second = read_app_sessions(db)
    assert first.participant == second.participant == "P07"
    assert [(r.exercise, r.count) for r in first.repetitions] == [("touch", 1), ("touch", 2), ("touch", 3), ("hold", 1)]
    assert first.counts() == {"touch": 3, "hold": 1}
    assert [(r.exercise, r.count) for r in second.repetitions] == [("hold", 1)]
    assert t0 <= first.started_at <= first.repetitions[0].at <= first.repetitions[-1].at <= first.ended_at
    assert first.ended_at <= second.started_at <= second.repetitions[0].at <= second.ended_at <= t1  # ended at stop
    # beside the plans: in the live run's campaign, naming the run
    conn = sqlite3.connect(db)
    try:
        ((run_key, campaign_id),) = conn.execute("SELECT run_key, campaign_id FROM dynamic_runs").fetchall()
    finally:
        conn.close()
    assert first.campaign_id == second.campaign_id == campaign_id
    assert first.info["run_id"] == run_key and first.info["experiment"] == "E1"
