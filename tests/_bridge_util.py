"""Helpers shared by the tests/test_bridge_*.py files: a bridge on an ephemeral loopback port and a
small synchronous rosbridge client over plain ``websockets``."""

from __future__ import annotations

import contextlib
import itertools
import json
import socket
import time
from collections.abc import Callable, Iterator
from typing import Any

from websockets.sync.client import ClientConnection, connect

from hrieval.server.bridge import BridgeServer

_ids = itertools.count(1)
TIMEOUT_S = 5.0


@contextlib.contextmanager
def running_bridge(**overrides: Any) -> Iterator[BridgeServer]:
    """A bridge on 127.0.0.1 with an ephemeral port, stopped on exit."""
    overrides.setdefault("host", "127.0.0.1")
    overrides.setdefault("port", 0)
    with BridgeServer(**overrides) as server:
        yield server


class RosbridgeClient:
    """A rosbridge client that sends dicts and reads frames (JSON text, or CBOR when binary)."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws

    def send(self, **message: Any) -> None:
        self.ws.send(json.dumps(message))

    def recv(self, timeout: float = TIMEOUT_S) -> Any:
        data = self.ws.recv(timeout=timeout)
        if isinstance(data, bytes):
            import cbor2

            return cbor2.loads(data)
        return json.loads(data)

    def recv_op(self, op: str, timeout: float = TIMEOUT_S) -> dict[str, Any]:
        """The next frame, which must have ``op``."""
        message = self.recv(timeout)
        assert message.get("op") == op, message
        return message

    def barrier(self) -> list[Any]:
        """Round-trip a rosapi call: every op sent before is applied once this returns.

        Returns the frames that arrived in between (in order).
        """
        call_id = f"barrier-{next(_ids)}"
        self.send(op="call_service", service="/rosapi/get_time", id=call_id)
        others = []
        while True:
            message = self.recv()
            if message.get("op") == "service_response" and message.get("id") == call_id:
                return others
            others.append(message)

    def call(self, service: str, args: dict[str, Any] | None = None, **extra: Any) -> dict[str, Any]:
        """call_service and wait for its service_response (other frames are skipped)."""
        call_id = f"call-{next(_ids)}"
        self.send(op="call_service", service=service, args=args or {}, id=call_id, **extra)
        while True:
            message = self.recv()
            if message.get("op") == "service_response" and message.get("id") == call_id:
                return message

    def assert_silent(self, wait_s: float = 0.15) -> None:
        """Nothing arrives within ``wait_s``."""
        with contextlib.suppress(TimeoutError):
            message = self.recv(timeout=wait_s)
            raise AssertionError(f"unexpected frame {message}")


@contextlib.contextmanager
def ros_client(server: BridgeServer, path: str = "/", **kwargs: Any) -> Iterator[RosbridgeClient]:
    """A connected :class:`RosbridgeClient` (extra kwargs go to ``websockets.sync.client.connect``)."""
    kwargs.setdefault("open_timeout", TIMEOUT_S)
    with connect(f"ws://127.0.0.1:{server.port}{path}", **kwargs) as ws:
        yield RosbridgeClient(ws)


@contextlib.contextmanager
def lazy_reader(server: BridgeServer, **kwargs: Any) -> Iterator[RosbridgeClient]:
    """A client that only reads when asked: tiny socket buffer, client-side flow control at one frame."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: it sets the window
    sock.connect(("127.0.0.1", server.port))
    with connect(f"ws://127.0.0.1:{server.port}/", sock=sock, max_queue=1, **kwargs) as ws:
        yield RosbridgeClient(ws)


def wait_until(predicate: Callable[[], bool], timeout_s: float = TIMEOUT_S, what: str = "condition") -> None:
    """Poll ``predicate`` every 10 ms until true; fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)
