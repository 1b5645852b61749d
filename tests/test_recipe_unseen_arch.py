"""recipes/target_stacking_unseen_arch.py: CNN cells beside the unseen recipe's reused MLP runs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from goalrl.envs.random_targets import goal_free_bound, random_pool
from goalrl.envs.registry import make_env_from_config
from goalrl.experiments.recipe_args import parse_recipe
from goalrl.experiments.unseen import (
    ARCH_VARIANTS,
    VARIANTS,
    arch_config_for,
    bound_row,
    config_for,
    unseen_parser,
)


def test_configs_are_the_unseen_recipes_but_the_arch() -> None:
    for scale in ("smoke", "default"):
        assert arch_config_for(scale, "gdqn+pl", 3) == config_for(scale, "gdqn+pl", 3)
        assert arch_config_for(scale, "gdqn+pl+w256", 4) == config_for(scale, "gdqn+pl+w256", 4)
        cnn = arch_config_for(scale, "gdqn+pl+cnn", 3)
        assert cnn.arch == "cnn"
        assert dataclasses.replace(cnn, arch="mlp") == config_for(scale, "gdqn+pl", 3)


def test_split_by_reaches_the_env() -> None:
    """--split-by (default shape, the env's v1; grid: v0) picks the structures the cells train and
    are tested on."""
    parser = unseen_parser("x", ARCH_VARIANTS)
    assert parse_recipe(parser, []).split_by == "shape"
    assert parse_recipe(parser, ["--split-by", "grid"]).split_by == "grid"
    assert config_for("smoke", "gdqn+pl", 2).extra == {"split": "train", "split_by": "shape"}
    for split_by in ("shape", "grid"):
        cfg = arch_config_for("smoke", "gdqn+pl+cnn", 2, split_by)
        assert cfg.extra == {"split": "train", "split_by": split_by}
        env = make_env_from_config(cfg, batch_size=[2], seed=0)
        assert env.pool == random_pool(2, "train", split_by=split_by)
        env.close()
        bound = goal_free_bound(random_pool(2, "test", split_by=split_by))
        assert bound_row(2, split_by).ours["held-out SR"] == bound


def test_the_unseen_variants_are_named_by_their_parts() -> None:
    assert list(VARIANTS) == ["gdqn+pl", "gdqn+pl+3x", "gdqn+pl+w256", "gdqn+pl+w256+3x", "gdqn+dt",
                              "gdqn+dt+her", "dqn+pl"]
    cfg = config_for("default", "gdqn+pl+w256+3x", 4)
    assert (cfg.agent, cfg.reward, cfg.her, cfg.steps, cfg.hidden) == ("gdqn", "placement", False,
                                                                       3_000_000, 256)
    assert config_for("default", "gdqn+dt+her", 3).her and config_for("default", "dqn+pl", 3).agent == "dqn"


def test_recipe_smoke_reuses_the_unseen_runs(tmp_path: Path, load_recipe) -> None:
    common = ["--scale", "smoke", "--blocks", "2", "--runs", str(tmp_path / "runs"), "--no-progress"]
    unseen_argv = [*common, "--variants", "gdqn+pl", "--results", str(tmp_path / "a")]
    assert load_recipe("target_stacking_unseen").main(unseen_argv) == 0
    # --reuse-only: the MLP cell comes from the unseen recipe's run, the CNN cell is not run yet
    argv = [*common, "--variants", "gdqn+pl,gdqn+pl+cnn", "--results", str(tmp_path / "b")]
    assert load_recipe("target_stacking_unseen_arch").main([*argv, "--reuse-only"]) == 0
    a = json.loads((tmp_path / "a" / "target_stacking_unseen.json").read_text())
    b = json.loads((tmp_path / "b" / "target_stacking_unseen_arch.json").read_text())
    assert [r["label"] for r in b["rows"]] == ["2 blocks goal-free bound", "2 blocks GDQN+PL"]
    assert b["rows"][1]["ours"] == a["rows"][1]["ours"]
    assert "Not run yet (no finished runs for all seeds): 2 blocks gdqn+pl+cnn." in b["notes"]
    assert load_recipe("target_stacking_unseen_arch").main(argv) == 0
    b = json.loads((tmp_path / "b" / "target_stacking_unseen_arch.json").read_text())
    assert [r["label"] for r in b["rows"]] == [
        "2 blocks goal-free bound", "2 blocks GDQN+PL", "2 blocks GDQN+PL+CNN"]
    cnn = json.loads((tmp_path / "runs" / "target_stacking_unseen_smoke" / "2_blocks_gdqn-pl-cnn"
                      / "seed0" / "results.json").read_text())
    assert cnn["config"]["arch"] == "cnn"
    files = b["provenance"]["code"]["files"]
    assert {"goalrl/experiments/unseen.py", "recipes/target_stacking_unseen_arch.py"} <= set(files)
