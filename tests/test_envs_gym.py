"""Gymnasium adapters: both checkers, vectorized compute_reward, seeding, TorchRL's GymEnv."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import goalrl.envs.gym as goal_gym
from goalrl.envs.gym import ENV_IDS


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id: str) -> None:
    check_env(gym.make(env_id).unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env_flat(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check(gym.make(env_id, flat=True).unwrapped)
    assert not [w for w in caught if "unconventional shape" in str(w.message)]


def _episode(env: gym.Env, seed: int) -> list[tuple]:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(200):
        nxt, reward, term, trunc, info = env.step(int(rng.integers(env.action_space.n)))
        out.append((obs, nxt, reward, term, trunc, info))
        obs = nxt
        if term or trunc:
            return out
    raise AssertionError("episode did not end")


@pytest.mark.parametrize("version", ["v0", "v1"])
@pytest.mark.parametrize("reward", ["sparse", "overlap", "distance"])
def test_vectorized_compute_reward_matches_step(reward: str, version: str) -> None:
    env = gym.make(f"goalrl/TargetStacking-{version}", n_blocks=2, reward=reward).unwrapped
    steps = [s for seed in range(4) for s in _episode(env, seed)]
    achieved = np.stack([s[1]["achieved_goal"] for s in steps])
    desired = np.stack([s[1]["desired_goal"] for s in steps])
    infos = [s[5] for s in steps]
    rewards = env.compute_reward(achieved, desired, infos)
    assert rewards.dtype == np.float32 and rewards.shape == (len(steps),)
    assert rewards.tolist() == [s[2] for s in steps]
    assert env.compute_reward(achieved[-1], desired[-1], infos[-1]) == steps[-1][2]


def test_versions_pick_pools_and_time_limits() -> None:
    assert gym.make("goalrl/TargetStacking-v1").unwrapped.core.pool_version == "v1"
    assert gym.make("goalrl/TargetStacking-v0").unwrapped.core.pool_version == "v0"
    assert gym.make("goalrl/GridNavigation-v1", size=7).unwrapped.core.max_steps is None  # the paper
    assert gym.make("goalrl/GridNavigation-v0", size=7).unwrapped.core.max_steps == 28
    assert gym.make("goalrl/GridNavigation-v0", size=7, max_steps=5).unwrapped.core.max_steps == 5


def test_unseen_versions_pick_the_split() -> None:
    from goalrl.envs.random_targets import random_pool

    for version, split_by in (("v1", "shape"), ("v0", "grid")):
        core = gym.make(f"goalrl/TargetStackingUnseen-{version}", n_blocks=2, split="test").unwrapped.core
        assert core.split_by == split_by and core.pool == random_pool(2, "test", split_by=split_by)


def test_a_failed_step_reaches_no_relabelled_goal() -> None:
    env = gym.make("goalrl/TargetStacking-v1", n_blocks=2).unwrapped
    env.reset(seed=0)
    while True:  # walk left into the wall: a collision, the block stays where it was
        obs, reward, term, _, info = env.step(0)
        if term:
            break
    assert info["collision"] and reward == 0.0
    goal = obs["achieved_goal"]  # HER's 'future' goal of the last step is its own outcome
    assert env.compute_reward(goal, goal, info) == 0.0
    assert env.compute_reward(goal, goal, {**info, "collision": False}) == 1.0


def test_shaped_compute_reward_without_infos_is_a_clear_error() -> None:
    env = gym.make("goalrl/TargetStacking-v1", reward="overlap").unwrapped
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shaped rewards need info\['previous_achieved_goal'\]"):
        env.compute_reward(obs["achieved_goal"][None], obs["desired_goal"][None], [{}])


def test_success_info_and_seeded_determinism() -> None:
    env = gym.make("goalrl/GridNavigation-v1", size=5).unwrapped
    a, b = _episode(env, 3), _episode(env, 3)
    assert len(a) == len(b) and all(np.array_equal(x[1]["observation"], y[1]["observation"]) for x, y in zip(a, b, strict=True))
    last = a[-1]
    assert last[5]["is_success"] == last[3] == (last[2] == 1.0)
    assert env.compute_reward(last[1]["achieved_goal"], last[1]["desired_goal"], last[5]) == last[2]


def test_kwargs_reach_the_core_and_time_limit_truncates() -> None:
    env = gym.make("goalrl/GridNavigation-v1", size=7, max_steps=3)
    obs, _ = env.reset(seed=0)
    assert obs["observation"].shape == (7, 7)
    flags = [env.step(0)[2:4] for _ in range(3)]
    ended_early = any(term for term, _ in flags[:2])
    assert ended_early or flags[2] == (False, True)


def test_invalid_action_and_render() -> None:
    env = gym.make("goalrl/TargetStacking-v1", render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="invalid action 3; choose one of 0=left, 1=right, 2=down"):
        env.step(3)
    assert env.render().shape == (8 * 16, 12 * 16, 3)


def test_torchrl_gymenv_wraps_the_adapter() -> None:
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv("goalrl/TargetStacking-v1", n_blocks=2)
    check_env_specs(env)
    assert set(env.observation_spec.keys()) == {"observation", "achieved_goal", "desired_goal"}
    assert goal_gym.ENV_IDS == ENV_IDS
