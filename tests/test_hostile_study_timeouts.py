"""The study server's header timeout (issue 36): a connection that sends nothing, or trickles its
request line a byte at a time, is closed; a normal request, a kept-alive second one and a body
slower than the header timeout are still answered.

The real server settings (``goalrl.cli.study.server_config``, as ``goalrl study serve`` runs it)
under uvicorn in a thread on a free 127.0.0.1 port, the header timeout set to ``TIMEOUT`` for the
test; raw sockets, every loop and wait bounded.
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Iterator

import pytest
from live_server import serving
from test_study import make_study

from goalrl.cli.study import BODY_TIMEOUT_S, HEADER_TIMEOUT_S, listen, server_config
from goalrl.study import guard
from goalrl.study.app import create_app

TIMEOUT = 0.5  # s, the header timeout of the server under test
MARGIN = 1.5  # s allowed past it for the close to reach the client


@pytest.fixture(scope="module")
def port(tmp_path_factory: pytest.TempPathFactory) -> Iterator[int]:
    study = make_study(tmp_path_factory.mktemp("study"))
    with serving(listen("127.0.0.1", 0), lambda port: server_config(
            create_app(study, allowed_hosts=[f"127.0.0.1:{port}"]), header_timeout=TIMEOUT)) as port:
        yield port


def get(port: int, path: str = "/api/choices") -> bytes:
    return f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode()


def closed_within(conn: socket.socket, seconds: float) -> bool:
    """True when the server closes ``conn`` (EOF or reset) within ``seconds``, sending nothing."""
    readable, _, _ = select.select([conn], [], [], seconds)
    if not readable:
        return False
    try:
        data = conn.recv(4096)
    except ConnectionResetError:
        return True
    assert data == b"", f"the server answered instead of closing: {data[:200]!r}"
    return True


def trickle(conn: socket.socket, data: bytes) -> int:
    """Send ``data`` but its last byte, one byte every TIMEOUT / 5 s (each well within the timeout
    of the one before: only a deadline stops it); the bytes sent when the server closed ``conn``."""
    start = time.monotonic()
    for sent in range(len(data) - 1):  # never the last byte: the request must not complete
        try:
            conn.sendall(data[sent:sent + 1])
        except (BrokenPipeError, ConnectionResetError):
            return sent
        if closed_within(conn, TIMEOUT / 5):
            return sent + 1
    raise AssertionError(f"still open after {len(data) - 1} bytes over "
                         f"{time.monotonic() - start:.1f} s")


def responses(conn: socket.socket, count: int = 1) -> list[tuple[bytes, bytes]]:
    """(status line, body) of the next ``count`` responses, each with a Content-Length; the
    socket's timeout bounds every read."""
    data, out = b"", []
    for _ in range(1000):
        head, sep, rest = data.partition(b"\r\n\r\n")
        if sep:
            length = next(int(line.split(b":", 1)[1]) for line in head.split(b"\r\n")
                          if line.lower().startswith(b"content-length:"))
            if len(rest) >= length:
                out.append((head.split(b"\r\n")[0], rest[:length]))
                data = rest[length:]
                if len(out) == count:
                    assert data == b"", f"more than {count} responses: {data[:200]!r}"
                    return out
                continue
        chunk = conn.recv(65536)
        assert chunk, f"connection closed mid-response: {data[:200]!r}"
        data += chunk
    raise AssertionError("responses never ended")


def test_a_connection_that_sends_nothing_is_closed(port: int) -> None:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as conn:
        start = time.monotonic()
        assert closed_within(conn, TIMEOUT + MARGIN)
        assert TIMEOUT - 0.1 <= time.monotonic() - start <= TIMEOUT + MARGIN


def test_a_request_line_trickled_byte_by_byte_is_closed_before_it_completes(port: int) -> None:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as conn:
        start = time.monotonic()
        sent = trickle(conn, get(port))
        assert time.monotonic() - start <= TIMEOUT + MARGIN
    assert sent < len(get(port)) // 2  # cut off well before the request line and headers were in


def test_a_trickle_on_a_kept_alive_connection_is_closed_too(port: int) -> None:
    """uvicorn's keep-alive timer stops at the first byte; the header deadline does not."""
    with socket.create_connection(("127.0.0.1", port), timeout=5) as conn:
        conn.sendall(get(port))
        assert responses(conn)[0][0] == b"HTTP/1.1 200 OK"
        start = time.monotonic()
        assert trickle(conn, get(port)) < len(get(port)) // 2
        assert time.monotonic() - start <= TIMEOUT + MARGIN


def test_a_request_is_answered_and_a_kept_alive_second_one_too(port: int) -> None:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as conn:
        for _ in range(2):  # each wait alone is within the timeout, both together are not:
            time.sleep(TIMEOUT * 0.6)  # the deadline starts again after a response
            conn.sendall(get(port))
            [(status, body)] = responses(conn)
            assert status == b"HTTP/1.1 200 OK" and b"choices" in body
        assert closed_within(conn, TIMEOUT + MARGIN)  # then idle: closed like a new connection


def test_pipelined_requests_are_both_answered(port: int) -> None:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as conn:
        conn.sendall(get(port) + get(port))
        assert [status for status, _ in responses(conn, 2)] == [b"HTTP/1.1 200 OK"] * 2
        assert closed_within(conn, TIMEOUT + MARGIN)


def test_a_body_slower_than_the_header_timeout_is_still_read(port: int) -> None:
    """Once the headers are in, the body is the guard's (BODY_TIMEOUT_S), not this timeout's."""
    body = b"{}"
    head = (f"POST /api/rate HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
            f"Origin: http://127.0.0.1:{port}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\n\r\n").encode()
    with socket.create_connection(("127.0.0.1", port), timeout=5) as conn:
        conn.sendall(head)
        assert not closed_within(conn, TIMEOUT * 2)
        conn.sendall(body)
        [(status, reply)] = responses(conn)
        assert status.startswith(b"HTTP/1.1 4") and b"detail" in reply  # the app's own refusal


def test_serve_help_states_the_timeouts(capsys: pytest.CaptureFixture[str]) -> None:
    from goalrl.cli import main

    with pytest.raises(SystemExit):
        main(["study", "serve", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert (f"headers must arrive within {HEADER_TIMEOUT_S:g} s of connecting or of the previous "
            "response, or the connection is closed") in text
    assert f"a body must end within {BODY_TIMEOUT_S:g} s of its headers (408)" in text
    assert BODY_TIMEOUT_S == guard.BODY_TIMEOUT_S  # one constant (goalrl.study.limits)
