"""Target pools: stable at every prefix (grid backend), buildable from the top, fit the grid."""

from __future__ import annotations

import pytest

from goalrl.backends import make_backend
from goalrl.envs.blocks import CELL_SIZE, decode, encode, paint, scene_of
from goalrl.envs.targets import DEFAULT_GRID_SIZE, TARGET_POOLS, buildable, target_pool

ALL_TARGETS = [t for n in sorted(TARGET_POOLS) for t in TARGET_POOLS[n]]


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


def test_pool_sizes_and_unique_names() -> None:
    assert sorted(TARGET_POOLS) == [2, 3, 4, 5, 6]
    assert all(t.n_blocks == n for n, pool in TARGET_POOLS.items() for t in pool)
    assert len({t.name for t in ALL_TARGETS}) == len(ALL_TARGETS)
    with pytest.raises(ValueError, match="no target pool for n_blocks=1; choose one of 2, 3, 4, 5, 6"):
        target_pool(1)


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
