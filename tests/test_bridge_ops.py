"""rosbridge v2 ops through a real socket: topics, latch, throttle, services, rosapi, errors, compression."""

from __future__ import annotations

import base64
import io
import json
import time

import cbor2
import pytest
from PIL import Image

from _bridge_util import ros_client, running_bridge, wait_until
from hrieval.server import protocol

POSE = {
    "header": {"seq": 1, "stamp": {"secs": 1700000000, "nsecs": 5}, "frame_id": "base_link"},
    "pose": {"position": {"x": 0.3, "y": -0.1, "z": 0.4}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1.0}},
}


@pytest.fixture
def bridge():
    with running_bridge() as server:
        yield server


def test_advertise_publish_subscribe_between_clients(bridge):
    with ros_client(bridge) as sub, ros_client(bridge) as pub:
        sub.send(op="subscribe", topic="/chatter", type="std_msgs/String", id="s1")
        sub.barrier()
        pub.send(op="advertise", topic="/chatter", type="std_msgs/String", id="a1")
        pub.send(op="publish", topic="/chatter", msg={"data": "hi"})
        assert sub.recv() == {"op": "publish", "topic": "/chatter", "msg": {"data": "hi"}}
        assert pub.barrier() == []  # the publisher did not subscribe: nothing echoed, no status
        assert bridge.topics() == {"/chatter": "std_msgs/String"}


def test_publisher_receives_its_own_message_when_subscribed(bridge):
    with ros_client(bridge) as c:
        c.send(op="subscribe", topic="/loop", type="std_msgs/Bool")
        c.send(op="publish", topic="/loop", msg={"data": True})
        assert c.recv_op("publish")["msg"] == {"data": True}


def test_type_mismatch_is_refused_with_status(bridge):
    with ros_client(bridge) as c:
        c.send(op="advertise", topic="/t", type="std_msgs/Bool")
        c.send(op="advertise", topic="/t", type="std_msgs/String", id="adv-2")
        status = c.recv_op("status")
        assert status["level"] == "error" and status["id"] == "adv-2"
        assert "std_msgs/Bool" in status["msg"]
        # ROS 2 spelling of the same type is the same type.
        c.send(op="subscribe", topic="/t", type="std_msgs/msg/Bool")
        assert c.barrier() == []


def test_unadvertise_removes_the_topic(bridge):
    with ros_client(bridge) as c:
        c.send(op="advertise", topic="/gone", type="std_msgs/Bool")
        assert "/gone" in c.call("/rosapi/topics")["values"]["topics"]
        c.send(op="unadvertise", topic="/gone")
        assert "/gone" not in c.call("/rosapi/topics")["values"]["topics"]


def test_topic_names_are_exact_not_normalised(bridge):
    with ros_client(bridge) as c:
        c.send(op="subscribe", topic="/huro_move_robot_metric", type="geometry_msgs/PoseStamped")
        c.send(op="subscribe", topic="huro_move_robot_metric", type="geometry_msgs/PoseStamped")
        c.barrier()
        bridge.publish("huro_move_robot_metric", POSE)
        message = c.recv_op("publish")
        assert message["topic"] == "huro_move_robot_metric" and message["msg"] == POSE
        c.assert_silent()


def test_several_subscriptions_deliver_once_and_unsubscribe_by_id(bridge):
    with ros_client(bridge) as c:
        c.send(op="subscribe", topic="/n", id="s1")
        c.send(op="subscribe", topic="/n", id="s2")
        c.barrier()
        bridge.publish("/n", {"data": 1})
        assert c.recv_op("publish")["msg"] == {"data": 1}
        assert c.barrier() == []  # one copy per client and topic, as rosbridge does
        c.send(op="unsubscribe", topic="/n", id="s1")
        c.barrier()
        bridge.publish("/n", {"data": 2})
        assert c.recv_op("publish")["msg"] == {"data": 2}
        c.send(op="unsubscribe", topic="/n", id="s2")
        c.barrier()
        bridge.publish("/n", {"data": 3})
        assert c.barrier() == []
        # Without an id, every subscription of the client to the topic goes.
        c.send(op="subscribe", topic="/n", id="s3")
        c.send(op="subscribe", topic="/n", id="s4")
        c.send(op="unsubscribe", topic="/n")
        c.barrier()
        bridge.publish("/n", {"data": 4})
        assert c.barrier() == []
        assert bridge.subscriber_count("/n") == 0


