"""Pure parts of the bridge, without a socket: frame validation, compression, fragments, security helpers."""

from __future__ import annotations

import json
import time

import cbor2
import pytest

from hrieval.server import protocol, security
from hrieval.server.static import StaticSite, content_type


def _nested(levels: int) -> dict:
    """An object ``levels`` deep: {"a": {"a": ... {} }}."""
    value: dict = {}
    for _ in range(levels - 1):
        value = {"a": value}
    return value


@pytest.mark.parametrize(
    "message",
    [
        {"op": "advertise", "topic": "/huro_app_circle", "type": "std_msgs/Bool", "latch": False, "queue_size": 100},
        {"op": "unadvertise", "topic": "/huro_app_circle", "id": "advertise:/huro_app_circle:1"},
        {"op": "publish", "topic": "huro_move_robot_metric", "msg": {}, "latch": False},
        {
            "op": "subscribe",
            "topic": "/t",
            "type": "std_msgs/Bool",
            "id": "subscribe:/t:2",
            "compression": "png",
            "throttle_rate": 0,
            "queue_length": 0,
        },
        {"op": "subscribe", "topic": "/t", "compression": None, "fragment_size": None},
        {"op": "unsubscribe", "topic": "/t", "id": 7},
        {"op": "advertise_service", "service": "/s", "type": "std_srvs/Trigger"},
        {"op": "unadvertise_service", "service": "/s"},
        {"op": "call_service", "service": "/s", "args": {}, "id": "call_service:/s:3"},
        {"op": "call_service", "service": "/s", "args": [1, 2]},
        {"op": "service_response", "id": "x", "values": "error text", "result": False},
        {"op": "set_level", "level": "none"},
        {
            "op": "auth",
            "mac": "t",
            "client": "a",
            "dest": "b",
            "rand": "c",
            "t": {"secs": 0, "nsecs": 0},
            "level": "admin",
            "end": {"secs": 0, "nsecs": 0},
        },
        {"op": "fragment", "id": "f", "data": "{", "num": 0, "total": 2},
        {"op": "status", "level": "info", "msg": "hello"},
    ],
)
def test_every_op_accepts_what_real_clients_send(message):
    assert protocol.parse_frame(json.dumps(message)) == message


@pytest.mark.parametrize(
    ("message", "fragment"),
    [
        ({"op": "publish", "topic": "/a", "msg": {}, "latch": 1}, "'latch' must be a boolean"),
        ({"op": "subscribe", "topic": "/a", "throttle_rate": True}, "must be an integer"),
        ({"op": "subscribe", "topic": "/a", "throttle_rate": 1.5}, "must be an integer"),
        ({"op": "subscribe", "topic": "/a", "fragment_size": 0}, "'fragment_size' must be in 1.."),
        ({"op": "subscribe", "topic": ""}, "1..256"),
        ({"op": "subscribe", "topic": "/" + "a" * 256}, "1..256"),
        ({"op": "advertise", "topic": "/a", "type": "t" * 129}, "'type' must be at most 128"),
        ({"op": "subscribe", "topic": "/a", "queue_length": 2**63}, "'queue_length' must be in 0..10000"),
        ({"op": "subscribe", "topic": "/a", "throttle_rate": 10**400}, "'throttle_rate' must be in 0..3600000"),
        ({"op": "call_service", "service": "/s", "timeout": 10**400}, "'timeout' must be in 0..3600"),
        ({"op": "call_service", "service": "/s", "timeout": -1.0}, "'timeout' must be in 0..3600"),
        ({"op": "publish", "topic": "/a", "msg": {"x": 10**400}}, "'msg.x' is an integer outside"),
        ({"op": "publish", "topic": "/a", "msg": {"v": [1, 2**64]}}, r"'msg.v\[1\]' is an integer outside"),
        ({"op": "call_service", "service": "/s", "args": _nested(101)}, "'args' is nested"),
        ({"op": "fragment", "id": "f", "data": "", "num": 2, "total": 2}, "'num' is 2, outside 0..total-1"),
        ({"op": "subscribe", "topic": "/a\n"}, "whitespace"),
        ({"op": "call_service", "service": "/s", "timeout": "soon"}, "must be an integer or a number"),
        ({"op": "fragment", "id": "f", "data": "", "num": 3, "total": 2}, "outside"),
        ({"op": "advertise", "topic": "/a"}, "needs field 'type'"),
        ({"op": "service_response", "values": {}}, "needs field 'id'"),
        ({"op": 5}, "missing string field 'op'"),
    ],
)
def test_validation_messages_say_what_is_wrong(message, fragment):
    # (the num == total case catches the mutant `0 <= num <= total` that survived the earlier suite)
    with pytest.raises(protocol.ProtocolError, match=fragment):
        protocol.validate(message)


