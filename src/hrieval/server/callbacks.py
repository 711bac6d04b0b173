"""The thread that runs in-process subscription callbacks, fed by a bounded queue from the event loop."""

from __future__ import annotations

import json
import logging
import queue
import threading
import time

from hrieval.server.broker import LocalSubscription
from hrieval.server.clients import Envelope

log = logging.getLogger(__name__)


class CallbackThread:
    """Runs callbacks one at a time, in arrival order, on thread ``hrieval-bridge-callbacks``.

    :meth:`dispatch` is called on the event loop and never blocks: when ``max_waiting`` messages already
    wait, the new one is dropped and counted in :attr:`dropped`. Each callback gets a fresh dict decoded
    from the message's JSON, i.e. exactly what a WebSocket client receives.
    """

    def __init__(self, *, max_waiting: int) -> None:
        self._queue: queue.Queue[tuple[LocalSubscription, Envelope] | None] = queue.Queue(max_waiting)
        self._thread = threading.Thread(target=self._run, name="hrieval-bridge-callbacks", daemon=True)
        self._last_warning_s = 0.0
        self.dropped = 0
        """Messages dropped because the queue was full."""

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float) -> None:
        """Let the waiting callbacks finish (up to ``timeout_s``), then end the thread."""
        if not self._thread.is_alive():
            return
        try:
            self._queue.put(None, timeout=timeout_s)
        except queue.Full:
            log.error("callback thread is stuck; leaving it behind (daemon)")
            return
        self._thread.join(timeout_s)

    def dispatch(self, sub: LocalSubscription, env: Envelope) -> None:
        try:
            self._queue.put_nowait((sub, env))
        except queue.Full:
            self.dropped += 1
            now = time.monotonic()
            if now - self._last_warning_s > 1.0:
                self._last_warning_s = now
                log.warning("in-process callbacks are %d messages behind; dropping", self._queue.qsize())

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            sub, env = item
            if not sub.active:
                continue
            try:
                sub.callback(json.loads(env.msg_json))
            except Exception:  # a callback's bug is logged, the other callbacks keep running
                log.exception("callback for topic %r failed", sub.topic)
