"""Folders goalrl writes: one writer at a time (a lock), and a marker that says whose run it is.

* ``folder_lock(root)``: an exclusive ``flock`` on the folder itself, held while a command writes
  it (released when the process ends, killed or not; spawned workers do not inherit it). A
  second writer, in any process, this one too, is refused with one line, writing nothing. A folder the lock created is removed again when the command fails leaving it empty,
  so a refused run leaves no empty folder behind.
* ``MARKER_NAME`` (``goalrl-run.json``): written first into a run folder, naming the command that
  owns it (``rl train``, ``vision train``, ``quickstart``). ``--overwrite`` and ``--resume``
  (``goalrl.cli.run_folder``) touch only folders that carry the marker of their own command, and
  ``--overwrite`` removes only the files that command writes (``remove_owned``).
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from goalrl import __version__
from goalrl.core.io import atomic_write_text

MARKER_NAME = "goalrl-run.json"
MARKER_SCHEMA = "goalrl.run-folder/1"


@contextmanager
def folder_lock(root: str | Path, busy: str | None = None, *, create: bool = True) -> Iterator[None]:
    """Hold an exclusive flock on folder ``root`` (created if absent and ``create``; no lock file).

    ValueError when another process holds it: ``busy`` (default: ``ROOT is being written by
    another goalrl command (it holds the folder's lock); wait for it to finish``). A folder this
    call created and left empty by an exception is removed.
    """
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise ValueError(f"{root} exists and is not a folder")
    made = create and not root.exists()
    if made:
        root.mkdir(parents=True)
    fd = os.open(root, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(busy or (f"{root} is being written by another goalrl command (it holds "
                                      "the folder's lock); wait for it to finish")) from None
        yield
    except BaseException:
        if made and root.is_dir() and not any(root.iterdir()):
            root.rmdir()
        raise
    finally:
        os.close(fd)  # releases the lock


def write_marker(root: Path, command: str) -> None:
    """``root/goalrl-run.json`` naming ``command`` (the first file of a run folder)."""
    marker = {"schema": MARKER_SCHEMA, "command": command, "goalrl_version": __version__,
              "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    atomic_write_text(root / MARKER_NAME, json.dumps(marker, indent=2) + "\n")


def marker_command(root: Path) -> str | None:
    """The command named by ``root``'s marker; None without one; ValueError for a broken one."""
    path = root / MARKER_NAME
    if not path.is_file():
        return None
    try:
        data: Any = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError):
        data = None
    if not isinstance(data, dict) or data.get("schema") != MARKER_SCHEMA or not isinstance(
            data.get("command"), str):
        raise ValueError(f"{path} is not a goalrl run-folder marker; goalrl does not touch {root}: "
                         "delete it yourself or pass a new --out")
    return str(data["command"])


def remove_owned(root: Path, names: Sequence[str]) -> None:
    """Remove ``names`` (files or folders) from ``root``, with the marker and the temporaries of
    atomic writes of those names (``NAME.tmp``, ``.NAME.*.tmp``); nothing else."""
    owned = {*names, MARKER_NAME}
    for entry in list(root.iterdir()):
        name = entry.name
        temporary = name.endswith(".tmp") and any(
            name == f"{n}.tmp" or name.startswith(f".{n}.") for n in owned)
        if name not in owned and not temporary:
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()
