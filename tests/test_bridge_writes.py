"""How the bridge writes to its clients (issue 11, the bridge under load): the direct way while a client
keeps up, the queued way (shed, never reordered) once its socket pushes back, and the frames it builds
itself being the frames websockets would build."""

from __future__ import annotations

import threading
import time

import pytest
from websockets.frames import Frame, Opcode

from _bridge_util import TIMEOUT_S, lazy_reader, ros_client, running_bridge, wait_until
from hrieval.server import sessions


@pytest.mark.parametrize("size", [0, 1, 125, 126, 127, 65535, 65536, 70000])
@pytest.mark.parametrize("text", [True, False])
def test_server_frame_is_the_frame_websockets_builds(size, text):
    payload = bytes(i % 251 for i in range(size))
    expected = Frame(Opcode.TEXT if text else Opcode.BINARY, payload).serialize(mask=False, extensions=[])
    assert sessions.server_frame(payload, text) == expected


def _publish_stream(bridge, n: int, pause_every: int = 0, pad: int = 300) -> None:
    for i in range(n):
        bridge.publish("/s", {"i": i, "pad": "p" * pad})
        if pause_every and i % pause_every == 0:
            time.sleep(0.002)


@pytest.mark.parametrize("deflate", [False, True], ids=["raw-frames", "permessage-deflate"])
def test_a_client_that_keeps_up_gets_every_message_once_in_order(deflate):
    n = 3000
    with running_bridge(permessage_deflate=deflate) as bridge:
        kwargs = {"max_queue": None} | ({} if deflate else {"compression": None})
        with ros_client(bridge, **kwargs) as a, ros_client(bridge, **kwargs) as b:
            for c in (a, b):
                c.send(op="subscribe", topic="/s")
                c.barrier()
            got: dict[str, list[int]] = {"a": [], "b": []}

            def read(name, client):
                while not got[name] or got[name][-1] != n - 1:
                    got[name].append(client.recv_op("publish", timeout=TIMEOUT_S * 4)["msg"]["i"])

            readers = [threading.Thread(target=read, args=item) for item in (("a", a), ("b", b))]
            for t in readers:
                t.start()
            _publish_stream(bridge, n, pause_every=100)
            for t in readers:
                t.join(TIMEOUT_S * 8)
            assert got["a"] == list(range(n)) and got["b"] == list(range(n))
            stats = bridge.stats()
            assert stats.shed == 0 and stats.dropped_clients == 0 and stats.sent >= 2 * n


def test_clients_in_and_out_of_their_queue_get_the_newest_in_order():
    # The lazy reader reads in bursts: its socket fills (the queued way, old messages shed), drains (the
    # direct way again), fills ... ; what it gets is in order, without repeats, and ends with the newest
    # message. So does a client reading as fast as it can meanwhile (all of them unless the machine is
    # too busy for it to keep up).
    n = 4000
    with (
        running_bridge(max_send_queue_messages=50) as bridge,
        lazy_reader(bridge) as lazy,
        ros_client(bridge, compression=None, max_queue=None) as fast,
    ):
        for c in (lazy, fast):
            c.send(op="subscribe", topic="/s")
            c.barrier()
        fast_got: list[int] = []

        def read_fast():
            while not fast_got or fast_got[-1] != n - 1:
                fast_got.append(fast.recv_op("publish", timeout=TIMEOUT_S * 4)["msg"]["i"])

        reader = threading.Thread(target=read_fast)
        reader.start()
        publisher = threading.Thread(target=_publish_stream, args=(bridge, n, 50, 2000))
        publisher.start()
        lazy_got: list[int] = []
        while not lazy_got or lazy_got[-1] != n - 1:
            for _ in range(5):
                lazy_got.append(lazy.recv_op("publish", timeout=TIMEOUT_S * 4)["msg"]["i"])
                if lazy_got[-1] == n - 1:
                    break
            time.sleep(0.02)
        publisher.join(TIMEOUT_S * 8)
        reader.join(TIMEOUT_S * 8)
        for got in (fast_got, lazy_got):
            assert got == sorted(set(got)) and got[-1] == n - 1
        stats = bridge.stats()
        assert stats.shed == 2 * n - len(lazy_got) - len(fast_got) and len(lazy_got) < n
        assert stats.dropped_clients == 0


