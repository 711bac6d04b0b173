"""Issue 16's hostile clients, each through a real WebSocket: bounded ids, topics, parameters, fields, fragments.

Every test is bounded in time (the client helpers time out after 5 s) and asserts what the hostile client and a
well-behaved one see: a status error that names the field or the limit, nothing changed, nobody disconnected.
"""

from __future__ import annotations

import json
import logging
import resource
import threading

import pytest

from _bridge_util import TIMEOUT_S, lazy_reader, ros_client, running_bridge, wait_until
from hrieval.server import protocol


@pytest.fixture
def no_internal_errors(caplog):
    """Fails the test if the bridge logged an internal error (a traceback) while it ran."""
    caplog.set_level(logging.ERROR, logger="hrieval.server")
    yield
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR and r.name.startswith("hrieval.server")]
    assert not errors, [r.getMessage() for r in errors]


def _statuses(frames: list) -> list[dict]:
    return [f for f in frames if f.get("op") == "status"]


# --- 1. subscription ids ---------------------------------------------------------------------------------------


def test_ten_thousand_subscribe_ids_cost_o1_and_do_not_stall_another_client(no_internal_errors):
    # The id cap is lifted so that all 10,000 ids are stored: before the fix each subscribe re-merged the
    # options of every id (O(n), 10,000 ids ~ 20 s of loop time) and the other client's call timed out.
    cfg = {"max_subscriptions_per_client": 20_000, "rate_burst": 20_000}
    with running_bridge(**cfg) as bridge, ros_client(bridge) as hostile, ros_client(bridge) as other:
        frames = [json.dumps({"op": "subscribe", "topic": "/t", "id": f"s{i}"}) for i in range(10_000)]
        done = threading.Event()

        def flood() -> None:
            for frame in frames:
                hostile.ws.send(frame)
            done.set()

        threading.Thread(target=flood, daemon=True).start()
        for _ in range(5):  # the other client's round trips are answered within the 5 s client timeout
            assert other.call("/rosapi/get_time")["result"] is True
        assert done.wait(TIMEOUT_S)
        hostile.barrier()  # every subscribe was applied within the timeout too
        assert bridge.subscriber_count("/t") == 1  # one delivery per client and topic
        bridge.publish("/t", {"i": 1})
        assert hostile.recv_op("publish")["msg"] == {"i": 1}


def test_subscription_ids_per_client_are_capped_with_a_status_error():
    with running_bridge(max_subscriptions_per_client=5) as bridge, ros_client(bridge) as c, ros_client(bridge) as d:
        for i in range(5):
            c.send(op="subscribe", topic=f"/t{i % 2}", id=f"s{i}")
        c.send(op="subscribe", topic="/t0", id="s0", throttle_rate=0)  # replacing an id is not a new one
        c.send(op="subscribe", topic="/t1", id="extra")
        (status,) = _statuses(c.barrier())
        assert status["id"] == "extra" and "limit 5" in status["msg"] and "unsubscribe first" in status["msg"]
        c.send(op="unsubscribe", topic="/t1", id="s1")
        c.send(op="subscribe", topic="/t1", id="extra")  # one freed, one accepted
        assert _statuses(c.barrier()) == []
        d.send(op="subscribe", topic="/t1", id="x")  # the cap is per client
        assert _statuses(d.barrier()) == []


# --- 2. topics -----------------------------------------------------------------------------------------------------


