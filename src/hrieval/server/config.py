"""Settings and counters of the bridge server (frozen records)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hrieval.errors import ServerError


@dataclass(frozen=True)
class BridgeConfig:
    """Settings of a :class:`BridgeServer` (every field has a safe default)."""

    host: str = "127.0.0.1"
    """Address to bind; anything but loopback makes the access token required."""
    port: int = 9090
    """TCP port (0: an ephemeral port, see :attr:`BridgeServer.port`)."""
    static_dir: Path | None = None
    """Directory whose files are served over HTTP (``/`` -> index.html, ``/app`` -> app/index.html)."""
    static_mounts: tuple[tuple[str, Path], ...] = ()
    """Extra directories served under a URL prefix: ``(("/reports", report_dir),)`` (a dict works too)."""
    require_token: bool | None = None
    """Require the access token; ``None``: only when ``host`` is not a loopback address."""
    token: str | None = None
    """The access token; default ``$HRIEVAL_TOKEN``, else a random one (see :attr:`BridgeServer.token`)."""
    allowed_origins: tuple[str, ...] = ()
    """Browser origins allowed besides the bridge's own host (``"http://localhost:5173"``; ``"*"``: any)."""
    max_message_bytes: int = 1 << 20
    """Inbound messages above this size get a status error (4x this closes the connection)."""
    rate_msgs_per_s: float = 2000.0
    """Sustained inbound messages per second per client (token bucket refill)."""
    rate_burst: int = 4000
    """Inbound burst per client (token bucket size)."""
    max_send_queue_messages: int = 1000
    """Frames waiting to be written to one client; past it the oldest waiting message of a topic is shed
    (the client is dropped only when no topic message is left to shed)."""
    max_send_queue_bytes: int = 8 << 20
    """Bytes waiting to be written to one client; past it topic messages are shed as above."""
    max_subscriptions_per_client: int = 1000
    """Subscription ids one client may hold (over all topics); past it ``subscribe`` gets a status error."""
    max_topics_per_client: int = 256
    """Topics one client may advertise, and topics it may subscribe to (each); past it a status error."""
    max_services_per_client: int = 256
    """Services one client may provide; past it ``advertise_service`` gets a status error."""
    max_topics: int = 2048
    """Topics the bridge knows at once; a client op that would add one more gets a status error."""
    max_services: int = 2048
    """Client-provided services the bridge knows at once; past it ``advertise_service`` is refused."""
    max_param_bytes: int = 64 << 10
    """Largest ``/rosapi/set_param`` value (UTF-8 JSON bytes); a larger one fails the call."""
    max_params_total_bytes: int = 512 << 10
    """All parameter names and values together; a ``set_param`` beyond it fails the call."""
    send_stall_timeout_s: float = 10.0
    """A client whose send queue is full and that took no frame for this long is dropped (it stopped reading)."""
    service_timeout_s: float = 10.0
    """A service call not answered within this time fails (a caller's ``timeout`` overrides it)."""
    auth_timeout_s: float = 10.0
    """A connection that has not authenticated within this time is closed (token required only)."""
    callback_queue_size: int = 10_000
    """Messages waiting for in-process callbacks beyond which new ones are dropped."""
    service_workers: int = 4
    """Threads running in-process service handlers."""
    ping_interval_s: float | None = 20.0
    """WebSocket keepalive ping interval (``None``: no pings)."""
    permessage_deflate: bool = False
    """Offer WebSocket permessage-deflate (saves bandwidth, costs CPU and latency)."""

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ServerError(f"port must be in 0..65535 (0: ephemeral), got {self.port}")
        if self.static_dir is not None:
            path = Path(self.static_dir)
            if not path.is_dir():
                raise ServerError(f"static_dir {str(path)!r} is not a directory")
            object.__setattr__(self, "static_dir", path)
        mounts = self.static_mounts.items() if isinstance(self.static_mounts, dict) else self.static_mounts
        checked = []
        for prefix, directory in mounts:
            if not isinstance(prefix, str) or not prefix.strip("/") or not prefix.startswith("/"):
                raise ServerError(f"a static mount prefix is a URL path like '/reports', got {prefix!r}")
            if not Path(directory).is_dir():
                raise ServerError(f"static mount {prefix!r}: {str(directory)!r} is not a directory")
            checked.append((prefix, Path(directory)))
        object.__setattr__(self, "static_mounts", tuple(checked))
        for name in (
            "max_message_bytes",
            "rate_msgs_per_s",
            "rate_burst",
            "max_send_queue_messages",
            "max_send_queue_bytes",
            "max_subscriptions_per_client",
            "max_topics_per_client",
            "max_services_per_client",
            "max_topics",
            "max_services",
            "max_param_bytes",
            "max_params_total_bytes",
            "send_stall_timeout_s",
            "service_timeout_s",
            "auth_timeout_s",
            "callback_queue_size",
            "service_workers",
        ):
            if not getattr(self, name) > 0:
                raise ServerError(f"{name} must be > 0, got {getattr(self, name)!r}")
        object.__setattr__(self, "allowed_origins", tuple(self.allowed_origins))


@dataclass(frozen=True)
class BridgeStats:
    """Counters of a running bridge."""

    clients: int
    """Open WebSocket connections."""
    topics: int
    """Active topics."""
    services: int
    """Services provided by clients or in-process (rosapi excluded)."""
    received: int
    """Frames received from clients."""
    published: int
    """Messages published (by clients and in-process)."""
    sent: int
    """Frames written to clients."""
    status_errors: int
    """Status errors sent for bad input."""
    rate_limited: int
    """Inbound messages dropped by the rate limit."""
    dropped_clients: int
    """Clients dropped for a full send queue or failed authentication."""
    shed: int
    """Topic messages not sent to a client because its send queue was full (the oldest of a topic first)."""
    pending_calls: int
    """Service calls forwarded to a client and not answered yet."""
    params_bytes: int
    """Bytes held by the parameter store (names and values)."""
    callback_dropped: int
    """Messages not delivered to in-process callbacks because their queue was full."""
