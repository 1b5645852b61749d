"""Greedy evaluation of a finished run's checkpoint on fresh episodes of its own env (stacking and
navigation).

``evaluate_checkpoint(run)`` rebuilds the env the run trained on from the config stored in its
checkpoint (``goalrl.envs.registry.make_env_from_config``: blocks, backend, pool, time limit),
with ``episodes`` envs seeded by ``seed``, and rolls the checkpoint's greedy policy (optionally
wrapped in ``goalrl.agents.loop_guard.LoopGuard``) until every env's first episode has ended
(``goalrl.envs.rollouts.first_outcomes``); an episode that reaches the time limit is a failure.
``split`` picks the train or held-out structures of ``stacking-unseen`` and ``split_by`` what that
split hashes (default: the run's; a run trained before the env's v1 has none in its config and
trained on the ``"grid"`` split). Navigation episodes end only at the goal (the paper's env), so
they are evaluated under ``navigation_time_limit`` unless the run trained with a time limit of its
own. This is what ``goalrl rl eval RUN`` prints, what the RL recipes' policy SR columns
(``goalrl.experiments.runs.policy_sr``) and the unseen recipes
measure; the training run's own test epochs count only the episodes that end inside a step
budget, so the two can differ (docs/agents.md).

    ev = evaluate_checkpoint("runs/x/seed0", which="final", episodes=300, split="test")
    ev.success_rate, ev.counts()      # 0.913, {'success': 274, 'wrong': 0, ...}
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

STACKING_ENVS = ("stacking", "stacking-unseen")  # the envs whose episodes end with an outcome
NAVIGATION_ENVS = ("navigation",)  # episodes end at the goal only: evaluated under a time limit
EVAL_ENVS = STACKING_ENVS + NAVIGATION_ENVS
SPLITS = ("train", "test")  # of stacking-unseen (goalrl.envs.random_targets)
SPLIT_BY = ("shape", "grid")  # what its split hashes (random_targets.SPLIT_BY: v1, v0)
DEFAULT_SEED = 10_000  # the unseen recipes' evaluation seed, not a training seed
FINGERPRINT_EPISODES = 4  # episodes per evaluation of a --fingerprint replay (goalrl.core.fingerprint)
# The episodes run as one batch of envs (their seeds, so the numbers, depend on it): about 4 KB of
# env state each (measured on stacking, 2 blocks), so 100 000 stay under 1 GB.
MAX_EPISODES = 100_000


def navigation_time_limit(size: int) -> int:
    """The evaluation time limit of a ``size x size`` navigation episode: 4 x (H + W) steps.

    A shortest path is at most H + W - 2 steps (corner to corner), and only a shortest path
    counts as a success (the paper's rule), so no success is cut. The greedy policy and the env
    are deterministic and the goal is fixed within an episode, so an agent that comes back to a
    cell cycles forever; past H x W steps every running episode has, and 4 x (H + W) >= H x W up
    to 8 x 8 grids (the paper's are 5 x 5 and 7 x 7): there a time-out is a policy that never
    arrives, not one cut short."""
    return 4 * (size + size)


def standard_error(p: float, n: int) -> float:
    """The binomial standard error sqrt(p (1 - p) / n) of a rate ``p`` over ``n`` episodes."""
    return math.sqrt(p * (1 - p) / n) if n else 0.0


@dataclass
class Evaluation:
    """The first episode's outcome in each env (``goalrl.envs.rollouts.OUTCOMES``, or
    ``NAVIGATION_OUTCOMES`` when ``names`` says so)."""

    outcomes: list[str]
    names: tuple[str, ...] | None = None
    """the outcomes ``counts`` counts (None: stacking's ``OUTCOMES``)"""

    @property
    def success_rate(self) -> float:
        return self.counts()["success"] / len(self.outcomes)

    @property
    def standard_error(self) -> float:
        """The binomial standard error of ``success_rate`` over the episodes."""
        return standard_error(self.success_rate, len(self.outcomes))

    def counts(self) -> dict[str, int]:
        from goalrl.envs.rollouts import OUTCOMES

        return {o: self.outcomes.count(o) for o in self.names or OUTCOMES}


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
    """``cfg`` with ``split`` and ``split_by`` set (None: the run's), and navigation's time limit
    (the run's own, else ``navigation_time_limit``); ValueError for another env or a split it
    does not have."""
    if cfg.env not in EVAL_ENVS:
        raise ValueError(f"evaluation needs a stacking or navigation env ({', '.join(EVAL_ENVS)}); "
                         f"this run trained on {cfg.env}")
    given = {k: v for k, v in (("split", split), ("split_by", split_by)) if v is not None}
    if cfg.env in NAVIGATION_ENVS and not given:
        return dataclasses.replace(cfg, max_episode_steps=cfg.max_episode_steps
                                   or navigation_time_limit(cfg.size))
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


def check_episodes(episodes: int) -> None:
    """ValueError unless 1 <= ``episodes`` <= ``MAX_EPISODES``."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if episodes > MAX_EPISODES:
        raise ValueError(f"episodes must be <= {MAX_EPISODES} (one env each, rolled as one "
                         f"batch), got {episodes}")


def evaluate_checkpoint(run: str | Path, *, which: str = "best", episodes: int = 300,
                        seed: int = DEFAULT_SEED, split: str | None = None,
                        guard: bool = False, split_by: str | None = None) -> Evaluation:
    """Roll ``run``'s ``which`` checkpoint greedily over the first episode of ``episodes`` envs."""
    from goalrl.agents.loop_guard import LoopGuard
    from goalrl.agents.policy import load_policy

    check_episodes(episodes)  # before the checkpoint is read
    policy = load_policy(run, which)  # ValueError / FileNotFoundError for a bad which or run
    cfg = eval_config(checkpoint_config(run, which), split, split_by)
    return evaluate_policy(LoopGuard(policy) if guard else policy, cfg, episodes=episodes, seed=seed)


def evaluate_policy(policy: Any, cfg: Any, *, episodes: int, seed: int) -> Evaluation:
    """Roll ``policy`` (``policy(td)`` writes ``action``) greedily over the first episode of
    ``episodes`` envs of ``cfg``'s env (an ``eval_config``), seeded by ``seed``."""
    from goalrl.envs.registry import make_env_from_config
    from goalrl.envs.rollouts import NAVIGATION_OUTCOMES, first_outcomes

    check_episodes(episodes)
    env = make_env_from_config(cfg, batch_size=[episodes], seed=seed)
    names = NAVIGATION_OUTCOMES if cfg.env in NAVIGATION_ENVS else None
    try:
        return Evaluation(first_outcomes(policy, env), names)
    finally:
        env.close()
