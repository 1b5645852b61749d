"""Replaying a results file's fingerprint: its recipe, rerun with ``--fingerprint`` in a fresh
temporary folder under this checkout's code (``goalrl.core.fingerprint`` says what it proves).

A results file's ``fingerprint`` entry holds what the replay needs and what it must give:

    {"recipe": "recipes/<name>.py", "args": [...], "sha256": ..., "outputs": {pointer: leaf},
     "replay_wall_s": ..., "baseline": {...}, "verified": <code record> | None}

``record_fingerprint`` takes the baseline (once, on the code that made the file: ``baseline``
lists the recorded files that differed from the run's code when it was taken, for audit);
``replay`` runs it again. The replay runs ``python <checkout>/<recipe> <args> --fingerprint
--runs T/runs --results T/results --workers 1 --no-progress`` with the current directory a fresh
temporary folder ``T`` (so every relative default, the dataset root included, lands there) and
``PYTHONPATH`` the checkout, under a wall-clock budget.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from goalrl.core.fingerprint import BUDGET_S, FLAG, digest, outputs, replay_args
from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import code_changes, git_state, hash_files
from goalrl.core.provenance import digest as code_digest

# a column dataset's towers (results/column) come from the "column" generator; a replay has no
# dataset, so it generates its tiny one with the generator the recorded dataset folder names
_GENERATOR_IN_DATA = {"-column-": "column"}


@dataclass(frozen=True)
class ChangedDefault:
    """A recipe default that changed after results files were recorded: a file whose fingerprint
    baseline was taken before ``since`` (UTC, ISO) and whose replay arguments do not name ``flag``
    is replayed with ``flag value``, the setting its run had (its recorded command stays as run)."""

    flag: str
    value: str
    recipe_prefix: str
    since: str


CHANGED_DEFAULTS = (
    # the stability recipes' camera: "fixed" until the group camera (goalrl.towers.framing)
    ChangedDefault("--camera", "fixed", "recipes/stability_", "2026-12-22T02:00:00Z"),
    # the unseen recipes' train / held-out split: by the absolute grid (stacking-unseen v0) until
    # the shape split (v1, goalrl.envs.random_targets.split_of_shape); the prefix names the three
    ChangedDefault("--split-by", "grid", "recipes/target_stacking_unseen", "2026-12-22T02:00:00Z"),
    # the RL tables' policy SR columns (goalrl.experiments.runs.policy_sr, issue 35): none before
    *(ChangedDefault("--policy-episodes", "0", f"recipes/{name}.py", "2026-12-22T02:00:00Z")
      for name in ("target_stacking", "target_stacking_width", "gridworld_navigation",
                   "baxter_target_stacking")),
    # the engines that judge the Baxter recipe's env episodes: grid, pymunk, pybullet until mujoco
    ChangedDefault("--backends", "grid,pymunk,pybullet", "recipes/baxter_target_stacking.py",
                   "2026-12-22T06:00:00Z"),
)


def entry_args(entry: dict[str, Any]) -> list[str]:
    """A fingerprint entry's replay arguments, with the ``CHANGED_DEFAULTS`` its baseline predates."""
    args = list(entry["args"])
    taken = str((entry.get("baseline") or {}).get("time_utc") or "")
    for change in CHANGED_DEFAULTS:
        named = any(a.split("=", 1)[0] == change.flag for a in args)
        if entry["recipe"].startswith(change.recipe_prefix) and taken < change.since and not named:
            args += [change.flag, change.value]
    return args


class ReplayError(RuntimeError):
    """A replay that did not give outputs: it failed, or ran past its budget (message says)."""


@dataclass(frozen=True)
class Replayed:
    """What one replay gave: its outputs, their digest, its wall time and the code it ran."""

    outputs: dict[str, Any]
    sha256: str
    wall_s: float
    code_files: dict[str, str | None]


