"""The rosbridge v2 WebSocket endpoint, with an in-process API and static pages on the same port.

Usage::

    with BridgeServer(port=0, static_dir="web") as server:
        server.subscribe("huro_move_robot_metric", on_goal, type="geometry_msgs/PoseStamped")
        server.publish("/hrieval/plan_metrics", {"data": json.dumps(metrics)}, type="std_msgs/String")

Threading model:

* the server runs its own asyncio loop on a background thread (``hrieval-bridge``), started by
  :meth:`BridgeServer.start` / ``__enter__`` and stopped, with its port freed, by ``stop`` / ``__exit__``;
* every public method is thread-safe. :meth:`~BridgeServer.publish` never blocks (the message is queued
  onto the loop); ``subscribe``, ``advertise_service`` and the other control calls wait briefly until the
  loop applied them, so a message published after they return is seen; :meth:`~BridgeServer.call_service`
  waits for the reply;
* subscription callbacks run on one callback thread (``hrieval-bridge-callbacks``), one at a time in
  arrival order, each with a fresh dict; a slow callback delays the other callbacks, never the loop; past
  ``callback_queue_size`` waiting messages new ones are dropped (counted in :meth:`~BridgeServer.stats`);
* service handlers run on a small thread pool (``hrieval-bridge-service``), so a slow handler only
  delays its own callers.

Frames go to a client's socket at once while it keeps up; once it pushes back they wait in the client's
bounded outgoing queue, drained by its own writer task, where the oldest messages of a topic are shed: a
client that reads too slowly gets the newest messages, the others are not delayed. The protocol subset,
the security rules and the topic conventions are described in ``docs/rosbridge.md``.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import dataclasses
import json
import logging
import threading
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from hrieval.errors import MissingDependencyError, ServerError
from hrieval.server import protocol, security
from hrieval.server.broker import Broker, Limits, LocalSubscription, ServiceHandler
from hrieval.server.callbacks import CallbackThread
from hrieval.server.config import BridgeConfig, BridgeStats
from hrieval.server.handshake import HandshakeGate
from hrieval.server.sessions import Sessions

__all__ = ["BridgeConfig", "BridgeServer", "BridgeStats", "LocalSubscription", "ServiceCallError"]

log = logging.getLogger(__name__)
_T = TypeVar("_T")
_CONTROL_TIMEOUT_S = 10.0


class ServiceCallError(ServerError):
    """An in-process :meth:`BridgeServer.call_service` failed; the message is the service's error."""


