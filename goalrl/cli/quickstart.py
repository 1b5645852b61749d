"""`goalrl quickstart`: the end-to-end tour (goalrl.experiments.quickstart)."""

from __future__ import annotations

import argparse

QUICKSTART_SCALES = ("default", "smoke")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("quickstart", help="end-to-end tour; writes DIR/report.md and report.html")
    p.add_argument("--out", default="demo-output", help="output folder (default: demo-output)")
    p.add_argument("--scale", default="default", choices=QUICKSTART_SCALES, help="how much work")
    p.add_argument("--seed", type=int, default=0, help="seed of every stage (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    """--out is new, empty or a quickstart's own (``goalrl-run.json``); the folder's lock is held
    throughout."""
    from goalrl.cli.run_folder import run_folder
    from goalrl.experiments.quickstart import QUICKSTART_OWNED, run

    with run_folder(args.out, None, "quickstart", QUICKSTART_OWNED):
        return run(args)
