"""Provenance of a run: which code made a result, where and when (stored beside the numbers).

``provenance()`` records the goalrl version, Python, platform, CPU model, command line, time, the git
commit (and whether the tree was dirty) and ``code``: a hash of the code that ran.

The code rule: every module in ``sys.modules`` whose source file lies in this checkout's
``goalrl/`` or ``recipes/`` folder (the recipe, when run as a script or imported from a test, is
one of them), plus the files noted from cells that ran in other processes (``note_code``: the
next results file takes them and ``write_results`` clears them; a run's own record leaves them
out). Each file is hashed (sha256 of its bytes), keyed by its path relative to the checkout, and the record's
``sha256`` hashes the sorted ``path:hash`` lines. Why this rule: what is imported is what could
have run, lazily loaded registry entries included (they are in ``sys.modules`` once used), and
paths are relative, so the record is the same in any checkout. Different processes import
different sets (a pool worker lacks the recipe; the driver may lack the env a worker built), so a
record is never compared with a fresh one: ``code_changes`` rehashes the files the record names.
That is the same in a worker, in-process, or in ``python -m goalrl.results --check``.
What it cannot see: third-party packages, and a file edited between import and the write.
"""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from goalrl import __version__

ROOT = Path(__file__).resolve().parents[2]  # the checkout (or site-packages for an installed wheel)
CODE_DIRS = ("goalrl", "recipes")
_NOTED: dict[str, str | None] = {}  # files that ran in other processes (cells), path -> sha256


def provenance(cells: bool = True) -> dict[str, Any]:
    """goalrl version, Python, platform, command line, time, git state and the code record
    (with the noted cells' files unless ``cells`` is False: a run records only its own process)."""
    code = code_record(cells=cells)
    return {
        "goalrl_version": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "argv": sys.argv,
        "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "git": git_state(code["files"]),
        "code": code,
    }


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``'s first ``model name``; ``platform.processor()``
    where there is none) and the logical core count: timings mean little without it."""
    name = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            name = next((line.split(":", 1)[1].strip() for line in fh
                         if line.lower().startswith("model name")), "")
    except OSError:
        pass
    return f"{name or platform.processor() or 'unknown'} ({os.cpu_count()} logical cores)"


def loaded_code_files(root: Path = ROOT) -> list[str]:
    """Paths (relative to ``root``, sorted) of the goalrl and recipe modules this process imported."""
    found = set()
    for module in list(sys.modules.values()):
        file = getattr(module, "__file__", None)
        if not file or not file.endswith(".py"):
            continue
        path = Path(file).resolve()
        if path.is_relative_to(root) and path.relative_to(root).parts[0] in CODE_DIRS:
            found.add(path.relative_to(root).as_posix())
    return sorted(found)


def hash_files(paths: Iterable[str], root: Path = ROOT) -> dict[str, str | None]:
    """sha256 of each file under ``root`` (None for a missing one)."""
    out: dict[str, str | None] = {}
    for rel in sorted(paths):
        path = root / rel
        out[rel] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
    return out


def digest(files: Mapping[str, str | None]) -> str:
    """The record's hash: sha256 of the sorted ``path:file-hash`` lines."""
    lines = "".join(f"{p}:{files[p]}\n" for p in sorted(files))
    return hashlib.sha256(lines.encode()).hexdigest()


def code_record(root: Path = ROOT, cells: bool = True) -> dict[str, Any]:
    """``{"sha256": ..., "files": {path: sha256}}`` of the code that ran in this process and (with
    ``cells``) in the cells noted here (a noted file keeps the hash it had where it ran)."""
    files = {**hash_files(loaded_code_files(root), root), **(_NOTED if cells else {})}
    return {"sha256": digest(files), "files": dict(sorted(files.items()))}


def note_code(record: Mapping[str, Any] | None) -> None:
    """Add the files of a cell's code record (from another process) to the next results file's
    record. The first hash noted for a path wins: a file edited mid-sweep then fails the check."""
    if record:
        for path, sha in check_record(record)["files"].items():
            _NOTED.setdefault(path, sha)


def clear_noted() -> None:
    """Forget the noted cells (a results file was written with them)."""
    _NOTED.clear()


def check_record(record: Any) -> dict[str, Any]:
    """``record`` when it is a well-formed code record; ValueError saying what is wrong otherwise."""
    if not isinstance(record, dict) or not isinstance(record.get("files"), dict) or not record["files"]:
        raise ValueError("malformed code record: no 'files' mapping")
    if not isinstance(record.get("sha256"), str):
        raise ValueError("malformed code record: no 'sha256'")
    if digest(record["files"]) != record["sha256"]:
        raise ValueError("malformed code record: 'sha256' does not match its 'files'")
    return record


def code_changes(record: Any, root: Path = ROOT) -> list[str]:
    """The recorded files whose bytes under ``root`` differ now (``path (missing)`` if gone);
    [] when the code is unchanged. ValueError for a malformed record."""
    files = check_record(record)["files"]
    now = hash_files(files, root)
    return [p if now[p] is not None else f"{p} (missing)" for p in sorted(files) if now[p] != files[p]]


def same_code(record: Any, root: Path = ROOT) -> bool:
    """True when ``record`` is a well-formed code record whose files are unchanged (run reuse)."""
    try:
        return not code_changes(record, root)
    except ValueError:
        return False


def git_state(files: Iterable[str] = (), root: Path = ROOT) -> dict[str, Any]:
    """``commit`` (HEAD), ``dirty`` (tracked changes anywhere) and ``dirty_code`` (those of
    ``files`` modified or untracked); None values outside a git checkout."""
    top_head = (_git(root, "rev-parse", "--show-toplevel", "HEAD") or "").split()
    if len(top_head) != 2 or Path(top_head[0]).resolve() != root.resolve():
        return {"commit": None, "dirty": None, "dirty_code": None}  # e.g. an installed wheel
    tracked = _git(root, "status", "--porcelain", "--untracked-files=no") or ""
    listed = sorted(files)
    code = _git(root, "status", "--porcelain", "--untracked-files=all", "--", *listed) if listed else ""
    return {"commit": top_head[1], "dirty": bool(tracked.strip()),
            "dirty_code": sorted(line[3:] for line in (code or "").splitlines() if line.strip())}


def _git(root: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                              timeout=30, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout if done.returncode == 0 else None
