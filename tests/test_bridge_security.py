"""Bridge security and robustness: static files, token, Origin/Host checks, size and rate caps, slow clients.

Every server binds 127.0.0.1 (the non-loopback rule is checked on a server that is constructed, not
started, with host 0.0.0.0); no traffic leaves the machine.
"""

from __future__ import annotations

import http.client
import re
import socket
import subprocess
import sys
import threading
import time
from urllib.parse import urlsplit

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus

from _bridge_util import lazy_reader, ros_client, running_bridge, wait_until
from hrieval.errors import ServerError
from hrieval.server import security
from hrieval.server.app import static_dir as app_static_dir
from hrieval.server.bridge import BridgeServer


def http_get(port: int, path: str, headers: dict[str, str] | None = None) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    conn.request("GET", path, headers=headers or {})
    response = conn.getresponse()
    response.body = response.read()  # type: ignore[attr-defined]
    conn.close()
    return response


@pytest.fixture
def site(tmp_path):
    root = tmp_path / "web"
    (root / "app").mkdir(parents=True)
    (root / "index.html").write_text("<h1>dashboard</h1>")
    (root / "app" / "index.html").write_text("<h1>app</h1>")
    (root / "app" / "main.js").write_text("console.log(1)")
    (root / "style.css").write_text("body{}")
    (root / "data.json").write_text("{}")
    (root / ".env").write_text("SECRET=1")
    (tmp_path / "secret.txt").write_text("do not serve")
    (root / "escape.txt").symlink_to(tmp_path / "secret.txt")
    return root


def test_static_pages_and_content_types(site):
    with running_bridge(static_dir=site) as bridge:
        cases = {
            "/": ("text/html; charset=utf-8", b"<h1>dashboard</h1>"),
            "/app": ("text/html; charset=utf-8", b"<h1>app</h1>"),
            "/app/": ("text/html; charset=utf-8", b"<h1>app</h1>"),
            "/app/main.js?v=3": ("text/javascript; charset=utf-8", b"console.log(1)"),
            "/style.css": ("text/css; charset=utf-8", b"body{}"),
            "/data.json": ("application/json", b"{}"),
        }
        for path, (ctype, body) in cases.items():
            response = http_get(bridge.port, path)
            assert response.status == 200, path
            assert response.getheader("Content-Type") == ctype and response.body == body
        assert http_get(bridge.port, "/missing.html").status == 404
        # The same port still speaks rosbridge.
        with ros_client(bridge) as c:
            assert c.call("/rosapi/get_time")["result"] is True


def _csp(response) -> dict[str, str]:
    """The Content-Security-Policy header as directive -> sources."""
    policy = response.getheader("Content-Security-Policy") or ""
    return dict((part.strip().split(" ", 1) + [""])[:2] for part in policy.split(";") if part.strip())


def test_every_reply_carries_strict_security_headers(site, tmp_path):
    reports = tmp_path / "reports"
    reports.mkdir()
    (reports / "index.html").write_text("<style>h1{}</style><h1>report</h1>")
    with running_bridge(static_dir=site, static_mounts=(("/reports", reports),)) as bridge:
        page, report, missing = (http_get(bridge.port, p) for p in ("/app", "/reports/", "/missing"))
        for response in (page, report, missing):
            assert response.getheader("X-Frame-Options") == "DENY"
            assert response.getheader("Referrer-Policy") == "no-referrer"  # page URLs may carry ?token=
            assert response.getheader("X-Content-Type-Options") == "nosniff"
            assert _csp(response)["frame-ancestors"] == "'none'"
            assert _csp(response)["default-src"] == "'none'"
        # The app and the dashboard load everything from this server, nothing inline.
        assert _csp(page)["script-src"] == "'self'" and _csp(page)["style-src"] == "'self'"
        assert _csp(page)["connect-src"] == "'self'"
        # A report carries its CSS inline: inline styles there, still no inline script.
        assert _csp(report)["style-src"] == "'self' 'unsafe-inline'" and _csp(report)["script-src"] == "'self'"
        assert "script-src" not in _csp(missing)
    with running_bridge(host="127.0.0.1", require_token=True, token="t0k", static_dir=site) as bridge:
        refused = http_get(bridge.port, "/app")
        assert refused.status == 401 and refused.getheader("X-Frame-Options") == "DENY"


@pytest.mark.parametrize(
    "path",
    [
        "/../secret.txt",
        "/app/../../secret.txt",
        "/%2e%2e/secret.txt",
        "/%2e%2e%2fsecret.txt",
        "/..%5csecret.txt",
        "/escape.txt",
        "/.env",
        "/%00index.html",
        "//etc/passwd",
    ],
)
def test_directory_traversal_is_refused(site, path):
    with running_bridge(static_dir=site) as bridge:
        response = http_get(bridge.port, path)
        assert response.status == 404 and b"do not serve" not in response.body and b"SECRET" not in response.body


def test_no_static_dir_means_404():
    with running_bridge() as bridge:
        assert http_get(bridge.port, "/").status == 404


