"""Tower generator: the 16 groups, geometry rules, determinism, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from goalrl.scene import Scene
from goalrl.towers.sampling import (
    BLOCK_SIZE,
    NONUNI_DELTA,
    SCENE_GROUPS,
    parse_group,
    sample_tower,
    scene_rng,
)


def test_sixteen_groups_named_as_in_the_paper() -> None:
    assert len(SCENE_GROUPS) == 16
    assert "10B-2D-Uni" in SCENE_GROUPS and "14B-3D-NonUni" in SCENE_GROUPS
    assert {g.split("-")[0] for g in SCENE_GROUPS} == {"4B", "6B", "10B", "14B"}


@pytest.mark.parametrize("group", SCENE_GROUPS)
def test_every_group_gives_valid_towers_of_its_size(group: str, rng: np.random.Generator) -> None:
    spec = parse_group(group)
    for _ in range(5):
        scene = sample_tower(group, rng)
        assert len(scene) == spec.n_blocks
        assert scene.validate() is scene
        assert scene.meta == {"group": group}
        assert scene.is_single_layer() == (spec.depth == "2D")


def _rests_on_something(scene: Scene, k: int) -> bool:
    b = scene.blocks[k]
    if abs(b.bottom) < 1e-9:
        return True
    return any(abs(scene.blocks[j].top - b.bottom) < 1e-9 for j in range(k))


@pytest.mark.parametrize("group", ["14B-2D-NonUni", "14B-3D-NonUni", "6B-3D-Uni"])
def test_blocks_are_added_bottom_up_resting_on_ground_or_blocks(group: str, rng) -> None:
    for _ in range(10):
        scene = sample_tower(group, rng)
        assert all(_rests_on_something(scene, k) for k in range(len(scene)))


def test_2d_towers_are_one_layer_with_long_side_along_x(rng) -> None:
    for group in ("10B-2D-Uni", "10B-2D-NonUni"):
        scene = sample_tower(group, rng)
        assert scene.is_single_layer()
        assert all(b.yaw == 0.0 and b.center[1] == 0.0 for b in scene.blocks)


def test_3d_towers_have_turned_blocks_and_several_depth_layers(rng) -> None:
    scenes = [sample_tower("10B-3D-Uni", rng) for _ in range(5)]
    yaws = {round(b.yaw, 6) for s in scenes for b in s.blocks}
    assert yaws == {0.0, round(math.pi / 2, 6)}
    assert all(not s.is_single_layer() for s in scenes)


def test_uni_blocks_are_1x1x3_nonuni_scale_two_dimensions(rng) -> None:
    assert all(b.size == BLOCK_SIZE for b in sample_tower("14B-3D-Uni", rng).blocks)
    for b in sample_tower("14B-3D-NonUni", rng).blocks:
        scale = np.array(b.size) / np.array(BLOCK_SIZE)
        assert np.sum(scale == 1.0) == 1
        assert np.all(np.abs(scale - 1.0) <= NONUNI_DELTA)


def test_same_seed_same_tower_and_scene_rng_is_order_free() -> None:
    a = sample_tower("6B-3D-NonUni", scene_rng(7, "6B-3D-NonUni", 3))
    sample_tower("6B-3D-NonUni", scene_rng(7, "6B-3D-NonUni", 2))  # another scene in between
    b = sample_tower("6B-3D-NonUni", scene_rng(7, "6B-3D-NonUni", 3))
    c = sample_tower("6B-3D-NonUni", scene_rng(7, "6B-3D-NonUni", 4))
    assert a.to_json() == b.to_json() != c.to_json()


def test_unknown_group_lists_the_choices(rng) -> None:
    with pytest.raises(ValueError, match=r"^unknown scene group '5B-2D-Uni'; choose from 4B-2D-Uni, 4B-2D-NonUni, "):
        sample_tower("5B-2D-Uni", rng)


def test_scene_rng_rejects_negative_seed() -> None:
    with pytest.raises(ValueError, match=r"^seed and index must be non-negative, got seed=-1, index=0$"):
        scene_rng(-1, "4B-2D-Uni", 0)
