"""`goalrl` command line: one parser, one module per command group.

Each module in ``COMMAND_MODULES`` exposes ``register(subparsers)``, adding its subcommands with
``set_defaults(func=handler)``; handlers take the parsed namespace and return an exit code. Flags are
generated from the config dataclasses (``goalrl.core.flags``) and choices come from the registries,
read when the parser is built. Heavy imports (torch, engines) happen inside handlers, so that
``goalrl --help`` and every ``goalrl CMD --help`` stay fast (``bench/cli.py`` measures them).

Every error, a bad flag included, is one line on stderr, ``goalrl: error: ...``, and exit code 2:
bad input (ValueError, a missing file), an OS error (a full disk, no permission, a read-only mount,
a file where a folder should be; the line names the path), a worker that died or could not do its
job, running out of memory. Ctrl-C is one line, ``goalrl: interrupted``, and exit code 130.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from goalrl.core.flags import DefaultsFormatter

COMMAND_MODULES = [
    "goalrl.cli.vision",
    "goalrl.cli.quickstart",
    "goalrl.cli.study",
    "goalrl.cli.rl",
    "goalrl.cli.data",
]


class UsageError(ValueError):
    """A bad command line (unknown flag or choice, missing argument), raised instead of exiting."""

    def __init__(self, message: str, usage: str) -> None:
        super().__init__(message)
        self.usage = usage


class Parser(argparse.ArgumentParser):
    """argparse that raises ``UsageError`` (so ``main`` prints one line) and shows defaults."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        raise UsageError(message, self.format_usage())


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="goalrl",
        description="Learning manipulation under physics constraints with visual perception.",
    )
    from goalrl import __version__

    parser.add_argument("--version", action="version", version=f"goalrl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


INTERRUPTED = 130  # the shell's code for a command ended by SIGINT (128 + 2)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except UsageError as exc:
            print(f"goalrl: error: {exc}\n{exc.usage}", end="", file=sys.stderr)
            return 2
        func = getattr(args, "func", None)
        if func is None:
            parser.print_help()
            return 2
        return int(func(args) or 0)
    except KeyboardInterrupt:
        print("goalrl: interrupted", file=sys.stderr)
        return INTERRUPTED
    except Exception as exc:
        line = error_line(exc)
        if line is None:
            raise  # a bug: the traceback is what helps
        print(f"goalrl: error: {line}", file=sys.stderr)
        return 2


def error_line(exc: BaseException) -> str | None:
    """The one line for an expected failure (bad input, an OS error, a worker), None for a bug."""
    from concurrent.futures import BrokenExecutor

    from goalrl.core.io import describe_os_error
    from goalrl.core.parallel import WorkerError

    if isinstance(exc, OSError) and exc.errno is not None:
        return describe_os_error(exc)
    if isinstance(exc, ValueError | OSError | WorkerError):  # our FileNotFoundError(message) too
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if isinstance(exc, BrokenExecutor):
        return ("a worker process ended abruptly (killed, or out of memory?); nothing it had not "
                "finished was written")
    if isinstance(exc, MemoryError):
        return "out of memory" + (f" ({exc})" if str(exc) else "")
    return None


if __name__ == "__main__":
    sys.exit(main())