def test_topic_names_and_counts_are_bounded_so_the_topics_reply_reaches_every_caller(no_internal_errors):
    per_client, total = 256, 2048
    name_len = protocol.MAX_NAME_CHARS
    with running_bridge(rate_burst=10_000) as bridge:
        with ros_client(bridge) as c:
            c.send(op="advertise", topic="/" + "n" * name_len, type="std_msgs/String", id="long")
            (status,) = _statuses(c.barrier())
            assert status["id"] == "long" and "1..256" in status["msg"]
        clients = [ros_client(bridge) for _ in range(total // per_client + 1)]
        hostile = [cm.__enter__() for cm in clients]
        try:
            refused = []
            for k, c in enumerate(hostile):
                for i in range(per_client + 1):
                    name = f"/{k:02d}{i:04d}".ljust(name_len, "x")
                    c.send(op="advertise", topic=name, type="t" * protocol.MAX_TYPE_CHARS, id=f"a{k}.{i}")
                refused.append([s["msg"] for s in _statuses(c.barrier())])
            # each client: its 257th topic refused by the per-client cap; the last client: the bridge is full
            assert all(len(r) == 1 and "already advertises 256 topics (limit 256)" in r[0] for r in refused[:-1])
            assert len(refused[-1]) == per_client + 1
            assert all("the bridge already has 2048 topics (limit 2048)" in m for m in refused[-1])
            with ros_client(bridge) as caller:
                reply = caller.call("/rosapi/topics")  # a default websockets client: 1 MiB max frame
                assert reply["result"] is True and len(reply["values"]["topics"]) == total
                assert len(json.dumps(reply)) < 1 << 20
            assert bridge.stats().dropped_clients == 0
        finally:
            for cm in clients:
                cm.__exit__(None, None, None)
        wait_until(lambda: bridge.stats().topics == 0, what="the topics of the clients that left to go")


def test_client_provided_services_are_capped_per_client():
    with running_bridge(max_services_per_client=3) as bridge, ros_client(bridge) as c:
        for i in range(4):
            c.send(op="advertise_service", service=f"/s{i}", type="std_srvs/Trigger", id=f"adv{i}")
        (status,) = _statuses(c.barrier())
        assert status["id"] == "adv3" and "limit 3" in status["msg"]
        assert "/s3" not in c.call("/rosapi/services")["values"]["services"]


def test_publishing_to_topics_nobody_uses_keeps_nothing():
    with running_bridge() as bridge, ros_client(bridge) as c:
        for i in range(500):
            c.send(op="publish", topic=f"/nobody/{i}", msg={"i": i})
        c.barrier()
        assert bridge.stats().topics == 0 and bridge.stats().published == 500


# --- 3. parameters and a client's private state --------------------------------------------------------------------


def test_parameter_store_is_bounded_per_value_and_in_total(no_internal_errors):
    with running_bridge(max_param_bytes=1000, max_params_total_bytes=3000) as bridge, ros_client(bridge) as c:
        big = c.call("/rosapi/set_param", {"name": "/big", "value": json.dumps("x" * 1000)})
        assert big["result"] is False and "exceeds 1000" in big["values"]
        assert c.call("/rosapi/has_param", {"name": "/big"})["values"] == {"exists": False}
        answers = [c.call("/rosapi/set_param", {"name": f"/p{i}", "value": json.dumps("y" * 900)}) for i in range(4)]
        assert [a["result"] for a in answers] == [True, True, True, False]
        assert "3000-byte limit" in answers[3]["values"]
        assert bridge.stats().params_bytes <= 3000
        c.call("/rosapi/delete_param", {"name": "/p0"})
        assert c.call("/rosapi/set_param", {"name": "/p3", "value": json.dumps("y" * 900)})["result"] is True
        # Overwriting a value counts its new size only.
        assert c.call("/rosapi/set_param", {"name": "/p3", "value": json.dumps("z" * 900)})["result"] is True
        assert c.call("/rosapi/get_param_names")["values"]["names"] == ["/p1", "/p2", "/p3"]


def _rss_mib() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def test_hundred_one_megabyte_params_do_not_grow_the_server():
    value = json.dumps("v" * 1_000_000)
    with running_bridge() as bridge:
        before = _rss_mib()
        with ros_client(bridge) as c:
            for i in range(100):
                assert c.call("/rosapi/set_param", {"name": f"/m{i}", "value": value})["result"] is False
        # Before the bounds: +100 MB held after the client left. Now the values are refused.
        assert _rss_mib() - before < 40 and bridge.stats().params_bytes == 0


def test_a_leaving_caller_drops_its_pending_calls():
    with running_bridge() as bridge, ros_client(bridge) as provider:
        provider.send(op="advertise_service", service="/never", type="std_srvs/Trigger")
        provider.barrier()
        with ros_client(bridge) as caller:
            for i in range(20):
                caller.send(op="call_service", service="/never", id=f"c{i}", timeout=3600)
            caller.barrier()
            assert bridge.stats().pending_calls == 20
            assert len([provider.recv_op("call_service") for _ in range(20)]) == 20  # forwarded, never answered
        wait_until(lambda: bridge.stats().pending_calls == 0, what="the leaving caller's calls to be dropped")


# --- 4. fields beyond range, deep messages: a status error naming the field, no side effect --------------------------


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("queue_length", 2**63, "'queue_length' must be in 0..10000"),
        ("throttle_rate", 10**400, "'throttle_rate' must be in 0..3600000"),
    ],
)
def test_out_of_range_subscribe_options_are_refused_without_effect(no_internal_errors, field, value, expected):
    with running_bridge() as bridge, ros_client(bridge) as c:
        c.send(op="subscribe", topic="/fast", id="s")
        c.ws.send(json.dumps({"op": "subscribe", "topic": "/fast", "id": "s", field: value}))
        (status,) = _statuses(c.barrier())
        assert status["id"] == "s" and expected in status["msg"]
        for i in range(5):  # the refused options did not replace the first subscription's
            bridge.publish("/fast", {"i": i})
        assert [c.recv_op("publish")["msg"]["i"] for _ in range(5)] == list(range(5))
        c.ws.send(json.dumps({"op": "subscribe", "topic": "/other", "id": "o", field: value}))
        assert _statuses(c.barrier())[0]["id"] == "o"
        assert bridge.subscriber_count("/other") == 0 and "/other" not in bridge.topics()


