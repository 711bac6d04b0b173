"""Per-client state of the bridge: the bounded outgoing queue and the per-topic delivery policy.

Each WebSocket client owns one :class:`Client`. While the client keeps up, a frame goes to its socket at
once (:attr:`Client.write_now`, provided by the session); once the socket pushes back, frames wait in a FIFO
drained by the client's own writer task, so a slow client only ever delays itself. The queue is bounded by
a message count and a byte size. Past either bound the oldest waiting message of the same topic is shed
(else of the topic with the most waiting), as rosbridge's ``queue_length`` does, so a client that falls
behind a fast stream gets the newest messages and stays connected. Only when nothing can be shed (the queue
holds service replies, status or fragments) is the client dropped (its connection aborted), never allowed
to grow memory or stall the others.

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
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from hrieval.server import protocol
from hrieval.server.protocol import Compression, FragmentBuffer
from hrieval.server.security import TokenBucket

_fragment_ids = itertools.count(1)


class TextFrame(bytes):
    """UTF-8 bytes to be sent as a *text* WebSocket frame (plain ``bytes`` are sent as binary).

    ``wire`` keeps the whole WebSocket frame once a session built it, for the next client it goes to.
    """

    wire: bytes | None = None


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
    stall_s: float = 10.0
    """A full queue from which no frame was taken for this long drops the client."""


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
    shed: int = 0
    """Topic messages shed because the send queue was full."""
    subscription_ids: int = 0
    """Subscription ids held over all topics (bounded by the broker)."""
    progress_s: float = 0.0
    """Monotonic time the writer last took a frame, or the queue last became non-empty."""
    write_now: Callable[[bytes, bool], bool] | None = None
    """Set by the session: takes one frame (payload, is_text) for writing at once and returns ``True``, or
    returns ``False`` when the socket takes no more for now (then the frame waits in the queue, where it
    can be shed). Only called while nothing waits in the queue, so frames keep their order."""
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
            frame = TextFrame(frame.encode("utf-8"))
        text = isinstance(frame, TextFrame)
        if self.queued_messages == 0 and self.write_now is not None and self.write_now(frame, text):
            return
        self._enqueue(_Entry(frame, text, topic), queue_length)

    def _enqueue(self, entry: _Entry, queue_length: int) -> None:
        """Queue a frame the socket did not take at once; shed or drop the client when over the limits."""
        topic = entry.topic
        if topic is not None:
            waiting = self._by_topic.get(topic)
            if waiting is None:
                waiting = self._by_topic[topic] = deque()
            if queue_length > 0:
                while len(waiting) >= queue_length:
                    self._discard(waiting.popleft())
            waiting.append(entry)
        if self.queued_messages == 0:
            self.progress_s = time.monotonic()
        self._out.append(entry)
        self.queued_messages += 1
        self.queued_bytes += entry.size
        limits = self.limits
        over = self.queued_messages > limits.max_messages or self.queued_bytes > limits.max_bytes
        if over and not self._make_room(topic):
            return
        if len(self._out) > 2 * limits.max_messages:  # entries shed or dropped by queue_length pile up
            self._out = deque(e for e in self._out if e.alive)
        self.wakeup.set()

    def _make_room(self, topic: str | None) -> bool:
        """Shed topic messages until the queue is within its limits; ``False`` when the client was dropped
        instead (it took no frame for ``stall_s``, or no topic message is left to shed)."""
        limits = self.limits
        stalled_s = time.monotonic() - self.progress_s
        if stalled_s > limits.stall_s:
            self._overflow(f"it took no frame for {stalled_s:.1f} s")
            return False
        while self.queued_messages > limits.max_messages or self.queued_bytes > limits.max_bytes:
            if not self._shed_one(topic):
                self._overflow("no topic message is left to shed")
                return False
        return True

    def _discard(self, old: _Entry) -> None:
        old.alive, old.data = False, None
        self.queued_messages -= 1
        self.queued_bytes -= old.size

    def _shed_one(self, topic: str | None) -> bool:
        """Shed the oldest waiting message of ``topic`` if it has another one waiting (the newest stays),
        else the oldest of the topic with the most waiting; ``False`` when no topic message waits."""
        waiting = self._by_topic.get(topic) if topic is not None else None
        if waiting is None or len(waiting) < 2:
            waiting = max(self._by_topic.values(), key=len, default=None)
        if not waiting:
            return False
        self._discard(waiting.popleft())
        self.shed += 1
        return True

    def _overflow(self, why: str) -> None:
        reason = (
            f"send queue full ({self.queued_messages} messages, {self.queued_bytes} bytes; limits "
            f"{self.limits.max_messages} messages, {self.limits.max_bytes} bytes) and {why}"
        )
        self.closed = True
        self._out.clear()
        self._by_topic.clear()
        self.abort(reason, True)

    def pop_batch(self, *, max_frames: int, max_bytes: int) -> list[tuple[bytes, bool]]:
        """Up to ``max_frames`` frames (stopping once ``max_bytes`` are taken) to write in one go, as
        (data, is_text); the same as calling :meth:`pop` until then, in one loop."""
        batch: list[tuple[bytes, bool]] = []
        size = 0
        out, by_topic = self._out, self._by_topic
        while out and len(batch) < max_frames and size < max_bytes:
            entry = out.popleft()
            data = entry.data
            if data is None:  # shed, or dropped by queue_length
                continue
            if entry.topic is not None:
                waiting = by_topic.get(entry.topic)
                if waiting and waiting[0] is entry:
                    waiting.popleft()
                    if not waiting:
                        del by_topic[entry.topic]
            self.queued_messages -= 1
            self.queued_bytes -= entry.size
            batch.append((data, entry.text))
            size += entry.size
        if batch:
            self.progress_s = time.monotonic()
        return batch

    def pop(self) -> tuple[bytes, bool] | None:
        """Next frame to write as (data, is_text), or ``None`` when the queue is empty."""
        while self._out:
            entry = self._out.popleft()
            if not entry.alive or entry.data is None:
                continue
            self.progress_s = time.monotonic()
            if entry.topic is not None:
                waiting = self._by_topic.get(entry.topic)
                if waiting and waiting[0] is entry:
                    waiting.popleft()
                    if not waiting:
                        del self._by_topic[entry.topic]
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
    """Delivery of one topic to one client: merged options, throttle state, throttle queue.

    Adding or replacing a subscription id costs O(1) whatever the number of ids: the merged options are
    kept from counts of each option value, and recomputed over the distinct values only when the extreme
    one goes away.
    """

    def __init__(self, client: Client, topic: str, loop: asyncio.AbstractEventLoop) -> None:
        self.client = client
        self.topic = topic
        self._loop = loop
        self.by_id: dict[Any, SubOptions] = {}
        """Subscription id -> its options, oldest first (the latest one sets the compression)."""
        self._throttles: Counter[int] = Counter()
        self._queues: Counter[int] = Counter()
        self._fragments: Counter[int] = Counter()
        self._throttle_ms = 0
        self._throttle_s = 0.0
        self._queue_length = 0
        self._compression: Compression = "none"
        self._fragment_size: int | None = None
        self._last_sent = -float("inf")
        self._pending: deque[Envelope] = deque()
        self._timer: asyncio.TimerHandle | None = None

    @property
    def options(self) -> SubOptions:
        """The merged options the topic is delivered with: the smallest throttle, the largest queue length,
        the smallest fragment size, the latest subscription's compression."""
        return SubOptions(
            throttle_rate_ms=self._throttle_ms,
            queue_length=self._queue_length,
            compression=self._compression,
            fragment_size=self._fragment_size,
        )

    def add(self, sub_id: Any, options: SubOptions) -> None:
        """Add (or replace) the subscription ``sub_id``."""
        old = self.by_id.pop(sub_id, None)
        stale = False
        if old is not None:
            stale = self._count(old, -1)
        else:
            self.client.subscription_ids += 1
        self.by_id[sub_id] = options
        self._count(options, +1)
        self._merge(None if stale or len(self.by_id) == 1 else options)

    def remove(self, sub_id: Any) -> bool:
        """Remove one subscription; ``True`` when none is left (the delivery should be discarded)."""
        old = self.by_id.pop(sub_id, None)
        if old is not None:
            self.client.subscription_ids -= 1
            if self._count(old, -1) and self.by_id:
                self._merge(None)
        if self.by_id:
            self._compression = next(reversed(self.by_id.values())).compression
            return False
        self.close()
        return True

    def remove_all(self) -> bool:
        """Remove every subscription (an ``unsubscribe`` without id); always ``True``."""
        self.client.subscription_ids -= len(self.by_id)
        self.by_id.clear()
        self._throttles.clear()
        self._queues.clear()
        self._fragments.clear()
        self.close()
        return True

    def close(self) -> None:
        """Stop the throttle timer and forget queued messages."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self._pending.clear()

    def _count(self, options: SubOptions, sign: int) -> bool:
        """Count ``options`` in (+1) or out (-1); ``True`` when a merged (extreme) value lost its last id."""
        stale = False
        for counter, value, merged in (
            (self._throttles, options.throttle_rate_ms, self._throttle_ms),
            (self._queues, options.queue_length, self._queue_length),
            (self._fragments, options.fragment_size, self._fragment_size),
        ):
            if value is None:
                continue
            counter[value] += sign
            if counter[value] <= 0:
                del counter[value]
                stale = stale or value == merged
        return stale

    def _merge(self, added: SubOptions | None) -> None:
        """Smallest throttle, largest queue, smallest fragment size, the latest compression.

        With ``added``, in O(1) from the current values; with ``None``, over the distinct values.
        """
        if added is None:
            throttle_ms = _extreme(self._throttles, min, default=0)
            queue_length = _extreme(self._queues, max, default=0)
            fragment_size = _extreme(self._fragments, min, default=None)
        else:
            throttle_ms = min(self._throttle_ms, added.throttle_rate_ms)
            queue_length = max(self._queue_length, added.queue_length)
            fragment_size = self._fragment_size
            if added.fragment_size is not None:
                fragment_size = min(fragment_size or added.fragment_size, added.fragment_size)
        self._throttle_ms, self._throttle_s = throttle_ms, throttle_ms / 1000.0
        if queue_length != self._queue_length:
            self._pending = deque(self._pending, maxlen=queue_length or None)
        self._queue_length = queue_length
        self._fragment_size = fragment_size
        self._compression = next(reversed(self.by_id.values())).compression

    def deliver(self, env: Envelope) -> None:
        """Hand one message to the client, subject to throttle and queue length."""
        if self._throttle_s <= 0.0:
            if self._fragment_size is None:  # the common case, inlined: it runs once per message and client
                self.client.send(env.frame(self._compression), topic=self.topic, queue_length=self._queue_length)
            else:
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


def _extreme(counter: Counter[int], pick: Callable[..., int], *, default: int | None) -> Any:
    """``pick`` (min or max) of the counted values; one value when all ids agree, as they usually do."""
    if not counter:
        return default
    if len(counter) == 1:
        return next(iter(counter))
    return pick(counter)
