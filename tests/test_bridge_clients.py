"""Real rosbridge clients against the bridge: roslibpy (Python) and roslibjs 1.x / 2.x (node).

The node tests need ``node`` and ``npm ci --prefix tests/node`` (see tests/node/README.md).
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
from pathlib import Path

import pytest

from _bridge_util import running_bridge, wait_until
from _node_util import node_skip_reason
from hrieval.server import protocol

NODE_DIR = Path(__file__).parent / "node"
METRICS_TOPIC = "/hrieval/plan_metrics"


def answer_goals_with_metrics(bridge, received: dict[str, list]) -> None:
    """A fake planner: each PoseStamped on huro_move_robot_metric is answered by a metrics message."""

    def on_goal(msg):
        received["goal"].append(msg)
        metrics = {"planner": "RRTConnect", "planning_time_s": 0.021, "stamp": msg["header"]["stamp"]}
        bridge.publish(METRICS_TOPIC, {"data": json.dumps(metrics)}, type="std_msgs/String")

    bridge.subscribe("huro_move_robot_metric", on_goal, type="geometry_msgs/PoseStamped")
    bridge.subscribe("/huro_app_circle", received["circle"].append, type="std_msgs/Bool")


@pytest.fixture
def roslibpy_ros():
    roslibpy = pytest.importorskip("roslibpy")
    opened = []

    def connect(port):
        ros = roslibpy.Ros(host="127.0.0.1", port=port)
        ros.run(timeout=10)
        opened.append(ros)
        return ros

    yield roslibpy, connect
    for ros in opened:  # close before the server stops, or roslibpy keeps reconnecting
        ros.close()


def test_roslibpy_topics_services_and_rosapi(roslibpy_ros):
    roslibpy, connect = roslibpy_ros
    with running_bridge() as bridge:
        received = {"goal": [], "circle": []}
        answer_goals_with_metrics(bridge, received)
        bridge.advertise_service(
            "/hrieval/plan_count", "std_srvs/Trigger", lambda args: {"success": True, "message": "3"}
        )
        ros = connect(bridge.port)
        metrics = []
        got_metrics = threading.Event()

        def on_metrics(msg):
            metrics.append(json.loads(msg["data"]))
            got_metrics.set()

        roslibpy.Topic(ros, METRICS_TOPIC, "std_msgs/String").subscribe(on_metrics)
        circle = roslibpy.Topic(ros, "/huro_app_circle", "std_msgs/Bool")
        goal = roslibpy.Topic(ros, "huro_move_robot_metric", "geometry_msgs/PoseStamped")
        circle.advertise()
        goal.advertise()
        wait_until(lambda: bridge.subscriber_count(METRICS_TOPIC) == 1, what="roslibpy subscription")
        circle.publish(roslibpy.Message({"data": True}))
        stamp = protocol.ros_time()
        goal.publish(
            roslibpy.Message(
                {
                    "header": {"seq": 0, "stamp": stamp, "frame_id": "base_link"},
                    "pose": {
                        "position": {"x": 0.3, "y": 0.0, "z": 0.4},
                        "orientation": {"x": 0, "y": 0, "z": 0, "w": 1},
                    },
                }
            )
        )
        assert got_metrics.wait(5)
        assert metrics[0]["planner"] == "RRTConnect" and metrics[0]["stamp"] == stamp
        assert received["circle"] == [{"data": True}]

        # Services in both directions.
        reply = roslibpy.Service(ros, "/hrieval/plan_count", "std_srvs/Trigger").call(
            roslibpy.ServiceRequest(), timeout=5
        )
        assert reply["message"] == "3"

        def add(request, response):
            response["sum"] = request["a"] + request["b"]
            return True

        add_service = roslibpy.Service(ros, "/add_two_ints", "rospy_tutorials/AddTwoInts")
        add_service.advertise(add)
        wait_until(lambda: "/add_two_ints" in bridge.call_service("/rosapi/services")["services"])
        assert bridge.call_service("/add_two_ints", {"a": 20, "b": 22}) == {"sum": 42}
        with pytest.raises(roslibpy.core.ServiceException, match="does not exist"):
            roslibpy.Service(ros, "/missing", "std_srvs/Trigger").call(roslibpy.ServiceRequest(), timeout=5)

        # rosapi through roslibpy's helpers.
        topics = ros.get_topics()
        assert {"/huro_app_circle", "huro_move_robot_metric", METRICS_TOPIC} <= set(topics)
        assert ros.get_topic_type("/huro_app_circle") == "std_msgs/Bool"
        assert "/add_two_ints" in ros.get_services()
        assert abs(ros.get_time().to_sec() - time.time()) < 5


def _node_ready() -> str | None:
    return node_skip_reason("roslib1", "roslib2")


@pytest.mark.skipif(_node_ready() is not None, reason=_node_ready() or "")
@pytest.mark.parametrize(
    ("flavour", "compression"),
    [("roslib1", "none"), ("roslib2", "none"), ("roslib1", "png"), ("roslib2", "cbor")],
)
def test_roslibjs_client(flavour, compression):
    with running_bridge() as bridge:
        received = {"goal": [], "circle": []}
        answer_goals_with_metrics(bridge, received)
        result = subprocess.run(
            ["node", str(NODE_DIR / "roslib_client.mjs"), str(bridge.port), flavour, compression],
            capture_output=True,
            text=True,
            timeout=30,
            cwd=NODE_DIR,
        )
        assert result.returncode == 0, f"stdout: {result.stdout}\nstderr: {result.stderr}"
        assert result.stdout.startswith(f"OK {flavour} {compression} planner=RRTConnect")
        assert "does not exist" in result.stdout
        wait_until(lambda: received["circle"], what="the Bool on /huro_app_circle")
        assert received["circle"][0] == {"data": True}
        goal = received["goal"][0]
        assert goal["header"]["frame_id"] == "base_link" and set(goal["header"]["stamp"]) == {"secs", "nsecs"}
        assert goal["pose"]["orientation"]["w"] == 1