def test_call_service_timeout_beyond_float_range_is_a_status_error(no_internal_errors):
    with running_bridge() as bridge, ros_client(bridge) as c:
        bridge.advertise_service("/s", "std_srvs/Trigger", lambda args: {"ok": True})
        c.ws.send('{"op":"call_service","service":"/s","id":"t","timeout":1' + "0" * 400 + "}")
        status = c.recv_op("status")
        assert status["id"] == "t" and "'timeout' must be in 0..3600" in status["msg"]
        c.assert_silent()  # no service_response: the call was never made


def test_a_message_nested_980_levels_is_a_status_error(no_internal_errors):
    with running_bridge() as bridge, ros_client(bridge) as c:
        got = []
        bridge.subscribe("/deep", got.append)
        c.ws.send('{"op":"publish","topic":"/deep","id":"d","msg":' + '{"a":' * 980 + "1" + "}" * 980 + "}")
        status = c.recv_op("status")
        assert status["id"] == "d" and f"'msg' is nested deeper than {protocol.MAX_DEPTH}" in status["msg"]
        c.send(op="publish", topic="/deep", msg={"a": {"b": 1}})
        wait_until(lambda: got == [{"a": {"b": 1}}], what="the shallow message")


# --- 5. a goal coordinate beyond float range ----------------------------------------------------------------------


def test_goal_coordinate_beyond_float_range_is_a_status_error_not_a_traceback(no_internal_errors):
    from hrieval.live.topics import TOPIC_GOAL, parse_pose_stamped

    with running_bridge() as bridge, ros_client(bridge) as app:
        got = []
        bridge.subscribe(TOPIC_GOAL, got.append, type="geometry_msgs/PoseStamped")
        huge = "1" + "0" * 400
        pose = '{"header":{"frame_id":"base_link"},"pose":{"position":{"x":' + huge + ',"y":0,"z":0.3},'
        pose += '"orientation":{"x":0,"y":0,"z":0,"w":1}}}'
        app.ws.send(f'{{"op":"publish","topic":"{TOPIC_GOAL}","id":"g","msg":{pose}}}')
        status = app.recv_op("status")
        assert status["id"] == "g" and "'msg.pose.position.x' is an integer outside" in status["msg"]
        # 1e400 written as a float is infinity in JSON (as in ROS 1 rosbridge): it reaches the goal parser, which
        # rejects it (the live bridge then warns on /rosout).
        app.ws.send(f'{{"op":"publish","topic":"{TOPIC_GOAL}","msg":{pose.replace(huge, "1e400")}}}')
        wait_until(lambda: len(got) == 1, what="the infinite goal")
        with pytest.raises(ValueError, match="non-finite"):
            parse_pose_stamped(got[0])


# --- 6. fragments ------------------------------------------------------------------------------------------------


def test_fragment_num_equal_to_total_is_refused_and_the_message_still_completes(no_internal_errors):
    # Issue 10's mutant `0 <= num <= total` stores part 2 of 2 and then fails reassembly with a KeyError.
    with running_bridge() as bridge, ros_client(bridge) as c:
        c.send(op="subscribe", topic="/frag")
        c.barrier()
        whole = json.dumps({"op": "publish", "topic": "/frag", "msg": {"data": "x" * 30}})
        half = len(whole) // 2
        c.send(op="fragment", id="f", data=whole[:half], num=0, total=2)
        c.send(op="fragment", id="f", data="junk", num=2, total=2)
        status = c.recv_op("status")
        assert status["id"] == "f" and "'num' is 2, outside 0..total-1" in status["msg"]
        c.send(op="fragment", id="f", data=whole[half:], num=1, total=2)
        assert c.recv_op("publish")["msg"] == {"data": "x" * 30}


