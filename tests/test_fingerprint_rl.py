"""The RL recipes under --fingerprint: the scale's cells at a tiny budget, trained afresh (never
reused, --reuse-only or not), the same outputs twice, each run's final weights' sha256 among them."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from goalrl.agents.config import TrainConfig
from goalrl.core.fingerprint import outputs
from goalrl.experiments.runs import FINGERPRINT_CUT, fingerprint_cut

CELL = ("env", "blocks", "agent", "reward", "her", "backend", "judge", "arch", "hidden", "seed")


def _replay(load_recipe, name: str, root: Path, *args: str, results: str | None = None) -> dict:
    dirs = ["--runs", str(root / "runs"), "--results", str(root / "results"), "--workers", "1",
            "--no-progress"]
    assert load_recipe(name).main(["--scale", "smoke", *args, "--fingerprint", *dirs]) == 0
    return json.loads((root / "results" / f"{results or name}.json").read_text())


def _twice(load_recipe, name: str, tmp_path: Path, *args: str) -> dict:
    """The recipe's fingerprint results, after checking a second replay gives the same outputs."""
    first = _replay(load_recipe, name, tmp_path / "a", *args)
    assert outputs(first) == outputs(_replay(load_recipe, name, tmp_path / "b", *args))
    assert first["config"]["fingerprint"] is True
    return first


def _hashes(runs: list[dict]) -> list[str]:
    return [r["params_sha256"] for r in runs]


def test_the_cut_keeps_the_cell_and_cuts_the_budget() -> None:
    cfg = TrainConfig(env="stacking", blocks=4, agent="dqn", reward="distance", her=True,
                      judge="pybullet", arch="cnn", hidden=256, seed=2, steps=1_000_000)
    cut = fingerprint_cut(cfg)
    assert all(getattr(cut, f) == getattr(cfg, f) for f in CELL)
    assert dataclasses.asdict(cut) == {**dataclasses.asdict(cfg), **FINGERPRINT_CUT}
    assert cut.resolved().steps == 64 and cut.epochs >= 2


def test_gridworld_fingerprint(tmp_path: Path, load_recipe) -> None:
    res = _twice(load_recipe, "gridworld_navigation", tmp_path, "--seeds", "1")
    assert len(res["rows"]) == 4
    runs = [run for cell in res["extra"]["cells"].values() for run in cell["runs"]]
    assert len(set(_hashes(runs))) == 4 and all(len(r["success_rate_history"]) == 2 for r in runs)
    assert res["extra"]["policy_sr"]["episodes"] == 4  # the policy SR at the fingerprint's budget


def test_target_stacking_fingerprint_trains_under_reuse_only(tmp_path: Path, load_recipe) -> None:
    args = ("--blocks", "2", "--variants", "gdqn+her,dqn", "--seeds", "1", "--judge", "pybullet",
            "--reuse-only")
    res = _twice(load_recipe, "target_stacking", tmp_path, *args)
    labels = [r["label"] for r in res["rows"]]
    assert labels[1:3] == ["2 blocks GDQN+HER", "2 blocks DQN"]  # trained, not "not run yet"
    run = res["extra"]["cells"]["2 gdqn+her"]["runs"][0]
    assert set(run["final_judged"]) == {"grid", "pybullet"} and len(run["params_sha256"]) == 64


def test_width_fingerprint(tmp_path: Path, load_recipe) -> None:
    res = _twice(load_recipe, "target_stacking_width", tmp_path, "--blocks", "2", "--seeds", "1")
    assert len(set(_hashes([run for c in res["extra"]["cells"].values() for run in c["runs"]]))) == 2


def test_unseen_checkpoint_fingerprint_trains_its_runs(tmp_path: Path, load_recipe) -> None:
    args = ("--blocks", "2", "--variants", "gdqn+pl+cnn", "--seeds", "1", "--reuse-only")
    res = _twice(load_recipe, "target_stacking_unseen_checkpoint", tmp_path, *args)
    assert res["rows"][0]["label"] == "2 blocks GDQN+PL+CNN" and res["config"]["episodes"] == 4
    assert len(_hashes(res["extra"]["runs"]["2 blocks gdqn+pl+cnn"])) == 1


def test_unseen_fingerprint(tmp_path: Path, load_recipe) -> None:
    args = ("--blocks", "2", "--variants", "gdqn+pl,dqn+pl", "--seeds", "1")
    res = _twice(load_recipe, "target_stacking_unseen", tmp_path, *args)
    assert [r["label"] for r in res["rows"]][1:] == ["2 blocks GDQN+PL", "2 blocks DQN+PL"]
    assert set(res["extra"]["runs"]) == {"2 blocks gdqn+pl", "2 blocks dqn+pl"}