def test_latched_message_reaches_late_subscribers_until_its_publisher_leaves(bridge):
    with ros_client(bridge) as pub:
        pub.send(op="advertise", topic="/state", type="std_msgs/String", latch=True)
        pub.send(op="publish", topic="/state", msg={"data": "ready"})
        pub.barrier()
        with ros_client(bridge) as late:
            late.send(op="subscribe", topic="/state", type="std_msgs/String")
            assert late.recv_op("publish")["msg"] == {"data": "ready"}
    wait_until(lambda: bridge.stats().clients == 0, what="publisher gone")
    with ros_client(bridge) as later:
        later.send(op="subscribe", topic="/state")
        assert later.barrier() == []


def test_in_process_latch_and_publish_level_latch(bridge):
    bridge.publish("/map_ready", {"data": True}, type="std_msgs/Bool", latch=True)
    with ros_client(bridge) as c:
        c.send(op="publish", topic="/goal", msg={"data": 7}, latch=True)
        c.send(op="subscribe", topic="/map_ready")
        c.send(op="subscribe", topic="/goal")
        received = [c.recv_op("publish"), c.recv_op("publish")]
    assert {m["topic"]: m["msg"] for m in received} == {"/map_ready": {"data": True}, "/goal": {"data": 7}}


def test_throttle_rate_drops_messages_inside_the_window(bridge):
    with ros_client(bridge) as c:
        c.send(op="subscribe", topic="/fast", throttle_rate=300)
        c.barrier()
        for i in range(5):
            bridge.publish("/fast", {"data": i})
        assert c.recv_op("publish")["msg"] == {"data": 0}
        c.assert_silent(0.2)
        time.sleep(0.15)  # the 300 ms window has passed
        bridge.publish("/fast", {"data": 5})
        assert c.recv_op("publish")["msg"] == {"data": 5}


def test_throttle_with_queue_length_keeps_the_newest(bridge):
    with ros_client(bridge) as c:
        c.send(op="subscribe", topic="/q", throttle_rate=100, queue_length=2)
        c.barrier()
        start = time.monotonic()
        for i in range(10):
            bridge.publish("/q", {"data": i})
        got = [c.recv_op("publish")["msg"]["data"] for _ in range(3)]
        elapsed = time.monotonic() - start
        assert got == [0, 8, 9]
        assert elapsed >= 0.18  # two releases, 100 ms apart after the first message
        c.assert_silent(0.15)


def test_service_forwarded_between_two_clients(bridge):
    with ros_client(bridge) as provider, ros_client(bridge) as caller:
        provider.send(op="advertise_service", service="/add_two_ints", type="rospy_tutorials/AddTwoInts")
        provider.barrier()
        caller.send(op="call_service", service="/add_two_ints", args={"a": 2, "b": 3}, id="c-1")
        request = provider.recv_op("call_service")
        assert request["service"] == "/add_two_ints" and request["args"] == {"a": 2, "b": 3}
        assert request["id"] != "c-1"  # the bridge's own id towards the provider
        provider.send(op="service_response", service="/add_two_ints", id=request["id"], values={"sum": 5}, result=True)
        reply = caller.recv_op("service_response")
        assert reply == {
            "op": "service_response",
            "service": "/add_two_ints",
            "values": {"sum": 5},
            "result": True,
            "id": "c-1",
        }
        # A provider's failure is passed on with its message.
        caller.send(op="call_service", service="/add_two_ints", args={"a": 1}, id="c-2")
        request = provider.recv_op("call_service")
        provider.send(op="service_response", id=request["id"], values="b missing", result=False)
        reply = caller.recv_op("service_response")
        assert reply["result"] is False and reply["values"] == "b missing" and reply["id"] == "c-2"
        assert "/add_two_ints" in caller.call("/rosapi/services")["values"]["services"]
        assert caller.call("/rosapi/service_type", {"service": "/add_two_ints"})["values"] == {
            "type": "rospy_tutorials/AddTwoInts"
        }