def test_unknown_op_lists_the_supported_ones():
    with pytest.raises(protocol.ProtocolError) as err:
        protocol.validate({"op": "advertise_action", "id": "a1"})
    assert err.value.id == "a1" and "call_service" in str(err.value)


@pytest.mark.parametrize("text", ["{}", '{"op":"publish"}', "x" * 3, "é" * 1000, json.dumps({"k": "🤖" * 77})])
def test_png_roundtrip(text):
    frame = protocol.png_frame(text)
    outer = json.loads(frame)
    assert outer["op"] == "png"
    assert protocol.decode_png_frame(outer["data"]) == text


def test_cbor_frame_carries_the_json_values():
    frame = protocol.publish_frame("/img", protocol.encode_json({"data": b"\x01\x02", "w": 2, "f": [0.5, 1.0]}))
    assert cbor2.loads(protocol.cbor_frame(frame)) == {
        "op": "publish",
        "topic": "/img",
        "msg": {"data": "AQI=", "w": 2, "f": [0.5, 1.0]},
    }


def test_fragments_split_and_reassemble_in_any_order():
    frame = json.dumps({"op": "publish", "topic": "/a", "msg": {"data": "q" * 100}})
    parts = [json.loads(p) for p in protocol.fragment_frames(frame, fragment_size=30, id="m1")]
    n = -(-len(frame) // 30)
    assert len(parts) == n and all(p["total"] == n and len(p["data"]) <= 30 for p in parts)
    buffer = protocol.FragmentBuffer(max_bytes=1000)
    results = [buffer.add(p) for p in reversed(parts)]
    assert results[:-1] == [None] * (n - 1) and results[-1] == frame


def test_fragment_buffer_is_bounded():
    buffer = protocol.FragmentBuffer(max_bytes=200, max_pending=2)
    with pytest.raises(protocol.ProtocolError, match="exceeds 200 bytes"):
        buffer.add({"id": "a", "data": "x" * 140, "num": 0, "total": 2})
    assert buffer.pending_bytes == 0
    buffer.add({"id": "b", "data": "x", "num": 0, "total": 2})
    buffer.add({"id": "c", "data": "x", "num": 0, "total": 2})
    with pytest.raises(protocol.ProtocolError, match="pending"):
        buffer.add({"id": "d", "data": "x", "num": 0, "total": 2})


def test_fragment_data_counts_utf8_bytes_and_per_fragment_overhead():
    overhead = protocol.FRAGMENT_OVERHEAD_BYTES
    buffer = protocol.FragmentBuffer(max_bytes=10 * overhead)
    buffer.add({"id": "u", "data": "é" * 10, "num": 0, "total": 3})  # 10 characters, 20 UTF-8 bytes
    assert buffer.pending_bytes == 20 + overhead
    buffer.add({"id": "u", "data": "é" * 5, "num": 0, "total": 3})  # a resent part replaces the old one
    assert buffer.pending_bytes == 10 + overhead
    # Empty fragments are not free: nine more exhaust a cap of ten overheads.
    with pytest.raises(protocol.ProtocolError, match="exceeds"):
        for i in range(9):
            buffer.add({"id": f"e{i}", "data": "", "num": 0, "total": 2})
    buffer.clear()
    assert buffer.pending_bytes == 0


def test_ros_time_conventions():
    assert protocol.ros_time(1.25) == {"secs": 1, "nsecs": 250_000_000}
    assert abs(protocol.ros_time_to_s(protocol.ros_time()) - time.time()) < 1
    assert protocol.ros_time_to_s({"sec": 3, "nanosec": 500_000_000}) == 3.5
    assert protocol.same_type("geometry_msgs/PoseStamped", "geometry_msgs/msg/PoseStamped")
    assert protocol.same_type("", "std_msgs/Bool")
    assert not protocol.same_type("std_msgs/Bool", "std_msgs/String")


@pytest.mark.parametrize(
    ("origin", "host", "allowed", "ok"),
    [
        (None, "127.0.0.1:9090", (), True),
        ("http://127.0.0.1:9090", "127.0.0.1:9090", (), True),
        ("http://localhost:9090", "127.0.0.1:9090", (), True),
        ("http://[::1]:9090", "localhost:9090", (), True),
        ("http://192.168.1.5:9090", "192.168.1.5:9090", (), True),
        ("http://192.168.1.5:9091", "192.168.1.5:9090", (), False),
        ("https://robot.lab", "robot.lab", (), True),  # behind a TLS proxy: both default to 443
        ("http://robot.lab:8080", "robot.lab", (), False),
        ("http://evil.example", "127.0.0.1:9090", (), False),
        ("http://evil.example", "127.0.0.1:9090", ("http://evil.example",), True),
        ("http://evil.example", "127.0.0.1:9090", ("*",), True),
        ("null", "127.0.0.1:9090", (), False),
        ("file://", "127.0.0.1:9090", (), False),
        ("http://127.0.0.1:9090", None, (), False),
    ],
)
def test_origin_allowed(origin, host, allowed, ok):
    assert security.origin_allowed(origin, host, allowed) is ok


def test_loopback_and_token_helpers():
    assert all(map(security.is_loopback_host, ["127.0.0.1", "127.3.2.1", "::1", "[::1]", "localhost"]))
    assert not any(map(security.is_loopback_host, ["0.0.0.0", "", "192.168.0.2", "example.com"]))
    assert security.split_host_port("[::1]:90", None) == ("::1", 90)
    assert security.split_host_port("Host.Example", 80) == ("host.example", 80)
    assert security.presented_token("/app?token=abc&x=1", None, 9090) == "abc"
    assert security.presented_token("/app", "a=1; hrieval_token_9090=xyz", 9090) == "xyz"
    assert security.presented_token("/app", "hrieval_token_9091=xyz", 9090) is None
    assert security.token_matches("abc", "abc") and not security.token_matches(None, "abc")


def test_token_bucket_allows_the_burst_then_the_rate():
    bucket = security.TokenBucket(rate_per_s=1000.0, burst=10)
    assert sum(bucket.take() for _ in range(50)) in range(10, 13)
    time.sleep(0.02)
    assert sum(bucket.take() for _ in range(50)) in range(9, 25)


def test_static_site_resolution(tmp_path):
    (tmp_path / "app").mkdir()
    (tmp_path / "index.html").write_text("i")
    (tmp_path / "app" / "index.html").write_text("a")
    site = StaticSite(tmp_path)
    assert site.resolve("/") == tmp_path / "index.html"
    assert site.resolve("/app") == tmp_path / "app" / "index.html"
    assert site.resolve("/app/index.html?x#y") == tmp_path / "app" / "index.html"
    assert site.resolve("/app/../../etc/passwd") is None
    assert site.resolve("relative") is None
    assert content_type(tmp_path / "x.mjs") == "text/javascript; charset=utf-8"
    assert content_type(tmp_path / "x.unknownext") == "application/octet-stream"
