"""The study server's connections: uvicorn's h11 protocol with a header timeout.

uvicorn (0.58) times out an idle kept-alive connection, but only until its first byte: any data
cancels the keep-alive timer, and before the first request there is no timer at all. A client
that connects and sends nothing, or trickles its request line and headers a byte a second, holds
a connection (a file descriptor, a protocol object) for ever. ``HeaderTimeoutProtocol`` closes a
connection whose next request's headers are not complete within ``header_timeout`` seconds of
the connection opening or of the previous response finishing. The deadline is not moved by the
bytes that do arrive, so a trickle is cut off as surely as silence. Once a request's headers are
in, the app is running and the body is ``goalrl.study.guard``'s (408 after its own timeout).

Nothing is answered on a timeout (the connection is closed): a client that sent nothing may be a
browser's spare connection, and a reply would be read as the answer to its next request.
"""

from __future__ import annotations

import asyncio
import contextlib

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol


class HeaderTimeoutProtocol(H11Protocol):
    """``H11Protocol`` that closes a connection not sending complete request headers in time.

    Made with its ``header_timeout`` by ``header_timeout_protocol`` (``goalrl study serve`` passes
    ``goalrl.cli.study.HEADER_TIMEOUT_S``), and given to uvicorn as ``uvicorn.Config(http=...)``.
    """

    header_timeout: float
    _header_timer: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._follow_headers()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)  # a complete request line and headers start a cycle here
        self._follow_headers()

    def on_response_complete(self) -> None:
        super().on_response_complete()  # a pipelined request already buffered starts here
        self._follow_headers()

    def connection_lost(self, exc: Exception | None) -> None:
        self._stop_header_timer()
        super().connection_lost(exc)

    def _waiting_for_headers(self) -> bool:
        """True between requests: no request yet, or the last one answered in full."""
        if self.transport.is_closing() or self.transport.get_protocol() is not self:
            return False
        return self.cycle is None or self.cycle.response_complete

    def _follow_headers(self) -> None:
        """Arm the timer when a wait for headers begins (never re-arm it: the deadline stays put
        while bytes trickle in); stop it once a request is being handled."""
        if not self._waiting_for_headers():
            self._stop_header_timer()
        elif self._header_timer is None:
            self._header_timer = self.loop.call_later(self.header_timeout, self._headers_late)

    def _stop_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_late(self) -> None:
        self._header_timer = None
        if not self._waiting_for_headers():
            return
        with contextlib.suppress(h11.LocalProtocolError):  # h11 in an error state: close anyway
            self.conn.send(h11.ConnectionClosed())
        self.transport.close()


def header_timeout_protocol(seconds: float) -> type[HeaderTimeoutProtocol]:
    """``HeaderTimeoutProtocol`` with a header timeout of ``seconds``."""
    if not seconds > 0:
        raise ValueError(f"header timeout must be positive, got {seconds}")

    class Timed(HeaderTimeoutProtocol):
        header_timeout = seconds

    Timed.__name__ = Timed.__qualname__ = "HeaderTimeoutProtocol"
    return Timed
