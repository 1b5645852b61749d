"""A new task, the trainer unchanged: bit flipping (Andrychowicz et al., 2017) defined here.

The env is written in this file on ``GoalEnvBase``, its reward is registered in ``REWARDS`` and the
env in ``ENVS``; ``train(TrainConfig(env="bitflip", reward="flip", her=True))`` then learns it
through the public API. Every episode needs a different pattern of flips, so only a policy that
reads the goal can solve it; the test asserts shortest-path success, far above a random policy.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Composite

from goalrl.agents.config import TrainConfig
from goalrl.agents.epochs import episode_metrics
from goalrl.agents.trainer import METRICS_DIR, train
from goalrl.envs import ENVS, REWARDS, EnvSpec, RewardSpec, make_env
from goalrl.envs.goal_env import GoalEnvBase, count_spec, flag_spec, grid_spec
from goalrl.envs.registry import Schedule
from goalrl.envs.rewards import compute_reward, is_success

N_BITS = 6


def flip_reward(achieved: torch.Tensor, next_achieved: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
    """-1 for every step that does not reach the goal, 0 for the one that does."""
    return is_success(next_achieved, desired).to(torch.float32) - 1.0


class BitFlipEnv(GoalEnvBase):
    """``n_bits`` bits as a [1, n] grid; action i flips bit i; reach the goal pattern in n steps."""

    def __init__(self, n_bits: int = N_BITS, reward: str = "flip", batch_size=(1,), seed=None) -> None:
        self._action_names = tuple(f"flip {i}" for i in range(n_bits))
        super().__init__(batch_size, seed)
        self.n_bits, self.reward_name, self.max_steps = n_bits, reward, n_bits
        b = self.batch_size
        grids = {k: grid_spec(b, 1, n_bits) for k in ("observation", "achieved_goal", "desired_goal")}
        self.observation_spec = Composite(**grids, is_success=flag_spec(b), episode_steps=count_spec(b),
                                          shortest_path=count_spec(b), shape=b)
        self.bits = torch.zeros(self.n_envs, n_bits, dtype=torch.uint8)
        self.goal = torch.zeros_like(self.bits)
        self.steps = torch.zeros(self.n_envs, dtype=torch.int64)
        self.shortest = torch.zeros(self.n_envs, dtype=torch.int64)

    def _random_bits(self, k: int) -> torch.Tensor:
        return (torch.rand(k, self.n_bits, generator=self.generator) < 0.5).to(torch.uint8)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = self.reset_mask(tensordict)
        k = int(mask.sum())
        if k:
            start, goal = self._random_bits(k), self._random_bits(k)
            same = (start == goal).all(1)  # the goal differs from the start: flip one bit of it
            goal[same, 0] ^= 1
            self.bits, self.goal = self.bits.clone(), self.goal.clone()
            self.bits[mask], self.goal[mask] = start, goal
            self.steps = self.steps.masked_fill(mask, 0)
            self.shortest = self.shortest.clone()
            self.shortest[mask] = (start != goal).sum(1)
        return self._observe(torch.zeros(self.n_envs, dtype=torch.bool))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.read_action(tensordict)
        before = self.bits.view(self.n_envs, 1, self.n_bits)
        self.bits = self.bits.clone()
        self.bits[torch.arange(self.n_envs), action] ^= 1
        self.steps = self.steps + 1
        success = (self.bits == self.goal).all(1)
        out = self._observe(success)
        reward = compute_reward(self.reward_name, before, out["achieved_goal"], out["desired_goal"])
        truncated = (self.steps >= self.max_steps) & ~success
        out.set("reward", reward.reshape(self.n_envs, 1))
        out.set("terminated", success.unsqueeze(1))
        out.set("truncated", truncated.unsqueeze(1))
        out.set("done", (success | truncated).unsqueeze(1))
        return out

    def _observe(self, success: torch.Tensor) -> TensorDict:
        state = self.bits.view(self.n_envs, 1, self.n_bits)
        return TensorDict({
            "observation": state.clone(), "achieved_goal": state.clone(),
            "desired_goal": self.goal.view(self.n_envs, 1, self.n_bits).clone(),
            "is_success": success.unsqueeze(1), "episode_steps": self.steps.unsqueeze(1).clone(),
            "shortest_path": self.shortest.unsqueeze(1).clone(),
        }, batch_size=self.batch_size)


@pytest.fixture
def bitflip() -> Iterator[None]:
    REWARDS.register("flip", RewardSpec(flip_reward, "-1 a step, 0 at the goal"))
    ENVS.register("bitflip", EnvSpec(
        BitFlipEnv, lambda cfg: Schedule(1_000, 400, 20_000),
        options={"size": "n_bits", "reward": "reward"}, rewards=None,
        label=lambda cfg: f"{cfg.size} bits",
    ))
    yield
    ENVS.unregister("bitflip")
    REWARDS.unregister("flip")


def random_success_rate(episodes_env: int = 256, seed: int = 1) -> float:
    """Shortest-path success of uniformly random flips over a few episodes per env."""
    torch.manual_seed(seed)  # the random actions come from the action spec (global RNG)
    env = make_env("bitflip", batch_size=[episodes_env], seed=seed, n_bits=N_BITS)
    rollout = env.rollout(4 * N_BITS, break_when_any_done=False, auto_reset=True)
    return episode_metrics(rollout).success_rate


def test_gdqn_her_learns_a_task_defined_in_a_test(bitflip: None, tmp_path: Path) -> None:
    cfg = TrainConfig(env="bitflip", size=N_BITS, reward="flip", her=True, steps=5_000, epochs=5,
                      n_envs=16, frames_per_batch=64, updates_per_batch=8, seed=0, device="cpu")
    res = train(cfg, tmp_path, progress=False)
    baseline = random_success_rate()
    assert baseline < 0.1
    assert res["success_rate"] >= 0.9, res["history"]
    assert res["history"][0]["success_rate"] < 0.5  # it did not start out solved
    assert res["config"]["device"] == "cpu"
    # the csv logger: one file per metric, rows (env step, value), one per test epoch
    scalars = tmp_path / METRICS_DIR / "scalars"
    rows = list(csv.reader((scalars / "success_rate.csv").open()))
    assert [(int(s), float(v)) for s, v in rows] == [
        (h["steps"], h["success_rate"]) for h in res["history"]]
    assert {p.stem for p in scalars.glob("*.csv")} == {
        "success_rate", "epsilon", "loss", "episodes", "epoch_wall_s"}  # no OR for bit flipping


def test_an_unregistered_task_names_the_registered_ones() -> None:
    with pytest.raises(ValueError, match="unknown env 'bitflip'; choose one of navigation, stacking"):
        TrainConfig(env="bitflip").validate()


def test_registered_rewards_are_offered_to_her(bitflip: None) -> None:
    TrainConfig(env="bitflip", reward="flip", her=True).validate()
    with pytest.raises(ValueError, match="navigation only has the sparse reward; drop --reward"):
        TrainConfig(env="navigation", reward="flip").validate()
