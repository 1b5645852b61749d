"""Greedy rollouts of a policy in a target-stacking or navigation env: how its episodes end, and
what it built.

Pure env code (no robot, no engine beyond the env's own backend): ``first_outcomes`` is what
``goalrl rl eval``, the recipes' policy SR and the unseen recipes measure, ``rollout_policy`` the
one episode that ``goalrl.robot.episode`` hands to Baxter.

- ``first_outcomes(policy, env)``: the outcome of each env's first episode (one of ``OUTCOMES``
  for stacking, of ``NAVIGATION_OUTCOMES`` for navigation, whose env needs a time limit).
- ``rollout_policy(policy, env)``: one episode (batch [1]) as a ``PolicyRollout``: target,
  outcome, actions and, per block, the moving block's cells at every step from its spawn to its
  rest cell. A block that collapsed is kept (a robot then shows the fall); one that collided or
  was still moving when the episode ended is dropped (never released).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

from goalrl.envs.stacking import DOWN, LEFT, RIGHT, TargetStackingEnv

Policy = Callable[[TensorDictBase], TensorDictBase]  # writes "action" int64 [K]
OUTCOMES = ("success", "wrong", "collision", "collapse", "truncated")
# navigation (goalrl.envs.gridworld): the goal reached by a shortest path (the paper's success),
# reached by a longer one, or not reached before the time limit
NAVIGATION_OUTCOMES = ("success", "detour", "truncated")
# (d row, d col) of the moving block per action, row 0 at the top of the grid
SHIFTS = {LEFT: (0, -1), RIGHT: (0, 1), DOWN: (1, 0)}


@dataclass
class PolicyRollout:
    """One env episode: target name, outcome (one of ``OUTCOMES``), actions, and per released
    block the moving block's cells per step (bool [H, W], spawn first, rest cell last)."""

    target: str
    outcome: str
    actions: tuple[int, ...]
    blocks: tuple[tuple[np.ndarray, ...], ...]
    grid_size: tuple[int, int]

    @property
    def success(self) -> bool:
        return self.outcome == "success"


def rollout_policy(policy: Policy, env: TargetStackingEnv) -> PolicyRollout:
    """Reset ``env`` (batch [1]) and run ``policy`` greedily until the episode ends."""
    if env.n_envs != 1:
        raise ValueError(f"rollout_policy needs an env with batch_size [1], got [{env.n_envs}]")
    h, w = env.grid_size
    td = env.reset()
    background = _background(env)
    blocks: list[list[np.ndarray]] = [[]]
    actions: list[int] = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(env.max_steps):
            moving = (td.get("observation")[0].numpy() > 0) & ~background
            if moving.any():
                blocks[-1].append(moving)
            td = env.step(policy(td))
            actions.append(int(td.get("action")[0]))
            nxt = td.get("next")
            now = _background(env)
            if (now & ~background).any():  # a block was released and stands
                blocks[-1].append(now & ~background)
                blocks.append([])
            background = now
            if bool(nxt.get("collapse")[0, 0]):
                blocks[-1].append(_shift(blocks[-1][-1], actions[-1]))
            if bool(nxt.get("done")[0, 0]):
                break
            td = nxt
    target = env.pool[int(nxt.get("target_index")[0, 0])].name
    kept = [b for b in blocks if len(b) > 1 and _released(b, background, nxt)]
    return PolicyRollout(target, _outcome(nxt), tuple(actions), tuple(tuple(b) for b in kept), (h, w))


def first_outcomes(policy: Policy, env: EnvBase) -> list[str]:
    """Reset ``env`` (batch [K]) and run ``policy`` greedily; the outcome of each env's first
    episode (``OUTCOMES`` of stacking, ``NAVIGATION_OUTCOMES`` of navigation). Every episode ends
    within ``env.max_steps`` (time limit); ValueError for an env without one."""
    if getattr(env, "max_steps", None) is None:
        raise ValueError("first_outcomes needs an env with a time limit (max_steps); this one has none")
    outcomes: list[str | None] = [None] * env.n_envs
    outcome = _navigation_outcome if "shortest_path" in env.observation_spec else _outcome
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(env.max_steps):
            nxt = env.step(policy(td)).get("next")
            for i in nxt.get("done")[:, 0].nonzero()[:, 0].tolist():
                outcomes[i] = outcomes[i] or outcome(nxt, i)
            if all(outcomes):
                break
            td = nxt  # a finished env goes on stepping (stacking: idles); its outcome is kept
    return [o or "truncated" for o in outcomes]


def _navigation_outcome(nxt: TensorDictBase, i: int) -> str:
    """How navigation env ``i``'s episode ended (``NAVIGATION_OUTCOMES``): success only by a
    shortest path, as the paper counts it (``goalrl.agents.epochs``)."""
    if not bool(nxt.get("is_success")[i, 0]):
        return "truncated"
    shortest = int(nxt.get("episode_steps")[i, 0]) == int(nxt.get("shortest_path")[i, 0])
    return "success" if shortest else "detour"


def _outcome(nxt: TensorDictBase, i: int = 0) -> str:
    """How env ``i``'s episode ended, from a ``next`` TensorDict whose ``done`` is set."""
    for key in ("is_success", "collision", "collapse"):
        if bool(nxt.get(key)[i, 0]):
            return {"is_success": "success"}.get(key, key)
    return "truncated" if bool(nxt.get("truncated")[i, 0]) else "wrong"


def _background(env: TargetStackingEnv) -> np.ndarray:
    """The placed structure of env 0, bool [H, W] (a copy)."""
    return env.background[0].numpy().reshape(env.grid_size) > 0


def _shift(mask: np.ndarray, action: int) -> np.ndarray:
    """The block's cells (row 0 at the top) after ``action`` (a move that stayed in the grid)."""
    return np.roll(mask, SHIFTS[action], axis=(0, 1))


def _released(masks: list[np.ndarray], background: np.ndarray, nxt: TensorDictBase) -> bool:
    """The block's last cells are in the final structure, or it is the block that collapsed."""
    return bool((masks[-1] <= background).all() or nxt.get("collapse")[0, 0])


__all__ = ["NAVIGATION_OUTCOMES", "OUTCOMES", "SHIFTS", "Policy", "PolicyRollout", "first_outcomes",
           "rollout_policy"]
