"""Access control of the bridge: the access token, Origin and Host checks, per-client rate limiting.

Policy (see ``docs/rosbridge.md``):

* bound to a loopback address, no token is needed, but the ``Host`` header must name a loopback host, so a
  web page on another site cannot reach the bridge by DNS rebinding;
* bound to any other address, every page and every WebSocket operation needs the token, given as
  ``?token=...`` on the page or WebSocket URL, as the cookie a page load with the token sets, or in the
  ``mac`` field of a rosbridge ``auth`` op;
* a WebSocket handshake with an ``Origin`` header is accepted only from the same host and port or from an
  explicitly allowed origin; without an ``Origin`` (a non-browser client) it is accepted.
"""

from __future__ import annotations

import hmac
import ipaddress
import os
import secrets
import socket
import time
from collections.abc import Iterable
from http.cookies import CookieError, SimpleCookie
from typing import Final
from urllib.parse import parse_qs, urlsplit

#: Environment variable that supplies the access token.
TOKEN_ENV: Final = "HRIEVAL_TOKEN"
_LOOPBACK_NAMES: Final = frozenset({"localhost", "localhost.localdomain", "ip6-localhost"})


def resolve_token(explicit: str | None) -> str:
    """The access token: the explicit one, else ``$HRIEVAL_TOKEN``, else a fresh random one (128 bits)."""
    if explicit:
        return explicit
    from_env = os.environ.get(TOKEN_ENV, "").strip()
    return from_env or secrets.token_urlsafe(16)


def token_matches(candidate: str | None, token: str) -> bool:
    """Constant-time comparison of a presented token with the real one."""
    return candidate is not None and hmac.compare_digest(candidate.encode(), token.encode())


def is_loopback_host(host: str) -> bool:
    """Whether ``host`` (an address or a name, maybe in brackets) names this machine's loopback interface."""
    host = host.strip("[]").lower()
    if host in _LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def lan_address() -> str:
    """This machine's IPv4 address on its default route, for URLs shown to other devices; 127.0.0.1 if none.

    A UDP ``connect`` only chooses the route and the source address: no packet is sent. Without a route
    (an offline machine), the address the host name resolves to, if it is not a loopback one.
    """
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.connect(("192.0.2.1", 9))  # TEST-NET-1 (RFC 5737): routed like any remote host, never used
            address = probe.getsockname()[0]
        if address and not address.startswith("0."):
            return address
    except OSError:
        pass
    try:
        address = socket.gethostbyname(socket.gethostname())
    except OSError:
        return "127.0.0.1"
    return "127.0.0.1" if is_loopback_host(address) else address


def split_host_port(value: str, default_port: int | None) -> tuple[str, int | None]:
    """``"host:port"`` / ``"[::1]:port"`` / ``"host"`` -> (lower-case host, port)."""
    value = value.strip().lower()
    if value.startswith("["):
        host, _, rest = value[1:].partition("]")
        port_text = rest[1:] if rest.startswith(":") else ""
    elif value.count(":") == 1:
        host, _, port_text = value.partition(":")
    else:
        host, port_text = value, ""
    try:
        port = int(port_text) if port_text else default_port
    except ValueError:
        port = None
    return host, port


def origin_allowed(origin: str | None, host_header: str | None, allowed: Iterable[str]) -> bool:
    """Whether a WebSocket handshake's ``Origin`` is acceptable.

    Accepted: no ``Origin`` (non-browser clients), an origin listed in ``allowed`` (exact match, or
    ``"*"`` for any), or an origin whose host and port equal the ``Host`` header's (loopback names
    ``localhost`` / ``127.0.0.1`` / ``::1`` count as one host).
    """
    if origin is None:
        return True
    allowed = set(allowed)
    if "*" in allowed or origin in allowed or origin.rstrip("/") in allowed:
        return True
    if not host_header or origin == "null":
        return False
    parts = urlsplit(origin)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        return False
    default_port = 443 if parts.scheme == "https" else 80
    try:
        origin_port = parts.port or default_port
    except ValueError:
        return False
    host, port = split_host_port(host_header, default_port)
    origin_host = parts.hostname.lower()
    same_host = origin_host == host or (is_loopback_host(origin_host) and is_loopback_host(host))
    return same_host and origin_port == port


def cookie_name(port: int) -> str:
    """Name of the cookie that carries the token (per port: cookies are not port-specific)."""
    return f"hrieval_token_{port}"


def presented_token(path: str, cookie_header: str | None, port: int) -> str | None:
    """The token a request presents: ``?token=`` in its URL, else the token cookie, else ``None``."""
    query = parse_qs(urlsplit(path).query)
    if query.get("token"):
        return query["token"][0]
    if cookie_header:
        try:
            jar = SimpleCookie(cookie_header)
        except CookieError:
            return None
        morsel = jar.get(cookie_name(port))
        if morsel is not None:
            return morsel.value
    return None


class TokenBucket:
    """Rate limiter: ``rate_per_s`` tokens a second refill a bucket of ``burst`` tokens; a message costs one.

    Not thread-safe; each client has its own and uses it from the event loop only.
    """

    __slots__ = ("_rate", "_burst", "_tokens", "_stamp")

    def __init__(self, *, rate_per_s: float, burst: float) -> None:
        self._rate = rate_per_s
        self._burst = burst
        self._tokens = burst
        self._stamp = time.monotonic()

    def take(self) -> bool:
        """Spend one token; ``False`` (nothing spent) when the bucket is empty."""
        now = time.monotonic()
        self._tokens = min(self._burst, self._tokens + (now - self._stamp) * self._rate)
        self._stamp = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False
