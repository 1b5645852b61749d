"""The paper's rewards for goal-conditioned stacking, vectorized, from occupancy grids alone.

Every reward takes ``(achieved, next_achieved, desired)``: occupancy grids of shape [..., H, W]
(uint8 or bool; any leading batch dims) and returns float32 [...], plus two optional per-event
inputs the stacking env records in every transition: ``outcome`` (the next state as the action left
it, before the env spawns the next block; default ``next_achieved``) and ``failed`` (bool [...]: the
step failed, a collision or a collapse). They depend on nothing else, so hindsight relabelling (a
new ``desired``) can recompute them.

* sparse:   1 when ``next_achieved == desired`` (the target is reproduced), else 0.
* overlap:  sparse + sign(o(outcome) - o(now)), o(s, g) = |s AND g| / |g| (the overlap ratio, eq. ovl).
* distance: sparse - sign(d(outcome) - d(now)), d(s, g) = sum of D_g over the occupied cells of s,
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
they are added to the task reward, so success pays in every variant. A failed step scores 0 in
every reward (``compute_reward(..., failed=)``): the paper pays nothing but the final +1, so no
reward may make a failure pay (with ``next_achieved`` a collapse, which drops the falling block from
the state, would earn the distance reward's +1).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import torch
from scipy.ndimage import distance_transform_cdt

# the registry is the one list of rewards; these names stay importable from here
from goalrl.envs.registry import check_grid_reward, check_reward_name, reward_function

__all__ = [
    "check_grid_reward", "check_reward_name", "compute_reward", "distance_map", "distance_maps",
    "distance_reward", "goal_distance", "is_success", "overlap_ratio", "overlap_reward",
    "sparse_reward",
]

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
    flat = desired.reshape(-1, h * w).to(device="cpu", dtype=torch.uint8)
    unique, inverse = torch.unique(flat, dim=0, return_inverse=True)
    maps = np.stack([distance_map(g.numpy().reshape(h, w)) for g in unique])
    return torch.from_numpy(maps)[inverse].reshape(desired.shape).to(desired.device)


def goal_distance(state: torch.Tensor, dist_map: torch.Tensor) -> torch.Tensor:
    """float32 [...]: d(s, g) = sum of the distance map over the occupied cells of ``state``."""
    return (_flat(state).to(torch.float32) * _flat(dist_map)).sum(-1)


def sparse_reward(
    achieved: torch.Tensor, next_achieved: torch.Tensor, desired: torch.Tensor,
    outcome: torch.Tensor | None = None,
) -> torch.Tensor:
    """float32 [...]: 1 when the next state reproduces the target, else 0 (``outcome`` unused)."""
    return is_success(next_achieved, desired).to(torch.float32)


def overlap_reward(
    achieved: torch.Tensor, next_achieved: torch.Tensor, desired: torch.Tensor,
    outcome: torch.Tensor | None = None,
) -> torch.Tensor:
    """float32 [...]: sparse + sign of the change of the overlap ratio from ``achieved`` to
    ``outcome`` (default ``next_achieved``): +1 up, -1 down, 0 same."""
    after = next_achieved if outcome is None else outcome
    delta = overlap_ratio(after, desired) - overlap_ratio(achieved, desired)
    return sparse_reward(achieved, next_achieved, desired) + torch.sign(delta)


def distance_reward(
    achieved: torch.Tensor,
    next_achieved: torch.Tensor,
    desired: torch.Tensor,
    outcome: torch.Tensor | None = None,
    dist_map: torch.Tensor | None = None,
) -> torch.Tensor:
    """float32 [...]: sparse - sign of the change of d from ``achieved`` to ``outcome`` (default
    ``next_achieved``): +1 closer, -1 farther, 0 same.

    ``dist_map`` (float32 [..., H, W], ``distance_maps(desired)``) may be passed to skip computing it.
    """
    dmap = distance_maps(desired) if dist_map is None else dist_map
    after = next_achieved if outcome is None else outcome
    delta = goal_distance(after, dmap) - goal_distance(achieved, dmap)
    return sparse_reward(achieved, next_achieved, desired) - torch.sign(delta)


def compute_reward(
    name: str, achieved: torch.Tensor, next_achieved: torch.Tensor, desired: torch.Tensor,
    *, outcome: torch.Tensor | None = None, failed: torch.Tensor | None = None,
) -> torch.Tensor:
    """The reward ``name`` of a batch of transitions, float32 [...] (any recomputable reward of
    ``goalrl.envs.registry.REWARDS``: "sparse", "overlap", "distance" and those users register).

    ``outcome`` (grids [..., H, W]) is passed on to the reward when given (the stacking env's
    ``next/outcome``); ``failed`` (bool [...]) zeroes the reward of failed steps.
    """
    fn = reward_function(name)
    r = fn(achieved, next_achieved, desired) if outcome is None else fn(
        achieved, next_achieved, desired, outcome=outcome)
    r = torch.as_tensor(r, dtype=torch.float32)
    if failed is not None:
        r = r.masked_fill(failed.reshape(r.shape).bool(), 0.0)
    return r
