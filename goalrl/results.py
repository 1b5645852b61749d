"""``python -m goalrl.results``: the results files' command line (the code is in goalrl.core).

    python -m goalrl.results                      # rewrite the README's results section
    python -m goalrl.results --render-md          # rewrite results/*.md from their JSON
    python -m goalrl.results --check [--no-replay] [--budget S] [--replay-all] [--only NAME ...]
    python -m goalrl.results --record-fingerprint results/NAME.json [...]
    python -m goalrl.results --annotate results/NAME.json "a correction of its notes"

``--check`` verifies each results file by its code hash or, where the code changed, by replaying
its behaviour fingerprint (``goalrl.core.results_check``); ``--record-fingerprint`` takes a file's
fingerprint baseline (``goalrl.core.replay``), once, on the code that made it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from goalrl.core.fingerprint import BUDGET_S
from goalrl.core.replay import ReplayError, record_fingerprint
from goalrl.core.results import RESULTS_DIR, annotate, render_md, update_readme
from goalrl.core.results_check import CheckOptions, check_results


def parser() -> argparse.ArgumentParser:
    """The command line (``main``)."""
    p = argparse.ArgumentParser(prog="python -m goalrl.results", description=__doc__.splitlines()[0])
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true",
                      help="verify each results file (code hash, else a fingerprint replay); exit 1 "
                           "naming the stale ones")
    mode.add_argument("--render-md", action="store_true",
                      help="rewrite results/*.md from their JSON (the JSON untouched)")
    mode.add_argument("--record-fingerprint", type=Path, nargs="+", metavar="FILE",
                      help="replay these results files' recipes at the fingerprint budget and store "
                           "the outputs as their baseline (refused for a file that has one)")
    mode.add_argument("--annotate", nargs=2, metavar=("FILE", "TEXT"),
                      help="add a dated correction of a results file's notes (its numbers, notes "
                           "and provenance stay as the run wrote them)")
    p.add_argument("--results", type=Path, default=RESULTS_DIR, help="folder of the results files")
    p.add_argument("--root", type=Path, default=Path("."),
                   help="the checkout whose files the recorded paths name")
    p.add_argument("--no-replay", action="store_true",
                   help="with --check: never replay; a file whose code changed fails unless a "
                        "replay verified today's code before")
    p.add_argument("--replay-all", action="store_true",
                   help="with --check: replay every file with a fingerprint, changed or not")
    p.add_argument("--only", nargs="+", metavar="NAME",
                   help="with --check: only these results files of --results (e.g. "
                        "stability_cam.json)")
    p.add_argument("--budget", type=float, default=BUDGET_S, metavar="S",
                   help="wall-clock seconds one file's replay may take")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; 0 on success, 1 when the check fails, 2 on a bad command."""
    p = parser()
    args = p.parse_args(argv)
    if not args.budget > 0:
        p.error(f"--budget must be > 0 (got {args.budget:g})")
    if (args.no_replay or args.replay_all or args.only) and not args.check:
        p.error("--no-replay, --replay-all and --only go with --check")
    if args.check:
        only = None if args.only is None else frozenset(Path(n).name for n in args.only)
        options = CheckOptions(replay=not args.no_replay, budget_s=args.budget,
                               force=args.replay_all, only=only)
        check = check_results(args.root / args.results, args.root, options)
        print("\n".join([*check.lines, check.summary()]))
        return 1 if check.failures else 0
    if args.annotate:
        try:
            entry = annotate(args.root / args.annotate[0], args.annotate[1])
        except (ValueError, OSError) as exc:
            p.error(str(exc))
        print(f"{args.annotate[0]}: annotated ({entry['time_utc']})")
        return 0
    if args.record_fingerprint:
        return _record(args.record_fingerprint, args.root.resolve(), args.budget)
    if args.render_md:
        rewritten = render_md(args.root / args.results)
        print(f"{len(rewritten)} results markdown file(s) rewritten")
        return 0
    changed = update_readme(args.root / "README.md", args.root / args.results)
    print("README results section " + ("updated" if changed else "already current"))
    return 0


def _record(paths: list[Path], root: Path, budget_s: float) -> int:
    failed = 0
    for path in paths:
        try:
            entry = record_fingerprint(root / path, root, budget_s)
        except (ReplayError, ValueError, OSError) as exc:
            print(f"FAIL {path}: {exc}")
            failed += 1
            continue
        print(f"ok {path}: fingerprint {entry['sha256'][:12]} ({len(entry['outputs'])} outputs, "
              f"{entry['replay_wall_s']:.1f} s)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
