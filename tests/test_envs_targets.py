"""Target pools (v0 and v1): stable at every prefix (grid backend here, the engines in
test_envs_backends.py), buildable from the top, fit the grid; the goal-free ceiling."""

from __future__ import annotations

import numpy as np
import pytest

from goalrl.backends import make_backend
from goalrl.envs.blocks import CELL_SIZE, decode, encode, paint, scene_of
from goalrl.envs.ceiling import goal_free_ceiling, goal_free_successes, resting_places
from goalrl.envs.targets import (
    DEFAULT_GRID_SIZE,
    DEFAULT_POOL,
    POOLS,
    TARGET_POOLS,
    Target,
    buildable,
    target_pool,
)

ALL_TARGETS = list({t: None for v in sorted(POOLS) for n in sorted(POOLS[v]) for t in POOLS[v][n]})


@pytest.mark.parametrize("target", ALL_TARGETS, ids=lambda t: t.name)
def test_every_prefix_stands_on_the_grid_backend(target) -> None:
    backend = make_backend("grid")
    placements = target.placements(DEFAULT_GRID_SIZE)
    for k in range(1, target.n_blocks + 1):
        scene = scene_of(placements[:k], DEFAULT_GRID_SIZE).validate()
        assert backend.check_stability(scene).stable, f"{target.name} prefix {k}"


@pytest.mark.parametrize("target", ALL_TARGETS, ids=lambda t: t.name)
def test_buildable_and_fits_default_grid(target) -> None:
    assert buildable(target, DEFAULT_GRID_SIZE)
    assert target.rows_needed() <= DEFAULT_GRID_SIZE[0] and target.width <= DEFAULT_GRID_SIZE[1]
    assert target.grid(DEFAULT_GRID_SIZE).sum() == 5 * target.n_blocks


@pytest.mark.parametrize("version", sorted(POOLS))
def test_pool_sizes_and_unique_names(version: str) -> None:
    pools = POOLS[version]
    assert sorted(pools) == [2, 3, 4, 5, 6]
    assert all(t.n_blocks == n for n, pool in pools.items() for t in pool)
    targets = [t for pool in pools.values() for t in pool]
    assert len({t.name for t in targets}) == len(targets)
    assert all(len({t.grid(DEFAULT_GRID_SIZE).tobytes() for t in pool}) == len(pool) for pool in pools.values())
    with pytest.raises(ValueError, match="no target pool for n_blocks=1; choose one of 2, 3, 4, 5, 6"):
        target_pool(1, version)
    with pytest.raises(ValueError, match="unknown target pool 'v7'; choose one of v0, v1"):
        target_pool(2, "v7")


def test_v1_is_the_default_and_v0_is_kept() -> None:
    assert DEFAULT_POOL == "v1" and TARGET_POOLS is POOLS["v1"]
    assert [t.name for t in target_pool(2, "v0")] == [
        "tower-2", "step-2", "post-on-slab", "slab-on-post", "two-slabs"]  # as the first runs had it
    assert target_pool(2, "v0")[4].placements(DEFAULT_GRID_SIZE) == [(0, 7, 1), (0, 7, 6)]


@pytest.mark.parametrize(("version", "n", "successes", "size"),
                         [("v0", 2, 3, 5), ("v0", 3, 4, 6), ("v0", 4, 3, 5),  # issue 17's numbers
                          ("v1", 2, 2, 8), ("v1", 3, 2, 11), ("v1", 4, 2, 13)])
def test_goal_free_ceiling_of_the_pools(version: str, n: int, successes: int, size: int) -> None:
    pool = POOLS[version][n]
    assert len(pool) == size
    assert goal_free_successes(pool) == goal_free_successes(pool, spawn="every") == successes  # exact
    assert goal_free_ceiling(pool) == pytest.approx(successes / size)


def test_v1_pools_hide_the_goal() -> None:
    ceilings = {n: goal_free_ceiling(POOLS["v1"][n]) for n in (2, 3, 4)}
    assert ceilings[3] <= 0.5 and ceilings[4] <= 0.25 and ceilings[2] <= 0.25
    assert len(POOLS["v1"][3]) >= 8 and len(POOLS["v1"][4]) >= 10
    for n in (2, 3, 4):  # several targets share each spawn orientation sequence
        sequences = [t.orientations for t in POOLS["v1"][n]]
        assert min(sequences.count(s) for s in sequences) >= 2, n
        assert any(t.left is not None and t.placements(DEFAULT_GRID_SIZE)[0][2] == 0 for t in POOLS["v1"][n])