def test_token_required_off_loopback_and_taken_from_the_environment(monkeypatch):
    monkeypatch.delenv(security.TOKEN_ENV, raising=False)
    exposed = BridgeServer(host="0.0.0.0", port=0)  # constructed only: never bound
    assert exposed.token_required and len(exposed.token) >= 16
    assert exposed.page_url("/app") == f"http://{security.lan_address()}:0/app?token={exposed.token}"
    assert not BridgeServer(port=0).token_required
    assert not BridgeServer(host="localhost", port=0).token_required
    monkeypatch.setenv(security.TOKEN_ENV, "from-env-token")
    assert BridgeServer(host="0.0.0.0", port=0).token == "from-env-token"
    assert BridgeServer(port=0, token="explicit").token == "explicit"


def test_pages_need_the_token_and_get_a_cookie(site):
    with running_bridge(static_dir=site, require_token=True, token="s3cret-token") as bridge:
        assert http_get(bridge.port, "/app").status == 401
        assert http_get(bridge.port, "/app?token=wrong").status == 401
        ok = http_get(bridge.port, "/app?token=s3cret-token")
        assert ok.status == 200 and ok.body == b"<h1>app</h1>"
        cookie = ok.getheader("Set-Cookie")
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        name_value = cookie.split(";")[0]
        assert http_get(bridge.port, "/app/main.js", {"Cookie": name_value}).status == 200


def test_websocket_token_by_url_cookie_or_auth_op():
    with running_bridge(require_token=True, token="s3cret-token", auth_timeout_s=0.5) as bridge:
        with ros_client(bridge, "/?token=s3cret-token") as c:
            assert c.call("/rosapi/get_time")["result"] is True
        cookie = f"{security.cookie_name(bridge.port)}=s3cret-token"
        with ros_client(bridge, additional_headers={"Cookie": cookie}) as c:
            assert c.call("/rosapi/get_time")["result"] is True
        with pytest.raises(InvalidStatus) as refused, ros_client(bridge, "/?token=wrong"):
            pass
        assert refused.value.response.status_code == 403
        with ros_client(bridge) as c:
            c.send(op="subscribe", topic="/cmd", id="early")
            status = c.recv_op("status")
            assert "authentication required" in status["msg"] and status["id"] == "early"
            c.send(op="auth", mac="s3cret-token", client="", dest="", rand="", t=0, level="admin", end=0)
            assert c.call("/rosapi/get_time")["result"] is True
        with ros_client(bridge) as c:
            c.send(op="auth", mac="guess", client="", dest="", rand="", t=0, level="admin", end=0)
            assert "authentication failed" in c.recv_op("status")["msg"]
            with pytest.raises(ConnectionClosed) as closed:
                c.recv()
            assert closed.value.rcvd.code == 1008
        with ros_client(bridge) as idle:  # never authenticates
            assert "timed out" in idle.recv_op("status", timeout=3)["msg"]
            with pytest.raises(ConnectionClosed):
                idle.recv()


def test_origin_check():
    with running_bridge(allowed_origins=("https://trusted.example",)) as bridge:
        port = bridge.port
        for origin in (None, f"http://127.0.0.1:{port}", f"http://localhost:{port}", "https://trusted.example"):
            with ros_client(bridge, origin=origin) as c:
                assert c.call("/rosapi/get_time")["result"] is True, origin
        for origin in ("http://evil.example", f"http://127.0.0.1:{port + 1}", "null", "https://trusted.example:8443"):
            with pytest.raises(InvalidStatus) as refused, ros_client(bridge, origin=origin):
                pass
            assert refused.value.response.status_code == 403, origin


def test_host_header_must_be_loopback_when_bound_to_loopback(site):
    with running_bridge(static_dir=site) as bridge:
        # A DNS-rebinding page reaches 127.0.0.1 but names its own host.
        assert http_get(bridge.port, "/", {"Host": f"evil.example:{bridge.port}"}).status == 403
        assert http_get(bridge.port, "/", {"Host": f"localhost:{bridge.port}"}).status == 200


def test_oversized_message_gets_status_and_huge_one_closes():
    with running_bridge(max_message_bytes=10_000) as bridge, ros_client(bridge) as c:
        c.send(op="publish", topic="/big", msg={"data": "x" * 20_000})
        assert "exceeds the limit of 10000 bytes" in c.recv_op("status")["msg"]
        assert c.call("/rosapi/get_time")["result"] is True
        c.send(op="publish", topic="/big", msg={"data": "x" * 100_000})
        with pytest.raises(ConnectionClosed) as closed:
            c.recv()
        assert closed.value.rcvd.code == 1009  # message too big: beyond 4x the cap the socket goes


def test_flood_is_rate_limited_while_another_client_keeps_receiving():
    with (
        running_bridge(rate_msgs_per_s=50, rate_burst=100) as bridge,
        ros_client(bridge) as flooder,
        ros_client(bridge) as victim,
    ):
        victim.send(op="subscribe", topic="/flood")
        victim.barrier()
        for i in range(400):
            flooder.send(op="publish", topic="/flood", msg={"data": i})
        status = flooder.recv_op("status")
        assert "rate limit" in status["msg"]
        got = []
        while len(got) < 100:
            got.append(victim.recv_op("publish")["msg"]["data"])
        assert got == list(range(100))  # the burst went through, in order
        bridge.publish("/flood", {"data": "still alive"})
        while (message := victim.recv_op("publish")["msg"]["data"]) != "still alive":
            assert isinstance(message, int)
        assert bridge.stats().rate_limited >= 250


