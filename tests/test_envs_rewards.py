"""Rewards on hand-made grids: sparse, overlap-ratio shaping, distance-transform shaping."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from goalrl.envs.rewards import (
    compute_reward,
    distance_map,
    distance_maps,
    goal_distance,
    overlap_ratio,
)


def _grid(*cells: tuple[int, int], shape: tuple[int, int] = (4, 6)) -> torch.Tensor:
    g = torch.zeros(shape, dtype=torch.uint8)
    for r, c in cells:
        g[r, c] = 1
    return g


GOAL = _grid((3, 1), (3, 2), (3, 3))
FAR = _grid((0, 4), (0, 5))
NEAR = _grid((2, 4), (2, 5))
HALF = _grid((3, 2), (3, 3), (2, 4))


def _r(name: str, a: torch.Tensor, b: torch.Tensor, g: torch.Tensor = GOAL) -> list[float]:
    return compute_reward(name, a[None], b[None], g[None]).tolist()


def test_sparse() -> None:
    assert _r("sparse", FAR, GOAL) == [1.0]
    assert _r("sparse", FAR, HALF) == [0.0]


def test_overlap_ratio_values() -> None:
    assert overlap_ratio(HALF, GOAL).item() == pytest.approx(2 / 3)
    assert overlap_ratio(FAR, GOAL).item() == 0.0
    assert overlap_ratio(FAR, torch.zeros_like(GOAL)).item() == 0.0  # empty target


def test_overlap_reward_signs() -> None:
    assert _r("overlap", FAR, HALF) == [1.0]
    assert _r("overlap", HALF, FAR) == [-1.0]
    assert _r("overlap", FAR, NEAR) == [0.0]
    assert _r("overlap", HALF, GOAL) == [2.0]  # shaping + success


def test_manhattan_distance_transform() -> None:
    d = distance_map(GOAL.numpy())
    assert d[3, 1] == 0 and d[0, 0] == 4 and d[0, 5] == 5 and d[2, 4] == 2
    assert goal_distance(FAR, torch.from_numpy(d)).item() == 4 + 5
    assert goal_distance(NEAR, torch.from_numpy(d)).item() == 2 + 3


def test_distance_reward_signs() -> None:
    assert _r("distance", FAR, NEAR) == [1.0]
    assert _r("distance", NEAR, FAR) == [-1.0]
    assert _r("distance", FAR, FAR) == [0.0]
    assert _r("distance", NEAR, GOAL) == [2.0]


def test_batched_distance_maps_match_single() -> None:
    goals = torch.stack([GOAL, FAR, GOAL, torch.zeros_like(GOAL)])
    maps = distance_maps(goals)
    for g, m in zip(goals, maps, strict=True):
        assert np.array_equal(m.numpy(), distance_map(g.numpy()))
    assert (maps[3] == 0).all()


def test_leading_dims_and_errors() -> None:
    a = torch.stack([FAR, HALF]).reshape(2, 1, 4, 6)
    b = torch.stack([HALF, GOAL]).reshape(2, 1, 4, 6)
    g = GOAL.expand(2, 1, 4, 6)
    assert compute_reward("overlap", a, b, g).tolist() == [[1.0], [2.0]]
    with pytest.raises(ValueError, match="unknown reward 'or'; choose one of distance, overlap, placement, sparse"):
        compute_reward("or", a, b, g)
    with pytest.raises(ValueError, match=r"grids must have shape \[..., H, W\], got \[6\]"):
        overlap_ratio(GOAL[0], GOAL[0])


SPAWNED = _grid((0, 0), (0, 1))  # a block spawned far from the goal, in the next state only


@pytest.mark.parametrize("name", ["overlap", "distance"])
def test_shaping_compares_with_the_outcome_not_the_spawn(name: str) -> None:
    nxt = NEAR | SPAWNED  # the next state: the action's outcome NEAR plus a freshly spawned block
    with_spawn = _r(name, FAR, nxt)
    outcome = compute_reward(name, FAR[None], nxt[None], GOAL[None], outcome=NEAR[None]).tolist()
    assert outcome == _r(name, FAR, NEAR)  # the spawn does not count
    assert name == "overlap" or with_spawn == [-1.0]  # without the outcome DT would pay -1


@pytest.mark.parametrize("name", ["sparse", "overlap", "distance"])
def test_failed_steps_score_zero(name: str) -> None:
    placed = _grid((3, 1))
    collapse = (placed | FAR, placed)  # the falling block leaves the state
    a, b = torch.stack([collapse[0], FAR]), torch.stack([collapse[1], GOAL])  # and a "success"
    g = torch.stack([GOAL, GOAL])
    free = compute_reward(name, a, b, g).tolist()
    assert free[1] >= 1.0 and (name != "distance" or free[0] == 1.0)  # DT pays a collapse +1 ...
    failed = torch.tensor([True, True])
    assert compute_reward(name, a, b, g, failed=failed).tolist() == [0.0, 0.0]  # ... unless failed
    assert compute_reward(name, a, b, g, failed=torch.tensor([False, True])).tolist() == [free[0], 0.0]
