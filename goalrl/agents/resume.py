"""The resume state of ``rl train``: what a killed run needs to go on as if it had never stopped.

At the end of every collector batch that finished a test epoch, ``goalrl.agents.trainer`` writes
``RUN/resume.pt`` (atomically: a temporary name, then a rename) holding

* the Q network, its target copy and the optimizer (the loss module's and Adam's state dicts),
  the target updater's step counter and the learner's, the epsilon-greedy module;
* the replay buffer (TorchRL's own state dict: storage, writer cursor and write count);
* the training and test envs (every tensor attribute and ``torch.Generator`` of the env: the
  goalrl envs keep their whole state that way) and the collector's (its current TensorDict, the
  trajectory counter, its frame and iteration counters, and with HER the trajectories it is
  still assembling);
* the global RNGs (torch, CUDA when used, numpy, python ``random``);
* the env steps so far, the test epochs' history, the best epoch's weights, the run's wall and
  CPU time so far, the resolved config and the code record (``goalrl.core.provenance``).

Tensors and plain values only, so it is read back with ``weights_only=True``
(``goalrl.core.checkpoints``) and one ``torch.save`` keeps the tensors the env and the collector
share as shared. Capturing the state draws no random number and changes no state, so a run that
is never interrupted computes exactly what it did before this file existed; a resumed run
restores the state after building everything afresh (which draws numbers of its own) and then
continues with the same draws in the same order: its results equal the uninterrupted run's, bit
for bit on the CPU. ``results.json`` is written and ``resume.pt`` deleted at the end.
"""

from __future__ import annotations

import random
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from goalrl.agents.config import TrainConfig, config_difference
from goalrl.core.checkpoints import CheckpointError, load_checkpoint, plain, require

RESUME_NAME = "resume.pt"
SCHEMA = "goalrl.rl.resume/1"
KEYS = ("schema", "config", "code", "frames", "history", "learner", "egreedy", "buffer", "envs",
        "collector", "rng", "best", "clock")


class Clock:
    """Wall and CPU seconds of a run, counting those of the processes before a resume."""

    def __init__(self, wall: float = 0.0, cpu: float = 0.0) -> None:
        self.prior_wall, self.prior_cpu = wall, cpu
        self.wall_start, self.cpu_start = time.perf_counter(), time.process_time()

    def wall(self) -> float:
        return self.prior_wall + time.perf_counter() - self.wall_start

    def cpu(self) -> float:
        return self.prior_cpu + time.process_time() - self.cpu_start


# ------------------------------------------------------------------ envs and TensorDicts
def env_state(env: Any) -> dict[str, Any]:
    """Every tensor, tuple of tensors and ``torch.Generator`` (its state) among ``env``'s
    attributes. The same tensors, not copies: the payload is saved at once."""
    tensors: dict[str, Any] = {}
    generators: dict[str, torch.Tensor] = {}
    for name, value in vars(env).items():
        if isinstance(value, torch.Generator):
            generators[name] = value.get_state()
        elif isinstance(value, torch.Tensor) or _tensor_tuple(value):
            tensors[name] = value
    return {"tensors": tensors, "generators": generators}


def load_env_state(env: Any, state: dict[str, Any]) -> None:
    """Put ``env_state``'s values back into ``env`` (built afresh from the same config)."""
    for name, value in state["tensors"].items():
        setattr(env, name, value)
    for name, value in state["generators"].items():
        getattr(env, name).set_state(value)


def _tensor_tuple(value: Any) -> bool:
    return isinstance(value, tuple) and bool(value) and all(isinstance(v, torch.Tensor) for v in value)


def td_state(td: TensorDictBase) -> dict[str, Any]:
    """A TensorDict as nested dicts of its tensors, its batch size and device."""
    return {"data": td.to_dict(), "batch_size": list(td.batch_size),
            "device": None if td.device is None else str(td.device)}


def td_from_state(state: dict[str, Any], device: torch.device | None = None) -> TensorDict:
    """Inverse of ``td_state``; the tensors go to ``device`` where the TensorDict had one."""
    td = TensorDict(state["data"], batch_size=state["batch_size"])
    return td.to(device) if state["device"] is not None and device is not None else td


