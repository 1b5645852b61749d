"""Process plumbing shared by every fan-out (dataset scenes, recipe cells): executors, Ray, orphans.

``EXECUTORS`` are the names ``--executor`` accepts. Pool workers call ``exit_with_parent`` so a
killed driver (kill -9) leaves no orphans; ``init_ray`` joins ``RAY_ADDRESS`` (a cluster) or starts
a local Ray. Ray is imported by the callers, only when asked for.
"""

from __future__ import annotations

import os
from typing import Any

EXECUTORS = ("local", "ray")
PARENT_POLL_S = 0.5  # s: how often pool workers check that the driver is still alive


class WorkerError(RuntimeError):
    """A job a worker could not do (e.g. no tower found in its attempts): one line in the CLI,
    not a traceback. A RuntimeError, as such failures were before."""


def exit_with_parent(parent: int) -> None:
    """Pool initializer: end this worker when ``parent`` dies (kill -9 leaves no orphans).

    The worker ignores SIGINT: Ctrl-C reaches the whole process group, and the driver alone
    answers it (one line, exit 130) while the pool shuts down, instead of a traceback per worker.
    """
    import signal
    import threading
    import time

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="goalrl-parent-watch").start()


def init_ray(ray: Any, workers: int) -> bool:
    """Connect to ``RAY_ADDRESS`` (a cluster) if set, else start a local Ray with ``workers`` CPUs.

    Returns True when this call started Ray (and so must shut it down).
    """
    if ray.is_initialized():
        return False
    address = os.environ.get("RAY_ADDRESS", "local")
    options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
    if address == "local":
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        options["num_cpus"] = workers
    ray.init(address=address, **options)
    return True