def test_fragment_data_counts_against_the_message_size_cap(no_internal_errors):
    limit = 4096
    with running_bridge(max_message_bytes=limit) as bridge, ros_client(bridge) as c:
        c.send(op="subscribe", topic="/frag")
        c.barrier()
        # 3,000 characters of 2 UTF-8 bytes each: each fragment is under the cap, and so is the message in
        # characters (what was counted before), but not in bytes.
        whole = json.dumps({"op": "publish", "topic": "/frag", "msg": {"data": "é" * 3000}}, ensure_ascii=False)
        assert len(whole) < limit < len(whole.encode())
        parts = [whole[i : i + 300] for i in range(0, len(whole), 300)]
        for num, part in enumerate(parts):
            c.send(op="fragment", id="big", data=part, num=num, total=len(parts))
        statuses = _statuses(c.barrier())
        assert len(statuses) == 1 and f"exceeds {limit} bytes" in statuses[0]["msg"]
        # Empty fragments are counted too: a flood of them cannot grow the buffer.
        for num in range(200):
            c.send(op="fragment", id="empty", data="", num=num, total=1000)
        assert any("exceeds" in s["msg"] for s in _statuses(c.barrier()))


# --- issue 11: a steady stream faster than the clients read -------------------------------------------------------


def test_clients_behind_a_fast_stream_are_shed_not_dropped():
    # Ten subscribers that do not read while 3,000 messages are published (before: every one of them was
    # dropped at its 41st waiting frame). Each then reads: the oldest messages were shed, the newest arrive
    # in order, and a quiet topic's message is not shed for the fast one.
    n, queue = 3000, 40
    with running_bridge(max_send_queue_messages=queue) as bridge:
        clients = [lazy_reader(bridge) for _ in range(10)]
        readers = [cm.__enter__() for cm in clients]
        try:
            for r in readers:
                r.send(op="subscribe", topic="/quiet")
                r.send(op="subscribe", topic="/fast")
                r.barrier()
            bridge.publish("/quiet", {"i": -1})
            for i in range(n):
                bridge.publish("/fast", {"i": i, "pad": "p" * 2000})
            wait_until(lambda: bridge.stats().published == n + 1, what="the stream to be queued")
            for r in readers:
                seen, quiet = [], []
                while not seen or seen[-1] != n - 1:
                    message = r.recv_op("publish")
                    (quiet if message["topic"] == "/quiet" else seen).append(message["msg"]["i"])
                assert quiet == [-1] and seen == sorted(seen) and len(seen) < n
            stats = bridge.stats()
            assert stats.dropped_clients == 0 and stats.clients == 10 and stats.shed > 0
        finally:
            for cm in clients:
                cm.__exit__(None, None, None)


def test_merged_subscription_options_follow_every_add_replace_and_remove():
    import asyncio
    import random

    from hrieval.server.clients import Client, QueueLimits, SubOptions, TopicDelivery
    from hrieval.server.security import TokenBucket

    loop = asyncio.new_event_loop()
    try:
        client = Client(
            id=1, peer="test", limits=QueueLimits(10, 1 << 20), bucket=TokenBucket(rate_per_s=1, burst=1),
            fragments=protocol.FragmentBuffer(max_bytes=1), authenticated=True, abort=lambda reason, hard: None,
        )  # fmt: skip
        delivery = TopicDelivery(client, "/t", loop)
        rng = random.Random(7)
        live: dict[int, SubOptions] = {}
        for _ in range(3000):  # against the definition, recomputed from scratch after every step
            sub_id = rng.randrange(40)
            if sub_id in live and rng.random() < 0.4:
                del live[sub_id]
                delivery.remove(sub_id)
            else:
                live.pop(sub_id, None)
                live[sub_id] = SubOptions(
                    throttle_rate_ms=rng.choice([0, 5, 50]), queue_length=rng.choice([0, 1, 3, 9]),
                    compression=rng.choice(["none", "png", "cbor"]), fragment_size=rng.choice([None, 10, 99]),
                )  # fmt: skip
                delivery.add(sub_id, live[sub_id])
            assert client.subscription_ids == len(live)
            if live:
                opts = list(live.values())
                sizes = [o.fragment_size for o in opts if o.fragment_size]
                merged = delivery.options
                assert merged.throttle_rate_ms == min(o.throttle_rate_ms for o in opts)
                assert merged.queue_length == max(o.queue_length for o in opts)
                assert merged.fragment_size == (min(sizes) if sizes else None)
                assert merged.compression == opts[-1].compression
    finally:
        loop.close()