def test_status_and_service_replies_keep_their_order_around_topic_messages():
    with running_bridge() as bridge, ros_client(bridge) as c:
        c.send(op="subscribe", topic="/s")
        c.barrier()
        for i in range(200):
            bridge.publish("/s", {"i": i})
            if i == 100:
                # 102 frames: the barrier's reply and messages 0..100
                wait_until(lambda: bridge.stats().sent >= 102, what="the first 101 messages")
                c.send(op="call_service", service="/rosapi/get_time", id="mid")
                c.send(op="publish", topic="/s", msg={"i": "from the client"})
        seen = []
        while len(seen) < 202:
            m = c.recv()
            seen.append(m["msg"]["i"] if m["op"] == "publish" else m["id"])
        # The reply and the client's message come after the 101 messages published before them.
        assert seen.index("mid") >= 101 and seen.index("from the client") > seen.index("mid")
        assert [s for s in seen if isinstance(s, int)] == list(range(200))


# --- the two ways, unit by unit ----------------------------------------------------------------------------------


def _client(write_now=None, max_messages: int = 100):
    from hrieval.server import protocol
    from hrieval.server.clients import Client, QueueLimits
    from hrieval.server.security import TokenBucket

    client = Client(
        id=1, peer="test", limits=QueueLimits(max_messages, 1 << 20), bucket=TokenBucket(rate_per_s=1, burst=1),
        fragments=protocol.FragmentBuffer(max_bytes=1), authenticated=True, abort=lambda reason, hard: None,
    )  # fmt: skip
    client.write_now = write_now
    return client


def test_a_frame_never_overtakes_frames_waiting_in_the_queue():
    from hrieval.server.clients import TextFrame

    written, socket_takes = [], [True]

    def write_now(frame, text):
        if socket_takes[0]:
            written.append(bytes(frame))
        return socket_takes[0]

    client = _client(write_now)
    client.send(TextFrame(b"1"), topic="/t")
    socket_takes[0] = False  # the socket pushes back: 2 and 3 wait
    client.send(TextFrame(b"2"), topic="/t")
    client.send("3")
    socket_takes[0] = True  # it takes more again, but 2 and 3 wait: 4 goes behind them
    client.send(TextFrame(b"4"), topic="/t")
    assert written == [b"1"] and client.queued_messages == 3
    assert [data for data, _ in client.pop_batch(max_frames=10, max_bytes=1 << 20)] == [b"2", b"3", b"4"]
    client.send(TextFrame(b"5"), topic="/t")  # the queue is empty again: the direct way
    assert written == [b"1", b"5"] and client.queued_messages == 0


class _FakeTransport:
    def __init__(self):
        self.writes: list[bytes] = []

    def write(self, data):
        self.writes.append(bytes(data))

    def is_closing(self):
        return False


class _FakeWs:
    def __init__(self):
        from websockets.protocol import State

        self.protocol = type("P", (), {"state": State.OPEN, "extensions": []})()
        self.transport = _FakeTransport()
        self.paused = False


def test_the_direct_way_writes_once_per_client_and_loop_turn_and_frames_once_for_all():
    import asyncio

    from hrieval.server.clients import TextFrame
    from hrieval.server.config import BridgeConfig

    async def scenario():
        counts = {"sent": 0}
        s = sessions.Sessions(BridgeConfig(), None, token="", token_required=False, port=lambda: 0, counts=counts)
        socks = [_FakeWs(), _FakeWs()]
        directs = [sessions.DirectWriter(ws, s) for ws in socks]
        frames = [TextFrame(b"a" * 10), TextFrame(b"b" * 200), TextFrame(b"c")]
        for payload in frames:  # one turn: every frame to every client, as a fan-out does
            per_client = [d.take(payload, True) for d in directs]
            assert per_client == [True, True]
        # framed once: both clients hold the same bytes object; nothing written within the turn
        assert all(a is b for a, b in zip(directs[0].pending, directs[1].pending, strict=True))
        assert all(ws.transport.writes == [] for ws in socks)
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        expected = b"".join(sessions.server_frame(p, True) for p in frames)
        assert [ws.transport.writes for ws in socks] == [[expected], [expected]]
        assert counts["sent"] == 6
        socks[0].paused = True  # websockets' flow control: the transport's buffer is full
        assert directs[0].take(TextFrame(b"x"), True) is False and directs[1].take(TextFrame(b"x"), True) is True
        big = b"y" * sessions.DIRECT_BYTES
        assert directs[1].take(big, True) is False  # beyond the bytes taken in one turn: queue it
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        assert directs[1].take(big, True) is True  # alone in its turn, a big frame goes the direct way

    asyncio.run(scenario())
