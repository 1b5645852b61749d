"""Log lines of the libraries underneath, made plain where they do not reach a terminal.

TorchRL's console handler wraps every line in ANSI colour codes (``\\033[92m...``), which end up
verbatim in log files and CI output. ``plain_torchrl_logs()`` swaps its formatter for a plain one
(same fields) unless the handler's stream is a terminal; call it after torchrl is imported.
"""

from __future__ import annotations

import logging

PLAIN_FORMAT = "%(asctime)s [%(name)s][%(levelname)s] %(message)s"


def plain_torchrl_logs() -> None:
    """Give the ``torchrl`` logger's stream handlers a colourless format off a terminal."""
    for handler in logging.getLogger("torchrl").handlers:
        own = type(handler.formatter).__module__.startswith("torchrl")  # not another tool's handler
        if own and isinstance(handler, logging.StreamHandler) and not _is_terminal(handler.stream):
            handler.setFormatter(logging.Formatter(PLAIN_FORMAT))


def _is_terminal(stream: object) -> bool:
    try:
        return bool(stream.isatty())  # type: ignore[attr-defined]
    except (AttributeError, ValueError):  # no such method, or a closed file
        return False
