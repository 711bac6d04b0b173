"""Throughput and latency of the rosbridge endpoint: one publisher, 10 subscribers, loopback.

    python benchmarks/bench_bridge.py [--messages 5000] [--rate 2000] [--subscribers 10] [--reps 3]
                                      [--phases paced,peak,overload] [--roslibpy] [--nice N]

What it measures: the time the bridge adds between a publisher's ``send`` and each subscriber's ``recv``,
and the rate it sustains, with clients cheap enough not to be the bottleneck.

* The bridge runs in this process (its own loop thread, as in the real system). Every client is a child
  process of its own, so none shares the bridge's GIL, nor the publisher's:
  - the publisher: a plain socket speaking WebSocket itself (masking, framing), which sends
    geometry_msgs/PoseStamped ``publish`` ops whose ``header.stamp`` is its monotonic clock (read just
    before each send), at ``--rate`` msgs/s (or as fast as the socket takes them);
  - the ``--subscribers`` subscribers: plain sockets in one process, read with one ``selectors`` loop that
    only splits the bytes into WebSocket frames and keeps (receive time, frame) pairs; the JSON is
    decoded after the run. A subscriber's latency is the monotonic time when the bytes of a frame were
    received (one ``recv``) minus the stamp: same machine, same clock (CLOCK_MONOTONIC is system-wide).
    2-5 us of CPU per frame with the publisher's share, so 20,000 frames/s take a tenth of a core or less;
  - with ``--roslibpy``, one roslibpy subscriber more (Twisted and autobahn, a real Python client), in a
    process of its own: reported apart (its own p50), not in the figures above. It costs much more CPU
    per message than a plain subscriber (Twisted, autobahn, a JSON decode each), hence not by default.
* Each phase is repeated ``--reps`` times, the median repetition (by delivered msgs/s) is reported:
  - ``paced``: ``--messages`` at ``--rate`` msgs/s with the bridge's default limits: the latency under
    the target load (issue 11: >= 2,000 msgs/s to 10 clients, none dropped, nothing lost, p50 <= 5 ms on
    a quiet machine);
  - ``peak``: the same messages as fast as the publisher can send (the inbound rate limit lifted): the
    bridge's peak delivery rate, with TCP pushing back on the publisher when the bridge falls behind;
  - ``overload``: ``--overload-messages`` (20,000, 5 MB) as fast as the publisher can send, plus one
    subscriber that reads nothing until the publisher is done (a phone app sent to the background), then
    drains: once its socket buffers are full, the bridge sheds the oldest waiting messages of the topic
    for that client (as rosbridge's ``queue_length``), closes no connection, and the fast subscribers do
    not wait for it. That subscriber gets the newest message, in order, and the bridge counts the shed.

Reported per phase: published msgs/s, delivered msgs/s (every fast subscriber's frames), p50/p95/p99
latency, the share a fast subscriber did not get (lost), frames out of order (any subscriber), messages
shed, dropped clients, CPU per delivery (bridge process; the clients during the run), and the load
average before each repetition.
Since the machine may be shared, report a run of a reference version next to it, at the same load.
``--nice N`` lowers the niceness of the bridge and its clients by N (root only), said in the output (on
the shared development machine, -20 did not bring the latency down: other jobs ran at -10 too). Bounded:
5,000 messages per repetition by default, a few seconds per repetition on a quiet machine.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import resource
import selectors
import socket
import struct
import subprocess
import sys
import time

PAYLOAD_TOPIC = "/bench/pose"
TYPE = "geometry_msgs/PoseStamped"
_ROLE_TIMEOUT_S = 60.0
#: The publish op with its stamp and seq filled in (compact JSON, like any JSON library writes it).
_PUBLISH = (
    '{"op":"publish","topic":"' + PAYLOAD_TOPIC + '","msg":{"header":{"seq":%d,"stamp":{"secs":%d,"nsecs":%d},'
    '"frame_id":"base"},"pose":{"position":{"x":0.3,"y":-0.1,"z":0.4},'
    '"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}}}}'
)


# --- a minimal WebSocket client over a plain socket (RFC 6455) ------------------------------------------


try:
    from websockets.speedups import apply_mask as _apply_mask  # C, shipped with websockets
except ImportError:  # pragma: no cover

    def _apply_mask(data: bytes, mask: bytes) -> bytes:
        n = len(data)
        return (int.from_bytes(data, "big") ^ int.from_bytes((mask * (n // 4 + 1))[:n], "big")).to_bytes(n, "big")


def client_frame(payload: bytes, opcode: int = 0x1) -> bytes:
    """A masked client frame (FIN set)."""
    mask = os.urandom(4)
    n = len(payload)
    if n < 126:
        head = bytes((0x80 | opcode, 0x80 | n))
    elif n < 1 << 16:
        head = struct.pack("!BBH", 0x80 | opcode, 0xFE, n)
    else:
        head = struct.pack("!BBQ", 0x80 | opcode, 0xFF, n)
    return head + mask + _apply_mask(payload, mask)


class RawClient:
    """One WebSocket connection on a blocking socket; :meth:`feed` splits received bytes into frames."""

    def __init__(self, port: int, *, rcvbuf: int | None = None) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        sock.connect(("127.0.0.1", port))
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall(
            f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode()
        )
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = sock.recv(4096)
            if not chunk:
                raise ConnectionError("the bridge closed the connection during the handshake")
            data += chunk
        head, rest = data.split(b"\r\n\r\n", 1)
        if not head.startswith(b"HTTP/1.1 101"):
            raise ConnectionError(f"handshake refused: {head.splitlines()[0]!r}")
        self.sock = sock
        self.buf = bytearray(rest)
        self.closed = False
        self._frames: list[tuple[int, bytes]] = []

    def send(self, text: str) -> None:
        self.sock.sendall(client_frame(text.encode()))

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        """(opcode, payload) of every whole frame received so far; answers pings, notes a close."""
        buf = self.buf
        buf += data
        frames, pos, end = [], 0, len(buf)
        while end - pos >= 2:
            b0, b1 = buf[pos], buf[pos + 1]
            n, h = b1 & 0x7F, 2
            if n == 126:
                if end - pos < 4:
                    break
                n, h = int.from_bytes(buf[pos + 2 : pos + 4], "big"), 4
            elif n == 127:
                if end - pos < 10:
                    break
                n, h = int.from_bytes(buf[pos + 2 : pos + 10], "big"), 10
            if end - pos < h + n:
                break
            if not b0 & 0x80:
                raise ValueError("a fragmented frame (the bridge sends whole messages)")
            payload = bytes(buf[pos + h : pos + h + n])  # server frames are not masked
            pos += h + n
            opcode = b0 & 0x0F
            if opcode == 0x9:
                self.sock.sendall(client_frame(payload, 0xA))
            elif opcode == 0x8:
                self.closed = True
            else:
                frames.append((opcode, payload))
        del buf[:pos]
        return frames

    def recv_json(self) -> dict:
        """Next text frame as JSON (blocking; for the set-up, not the measured part)."""
        while True:
            self._frames.extend(self.feed(b""))
            while self._frames:
                opcode, payload = self._frames.pop(0)
                if opcode == 0x1:
                    return json.loads(payload)
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                raise ConnectionError("the bridge closed the connection")
            self.buf += chunk

    def barrier(self) -> None:
        """Returns once the bridge handled every op sent before (a service call answered in order)."""
        self.send(json.dumps({"op": "call_service", "service": "/rosapi/get_time", "id": "barrier"}))
        while self.recv_json().get("id") != "barrier":
            pass


# --- client roles (child processes) ---------------------------------------------------------------------


def role_subscribers(port: int, n: int, count: int, slow: bool) -> dict:
    """``count`` subscribers on one selectors loop (or one slow one); returns their frames' latencies."""
    clients = [RawClient(port) for _ in range(count)]
    for c in clients:
        c.send(json.dumps({"op": "subscribe", "topic": PAYLOAD_TOPIC, "type": TYPE}))
        c.barrier()
    print("ready", flush=True)
    last = b'"seq":%d,' % (n - 1)  # the bridge may shed older messages, never the newest of a topic
    records: list[list[tuple[int, bytes]]] = [[] for _ in clients]
    done = [False] * count
    sel = selectors.DefaultSelector()
    for i, c in enumerate(clients):
        c.sock.setblocking(False)
        if not slow:
            sel.register(c.sock, selectors.EVENT_READ, i)
    if slow:  # reads nothing until the parent says the publisher is done (a line on stdin), then drains
        sel.register(sys.stdin, selectors.EVENT_READ, -1)
    cpu0, first = None, None
    deadline = time.monotonic() + _ROLE_TIMEOUT_S
    while not all(done) and time.monotonic() < deadline:
        for key, _ in sel.select(timeout=1.0):
            i = key.data
            if i < 0:
                sys.stdin.readline()
                sel.unregister(sys.stdin)
                sel.register(clients[0].sock, selectors.EVENT_READ, 0)
                continue
            c = clients[i]
            try:
                data = c.sock.recv(1 << 18)
            except BlockingIOError:
                continue
            t = time.monotonic_ns()
            if cpu0 is None:
                cpu0, first = time.process_time(), t
            if not data:
                c.closed = True
            for opcode, payload in c.feed(data):
                if opcode == 0x1:
                    records[i].append((t, payload))
                    if last in payload:
                        done[i] = True
            if c.closed or done[i]:
                done[i] = True
                sel.unregister(c.sock)
    cpu = time.process_time() - (cpu0 or time.process_time())
    last_ns = max((frames[-1][0] for frames in records if frames), default=None)
    latencies, received, out_of_order = [], [], 0
    for frames in records:
        seqs = []
        for t, payload in frames:
            message = json.loads(payload)
            if message.get("op") != "publish":
                continue
            stamp = message["msg"]["header"]["stamp"]
            latencies.append((t - (stamp["secs"] * 1_000_000_000 + stamp["nsecs"])) / 1e6)
            seqs.append(message["msg"]["header"]["seq"])
        out_of_order += sum(b <= a for a, b in zip(seqs, seqs[1:], strict=False))
        received.append(len(seqs))
    for c in clients:
        c.sock.close()
    return {
        "latencies_ms": latencies,
        "received": received,
        "closed": sum(c.closed for c in clients),
        "out_of_order": out_of_order,
        "cpu_s": cpu,
        "first_ns": first,
        "last_ns": last_ns,
    }


