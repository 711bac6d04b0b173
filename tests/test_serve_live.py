"""The real live loop behind the served bridge (``attach_to_bridge``), driven by real rosbridge clients:
roslibpy, and roslibjs 1.x / 2.x in node (``tests/node/roslib_client.mjs live``).

Each test starts ``serve()`` on 127.0.0.1 (ephemeral port) and ``attach_to_bridge`` on a thread with E1,
RRTConnect and the ground-truth scene, and stops both. The browser test of the app and the dashboard
against the same loop is ``tests/test_app_browser.py``.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from _bridge_util import wait_until
from _node_util import node_skip_reason
from hrieval.live.loop import LoopConfig
from hrieval.live.topics import attach_to_bridge, parse_pose_stamped, plan_metrics_message
from hrieval.server.app import serve

NODE_DIR = Path(__file__).parent / "node"
METRICS = "/hrieval/plan_metrics"
LOOP = "/hrieval/loop_state"
GOAL_XYZ = (0.25, 0.0, 0.40)
FACING_XYZW = (0.0, 0.7071068, 0.0, 0.7071068)  # tool0 z towards the person (+x)
CONFIG = LoopConfig(simulated_touch=False, time_limit_s=0.5)


def goal_message(frame_id: str = "base_link", stamp: dict | None = None, xyz=GOAL_XYZ) -> dict:
    x, y, z = xyz
    qx, qy, qz, qw = FACING_XYZW
    return {
        "header": {"seq": 1, "stamp": stamp or {"secs": int(time.time()), "nsecs": 0}, "frame_id": frame_id},
        "pose": {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}},
    }


@contextlib.contextmanager
def live_server(tmp_path: Path, *, realtime: bool = False, **options) -> Iterator:
    """``serve()`` + ``attach_to_bridge`` on a thread; yields the bridge once the loop published its state."""
    db = tmp_path / "live.db"
    stop = threading.Event()
    errors: list[BaseException] = []
    with serve(host="127.0.0.1", port=0, db_path=db, report_dir=tmp_path / "report") as bridge:
        first_state = threading.Event()
        probe = bridge.subscribe(LOOP, lambda msg: first_state.set(), type="std_msgs/String")

        def run() -> None:
            try:
                attach_to_bridge(
                    bridge, experiment="E1", planner="RRTConnect", input="ground_truth", db_path=str(db),
                    stop=stop, realtime=realtime, config=CONFIG, **options,
                )  # fmt: skip
            except BaseException as exc:  # reported below
                errors.append(exc)

        thread = threading.Thread(target=run, name="test-live", daemon=True)
        thread.start()
        try:
            assert first_state.wait(60), errors
            probe.unsubscribe()
            yield bridge
        finally:
            stop.set()
            thread.join(30)
        assert not thread.is_alive(), "attach_to_bridge did not return after stop"
        assert not errors, errors


def tool0_position(q) -> np.ndarray:
    from hrieval.robot.kinematics import Kinematics
    from hrieval.robot.model import load_robot

    model = load_robot("ur3")
    return Kinematics(model, ["tool0"]).poses(np.asarray(q, float)[None, :], ["tool0"])[0, 0, :3, 3]


def test_parse_pose_stamped_accepts_the_robot_frames_only():
    for frame in ("base_link", "world", "", "/base_link"):
        goal = parse_pose_stamped(goal_message(frame))
        np.testing.assert_allclose(goal.position, GOAL_XYZ)
        assert abs(np.linalg.norm(goal.orientation_xyzw) - 1) < 1e-12
    for bad, why in (
        (goal_message("map"), "frame_id 'map'"),
        ({"pose": {"position": {"x": 1}}}, "PoseStamped"),
        (goal_message() | {"pose": {"position": {"x": 0, "y": 0, "z": 0}, "orientation": dict.fromkeys("xyzw", 0)}},
         "zero"),
    ):  # fmt: skip
        with pytest.raises(ValueError, match=why):
            parse_pose_stamped(bad)


def test_roslibpy_drives_the_real_loop(tmp_path):
    roslibpy = pytest.importorskip("roslibpy")
    with live_server(tmp_path, realtime=True) as bridge:
        circles = []
        bridge.subscribe("/huro_app_circle", circles.append, type="std_msgs/Bool")
        ros = roslibpy.Ros(host="127.0.0.1", port=bridge.port)
        ros.run(timeout=10)
        try:
            plans, joints, states, logs = [], [], [], []
            roslibpy.Topic(ros, METRICS, "std_msgs/String").subscribe(lambda m: plans.append(json.loads(m["data"])))
            roslibpy.Topic(ros, "/joint_states", "sensor_msgs/JointState").subscribe(joints.append)
            roslibpy.Topic(ros, LOOP, "std_msgs/String").subscribe(lambda m: states.append(json.loads(m["data"])))
            roslibpy.Topic(ros, "/rosout", "rosgraph_msgs/Log").subscribe(logs.append)
            tracking = roslibpy.Topic(ros, "/hu_app_user_tracking", "std_msgs/Bool")
            circle = roslibpy.Topic(ros, "/huro_app_circle", "std_msgs/Bool")
            goal = roslibpy.Topic(ros, "huro_move_robot_metric", "geometry_msgs/PoseStamped")
            for topic in (tracking, circle, goal):
                topic.advertise()
            wait_until(lambda: bridge.subscriber_count(METRICS) >= 1 and states, what="roslibpy subscriptions")
            assert states[-1]["status"] == "waiting for the app"
            assert states[-1]["experiment"] == "E1" and states[-1]["planner"] == "RRTConnect"

            tracking.publish(roslibpy.Message({"data": True}))
            circle.publish(roslibpy.Message({"data": True}))
            goal.publish(roslibpy.Message(goal_message("map")))  # rejected, with a /rosout warning
            stamp = {"secs": int(time.time()), "nsecs": 123_456}
            sent = time.time()
            goal.publish(roslibpy.Message(goal_message("base_link", stamp)))

            def ours():
                return [p for p in plans if p.get("goal_stamp") == stamp]

            wait_until(lambda: ours(), timeout_s=20, what="the metrics of the goal's plan")
            plan = ours()[0]
            assert plan["status"] == "EXACT" and plan["outcome"] == "completed", plan
            assert plan["target"] == "external" and plan["goal_frame"] == "base_link"
            assert plan["length"] > 0 and plan["tcp_length_m"] > 0 and plan["trajectory_s"] > 0
            assert 0 < plan["planning_time_s"] < 0.5 + 0.5
            assert set(plan["times_s"]) == {"plan", "interpolate", "simplify", "process"}
            assert plan["clearance_min_m"] > 0 and plan["min_separation_m"] > 0 and plan["collisions"] == 0
            np.testing.assert_allclose(plan["goal_position_m"], GOAL_XYZ, atol=1e-4)
            assert plan["experiment"] == "E1" and plan["planner"] == "RRTConnect" and plan["input"] == "ground_truth"
            assert plan["stamp"]["secs"] >= int(sent)

            # The robot moved there: joint states streamed during the move, the last one before the metrics
            # puts tool0 at the goal.
            wait_until(lambda: any(j["header"]["seq"] for j in joints), what="joint states")
            end = plan["stamp"]["secs"] + plan["stamp"]["nsecs"] * 1e-9
            stamps = [j["header"]["stamp"]["secs"] + j["header"]["stamp"]["nsecs"] * 1e-9 for j in joints]
            during = [j for j, s in zip(joints, stamps, strict=True) if end - plan["executed_s"] - 0.05 <= s <= end]
            # Streamed, not one at the end: at least a quarter of the nominal 30 Hz (a loaded 2-core machine
            # delivered 9 of 18.5 in one run; a move that sent none, or only its last state, gives 0-1).
            assert len(during) >= max(3, 0.25 * 30 * plan["executed_s"]), (len(during), plan["executed_s"])
            final = during[-1]
            assert final["name"][0] == "shoulder_pan_joint" and len(final["position"]) == 6
            assert final["header"]["frame_id"] == "" and set(final["header"]["stamp"]) == {"secs", "nsecs"}
            np.testing.assert_allclose(tool0_position(final["position"]), GOAL_XYZ, atol=2e-3)
            assert len({tuple(np.round(j["position"], 4)) for j in during}) > 5  # it moved

            wait_until(lambda: logs, what="the /rosout warning")
            assert logs[0]["level"] == 4 and "frame_id 'map'" in logs[0]["msg"]
            assert circles == [{"data": True}]
            assert any(s["status"] == "executing (goal)" for s in states)
            assert any(s["status"] != "waiting for the app" for s in states)  # tracking started the loop
        finally:
            ros.close()
        n_plans = len(plans)

    # Stopped cleanly: the run and every plan published are stored, the summary written.
    db = sqlite3.connect(tmp_path / "live.db")
    try:
        rows = db.execute(
            "SELECT p.sequence, p.target, r.status_name, p.outcome FROM dynamic_plans p JOIN runs r ON r.id = p.run_id "
            "ORDER BY p.sequence"
        ).fetchall()
        (summary,) = db.execute("SELECT summary FROM dynamic_runs").fetchone()
    finally:
        db.close()
    assert (plan["iteration"], "external", "EXACT", "completed") in rows
    assert len(rows) >= n_plans - 1  # the latched one a subscriber may see twice aside
    assert json.loads(summary)["plans"] == len(rows)


def test_loop_state_and_scene_are_published_and_stop_is_clean(tmp_path):
    received = {"scene": [], "state": [], "rate": [], "plans": []}
    with live_server(tmp_path) as bridge:
        bridge.subscribe("/hrieval/scene", lambda m: received["scene"].append(json.loads(m["data"])))
        bridge.subscribe("/hrieval/scene_rate", lambda m: received["rate"].append(m["data"]))
        bridge.subscribe(LOOP, lambda m: received["state"].append(json.loads(m["data"])))
        bridge.subscribe(METRICS, lambda m: received["plans"].append(json.loads(m["data"])))
        bridge.publish("/hu_app_user_tracking", {"data": True}, type="std_msgs/Bool")
        wait_until(lambda: received["plans"], timeout_s=20, what="the loop's first plan")
        wait_until(lambda: received["rate"], timeout_s=5, what="a scene rate")
        scene = received["scene"][-1]
        plan = received["plans"][0]
        # A plan of the loop itself: mode 1 tracks the person.
        assert plan["mode"] == "tracking" and plan["target"] == "track" and plan["status"] == "EXACT"
        assert plan["iteration"] == 0 and "goal_stamp" not in plan
        # The scene: the arm as a chain base -> tool0, the person's body, its occupied cells.
        assert scene["version"] == 1 and scene["frame"] == "world" and len(scene["robot_points"]) == 8
        assert scene["robot_points"][0] == [0.0, 0.0, 0.0]
        assert {c["name"] for c in scene["person_capsules"]} >= {"torso", "head"}
        assert 50 < len(scene["occupied"]) <= 20_000 and scene["voxel_m"] == 0.05
        occupied = np.asarray(scene["occupied"])
        assert occupied[:, 0].min() > 0.5  # the person, in front of the robot (+x)
        assert received["rate"][-1] > 0
        statuses = [s["status"] for s in received["state"]]
        assert "executing" in statuses
        # Pause: tracking off, the loop stops stepping once its move ended.
        bridge.publish("/hu_app_user_tracking", {"data": False}, type="std_msgs/Bool")
        wait_until(lambda: received["state"][-1]["status"].startswith("paused"), timeout_s=10, what="paused")
        since = len(received["plans"])
        time.sleep(0.5)
        assert len(received["plans"]) == since
    assert received["state"][-1]["status"] == "stopped"
    assert received["state"][-1]["iteration"] == received["plans"][-1]["iteration"]


def test_plan_metrics_message_has_no_non_finite_numbers():
    from hrieval.live.records import LivePlanRecord

    rec = LivePlanRecord(
        run_id="r", sequence=3, mode=2, target="left", experiment="E1", planner="RRTConnect", input="depth",
        seed=0, scene_time_s=1.0, wall_start=1.0, wall_end=2.5, start=(0.0,) * 6, goal_position=(0.4, 0.0, 0.2),
        goal_orientation_xyzw=FACING_XYZW, status="TIMEOUT", reason="no solution", metrics={"length": float("nan")},
        times_s={"ppt": 0.5, "it": 0.0, "st": 0.0, "pt": 0.001, "T": 0.501}, metrics_time_s=0.001,
        outcome="not_executed",
    )  # fmt: skip
    msg = plan_metrics_message(rec)
    json.dumps(msg, allow_nan=False)
    assert msg["mode"] == "reaching" and msg["iteration"] == 3 and "length" not in msg
    assert msg["planning_time_s"] == 0.501 and msg["times_s"]["plan"] == 0.5
    assert "min_separation_m" not in msg and msg["stamp"] == {"secs": 2, "nsecs": 500_000_000}


def _node_ready() -> str | None:
    return node_skip_reason("roslib1", "roslib2")


@pytest.mark.skipif(_node_ready() is not None, reason=_node_ready() or "")
@pytest.mark.parametrize(("flavour", "compression"), [("roslib1", "none"), ("roslib2", "cbor")])
def test_roslibjs_moves_the_real_robot(tmp_path, flavour, compression):
    with live_server(tmp_path) as bridge:
        result = subprocess.run(
            ["node", str(NODE_DIR / "roslib_client.mjs"), str(bridge.port), flavour, compression, "live"],
            capture_output=True,
            text=True,
            timeout=30,
            cwd=NODE_DIR,
        )
        assert result.returncode == 0, f"stdout: {result.stdout}\nstderr: {result.stderr}"
    prefix = f"OK live {flavour} {compression} "
    line = next(x for x in result.stdout.splitlines() if x.startswith(prefix))
    seen = json.loads(line[len(prefix) :])
    assert seen["status"] == "EXACT" and seen["outcome"] == "completed" and seen["target"] == "external"
    assert seen["length"] > 0 and seen["tcp_length_m"] > 0 and seen["planner"] == "RRTConnect"
    np.testing.assert_allclose(seen["goal_position_m"], GOAL_XYZ, atol=1e-4)
    assert seen["joint_states"] >= 5 and seen["joint_names"] == 6
    assert "waiting for the app" in seen["states"] and "executing (goal)" in seen["states"]


def test_a_goal_s_move_stops_when_the_person_steps_into_it(tmp_path):
    from hrieval.live.topics import LiveBridge

    plans = []
    with serve(host="127.0.0.1", port=0) as bridge:
        bridge.subscribe(METRICS, lambda m: plans.append(json.loads(m["data"])), type="std_msgs/String")
        live = LiveBridge(
            bridge, experiment="E1", planner="RRTConnect", input="ground_truth", db_path=None, realtime=False,
            config=CONFIG,
        ).start()  # fmt: skip
        try:
            # Tracking is not started: the goal is served with a warm-up of 0.5 s (scene time), then planned
            # and executed (0.6 s). The hand reaches where the phone is going while it moves.
            goal = np.asarray(GOAL_XYZ)
            live.operator.intrude(live.loop.clock.now() + 0.55, goal + [0.06, 0.0, 0.0], duration_s=0.25)
            bridge.publish("huro_move_robot_metric", goal_message(), type="geometry_msgs/PoseStamped")
            wait_until(lambda: plans, timeout_s=15, what="the goal's plan")
        finally:
            live.close()
    plan = plans[0]
    assert plan["target"] == "external" and plan["status"] == "EXACT"
    assert plan["outcome"] == "stopped" and plan["stops"] == 1, plan
    assert plan["executed_s"] < plan["trajectory_s"]  # stopped along the path, before the goal
    assert plan["collisions"] == 0 and plan["min_separation_m"] > 0
    assert live.error is None
