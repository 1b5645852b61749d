"""The RL recipes at smoke scale: they run, write results JSON + markdown with the paper's numbers."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


def smoke(tmp_path: Path, *extra: str) -> list[str]:
    return ["--scale", "smoke", "--seeds", "1", "--runs", str(tmp_path / "runs"),
            "--results", str(tmp_path / "results"), "--no-progress", *extra]


def test_gridworld_recipe_smoke(tmp_path: Path, load_recipe) -> None:
    assert load_recipe("gridworld_navigation").main(smoke(tmp_path)) == 0
    res = json.loads((tmp_path / "results" / "gridworld_navigation.json").read_text())
    labels = [row["label"] for row in res["rows"]]
    assert labels == ["5x5 DQN", "5x5 GDQN", "7x7 DQN", "7x7 GDQN"]
    assert [row["paper"]["SR"] for row in res["rows"]] == [0.67, 0.97, 0.67, 0.95]
    assert "| 5x5 GDQN |" in (tmp_path / "results" / "gridworld_navigation.md").read_text()


def test_stacking_recipe_smoke_and_reuse(tmp_path: Path, load_recipe) -> None:
    recipe = load_recipe("target_stacking")
    argv = smoke(tmp_path, "--blocks", "2", "--variants", "dqn,gdqn+dt+her,gdqn+pl")
    assert recipe.main(argv) == 0
    path = tmp_path / "results" / "target_stacking.json"
    first = json.loads(path.read_text())
    labels = [row["label"] for row in first["rows"]]
    assert labels == ["2 blocks DQN", "2 blocks GDQN+DT+HER", "2 blocks GDQN+PL"]
    assert first["rows"][0]["paper"] == {"SR": 0.70, "OR": 0.70}
    assert first["rows"][2]["paper"] == {"SR": None, "OR": None}  # ours: no paper number
    assert first["extra"]["cells"]["2 gdqn+pl"]["config"]["reward"] == "placement"
    assert first["rows"][1]["ours"]["OR"] is not None
    assert recipe.main([*argv, "--reuse-only"]) == 0  # finished runs are reused, not retrained
    assert json.loads(path.read_text())["rows"] == first["rows"]


def test_stacking_recipe_rejects_unknown_variant(tmp_path: Path, load_recipe) -> None:
    with pytest.raises(SystemExit, match="unknown variant or block count: ppo"):
        load_recipe("target_stacking").main(smoke(tmp_path, "--variants", "ppo"))
