"""Hindsight relabelling through TorchRL's ``HERReplayBuffer`` ('future' strategy).

TorchRL 0.15's ``HERReplayBuffer`` relabels a fraction of each sampled batch at sample time: the
desired goal becomes a goal achieved later in the same episode and the reward is recomputed by a
``reward_fn``. Two choices make it fit the goalrl envs:

* the goal is taken from ``("next", "achieved_goal")`` of the future transition (TorchRL's default
  key ``achieved_goal`` is the state *before* that transition, so the last transition's outcome
  could never become a goal);
* episodes must be contiguous in the 1D storage, so the collector writes complete trajectories
  (``replay_write_mode="trajectory"``); with a batched env, plain rollout writes interleave envs.

``reward_fn`` recomputes the reward with the env's own ``compute_reward`` and, because reaching the
goal ends an episode, also sets ``terminated`` (and ``done``) where the relabelled goal is reached, so
the relabelled transition is not bootstrapped past its goal. The per-event inputs the env records
in every transition go with it: ``("next", "outcome")`` (the state before the env spawns the next
block: shaping never scores a spawn) and the failure flags ``("next", "collision")`` /
``("next", "collapse")``: a failed step reaches no goal and scores 0 for every goal, as in the env.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import HERReplayBuffer, LazyTensorStorage

from goalrl.agents.config import TrainConfig

NEXT_ACHIEVED = ("next", "achieved_goal")
NEXT_OUTCOME = ("next", "outcome")
FAILURE_KEYS = (("next", "collision"), ("next", "collapse"))


def failed_steps(td: TensorDictBase) -> torch.Tensor | None:
    """bool [B, 1]: transitions that failed (collision or collapse); None when the env has no flags."""
    keys = td.keys(True)
    flags = [td.get(k) for k in FAILURE_KEYS if k in keys]
    if not flags:
        return None
    failed = flags[0].bool()
    for flag in flags[1:]:
        failed = failed | flag.bool()
    return failed


def make_her_reward_fn(reward: str) -> Callable[[TensorDictBase], torch.Tensor]:
    """A ``reward_fn`` for ``HERReplayBuffer`` over the env reward ``reward`` (sparse/overlap/distance)."""
    from goalrl.envs.rewards import compute_reward

    def reward_fn(td: TensorDictBase) -> torch.Tensor:
        desired = td.get("desired_goal")
        achieved, next_achieved = td.get("achieved_goal"), td.get(NEXT_ACHIEVED)
        outcome = td.get(NEXT_OUTCOME) if NEXT_OUTCOME in td.keys(True) else None
        failed = failed_steps(td)
        r = compute_reward(reward, achieved, next_achieved, desired, outcome=outcome, failed=failed)
        reached = (next_achieved == desired).flatten(-2).all(-1, keepdim=True)
        if failed is not None:
            reached = reached & ~failed
        for key in (("next", "terminated"), ("next", "done")):
            td.set_(key, td.get(key) | reached)
        if ("next", "is_success") in td.keys(True):
            td.set_(("next", "is_success"), reached)
        return torch.as_tensor(r, dtype=torch.float32).reshape(reached.shape)

    return reward_fn


class GoalHERReplayBuffer(HERReplayBuffer):
    """``HERReplayBuffer`` with a scalar episode-cache key.

    torchrl 0.15 keys its episode-boundary cache on the storage's ``_last_cursor``; after trajectory
    writes into a full storage that cursor is a tensor whose length changes between writes, and
    comparing two such keys raises ("The size of tensor a (125) must match the size of tensor b").
    The write count identifies the storage's content just as well and is an int.
    """

    def _storage_cache_key(self, storage: Any) -> tuple:
        return (len(storage), int(self.write_count), bool(getattr(storage, "_is_full", False)))


def make_her_buffer(cfg: TrainConfig, storage: LazyTensorStorage) -> HERReplayBuffer:
    """``HERReplayBuffer`` with the 'future' strategy over ``storage``, goals from next/achieved_goal."""
    return GoalHERReplayBuffer(
        make_her_reward_fn(cfg.reward),
        her_ratio=cfg.her_ratio,
        strategy="future",
        achieved_goal_key=NEXT_ACHIEVED,
        storage=storage,
    )
