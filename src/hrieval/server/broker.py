"""Routing core of the bridge: topics, latched messages, services and the rosbridge ops that act on them.

The broker knows nothing of sockets: clients are :class:`~hrieval.server.clients.Client` queues, the
in-process side is :class:`LocalSubscription` sinks and plain-function services. It runs on the event loop
thread only; :class:`~hrieval.server.bridge.BridgeServer` hops onto that thread for every call.

Topic and service names are used exactly as given: ``huro_move_robot_metric`` and
``/huro_move_robot_metric`` are two different topics here (ROS 1 would resolve the relative name against
the bridge node's namespace).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import itertools
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Final, Literal

from hrieval.server import protocol, rosapi
from hrieval.server.clients import Client, Envelope, SubOptions, TopicDelivery

log = logging.getLogger(__name__)

#: Reply of a service call: (success, values dict or error string).
Reply = Callable[[bool, Any], None]
#: An in-process service: request args -> response values; raising makes the call fail.
ServiceHandler = Callable[[dict[str, Any]], Mapping[str, Any]]
_MAX_LISTED: Final = 20


class LocalSubscription:
    """Handle of an in-process subscription (from :meth:`BridgeServer.subscribe`)."""

    def __init__(self, topic: str, callback: Callable[[dict[str, Any]], None], dispatch: Callable) -> None:
        self.topic = topic
        """Topic name, exactly as given."""
        self.callback = callback
        """Called with each message (a fresh dict) on the bridge's callback thread."""
        self._dispatch = dispatch
        self._cancel: Callable[[], None] | None = None
        self.active = True
        """False once unsubscribed (or the server stopped)."""

    def deliver(self, env: Envelope) -> None:
        """Queue the message for the callback thread (never blocks the loop)."""
        if self.active:
            self._dispatch(self, env)

    def unsubscribe(self) -> None:
        """Stop receiving messages; safe to call twice, from any thread."""
        if self.active and self._cancel is not None:
            self._cancel()


@dataclass(eq=False)
class _Topic:
    type: str = ""
    publishers: set[Client] = field(default_factory=set)
    local_publisher: bool = False
    sinks: dict[object, TopicDelivery | LocalSubscription] = field(default_factory=dict)
    latched: Envelope | None = None
    latched_owner: Client | None = None

    def active(self) -> bool:
        return bool(self.publishers or self.sinks or self.latched or self.local_publisher)


@dataclass(frozen=True)
class _Service:
    type: str
    kind: Literal["client", "local"]
    provider: Client | None = None
    handler: ServiceHandler | None = None


@dataclass(eq=False)
class _Pending:
    reply: Reply
    provider: Client
    service: str
    timer: asyncio.TimerHandle
    caller: Client | None = None


@dataclass(frozen=True)
class Limits:
    """What one client, and all of them together, may register (see :class:`~hrieval.server.config.BridgeConfig`)."""

    subscriptions_per_client: int = 1000
    topics_per_client: int = 256
    services_per_client: int = 256
    topics: int = 2048
    services: int = 2048
    param_bytes: int = 64 << 10
    params_total_bytes: int = 512 << 10