def replay(recipe: str, args: list[str], name: str, root: Path, budget_s: float = BUDGET_S) -> Replayed:
    """Run ``recipe`` (a path relative to ``root``) with ``args`` and ``--fingerprint``; the outputs
    of the results file ``name`` it writes. ReplayError past ``budget_s`` or on failure."""
    root = Path(root).resolve()  # the replay runs in a temporary folder
    with tempfile.TemporaryDirectory(prefix="goalrl-replay-") as tmp:
        folder = Path(tmp)
        cmd = [sys.executable, str(root / recipe), *args, FLAG, "--runs", str(folder / "runs"),
               "--results", str(folder / "results"), "--workers", "1", "--no-progress"]
        env = {**os.environ, "PYTHONPATH": str(root), "PYTHONHASHSEED": "0"}
        start = time.perf_counter()
        try:
            done = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True,
                                  timeout=budget_s, check=False)
        except subprocess.TimeoutExpired as exc:
            raise ReplayError(f"the fingerprint replay ran past its {budget_s:g} s budget "
                              f"({recipe} {' '.join(args)})") from exc
        wall = time.perf_counter() - start
        if done.returncode != 0:
            tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise ReplayError(f"the fingerprint replay failed (exit {done.returncode}): {tail}")
        path = folder / "results" / f"{name}.json"
        if not path.is_file():
            raise ReplayError(f"the fingerprint replay wrote no {name}.json")
        data = json.loads(path.read_text())
    found = outputs(data)
    files = ((data.get("provenance") or {}).get("code") or {}).get("files") or {}
    return Replayed(found, digest(found), wall, dict(files))


def baseline_args(argv: list[str]) -> list[str]:
    """A recorded command's replay arguments: ``replay_args``, plus ``--generator`` where the
    recorded dataset folder names a generator other than the default."""
    args = replay_args(argv)
    data = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in ("--data", "--natural-data")]
    for marker, generator in _GENERATOR_IN_DATA.items():
        if any(marker in d for d in data) and "--generator" not in args:
            args += ["--generator", generator]
    return args


def record_fingerprint(path: Path, root: Path, budget_s: float = BUDGET_S) -> dict[str, Any]:
    """Replay the results file ``path`` and store the outcome as its ``fingerprint`` baseline
    (refused when it has one); the entry written."""
    data = json.loads(path.read_text())
    if data.get("fingerprint"):
        raise ValueError(f"{path} has a fingerprint already")
    prov = data.get("provenance") or {}
    argv = list(prov.get("argv") or [])
    if not argv or not argv[0].startswith("recipes/"):
        raise ValueError(f"{path}: its recorded command is not a recipe ({' '.join(argv)})")
    args = baseline_args(argv)
    got = replay(argv[0], args, data["name"], root, budget_s)
    entry = {
        "recipe": argv[0], "args": args, "sha256": got.sha256, "outputs": got.outputs,
        "replay_wall_s": round(got.wall_s, 2),
        "baseline": {"time_utc": _now(), "commit": git_state(root=root).get("commit"),
                     "changed_since_run": code_changes(prov["code"], root)},
        "verified": None,
    }
    _store(path, data, entry)
    return entry


def verified_record(data: dict[str, Any], got: Replayed, root: Path) -> dict[str, Any]:
    """Today's code record over the files the run and the replay imported (hashed now)."""
    files = set((data.get("provenance") or {}).get("code", {}).get("files") or {}) | set(got.code_files)
    record = code_record_of(hash_files(files, root))
    return {**record, "time_utc": _now(), "commit": git_state(root=root).get("commit")}


def code_record_of(files: dict[str, str | None]) -> dict[str, Any]:
    """A code record (``{"sha256", "files"}``) of already hashed files."""
    return {"sha256": code_digest(files), "files": dict(sorted(files.items()))}


def store_verified(path: Path, data: dict[str, Any], record: dict[str, Any]) -> None:
    """Record ``record`` as the code a replay verified for the results file ``path``."""
    _store(path, data, {**data["fingerprint"], "verified": record})


def _store(path: Path, data: dict[str, Any], entry: dict[str, Any]) -> None:
    data = {**data, "fingerprint": entry}
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, default=float))


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


__all__ = ["ReplayError", "Replayed", "baseline_args", "code_record_of", "record_fingerprint",
           "replay", "store_verified", "verified_record"]
