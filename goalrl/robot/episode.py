"""A trained policy's target-stacking episode, carried out by Baxter and checked by full physics.

Pipeline, one stage per function (plain data between them):

1. ``goalrl.envs.rollouts.rollout_policy(policy, env)``: one greedy episode in a
   ``TargetStackingEnv`` with N = 1; per block, the moving block's cells (bool [H, W], row 0 at
   the top) at every step from its spawn to its rest cell. A block that collapsed in the env is
   kept (the robot then shows the fall); one that collided or was still moving when the episode
   ended is dropped (never released).
2. ``plans_of(rollout)``: ``goalrl.robot.stacking.plan_from_masks`` per block -> ``BlockPlan`` list.
3. ``execute_plans(plans, grid_size)``: a fresh ``BaxterSim`` builds them on the grid laid out by
   ``layout_for_grid`` (3 cm cells) and simulates 2 s of physics (``EpisodeResult``).
4. ``run_robot_episode`` chains 1-3 into a ``RobotEpisode``; ``record_episode`` writes it to rerun.

No engine is imported here: physics lives behind ``goalrl.backends``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from goalrl.envs.rollouts import Policy, PolicyRollout, rollout_policy
from goalrl.envs.stacking import TargetStackingEnv
from goalrl.robot.primitives import CHECK_SECONDS, StepLog
from goalrl.robot.recording import record_robot
from goalrl.robot.sim import BaxterSim
from goalrl.robot.stacking import (
    CELL,
    BlockPlan,
    EpisodeResult,
    execute_stacking_episode,
    layout_for_grid,
    plan_from_masks,
)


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
