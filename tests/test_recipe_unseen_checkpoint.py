"""recipes/target_stacking_unseen_checkpoint.py: best-epoch vs final checkpoint of the unseen runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalrl.experiments.unseen import split_sr


def _argv(tmp_path: Path, *extra: str) -> list[str]:
    return ["--scale", "smoke", "--blocks", "2", "--variants", "gdqn+pl", "--seeds", "1",
            "--runs", str(tmp_path / "runs"), "--results", str(tmp_path / "res"), "--no-progress",
            *extra]


def _table(tmp_path: Path) -> dict:
    return json.loads((tmp_path / "res" / "target_stacking_unseen_checkpoint.json").read_text())


def test_bad_cells_are_refused(load_recipe) -> None:
    recipe = load_recipe("target_stacking_unseen_checkpoint")
    with pytest.raises(SystemExit, match="^target_stacking_unseen_checkpoint: error: unknown "
                                         "variant or block count: nope, 5$"):
        recipe.main(["--variants", "gdqn+pl,nope", "--blocks", "5,5"])


def test_smoke_tests_both_checkpoints_of_the_arch_runs(tmp_path: Path, load_recipe) -> None:
    recipe = load_recipe("target_stacking_unseen_checkpoint")
    assert recipe.main(_argv(tmp_path, "--reuse-only")) == 0
    assert _table(tmp_path)["rows"] == []
    assert "Not run yet (no finished runs for all seeds): 2 blocks gdqn+pl." in _table(tmp_path)["notes"]

    assert recipe.main(_argv(tmp_path)) == 0
    row = _table(tmp_path)["rows"][0]
    assert row["label"] == "2 blocks GDQN+PL"
    # the arch (and unseen) recipe's runs folder and cell: its best-epoch held-out SR is theirs
    run = tmp_path / "runs" / "target_stacking_unseen_smoke" / "2_blocks_gdqn-pl" / "seed0"
    assert row["ours"]["held-out SR, best epoch"] == split_sr(run, 2, "test", 8)
    tested = recipe.evaluate_run(run, 8)
    assert tested.picked == ("final" if tested.validation["final"] > tested.validation["best"]
                             else "best")
    picked = row["ours"]["seeds picking final (share)"]
    assert picked == (tested.picked == "final")
    assert row["ours"]["held-out SR, picked"] == tested.held_out[tested.picked].success_rate
    assert "recipes/target_stacking_unseen_checkpoint.py" in _table(tmp_path)["provenance"]["code"]["files"]
