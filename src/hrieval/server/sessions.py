"""One WebSocket session per client: read frames, check them, hand them to the broker; write the replies.

The reader enforces the size cap and the rate limit (a status error, the message dropped), parses and
validates, and applies the op. Outgoing frames take one of two ways:

* the direct way, while the client keeps up (nothing waits in its queue and the socket's write buffer is
  below websockets' ``write_limit``): the frame is framed here (once for every client when the connection
  has no extension: the bytes of an unmasked server frame do not depend on the connection) and every frame
  a client got during one turn of the event loop is written with one ``transport.write`` at its end, so a
  burst of messages costs one system call per client, not one per message;
* the queued way, once the socket pushes back: the frame waits in the client's bounded queue
  (:class:`~hrieval.server.clients.Client`), where the oldest messages of a topic are shed, and a writer
  task per client drains it after the socket drained. A client that reads slowly only delays itself.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import struct
import time
from collections.abc import Callable
from typing import Any

from hrieval.server import protocol, security
from hrieval.server.broker import Broker
from hrieval.server.clients import Client, QueueLimits, TextFrame
from hrieval.server.config import BridgeConfig

log = logging.getLogger(__name__)
#: At most this many frames, or about this many bytes, are written to a client in one flush.
_BATCH_FRAMES = 256
_BATCH_BYTES = 1 << 20
#: Bytes taken the direct way from one client in one loop turn (about what one read of the publisher's
#: socket brings); beyond them frames wait in its queue.
DIRECT_BYTES = 1 << 18


def server_frame(payload: bytes, text: bool) -> bytes:
    """A whole unmasked WebSocket data frame (RFC 6455 section 5.2) as a server sends it, no extension."""
    n = len(payload)
    opcode = 0x81 if text else 0x82  # FIN + text / binary
    if n < 126:
        return bytes((opcode, n)) + payload
    if n < 1 << 16:
        return struct.pack("!BBH", opcode, 126, n) + payload
    return struct.pack("!BBQ", opcode, 127, n) + payload


def wire_frame(payload: bytes, text: bool) -> bytes:
    """:func:`server_frame`, kept on a :class:`~hrieval.server.clients.TextFrame` for its other clients."""
    if type(payload) is TextFrame:
        wire = payload.wire
        if wire is None:
            wire = payload.wire = server_frame(payload, True)
        return wire
    return server_frame(payload, text)


class DirectWriter:
    """The direct way of one connection: frames taken now, joined and written at the end of the loop turn."""

    __slots__ = ("ws", "protocol", "transport", "open_state", "raw", "usable", "pending", "pending_bytes", "sessions")

    def __init__(self, ws: Any, sessions: Sessions) -> None:
        from websockets.protocol import State

        self.ws = ws
        self.protocol = ws.protocol
        self.transport = ws.transport
        self.open_state = State.OPEN
        self.raw = not ws.protocol.extensions  # else websockets frames it (permessage-deflate)
        self.usable = hasattr(ws, "paused")  # websockets' flow control flag; without it, always queue
        self.pending: list[bytes] = []
        self.pending_bytes = 0
        self.sessions = sessions

    def take(self, payload: bytes, text: bool) -> bool:
        """:attr:`Client.write_now <hrieval.server.clients.Client.write_now>`."""
        # ``paused``: the transport's buffer is above websockets' write limit: wait for it to drain.
        if self.protocol.state is not self.open_state or not self.usable or self.ws.paused:
            return False
        if self.pending_bytes + len(payload) > DIRECT_BYTES and self.pending:
            return False
        if self.raw:
            wire = wire_frame(payload, text)
        else:
            (self.protocol.send_text if text else self.protocol.send_binary)(payload)
            wire = b"".join(self.protocol.data_to_send())
        if not self.pending:
            self.sessions.flush_soon(self)
        self.pending.append(wire)
        self.pending_bytes += len(wire)
        self.sessions._counts["sent"] += 1
        return True

    def flush(self) -> None:
        """Write what was taken (nothing if the connection is closing: it is being dropped)."""
        pending = self.pending
        if not pending:
            return
        self.pending, self.pending_bytes = [], 0
        if self.protocol.state is self.open_state and not self.transport.is_closing():
            self.transport.write(pending[0] if len(pending) == 1 else b"".join(pending))


class Sessions:
    """The websockets connection handler of one bridge (event loop thread only)."""

    def __init__(
        self,
        config: BridgeConfig,
        broker: Broker,
        *,
        token: str,
        token_required: bool,
        port: Callable[[], int],
        counts: dict[str, int],
    ) -> None:
        self._config = config
        self._broker = broker
        self._token = token
        self._token_required = token_required
        self._port = port
        self._counts = counts
        self._ids = itertools.count(1)
        self._dirty: list[DirectWriter] = []

    def flush_soon(self, direct: DirectWriter) -> None:
        if not self._dirty:
            asyncio.get_running_loop().call_soon(self._flush)
        self._dirty.append(direct)

    def _flush(self) -> None:
        dirty, self._dirty = self._dirty, []
        for direct in dirty:
            direct.flush()

    async def handle(self, ws: Any) -> None:
        """Serve one connection until it closes."""
        from websockets.exceptions import ConnectionClosed

        cfg, broker = self._config, self._broker
        presented = security.presented_token(ws.request.path, ws.request.headers.get("Cookie"), self._port())
        client = Client(
            id=next(self._ids),
            peer=str(ws.remote_address),
            limits=QueueLimits(cfg.max_send_queue_messages, cfg.max_send_queue_bytes, cfg.send_stall_timeout_s),
            bucket=security.TokenBucket(rate_per_s=cfg.rate_msgs_per_s, burst=cfg.rate_burst),
            fragments=protocol.FragmentBuffer(max_bytes=cfg.max_message_bytes),
            authenticated=not self._token_required or security.token_matches(presented, self._token),
            abort=lambda reason, hard: self._drop(ws, client, reason, hard),
        )
        direct = DirectWriter(ws, self)
        client.write_now = direct.take
        broker.add_client(client)
        log.debug("client %d connected from %s", client.id, client.peer)
        writer = asyncio.create_task(self._write(ws, client, direct))
        auth_timer = None
        if not client.authenticated:
            loop = asyncio.get_running_loop()
            auth_timer = loop.call_later(cfg.auth_timeout_s, self._auth_expired, client)
        try:
            async for data in ws:
                self._on_frame(client, data)
        except ConnectionClosed:
            pass
        finally:
            if auth_timer is not None:
                auth_timer.cancel()
            broker.remove_client(client)
            if client.close_reason is None:
                writer.cancel()
            with contextlib.suppress(asyncio.CancelledError, asyncio.TimeoutError, ConnectionClosed):
                await asyncio.wait_for(writer, 2.0)
            log.debug("client %d disconnected", client.id)

    def _auth_expired(self, client: Client) -> None:
        if not client.authenticated and not client.closed:
            client.status("authentication timed out")
            client.abort("authentication timed out", False)

    async def _write(self, ws: Any, client: Client, direct: DirectWriter) -> None:
        """Drain the client's queue (the queued way): the frames waiting are framed together and written
        with one flush (websockets' ``send_context``, which then waits for the socket to drain)."""
        from websockets.exceptions import ConnectionClosed

        protocol_ = ws.protocol
        try:
            while True:
                batch = client.pop_batch(max_frames=_BATCH_FRAMES, max_bytes=_BATCH_BYTES)
                if not batch:
                    if client.closed:
                        direct.flush()
                        if client.close_reason is not None:
                            await ws.close(1008, client.close_reason[:120])
                        return
                    client.wakeup.clear()
                    await client.wakeup.wait()
                    continue
                async with ws.send_context():  # checks the state, then flushes and drains once
                    direct.flush()  # frames taken the direct way this turn go first
                    if direct.raw:
                        ws.transport.write(b"".join([wire_frame(data, text) for data, text in batch]))
                    else:
                        for data, text in batch:
                            if text:
                                protocol_.send_text(data)
                            else:
                                protocol_.send_binary(data)
                        chunks = protocol_.data_to_send()
                        if all(chunks):  # one socket write for the batch (b"" would mean EOF: left to websockets)
                            ws.transport.write(b"".join(chunks))
                        else:
                            for chunk in chunks:
                                if chunk:
                                    ws.transport.write(chunk)
                                else:
                                    ws.transport.write_eof()
                self._counts["sent"] += len(batch)
        except ConnectionClosed:
            pass

    def _drop(self, ws: Any, client: Client, reason: str, hard: bool) -> None:
        log.warning("dropping client %d (%s): %s", client.id, client.peer, reason)
        self._counts["dropped_clients"] += 1
        client.closed = True
        if hard:
            ws.transport.abort()
        else:
            client.close_reason = reason
            client.wakeup.set()

    def _on_frame(self, client: Client, data: str | bytes) -> None:
        if client.closed:
            return
        self._counts["received"] += 1
        limit = self._config.max_message_bytes
        if len(data) * 4 > limit:  # cheap pre-check; UTF-8 is at most 4 bytes a character
            size = len(data.encode("utf-8")) if isinstance(data, str) else len(data)
            if size > limit:
                self._counts["status_errors"] += 1
                client.status(f"message of {size} bytes exceeds the limit of {limit} bytes; dropped")
                return
        if not client.bucket.take():
            self._counts["rate_limited"] += 1
            now = time.monotonic()
            if now - client.last_status_s >= 1.0:  # one status a second, not one per dropped message
                client.last_status_s = now
                rate, burst = self._config.rate_msgs_per_s, self._config.rate_burst
                client.status(f"rate limit of {rate:g} messages/s (burst {burst}) exceeded; messages dropped")
            return
        try:
            self._broker.handle(client, protocol.parse_frame(data))
        except protocol.ProtocolError as exc:
            self._counts["status_errors"] += 1
            client.status(str(exc), id=exc.id)
        except Exception:  # never let one message take the connection or the bridge down
            log.exception("client %d: internal error on a message", client.id)
            client.status("internal error while handling the message (see the server log)")
