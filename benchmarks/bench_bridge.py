"""Throughput and latency of the rosbridge endpoint: one publisher, 10 subscribers, loopback.

    python benchmarks/bench_bridge.py [--messages 5000] [--rate 2000] [--subscribers 10] [--reps 3]

The bridge runs in this process (its own loop thread, as in the real system). The clients run in a child
process, so they do not share the bridge's GIL: one publisher and ``--subscribers`` plain ``websockets``
subscribers on one asyncio loop, plus one roslibpy subscriber (Twisted thread) when roslibpy is installed.
The publisher sends geometry_msgs/PoseStamped messages whose ``header.stamp`` is its monotonic clock; a
subscriber's latency is its receive time minus that stamp (same machine, same clock).

Three phases, each repeated ``--reps`` times (the median repetition is reported):

* ``paced``: ``--messages`` messages at ``--rate`` messages/s with the bridge's default limits: the latency
  under the target load (issue 11: >= 2,000 msgs/s to 10 clients, none dropped, p50 <= 5 ms when quiet);
* ``overload``: the same messages as fast as the publisher can send, the per-client rate limit lifted but
  the default send-queue bounds kept: what a client that falls behind gets (the oldest messages of the
  topic are shed, the connection stays);
* ``burst``: as ``overload`` with the send-queue bounds lifted too: the bridge's peak delivery rate.

Reported per phase: published msgs/s, delivered msgs/s (every subscriber's copies), p50/p95 latency, the
share of messages a subscriber did not get (shed), dropped clients, and the load average before the phase.
Bounded: 5,000 messages per repetition by default, well under a minute in all.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import resource
import subprocess
import sys
import threading
import time

PAYLOAD_TOPIC = "/bench/pose"


def pose(i: int) -> dict:
    ns = time.monotonic_ns()
    return {
        "header": {"seq": i, "stamp": {"secs": ns // 1_000_000_000, "nsecs": ns % 1_000_000_000}, "frame_id": "base"},
        "pose": {"position": {"x": 0.3, "y": -0.1, "z": 0.4}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
    }


def latency_s(msg: dict, now_ns: int) -> float:
    stamp = msg["header"]["stamp"]
    return (now_ns - (stamp["secs"] * 1_000_000_000 + stamp["nsecs"])) / 1e9


# --- client side (child process) ------------------------------------------------------------------------


async def _barrier(ws) -> None:
    await ws.send(json.dumps({"op": "call_service", "service": "/rosapi/get_time", "id": "barrier"}))
    while json.loads(await ws.recv()).get("id") != "barrier":
        pass


async def _subscriber(ws, n: int, latencies: list[float], done_at: list[float], counts: list[int]) -> None:
    """Read until the last message (seq n - 1): the bridge may shed older ones, never the newest."""
    from websockets.exceptions import ConnectionClosed

    got = 0
    try:
        while True:
            message = json.loads(await ws.recv())
            if message.get("op") != "publish":
                continue
            latencies.append(latency_s(message["msg"], time.monotonic_ns()))
            got += 1
            if message["msg"]["header"]["seq"] == n - 1:
                break
    except ConnectionClosed:  # dropped by the bridge: counted in its stats, its losses in lost %
        pass
    counts.append(got)
    done_at.append(time.monotonic())


def _roslibpy_subscriber(port: int, n: int):
    """A roslibpy subscriber on its Twisted thread; returns (latencies, done event, done_at, ros)."""
    import roslibpy

    ros = roslibpy.Ros(host="127.0.0.1", port=port)
    ros.run(timeout=10)
    latencies: list[float] = []
    done, done_at = threading.Event(), []

    def on_message(msg):
        latencies.append(latency_s(msg, time.monotonic_ns()))
        if msg["header"]["seq"] == n - 1:  # the last one (older ones may have been shed)
            done_at.append(time.monotonic())
            done.set()

    topic = roslibpy.Topic(ros, PAYLOAD_TOPIC, "geometry_msgs/PoseStamped")
    topic.subscribe(on_message)
    return latencies, done, done_at, ros, topic


async def _one_rep(port: int, n: int, rate: float | None, subscribers: int, with_roslibpy: bool) -> dict:
    from websockets.asyncio.client import connect

    url = f"ws://127.0.0.1:{port}"
    subs = [await connect(url, max_queue=None, compression=None) for _ in range(subscribers)]
    for ws in subs:
        await ws.send(json.dumps({"op": "subscribe", "topic": PAYLOAD_TOPIC, "type": "geometry_msgs/PoseStamped"}))
        await _barrier(ws)
    rpy = _roslibpy_subscriber(port, n) if with_roslibpy else None
    pub = await connect(url, compression=None)
    await pub.send(json.dumps({"op": "advertise", "topic": PAYLOAD_TOPIC, "type": "geometry_msgs/PoseStamped"}))
    await _barrier(pub)
    if rpy is not None:  # roslibpy subscribes asynchronously: wait until the bridge counts it
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            await pub.send(json.dumps({"op": "call_service", "service": "/bench/subs", "id": "subs"}))
            reply = json.loads(await pub.recv())
            if reply.get("values", {}).get("count") == subscribers + 1:
                break
            await asyncio.sleep(0.02)
    latencies: list[float] = []
    done_at: list[float] = []
    counts: list[int] = []
    readers = [asyncio.create_task(_subscriber(ws, n, latencies, done_at, counts)) for ws in subs]
    start = time.monotonic()
    for i in range(n):
        if rate is not None:
            ahead = start + i / rate - time.monotonic()
            if ahead > 0:
                await asyncio.sleep(ahead)
        await pub.send(json.dumps({"op": "publish", "topic": PAYLOAD_TOPIC, "msg": pose(i)}))
    published_s = time.monotonic() - start
    await asyncio.wait_for(asyncio.gather(*readers), timeout=30)
    result = {
        "published_s": published_s,
        "elapsed_s": max(done_at) - start,
        "latencies": latencies,
        "received": counts,
    }
    if rpy is not None:
        rlat, done, rdone_at, ros, topic = rpy
        done.wait(30)
        result["roslibpy_latencies"] = list(rlat)
        result["roslibpy_elapsed_s"] = (rdone_at[0] - start) if rdone_at else float("nan")
        topic.unsubscribe()
        ros.close()
    for ws in [*subs, pub]:
        await ws.close()  # a no-op for a connection the bridge dropped
    return result


def client_main(port: int, n: int, rate: float | None, subscribers: int, with_roslibpy: bool) -> None:
    result = asyncio.run(_one_rep(port, n, rate, subscribers, with_roslibpy))
    json.dump(result, sys.stdout)


# --- bridge side (this process) -------------------------------------------------------------------------


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


#: Bridge settings of each phase: paced uses the defaults; overload lifts the inbound rate limit (a burst is
#: what it is there to stop); burst also lifts the send-queue bounds, to measure the bridge's own peak rate.
PHASE_LIMITS = {
    "paced": {},
    "overload": {"rate_msgs_per_s": 1e6, "rate_burst": 1e6},
    "burst": {
        "rate_msgs_per_s": 1e6,
        "rate_burst": 1e6,
        "max_send_queue_messages": 1_000_000,
        "max_send_queue_bytes": 1 << 30,
    },
}


def _cpu_s(who: int) -> float:
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def run_phase(name: str, args, rate: float | None) -> dict:
    from hrieval.server.bridge import BridgeServer

    reps = []
    for _ in range(args.reps):
        load = os.getloadavg()[0]
        own0, kids0 = _cpu_s(resource.RUSAGE_SELF), _cpu_s(resource.RUSAGE_CHILDREN)
        with BridgeServer(port=0, **PHASE_LIMITS[name]) as bridge:
            bridge.advertise_service(
                "/bench/subs", "std_srvs/Trigger", lambda _: {"count": bridge.subscriber_count(PAYLOAD_TOPIC)}
            )
            cmd = [
                sys.executable,
                __file__,
                "--client",
                str(bridge.port),
                str(args.messages),
                str(rate or 0),
                str(args.subscribers),
                str(int(args.roslibpy)),
            ]
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True).stdout
            r = json.loads(out)
            stats = bridge.stats()
        own_cpu, client_cpu = _cpu_s(resource.RUSAGE_SELF) - own0, _cpu_s(resource.RUSAGE_CHILDREN) - kids0
        lat = r["latencies"]
        rep = {
            "published_per_s": args.messages / r["published_s"],
            "delivered_per_s": len(lat) / r["elapsed_s"],
            "p50_ms": 1e3 * percentile(lat, 0.50),
            "p95_ms": 1e3 * percentile(lat, 0.95),
            "lost_pct": 100.0 * (1.0 - sum(r["received"]) / (args.messages * args.subscribers)),
            "shed": getattr(stats, "shed", 0),  # (not counted before the bridge shed)
            "dropped_clients": stats.dropped_clients,
            "load": load,
            "bridge_us_per_delivery": 1e6 * own_cpu / max(1, len(lat)),
            "clients_us_per_delivery": 1e6 * client_cpu / max(1, len(lat)),
        }
        if "roslibpy_latencies" in r and r["roslibpy_latencies"]:
            rep["roslibpy_p50_ms"] = 1e3 * percentile(r["roslibpy_latencies"], 0.50)
            rep["roslibpy_received"] = len(r["roslibpy_latencies"])
        reps.append(rep)
    median = sorted(reps, key=lambda x: x["delivered_per_s"])[len(reps) // 2]
    return {"phase": name, "median": median, "reps": reps}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        port, n, rate, subs, rpy = sys.argv[2:7]
        client_main(int(port), int(n), float(rate) or None, int(subs), rpy == "1")
        return
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--messages", type=int, default=5000)
    parser.add_argument("--rate", type=float, default=2000.0, help="paced phase, messages/s")
    parser.add_argument("--subscribers", type=int, default=10)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--no-roslibpy", dest="roslibpy", action="store_false")
    args = parser.parse_args()
    if args.roslibpy:
        try:
            import roslibpy  # noqa: F401
        except ImportError:
            args.roslibpy = False
    t0 = time.monotonic()
    print(
        f"bridge benchmark: {args.messages} PoseStamped, 1 publisher -> {args.subscribers} websockets subscribers"
        f"{' + 1 roslibpy' if args.roslibpy else ''}, loopback, median of {args.reps}, "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}"
    )
    for name, rate in (("paced", args.rate), ("overload", None), ("burst", None)):
        res = run_phase(name, args, rate)
        load = f"{rate:g} msgs/s" if rate else "max"
        m = res["median"]
        extra = ""
        if "roslibpy_p50_ms" in m:
            extra = f"  roslibpy p50 {m['roslibpy_p50_ms']:.2f} ms ({m['roslibpy_received']} received)"
        print(
            f"{name:>5} ({load:>11}): published {m['published_per_s']:6.0f} msgs/s, "
            f"delivered {m['delivered_per_s']:6.0f} msgs/s in all = {m['delivered_per_s'] / args.subscribers:5.0f}"
            f" msgs/s to each subscriber, p50 {m['p50_ms']:.2f} ms, p95 {m['p95_ms']:.2f} ms, "
            f"lost (shed) {m['lost_pct']:.1f} %, dropped clients {m['dropped_clients']}{extra}; CPU per delivery: "
            f"bridge {m['bridge_us_per_delivery']:.0f} us, clients {m['clients_us_per_delivery']:.0f} us"
        )
        spread = ", ".join(
            f"{r['delivered_per_s']:.0f}/{r['p50_ms']:.2f}/{r['lost_pct']:.1f}/{r['load']:.1f}" for r in res["reps"]
        )
        print(f"        reps (delivered msgs/s / p50 ms / lost % / load average): {spread}")
    print(f"total {time.monotonic() - t0:.1f} s")


if __name__ == "__main__":
    main()
