"""The HTTP side of the bridge's port: checks on every WebSocket handshake, and static pages.

Runs as websockets' ``process_request`` hook: returning ``None`` lets a WebSocket handshake proceed,
returning a response answers the request (a page, or a refusal) and closes the connection. The rules are
those of :mod:`hrieval.server.security`.
"""

from __future__ import annotations

import asyncio
import dataclasses
import email.utils
import logging
from collections.abc import Callable
from http import HTTPStatus
from typing import Any

from hrieval.server import security
from hrieval.server.config import BridgeConfig
from hrieval.server.static import DENY_POLICY, SECURITY_HEADERS, HttpReply, StaticSite, text_reply

log = logging.getLogger(__name__)


class HandshakeGate:
    """``process_request`` of the bridge: Host, Origin and token checks; static files for plain GETs."""

    def __init__(self, config: BridgeConfig, *, token: str, token_required: bool, port: Callable[[], int]) -> None:
        self._config = config
        self._token = token
        self._token_required = token_required
        self._port = port
        served = config.static_dir is not None or config.static_mounts
        self._site = StaticSite(config.static_dir, config.static_mounts) if served else None
        self._loopback_only = security.is_loopback_host(config.host)

    async def __call__(self, connection: Any, request: Any) -> Any:
        headers = request.headers
        host_header = headers.get("Host")
        if self._loopback_only and host_header is not None:
            # DNS rebinding: a page of another site whose name resolves to 127.0.0.1 sends its own Host.
            host, _ = security.split_host_port(host_header, None)
            if not security.is_loopback_host(host):
                return response(text_reply(403, f"Host {host_header!r} refused: this bridge serves loopback only\n"))
        port = self._port()
        presented = security.presented_token(request.path, headers.get("Cookie"), port)
        if "websocket" in headers.get("Upgrade", "").lower():
            origin = headers.get("Origin")
            if not security.origin_allowed(origin, host_header, self._config.allowed_origins):
                allowed = ", ".join(self._config.allowed_origins) or "none"
                log.warning("WebSocket from origin %r refused", origin)
                return response(text_reply(403, f"origin {origin!r} refused; allowed: same host, {allowed}\n"))
            # No token yet is fine here: the client may still send an ``auth`` op. A wrong one is not.
            if self._token_required and presented is not None and not self._valid(presented):
                return response(text_reply(403, "wrong access token\n"))
            return None
        if self._token_required and not self._valid(presented):
            return response(text_reply(401, "access token required: open this page with ?token=<token>\n"))
        if self._site is None:
            return response(text_reply(404, "no static directory is configured on this bridge\n"))
        reply = await asyncio.to_thread(self._site.reply, request.path)  # file I/O off the loop
        if self._token_required and reply.status == 200:
            # The page's own requests (scripts, the WebSocket) then carry the token without knowing it.
            cookie = f"{security.cookie_name(port)}={self._token}; Path=/; HttpOnly; SameSite=Strict"
            reply = dataclasses.replace(reply, headers=(*reply.headers, ("Set-Cookie", cookie)))
        return response(reply)

    def _valid(self, presented: str | None) -> bool:
        return security.token_matches(presented, self._token)


def response(reply: HttpReply) -> Any:
    """A websockets HTTP ``Response`` for ``reply`` (the connection closes after it), with the security
    headers (:data:`~hrieval.server.static.SECURITY_HEADERS`, and a deny-all CSP when the reply has none)."""
    from websockets.datastructures import Headers
    from websockets.http11 import Response

    names = {name.lower() for name, _ in reply.headers}
    extra = [(n, v) for n, v in SECURITY_HEADERS if n.lower() not in names]
    if "content-security-policy" not in names:
        extra.append(("Content-Security-Policy", DENY_POLICY))
    headers = Headers(
        [
            ("Date", email.utils.formatdate(usegmt=True)),
            ("Connection", "close"),
            ("Content-Length", str(len(reply.body))),
            ("Content-Type", reply.content_type),
            *reply.headers,
            *extra,
        ]
    )
    return Response(reply.status, HTTPStatus(reply.status).phrase, headers, reply.body)
