"""The study app's request guard, one ASGI middleware in front of every route.

In order, answering ``{"detail": message}`` on the first failure:

1. ``Host`` must be one of ``allowed_hosts`` (400): a DNS-rebound name never reaches a route.
2. Same origin only (403). ``Origin``, where sent, must be ``http(s)://<Host>``; an unsafe method
   (POST) must carry ``Origin`` or, failing that, a ``Referer`` of that origin (every current
   browser sends ``Origin`` on a POST fetch, same-origin ones included); ``Sec-Fetch-Site``, where
   sent, must say ``same-origin`` for a POST and for ``/api/`` (or ``none``: typed by the user).
3. A POST body must be ``Content-Type: application/json`` (415).
4. A body is read in chunks and refused at ``max_body`` + 1 bytes (413), chunked or not, before
   the rest arrives; a ``Content-Length`` over the limit is refused before any byte is read; a
   body that has not ended ``body_timeout`` seconds after the headers is refused (408).

``allowed_hosts`` entries are ``name`` (any port) or ``name:port``; IPv6 as ``[::1]:8000``. A name
is a DNS name (letters, digits, ``-``, dots) or an IP address; anything else is a ValueError when
the middleware is made (``check_allowed``), not a 500 on every request.
"""

from __future__ import annotations

import asyncio
import ipaddress
import re
from collections.abc import Iterable
from urllib.parse import urlsplit

from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from goalrl.study.limits import BODY_TIMEOUT_S

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")
JSON_TYPE = "application/json"
_DNS_NAME = re.compile(r"(?!-)[a-z0-9_-]{1,63}(?<!-)(\.(?!-)[a-z0-9_-]{1,63}(?<!-))*\.?")

Authority = tuple[str, int | None]


class Rejected(Exception):
    """A request the guard refuses: HTTP ``status`` and a message for ``detail``."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def parse_authority(value: str) -> Authority | None:
    """``host[:port]`` -> (lower-case host, port or None); None when it is not one."""
    try:
        parts = urlsplit("//" + value)
        port = parts.port
    except ValueError:
        return None
    if not parts.hostname or parts.netloc != value or "@" in value:
        return None
    return parts.hostname.lower(), port


def check_allowed(entry: str) -> Authority:
    """An ``allowed_hosts`` entry as (host, port or None); ValueError unless it is a DNS name or an
    IP address, with an optional port."""
    authority = parse_authority(entry)
    if authority is None or not _is_host_name(authority[0]):
        raise ValueError(f"allowed host {entry!r} is not a host name or host:port")
    return authority


def _is_host_name(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return len(name) <= 253 and _DNS_NAME.fullmatch(name) is not None


def _allowed(entries: Iterable[str]) -> list[Authority]:
    return [check_allowed(entry) for entry in entries]


def check_host(host: str, allowed: list[Authority]) -> None:
    """Rejected (400) unless the ``Host`` header names an allowed host (and port)."""
    got = parse_authority(host)
    if got is not None:
        name, port = got[0], got[1] or 80
        if any(name == a_name and a_port in (None, port) for a_name, a_port in allowed):
            return
    raise Rejected(400, f"unknown Host header {host[:80]!r}: open the address the server printed")


def _same_origin(url: str, host: str) -> bool:
    try:
        parts = urlsplit(url)
    except ValueError:
        return False
    return parts.scheme in ("http", "https") and parts.netloc.lower() == host.lower()


def check_origin(headers: Headers, method: str, path: str) -> None:
    """Rejected (403) for a request another site's page could have made."""
    host = headers.get("host", "")
    unsafe = method not in SAFE_METHODS
    origin = headers.get("origin")
    if origin is not None and not _same_origin(origin, host):
        raise Rejected(403, f"cross-origin request from {origin[:80]!r} refused")
    site = headers.get("sec-fetch-site")
    if site is not None and site not in ("same-origin", "none") and (unsafe or
                                                                     path.startswith("/api/")):
        raise Rejected(403, f"cross-site request refused (Sec-Fetch-Site: {site[:40]})")
    if unsafe and origin is None and not _same_origin(headers.get("referer", ""), host):
        raise Rejected(403, "a POST needs an Origin or Referer header of this server")


def check_json(headers: Headers) -> None:
    """Rejected (415) unless the body is declared ``application/json``."""
    media = headers.get("content-type", "").split(";")[0].strip().lower()
    if media != JSON_TYPE:
        raise Rejected(415, f"Content-Type must be {JSON_TYPE}, got {media[:80]!r}")


async def read_body(headers: Headers, receive: Receive, limit: int) -> bytes:
    """The whole body, read chunk by chunk; Rejected (413) at ``limit`` + 1 bytes."""
    too_big = Rejected(413, f"request body over {limit} bytes")
    declared = headers.get("content-length")
    if declared is not None and (not declared.isdigit() or int(declared) > limit):
        raise too_big
    chunks, size = [], 0
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            raise Rejected(400, "client disconnected before the body ended")
        chunk = message.get("body", b"")
        size += len(chunk)
        if size > limit:
            raise too_big
        chunks.append(chunk)
        if not message.get("more_body", False):
            return b"".join(chunks)


class RequestGuard:
    """ASGI middleware applying the checks above to every HTTP request."""

    def __init__(self, app: ASGIApp, *, allowed_hosts: Iterable[str], max_body: int,
                 body_timeout: float = BODY_TIMEOUT_S) -> None:
        self.app, self.allowed, self.max_body = app, _allowed(allowed_hosts), max_body
        self.body_timeout = body_timeout

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        try:
            check_host(headers.get("host", ""), self.allowed)
            check_origin(headers, scope["method"], scope["path"])
            if scope["method"] not in SAFE_METHODS:
                check_json(headers)
                receive = _replay(await self._body(headers, receive), receive)
        except Rejected as exc:
            close = {"Connection": "close"} if exc.status in (400, 408, 413) else None
            response = JSONResponse({"detail": str(exc)}, status_code=exc.status, headers=close)
            await response(scope, receive, send)
            return
        await self.app(scope, receive, send)


    async def _body(self, headers: Headers, receive: Receive) -> bytes:
        try:
            return await asyncio.wait_for(read_body(headers, receive, self.max_body),
                                          self.body_timeout)
        except TimeoutError:
            raise Rejected(408, f"request body not received within {self.body_timeout:g} s") from None


def _replay(body: bytes, receive: Receive) -> Receive:
    """A ``receive`` that gives the already-read body once, then defers to the real one."""
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if sent:
            return await receive()
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    return replay
