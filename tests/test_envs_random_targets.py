"""Random structures for the unseen-targets experiment: seeded, standing, buildable, split by a
hash of their shape (v1; of their absolute grid in v0, still available as ``split_by="grid"``)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from goalrl.backends import make_backend
from goalrl.envs import make_env
from goalrl.envs.blocks import LYING, STANDING, scene_of
from goalrl.envs.random_targets import (
    HELD_OUT_SHARE,
    STRUCTURES,
    UnseenTargetStackingEnv,
    canonical_shape,
    goal_free_bound,
    random_pool,
    random_structures,
    split_of,
    split_of_grid,
    split_of_shape,
)
from goalrl.envs.targets import DEFAULT_GRID_SIZE, Target, buildable

GRID = DEFAULT_GRID_SIZE


def test_same_seed_same_structures_other_seed_others() -> None:
    a = random_structures(2, 40, seed=3)
    assert a == random_structures.__wrapped__(2, 40, seed=3)  # not just the cache
    b = random_structures(2, 40, seed=4)
    assert {t.name for t in a} != {t.name for t in b}
    assert len({t.grid(GRID).tobytes() + bytes(t.orientations) for t in a}) == 40  # distinct


def test_every_structure_stands_at_every_prefix_and_is_buildable() -> None:
    grid_backend, bullet = make_backend("grid"), make_backend("pybullet")
    structures = random_structures(3, 60, seed=0)
    assert any(t.left not in (None, (GRID[1] - t.width) // 2) for t in structures)  # off centre
    assert {o for t in structures for o in t.orientations} == {LYING, STANDING}
    for k, t in enumerate(structures):
        assert buildable(t, GRID) and t.rows_needed() <= GRID[0], t.name
        placements = t.placements(GRID)
        for n in range(1, t.n_blocks + 1):
            scene = scene_of(placements[:n], GRID)
            assert grid_backend.check_stability(scene).stable, (t.name, n)
            if k < 8:  # physics agrees on a sample (the engine costs ~0.1 s a check)
                assert bullet.check_stability(scene).stable, (t.name, n)


BLOCK_COUNTS = (2, 3, 4)  # the recipes' --blocks choices (on the default 8 x 12 grid)
L, S = LYING, STANDING


@pytest.mark.parametrize("split_by", ["shape", "grid"])
def test_held_out_structures_are_never_training_targets(split_by: str) -> None:
    train, test = random_pool(2, "train", split_by=split_by), random_pool(2, "test", split_by=split_by)
    train_grids = {t.grid(GRID).tobytes() for t in train}
    assert test and not train_grids & {t.grid(GRID).tobytes() for t in test}
    assert all(split_of(t, split_by) == "test" for t in test)
    share = len(test) / (len(train) + len(test))
    assert abs(share - HELD_OUT_SHARE) < 0.1
    with pytest.raises(ValueError, match="unknown split 'val'; choose train or test"):
        random_pool(2, "val")
    with pytest.raises(ValueError, match="unknown split_by 'cells'; choose one of shape, grid"):
        random_pool(2, "test", split_by="cells")


def test_the_default_split_is_by_shape() -> None:
    assert random_pool(3, "test") == random_pool(3, "test", split_by="shape")
    assert random_pool(3, "test") != random_pool(3, "test", split_by="grid")


def test_canonical_shape_of_known_structures() -> None:
    """Cells (x, z) from the left edge and the floor; lying = 5 x 1 cells, standing = 1 x 5."""
    assert canonical_shape(Target("slab", ((L, 0, 0),))) == tuple((x, 0) for x in range(5))
    post_left = ((0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (0, 5), (1, 0), (2, 0), (3, 0), (4, 0))
    assert canonical_shape(Target("post", ((L, 0, 0), (S, 0, 1)))) == post_left
    assert canonical_shape(Target("post", ((L, 0, 0), (S, 4, 1)), left=6)) == post_left  # mirrored
    step = ((0, 0), (1, 0), (2, 0), (2, 1), (3, 0), (3, 1), (4, 0), (4, 1), (5, 1), (6, 1))
    assert canonical_shape(Target("step", ((L, 0, 0), (L, 2, 1)))) == step
    assert canonical_shape(Target("step", ((L, 2, 0), (L, 0, 1)), left=3)) == step  # mirrored


def test_canonical_shape_ignores_shift_mirror_order_and_which_blocks() -> None:
    bridge = ((L, 0, 0), (L, 6, 0), (L, 3, 1))  # two slabs, a third across the gap
    shape = canonical_shape(Target("a", bridge))
    for left in range(2):
        for blocks in (bridge, bridge[::-1], tuple((o, x + 4, z) for o, x, z in bridge)):
            assert canonical_shape(Target("b", blocks, left=left)) == shape
    square_lying = Target("c", tuple((L, 0, z) for z in range(5)))
    square_standing = Target("d", tuple((S, x, 0) for x in range(5)))  # the same 5 x 5 cells
    assert canonical_shape(square_lying) == canonical_shape(square_standing)
    assert canonical_shape(Target("e", ((L, 0, 0), (L, 1, 1)))) != canonical_shape(Target("f", bridge[:2]))


def _shifts_and_mirrors(target: Target) -> set[bytes]:
    """Every grid of ``target`` moved sideways anywhere on the grid, and mirrored (independent of
    ``canonical_shape``)."""
    out = set()
    for left in range(GRID[1] - target.width + 1):
        grid = Target(target.name, target.blocks, left=left).grid(GRID)
        out |= {grid.tobytes(), np.ascontiguousarray(grid[:, ::-1]).tobytes()}
    return out


def _leaks(n_blocks: int, split_by: str) -> tuple[int, int]:
    """(held-out structures, those that are a training structure shifted or mirrored)."""
    train = set().union(*(_shifts_and_mirrors(t) for t in random_pool(n_blocks, "train",
                                                                     split_by=split_by)))
    test = random_pool(n_blocks, "test", split_by=split_by)
    return len(test), sum(t.grid(GRID).tobytes() in train for t in test)


@pytest.mark.parametrize("n_blocks", BLOCK_COUNTS)
def test_no_held_out_shape_is_a_training_shape(n_blocks: int) -> None:
    structures = random_structures(n_blocks, STRUCTURES[n_blocks])
    sides: dict[tuple, set[str]] = {}
    for t in structures:
        sides.setdefault(canonical_shape(t), set()).add(split_of_shape(t))
    assert all(len(s) == 1 for s in sides.values())  # a shape is on one side only
    held, leaked = _leaks(n_blocks, "shape")
    assert leaked == 0 and held / len(structures) >= 0.15


def test_the_grid_split_leaks_shifted_and_mirrored_structures() -> None:
    """Why v1 changed the split: under v0's grid hash most held-out structures are a training
    structure shifted sideways or mirrored."""
    assert [_leaks(n, "grid") for n in BLOCK_COUNTS] == [(35, 35), (130, 127), (152, 113)]


def test_split_sizes_per_block_count() -> None:
    sizes = {by: [(len(random_pool(n, "train", split_by=by)), len(random_pool(n, "test", split_by=by)))
                  for n in BLOCK_COUNTS] for by in ("shape", "grid")}
    assert sizes == {"shape": [(117, 33), (488, 112), (649, 151)],
                     "grid": [(115, 35), (470, 130), (648, 152)]}  # v0's, as it always was


@pytest.mark.parametrize(("n_blocks", "first", "digest"), [
    (2, ["r2-68802c4b26", "r2-9cef5d810c", "r2-46727410fe", "r2-b336734b4c"], "a4501609a6c3b697"),
    (3, ["r3-5f7124df2a", "r3-22cd5e59e7", "r3-73fface930", "r3-ae28e92fd6"], "e763c421e73554f0"),
    (4, ["r4-67a8968b09", "r4-078fd6e678", "r4-0c1248ce4e", "r4-23500d5a0b"], "224c736b4d1b644d"),
])
def test_the_grid_split_is_v0s_assignment(n_blocks: int, first: list[str], digest: str) -> None:
    """The held-out structures of ``split_by="grid"``, pinned from the code before the shape split:
    the first four by name and a sha256 of all their sorted names."""
    test = random_pool(n_blocks, "test", split_by="grid")
    assert [t.name for t in test[:4]] == first
    assert hashlib.sha256(" ".join(sorted(t.name for t in test)).encode()).hexdigest()[:16] == digest
    assert all(split_of_grid(t.grid(GRID)) == "test" for t in test)


def test_goal_free_bound_counts_orientation_sequences() -> None:
    pool = (Target("a", ((LYING, 0, 0), (LYING, 0, 1))), Target("b", ((LYING, 0, 0), (LYING, 2, 1))),
            Target("c", ((LYING, 0, 0), (STANDING, 1, 1))))
    assert goal_free_bound(pool) == pytest.approx(2 / 3)  # L-L builds at most one of a, b


def test_unseen_env_draws_only_its_split(tmp_path: Path) -> None:
    env = make_env("stacking-unseen", n_blocks=2, batch_size=[64], seed=0, extra={"split": "test"})
    assert isinstance(env, UnseenTargetStackingEnv) and env.pool == random_pool(2, "test")
    test_grids = {t.grid(GRID).tobytes() for t in env.pool}
    td = env.reset()
    for g in td.get("desired_goal").numpy():
        assert (g > 0).astype(np.uint8).tobytes() in test_grids
    for _ in range(30):
        td = env.step_and_maybe_reset(env.rand_action(td))[1]
    assert env.pool_version == "random-shape-test" and env.split_by == "shape"
    env.close()
    v0 = make_env("stacking-unseen", n_blocks=2, batch_size=[4], seed=0,
                  extra={"split": "test", "split_by": "grid"})
    assert v0.pool == random_pool(2, "test", split_by="grid") and v0.pool_version == "random-grid-test"
    v0.close()
    with pytest.raises(ValueError, match="unknown split_by 'x'; choose one of shape, grid"):
        UnseenTargetStackingEnv(n_blocks=2, split_by="x")


def test_recipe_smoke(tmp_path: Path, load_recipe) -> None:
    argv = ["--scale", "smoke", "--blocks", "2", "--variants", "gdqn+pl+w256,dqn+pl", "--runs",
            str(tmp_path / "runs"), "--results", str(tmp_path / "res"), "--no-progress"]
    assert load_recipe("target_stacking_unseen").main(argv) == 0
    res = json.loads((tmp_path / "res" / "target_stacking_unseen.json").read_text())
    assert [r["label"] for r in res["rows"]] == [
        "2 blocks goal-free bound", "2 blocks GDQN+PL+W256", "2 blocks DQN+PL"]
    widths = {json.loads(f.read_text())["config"]["hidden"] for f in
              (tmp_path / "runs").glob("target_stacking_unseen_smoke/*/seed0/results.json")}
    assert widths == {64, 256}  # +W256 widens the Q network; DQN+PL keeps the paper's 64
    bound = res["rows"][0]["ours"]
    assert bound["held-out SR"] == pytest.approx(goal_free_bound(random_pool(2, "test")))
    assert res["config"]["pool_sizes"]["2"] == {"train": len(random_pool(2, "train")),
                                                "test": len(random_pool(2, "test"))}
    assert res["config"]["split_by"] == "shape" and "--split-by shape" in res["notes"]
    for row in res["rows"][1:]:
        assert 0.0 <= row["ours"]["held-out SR"] <= 1.0 and 0.0 <= row["ours"]["train SR"] <= 1.0
    assert "recipes/target_stacking_unseen.py" in res["provenance"]["code"]["files"]
