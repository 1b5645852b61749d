"""A real uvicorn server on a loopback socket in a thread, for the study's live-server tests."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import uvicorn


@contextmanager
def serving(sock: socket.socket, make_config: Callable[[int], uvicorn.Config]) -> Iterator[int]:
    """Serve ``make_config(port)`` on the listening ``sock`` until the block ends; yields the
    port. Waits at most 5 s for the server to start and 10 s for it to stop."""
    port = sock.getsockname()[1]
    server = uvicorn.Server(make_config(port))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        for _ in range(500):
            if server.started:
                break
            time.sleep(0.01)
        assert server.started
        yield port
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        sock.close()
