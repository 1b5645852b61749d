"""The paper's rewards for goal-conditioned stacking, vectorized, from occupancy grids alone.

Every reward takes ``(achieved, next_achieved, desired)``: occupancy grids of shape [..., H, W]
(uint8 or bool; any leading batch dims) and returns float32 [...]. They depend on nothing else, so
hindsight relabelling (a new ``desired``) can recompute them.

* sparse:   1 when ``next_achieved == desired`` (the target is reproduced), else 0.
* overlap:  sparse + sign(o(next) - o(now)), o(s, g) = |s AND g| / |g| (the overlap ratio, eq. ovl).
* distance: sparse - sign(d(next) - d(now)), d(s, g) = sum of D_g over the occupied cells of s,
            D_g the Manhattan (taxicab) distance transform of the target: the distance in cells
            from a cell to the nearest target cell, 0 inside the target. Manhattan distances are
            integers, so d and its changes are exact in float32 and the env's incremental sums
            equal these full sums.

* placement (ours): sparse + (+1 when a released block comes to rest with all its cells inside the
            target, -1 when it comes to rest with a cell outside). It scores the release *event*,
            which a pair of grids does not show (the released block becomes background while the
            next one spawns), so only the stacking env computes it; ``compute_reward`` and
            hindsight relabelling reject it. It uses the target grid alone, like the paper's two.

The shaping terms are the paper's +1 / -1 / 0 rules; following reward shaping (Ng et al., 1999)
they are added to the task reward, so success pays in every variant.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable

import numpy as np
import torch
from scipy.ndimage import distance_transform_cdt

DT_CACHE_SIZE = 4096  # distance maps kept (one per distinct target grid)
_DT_CACHE: OrderedDict[bytes, np.ndarray] = OrderedDict()


def _flat(grid: torch.Tensor) -> torch.Tensor:
    if grid.dim() < 2:
        raise ValueError(f"grids must have shape [..., H, W], got {list(grid.shape)}")
    return grid.reshape(*grid.shape[:-2], -1)


def is_success(state: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
    """bool [...]: the state grid equals the target grid cell for cell."""
    return (_flat(state).bool() == _flat(desired).bool()).all(-1)


def overlap_ratio(state: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
    """float32 [...]: |state AND desired| / |desired| (0 for an empty target)."""
    s, g = _flat(state).bool(), _flat(desired).bool()
    inter = (s & g).sum(-1).to(torch.float32)
    return inter / g.sum(-1).clamp(min=1).to(torch.float32)


def distance_map(target: np.ndarray) -> np.ndarray:
    """Manhattan distance transform float32 [H, W] of one target grid (cells; 0 on the target)."""
    key = target.astype(np.uint8).tobytes() + bytes(str(target.shape), "ascii")
    if key in _DT_CACHE:
        _DT_CACHE.move_to_end(key)
        return _DT_CACHE[key]
    occupied = target.astype(bool)
    dist = (
        distance_transform_cdt(~occupied, metric="taxicab").astype(np.float32)
        if occupied.any()
        else np.zeros(target.shape, np.float32)
    )
    _DT_CACHE[key] = dist
    if len(_DT_CACHE) > DT_CACHE_SIZE:
        _DT_CACHE.popitem(last=False)
    return dist


def distance_maps(desired: torch.Tensor) -> torch.Tensor:
    """float32 [..., H, W]: ``distance_map`` of every target, computed once per distinct grid."""
    h, w = desired.shape[-2:]
    flat = desired.reshape(-1, h * w).to(torch.uint8)
    unique, inverse = torch.unique(flat, dim=0, return_inverse=True)
    maps = np.stack([distance_map(g.numpy().reshape(h, w)) for g in unique])
    return torch.from_numpy(maps)[inverse].reshape(desired.shape)


def goal_distance(state: torch.Tensor, dist_map: torch.Tensor) -> torch.Tensor:
    """float32 [...]: d(s, g) = sum of the distance map over the occupied cells of ``state``."""
    return (_flat(state).to(torch.float32) * _flat(dist_map)).sum(-1)


def sparse_reward(
    achieved: torch.Tensor, next_achieved: torch.Tensor, desired: torch.Tensor
) -> torch.Tensor:
    """float32 [...]: 1 when the next state reproduces the target, else 0."""
    return is_success(next_achieved, desired).to(torch.float32)


def overlap_reward(
    achieved: torch.Tensor, next_achieved: torch.Tensor, desired: torch.Tensor
) -> torch.Tensor:
    """float32 [...]: sparse + sign of the change of the overlap ratio (+1 up, -1 down, 0 same)."""
    delta = overlap_ratio(next_achieved, desired) - overlap_ratio(achieved, desired)
    return sparse_reward(achieved, next_achieved, desired) + torch.sign(delta)


def distance_reward(
    achieved: torch.Tensor,
    next_achieved: torch.Tensor,
    desired: torch.Tensor,
    dist_map: torch.Tensor | None = None,
) -> torch.Tensor:
    """float32 [...]: sparse - sign of the change of d (+1 closer, -1 farther, 0 same).

    ``dist_map`` (float32 [..., H, W], ``distance_maps(desired)``) may be passed to skip computing it.
    """
    dmap = distance_maps(desired) if dist_map is None else dist_map
    delta = goal_distance(next_achieved, dmap) - goal_distance(achieved, dmap)
    return sparse_reward(achieved, next_achieved, desired) - torch.sign(delta)


REWARDS: dict[str, Callable[..., torch.Tensor]] = {
    "sparse": sparse_reward,
    "overlap": overlap_reward,
    "distance": distance_reward,
}


# rewards of release events, computed by the env (not functions of grids)
EVENT_REWARDS = ("placement",)
REWARD_NAMES = (*REWARDS, *EVENT_REWARDS)


def check_reward_name(name: str) -> str:
    """Return ``name`` when it is a known reward; ValueError naming the choices otherwise."""
    if name not in REWARD_NAMES:
        raise ValueError(f"unknown reward {name!r}; choose one of {', '.join(REWARD_NAMES)}")
    return name


def check_grid_reward(name: str) -> str:
    """Return ``name`` when ``compute_reward`` can recompute it from grids (HER); ValueError otherwise."""
    if check_reward_name(name) in EVENT_REWARDS:
        raise ValueError(
            f"reward {name!r} scores block releases, which grids alone do not show, so it cannot be "
            f"recomputed for relabelled goals; use one of {', '.join(REWARDS)}"
        )
    return name


def compute_reward(
    name: str, achieved: torch.Tensor, next_achieved: torch.Tensor, desired: torch.Tensor
) -> torch.Tensor:
    """The reward ``name`` ("sparse", "overlap", "distance") of a batch of transitions, float32 [...]."""
    return REWARDS[check_grid_reward(name)](achieved, next_achieved, desired)
