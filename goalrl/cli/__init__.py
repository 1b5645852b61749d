"""`goalrl` command line: one parser, subcommands registered by the modules that own them.

Each module in ``COMMAND_MODULES`` exposes ``register(subparsers)``, adding its subcommands with
``set_defaults(func=handler)``; handlers take the parsed namespace and return an exit code.
Heavy imports (torch, engines) happen inside handlers so that ``goalrl --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

COMMAND_MODULES = [
    "goalrl.cli.vision",
    "goalrl.cli.quickstart",
    "goalrl.cli.study",
    "goalrl.cli.rl",
    "goalrl.cli.data",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
    args = parser.parse_args(argv)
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
