"""Per-client state of the bridge: the bounded outgoing queue and the per-topic delivery policy.

Each WebSocket client owns one :class:`Client`: a FIFO of frames drained by its own writer task, so a slow
client only ever delays itself. The queue is bounded by a message count and a byte size; past either bound
the client is dropped (its connection aborted), not allowed to grow memory or stall the others.

A client's subscriptions to one topic share one :class:`TopicDelivery` (as in rosbridge: one delivery per
client and topic, whatever the number of ``subscribe`` ids), which applies ``throttle_rate`` and
``queue_length`` like rosbridge's subscription modifiers:

* ``throttle_rate`` (ms) > 0 and ``queue_length`` = 0: a message arriving less than ``throttle_rate``
  after the last one sent is dropped;
* ``throttle_rate`` > 0 and ``queue_length`` > 0: such messages wait in a queue of that length (oldest
  dropped first), released one per ``throttle_rate``;
* ``queue_length`` > 0 with no throttle: at most that many messages of the topic wait in the client's
  outgoing queue (oldest dropped first), so a slow reader of a fast topic gets the latest messages;
* the options of several subscriptions are merged: smallest throttle, largest queue, the latest
  compression, smallest fragment size.

Everything here runs on the bridge's event loop thread only.
"""

from __future__ import annotations

import asyncio
import itertools
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from hrieval.server import protocol
from hrieval.server.protocol import Compression, FragmentBuffer
from hrieval.server.security import TokenBucket

_fragment_ids = itertools.count(1)


class TextFrame(bytes):
    """UTF-8 bytes to be sent as a *text* WebSocket frame (plain ``bytes`` are sent as binary)."""

    __slots__ = ()


class Envelope:
    """One published message, encoded lazily once per wire format and shared by every subscriber."""

    __slots__ = ("topic", "msg_json", "_json", "_json_bytes", "_png", "_cbor")

    def __init__(self, topic: str, msg_json: str) -> None:
        self.topic = topic
        self.msg_json = msg_json
        self._json: str | None = None
        self._json_bytes: TextFrame | None = None
        self._png: TextFrame | None = None
        self._cbor: bytes | None = None

    def json_frame(self) -> str:
        """The ``publish`` frame as JSON text."""
        if self._json is None:
            self._json = protocol.publish_frame(self.topic, self.msg_json)
        return self._json

    def frame(self, compression: Compression) -> TextFrame | bytes:
        """The frame for a subscriber that asked for ``compression``, encoded once for all of them."""
        if compression == "none":
            if self._json_bytes is None:
                self._json_bytes = TextFrame(self.json_frame().encode("utf-8"))
            return self._json_bytes
        if compression == "png":
            if self._png is None:
                self._png = TextFrame(protocol.png_frame(self.json_frame()).encode("ascii"))
            return self._png
        if self._cbor is None:
            self._cbor = protocol.cbor_frame(self.json_frame())
        return self._cbor


class _Entry:
    """A frame waiting in a client's outgoing queue; ``alive`` is cleared when ``queue_length`` drops it."""

    __slots__ = ("data", "text", "size", "topic", "alive")

    def __init__(self, data: bytes, text: bool, topic: str | None) -> None:
        self.data: bytes | None = data
        self.text = text
        self.size = len(data)
        self.topic = topic
        self.alive = True


@dataclass(frozen=True)
class QueueLimits:
    """Bounds of one client's outgoing queue; past either one the client is dropped."""

    max_messages: int
    """Frames waiting to be written."""
    max_bytes: int
    """Bytes waiting to be written."""


@dataclass(eq=False)
class Client:
    """State of one WebSocket connection; ``eq=False`` keeps it hashable by identity, for sets and dicts."""

    id: int
    """Sequential client number (for logs)."""
    peer: str
    """Remote address, for logs."""
    limits: QueueLimits
    """Outgoing queue bounds."""
    bucket: TokenBucket
    """Inbound rate limiter."""
    fragments: FragmentBuffer
    """Inbound fragment reassembly."""
    authenticated: bool
    """Whether the client presented the token (or none is needed)."""
    abort: Callable[[str, bool], None]
    """``abort(reason, hard)`` drops the connection: at once if ``hard``, else after the queue is flushed."""
    level: str = "error"
    """Status level from ``set_level``: statuses below it are not sent (``none``: none at all)."""
    closed: bool = False
    """Set once the connection is gone or being dropped; nothing more is queued."""
    subs: dict[str, TopicDelivery] = field(default_factory=dict)
    """Topic -> its delivery state."""
    advertised: dict[str, bool] = field(default_factory=dict)
    """Topic -> latch flag of this client's ``advertise``."""
    services: set[str] = field(default_factory=set)
    """Services this client provides."""
    close_reason: str | None = None
    """Set by a graceful abort: the writer flushes the queue, then closes with this reason."""
    last_status_s: float = 0.0
    """When a rate-limit status was last sent (one per second at most)."""
    wakeup: asyncio.Event = field(default_factory=asyncio.Event)
    """Set when frames are queued; the writer task waits on it."""
    queued_messages: int = 0
    queued_bytes: int = 0
    sent_messages: int = 0
    _out: deque[_Entry] = field(default_factory=deque)
    _by_topic: dict[str, deque[_Entry]] = field(default_factory=dict)

    def send(self, frame: str | bytes, *, topic: str | None = None, queue_length: int = 0) -> None:
        """Queue a frame (``str`` / :class:`TextFrame`: text, ``bytes``: binary); drop the client if its
        queue overflows.

        With ``topic`` and ``queue_length`` > 0, older frames of that topic beyond the length are dropped.
        """
        if self.closed:
            return
        if isinstance(frame, str):
            entry = _Entry(frame.encode("utf-8"), True, topic)
        else:
            entry = _Entry(frame, isinstance(frame, TextFrame), topic)
        if topic is not None and queue_length > 0:
            waiting = self._by_topic.setdefault(topic, deque())
            while len(waiting) >= queue_length:
                old = waiting.popleft()
                old.alive, old.data = False, None
                self.queued_messages -= 1
                self.queued_bytes -= old.size
            waiting.append(entry)
        self._out.append(entry)
        self.queued_messages += 1
        self.queued_bytes += entry.size
        if self.queued_messages > self.limits.max_messages or self.queued_bytes > self.limits.max_bytes:
            reason = (
                f"send queue overflow ({self.queued_messages} messages, {self.queued_bytes} bytes; limits "
                f"{self.limits.max_messages} messages, {self.limits.max_bytes} bytes)"
            )
            self.closed = True
            self._out.clear()
            self._by_topic.clear()
            self.abort(reason, True)
            return
        if len(self._out) > 2 * self.limits.max_messages:  # entries dropped by queue_length pile up
            self._out = deque(e for e in self._out if e.alive)
        self.wakeup.set()

    def pop(self) -> tuple[bytes, bool] | None:
        """Next frame to write as (data, is_text), or ``None`` when the queue is empty."""
        while self._out:
            entry = self._out.popleft()
            if not entry.alive or entry.data is None:
                continue
            if entry.topic is not None:
                waiting = self._by_topic.get(entry.topic)
                if waiting and waiting[0] is entry:
                    waiting.popleft()
            self.queued_messages -= 1
            self.queued_bytes -= entry.size
            return entry.data, entry.text
        return None

    def status(self, msg: str, *, id: str | int | None = None) -> None:
        """Send a ``status`` error unless the client turned statuses off with ``set_level none``."""
        if self.level != "none":
            self.send(protocol.status_frame(msg, level="error", id=id))