def test_missing_service_answers_result_false_not_status(bridge):
    with ros_client(bridge) as c:
        reply = c.call("/no_such_service", {"x": 1})
        assert reply["result"] is False and "does not exist" in reply["values"]
        assert reply["service"] == "/no_such_service"


def test_service_call_fails_when_provider_leaves_or_times_out(bridge):
    with ros_client(bridge) as caller:
        with ros_client(bridge) as provider:
            provider.send(op="advertise_service", service="/slow", type="std_srvs/Trigger")
            provider.barrier()
            caller.send(op="call_service", service="/slow", id="left")
            provider.recv_op("call_service")
        reply = caller.recv_op("service_response")
        assert reply["id"] == "left" and reply["result"] is False and "went away" in reply["values"]
        assert "/slow" not in caller.call("/rosapi/services")["values"]["services"]
        with ros_client(bridge) as provider:
            provider.send(op="advertise_service", service="/mute", type="std_srvs/Trigger")
            provider.barrier()
            reply = caller.call("/mute", timeout=0.2)
            assert reply["result"] is False and "timed out" in reply["values"]


def test_rosapi_services(bridge):
    bridge.publish("/hrieval/plan_metrics", {"data": "{}"}, type="std_msgs/String")
    with ros_client(bridge) as c:
        c.send(op="advertise", topic="/huro_app_circle", type="std_msgs/Bool")
        topics = c.call("/rosapi/topics")["values"]
        pairs = dict(zip(topics["topics"], topics["types"], strict=True))
        assert pairs == {"/huro_app_circle": "std_msgs/Bool", "/hrieval/plan_metrics": "std_msgs/String"}
        assert c.call("/rosapi/topic_type", {"topic": "/huro_app_circle"})["values"] == {"type": "std_msgs/Bool"}
        assert c.call("/rosapi/topics_for_type", {"type": "std_msgs/Bool"})["values"] == {
            "topics": ["/huro_app_circle"]
        }
        services = c.call("/rosapi/services")["values"]["services"]
        assert {"/rosapi/topics", "/rosapi/get_time", "/rosapi/services", "/rosapi/topic_type"} <= set(services)
        stamp = c.call("/rosapi/get_time")["values"]["time"]
        assert set(stamp) == {"secs", "nsecs"} and abs(protocol.ros_time_to_s(stamp) - time.time()) < 5
        assert c.call("/rosapi/nodes")["values"] == {"nodes": ["/hrieval_bridge"]}
        c.call("/rosapi/set_param", {"name": "/speed", "value": "0.5"})
        assert c.call("/rosapi/get_param", {"name": "/speed"})["values"] == {"value": "0.5"}
        assert c.call("/rosapi/get_param_names")["values"] == {"names": ["/speed"]}
        # The rosapi services cannot be taken over by a client.
        c.send(op="advertise_service", service="/rosapi/topics", type="rosapi/Topics", id="steal")
        assert c.recv_op("status")["id"] == "steal"


