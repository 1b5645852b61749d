"""The heightmap dropper generator (goalrl.towers.dropper) and the generator choice."""

from __future__ import annotations

import numpy as np
import pytest

from goalrl.scene import OVERLAP_TOLERANCE, Block, Scene, penetration_depth
from goalrl.towers import dropper
from goalrl.towers.jobs import GenerateConfig
from goalrl.towers.sampling import BLOCK_COUNTS, GENERATORS, SCENE_GROUPS, sample_tower, scene_rng

DRAWS = 12  # towers per group in the per-group checks (16 groups: ~200 towers)


def _towers(group: str, n: int = DRAWS, seed: int = 0) -> list[Scene]:
    return [sample_tower(group, scene_rng(seed, group, i), "dropper") for i in range(n)]


def _upright(b: Block) -> bool:
    return b.size[2] > max(b.size[0], b.size[1])


def _supported_at(point: tuple[float, float], z: float, others: list[Block]) -> bool:
    """The ground, or a block whose top is at ``z`` and whose footprint holds ``point``."""
    if abs(z) < 1e-9:
        return True
    for o in others:
        (x0, y0), (x1, y1) = o.footprint().min(axis=0), o.footprint().max(axis=0)
        inside = x0 - 1e-9 <= point[0] <= x1 + 1e-9 and y0 - 1e-9 <= point[1] <= y1 + 1e-9
        if inside and abs(o.top - z) < 1e-9:
            return True
    return False


@pytest.mark.parametrize("group", SCENE_GROUPS)
def test_blocks_never_overlap_and_rest_on_a_supported_patch(group: str) -> None:
    n = int(group.split("B-")[0])
    r = dropper.SUPPORT_PATCH // 2 * dropper.RESOLUTION  # half side of the centre patch, m
    for scene in _towers(group):
        assert len(scene) == n and scene.validate() is scene and scene.meta == {"group": group}
        for i, b in enumerate(scene.blocks):
            assert all(penetration_depth(b, o) <= OVERLAP_TOLERANCE for o in scene.blocks[i + 1:])
            others = [o for o in scene.blocks if o is not b]
            x, y = b.center[0], b.center[1]
            dy = r if "3D" in group else 0.0  # 2D: one row of cells, the patch spans x only
            patch = [(x, y)] + [(x + sx * r, y + sy * dy) for sx in (-1, 1) for sy in (-1, 1)]
            assert all(_supported_at(pt, b.bottom, others) for pt in patch), (group, i)


def test_2d_is_one_plane_of_lying_and_upright_blocks() -> None:
    blocks = [b for g in SCENE_GROUPS if "2D" in g for s in _towers(g) for b in s.blocks]
    assert all(b.center[1] == 0.0 and b.yaw == 0.0 for b in blocks)
    assert all(b.size[0] >= b.size[1] or _upright(b) for b in blocks)  # nothing lies in depth
    upright = np.mean([_upright(b) for b in blocks])
    assert 0.3 < upright < 0.7
    # Tetris-like: some level holds two blocks side by side
    assert any(
        len({round(b.bottom, 6) for b in s.blocks}) < len(s)
        for g in SCENE_GROUPS if "2D" in g for s in _towers(g)
    )


def test_3d_has_three_orientations_in_depth_and_side_by_side() -> None:
    blocks = [b for g in SCENE_GROUPS if "3D" in g for s in _towers(g) for b in s.blocks]
    kinds = {("upright" if _upright(b) else "depth" if b.size[1] > b.size[0] else "across") for b in blocks}
    assert kinds == {"across", "upright", "depth"}
    assert len({round(b.center[1], 6) for b in blocks}) > 3


@pytest.mark.parametrize("n", BLOCK_COUNTS)
def test_3d_is_lower_than_2d_at_every_block_count(n: int) -> None:
    def mean_height(depth: str) -> float:
        return float(np.mean([s.bounds()[1][2] for s in _towers(f"{n}B-{depth}-Uni", 30, seed=5)]))

    assert mean_height("3D") < mean_height("2D")


def test_same_seed_same_scene_and_dropper_is_the_default() -> None:
    a = sample_tower("10B-3D-NonUni", scene_rng(7, "10B-3D-NonUni", 3), "dropper")
    b = sample_tower("10B-3D-NonUni", scene_rng(7, "10B-3D-NonUni", 3), "dropper")
    c = sample_tower("10B-3D-NonUni", scene_rng(7, "10B-3D-NonUni", 4), "dropper")
    assert a == b and a != c
    assert sample_tower("10B-3D-NonUni", scene_rng(7, "10B-3D-NonUni", 3)) == a
    column = sample_tower("10B-3D-NonUni", scene_rng(7, "10B-3D-NonUni", 3), "column")
    assert column == GENERATORS.get("column")("10B-3D-NonUni", scene_rng(7, "10B-3D-NonUni", 3))
    assert GENERATORS.names() == ["column", "dropper"]


def test_bad_names_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown scene group"):
        dropper.sample_dropper("5B-2D-Uni", np.random.default_rng(0))
    with pytest.raises(ValueError, match="placement group"):
        dropper.sample_dropper("4B-2D-Place", np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown generator 'tetris'"):
        sample_tower("4B-2D-Uni", np.random.default_rng(0), "tetris")
    with pytest.raises(ValueError, match="unknown generator"):
        GenerateConfig(groups=("4B-2D-Uni",), per_group=2, generator="tetris")


def test_config_records_the_generator_only_when_not_column() -> None:
    column = GenerateConfig(groups=("4B-2D-Uni",), per_group=2, generator="column")
    assert "generator" not in column.to_dict()  # old datasets' metadata.json: same bytes, resumes
    assert GenerateConfig(groups=("4B-2D-Uni",), per_group=2).to_dict()["generator"] == "dropper"


def test_planar_lock_keeps_a_tower_that_falls_only_in_depth() -> None:
    from goalrl.backends import make_backend

    depth = Scene((Block((0, 0, 0.5), (3, 1, 1)), Block((0, 0.8, 2.5), (1, 1, 3))))  # tips towards +y
    across = Scene((Block((0, 0, 0.5), (3, 1, 1)), Block((1.9, 0, 2.5), (1, 1, 3))))  # tips towards +x
    free, locked = make_backend("pybullet"), make_backend("pybullet", planar_lock=True)
    try:
        assert not free.check_stability(depth).stable and locked.check_stability(depth).stable
        assert not locked.check_stability(across).stable
    finally:
        free.close()
        locked.close()
