"""Provenance of a run: which code made a result, where and when (stored beside the numbers)."""

from __future__ import annotations

import platform
import sys
import time
from typing import Any

from goalrl import __version__


def provenance() -> dict[str, Any]:
    """goalrl version, Python, platform, command line and time of the run."""
    return {
        "goalrl_version": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "argv": sys.argv,
        "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
