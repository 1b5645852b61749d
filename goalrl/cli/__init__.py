"""`goalrl` command line: one parser, one module per command group.

Each module in ``COMMAND_MODULES`` exposes ``register(subparsers)``, adding its subcommands with
``set_defaults(func=handler)``; handlers take the parsed namespace and return an exit code. Flags are
generated from the config dataclasses (``goalrl.core.flags``) and choices come from the registries,
read when the parser is built. Heavy imports (torch, engines) happen inside handlers, so that
``goalrl --help`` and every ``goalrl CMD --help`` stay fast (``bench/cli.py`` measures them).

Every error, a bad flag included, is one line on stderr, ``goalrl: error: ...``, and exit code 2.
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


def main(argv: Sequence[str] | None = None) -> int:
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
    try:
        return int(func(args) or 0)
    except (ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"goalrl: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