@dataclass(frozen=True)
class SubOptions:
    """Options of one ``subscribe`` request."""

    throttle_rate_ms: int = 0
    """Minimum interval between messages (ms)."""
    queue_length: int = 0
    """Messages kept while throttled or waiting to be written (0: no bound but the client's)."""
    compression: Compression = "none"
    """Wire format of the messages."""
    fragment_size: int | None = None
    """Split frames longer than this many characters into ``fragment`` messages."""


class TopicDelivery:
    """Delivery of one topic to one client: merged options, throttle state, throttle queue."""

    def __init__(self, client: Client, topic: str, loop: asyncio.AbstractEventLoop) -> None:
        self.client = client
        self.topic = topic
        self._loop = loop
        self.by_id: dict[Any, SubOptions] = {}
        self._order: list[Any] = []
        self._throttle_s = 0.0
        self._queue_length = 0
        self._compression: Compression = "none"
        self._fragment_size: int | None = None
        self._last_sent = -float("inf")
        self._pending: deque[Envelope] = deque()
        self._timer: asyncio.TimerHandle | None = None

    def add(self, sub_id: Any, options: SubOptions) -> None:
        """Add (or replace) the subscription ``sub_id``."""
        if sub_id in self.by_id:
            self._order.remove(sub_id)
        self.by_id[sub_id] = options
        self._order.append(sub_id)
        self._merge()

    def remove(self, sub_id: Any) -> bool:
        """Remove one subscription; ``True`` when none is left (the delivery should be discarded)."""
        if sub_id in self.by_id:
            del self.by_id[sub_id]
            self._order.remove(sub_id)
        if self.by_id:
            self._merge()
            return False
        self.close()
        return True

    def remove_all(self) -> bool:
        """Remove every subscription (an ``unsubscribe`` without id); always ``True``."""
        self.by_id.clear()
        self._order.clear()
        self.close()
        return True

    def close(self) -> None:
        """Stop the throttle timer and forget queued messages."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self._pending.clear()

    def _merge(self) -> None:
        opts = [self.by_id[i] for i in self._order]
        self._throttle_s = min(o.throttle_rate_ms for o in opts) / 1000.0
        self._queue_length = max(o.queue_length for o in opts)
        self._compression = opts[-1].compression
        sizes = [o.fragment_size for o in opts if o.fragment_size]
        self._fragment_size = min(sizes) if sizes else None
        self._pending = deque(self._pending, maxlen=self._queue_length or None)

    def deliver(self, env: Envelope) -> None:
        """Hand one message to the client, subject to throttle and queue length."""
        if self._throttle_s <= 0.0:
            self._send(env)
            return
        now = time.monotonic()
        if not self._pending and now - self._last_sent >= self._throttle_s:
            self._last_sent = now
            self._send(env)
        elif self._queue_length > 0:
            self._pending.append(env)  # a deque with maxlen drops the oldest
            if self._timer is None:
                delay = max(0.0, self._last_sent + self._throttle_s - now)
                self._timer = self._loop.call_later(delay, self._release)

    def _release(self) -> None:
        self._timer = None
        if self.client.closed or not self._pending:
            return
        self._last_sent = time.monotonic()
        self._send(self._pending.popleft())
        if self._pending:
            self._timer = self._loop.call_later(self._throttle_s, self._release)

    def _send(self, env: Envelope) -> None:
        frame = env.frame(self._compression)
        size = self._fragment_size
        if size is not None and isinstance(frame, TextFrame) and len(frame) > size:
            frag_id = f"{self.topic}:{next(_fragment_ids)}"
            text = frame.decode("utf-8")
            for part in protocol.fragment_frames(text, fragment_size=size, id=frag_id):
                self.client.send(part)
            return
        self.client.send(frame, topic=self.topic, queue_length=self._queue_length)
