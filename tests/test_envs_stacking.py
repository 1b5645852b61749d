"""TargetStackingEnv (grid backend): specs, rules, rewards per event, scripted builds, determinism,
errors. Tests that name targets use the v0 pool (``pool="v0"``), whose targets are centred."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import check_env_specs

from goalrl.envs import TargetStackingEnv
from goalrl.envs.rewards import compute_reward, overlap_ratio
from goalrl.envs.targets import POOLS

LEFT, RIGHT, DOWN = 0, 1, 2


def _step(env: TargetStackingEnv, action: int | torch.Tensor) -> TensorDictBase:
    a = torch.full((env.n_envs,), action) if isinstance(action, int) else action
    return env.step(TensorDict({"action": a}, batch_size=env.batch_size))["next"]


def _slide_to(env: TargetStackingEnv, col: int) -> None:
    while int(env.col[0]) != col:
        nxt = _step(env, RIGHT if int(env.col[0]) < col else LEFT)
        assert not nxt["done"].any()


def _drop(env: TargetStackingEnv, max_moves: int = 20) -> TensorDictBase:
    placed = int(env.placed[0])
    for _ in range(max_moves):
        nxt = _step(env, DOWN)
        if nxt["done"].any() or int(env.placed[0]) > placed:
            return nxt
    raise AssertionError("the block never landed")


@pytest.mark.parametrize("n", [1, 64])
def test_check_env_specs(n: int) -> None:
    check_env_specs(TargetStackingEnv(n_blocks=2, batch_size=[n], seed=0))


@pytest.mark.parametrize(("version", "n_blocks"), [(v, n) for v in sorted(POOLS) for n in sorted(POOLS[v])])
def test_scripted_planner_builds_every_pool_target(version: str, n_blocks: int) -> None:
    pool = POOLS[version][n_blocks]
    env = TargetStackingEnv(n_blocks=n_blocks, batch_size=[8 * len(pool)], seed=n_blocks, pool=version)
    env.reset()
    targets = env.target.clone()
    done = torch.zeros(env.n_envs, dtype=torch.bool)
    success = torch.zeros(env.n_envs, dtype=torch.bool)
    for _ in range(env.max_steps):
        nxt = _step(env, env.expert_action())
        success |= nxt["is_success"].squeeze(1) & ~done
        done |= nxt["done"].squeeze(1)
        if done.all():
            break
    assert success.all()
    assert set(targets.tolist()) == set(range(len(pool)))


def test_spawn_at_top_with_target_orientation() -> None:
    env = TargetStackingEnv(n_blocks=2, batch_size=[32], seed=0, targets=["slab-on-post"], pool="v0")
    td = env.reset()
    assert (env.row == 0).all() and (env.orient == 1).all()  # the post comes first, standing
    assert td["observation"][:, :5].sum(dim=(1, 2)).eq(5).all()
    assert len(set(env.col.tolist())) > 3  # random horizontal position


def test_leaving_the_scene_is_a_collision() -> None:
    env = TargetStackingEnv(n_blocks=2, batch_size=[1], seed=0)
    env.reset()
    before = env.reset()["observation"].clone()
    for _ in range(int(env.col[0])):
        assert not _step(env, LEFT)["done"].any()
    nxt = _step(env, LEFT)
    assert nxt["collision"].item() and nxt["terminated"].item() and nxt["done"].item()
    assert not nxt["is_success"].item() and nxt["reward"].item() == 0.0
    assert nxt["observation"].sum() == before.sum()  # the block stays where it was


def test_moving_into_a_block_is_a_collision() -> None:
    env = TargetStackingEnv(n_blocks=2, batch_size=[1], seed=0, targets=["slab-on-post"], pool="v0")
    env.reset()
    post_col = int(env.pool_placements[0, 0, 2])
    _slide_to(env, post_col)
    _drop(env)
    _slide_to(env, post_col + 1)  # the slab right of the post
    for _ in range(5):
        assert not _step(env, DOWN)["done"].any()  # beside the post, above the ground
    nxt = _step(env, LEFT)
    assert nxt["collision"].item() and nxt["terminated"].item() and not nxt["collapse"].item()


def test_unbalanced_slab_collapses() -> None:
    env = TargetStackingEnv(n_blocks=2, batch_size=[1], seed=0, targets=["slab-on-post"], pool="v0")
    env.reset()
    post_col = int(env.pool_placements[0, 0, 2])
    _slide_to(env, post_col)
    _drop(env)
    _slide_to(env, post_col)  # slab hanging off to the right: its centre is past the post
    nxt = _drop(env)
    assert nxt["collapse"].item() and nxt["terminated"].item() and not nxt["is_success"].item()
    assert nxt["achieved_goal"].sum() == 5  # the collapsed slab is not part of the structure


def test_wrong_stable_structure_ends_unsuccessful() -> None:
    env = TargetStackingEnv(n_blocks=2, batch_size=[1], seed=0, targets=["two-slabs"], pool="v0")
    env.reset()
    _slide_to(env, 0)
    _drop(env)
    _slide_to(env, 7)
    nxt = _drop(env)
    assert nxt["terminated"].item() and not nxt["is_success"].item()
    assert not nxt["collapse"].item() and not nxt["collision"].item()
    assert nxt["overlap_ratio"].item() == pytest.approx(8 / 10)  # cells 1-4 and 7-10 of 1-10


def test_time_limit_truncates() -> None:
    env = TargetStackingEnv(n_blocks=2, batch_size=[1], max_steps=3, seed=0, pool="v0")
    env.reset()
    _slide_to(env, 3)
    env.steps.zero_()
    flags = [_step(env, RIGHT if i % 2 else LEFT) for i in range(3)]
    assert [bool(f["truncated"]) for f in flags] == [False, False, True]
    assert not flags[-1]["terminated"].item()


@pytest.mark.parametrize("reward", ["sparse", "overlap", "distance"])
def test_env_rewards_match_compute_reward(reward: str) -> None:
    env = TargetStackingEnv(n_blocks=3, reward=reward, batch_size=[64], seed=3)
    torch.manual_seed(0)
    r = env.rollout(60, break_when_any_done=False)
    nxt = r["next"]
    failed = (nxt["collision"] | nxt["collapse"]).squeeze(-1)
    expected = compute_reward(reward, r["achieved_goal"], nxt["achieved_goal"], r["desired_goal"],
                              outcome=nxt["outcome"], failed=failed)
    assert torch.equal(nxt["reward"].squeeze(-1), expected)
    assert failed.any() and (nxt["blocks_placed"] > r["blocks_placed"]).any()  # events happened
    spawned = (nxt["blocks_placed"] > r["blocks_placed"]).squeeze(-1) & ~nxt["done"].squeeze(-1)
    assert not torch.equal(nxt["outcome"][spawned], nxt["achieved_goal"][spawned])  # no spawn in it
    assert torch.equal(nxt["outcome"][~spawned], nxt["achieved_goal"][~spawned])
    ratio = overlap_ratio(r["next", "achieved_goal"], r["next", "desired_goal"])
    assert torch.allclose(r["next", "overlap_ratio"].squeeze(-1), ratio)
    assert torch.equal(r["next", "is_success"].squeeze(-1), expected_success(r))


def expected_success(r: TensorDictBase) -> torch.Tensor:
    nxt = r["next"]
    return (nxt["achieved_goal"] == nxt["desired_goal"]).flatten(-2).all(-1)


def test_same_seed_same_rollout() -> None:
    rollouts = []
    for seed in (5, 5, 6):
        env = TargetStackingEnv(n_blocks=3, batch_size=[16], seed=seed, pool="v0")
        torch.manual_seed(0)
        rollouts.append(env.rollout(50, break_when_any_done=False))
    assert (rollouts[0] == rollouts[1]).all()
    assert not torch.equal(rollouts[0]["observation"], rollouts[2]["observation"])


def test_partial_reset_only_touches_masked_envs() -> None:
    env = TargetStackingEnv(n_blocks=2, batch_size=[4], seed=3)
    td = env.reset()
    _step(env, DOWN)
    state = (env.row.clone(), env.col.clone(), env.target.clone())
    td = TensorDict({"_reset": torch.tensor([[True], [False], [True], [False]])}, batch_size=[4])
    env.reset(td)
    assert env.row[1] == state[0][1] and env.row[3] == state[0][3] and (env.row[[0, 2]] == 0).all()
    assert torch.equal(env.col[[1, 3]], state[1][[1, 3]])


def test_maybe_reset_matches_torchrl_merge() -> None:
    a = TargetStackingEnv(n_blocks=2, batch_size=[32], seed=9)
    b = TargetStackingEnv(n_blocks=2, batch_size=[32], seed=9)
    ta, tb = a.reset(), b.reset()
    for i in range(40):
        action = torch.tensor([(i * 7 + k) % 3 for k in range(32)])
        _, ta = a.step_and_maybe_reset(ta.set("action", action))
        tb = b.step(tb.set("action", action))
        tb = EnvBase.maybe_reset(b, tb["next"].exclude("reward"))  # TorchRL's masked merge
        assert (ta.exclude("action") == tb.select(*ta.exclude("action").keys())).all()


def test_cache_hits_and_cache_off() -> None:
    on = TargetStackingEnv(n_blocks=2, batch_size=[64], seed=0, pool="v0")
    off = TargetStackingEnv(n_blocks=2, batch_size=[64], seed=0, cache=False, pool="v0")
    for env in (on, off):
        td = env.reset()
        for _ in range(30):
            _, td = env.step_and_maybe_reset(td.set("action", env.expert_action()))
    assert on.cache_stats.misses <= 5 + 20  # prefixes of 5 targets, few distinct structures
    assert on.cache_stats.hits > 5 * on.cache_stats.misses
    assert off.cache_stats.hits == 0
    assert off.cache_stats.misses == on.cache_stats.hits + on.cache_stats.misses


def test_goal_image() -> None:
    env = TargetStackingEnv(n_blocks=2, batch_size=[2], seed=0, targets=["two-slabs"], pool="v0")
    env.reset()
    img = env.goal_image(1, cell_px=10)
    h, w = env.grid_size
    assert img.shape == (h * 10 + 1, w * 10, 3) and img.dtype == np.uint8
    block_rows = img[(h - 1) * 10 + 5, :, 0]
    assert (block_rows[15:105] != block_rows[0]).all() and block_rows[0] == block_rows[115]


def test_errors() -> None:
    env = TargetStackingEnv(n_blocks=2, batch_size=[2], seed=0)
    env.reset()
    with pytest.raises(ValueError, match="invalid action 3; choose one of 0=left, 1=right, 2=down"):
        _step(env, torch.tensor([0, 3]))
    with pytest.raises(ValueError, match="unknown reward 'dense'; choose one of distance, overlap, placement, sparse"):
        TargetStackingEnv(reward="dense")
    with pytest.raises(ValueError, match="unknown backend 'bullet'; choose one of grid, mujoco, pybullet, pymunk"):
        TargetStackingEnv(backend="bullet")
    with pytest.raises(ValueError, match="no target pool for n_blocks=7; choose one of 2, 3, 4, 5, 6"):
        TargetStackingEnv(n_blocks=7)
    with pytest.raises(ValueError, match="unknown target 'arch'; choose from tower-2-left, tower-2-right"):
        TargetStackingEnv(targets=["arch"])
    with pytest.raises(ValueError, match="unknown target pool 'v9'; choose one of v0, v1"):
        TargetStackingEnv(pool="v9")
    with pytest.raises(ValueError, match="target 'post-on-slab' needs a grid of at least 7x5, got 6x12"):
        TargetStackingEnv(grid_size=(6, 12), pool="v0")
    with pytest.raises(ValueError, match="target 'tower-2-right' needs a grid of at least 3x12, got 8x11"):
        TargetStackingEnv(grid_size=(8, 11))


def test_collector_auto_resets_stacking() -> None:
    from torchrl.collectors import Collector

    env = TargetStackingEnv(n_blocks=2, batch_size=[8], seed=0)
    collector = Collector(env, None, frames_per_batch=320, total_frames=320)
    batch = next(iter(collector))
    collector.shutdown()
    ended = batch["next", "done"][:, :-1].squeeze(-1)  # [8, 39]: episode ended at step t
    assert ended.sum() >= 4
    fresh = batch[:, 1:][ended]  # the step after each end: a new episode
    assert (fresh["episode_steps"] == 0).all() and (fresh["blocks_placed"] == 0).all()
    assert (fresh["observation"].sum(dim=(1, 2)) == 5).all()


def _drop_rewards(env: TargetStackingEnv) -> list[float]:
    """Rewards of every step of one drop (the last one is the release)."""
    placed, rewards = int(env.placed[0]), []
    while True:
        nxt = _step(env, DOWN)
        rewards.append(nxt["reward"].item())
        if nxt["done"].any() or int(env.placed[0]) > placed:
            return rewards


def test_placement_reward_scores_each_release() -> None:
    # two-slabs: slab 1 at columns 1-5, slab 2 at 6-10 of a 12-column grid
    env = TargetStackingEnv(n_blocks=2, reward="placement", batch_size=[1], seed=0, targets=["two-slabs"],
                            pool="v0")
    env.reset()
    _slide_to(env, 2)  # one column off, yet every cell is a target cell (slab 2's first)
    assert _drop_rewards(env) == [0.0] * 6 + [1.0]
    _slide_to(env, 7)  # the only room left: column 11 is outside the target
    assert _drop_rewards(env)[-1] == -1.0
    env.reset()
    _slide_to(env, 1)
    assert _drop_rewards(env)[-1] == 1.0
    _slide_to(env, 6)
    assert _drop_rewards(env)[-1] == 2.0  # in the target, and the target is complete


def test_placement_reward_is_zero_for_a_collapse() -> None:
    env = TargetStackingEnv(n_blocks=2, reward="placement", batch_size=[1], seed=0, targets=["slab-on-post"],
                            pool="v0")
    env.reset()
    post_col = int(env.pool_placements[0, 0, 2])
    _slide_to(env, post_col)
    assert _drop_rewards(env)[-1] == 1.0
    _slide_to(env, post_col)
    nxt_rewards = _drop_rewards(env)
    assert env.placement.tolist() == [0] and nxt_rewards[-1] == 0.0  # the hanging slab fell


def test_placement_reward_has_no_grid_form() -> None:
    g = torch.zeros(1, 4, 4, dtype=torch.uint8)
    with pytest.raises(ValueError, match="reward 'placement' scores block releases, which grids alone do not show"):
        compute_reward("placement", g, g, g)


# Reward of each event under every reward (docs/envs.md, "Rewards per event"). Two-slabs (v0):
# slabs at columns 1-5 and 6-10 of row 7, every target cell on the ground row.
EVENT_REWARDS = {  # event -> (sparse, overlap, distance, placement)
    "move closer": (0, 0, 1, 0),  # in the air, one column towards the target
    "move away": (0, 0, -1, 0),
    "release": (0, 1, 1, 1),  # first slab comes to rest in place; the next block spawns, unscored
    "move after spawn": (0, 0, 1, 0),  # the spawned block's first move down: only the move counts
    "success": (1, 2, 2, 2),  # last slab in place: the target is reproduced
    "collision": (0, 0, 0, 0),  # out of the scene at the left edge
    "collapse": (0, 0, 0, 0),  # slab hanging off a post falls (the fallen block leaves the state)
}
REWARD_NAMES = ("sparse", "overlap", "distance", "placement")


def _event_rewards(reward: str) -> dict[str, float]:
    env = TargetStackingEnv(n_blocks=2, reward=reward, batch_size=[1], seed=0, targets=["two-slabs"],
                            pool="v0")
    env.reset()
    got = {}
    _slide_to(env, 11 - 4)
    got["move closer"] = _step(env, LEFT)["reward"].item()  # columns 7-11 -> 6-10 (all over the target)
    got["move away"] = _step(env, RIGHT)["reward"].item()  # and back
    _slide_to(env, 1)
    got["release"] = _drop_rewards(env)[-1]
    got["move after spawn"] = _step(env, DOWN)["reward"].item()
    _slide_to(env, 6)
    got["success"] = _drop_rewards(env)[-1]
    env.reset()
    _slide_to(env, 0)
    got["collision"] = _step(env, LEFT)["reward"].item()
    post = TargetStackingEnv(n_blocks=2, reward=reward, batch_size=[1], seed=0, targets=["slab-on-post"],
                             pool="v0")
    post.reset()
    post_col = int(post.pool_placements[0, 0, 2])
    _slide_to(post, post_col)
    _drop(post)
    _slide_to(post, post_col)
    nxt = _drop(post)
    assert nxt["collapse"].item()
    got["collapse"] = nxt["reward"].item()
    return got


@pytest.mark.parametrize("reward", REWARD_NAMES)
def test_reward_of_every_event(reward: str) -> None:
    i = REWARD_NAMES.index(reward)
    assert _event_rewards(reward) == {event: float(r[i]) for event, r in EVENT_REWARDS.items()}


def test_partial_resets_rebuild_the_grids_and_leave_handed_out_tensors_alone() -> None:
    """Partial resets copy the grids of the envs they keep from the last TensorDict: every grid
    still equals the background plus the moving block, and no TensorDict handed out changes."""
    env = TargetStackingEnv(n_blocks=3, batch_size=[64], seed=2)
    gen = torch.Generator().manual_seed(0)
    td, handed = env.reset(), []
    for i in range(60):
        action = torch.randint(0, 3, (64,), generator=gen) if i % 2 else env.expert_action()
        res, td = env.step_and_maybe_reset(td.set("action", action))
        handed.append((res, res.clone()))
        moving = torch.zeros(64, 8 * 12, dtype=torch.uint8)
        moving.scatter_(1, env.cells, env.active.to(torch.uint8).unsqueeze(1).expand(-1, 5))
        assert torch.equal(td["observation"].flatten(1), env.background + moving)
        assert td["achieved_goal"].data_ptr() == td["observation"].data_ptr()  # one grid, two keys
    assert all((kept == copy).all() for kept, copy in handed)