# ------------------------------------------------------------------ RNGs
def rng_state() -> dict[str, Any]:
    """The global RNGs' states (torch, CUDA when initialized, numpy, python)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()  # type: ignore[misc]
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else None,
        "numpy": {"kind": str(kind), "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)),
                  "pos": int(pos), "has_gauss": int(has_gauss), "gauss": float(gauss)},
        "python": random.getstate(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    if state["cuda"] is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["gauss"]))
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


# ------------------------------------------------------------------ the collector
def collector_state(collector: Any) -> dict[str, Any]:
    """The collector's current TensorDict, counters and (trajectory writes) unfinished episodes."""
    assembly = getattr(collector, "_traj_assembly", None)
    partial = [] if assembly is None else [
        [int(tid), [td_state(chunk) for chunk in chunks]] for tid, chunks in assembly[0].items()]
    return {"carrier": td_state(collector._carrier), "frames": int(collector._frames),
            "iter": int(collector._iter), "traj_pool": collector._traj_pool.state_dict(),
            "partial": partial}


def load_collector_state(collector: Any, state: dict[str, Any], device: torch.device) -> None:
    """Put ``collector_state``'s values back into a collector that has not started iterating."""
    collector._carrier = td_from_state(state["carrier"], device)
    collector._frames, collector._iter = state["frames"], state["iter"]
    collector._traj_pool.load_state_dict(state["traj_pool"])
    partial = [(tid, [td_from_state(c, device) for c in chunks]) for tid, chunks in state["partial"]]
    if not partial:
        return

    def restore_partial() -> None:  # the iterator makes its assembly dict on its first batch
        collector._traj_assembly[0].update(partial)
        collector.pre_collect_hook = None

    collector.pre_collect_hook = restore_partial


# ------------------------------------------------------------------ the file
def resume_path(out: str | Path) -> Path:
    return Path(out) / RESUME_NAME


def capture(
    *, cfg: TrainConfig, code: dict[str, Any], frames: int, history: list[dict[str, Any]],
    learner: Any, egreedy: torch.nn.Module, buffer: Any, envs: Iterable[Any], collector: Any,
    best: dict[str, Any] | None, clock: Clock,
) -> dict[str, Any]:
    """The resume payload (see the module doc). Draws no random number and changes nothing."""
    return {
        "schema": SCHEMA,
        "config": plain(cfg.to_dict(), "config"),
        "code": plain(code, "code"),
        "frames": int(frames),
        "history": plain(history, "history"),
        "learner": {"loss": learner.loss.state_dict(), "optim": learner.optim.state_dict(),
                    "steps": int(learner.steps),
                    "updater_counter": getattr(learner.updater, "counter", None)},
        "egreedy": egreedy.state_dict(),
        "buffer": buffer.state_dict(),
        "envs": [env_state(env) for env in envs],
        "collector": collector_state(collector),
        "rng": rng_state(),
        "best": best,
        "clock": {"wall": clock.wall(), "cpu": clock.cpu()},
    }


def read_resume_state(out: str | Path, cfg: TrainConfig) -> dict[str, Any] | None:
    """The resume state in ``out`` of a run of ``cfg`` (resolved), or None when there is none.

    CheckpointError for a file that is not one (nothing in it runs); ValueError when it was
    written for another config or by code that has changed since.
    """
    from goalrl.core.provenance import same_code

    path = resume_path(out)
    if not path.is_file():
        return None
    state = load_checkpoint(path, KEYS)
    if state["schema"] != SCHEMA:
        raise CheckpointError(path, f"schema {state['schema']!r}, expected {SCHEMA!r}")
    require(path, state["config"], "config", dict)
    require(path, state["frames"], "frames", int)
    require(path, state["history"], "history", list)
    diff = config_difference(state["config"], cfg.to_dict())
    if diff is not None:
        raise ValueError(f"--resume: {out} holds an unfinished run of another config ({diff}); "
                         "pass --overwrite to train it afresh")
    if not same_code(state["code"]):
        raise ValueError(f"--resume: the code changed since {out} was last saved, so the "
                         "resumed run would not match an uninterrupted one; pass --overwrite "
                         "to train it afresh")
    return state
