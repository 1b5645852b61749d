"""The one import of pybullet, with its build banner kept off the terminal.

pybullet's C module prints ``pybullet build time: <date>`` from its init function, once per
process that imports it: a pool of N workers printed it N + 1 times. Python-level redirection
(``contextlib.redirect_stdout``) cannot catch C writes, so the import runs with file descriptors
1 and 2 pointed at a temporary file (C stdio flushed before they are restored); the banner is kept
in ``BANNER`` (engine provenance) and never printed. Every module that needs pybullet imports it
from here (``from goalrl.backends.engine import pybullet as p``).
"""

from __future__ import annotations

import ctypes
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress


@contextmanager
def captured_fds(text: list[str], fds: tuple[int, ...] = (1, 2)) -> Iterator[None]:
    """Point ``fds`` at a temporary file for the block; append what was written there to ``text``.

    Meant for a short, single-threaded moment (an import): another thread's writes in the window
    are captured too.
    """
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    saved = [os.dup(fd) for fd in fds]
    with tempfile.TemporaryFile() as tmp:
        for fd in fds:
            os.dup2(tmp.fileno(), fd)
        try:
            yield
        finally:
            _flush_c_stdio()
            for fd, old in zip(fds, saved, strict=True):
                os.dup2(old, fd)
                os.close(old)
            tmp.seek(0)
            text.append(tmp.read().decode(errors="replace"))


def _flush_c_stdio() -> None:
    """``fflush(NULL)``: C stdout is block-buffered on a pipe, so a banner could outlive the block."""
    with suppress(OSError, AttributeError):  # no C library to call: nothing buffered there either
        ctypes.CDLL(None).fflush(None)


_captured: list[str] = []
if "pybullet" in sys.modules:  # imported before goalrl was: nothing left to capture
    import pybullet
else:
    with captured_fds(_captured):
        import pybullet
BANNER = "".join(_captured).strip()  # e.g. "pybullet build time: Jan  1 2025 00:00:00"

__all__ = ["BANNER", "captured_fds", "pybullet"]