class Broker:
    """Topics and services of one bridge, and the handling of each client op."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        executor: concurrent.futures.Executor,
        *,
        service_timeout_s: float,
        check_token: Callable[[str], bool],
        limits: Limits | None = None,
    ) -> None:
        self.limits = limits = limits or Limits()
        self._loop = loop
        self._executor = executor
        self._service_timeout_s = service_timeout_s
        self._check_token = check_token
        self.topics: dict[str, _Topic] = {}
        self.services: dict[str, _Service] = {}
        self.params = rosapi.ParamStore(max_value_bytes=limits.param_bytes, max_total_bytes=limits.params_total_bytes)
        self.clients: set[Client] = set()
        self._pending: dict[str, _Pending] = {}
        self._call_ids = itertools.count(1)
        self.published = 0
        self._shed_by_gone = 0

    def pending_calls(self) -> int:
        """Service calls forwarded to a providing client and not answered yet."""
        return len(self._pending)

    def shed(self) -> int:
        """Topic messages shed from full send queues, over every client so far."""
        return self._shed_by_gone + sum(c.shed for c in self.clients)

    # --- registry views (rosapi.Registry) ----------------------------------------------------------------

    def topic_types(self) -> dict[str, str]:
        return {name: t.type for name, t in self.topics.items() if t.active()}

    def service_types(self) -> dict[str, str]:
        types = {name: s.type for name, s in self.services.items()}
        types.update({name: ty for name, (ty, _) in rosapi.SERVICES.items()})
        return types

    def subscriber_count(self, topic: str) -> int:
        t = self.topics.get(topic)
        return len(t.sinks) if t else 0

    # --- topics ---------------------------------------------------------------------------------------------

    def advertise_local(self, name: str, type_: str) -> None:
        """The in-process side will publish ``name``: list it (with its type) from now on."""
        self._topic(name, type_).local_publisher = True

    def _topic(self, name: str, type_: str = "", *, id: Any = None, by_client: bool = False) -> _Topic:
        """The topic ``name``, created if new (a client op may not create more than ``limits.topics``).

        Raises :class:`~protocol.ProtocolError`, with nothing changed, on a type conflict or past the limit.
        """
        topic = self.topics.get(name)
        if topic is None:
            if by_client and len(self.topics) >= self.limits.topics:
                raise protocol.ProtocolError(
                    f"topic {name[:80]!r} refused: the bridge already has {len(self.topics)} topics "
                    f"(limit {self.limits.topics})",
                    id=id,
                )
            topic = self.topics[name] = _Topic(type=type_)
        elif type_:
            if not protocol.same_type(topic.type, type_):
                raise protocol.ProtocolError(f"topic {name!r} already has type {topic.type!r}, not {type_!r}", id=id)
            topic.type = topic.type or type_
        return topic

    def _forget_if_idle(self, name: str) -> None:
        topic = self.topics.get(name)
        if topic is not None and not topic.active():
            del self.topics[name]

    def publish(self, name: str, msg_json: str, *, latch: bool, owner: Client | None, type_: str = "") -> None:
        """Fan one message out to every subscriber of ``name`` (and keep it if ``latch``)."""
        if owner is not None and not latch and name not in self.topics:
            self.published += 1  # nobody listens, and an idle topic is not kept
            return
        topic = self._topic(name, type_, by_client=owner is not None)
        if owner is None:
            topic.local_publisher = True
        env = Envelope(name, msg_json)
        self.published += 1
        if latch:
            topic.latched, topic.latched_owner = env, owner
        for sink in list(topic.sinks.values()):
            sink.deliver(env)

    def add_local_subscription(self, sub: LocalSubscription, type_: str) -> None:
        topic = self._topic(sub.topic, type_)
        topic.sinks[sub] = sub
        if topic.latched is not None:
            sub.deliver(topic.latched)

    def remove_local_subscription(self, sub: LocalSubscription) -> None:
        sub.active = False
        topic = self.topics.get(sub.topic)
        if topic is not None:
            topic.sinks.pop(sub, None)
            self._forget_if_idle(sub.topic)

    # --- services -------------------------------------------------------------------------------------------

    def add_local_service(self, name: str, type_: str, handler: ServiceHandler) -> None:
        if rosapi.resolve(name) is not None:
            raise ValueError(f"service {name!r} is provided by the bridge itself (rosapi)")
        old = self.services.get(name)
        if old is not None and old.provider is not None:
            self._drop_service(name)
        self.services[name] = _Service(type_, "local", handler=handler)

    def remove_local_service(self, name: str) -> None:
        if name in self.services and self.services[name].kind == "local":
            del self.services[name]

    def call(
        self, name: str, args: Any, reply: Reply, *, timeout_s: float | None = None, caller: Client | None = None
    ) -> None:
        """Call a service (rosapi, in-process or client-provided); ``reply`` is called exactly once."""
        timeout_s = self._service_timeout_s if timeout_s is None else timeout_s
        if args is None:
            args = {}
        rosapi_name = rosapi.resolve(name)
        if rosapi_name is not None:
            if not isinstance(args, dict):
                reply(False, f"service {name!r} takes an object of arguments, got {type(args).__name__}")
                return
            try:
                reply(True, rosapi.SERVICES[rosapi_name][1](self, args))
            except rosapi.ParamError as exc:
                reply(False, str(exc))
            except Exception as exc:  # a rosapi bug must not take the bridge down
                log.exception("rosapi service %s failed", name)
                reply(False, f"{name} failed: {exc}")
            return
        service = self.services.get(name)
        if service is None:
            known = sorted(self.service_types())
            listed = ", ".join(known[:_MAX_LISTED]) + (", ..." if len(known) > _MAX_LISTED else "")
            reply(False, f"service {name!r} does not exist; available services: {listed}")
        elif service.kind == "local":
            assert service.handler is not None
            self._loop.create_task(self._call_local(name, service.handler, args, reply, timeout_s))
        else:
            assert service.provider is not None
            call_id = f"hrieval_call:{next(self._call_ids)}"
            timer = self._loop.call_later(timeout_s, self._expire, call_id, timeout_s)
            self._pending[call_id] = _Pending(reply, service.provider, name, timer, caller)
            service.provider.send(protocol.call_service_frame(name, args, id=call_id))

    async def _call_local(self, name: str, handler: ServiceHandler, args: Any, reply: Reply, timeout_s: float) -> None:
        try:
            future = self._loop.run_in_executor(self._executor, handler, args)
            values = await asyncio.wait_for(future, timeout_s)
            if not isinstance(values, Mapping):
                raise TypeError(f"a service handler returns a dict of values, got {type(values).__name__}")
            values = dict(values)
            protocol.encode_json(values)  # fail the call here rather than when it is sent
        except TimeoutError:
            reply(False, f"service {name!r} timed out after {timeout_s:g} s")
        except Exception as exc:
            log.debug("service %s failed", name, exc_info=True)
            reply(False, f"{type(exc).__name__}: {exc}")
        else:
            reply(True, values)

    def _expire(self, call_id: str, timeout_s: float) -> None:
        pending = self._pending.pop(call_id, None)
        if pending is not None:
            pending.reply(False, f"service {pending.service!r} timed out after {timeout_s:g} s")

    def _drop_service(self, name: str) -> None:
        service = self.services.pop(name, None)
        if service is None or service.provider is None:
            return
        service.provider.services.discard(name)
        for call_id, pending in list(self._pending.items()):
            if pending.service == name and pending.provider is service.provider:
                del self._pending[call_id]
                pending.timer.cancel()
                pending.reply(False, f"service {name!r} went away before answering")

    # --- clients --------------------------------------------------------------------------------------------

    def add_client(self, client: Client) -> None:
        self.clients.add(client)

    def remove_client(self, client: Client) -> None:
        """Forget everything a disconnected client had: subscriptions, publishers, latches, services."""
        client.closed = True
        if client in self.clients:
            self._shed_by_gone += client.shed
        self.clients.discard(client)
        for name, delivery in client.subs.items():
            delivery.close()
            topic = self.topics.get(name)
            if topic is not None:
                topic.sinks.pop(client, None)
        for name in client.advertised:
            topic = self.topics.get(name)
            if topic is not None:
                topic.publishers.discard(client)
        for topic in self.topics.values():
            if topic.latched_owner is client:
                topic.latched = topic.latched_owner = None
        for name in list(client.services):
            self._drop_service(name)
        for call_id, pending in list(self._pending.items()):
            if pending.caller is client:  # nobody is left to answer
                pending.timer.cancel()
                del self._pending[call_id]
        for name in list(client.subs) + list(client.advertised):
            self._forget_if_idle(name)
        client.subs.clear()
        client.advertised.clear()
        client.subscription_ids = 0
        client.fragments.clear()

    def handle(self, client: Client, message: dict[str, Any]) -> None:
        """Apply one validated client message; raises :class:`~protocol.ProtocolError` on bad requests."""
        op = message["op"]
        if not client.authenticated and op != "auth":
            raise protocol.ProtocolError(
                "authentication required: connect with ?token=<token> or send an 'auth' op with the token in 'mac'",
                id=message.get("id"),
            )
        getattr(self, f"_op_{op}")(client, message)

    def _op_auth(self, client: Client, m: dict[str, Any]) -> None:
        if client.authenticated:
            return
        if not self._check_token(m["mac"]):
            client.status("authentication failed: wrong token")
            client.abort("authentication failed", False)
            return
        client.authenticated = True

    def _op_set_level(self, client: Client, m: dict[str, Any]) -> None:
        client.level = m["level"]

    def _op_status(self, client: Client, m: dict[str, Any]) -> None:
        log.debug("client %d status: %s", client.id, m.get("msg"))

    def _op_advertise(self, client: Client, m: dict[str, Any]) -> None:
        if m["topic"] not in client.advertised and len(client.advertised) >= self.limits.topics_per_client:
            raise protocol.ProtocolError(
                f"advertise {m['topic'][:80]!r} refused: this client already advertises "
                f"{len(client.advertised)} topics (limit {self.limits.topics_per_client})",
                id=m.get("id"),
            )
        topic = self._topic(m["topic"], m["type"], id=m.get("id"), by_client=True)
        topic.publishers.add(client)
        client.advertised[m["topic"]] = bool(m.get("latch"))

    def _op_unadvertise(self, client: Client, m: dict[str, Any]) -> None:
        name = m["topic"]
        client.advertised.pop(name, None)
        topic = self.topics.get(name)
        if topic is not None:
            topic.publishers.discard(client)
            if topic.latched_owner is client:
                topic.latched = topic.latched_owner = None
            self._forget_if_idle(name)

    def _op_publish(self, client: Client, m: dict[str, Any]) -> None:
        name = m["topic"]
        latch = m.get("latch") or client.advertised.get(name, False)
        self.publish(name, protocol.encode_parsed(m["msg"]), latch=bool(latch), owner=client)

    def _op_subscribe(self, client: Client, m: dict[str, Any]) -> None:
        name, sub_id = m["topic"], m.get("id")
        delivery = client.subs.get(name)
        limits = self.limits
        if delivery is None and len(client.subs) >= limits.topics_per_client:
            raise protocol.ProtocolError(
                f"subscribe to {name[:80]!r} refused: this client already subscribes to {len(client.subs)} "
                f"topics (limit {limits.topics_per_client})",
                id=sub_id,
            )
        if (delivery is None or sub_id not in delivery.by_id) and client.subscription_ids >= (
            limits.subscriptions_per_client
        ):
            raise protocol.ProtocolError(
                f"subscribe to {name[:80]!r} refused: this client already holds {client.subscription_ids} "
                f"subscription ids (limit {limits.subscriptions_per_client}); unsubscribe first",
                id=sub_id,
            )
        topic = self._topic(name, m.get("type") or "", id=sub_id, by_client=True)
        options = SubOptions(
            throttle_rate_ms=m.get("throttle_rate") or 0,
            queue_length=m.get("queue_length") or 0,
            compression=m.get("compression") or "none",
            fragment_size=m.get("fragment_size"),
        )
        if delivery is None:
            delivery = client.subs[name] = TopicDelivery(client, name, self._loop)
            topic.sinks[client] = delivery
        delivery.add(sub_id, options)
        if topic.latched is not None:
            delivery.deliver(topic.latched)

    def _op_unsubscribe(self, client: Client, m: dict[str, Any]) -> None:
        name = m["topic"]
        delivery = client.subs.get(name)
        if delivery is None:
            return
        sub_id = m.get("id")
        emptied = delivery.remove(sub_id) if sub_id is not None else delivery.remove_all()
        if emptied:
            del client.subs[name]
            topic = self.topics.get(name)
            if topic is not None:
                topic.sinks.pop(client, None)
            self._forget_if_idle(name)

    def _op_advertise_service(self, client: Client, m: dict[str, Any]) -> None:
        name = m["service"]
        if rosapi.resolve(name) is not None or self.services.get(name, _Service("", "client")).kind == "local":
            raise protocol.ProtocolError(f"service {name!r} is provided by the bridge itself", id=m.get("id"))
        if name not in client.services and len(client.services) >= self.limits.services_per_client:
            raise protocol.ProtocolError(
                f"advertise_service {name[:80]!r} refused: this client already provides {len(client.services)} "
                f"services (limit {self.limits.services_per_client})",
                id=m.get("id"),
            )
        clients_services = sum(s.kind == "client" for s in self.services.values())
        if name not in self.services and clients_services >= self.limits.services:
            raise protocol.ProtocolError(
                f"advertise_service {name[:80]!r} refused: the bridge already has {clients_services} client "
                f"services (limit {self.limits.services})",
                id=m.get("id"),
            )
        if name in self.services:
            log.info("service %s: client %d replaces its previous provider", name, client.id)
            self._drop_service(name)
        self.services[name] = _Service(m["type"], "client", provider=client)
        client.services.add(name)

    def _op_unadvertise_service(self, client: Client, m: dict[str, Any]) -> None:
        name = m["service"]
        service = self.services.get(name)
        if service is not None and service.provider is client:
            self._drop_service(name)

    def _op_call_service(self, client: Client, m: dict[str, Any]) -> None:
        name, call_id = m["service"], m.get("id")

        def reply(ok: bool, values: Any) -> None:
            if client.closed:
                return
            try:
                frame = protocol.service_response_frame(name, values, result=ok, id=call_id)
            except (TypeError, ValueError) as exc:
                frame = protocol.service_response_frame(name, f"unencodable response: {exc}", result=False, id=call_id)
            client.send(frame)

        timeout = m.get("timeout")  # validated: a finite number in protocol.FIELD_RANGES["timeout"]
        timeout_s = float(timeout) if timeout and timeout > 0 else None
        self.call(name, m.get("args"), reply, timeout_s=timeout_s, caller=client)

    def _op_service_response(self, client: Client, m: dict[str, Any]) -> None:
        pending = self._pending.get(m["id"])
        if pending is None or pending.provider is not client:
            log.debug("client %d: service_response for unknown call %r ignored", client.id, m["id"])
            return
        del self._pending[m["id"]]
        pending.timer.cancel()
        result = m.get("result", True)
        values = m.get("values", {} if result else "service failed")
        pending.reply(bool(result), values)

    def _op_fragment(self, client: Client, m: dict[str, Any]) -> None:
        whole = client.fragments.add(m)
        if whole is not None:
            inner = protocol.parse_frame(whole)
            if inner["op"] == "fragment":
                raise protocol.ProtocolError("a fragment may not contain a fragment", id=m["id"])
            self.handle(client, inner)
