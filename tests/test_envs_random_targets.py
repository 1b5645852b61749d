"""Random structures for the unseen-targets experiment: seeded, standing, buildable, split by hash."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from goalrl.backends import make_backend
from goalrl.envs import make_env
from goalrl.envs.blocks import LYING, STANDING, scene_of
from goalrl.envs.random_targets import (
    HELD_OUT_SHARE,
    UnseenTargetStackingEnv,
    goal_free_bound,
    random_pool,
    random_structures,
    split_of_grid,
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


def test_held_out_structures_are_never_training_targets() -> None:
    train, test = random_pool(2, "train"), random_pool(2, "test")
    train_grids = {t.grid(GRID).tobytes() for t in train}
    assert test and not train_grids & {t.grid(GRID).tobytes() for t in test}
    assert all(split_of_grid(t.grid(GRID)) == "test" for t in test)
    share = len(test) / (len(train) + len(test))
    assert abs(share - HELD_OUT_SHARE) < 0.1
    with pytest.raises(ValueError, match="unknown split 'val'; choose train or test"):
        random_pool(2, "val")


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
    assert env.pool_version == "random-test"
    env.close()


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
    for row in res["rows"][1:]:
        assert 0.0 <= row["ours"]["held-out SR"] <= 1.0 and 0.0 <= row["ours"]["train SR"] <= 1.0
    assert "recipes/target_stacking_unseen.py" in res["provenance"]["code"]["files"]
