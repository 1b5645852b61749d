"""Thread setup: how many CPU threads torch may use (one place, read by every entry point)."""

from __future__ import annotations

import os

THREADS_ENV = "GOALRL_THREADS"  # environment variable: torch threads when none is given
DEFAULT_THREADS = 1  # small shared machines: one thread per process is the fastest per CPU-second


def set_threads(n: int | None = None) -> int:
    """Set torch's intra-op threads to ``n`` (None: ``$GOALRL_THREADS``, else 1); return it."""
    import torch

    threads = int(os.environ.get(THREADS_ENV, DEFAULT_THREADS)) if n is None else int(n)
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    torch.set_num_threads(threads)
    return threads
