"""A trained policy's target-stacking episode, carried out by Baxter and checked by full physics.

Pipeline, one stage per function (plain data between them):

1. ``rollout_policy(policy, env)``: one greedy episode in a ``TargetStackingEnv`` with N = 1; per
   block, the moving block's cells (bool [H, W], row 0 at the top) at every step from its spawn
   to its rest cell. A block that collapsed in the env is kept (the robot then shows the fall);
   one that collided or was still moving when the episode ended is dropped (never released).
2. ``plans_of(rollout)``: ``goalrl.robot.stacking.plan_from_masks`` per block -> ``BlockPlan`` list.
3. ``execute_plans(plans, grid_size)``: a fresh ``BaxterSim`` builds them on the grid laid out by
   ``layout_for_grid`` (3 cm cells) and simulates 2 s of physics (``EpisodeResult``).
4. ``run_robot_episode`` chains 1-3 into a ``RobotEpisode``; ``record_episode`` writes it to rerun.

No engine is imported here: physics lives behind ``goalrl.backends``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import ExplorationType, set_exploration_type

from goalrl.envs.stacking import DOWN, LEFT, RIGHT, TargetStackingEnv
from goalrl.robot.primitives import CHECK_SECONDS, StepLog
from goalrl.robot.recording import record_robot
from goalrl.robot.sim import BaxterSim
from goalrl.robot.stacking import (
    CELL,
    MOVES,
    BlockPlan,
    EpisodeResult,
    execute_stacking_episode,
    layout_for_grid,
    plan_from_masks,
)

Policy = Callable[[TensorDictBase], TensorDictBase]  # writes "action" int64 [1]
OUTCOMES = ("success", "wrong", "collision", "collapse", "truncated")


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


@dataclass
class RobotEpisode:
    """A policy episode and its execution by Baxter.

    env_success: the env episode built the target. robot_built: every executed block ended within
    ``tau`` (m) of its planned cell after the physics check; standing: nothing moved more than tau
    after its release; success: all three (Baxter built the target and it stands).
    errors / settle: per block |final - planned| and |final - released| centre distances (m).
    execution: None when the policy released no block (nothing for the robot to do).
    """

    rollout: PolicyRollout
    plans: tuple[BlockPlan, ...]
    execution: EpisodeResult | None
    env_success: bool
    robot_built: bool
    standing: bool
    errors: np.ndarray
    settle: np.ndarray
    tau: float
    logs: list[StepLog] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.env_success and self.robot_built and self.standing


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


def first_outcomes(policy: Policy, env: TargetStackingEnv) -> list[str]:
    """Reset ``env`` (batch [K]) and run ``policy`` greedily; the outcome of each env's first
    episode (one of ``OUTCOMES``). Every episode ends within ``env.max_steps`` (time limit)."""
    outcomes: list[str | None] = [None] * env.n_envs
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(env.max_steps):
            nxt = env.step(policy(td)).get("next")
            for i in nxt.get("done")[:, 0].nonzero()[:, 0].tolist():
                outcomes[i] = outcomes[i] or _outcome(nxt, i)
            if all(outcomes):
                break
            td = nxt  # a finished env idles: no moving block, nothing changes
    return [o or "truncated" for o in outcomes]


def plans_of(rollout: PolicyRollout) -> tuple[BlockPlan, ...]:
    """The Baxter plan of every released block, in building order."""
    return tuple(plan_from_masks(list(b)) for b in rollout.blocks)


def execute_plans(plans: Sequence[BlockPlan], grid_size: tuple[int, int], *, cell: float = CELL,
                  frame_every: int | None = None,
                  check_seconds: float = CHECK_SECONDS) -> EpisodeResult:
    """Build ``plans`` with a fresh Baxter on a grid of ``grid_size`` (H, W) cells of ``cell`` m."""
    with BaxterSim() as sim:
        return execute_stacking_episode(sim, plans, layout_for_grid(grid_size, cell),
                                        frame_every=frame_every, check_seconds=check_seconds)


def run_robot_episode(policy: Policy, env: TargetStackingEnv, *, frame_every: int | None = None,
                      check_seconds: float = CHECK_SECONDS) -> RobotEpisode:
    """Roll ``policy`` for one episode of ``env`` (batch [1]) and carry it out with Baxter."""
    rollout = rollout_policy(policy, env)
    plans = plans_of(rollout)
    if not plans:
        empty = np.zeros(0)
        return RobotEpisode(rollout, plans, None, rollout.success, False, False, empty, empty, 0.0)
    r = execute_plans(plans, rollout.grid_size, frame_every=frame_every, check_seconds=check_seconds)
    return RobotEpisode(rollout, plans, r, rollout.success, r.built, r.stable, r.errors, r.settle,
                        r.tau, r.logs)


@dataclass(frozen=True)
class Disturbance:
    """The first time a released block moved more than tau (m) from where it was released:
    which block, by how much (m), and the executed step (event, block handled, its cell)."""

    moved_block: int
    displacement: float
    event: str
    handled_block: int
    cell: tuple[int, int] | None


def first_disturbance(episode: RobotEpisode) -> Disturbance | None:
    """Where a standing failure began (None when every block stayed within tau)."""
    if episode.execution is None:
        return None
    placed = episode.execution.placed
    for log in episode.logs:
        n = log.block + (log.event in ("release", "checked"))  # blocks released by now
        moved = np.linalg.norm(log.centers[:n] - placed[:n], axis=1)
        if n and moved.max() > episode.tau:
            k = int(moved.argmax())
            return Disturbance(k, float(moved[k]), log.event, log.block, log.cell)
    return None


def record_episode(path: str | Path, episode: RobotEpisode) -> dict[str, int]:
    """Write the executed episode to an .rrd file (``goalrl.robot.recording`` entities)."""
    if episode.execution is None:
        raise ValueError("the policy released no block: nothing was executed to record")
    ro = episode.rollout
    title = (f"target {ro.target}: env {ro.outcome}, robot built {episode.robot_built}, "
             f"standing {episode.standing}, actions {' '.join('LRD'[a] for a in ro.actions)}")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return record_robot(path, [episode.logs], [episode.execution.intended.sizes / 2], title=title)


def _background(env: TargetStackingEnv) -> np.ndarray:
    """The placed structure of env 0, bool [H, W] (a copy)."""
    return env.background[0].numpy().reshape(env.grid_size) > 0


def _shift(mask: np.ndarray, action: int) -> np.ndarray:
    """The block's cells (row 0 at the top) after ``action`` (a move that stayed in the grid)."""
    dc, dr = MOVES[{LEFT: "left", RIGHT: "right", DOWN: "down"}[action]]  # dr counts up
    return np.roll(mask, (-dr, dc), axis=(0, 1))


def _released(masks: list[np.ndarray], background: np.ndarray, nxt: TensorDictBase) -> bool:
    """The block's last cells are in the final structure, or it is the block that collapsed."""
    return bool((masks[-1] <= background).all() or nxt.get("collapse")[0, 0])


def _outcome(nxt: TensorDictBase, i: int = 0) -> str:
    """How env ``i``'s episode ended, from a ``next`` TensorDict whose ``done`` is set."""
    for key in ("is_success", "collision", "collapse"):
        if bool(nxt.get(key)[i, 0]):
            return {"is_success": "success"}.get(key, key)
    return "truncated" if bool(nxt.get("truncated")[i, 0]) else "wrong"
