"""The run folder rule of ``rl train`` and ``vision train``: a non-empty ``--out`` needs a flag.

* no flag: ``--out`` must be new or empty, so no stale file of an earlier run survives beside the
  new one;
* ``--overwrite``: ``--out`` is deleted first (only when it holds a run of this command: one of
  its ``markers``; never an unrelated folder), then trained afresh;
* ``--resume``: a finished run of the same config in ``--out`` is reused (its results printed,
  nothing trained; RL runs must also have recorded unchanged code, as recipe reuse requires); an
  unfinished one (no results yet) goes on from its last finished test epoch (``rl train``: its
  ``resume.pt``, ``goalrl.agents.resume``) or is trained again from the start in place
  (``vision train``); a run of another config is refused (use ``--overwrite``).

The handlers check this after the config validated and before any work. Library callers
(``goalrl.agents.trainer.train``, ``goalrl.vision.train.fit``, the recipes) keep their own reuse.
"""

from __future__ import annotations

import argparse
import shutil
from collections.abc import Sequence
from pathlib import Path

NEW, RESUME = "new", "resume"


RESUME_HELP = ("--out holds a run: reuse it when finished with this same config, train it again "
               "when unfinished")


def add_run_folder_flags(parser: argparse.ArgumentParser, resume_help: str = RESUME_HELP) -> None:
    """``--resume`` and ``--overwrite`` (one at most)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--resume", action="store_true", help=resume_help)
    group.add_argument("--overwrite", action="store_true",
                       help="--out holds a run: delete it first, then train")


def prepare_run_folder(out: str | Path, args: argparse.Namespace, markers: Sequence[str]) -> str:
    """``NEW`` (train into an absent or empty folder) or ``RESUME`` (the caller checks the run).

    ValueError naming ``--out`` for a file, or for a non-empty folder without ``--resume`` /
    ``--overwrite``; ``--overwrite`` of a folder holding none of ``markers`` is refused.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    if not out.is_dir() or not any(out.iterdir()):
        return NEW
    if args.resume:
        return RESUME
    if not args.overwrite:
        raise ValueError(f"--out {out} is not empty; pass --resume to reuse the run in it or "
                         "--overwrite to delete it first")
    if not any((out / name).exists() for name in markers):
        raise ValueError(f"--overwrite: {out} holds no run of this command (none of "
                         f"{', '.join(markers)}); not deleting it")
    shutil.rmtree(out)
    return NEW


def finished_elsewise(out: str | Path) -> ValueError:
    """The error of ``--resume`` on a finished run of another config."""
    return ValueError(f"--resume: {out} holds a finished run of another config (or of changed "
                      "code); pass --overwrite to replace it")
