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
    """A client with more frames than this waiting to be written is dropped."""
    max_send_queue_bytes: int = 8 << 20
    """A client with more bytes than this waiting to be written is dropped."""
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
    callback_dropped: int
    """Messages not delivered to in-process callbacks because their queue was full."""