@pytest.mark.parametrize(
    ("frame", "expected"),
    [
        ("{not json", "malformed JSON"),
        ("[1, 2]", "JSON object"),
        ('{"id": "x"}', "'op'"),
        ('{"op": "send_action_goal", "id": "g1"}', "unknown op"),
        ('{"op": "publish", "topic": "/a", "id": 4}', "needs field 'msg'"),
        ('{"op": "subscribe", "topic": 5}', "must be a string"),
        ('{"op": "subscribe", "topic": "/a b"}', "whitespace"),
        ('{"op": "subscribe", "topic": "/a", "throttle_rate": -1}', "'throttle_rate' must be in 0.."),
        ('{"op": "subscribe", "topic": "/a", "compression": "cbor-raw"}', "not supported"),
        ('{"op": "publish", "topic": "/a", "msg": [1]}', "must be an object"),
        ('{"op": "set_level", "level": "debug"}', "valid levels"),
        ('{"op": "call_service"}', "needs field 'service'"),
    ],
)
def test_malformed_input_gets_a_status_error_and_the_bridge_carries_on(bridge, frame, expected):
    with ros_client(bridge) as bad, ros_client(bridge) as good:
        good.send(op="subscribe", topic="/ok")
        good.barrier()
        bad.ws.send(frame)
        status = bad.recv_op("status")
        assert status["level"] == "error" and expected in status["msg"], status
        if '"id"' in frame:
            assert status["id"] == json.loads(frame)["id"]
        bad.send(op="publish", topic="/ok", msg={"data": 1})
        assert good.recv_op("publish")["msg"] == {"data": 1}
        assert bad.barrier() == []


def test_binary_garbage_and_deep_nesting_are_malformed_input(bridge):
    with ros_client(bridge) as c:
        c.ws.send(b"\xff\xfe\x00")
        assert "malformed JSON" in c.recv_op("status")["msg"]
        c.ws.send("[" * 200_000 + "]" * 200_000)
        assert "malformed JSON" in c.recv_op("status")["msg"]
        assert c.call("/rosapi/get_time")["result"] is True


def test_set_level_none_silences_status_and_auth_is_accepted(bridge):
    with ros_client(bridge) as c:
        c.send(op="auth", mac="anything", client="c", dest="d", rand="r", t=0, level="user", end=0)
        c.send(op="status", level="info", msg="client-side status is ignored")
        assert c.barrier() == []
        c.send(op="set_level", level="none")
        c.ws.send("{broken")
        assert c.barrier() == []
        c.send(op="set_level", level="error")
        c.ws.send("{broken")
        assert c.recv_op("status")["level"] == "error"


def test_inbound_fragments_are_reassembled(bridge):
    with ros_client(bridge) as c:
        c.send(op="subscribe", topic="/frag")
        c.barrier()
        whole = json.dumps({"op": "publish", "topic": "/frag", "msg": {"data": "x" * 50}})
        parts = [whole[i : i + 20] for i in range(0, len(whole), 20)]
        for num, part in reversed(list(enumerate(parts))):
            c.send(op="fragment", id="f1", data=part, num=num, total=len(parts))
        assert c.recv_op("publish")["msg"] == {"data": "x" * 50}


def test_outbound_fragments_when_asked(bridge):
    with ros_client(bridge) as c:
        c.send(op="subscribe", topic="/big", fragment_size=16)
        c.barrier()
        bridge.publish("/big", {"data": "y" * 40})
        first = c.recv_op("fragment")
        parts = [first] + [c.recv_op("fragment") for _ in range(first["total"] - 1)]
        assert [p["num"] for p in parts] == list(range(first["total"]))
        whole = json.loads("".join(p["data"] for p in parts))
        assert whole == {"op": "publish", "topic": "/big", "msg": {"data": "y" * 40}}


def test_cbor_and_png_compressed_delivery_decode_to_the_same_message(bridge):
    with ros_client(bridge) as cb, ros_client(bridge) as png, ros_client(bridge) as plain:
        cb.send(op="subscribe", topic="huro_move_robot_metric", compression="cbor")
        png.send(op="subscribe", topic="huro_move_robot_metric", compression="png")
        plain.send(op="subscribe", topic="huro_move_robot_metric")
        for c in (cb, png, plain):
            c.barrier()
        bridge.publish("huro_move_robot_metric", POSE, type="geometry_msgs/PoseStamped")
        expected = {"op": "publish", "topic": "huro_move_robot_metric", "msg": POSE}
        binary = cb.ws.recv(timeout=5)
        assert isinstance(binary, bytes) and cbor2.loads(binary) == expected
        frame = png.recv_op("png")
        # Decode as roslibjs does: the raw RGB bytes are the JSON text (newline padded).
        image = Image.open(io.BytesIO(base64.b64decode(frame["data"])))
        assert image.mode == "RGB"
        assert json.loads(image.tobytes().decode("utf-8")) == expected
        assert plain.recv() == expected


