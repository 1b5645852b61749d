"""Greedy test epochs and the paper's metrics over the episodes they finish.

SR (success rate): finished episodes that reach the goal / finished episodes, as the paper counts
it. For navigation an episode counts only when it reaches the goal by a shortest path (steps taken
== Manhattan distance); for stacking when the built structure equals the target (``is_success``).
OR (overlap ratio, stacking): mean ``overlap_ratio`` of the end scene over the finished episodes.

A test epoch is a budget of T env steps, so it always ends, also when an episode never does
(navigation has no time limit by default): episodes still running at the end are not counted in
SR or OR; ``unfinished`` says how many there were (at most one per test env).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type
from torchrl.modules import QValueActor


@dataclass
class TestMetrics:
    """Metrics of one test epoch."""

    success_rate: float
    overlap_ratio: float | None
    episodes: int
    """finished episodes (the denominator of SR)"""
    successes: int
    unfinished: int = 0
    """episodes still running when the test epoch's step budget ran out (not counted)"""


def run_test_epoch(
    env: EnvBase, actor: QValueActor, test_steps: int
) -> tuple[TestMetrics, TensorDictBase]:
    """Reset ``env`` and run ``actor`` greedily for ``test_steps`` env steps in total.

    Returns the metrics and the rollout TensorDict ``[N, test_steps // N]`` (with ``action_value``).
    """
    n_envs = int(env.batch_size[0])
    horizon = max(1, test_steps // n_envs)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(horizon, on_env_device(actor, env), break_when_any_done=False,
                              auto_reset=True)
    return episode_metrics(rollout), rollout


def on_env_device(actor: QValueActor, env: EnvBase) -> Callable[[TensorDictBase], TensorDictBase]:
    """``actor`` itself when it sits on the env's device; else a policy that moves each
    TensorDict to the actor's device and the result back."""
    device = next(actor.parameters()).device
    if env.device is None or device == env.device:
        return actor
    return lambda td: actor(td.to(device)).to(env.device)


def episode_metrics(rollout: TensorDictBase) -> TestMetrics:
    """SR / OR over the episodes that end (``next/done``) inside ``rollout`` ``[N, T]``."""
    nxt = rollout.get("next")
    done = nxt.get("done").squeeze(-1)
    success = nxt.get("is_success").squeeze(-1) & done
    if "shortest_path" in nxt:
        success &= nxt.get("episode_steps").squeeze(-1) == nxt.get("shortest_path").squeeze(-1)
    episodes = int(done.sum())
    successes = int(success.sum())
    unfinished = int((~done[..., -1]).sum()) if done.shape[-1] else 0
    overlap = None
    if "overlap_ratio" in nxt:
        ratios = nxt.get("overlap_ratio").squeeze(-1)[done]
        overlap = float(ratios.float().mean()) if episodes else 0.0
    rate = successes / episodes if episodes else 0.0
    return TestMetrics(rate, overlap, episodes, successes, unfinished)


def best_epoch(history: list[dict[str, float]]) -> int:
    """Index of the best test epoch: highest SR, ties broken by OR, then the earliest."""
    if not history:
        raise ValueError("no test epochs in the history")

    def key(i: int) -> tuple[float, float, int]:
        row = history[i]
        return (row["success_rate"], row.get("overlap_ratio") or 0.0, -i)

    return max(range(len(history)), key=key)