def role_publisher(port: int, n: int, rate: float) -> dict:
    """Advertise, then ``n`` messages at ``rate`` msgs/s (0: as fast as the socket takes them)."""
    pub = RawClient(port)
    pub.send(json.dumps({"op": "advertise", "topic": PAYLOAD_TOPIC, "type": TYPE}))
    pub.barrier()
    sock, frame, clock = pub.sock, client_frame, time.monotonic_ns
    cpu0 = time.process_time()
    start_ns = time.monotonic_ns()
    start = start_ns / 1e9
    for i in range(n):
        if rate:
            ahead = start + i / rate - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
        ns = clock()
        sock.sendall(frame((_PUBLISH % (i, ns // 1_000_000_000, ns % 1_000_000_000)).encode()))
    published_s = time.monotonic() - start
    cpu = time.process_time() - cpu0
    pub.barrier()  # the bridge read everything
    sock.close()
    return {"published_s": published_s, "cpu_s": cpu, "start_ns": start_ns}


def role_roslibpy(port: int, n: int) -> dict:
    """One roslibpy subscriber; its latencies are measured in its callback."""
    import threading

    import roslibpy

    ros = roslibpy.Ros(host="127.0.0.1", port=port)
    ros.run(timeout=10)
    latencies: list[float] = []
    done = threading.Event()

    def on_message(msg: dict) -> None:
        stamp = msg["header"]["stamp"]
        latencies.append((time.monotonic_ns() - (stamp["secs"] * 1_000_000_000 + stamp["nsecs"])) / 1e6)
        if msg["header"]["seq"] == n - 1:
            done.set()

    topic = roslibpy.Topic(ros, PAYLOAD_TOPIC, TYPE)
    topic.subscribe(on_message)
    print("ready", flush=True)
    done.wait(_ROLE_TIMEOUT_S)
    topic.unsubscribe()
    ros.close()
    return {"latencies_ms": latencies}


def role_main(argv: list[str]) -> None:
    role, port, n = argv[0], int(argv[1]), int(argv[2])
    if role == "publisher":
        result = role_publisher(port, n, float(argv[3]))
    elif role == "subscribers":
        result = role_subscribers(port, n, int(argv[3]), slow=False)
    elif role == "slow":
        result = role_subscribers(port, n, 1, slow=True)
    else:
        result = role_roslibpy(port, n)
    print(json.dumps(result), flush=True)


# --- bridge side (this process) -------------------------------------------------------------------------


def percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


#: Bridge settings of each phase: paced uses the defaults; peak and overload lift the inbound rate limit
#: (a flood is what it is there to stop), the send-queue bounds stay the defaults.
PHASE_LIMITS = {
    "paced": {},
    "peak": {"rate_msgs_per_s": 1e6, "rate_burst": 1e6},
    "overload": {"rate_msgs_per_s": 1e6, "rate_burst": 1e6},
}


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _spawn(role: str, *args: object) -> subprocess.Popen:
    """A client process (it inherits this process's niceness)."""
    cmd = [sys.executable, __file__, "--role", role, *map(str, args)]
    return subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def _ready(proc: subprocess.Popen) -> None:
    line = proc.stdout.readline()
    if line.strip() != "ready":
        proc.kill()
        raise RuntimeError(f"a benchmark client failed to start (exit {proc.wait()})")


def _result(proc: subprocess.Popen, say: str = "") -> dict:
    out, _ = proc.communicate(say, timeout=_ROLE_TIMEOUT_S + 30)
    if proc.returncode != 0:
        raise RuntimeError(f"a benchmark client failed (exit {proc.returncode})")
    return json.loads(out.strip().splitlines()[-1])


def run_rep(name: str, args, rate: float) -> dict:
    from hrieval.server.bridge import BridgeServer

    load = os.getloadavg()[0]
    slow = name == "overload"
    n = args.overload_messages if slow else args.messages
    with BridgeServer(port=0, **PHASE_LIMITS[name]) as bridge:
        port = bridge.port
        procs = {"subscribers": _spawn("subscribers", port, n, args.subscribers)}
        _ready(procs["subscribers"])
        if slow:
            procs["slow"] = _spawn("slow", port, n)
            _ready(procs["slow"])
        if args.roslibpy:
            procs["roslibpy"] = _spawn("roslibpy", port, n)
            _ready(procs["roslibpy"])
        expected = args.subscribers + slow + args.roslibpy
        deadline = time.monotonic() + 10
        while bridge.subscriber_count(PAYLOAD_TOPIC) < expected and time.monotonic() < deadline:
            time.sleep(0.01)
        cpu0 = _cpu_s()
        pub = _spawn("publisher", port, n, rate)
        published = _result(pub)
        results = {role: _result(proc, "publisher done\n" if role == "slow" else "") for role, proc in procs.items()}
        bridge_cpu = _cpu_s() - cpu0
        stats = bridge.stats()
    fast = results["subscribers"]
    lat = fast["latencies_ms"]
    delivered = sum(fast["received"])
    # From the publisher's first send to the last frame a fast subscriber received.
    window_s = (fast["last_ns"] - published["start_ns"]) / 1e9 if fast["last_ns"] else float("nan")
    rep = {
        "published_per_s": n / published["published_s"],
        "delivered_per_s": delivered / window_s,
        "p50_ms": percentile(lat, 0.50),
        "p95_ms": percentile(lat, 0.95),
        "p99_ms": percentile(lat, 0.99),
        "lost_pct": 100.0 * (1.0 - delivered / (n * args.subscribers)),
        "out_of_order": fast["out_of_order"],
        "shed": stats.shed,
        "dropped_clients": stats.dropped_clients,
        "load": load,
        "bridge_us_per_delivery": 1e6 * bridge_cpu / max(1, delivered),
        "clients_us_per_delivery": 1e6 * (fast["cpu_s"] + published["cpu_s"]) / max(1, delivered),
    }
    if slow:
        s = results["slow"]
        rep["slow_received"] = sum(s["received"])
        rep["out_of_order"] += s["out_of_order"]
        rep["slow_closed"] = s["closed"]
    if args.roslibpy:
        r = results["roslibpy"]["latencies_ms"]
        rep["roslibpy_p50_ms"] = percentile(r, 0.50)
        rep["roslibpy_received"] = len(r)
    return rep


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--role":
        role_main(sys.argv[2:])
        return
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--messages", type=int, default=5000, help="messages per repetition (default 5000)")
    parser.add_argument(
        "--overload-messages", type=int, default=20000, help="messages of the overload phase (default 20000)"
    )
    parser.add_argument("--rate", type=float, default=2000.0, help="paced phase, msgs/s (default 2000)")
    parser.add_argument("--subscribers", type=int, default=10, help="fast subscribers (default 10)")
    parser.add_argument("--reps", type=int, default=3, help="repetitions of each phase (default 3)")
    parser.add_argument("--phases", default="paced,peak,overload", help="comma-separated (default all three)")
    parser.add_argument(
        "--roslibpy", action="store_true", help="add a roslibpy subscriber (its own process; reported apart)"
    )
    parser.add_argument("--nice", type=int, default=0, help="lower the niceness by N (root only; default 0)")
    args = parser.parse_args()
    if args.roslibpy:
        try:
            import roslibpy  # noqa: F401
        except ImportError:
            parser.error("--roslibpy needs roslibpy: pip install 'hrieval[rosbridge]'")
    if args.nice:
        os.nice(-args.nice)
    t0 = time.monotonic()
    print(
        f"bridge benchmark: {args.messages} PoseStamped, 1 publisher -> {args.subscribers} subscribers"
        f"{' + 1 roslibpy' if args.roslibpy else ''}, loopback, each client its own process, median of "
        f"{args.reps}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}"
        f"{f', niceness -{args.nice}' if args.nice else ''}"
    )
    for name in args.phases.split(","):
        rate = args.rate if name == "paced" else 0.0
        reps = [run_rep(name, args, rate) for _ in range(args.reps)]
        m = sorted(reps, key=lambda x: x["delivered_per_s"])[len(reps) // 2]
        extra = ""
        if "slow_received" in m:
            extra += f"; slow subscriber got {m['slow_received']}, closed {m['slow_closed']}"
        if "roslibpy_p50_ms" in m:
            extra += f"; roslibpy p50 {m['roslibpy_p50_ms']:.2f} ms ({m['roslibpy_received']} received)"
        shown = f"{rate:g} msgs/s" if rate else "max"
        print(
            f"{name:>8} ({shown:>11}): published {m['published_per_s']:6.0f} msgs/s, delivered "
            f"{m['delivered_per_s']:6.0f} msgs/s in all, p50 {m['p50_ms']:.2f} ms, p95 {m['p95_ms']:.2f} ms, "
            f"p99 {m['p99_ms']:.2f} ms, lost {m['lost_pct']:.1f} %, out of order {m['out_of_order']}, "
            f"shed {m['shed']}, dropped clients {m['dropped_clients']}{extra}; CPU per delivery: bridge "
            f"{m['bridge_us_per_delivery']:.1f} us, clients {m['clients_us_per_delivery']:.1f} us"
        )
        spread = ", ".join(
            f"{r['delivered_per_s']:.0f}/{r['p50_ms']:.2f}/{r['lost_pct']:.1f}/{r['load']:.1f}" for r in reps
        )
        print(f"          reps (delivered msgs/s / p50 ms / lost % / load average): {spread}")
    print(f"total {time.monotonic() - t0:.1f} s")


if __name__ == "__main__":
    main()
