"""The RL recipes at smoke scale: they run, write results JSON + markdown with the paper's numbers,
the best-epoch, final and last-10 SR with per-epoch histories, and reuse a finished run only while
its recorded code is unchanged (also when it was trained in a worker process)."""

from __future__ import annotations

import json
import re
import statistics
from pathlib import Path

import pytest

from goalrl.core.provenance import digest
from goalrl.core.results import SR_COLUMNS
from goalrl.experiments.runs import POLICY_COLUMNS

POLICY = set(POLICY_COLUMNS.values())  # the policy SR columns, on by default


def smoke(tmp_path: Path, *extra: str) -> list[str]:
    return ["--scale", "smoke", "--seeds", "1", "--runs", str(tmp_path / "runs"),
            "--results", str(tmp_path / "results"), "--no-progress", *extra]


def test_gridworld_recipe_smoke(tmp_path: Path, load_recipe) -> None:
    assert load_recipe("gridworld_navigation").main(smoke(tmp_path, "--seeds", "2")) == 0
    res = json.loads((tmp_path / "results" / "gridworld_navigation.json").read_text())
    labels = [row["label"] for row in res["rows"]]
    assert labels == ["5x5 DQN", "5x5 GDQN", "7x7 DQN", "7x7 GDQN"]
    assert [row["paper"]["SR"] for row in res["rows"]] == [0.67, 0.97, 0.67, 0.95]
    episodes = {"episodes/epoch", "episodes at best"}  # finished episodes per test epoch
    assert all(set(row["ours"]) == set(SR_COLUMNS) | episodes | POLICY for row in res["rows"])
    assert all(set(row["spread"]) == set(SR_COLUMNS) | POLICY for row in res["rows"])  # 2 seeds
    runs = res["extra"]["cells"]["5x5 GDQN"]["runs"]
    for run in runs:  # the per-epoch history is kept; final and last-10 come from it
        assert len(run["success_rate_history"]) == 5
        assert run["final_success_rate"] == run["success_rate_history"][-1]
        assert run["last_success_rate"] == statistics.fmean(run["success_rate_history"][-10:])
    row = res["rows"][1]
    histories = [json.loads((tmp_path / "runs" / "gridworld_navigation" / "gdqn_navigation_5x5"
                             / f"seed{s}" / "results.json").read_text()) for s in (0, 1)]
    assert row["ours"]["episodes/epoch"] == statistics.fmean(
        h["episodes"] for r in histories for h in r["history"])
    assert row["ours"]["episodes at best"] == statistics.fmean(
        r["history"][r["best_epoch"]]["episodes"] for r in histories)
    assert row["ours"]["last-10 SR"] == statistics.fmean(r["last_success_rate"] for r in runs)
    assert row["spread"]["final SR"] == statistics.pstdev(r["final_success_rate"] for r in runs)
    assert "recipes/gridworld_navigation.py" in res["provenance"]["code"]["files"]
    md = (tmp_path / "results" / "gridworld_navigation.md").read_text()
    assert "| SR (ours) | SR (paper) | final SR (ours) | last-10 SR (ours) |" in md
    assert "| 5x5 GDQN |" in md and "Provenance: commit " in md
    evals = res["extra"]["policy_sr"]["runs"]["gdqn navigation 5x5"]
    assert [e["seed"] for e in evals] == [0, 1] and res["extra"]["policy_sr"]["episodes"] == 100
    rates = [e["best"]["success_rate"] for e in evals]
    assert row["ours"]["policy SR (best ckpt)"] == statistics.fmean(rates)
    assert row["spread"]["policy SR (best ckpt)"] == statistics.pstdev(rates)
    assert all(sum(e[w]["counts"].values()) == 100 for e in evals for w in ("best", "final"))
    assert "every episode run to its end" in res["notes"]
    # --policy-episodes 0: the table as it was before the policy SR, the same numbers
    assert load_recipe("gridworld_navigation").main(
        smoke(tmp_path, "--seeds", "2", "--reuse-only", "--policy-episodes", "0")) == 0
    off = json.loads((tmp_path / "results" / "gridworld_navigation.json").read_text())
    assert off["columns"] == [c for c in res["columns"] if c not in POLICY]
    assert set(off["extra"]) == {"cells"} and "Policy SR" not in off["notes"]
    assert [r["ours"] for r in off["rows"]] == [
        {k: v for k, v in r["ours"].items() if k not in POLICY} for r in res["rows"]]
    assert [r["spread"] for r in off["rows"]] == [
        {k: v for k, v in r["spread"].items() if k not in POLICY} for r in res["rows"]]


def _tamper_code(run: Path) -> None:
    """Make a run's results.json record a different hash for one file (as if it was edited)."""
    res = json.loads((run / "results.json").read_text())
    files = res["provenance"]["code"]["files"]
    files["goalrl/agents/trainer.py"] = "0" * 64
    res["provenance"]["code"]["sha256"] = digest(files)
    (run / "results.json").write_text(json.dumps(res))


