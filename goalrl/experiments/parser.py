"""The one command line of the recipes: same flag, same name, same help in every recipe.

    python recipes/NAME.py --scale smoke|default|paper [--executor local|ray] [--workers N]
        [--runs DIR] [--results DIR]

Every recipe: ``--scale``, ``--runs``, ``--results``, ``--executor``, ``--workers``,
``--no-progress`` and ``--fingerprint`` (the cells of ``--scale`` at a tiny budget, never
reusing a finished run: ``goalrl.core.fingerprint``). Seed sweeps (the RL tables) add ``--seeds N`` and ``--reuse-only``; single-seed
recipes ``--seed S``; the stability recipes the dataset and model flags (``--data``,
``--data-root``, ``--model``, ``--threads``, ``--reuse``, ``--per-group``, ``--epochs``); the RL
recipes ``--policy-episodes N`` (``add_policy_flag``). Recipe specific flags are added to the
returned parser.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from goalrl.core.flags import RegistryChoice
from goalrl.core.parallel import EXECUTORS

SCALES = ("smoke", "default", "paper")


def recipe_parser(
    description: str, *, scales: Sequence[str] = SCALES, runs: str = "runs",
    seeds: bool = True, stability: bool = False,
) -> argparse.ArgumentParser:
    """The parser every recipe starts from (``seeds``: ``--seeds N``, else ``--seed S``)."""
    p = argparse.ArgumentParser(description=description, formatter_class=_Help)
    p.add_argument("--scale", choices=scales, default="default",
                   help="smoke (seconds, a test), default (a fraction of the paper), paper")
    _dir(p, "--runs", "--runs-root", runs, "folder of the per-run (per-cell) outputs")
    _dir(p, "--results", "--out-dir", "results", "folder for <name>.json / .md and figures")
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="where cells run: local processes or Ray tasks (RAY_ADDRESS, else local)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="cells (and dataset scenes) at once; 1 = one after another in-process")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--fingerprint", action="store_true",
                   help="the cells of --scale at a tiny budget (steps, epochs, scenes, episodes cut): "
                        "the behaviour fingerprint that `python -m goalrl.results --check` replays")
    if seeds:
        p.add_argument("--seeds", type=int, default=3, metavar="N", help="seeds 0..N-1 per cell (>= 3 for a spread)")
        p.add_argument("--reuse-only", action="store_true",
                       help="train nothing: tabulate the cells whose runs have all finished")
    else:
        p.add_argument("--seed", type=int, default=0, metavar="S", help="dataset, training and episode seed")
    if stability:
        _stability_flags(p)
    return p


def add_policy_flag(p: argparse.ArgumentParser) -> None:
    """``--policy-episodes N``: the RL recipes' policy SR columns (``goalrl.experiments.runs.
    policy_sr``), on by default; 0 turns them off (the tables as they were before them)."""
    p.add_argument("--policy-episodes", type=_count, default=None, metavar="N",
                   help="greedy episodes per checkpoint (best, final) for the policy SR columns "
                        "(default: 1000; 100 at smoke scale; 4 under --fingerprint); 0: no policy "
                        "SR columns")


def _count(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Show a flag's default, unless it is None / False or its help already says it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False or "(default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def _dir(p: argparse.ArgumentParser, flag: str, old: str, default: str, text: str) -> None:
    """``flag`` (documented) and its old spelling ``old`` (hidden, kept for old command lines)."""
    dest = flag.lstrip("-")
    p.add_argument(flag, type=Path, default=Path(default), metavar="DIR", help=text)
    p.add_argument(old, dest=dest, type=Path, default=argparse.SUPPRESS, help=argparse.SUPPRESS)


def _stability_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", type=RegistryChoice("model", _model_names), default="vgg",
                   metavar="|".join(_model_names()), help="stability classifier architecture")
    p.add_argument("--threads", type=int, default=1, metavar="N", help="torch CPU threads per model")
    p.add_argument("--reuse", action="store_true", help="evaluate finished runs of equal config")
    p.add_argument("--data-root", type=Path, default=Path("data"), metavar="DIR",
                   help="folder of the generated datasets (one per scale and seed)")
    p.add_argument("--data", type=Path, default=None, metavar="DIR", help="use this dataset folder as it is")
    p.add_argument("--per-group", type=int, default=None, metavar="N", help="override the scale's scenes/group")
    p.add_argument("--epochs", type=int, default=None, metavar="N", help="override the scale's epochs")
    p.add_argument("--jobs", dest="workers", type=int, default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)  # old spelling of --workers for models


def _model_names() -> list[str]:
    from goalrl.vision.registry import MODELS

    return list(MODELS.names())
