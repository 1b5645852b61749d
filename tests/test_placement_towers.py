"""Placement groups: a standing single-layer structure plus one placed block, as the test queries."""

from __future__ import annotations

import numpy as np
import pytest

from goalrl.backends.grid import analytic_stable
from goalrl.scene import Scene
from goalrl.towers import sampling as towers
from goalrl.towers.placement_groups import LYING, PLACEMENT_GROUPS, STANDING


def _scenes(group: str, n: int = 40) -> list[Scene]:
    return [towers.sample_tower(group, towers.scene_rng(3, group, i)) for i in range(n)]


def test_placement_groups_parse_as_uniform_2d_groups() -> None:
    assert PLACEMENT_GROUPS == ("3B-2D-Place", "4B-2D-Place", "5B-2D-Place", "6B-2D-Place", "7B-2D-Place")
    spec = towers.parse_group("5B-2D-Place")
    assert (spec.n_blocks, spec.depth, spec.uniform) == (5, "2D", True)


@pytest.mark.parametrize("group", PLACEMENT_GROUPS)
def test_structure_stands_and_the_last_block_rests_on_its_top_block(group: str) -> None:
    n = int(group[0])
    for scene in _scenes(group):
        scene.validate()
        assert len(scene) == n and scene.is_single_layer() and scene.meta == {"group": group}
        *structure, placed = scene.blocks
        assert analytic_stable(Scene(tuple(structure)))[0]
        assert all(b.size == LYING for b in structure) and placed.size in (LYING, STANDING)
        top = max(b.top for b in structure)
        assert placed.bottom == pytest.approx(top)
        upper = [b for b in structure if b.bottom > 0]
        assert all(b.bottom >= 1.0 - 1e-9 for b in upper)  # dropped blocks land on the structure


def test_structures_hold_side_by_side_blocks_and_both_placements() -> None:
    scenes = _scenes("6B-2D-Place", 60)
    on_ground = [sum(b.bottom == 0 for b in s.blocks[:-1]) for s in scenes]
    assert max(on_ground) >= 2  # blocks side by side on one level: the test scenes' bridges
    standing = np.mean([s.blocks[-1].size == STANDING for s in scenes])
    assert 0.15 < standing < 0.6  # 5 of 14 in expectation


def test_same_seed_same_placement_scene() -> None:
    a = towers.sample_tower("4B-2D-Place", towers.scene_rng(0, "4B-2D-Place", 5))
    b = towers.sample_tower("4B-2D-Place", towers.scene_rng(0, "4B-2D-Place", 5))
    assert a.to_dict() == b.to_dict()