L_, S_ = 0, 1
TOWER_LEFT = Target("tower-left", ((L_, 0, 0), (L_, 0, 1)), left=0)


def test_ceiling_follows_the_orientation_prefix() -> None:
    # a post on the tower's first slab: one plan (first slab at column 0) builds both targets
    post_on_it = Target("post-on-it", ((L_, 0, 0), (S_, 2, 1)), left=0)
    assert goal_free_ceiling([TOWER_LEFT, post_on_it]) == 1.0
    # the same post on a slab elsewhere: the first slab is placed before the second block's
    # orientation is seen, so one of the two is lost (grouping by whole sequences would say 1.0)
    post_elsewhere = Target("post-elsewhere", ((L_, 0, 0), (S_, 2, 1)), left=5)
    assert goal_free_ceiling([TOWER_LEFT, post_elsewhere]) == 0.5
    tower_right = Target("tower-right", ((L_, 0, 0), (L_, 0, 1)), left=7)
    assert goal_free_ceiling([TOWER_LEFT, tower_right]) == 0.5
    with pytest.raises(ValueError, match="an empty pool has no ceiling"):
        goal_free_ceiling([])


def test_ceiling_counts_any_building_order_that_stands() -> None:
    # two slabs side by side: a plan may lay the right one first; a slab on a post collapses
    # when it hangs off, so only the balanced placement counts
    two = Target("two", ((L_, 0, 0), (L_, 5, 0)), left=1)
    two_swapped = Target("two-swapped", ((L_, 5, 0), (L_, 0, 0)), left=1)
    assert goal_free_ceiling([two]) == goal_free_ceiling([two_swapped]) == 1.0
    assert goal_free_successes([two, Target("tower", ((L_, 0, 0), (L_, 0, 1)), left=6)]) == 1


def test_resting_places() -> None:
    empty = np.zeros(DEFAULT_GRID_SIZE, dtype=np.uint8)
    assert resting_places(L_, empty) == {(7, c) for c in range(8)}
    assert resting_places(S_, empty) == resting_places(S_, empty, spawn="every") == {(3, c) for c in range(12)}
    wall = empty.copy()
    wall[:, 6] = 1  # a full-height wall: a lying block spawned left of it never gets right of it
    assert resting_places(L_, wall) == {(7, c) for c in (0, 1, 7)}
    assert resting_places(L_, wall, spawn="every") == set()
    with pytest.raises(ValueError, match="unknown spawn mode 'some'; choose one of any, every"):
        resting_places(L_, empty, spawn="some")


def test_scene_geometry_is_5_2_1_in_metres() -> None:
    scene = scene_of([(0, 7, 3), (1, 2, 5)], DEFAULT_GRID_SIZE)
    lying, standing = scene.blocks
    assert lying.size == pytest.approx((5 * CELL_SIZE, 2 * CELL_SIZE, CELL_SIZE))
    assert standing.size == pytest.approx((CELL_SIZE, 2 * CELL_SIZE, 5 * CELL_SIZE))
    assert lying.bottom == pytest.approx(0.0) and standing.bottom == pytest.approx(CELL_SIZE)
    assert lying.center[0] == pytest.approx((3 + 2.5 - 6) * CELL_SIZE)


def test_codes_round_trip_and_paint_errors() -> None:
    for p in [(0, 0, 0), (1, 2, 11), (0, 7, 7)]:
        assert decode(encode(*p, DEFAULT_GRID_SIZE), DEFAULT_GRID_SIZE) == p
    with pytest.raises(ValueError, match=r"block 0 lying at \(7, 8\) leaves the 8x12 grid"):
        paint([(0, 7, 8)], DEFAULT_GRID_SIZE)
    with pytest.raises(ValueError, match=r"block 1 overlaps another block at cell \(7, 4\)"):
        paint([(0, 7, 0), (1, 3, 4)], DEFAULT_GRID_SIZE)


def test_not_buildable_when_overhung() -> None:
    from goalrl.envs.targets import Target

    under = Target("under", ((0, 0, 1), (0, 0, 0)))  # the second block sits under the first
    assert not buildable(under)
