"""GridNavigationEnv: specs, rules, determinism, partial resets, errors."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs.utils import check_env_specs

from goalrl.envs import GridNavigationEnv

LEFT, RIGHT, UP, DOWN = 0, 1, 2, 3


def _cell(grid: torch.Tensor) -> tuple[int, int]:
    idx = int(grid.flatten().argmax())
    return divmod(idx, grid.shape[-1])


def _step(env: GridNavigationEnv, actions: list[int]) -> TensorDict:
    td = TensorDict({"action": torch.tensor(actions)}, batch_size=env.batch_size)
    return env.step(td)["next"]


@pytest.mark.parametrize("n", [1, 64])
def test_check_env_specs(n: int) -> None:
    check_env_specs(GridNavigationEnv(size=5, batch_size=[n], seed=0))


def test_reset_start_differs_from_goal_and_shortest_path() -> None:
    env = GridNavigationEnv(size=5, batch_size=[256], seed=1)
    td = env.reset()
    obs, goal = td["observation"], td["desired_goal"]
    assert obs.dtype == torch.uint8 and obs.shape == (256, 5, 5)
    assert (obs.flatten(1).sum(1) == 1).all() and (goal.flatten(1).sum(1) == 1).all()
    assert not (obs == goal).flatten(1).all(1).any()
    assert torch.equal(td["achieved_goal"], obs)
    dist = (env.pos - env.goal).abs().sum(1)
    assert torch.equal(td["shortest_path"].squeeze(1), dist)
    assert (td["episode_steps"] == 0).all()


def test_moves_and_walls_stay_in_place() -> None:
    env = GridNavigationEnv(size=5, batch_size=[1], seed=0)
    env.reset()
    env.pos[:] = torch.tensor([0, 0])
    env.goal[:] = torch.tensor([4, 4])
    assert _cell(_step(env, [LEFT])["observation"][0]) == (0, 0)
    assert _cell(_step(env, [UP])["observation"][0]) == (0, 0)
    assert _cell(_step(env, [RIGHT])["observation"][0]) == (0, 1)
    assert _cell(_step(env, [DOWN])["observation"][0]) == (1, 1)


def test_reaching_goal_terminates_with_reward() -> None:
    env = GridNavigationEnv(size=5, batch_size=[1], seed=0)
    env.reset()
    env.pos[:] = torch.tensor([2, 2])
    env.goal[:] = torch.tensor([2, 3])
    nxt = _step(env, [RIGHT])
    assert nxt["reward"].tolist() == [[1.0]]
    assert nxt["terminated"].item() and nxt["done"].item() and nxt["is_success"].item()
    assert not nxt["truncated"].item()
    assert torch.equal(nxt["achieved_goal"], nxt["desired_goal"])


def test_time_limit_truncates() -> None:
    env = GridNavigationEnv(size=5, batch_size=[1], max_steps=3, seed=0)
    env.reset()
    env.pos[:] = torch.tensor([0, 0])
    env.goal[:] = torch.tensor([4, 4])
    flags = [_step(env, [LEFT]) for _ in range(3)]
    assert [bool(f["truncated"]) for f in flags] == [False, False, True]
    assert [bool(f["terminated"]) for f in flags] == [False, False, False]
    assert flags[-1]["done"].item() and flags[-1]["reward"].item() == 0.0
    assert flags[-1]["episode_steps"].item() == 3


def test_no_time_limit_by_default() -> None:
    env = GridNavigationEnv(size=7, batch_size=[1], seed=0)  # the paper: ends only at the goal
    assert env.max_steps is None
    env.reset()
    env.pos[:] = torch.tensor([0, 0])
    env.goal[:] = torch.tensor([6, 6])
    flags = [_step(env, [LEFT]) for _ in range(500)]  # into the wall, forever
    assert not any(bool(f["done"]) for f in flags) and flags[-1]["episode_steps"].item() == 500
    with pytest.raises(ValueError, match=r"max_steps must be >= 1 or None \(no time limit\), got 0"):
        GridNavigationEnv(max_steps=0)


def test_same_seed_same_rollout() -> None:
    a = GridNavigationEnv(batch_size=[8], seed=7)
    b = GridNavigationEnv(batch_size=[8], seed=7)
    torch.manual_seed(0)
    ra = a.rollout(40, break_when_any_done=False)
    torch.manual_seed(0)
    rb = b.rollout(40, break_when_any_done=False)
    assert (ra == rb).all()
    c = GridNavigationEnv(batch_size=[8], seed=8)
    assert not torch.equal(c.reset()["observation"], a.reset()["observation"])


def test_partial_reset_only_touches_masked_envs() -> None:
    env = GridNavigationEnv(batch_size=[4], seed=3)
    td = env.reset()
    pos, goal = env.pos.clone(), env.goal.clone()
    td.set("_reset", torch.tensor([[True], [False], [True], [False]]))
    out = env.reset(td)
    keep = torch.tensor([1, 3])
    assert torch.equal(env.pos[keep], pos[keep]) and torch.equal(env.goal[keep], goal[keep])
    assert not torch.equal(env.goal[[0, 2]], goal[[0, 2]])
    assert torch.equal(out["observation"][keep], td["observation"][keep])


def test_collector_auto_resets() -> None:
    env = GridNavigationEnv(batch_size=[4], max_steps=5, seed=0)
    collector = Collector(env, None, frames_per_batch=40, total_frames=40)
    batch = next(iter(collector))
    collector.shutdown()
    assert batch["next", "done"].sum() >= 4
    assert (batch["episode_steps"] < 5).all()


@pytest.mark.parametrize("bad", [-1, 4])
def test_invalid_action_raises(bad: int) -> None:
    env = GridNavigationEnv(batch_size=[2], seed=0)
    env.reset()
    with pytest.raises(ValueError, match=rf"invalid action {bad}; choose one of 0=left, 1=right, 2=up, 3=down"):
        _step(env, [0, bad])


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="size must be >= 2"):
        GridNavigationEnv(size=1)
    with pytest.raises(ValueError, match=r"batch_size must be \[N\] with N >= 1, got \[2, 3\]"):
        GridNavigationEnv(batch_size=[2, 3])


def test_maybe_reset_matches_torchrl_merge() -> None:
    from torchrl.envs import EnvBase

    a = GridNavigationEnv(batch_size=[16], max_steps=4, seed=2)
    b = GridNavigationEnv(batch_size=[16], max_steps=4, seed=2)
    ta, tb = a.reset(), b.reset()
    for i in range(12):
        action = torch.tensor([(i * 5 + k) % 4 for k in range(16)])
        _, ta = a.step_and_maybe_reset(ta.set("action", action))
        tb = b.step(tb.set("action", action))
        tb = EnvBase.maybe_reset(b, tb["next"].exclude("reward"))  # TorchRL's masked merge
        keys = ta.exclude("action").keys()
        assert (ta.select(*keys) == tb.select(*keys)).all()