def test_in_process_api(bridge):
    import threading

    received, threads = [], []

    def on_circle(msg):
        received.append(msg)
        threads.append(threading.current_thread().name)

    sub = bridge.subscribe("/huro_app_circle", on_circle, type="std_msgs/Bool")

    def add(args):
        return {"sum": args["a"] + args["b"]}

    def broken(args):
        raise RuntimeError("planner not ready")

    bridge.advertise_service("/add", "rospy_tutorials/AddTwoInts", add)
    bridge.advertise_service("/broken", "std_srvs/Trigger", broken)
    with ros_client(bridge) as c:
        c.send(op="publish", topic="/huro_app_circle", msg={"data": True})
        wait_until(lambda: received, what="callback")
        assert received == [{"data": True}] and threads == ["hrieval-bridge-callbacks"]
        assert c.call("/add", {"a": 1, "b": 2})["values"] == {"sum": 3}
        failed = c.call("/broken")
        assert failed["result"] is False and "planner not ready" in failed["values"]
        # In-process call of a client-provided service, answered by the test thread through the socket.
        c.send(op="advertise_service", service="/app/progress", type="std_srvs/Trigger")
        c.barrier()
        answer = {}
        caller = threading.Thread(target=lambda: answer.update(bridge.call_service("/app/progress", {"q": 1})))
        caller.start()
        request = c.recv_op("call_service")
        c.send(op="service_response", id=request["id"], values={"success": True, "message": "2/3"}, result=True)
        caller.join(5)
        assert answer == {"success": True, "message": "2/3"}
    assert bridge.call_service("/add", {"a": 4, "b": 5}) == {"sum": 9}
    with pytest.raises(Exception, match="does not exist"):
        bridge.call_service("/nope")
    sub.unsubscribe()
    assert bridge.subscriber_count("/huro_app_circle") == 0


def test_in_process_publish_validation_and_bytes(bridge):
    from hrieval.errors import ServerError

    with ros_client(bridge) as c:
        c.send(op="subscribe", topic="/img")
        c.barrier()
        bridge.publish("/img", {"data": b"\x00\x01\xff", "stamp": protocol.ros_time(12.5)})
        msg = c.recv_op("publish")["msg"]
        assert base64.b64decode(msg["data"]) == b"\x00\x01\xff"
        assert msg["stamp"] == {"secs": 12, "nsecs": 500_000_000}
    with pytest.raises(ServerError, match="cannot be encoded"):
        bridge.publish("/img", {"data": object()})
    with pytest.raises(ServerError, match="dict"):
        bridge.publish("/img", [1, 2])  # type: ignore[arg-type]
    with pytest.raises(ServerError, match="whitespace"):
        bridge.publish("bad name", {})
    bridge.publish("/typed", {"data": True}, type="std_msgs/Bool")
    wait_until(lambda: "/typed" in bridge.topics())
    with pytest.raises(ServerError, match="std_msgs/Bool"):
        bridge.publish("/typed", {"data": "x"}, type="std_msgs/String")


def test_callback_errors_do_not_stop_other_callbacks(bridge):
    got = []
    bridge.subscribe("/x", lambda msg: 1 / 0)
    bridge.subscribe("/x", got.append)
    bridge.publish("/x", {"data": 1})
    bridge.publish("/x", {"data": 2})
    wait_until(lambda: len(got) == 2, what="both messages")
    assert got == [{"data": 1}, {"data": 2}]
