"""The run folder rule of ``rl train``, ``vision train`` and ``quickstart``: a folder is touched
only when it is new, empty, or marked as a run of the same command.

A run folder carries ``goalrl-run.json`` (``goalrl.core.folders``), written first, naming the
command; the command holds the folder's lock while it runs, so a second run into the same
``--out`` is refused with one line. With a non-empty ``--out``:

* no flag: refused, so no stale file of an earlier run survives beside the new one;
* ``--overwrite``: only a folder marked by this command; the files this command writes are
  removed (``OwnedFiles``; unrelated files beside them stay), then it trains afresh;
* ``--resume``: only a folder marked by this command. A finished run of the same config is
  reused (its results printed, nothing trained; RL runs must also have recorded unchanged code,
  as recipe reuse requires); an unfinished one goes on from its last finished test epoch
  (``rl train``: its ``resume.pt``, ``goalrl.agents.resume``) or is trained again from the start
  in place (``vision train``); a run of another config is refused (use ``--overwrite``).

A folder without the marker (another program's, or a run written before goalrl marked its run
folders) is never written, deleted or resumed: the refusal says to delete it or pass a new
``--out``. A refused or failed run leaves no empty folder and no lone marker behind.

The handlers claim the folder after the config validated and before any work. Library callers
(``goalrl.agents.trainer.train``, ``goalrl.vision.train.fit``, the recipes) keep their own reuse.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from goalrl.core.folders import MARKER_NAME, folder_lock, marker_command, remove_owned, write_marker

NEW, RESUME = "new", "resume"


RESUME_HELP = ("--out holds a run: reuse it when finished with this same config, train it again "
               "when unfinished")


def add_run_folder_flags(parser: argparse.ArgumentParser, resume_help: str = RESUME_HELP) -> None:
    """``--resume`` and ``--overwrite`` (one at most)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--resume", action="store_true", help=resume_help)
    group.add_argument("--overwrite", action="store_true",
                       help="--out holds a run of this command (goalrl-run.json): delete the files "
                            "it wrote first, then train")


@contextmanager
def run_folder(
    out: str | Path, args: argparse.Namespace | None, command: str, owned: Sequence[str],
) -> Iterator[str]:
    """Hold ``out``'s lock and claim it for ``command``; yields ``NEW`` (train afresh: the marker
    is written) or ``RESUME`` (the caller checks the run in it).

    ``args``: the ``--resume`` / ``--overwrite`` flags (None: a command without them, which may
    go on in a folder of its own); ``owned``: the names ``command`` writes in ``out`` (files or
    folders), which ``--overwrite`` removes, and whose presence without a marker says the folder
    holds a run written before the marker. ValueError (one line) for every refusal.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    busy = (f"--out {out} is being written by another goalrl command (it holds the folder's lock); "
            "wait for it to finish or pass another --out")
    with folder_lock(out, busy):
        empty_before = not any(out.iterdir())
        how = NEW if empty_before else _claim(out, args, command, owned)
        if how == NEW:
            write_marker(out, command)
        try:
            yield how
        except BaseException:
            if empty_before and [p.name for p in out.iterdir()] == [MARKER_NAME]:
                (out / MARKER_NAME).unlink()  # nothing else was written: leave it as it was
            raise


def _claim(out: Path, args: argparse.Namespace | None, command: str, owned: Sequence[str]) -> str:
    """``NEW`` or ``RESUME`` for a non-empty ``out``; ValueError unless marked by ``command``."""
    resume, overwrite = (bool(args.resume), bool(args.overwrite)) if args is not None else (True, False)
    flag = "--overwrite: " if overwrite else "--resume: " if args is not None and resume else ""
    found = marker_command(out)
    if found is None:
        if any((out / name).exists() for name in owned):
            raise ValueError(f"{flag}--out {out} holds a run written before goalrl marked its run "
                             f"folders (no {MARKER_NAME}), so goalrl leaves it alone; delete it "
                             "yourself or pass a new --out")
        raise ValueError(f"{flag}--out {out} is not empty and holds no run of `goalrl {command}` "
                         f"(no {MARKER_NAME}); not touching it: pass a new --out")
    if found != command:
        raise ValueError(f"{flag}--out {out} holds a run of `goalrl {found}`, not of "
                         f"`goalrl {command}`; pass a new --out")
    if resume:
        return RESUME
    if not overwrite:
        raise ValueError(f"--out {out} is not empty; pass --resume to reuse the run in it or "
                         "--overwrite to delete it first")
    remove_owned(out, owned)
    return NEW


def finished_elsewise(out: str | Path) -> ValueError:
    """The error of ``--resume`` on a finished run of another config."""
    return ValueError(f"--resume: {out} holds a finished run of another config (or of changed "
                      "code); pass --overwrite to replace it")
