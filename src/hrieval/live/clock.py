"""Time for the live loop: a deterministic simulated clock, the wall clock, and a bounded frame mailbox.

**Simulated clock** (campaigns): scene time advances only when the loop advances it, by control periods.
The person's motion and the sensor's frames are functions of scene time, so every planner and seed sees
the same person, frame for frame; computation (planning, perception) costs no scene time. The wall time of
each computation is still measured and stored, as a figure, never as something that changes the run.

**Wall clock** (real-time use): scene time is ``time.monotonic()`` since the start; ``sleep_until`` waits.

**Frames.** Sensors deliver frames at their own rate (the Azure Kinect at 30 Hz). A :class:`Mailbox` keeps
at most ``capacity`` frames: putting one into a full mailbox drops the oldest, and taking returns the
newest and drops the rest. Both kinds of drop are counted. Memory stays bounded however far the loop falls
behind; there is no queue to grow.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

from hrieval.errors import HrievalError

T = TypeVar("T")


class Clock(Protocol):
    """Scene time in seconds from the start of a run."""

    realtime: bool

    def now(self) -> float: ...

    def sleep_until(self, t_s: float) -> None:
        """Advance to scene time ``t_s`` (simulated) or wait for it (wall clock); never goes back."""
        ...


class SimClock:
    """Deterministic scene time: it moves only through :meth:`sleep_until` / :meth:`advance`."""

    realtime = False

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = float(start_s)

    def now(self) -> float:
        return self._t

    def sleep_until(self, t_s: float) -> None:
        if t_s > self._t:
            self._t = float(t_s)

    def advance(self, dt_s: float) -> None:
        if dt_s < 0:
            raise HrievalError(f"the simulated clock cannot go back; got dt_s = {dt_s}")
        self._t += float(dt_s)


class WallClock:
    """Scene time = monotonic wall time since construction."""

    realtime = True

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def sleep_until(self, t_s: float) -> None:
        delay = t_s - self.now()
        if delay > 0:
            time.sleep(delay)


@dataclass(frozen=True)
class MailboxStats:
    received: int
    """Frames put into the mailbox."""
    taken: int
    """Frames the loop used."""
    dropped: int
    """Frames never used: overwritten while the loop was busy, or older than the newest at a take."""


class Mailbox(Generic[T]):
    """A bounded, thread-safe mailbox of the newest items: put never blocks, take returns the newest.

    ``capacity`` (≥ 1) is how many items it holds at most; with the default 1 a put replaces the item
    waiting. Every item is eventually counted as taken or dropped.
    """

    def __init__(self, capacity: int = 1) -> None:
        if capacity < 1:
            raise HrievalError(f"mailbox capacity must be >= 1; got {capacity}")
        self._items: deque[T] = deque(maxlen=capacity)
        self._lock = threading.Lock()
        self._received = 0
        self._taken = 0
        self._dropped = 0

    def put(self, item: T) -> None:
        with self._lock:
            if len(self._items) == self._items.maxlen:
                self._dropped += 1  # deque(maxlen) drops the oldest
            self._items.append(item)
            self._received += 1

    def take(self) -> T | None:
        """The newest item (the others are dropped), or None when empty."""
        with self._lock:
            if not self._items:
                return None
            item = self._items.pop()
            self._dropped += len(self._items)
            self._items.clear()
            self._taken += 1
            return item

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)

    @property
    def stats(self) -> MailboxStats:
        with self._lock:
            return MailboxStats(self._received, self._taken, self._dropped)


class FrameTimer:
    """Frame k of a sensor at ``rate_hz`` is captured at scene time k / rate_hz (k = 0, 1, ...)."""

    def __init__(self, rate_hz: float = 30.0) -> None:
        if not rate_hz > 0:
            raise HrievalError(f"frame rate must be > 0 Hz; got {rate_hz}")
        self.rate_hz = float(rate_hz)
        self._next = 0

    def due(self, t_s: float) -> list[tuple[int, float]]:
        """(index, capture time) of the frames captured since the last call, up to scene time ``t_s``."""
        out = []
        while self._next / self.rate_hz <= t_s + 1e-12:
            out.append((self._next, self._next / self.rate_hz))
            self._next += 1
        return out