def test_slow_client_is_shed_then_dropped_when_stalled_and_others_keep_receiving():
    stall_s = 1.0
    limits = {"max_send_queue_messages": 40, "max_send_queue_bytes": 1 << 20, "send_stall_timeout_s": stall_s}
    with (
        running_bridge(**limits) as bridge,
        lazy_reader(bridge) as slow,
        ros_client(bridge, max_queue=None) as fast,
    ):
        slow.send(op="subscribe", topic="/stream")
        slow.barrier()
        fast.send(op="subscribe", topic="/stream")
        fast.barrier()
        payload = "z" * 32_000
        sent = 0
        # Loopback kernel buffers absorb a few MB before the bridge's own queue fills up. Then the slow
        # client's oldest messages are shed; it is dropped only once it took no frame for stall_s.
        first_shed_s = None
        while bridge.stats().dropped_clients == 0 and sent < 3000:
            for _ in range(10):
                bridge.publish("/stream", {"i": sent, "data": payload})
                sent += 1
            got = [fast.recv_op("publish")["msg"]["i"] for _ in range(10)]
            assert got == list(range(sent - 10, sent))  # the fast client is never held back
            if first_shed_s is None and bridge.stats().shed > 0:
                first_shed_s = time.monotonic()
            time.sleep(0.01)
        assert bridge.stats().dropped_clients == 1 and first_shed_s is not None
        assert time.monotonic() - first_shed_s >= stall_s * 0.5  # shed for a while before the drop
        bridge.publish("/stream", {"i": "after"})
        assert fast.recv_op("publish")["msg"]["i"] == "after"
        assert bridge.stats().clients == 1
        with pytest.raises(ConnectionClosed):
            while True:
                slow.recv(timeout=5)


def test_queue_length_keeps_a_slow_reader_on_the_newest_messages():
    with running_bridge(max_send_queue_messages=40) as bridge, lazy_reader(bridge) as slow:
        slow.send(op="subscribe", topic="/pose", queue_length=2)
        slow.barrier()
        payload = "p" * 8000
        for i in range(300):
            bridge.publish("/pose", {"i": i, "data": payload})
        wait_until(lambda: bridge.stats().published == 300)
        seen = []
        while not seen or seen[-1] != 299:
            seen.append(slow.recv_op("publish")["msg"]["i"])
        assert bridge.stats().dropped_clients == 0
        assert len(seen) < 300 and seen == sorted(seen)


def test_bad_config_and_lifecycle():
    with pytest.raises(ServerError, match="BridgeConfig fields"):
        BridgeServer(prot=9090)
    with pytest.raises(ServerError, match="not a directory"):
        BridgeServer(static_dir="/no/such/dir")
    with pytest.raises(ServerError, match="not running"):
        BridgeServer(port=0).publish("/a", {})
    with running_bridge() as first:
        port = first.port
        assert port > 0 and first.url == f"ws://127.0.0.1:{port}"
        with pytest.raises(ServerError, match="could not serve"):
            BridgeServer(port=port).start()
    wait_until(
        lambda: not [t for t in threading.enumerate() if t.name.startswith("hrieval-bridge")],
        what="bridge threads gone",
    )
    with running_bridge(port=port) as again:  # the port was freed
        assert again.port == port


def test_wildcard_bind_shows_the_lan_address_and_one_token():
    bridge = BridgeServer(host="0.0.0.0", port=0, token="t0k")  # not started: nothing binds 0.0.0.0 here
    address = security.lan_address()
    assert address != "0.0.0.0"
    assert bridge.page_url("/app") == f"http://{address}:0/app?token=t0k" and bridge.url == f"ws://{address}:0"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind((address, 0))  # an address of this machine (binding fails for any other)


def test_the_printed_page_urls_work_with_the_token():
    with running_bridge(require_token=True, token="t0k", static_dir=app_static_dir()) as bridge:
        for path in ("/", "/app"):
            url = urlsplit(bridge.page_url(path))
            assert url.query == "token=t0k"
            assert http_get(bridge.port, f"{url.path}?{url.query}").status == 200


def test_cli_serve_prints_urls_that_work(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "hrieval.cli", "serve", "--host", "127.0.0.1", "--port", "0", "--report-dir",
         str(tmp_path / "r"), "--db", str(tmp_path / "x.db")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        line = proc.stdout.readline()
        urls = re.findall(r"(?:ws|http)://\S+", line)
        assert len(urls) == 3 and line.startswith("rosbridge v2 on ws://127.0.0.1:"), line
        for url in urls[1:]:
            parts = urlsplit(url)
            assert parts.hostname == "127.0.0.1" and url.count("?") <= 1
            assert http_get(parts.port, parts.path).status == 200
    finally:
        proc.terminate()
        proc.communicate(timeout=10)  # waits, and closes the pipes