class BridgeServer:
    """rosbridge v2 server (context manager); see the module docstring for the threading model."""

    def __init__(self, config: BridgeConfig | None = None, /, **overrides: Any) -> None:
        try:
            self.config = dataclasses.replace(config or BridgeConfig(), **overrides)
        except TypeError as exc:
            fields = ", ".join(f.name for f in dataclasses.fields(BridgeConfig))
            raise ServerError(f"{exc}; BridgeConfig fields: {fields}") from None
        self._token = security.resolve_token(self.config.token)
        required = self.config.require_token
        self._token_required = not security.is_loopback_host(self.config.host) if required is None else required
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._callbacks: CallbackThread | None = None
        self._executor: concurrent.futures.ThreadPoolExecutor | None = None
        self._broker: Broker | None = None
        self._stop_event: asyncio.Event | None = None
        self._port = 0
        self._counts = dict.fromkeys(("received", "sent", "status_errors", "rate_limited", "dropped_clients"), 0)

    # --- lifecycle --------------------------------------------------------------------------------------

    def start(self) -> BridgeServer:
        """Bind and serve on a background thread; raises :class:`ServerError` if the port cannot be bound."""
        if self._thread is not None:
            raise ServerError("the bridge server is already started")
        try:
            import websockets.asyncio.server  # noqa: F401
        except ImportError as exc:
            raise MissingDependencyError(f"the bridge needs websockets: pip install 'hrieval[server]' ({exc})") from exc
        ready = threading.Event()
        failure: list[BaseException] = []
        self._executor = concurrent.futures.ThreadPoolExecutor(
            self.config.service_workers, thread_name_prefix="hrieval-bridge-service"
        )
        self._callbacks = CallbackThread(max_waiting=self.config.callback_queue_size)
        self._callbacks.start()
        self._thread = threading.Thread(target=self._run, args=(ready, failure), name="hrieval-bridge", daemon=True)
        self._thread.start()
        ready.wait()
        if failure:
            self.stop()
            error = failure[0]
            raise ServerError(
                f"could not serve on {self.config.host}:{self.config.port}: {error} (port=0 picks a free port)"
            ) from error
        log.info("rosbridge endpoint on %s (token %s)", self.url, "required" if self._token_required else "off")
        return self

    def stop(self, timeout_s: float = 10.0) -> None:
        """Close every connection, free the port and join the threads; safe to call twice."""
        loop, thread = self._loop, self._thread
        if thread is not None and loop is not None and self._stop_event is not None and thread.is_alive():
            loop.call_soon_threadsafe(self._stop_event.set)
        if thread is not None:
            thread.join(timeout_s)
            if thread.is_alive():
                log.error("bridge thread did not stop within %.1f s", timeout_s)
        if self._callbacks is not None:
            self._callbacks.stop(timeout_s)
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
        self._thread = self._callbacks = self._executor = self._loop = self._broker = None

    def __enter__(self) -> BridgeServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self, ready: threading.Event, failure: list[BaseException]) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)  # this thread's loop, for the asyncio helpers used at shutdown
        try:
            loop.run_until_complete(self._serve(loop, ready, failure))
        except BaseException as exc:  # noqa: BLE001 - reported to start() or logged, never lost
            if not ready.is_set():
                failure.append(exc)
            else:
                log.exception("bridge loop failed")
        finally:
            ready.set()
            leftovers = asyncio.all_tasks(loop)  # e.g. service calls still waiting for a handler
            for task in leftovers:
                task.cancel()
            loop.run_until_complete(asyncio.gather(*leftovers, return_exceptions=True))
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.run_until_complete(loop.shutdown_default_executor())
            loop.close()

    async def _serve(self, loop: asyncio.AbstractEventLoop, ready: threading.Event, failure: list) -> None:
        from websockets.asyncio.server import serve

        cfg = self.config
        assert self._executor is not None
        self._stop_event = asyncio.Event()
        self._broker = Broker(
            loop,
            self._executor,
            service_timeout_s=cfg.service_timeout_s,
            check_token=lambda mac: security.token_matches(mac, self._token),
            limits=Limits(
                subscriptions_per_client=cfg.max_subscriptions_per_client,
                topics_per_client=cfg.max_topics_per_client,
                services_per_client=cfg.max_services_per_client,
                topics=cfg.max_topics,
                services=cfg.max_services,
                param_bytes=cfg.max_param_bytes,
                params_total_bytes=cfg.max_params_total_bytes,
            ),
        )
        try:
            sessions = Sessions(
                cfg,
                self._broker,
                token=self._token,
                token_required=self._token_required,
                port=lambda: self._port,
                counts=self._counts,
            )
            server = await serve(
                sessions.handle,
                cfg.host,
                cfg.port,
                process_request=HandshakeGate(
                    cfg, token=self._token, token_required=self._token_required, port=lambda: self._port
                ),
                max_size=max(4 * cfg.max_message_bytes, cfg.max_message_bytes + (1 << 16)),
                compression="deflate" if cfg.permessage_deflate else None,
                ping_interval=cfg.ping_interval_s,
                close_timeout=2.0,
                server_header=None,
            )
        except OSError as exc:
            failure.append(exc)
            return
        self._port = server.sockets[0].getsockname()[1]
        self._loop = loop
        ready.set()
        try:
            await self._stop_event.wait()
        finally:
            server.close()
            await server.wait_closed()

    # --- properties ---------------------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The bound TCP port (the ephemeral one when configured with port 0); 0 before start."""
        return self._port

    @property
    def host(self) -> str:
        """The bound address."""
        return self.config.host

    @property
    def token(self) -> str:
        """The access token (for the CLI to print); only checked when :attr:`token_required`."""
        return self._token

    @property
    def token_required(self) -> bool:
        """Whether pages and WebSocket operations need the token."""
        return self._token_required

    @property
    def url(self) -> str:
        """``ws://host:port`` of the endpoint; a wildcard bind address (``0.0.0.0``) is shown as this
        machine's LAN address (:func:`~hrieval.server.security.lan_address`), which other devices can use."""
        return f"ws://{self._display_host()}:{self._port}"

    def page_url(self, path: str = "/", *, host: str | None = None) -> str:
        """``http://`` URL of a page (host as in :attr:`url`), with ``?token=`` once when the token is required."""
        query = f"?token={self._token}" if self._token_required else ""
        return f"http://{host or self._display_host()}:{self._port}{path}{query}"

    def _display_host(self) -> str:
        host = self.config.host
        if host in ("", "0.0.0.0", "::"):
            host = security.lan_address()
        return f"[{host}]" if ":" in host else host

    # --- in-process API -----------------------------------------------------------------------------------

    def publish(self, topic: str, msg: Mapping[str, Any], *, type: str = "", latch: bool = False) -> None:
        """Publish ``msg`` on ``topic`` to every subscriber; never blocks (thread-safe).

        ``msg`` is a JSON-like dict in rosbridge conventions (``bytes`` -> base64, see
        :func:`~hrieval.server.protocol.ros_time` for stamps). ``type`` registers the topic's message
        type; ``latch`` keeps the message for later subscribers.
        """
        _check_name("topic", topic)
        if not isinstance(msg, Mapping):
            raise ServerError(f"a ROS message is a dict, got {msg.__class__.__name__} for topic {topic!r}")
        try:
            msg_json = protocol.encode_json(msg)
        except (TypeError, ValueError) as exc:
            raise ServerError(f"message for topic {topic!r} cannot be encoded: {exc}") from None
        broker = self._running()
        known = broker.topics.get(topic)  # a racy read, only to fail early in the caller's thread
        if type and known is not None and not protocol.same_type(known.type, type):
            raise ServerError(f"topic {topic!r} has type {known.type!r}, not {type!r}")
        self._call_soon(self._publish_on_loop, topic, msg_json, latch, type)

    def _publish_on_loop(self, topic: str, msg_json: str, latch: bool, type_: str) -> None:
        try:
            self._running().publish(topic, msg_json, latch=latch, owner=None, type_=type_)
        except protocol.ProtocolError as exc:
            log.error("in-process publish dropped: %s", exc)

    def advertise(self, topic: str, *, type: str) -> None:
        """Make ``topic`` (with its type) known to clients before its first message (thread-safe)."""
        _check_name("topic", topic)

        self._on_loop(lambda broker: broker.advertise_local(topic, type), what=f"topic {topic!r}")

    def subscribe(self, topic: str, callback: Callable[[dict[str, Any]], None], *, type: str = "") -> LocalSubscription:
        """Call ``callback(msg)`` on the callback thread for every message on ``topic`` (thread-safe).

        A latched message, if any, is delivered first. Returns a handle with ``unsubscribe()``.
        """
        _check_name("topic", topic)
        if not callable(callback):
            raise ServerError(f"callback for topic {topic!r} is not callable")
        self._running()
        assert self._callbacks is not None
        sub = LocalSubscription(topic, callback, self._callbacks.dispatch)

        def cancel() -> None:
            if self._broker is not None:
                self._on_loop(lambda broker: broker.remove_local_subscription(sub))
            sub.active = False

        sub._cancel = cancel
        self._on_loop(lambda broker: broker.add_local_subscription(sub, type), what=f"topic {topic!r}")
        return sub

    def unsubscribe(self, subscription: LocalSubscription) -> None:
        """Same as ``subscription.unsubscribe()``."""
        subscription.unsubscribe()

    def advertise_service(self, service: str, type: str, handler: ServiceHandler) -> None:
        """Provide ``service``: ``handler(args) -> values`` runs on the service thread pool (thread-safe).

        Raising in the handler makes the call fail with the exception's message. Replaces a provider that
        is a client; the rosapi services cannot be replaced.
        """
        _check_name("service", service)
        if not callable(handler):
            raise ServerError(f"handler for service {service!r} is not callable")
        self._on_loop(lambda broker: broker.add_local_service(service, type, handler), what=f"service {service!r}")

    def unadvertise_service(self, service: str) -> None:
        """Stop providing an in-process service (thread-safe)."""
        self._on_loop(lambda broker: broker.remove_local_service(service))

    def call_service(
        self, service: str, args: Mapping[str, Any] | None = None, *, timeout_s: float | None = None
    ) -> dict[str, Any]:
        """Call a service provided by a client, in-process or by rosapi; blocks for the reply.

        Raises :class:`ServiceCallError` with the service's error when it fails, is missing or times out.
        Not callable from the bridge's own loop thread.
        """
        if threading.current_thread() is self._thread:
            raise ServerError("call_service would block the bridge loop; call it from another thread")
        future: concurrent.futures.Future[tuple[bool, Any]] = concurrent.futures.Future()

        def reply(ok: bool, values: Any) -> None:
            if not future.done():
                future.set_result((ok, values))

        payload = json.loads(protocol.encode_json(dict(args or {})))
        self._call_soon(lambda: self._running().call(service, payload, reply, timeout_s=timeout_s))
        wait_s = (timeout_s or self.config.service_timeout_s) + _CONTROL_TIMEOUT_S
        ok, values = future.result(timeout=wait_s)
        if not ok:
            raise ServiceCallError(f"service {service!r} failed: {values}")
        return dict(values) if isinstance(values, Mapping) else {"values": values}

    def topics(self) -> dict[str, str]:
        """Active topics -> message type ("" when unknown)."""
        return self._on_loop(lambda broker: broker.topic_types())

    def subscriber_count(self, topic: str) -> int:
        """Number of subscribers of ``topic`` (clients and in-process callbacks)."""
        return self._on_loop(lambda broker: broker.subscriber_count(topic))

    def stats(self) -> BridgeStats:
        """Current counters."""

        def read(broker: Broker) -> BridgeStats:
            return BridgeStats(
                clients=len(broker.clients),
                topics=len(broker.topic_types()),
                services=len(broker.services),
                published=broker.published,
                shed=broker.shed(),
                pending_calls=broker.pending_calls(),
                params_bytes=broker.params.total_bytes,
                callback_dropped=self._callbacks.dropped if self._callbacks else 0,
                **self._counts,
            )

        return self._on_loop(read)

    # --- thread hopping -----------------------------------------------------------------------------------

    def _running(self) -> Broker:
        if self._broker is None or self._loop is None or self._loop.is_closed():
            raise ServerError("the bridge server is not running; use it as a context manager or call start()")
        return self._broker

    def _call_soon(self, fn: Callable[..., object], *args: Any) -> None:
        self._running()
        assert self._loop is not None
        try:
            self._loop.call_soon_threadsafe(fn, *args)
        except RuntimeError as exc:  # loop closed between the check and the call
            raise ServerError(f"the bridge server is stopping: {exc}") from None

    def _on_loop(self, fn: Callable[[Broker], _T], *, what: str = "request") -> _T:
        broker = self._running()
        if threading.current_thread() is self._thread:
            return fn(broker)
        future: concurrent.futures.Future[_T] = concurrent.futures.Future()

        def run() -> None:
            try:
                future.set_result(fn(broker))
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
                future.set_exception(exc)

        self._call_soon(run)
        try:
            return future.result(timeout=_CONTROL_TIMEOUT_S)
        except (ValueError, protocol.ProtocolError) as exc:
            raise ServerError(f"{what}: {exc}") from None


def _check_name(kind: str, name: object) -> None:
    try:
        protocol.check_name(kind, kind, name)
    except protocol.ProtocolError as exc:
        raise ServerError(str(exc)) from None