def test_stacking_recipe_smoke_and_reuse(tmp_path: Path, load_recipe) -> None:
    recipe = load_recipe("target_stacking")
    argv = smoke(tmp_path, "--blocks", "2", "--variants", "dqn,gdqn+dt+her,gdqn+pl")
    assert recipe.main([*argv, "--workers", "2"]) == 0  # cells trained in worker processes
    path = tmp_path / "results" / "target_stacking.json"
    first = json.loads(path.read_text())
    ceiling = first["rows"].pop(0)  # every stacking table leads with the pool's goal-free ceiling
    assert ceiling["label"] == "2 blocks goal-free ceiling" and ceiling["ours"] == {"SR": 0.25}
    labels = [row["label"] for row in first["rows"]]
    assert labels == ["2 blocks DQN", "2 blocks GDQN+DT+HER", "2 blocks GDQN+PL"]
    assert first["rows"][0]["paper"] == {"SR": 0.70, "OR": 0.70}
    assert first["rows"][2]["paper"] == {"SR": None, "OR": None}  # ours: no paper number
    assert first["extra"]["cells"]["2 gdqn+pl"]["config"]["reward"] == "placement"
    assert first["rows"][1]["ours"]["OR"] is not None
    assert all(set(row["ours"]) == {*SR_COLUMNS, *POLICY, "OR"}  # one seed: only the SE
               and set(row["spread"]) == POLICY for row in first["rows"])
    assert "goalrl/agents/trainer.py" in first["provenance"]["code"]["files"]
    assert ("| SR (ours) | SR (paper) | final SR (ours) | last-10 SR (ours) | policy SR (best ckpt) "
            "(ours) | policy SR (final ckpt) (ours) | OR (ours) | OR (paper) |") \
        in path.with_suffix(".md").read_text()
    assert recipe.main([*argv, "--reuse-only"]) == 0  # runs from the workers reused in-process
    assert json.loads(path.read_text())["rows"] == [ceiling, *first["rows"]]
    _tamper_code(tmp_path / "runs" / "target_stacking_smoke" / "2_blocks_dqn" / "seed0")
    assert recipe.main([*argv, "--reuse-only"]) == 0  # its code "changed": not reused
    again = json.loads(path.read_text())
    assert [row["label"] for row in again["rows"]] == [ceiling["label"], *labels[1:]]
    assert "Not run yet (no finished runs for all seeds): 2 blocks dqn." in again["notes"]


def test_stacking_recipe_judged_by_pybullet(tmp_path: Path, load_recipe) -> None:
    argv = smoke(tmp_path, "--blocks", "2", "--variants", "gdqn", "--judge", "pybullet")
    assert load_recipe("target_stacking").main(argv) == 0
    res = json.loads((tmp_path / "results" / "target_stacking.json").read_text())
    labels = [row["label"] for row in res["rows"]]
    assert labels == ["2 blocks goal-free ceiling", "2 blocks GDQN", "2 blocks, final policies judged by grid",
                      "2 blocks, final policies judged by pybullet"]
    assert res["config"]["judge"] == "pybullet" and res["extra"]["cells"]["2 gdqn"]["config"]["judge"] == "pybullet"
    assert all(0.0 <= row["ours"]["final SR"] <= 1.0 for row in res["rows"][2:])


def test_stacking_recipe_rejects_unknown_variant(tmp_path: Path, load_recipe) -> None:
    with pytest.raises(SystemExit, match="unknown variant or block count: ppo"):
        load_recipe("target_stacking").main(smoke(tmp_path, "--variants", "ppo"))


def test_width_recipe_smoke(tmp_path: Path, load_recipe) -> None:
    argv = smoke(tmp_path, "--blocks", "2", "--widths", "64,256")
    assert load_recipe("target_stacking_width").main(argv) == 0
    res = json.loads((tmp_path / "results" / "target_stacking_width.json").read_text())
    assert [row["label"] for row in res["rows"]] == [
        "2 blocks goal-free ceiling", "2 blocks GDQN+PL (2 x 64, the paper's MLP)", "2 blocks GDQN+PL+W256 (2 x 256)"]
    cells = res["extra"]["cells"]
    assert {k: c["config"]["hidden"] for k, c in cells.items()} == {"2 w64": 64, "2 w256": 256}
    assert all(c["config"]["judge"] == "pybullet" and c["config"]["reward"] == "placement" for c in cells.values())
    assert re.search(r"judged by grid and by the judge alike \(SR, OR, episodes\): \d of 2 runs\.", res["notes"])


def test_width_recipe_rejects_bad_width(tmp_path: Path, load_recipe, capsys) -> None:
    with pytest.raises(SystemExit):
        load_recipe("target_stacking_width").main(smoke(tmp_path, "--blocks", "5", "--widths", "64,0"))
    assert "error: unknown block count or width: 5, 0" in capsys.readouterr().err
