"""The robot recipes under --fingerprint: their policies / classifiers trained afresh (a given
--run-N or --run ignored, --reuse too), Baxter run, the same outputs twice, the trained
parameters' sha256 and Baxter's per-episode / per-placement results among them."""

from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType

import pytest

from goalrl.core.fingerprint import outputs


def _replay(recipe: ModuleType, root: Path, *args: str) -> dict:
    dirs = ["--runs", str(root / "runs"), "--results", str(root / "results"), "--workers", "1",
            "--no-progress"]
    if recipe.NAME == "single_block_stacking":
        dirs += ["--data-root", str(root / "data")]
    assert recipe.main([*args, "--fingerprint", *dirs]) == 0
    return json.loads((root / "results" / f"{recipe.NAME}.json").read_text())


def _twice(recipe: ModuleType, tmp_path: Path, *args: str) -> dict:
    """The recipe's fingerprint results, after checking a second replay gives the same outputs."""
    first = _replay(recipe, tmp_path / "a", *args)
    assert outputs(first) == outputs(_replay(recipe, tmp_path / "b", *args))
    assert first["config"]["fingerprint"] is True
    return first


def test_baxter_fingerprint_trains_its_own_policy(tmp_path: Path, load_recipe) -> None:
    res = _twice(load_recipe("baxter_target_stacking"), tmp_path, "--scale", "smoke",
                 "--blocks", "2",
                 "--run-2", str(tmp_path / "no-such-run"))
    assert res["config"]["runs"]["2"].startswith(str(tmp_path / "a" / "runs" / "fingerprint"))
    # the training run, one row per judging engine (four), the pybullet env on Baxter's episodes
    # and Baxter-executed
    assert res["config"]["robot_episodes"] == 1 and len(res["rows"]) == 7
    fp = res["extra"]["2 blocks"]["fingerprint"]
    assert set(fp["env_outcomes"]) == {"grid", "pymunk", "pybullet", "mujoco"}
    assert len(fp["best_params_sha256"]) == 64 and len(fp["final_params_sha256"]) == 64
    assert all(len(outs) == 4 for outs in fp["env_outcomes"].values())
    assert len(fp["robot"]) == 1 and len(fp["robot"][0]["logs_sha256"]) == 64


def test_single_block_fingerprint_trains_and_places(tmp_path: Path, load_recipe,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    recipe = load_recipe("single_block_stacking")
    # one cheap group per source: the test checks the plumbing, the replay runs them all
    monkeypatch.setattr(recipe, "SOURCES", {"towers": ("4B-2D-Uni",), "placement": ("7B-2D-Place",)})
    # paper scale, as recorded: Baxter places ground-truth-stable candidates too (smoke: none)
    res = _twice(recipe, tmp_path, "--scale", "paper", "--reuse",
                 "--run", str(tmp_path / "no-such-run"))
    assert res["config"]["per_group"] == 3 and res["config"]["scenes"] == [0]
    assert set(res["extra"]["classifiers"]) == {"towers", "placement"}
    assert all(len(c["params_sha256"]) == 64 for c in res["extra"]["classifiers"].values())
    candidates = res["extra"]["candidates"]["0"]
    assert len(candidates) == 14 and sum(c["placed"] is not None for c in candidates) == 1
