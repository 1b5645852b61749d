"""Stacking learns, and it is the goal that makes it learn (issue 17 item 6).

On the v1 2-block pool no goal-free policy can succeed in more than 2 of its 8 targets (goal-free
ceiling 0.25, ``goalrl.envs.ceiling``), so an agent above that reads the goal. At 40K steps with the
distance-transform reward, seed 0: GDQN reaches 0.86 (seeds 1 / 2: 0.76 / 0.76), DQN 0.12 (0.08 /
0.11); GDQN whose goal input is blanked (every desired_goal zeroed in the env's output, rewards
unchanged) reaches 0.17, so the assertions below fail without the goal. About 25 s on one core.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from goalrl.agents.config import TrainConfig
from goalrl.agents.trainer import train
from goalrl.envs.ceiling import goal_free_ceiling
from goalrl.envs.targets import target_pool


def _best_sr(agent: str, out: Path) -> float:
    cfg = TrainConfig(env="stacking", blocks=2, agent=agent, reward="distance", steps=40_000, epochs=8,
                      anneal_epochs=1, test_steps=1_000, seed=0, device="cpu", logger="none")
    return float(train(cfg, out, progress=False)["success_rate"])


@pytest.mark.slow
def test_gdqn_beats_the_goal_free_ceiling_and_dqn(tmp_path: Path) -> None:
    ceiling = goal_free_ceiling(target_pool(2))
    assert ceiling == 0.25
    gdqn, dqn = _best_sr("gdqn", tmp_path / "gdqn"), _best_sr("dqn", tmp_path / "dqn")
    assert dqn <= ceiling + 0.1  # goal-free: bounded by the ceiling (up to the test epoch's noise)
    assert gdqn >= 0.5 and gdqn >= dqn + 0.3
