"""TargetStackingEnv on the physics backends: same rules, same verdicts on the pools (issue 7)."""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch
from tensordict import TensorDict

import goalrl.envs.gym  # noqa: F401
from goalrl.backends import make_backend
from goalrl.envs import TargetStackingEnv
from goalrl.envs.blocks import scene_of
from goalrl.envs.targets import DEFAULT_GRID_SIZE, POOLS

PHYSICS = ["pymunk", "pybullet", "mujoco"]
PAPER_POOLS = list({t: None for v in sorted(POOLS) for n in (2, 3, 4) for t in POOLS[v][n]})  # v0, v1


@pytest.mark.parametrize("backend", PHYSICS)
def test_every_paper_pool_prefix_stands_in_physics(backend: str) -> None:
    engine = make_backend(backend)
    falls = []
    for target in PAPER_POOLS:
        placements = target.placements(DEFAULT_GRID_SIZE)
        for k in range(1, target.n_blocks + 1):
            if not engine.check_stability(scene_of(placements[:k], DEFAULT_GRID_SIZE)).stable:
                falls.append(f"{target.name}[:{k}]")
    engine.close()
    assert falls == []


@pytest.mark.parametrize("backend", PHYSICS)
def test_expert_builds_two_block_targets_in_physics(backend: str) -> None:
    env = TargetStackingEnv(n_blocks=2, backend=backend, batch_size=[10], seed=1)
    env.reset()
    success = torch.zeros(10, dtype=torch.bool)
    done = torch.zeros(10, dtype=torch.bool)
    for _ in range(env.max_steps):
        td = TensorDict({"action": env.expert_action()}, batch_size=[10])
        nxt = env.step(td)["next"]
        success |= nxt["is_success"].squeeze(1) & ~done
        done |= nxt["done"].squeeze(1)
    assert success.all()
    assert env.cache_stats.misses <= 10 and env.cache_stats.hits >= 10


@pytest.mark.parametrize("backend", PHYSICS)
def test_off_centre_slab_collapses_in_physics(backend: str) -> None:
    post = POOLS["v0"][2][3].placements(DEFAULT_GRID_SIZE)[0]  # slab-on-post: the post
    orient, row, col = post
    hanging = (0, row - 1, col)  # slab resting on the post by its left end
    scene = scene_of([post, hanging], DEFAULT_GRID_SIZE)
    assert not make_backend(backend).check_stability(scene).stable
    assert not make_backend("grid").check_stability(scene).stable


def test_gym_id_takes_the_backend() -> None:
    env = gym.make("goalrl/TargetStacking-v1", backend="pymunk")
    env.reset(seed=0)
    for _ in range(12):
        _, _, term, trunc, info = env.step(2)
        if info["blocks_placed"] == 1:
            break
    assert info["blocks_placed"] == 1 and not (term or trunc)  # landed on the ground, stands
    assert env.unwrapped.core.stability.backend_name == "pymunk"
