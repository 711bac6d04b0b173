"""Plain HTTP GET of static files on the bridge's port (the phone app and the dashboard pages).

``/`` serves ``index.html``, ``/app`` (or ``/app/``) serves ``app/index.html``, any directory its
``index.html``, anything else the file of that path under the root. Paths that leave the root (``..``,
symlinks pointing outside, encoded separators, NUL) are refused with 404 as if absent; hidden files
(a component starting with ``.``) too.

Other directories can be mounted under a URL prefix: with ``("/reports", report_dir)``,
``/reports/E1/index.html`` is ``report_dir/E1/index.html``, under the same rules.

Every file is sent with a strict ``Content-Security-Policy``: the app and the dashboard load scripts, styles,
images and their WebSocket from this server only (:data:`PAGE_POLICY`); a mounted directory's pages (the
HTML reports, which carry their CSS inline) may also use inline styles, never inline scripts
(:data:`MOUNT_POLICY`). The other security headers are added to every reply by the handshake gate.
"""

from __future__ import annotations

import email.utils
import mimetypes
from dataclasses import dataclass
from pathlib import Path
from typing import Final
from urllib.parse import unquote, urlsplit

_TYPES: Final = {
    ".html": "text/html; charset=utf-8",
    ".htm": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".map": "application/json",
    ".webmanifest": "application/manifest+json",
    ".svg": "image/svg+xml",
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".gif": "image/gif",
    ".ico": "image/x-icon",
    ".webp": "image/webp",
    ".wasm": "application/wasm",
    ".txt": "text/plain; charset=utf-8",
    ".csv": "text/csv; charset=utf-8",
    ".woff2": "font/woff2",
}


#: CSP of the app and the dashboard: everything from this origin, nothing inline, no framing.
PAGE_POLICY: Final = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
    "manifest-src 'self'; font-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)
#: CSP of a mounted directory (the reports): as :data:`PAGE_POLICY`, plus inline ``<style>``.
MOUNT_POLICY: Final = PAGE_POLICY.replace("style-src 'self'", "style-src 'self' 'unsafe-inline'")
#: CSP of every other reply (errors, refusals): nothing may load, nothing may frame it.
DENY_POLICY: Final = "default-src 'none'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
#: Headers sent with every HTTP reply of the bridge, besides the Content-Security-Policy.
SECURITY_HEADERS: Final = (
    ("X-Frame-Options", "DENY"),
    ("Referrer-Policy", "no-referrer"),  # a page URL may carry ?token=
    ("X-Content-Type-Options", "nosniff"),
    ("Cross-Origin-Opener-Policy", "same-origin"),
)


@dataclass(frozen=True)
class HttpReply:
    """What to answer to one GET: status, body and headers (without Date / Content-Length)."""

    status: int
    """HTTP status code."""
    body: bytes
    """Response body."""
    content_type: str
    """Value of the Content-Type header."""
    headers: tuple[tuple[str, str], ...] = ()
    """Extra headers."""


def text_reply(status: int, text: str) -> HttpReply:
    """A short plain-text reply (errors)."""
    return HttpReply(status, text.encode("utf-8"), "text/plain; charset=utf-8")


def content_type(path: Path) -> str:
    """Content-Type of a file, by extension; ``application/octet-stream`` when unknown."""
    suffix = path.suffix.lower()
    if suffix in _TYPES:
        return _TYPES[suffix]
    guessed, _ = mimetypes.guess_type(path.name)
    return guessed or "application/octet-stream"


def _safe_parts(url_path: str) -> list[str] | None:
    """The non-empty segments of a URL's path, or ``None`` for an unsafe one (NUL, backslash, relative,
    a ``.`` / ``..`` or hidden segment); raises ``UnicodeDecodeError`` for a bad percent-encoding."""
    path = unquote(urlsplit(url_path).path, errors="strict")
    if "\x00" in path or "\\" in path or not path.startswith("/"):
        return None
    parts = [p for p in path.split("/") if p]
    if any(p in ("..", ".") or p.startswith(".") for p in parts):
        return None
    return parts


class StaticSite:
    """Files under one root directory (and under mounted directories), served read-only."""

    def __init__(self, root: Path | None, mounts: tuple[tuple[str, Path], ...] = ()) -> None:
        self.root = root.resolve() if root is not None else None
        # longest prefix first, so "/reports/old" wins over "/reports"
        self.mounts = sorted(
            ((tuple(p for p in prefix.split("/") if p), Path(d).resolve()) for prefix, d in mounts),
            key=lambda m: -len(m[0]),
        )

    def resolve(self, url_path: str) -> Path | None:
        """The file a URL path maps to, or ``None`` if there is none inside the root (or its mount)."""
        found = self._resolve(url_path)
        return found[0] if found is not None else None

    def _resolve(self, url_path: str) -> tuple[Path, bool] | None:
        """(file, whether it is under a mount) for a URL path, or ``None``."""
        parts = _safe_parts(url_path)
        if parts is None:
            return None
        root, parts, mounted = self._mounted(parts)
        if root is None:
            return None
        candidate = root.joinpath(*parts).resolve()
        if not candidate.is_relative_to(root):
            return None
        if candidate.is_dir():
            candidate = candidate / "index.html"
        return (candidate, mounted) if candidate.is_file() else None

    def _mounted(self, parts: list[str]) -> tuple[Path | None, list[str], bool]:
        """(the directory, the parts below it, whether it is a mount) of a URL path's parts: the longest
        mount prefix the path starts with, else the root (``None`` without one)."""
        for prefix, directory in self.mounts:
            if prefix and tuple(parts[: len(prefix)]) == prefix:
                return directory, parts[len(prefix) :], True
        return self.root, parts, False

    def reply(self, url_path: str) -> HttpReply:
        """The reply to ``GET url_path``: the file with its type, or 404."""
        try:
            found = self._resolve(url_path)
        except (UnicodeDecodeError, ValueError, OSError):
            found = None
        if found is None:
            return text_reply(404, "not found\n")
        path, mounted = found
        try:
            body = path.read_bytes()
            mtime = path.stat().st_mtime
        except OSError:
            return text_reply(404, "not found\n")
        headers = (
            ("Cache-Control", "no-cache"),
            ("Last-Modified", email.utils.formatdate(mtime, usegmt=True)),
            ("Content-Security-Policy", MOUNT_POLICY if mounted else PAGE_POLICY),
        )
        return HttpReply(200, body, content_type(path), headers)
