"""The column tower generator: the 16 groups, geometry rules, determinism, errors (the dropper:
tests/test_dropper.py); the settle stop of the after frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from goalrl.backends import make_backend
from goalrl.scene import Block, Scene
from goalrl.towers.sampling import (
    BLOCK_SIZE,
    NONUNI_DELTA,
    SCENE_GROUPS,
    parse_group,
    sample_tower,
    scene_rng,
)

COLUMN = "column"  # these tests pin the column generator's rules


def test_sixteen_groups_named_as_in_the_paper() -> None:
    assert len(SCENE_GROUPS) == 16
    assert "10B-2D-Uni" in SCENE_GROUPS and "14B-3D-NonUni" in SCENE_GROUPS
    assert {g.split("-")[0] for g in SCENE_GROUPS} == {"4B", "6B", "10B", "14B"}


@pytest.mark.parametrize("group", SCENE_GROUPS)
def test_every_group_gives_valid_towers_of_its_size(group: str, rng: np.random.Generator) -> None:
    spec = parse_group(group)
    for _ in range(5):
        scene = sample_tower(group, rng, COLUMN)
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
        scene = sample_tower(group, rng, COLUMN)
        assert all(_rests_on_something(scene, k) for k in range(len(scene)))


def test_2d_towers_are_one_layer_with_long_side_along_x(rng) -> None:
    for group in ("10B-2D-Uni", "10B-2D-NonUni"):
        scene = sample_tower(group, rng, COLUMN)
        assert scene.is_single_layer()
        assert all(b.yaw == 0.0 and b.center[1] == 0.0 for b in scene.blocks)


def test_3d_towers_have_turned_blocks_and_several_depth_layers(rng) -> None:
    scenes = [sample_tower("10B-3D-Uni", rng, COLUMN) for _ in range(5)]
    yaws = {round(b.yaw, 6) for s in scenes for b in s.blocks}
    assert yaws == {0.0, round(math.pi / 2, 6)}
    assert all(not s.is_single_layer() for s in scenes)


def test_uni_blocks_are_1x1x3_nonuni_scale_two_dimensions(rng) -> None:
    assert all(b.size == BLOCK_SIZE for b in sample_tower("14B-3D-Uni", rng, COLUMN).blocks)
    for b in sample_tower("14B-3D-NonUni", rng, COLUMN).blocks:
        scale = np.array(b.size) / np.array(BLOCK_SIZE)
        assert np.sum(scale == 1.0) == 1
        assert np.all(np.abs(scale - 1.0) <= NONUNI_DELTA)


def test_same_seed_same_tower_and_scene_rng_is_order_free() -> None:
    a = sample_tower("6B-3D-NonUni", scene_rng(7, "6B-3D-NonUni", 3), COLUMN)
    sample_tower("6B-3D-NonUni", scene_rng(7, "6B-3D-NonUni", 2), COLUMN)  # another scene in between
    b = sample_tower("6B-3D-NonUni", scene_rng(7, "6B-3D-NonUni", 3), COLUMN)
    c = sample_tower("6B-3D-NonUni", scene_rng(7, "6B-3D-NonUni", 4), COLUMN)
    assert a.to_json() == b.to_json() != c.to_json()


def test_unknown_group_lists_the_choices(rng) -> None:
    with pytest.raises(ValueError, match=r"^unknown scene group '5B-2D-Uni'; choose from 4B-2D-Uni, 4B-2D-NonUni, "):
        sample_tower("5B-2D-Uni", rng, COLUMN)


def test_scene_rng_rejects_negative_seed() -> None:
    with pytest.raises(ValueError, match=r"^seed and index must be non-negative, got seed=-1, index=0$"):
        scene_rng(-1, "4B-2D-Uni", 0)


# Towers that fall and come to rest within 2 s (the top block tips off, lies on the ground).
FALL_AND_REST = {
    "overhang": Scene((Block((0, 0, 0.5), BLOCK_SIZE), Block((1.9, 0, 1.5), BLOCK_SIZE))),
    "lying_off_a_cube": Scene((Block((0, 0, 0.5), (1, 1, 1)), Block((1.2, 0, 1.5), BLOCK_SIZE))),
    "upright_pushed": Scene((Block((0, 0, 1.5), (1, 1, 3)), Block((0.9, 0, 3.5), (1, 1, 1)))),
}
SETTLE_TOLERANCE = 1e-3  # m: settle vs full run final centres (measured: at most 2e-4 m)


@pytest.fixture(scope="module")
def pybullet():
    backend = make_backend("pybullet")
    yield backend
    backend.close()


@pytest.mark.parametrize("name", list(FALL_AND_REST))
def test_settle_stops_at_rest_with_the_full_run_label_and_poses(pybullet, name: str) -> None:
    scene = FALL_AND_REST[name]
    seconds = 4.0 if name == "upright_pushed" else 2.0  # the pushed column rests after 2.16 s
    fast = pybullet.check_stability(scene, seconds=seconds, settle=True)
    full = pybullet.check_stability(scene, seconds=seconds, early_exit=False)
    assert fast.stop_reason == "settled" and fast.extra["seconds_simulated"] < seconds - 0.5
    assert fast.stable == full.stable is False
    assert np.abs(fast.extra["final_centers"] - full.extra["final_centers"]).max() < SETTLE_TOLERANCE
    assert np.abs(fast.extra["final_quaternions"] - full.extra["final_quaternions"]).max() < 1e-2


def test_settle_still_falling_at_the_end_is_the_full_run_exactly(pybullet) -> None:
    group = "10B-2D-Uni"
    scene = next(s for s in (sample_tower(group, scene_rng(5, group, i)) for i in range(20))
                 if not pybullet.check_stability(s).stable)
    fast = pybullet.check_stability(scene, settle=True)
    full = pybullet.check_stability(scene, early_exit=False)
    assert fast.stop_reason == "full_run" and not fast.stable and not full.stable
    assert np.array_equal(fast.extra["final_centers"], full.extra["final_centers"])


def test_settle_leaves_a_standing_tower_to_the_at_rest_rule(pybullet) -> None:
    column = Scene(tuple(Block((0, 0, 0.5 + k), BLOCK_SIZE) for k in range(3)))
    fast, plain = pybullet.check_stability(column, settle=True), pybullet.check_stability(column)
    assert fast.stable and fast.stop_reason == plain.stop_reason == "at_rest"
    assert fast.steps == plain.steps
