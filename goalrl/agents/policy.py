"""Checkpoints of trained Q networks and ``load_policy`` for code that runs a trained agent.

A run folder holds ``policy_best.pt`` (the best test epoch, as the paper reports) and
``policy_final.pt`` (the last epoch); ``rl train --keep-every K`` also keeps every K-th epoch's
weights as ``checkpoints/policy_epochNNN.pt`` (``which="epochN"``), for a pick on validation
episodes (``goalrl.agents.evaluate.pick_checkpoint``). Each is a dict: ``config`` (TrainConfig as a dict),
``grid_shape``, ``n_actions``, ``state_dict`` (of the ``QValueActor``) and ``epoch``: tensors and
plain values only, read back with ``weights_only=True`` (``goalrl.core.checkpoints``), so a planted
pickle is refused (``CheckpointError``, one line naming the file) and nothing in it runs.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
from pathlib import Path
from typing import Any

import torch
from torchrl.modules import QValueActor

from goalrl.agents.networks import make_qvalue_actor
from goalrl.agents.registry import AGENTS
from goalrl.core.checkpoints import CheckpointError, load_checkpoint, plain, require
from goalrl.core.io import naming

CHECKPOINTS = {"best": "policy_best.pt", "final": "policy_final.pt"}
KEPT = "checkpoints"  # the run folder's folder of --keep-every's checkpoints
_EPOCH = re.compile(r"epoch(\d+)")


def checkpoint_path(run_dir: str | Path, which: str) -> Path:
    """The file of ``run_dir``'s ``which`` checkpoint: ``best``, ``final`` or ``epochN`` (epoch N,
    0-based, kept by ``--keep-every``); ValueError for another name."""
    if which in CHECKPOINTS:
        return Path(run_dir) / CHECKPOINTS[which]
    match = _EPOCH.fullmatch(which)
    if match is None:
        raise ValueError(f"unknown checkpoint {which!r}; choose best, final or epochN (kept by "
                         f"--keep-every)")
    return Path(run_dir) / KEPT / f"policy_epoch{int(match[1]):03d}.pt"


def kept_checkpoints(run_dir: str | Path) -> list[str]:
    """The ``epochN`` names of the checkpoints ``--keep-every`` kept in ``run_dir``, by epoch."""
    epochs = [int(m[1]) for f in (Path(run_dir) / KEPT).glob("policy_epoch*.pt")
              if (m := re.fullmatch(r"policy_epoch(\d+)\.pt", f.name))]
    return [f"epoch{e}" for e in sorted(epochs)]


def save_checkpoint(
    path: Path, actor: QValueActor, *, config: dict[str, Any], grid_shape: tuple[int, int],
    n_actions: int, epoch: int, state_dict: dict[str, torch.Tensor] | None = None,
) -> None:
    """Write a checkpoint atomically (temporary name, then rename); ``state_dict``: weights to
    write instead of the actor's own (of the same network)."""
    payload = {
        "config": plain(config, "config"),
        "grid_shape": list(grid_shape),
        "n_actions": n_actions,
        "state_dict": actor.state_dict() if state_dict is None else state_dict,
        "epoch": epoch,
    }
    write_payload(path, payload)


def write_payload(path: Path, payload: dict[str, Any]) -> None:
    """``torch.save`` of ``payload`` (tensors and plain values) to ``path`` atomically: a
    temporary name, then a rename; an OSError naming ``path`` when the write fails."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        torch.save(payload, tmp)  # a path, not a buffer: the archive inside is named after it
        os.replace(tmp, path)
    except (OSError, RuntimeError) as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            if naming(exc, path, str(tmp)) is exc:
                raise
            raise naming(exc, path, str(tmp)) from exc
        raise _write_failure(path, exc) from exc


def _write_failure(path: Path, exc: RuntimeError) -> OSError:
    """torch.save reports a failed write as a RuntimeError; an OSError naming ``path`` instead
    (ENOSPC when the disk is full)."""
    try:
        full = os.statvfs(path.parent).f_bavail == 0
    except OSError:
        full = False
    if full:
        return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    return OSError(errno.EIO, f"writing the checkpoint failed ({str(exc).splitlines()[0]})", str(path))


def load_policy(run_dir: str | Path, which: str = "best") -> QValueActor:
    """The greedy ``QValueActor`` of a run: ``policy(td)`` writes ``action`` (int64 ``[*B]``).

    ``td`` needs ``observation`` (and ``desired_goal`` for GDQN) as grids ``[*B, H, W]``; the actor
    also writes ``action_value`` ``[*B, A]`` and ``chosen_action_value`` ``[*B, 1]``.
    ``which``: ``"best"`` (best test epoch), ``"final"`` or a kept ``"epochN"``.
    """
    path, payload = read_checkpoint(run_dir, which)
    cfg = payload["config"]
    try:
        actor = make_qvalue_actor(
            tuple(payload["grid_shape"]),
            int(payload["n_actions"]),
            use_goal=AGENTS.get(cfg["agent"]).use_goal,
            arch=cfg["arch"],
            hidden=int(cfg["hidden"]),
        )
        actor.load_state_dict(payload["state_dict"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(path, f"its config or state_dict does not make a Q network: "
                                    f"{type(exc).__name__}") from None
    return actor.eval()


def read_checkpoint(run_dir: str | Path, which: str = "best") -> tuple[Path, dict[str, Any]]:
    """(path, payload) of a run's ``which`` checkpoint, its keys and their types checked.

    ValueError for an unknown ``which``, FileNotFoundError for a missing file, CheckpointError
    for a file that is not a checkpoint of ``rl train`` (nothing in it runs).
    """
    path = checkpoint_path(run_dir, which)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    payload = load_checkpoint(path, ("config", "grid_shape", "n_actions", "state_dict"))
    require(path, payload["config"], "config", dict)
    require(path, payload["grid_shape"], "grid_shape", (list, tuple))
    require(path, payload["n_actions"], "n_actions", int)
    require(path, payload["state_dict"], "state_dict", dict)
    return path, payload
