"""Frame stamps checked before a frame may touch the map: one bad stamp must not change the perceived world.

The occupancy map decays unobserved cells by the time between frame stamps (see :mod:`.occupancy`), so a
stamp is an input that can do harm: a frame stamped 1e300 would decay every cell at once and, once it is
the latest stamp, stop decay for good. :class:`StampGuard` accepts a frame's stamp only when it is

- finite,
- not before the latest accepted stamp (an equal one is a repeat: accepted, nothing decays), and
- at most ``max_step_s`` plus the clock time elapsed since the latest accepted frame after it (a sensor that
  really paused for a minute also paused on the clock; a replay faster than real time steps by its frame
  period, far below the bound).

A rejected frame is counted and leaves the map untouched. A stream whose clock really jumped (a bag with a
gap, a sensor that restarted at 0) would be rejected for good, so after ``resync_frames`` rejected frames in
a row that agree with each other (finite, in order, each within the bound of the one before) the last of
them starts a new timeline: it is accepted, decaying the map by its step from the frame before it (one
frame period), not by the jump. Old observations therefore fade over ``decay_s`` of the new timeline, as if
the gap had not happened; they are never wiped by a stamp.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from hrieval.errors import PerceptionError


@dataclass(frozen=True)
class StampPolicy:
    """Bounds of :class:`StampGuard`."""

    max_step_s: float = 10.0
    """A stamp may be at most this much (plus the clock time elapsed) after the latest accepted one, seconds."""
    resync_frames: int = 3
    """Rejected frames in a row, consistent with each other, after which the stream's new timeline is taken."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_step_s) and self.max_step_s > 0):
            raise PerceptionError(f"max_step_s must be a positive number of seconds; got {self.max_step_s}")
        if not (isinstance(self.resync_frames, int) and self.resync_frames >= 1):
            raise PerceptionError(f"resync_frames must be an integer >= 1; got {self.resync_frames!r}")


@dataclass(frozen=True)
class StampVerdict:
    """What the guard decided about one stamp."""

    accepted: bool
    dt_s: float
    """Seconds of decay the frame brings (0 when rejected or first)."""
    reason: str = ""
    """Why the frame was rejected ("" when accepted); "resync" when it started a new timeline."""


class StampGuard:
    """Accepts or rejects frame stamps (seconds); see the module docstring."""

    def __init__(self, policy: StampPolicy = StampPolicy(), *, clock: Callable[[], float] = time.monotonic) -> None:
        self.policy = policy
        self.clock = clock
        self.last_s: float | None = None
        """Latest accepted stamp, seconds (None before the first frame)."""
        self._last_clock = 0.0
        self._streak: list[float] = []
        self.rejected = 0
        self.resyncs = 0

    def snapshot(self) -> tuple:
        """The guard's state, for :meth:`restore` (a frame that fails after its stamp was accepted)."""
        return (self.last_s, self._last_clock, list(self._streak), self.rejected, self.resyncs)

    def restore(self, state: tuple) -> None:
        self.last_s, self._last_clock, streak, self.rejected, self.resyncs = state
        self._streak = list(streak)

    def reset(self) -> None:
        self.last_s = None
        self._streak = []

    def check(self, stamp_s: float) -> StampVerdict:
        """Decide about one frame's stamp and, when accepted, advance the guard's time."""
        now = self.clock()
        try:
            stamp = float(stamp_s)
        except (TypeError, ValueError):
            return self._reject(f"stamp {stamp_s!r} is not a number")
        if not math.isfinite(stamp):
            return self._reject(f"stamp {stamp} is not finite")
        if self.last_s is None:
            return self._accept(stamp, now, 0.0, "")
        bound = self.policy.max_step_s + max(0.0, now - self._last_clock)
        step = stamp - self.last_s
        if 0.0 <= step <= bound:
            self._streak = []
            return self._accept(stamp, now, step, "")
        why = (
            f"stamp {stamp:.6g} s is {-step:.6g} s before the previous frame's"
            if step < 0
            else f"stamp {stamp:.6g} s jumps {step:.6g} s past the previous frame's (bound {bound:.3g} s)"
        )
        streak = self._streak
        if streak and not 0.0 <= stamp - streak[-1] <= self.policy.max_step_s:
            streak.clear()
        streak.append(stamp)
        if len(streak) >= self.policy.resync_frames:
            dt = streak[-1] - streak[-2] if len(streak) >= 2 else 0.0
            self._streak = []
            self.resyncs += 1
            return self._accept(stamp, now, dt, "resync")
        return self._reject(why)

    def _accept(self, stamp: float, now: float, dt: float, reason: str) -> StampVerdict:
        self.last_s = stamp
        self._last_clock = now
        return StampVerdict(True, dt, reason)

    def _reject(self, reason: str) -> StampVerdict:
        self.rejected += 1
        return StampVerdict(False, 0.0, reason)
