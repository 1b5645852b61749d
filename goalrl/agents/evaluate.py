"""Greedy evaluation of a finished run's checkpoint on fresh episodes of its own env (stacking envs).

``evaluate_checkpoint(run)`` rebuilds the env the run trained on from the config stored in its
checkpoint (``goalrl.envs.registry.make_env_from_config``: blocks, backend, pool, time limit),
with ``episodes`` envs seeded by ``seed``, and rolls the checkpoint's greedy policy (optionally
wrapped in ``goalrl.agents.loop_guard.LoopGuard``) until every env's first episode has ended
(``goalrl.envs.rollouts.first_outcomes``). ``split`` picks the train or held-out structures of
``stacking-unseen`` and ``split_by`` what that split hashes (default: the run's; a run trained
before the env's v1 has none in its config and trained on the ``"grid"`` split). This is what ``goalrl rl eval RUN`` prints and what the unseen recipes
measure; the training run's own test epochs count only the episodes that end inside a step
budget, so the two can differ (docs/agents.md).

    ev = evaluate_checkpoint("runs/x/seed0", which="final", episodes=300, split="test")
    ev.success_rate, ev.counts()      # 0.913, {'success': 274, 'wrong': 0, ...}
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

STACKING_ENVS = ("stacking", "stacking-unseen")  # the envs whose episodes end with an outcome
SPLITS = ("train", "test")  # of stacking-unseen (goalrl.envs.random_targets)
SPLIT_BY = ("shape", "grid")  # what its split hashes (random_targets.SPLIT_BY: v1, v0)
DEFAULT_SEED = 10_000  # the unseen recipes' evaluation seed, not a training seed
FINGERPRINT_EPISODES = 4  # episodes per evaluation of a --fingerprint replay (goalrl.core.fingerprint)
# The episodes run as one batch of envs (their seeds, so the numbers, depend on it): about 4 KB of
# env state each (measured on stacking, 2 blocks), so 100 000 stay under 1 GB.
MAX_EPISODES = 100_000


@dataclass
class Evaluation:
    """The first episode's outcome in each env (``goalrl.envs.rollouts.OUTCOMES``)."""

    outcomes: list[str]

    @property
    def success_rate(self) -> float:
        return self.counts()["success"] / len(self.outcomes)

    def counts(self) -> dict[str, int]:
        from goalrl.envs.rollouts import OUTCOMES

        return {o: self.outcomes.count(o) for o in OUTCOMES}


def checkpoint_config(run: str | Path, which: str = "best") -> Any:
    """The ``TrainConfig`` stored in ``run``'s ``which`` checkpoint (``load_policy`` checks both)."""
    from goalrl.agents.config import from_dict
    from goalrl.agents.policy import read_checkpoint
    from goalrl.core.checkpoints import CheckpointError

    path, payload = read_checkpoint(run, which)  # read as data: a planted pickle is refused
    try:
        return from_dict(payload["config"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(path, f"its config is not a TrainConfig: {exc}") from None


def eval_config(cfg: Any, split: str | None, split_by: str | None = None) -> Any:
    """``cfg`` with ``split`` and ``split_by`` set (None: the run's); ValueError for a non-stacking
    env or a split it does not have."""
    if cfg.env not in STACKING_ENVS:
        raise ValueError(f"evaluation needs a stacking env ({', '.join(STACKING_ENVS)}); this run "
                         f"trained on {cfg.env}")
    given = {k: v for k, v in (("split", split), ("split_by", split_by)) if v is not None}
    if not given:
        return cfg
    if cfg.env != "stacking-unseen":
        flag = "--split" if split is not None else "--split-by"
        raise ValueError(f"{flag} picks the structures of stacking-unseen; this run trained on {cfg.env}")
    if split is not None and split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose train or test")
    if split_by is not None and split_by not in SPLIT_BY:
        raise ValueError(f"unknown split_by {split_by!r}; choose one of {', '.join(SPLIT_BY)}")
    return dataclasses.replace(cfg, extra={**cfg.extra, **given})


def evaluate_checkpoint(run: str | Path, *, which: str = "best", episodes: int = 300,
                        seed: int = DEFAULT_SEED, split: str | None = None,
                        guard: bool = False, split_by: str | None = None) -> Evaluation:
    """Roll ``run``'s ``which`` checkpoint greedily over the first episode of ``episodes`` envs."""
    from goalrl.agents.loop_guard import LoopGuard
    from goalrl.agents.policy import load_policy
    from goalrl.envs.registry import make_env_from_config
    from goalrl.envs.rollouts import first_outcomes

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if episodes > MAX_EPISODES:
        raise ValueError(f"episodes must be <= {MAX_EPISODES} (one env each, rolled as one "
                         f"batch), got {episodes}")
    policy = load_policy(run, which)  # ValueError / FileNotFoundError for a bad which or run
    cfg = eval_config(checkpoint_config(run, which), split, split_by)
    env = make_env_from_config(cfg, batch_size=[episodes], seed=seed)
    try:
        return Evaluation(first_outcomes(LoopGuard(policy) if guard else policy, env))
    finally:
        env.close()
