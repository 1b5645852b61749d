"""Behaviour fingerprints in the results check: in a temporary clone, a results file made by a
recipe at smoke scale is given its fingerprint; an edit that keeps the behaviour passes by replay
(and is recorded as verified), a one-ulp change of a reward fails naming the file and the first
output that differs, and a replay past its budget fails saying so."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from goalrl.core.fingerprint import digest, first_difference, leaves, outputs, replay_args
from goalrl.core.replay import entry_args
from goalrl.results import main

REPO = Path(__file__).resolve().parents[1]
RECIPE = ["recipes/target_stacking.py", "--scale", "smoke", "--blocks", "2", "--variants",
          "gdqn+or", "--seeds", "1", "--no-progress"]
RESULTS = Path("results") / "target_stacking.json"
ENV_FILE = Path("goalrl") / "envs" / "stacking.py"  # the env's own reward (TargetStackingEnv._reward)
SHAPING = "r = r + torch.sign(self.outcome_overlap - prev_overlap).unsqueeze(1).float()"


def test_outputs_leave_out_timings_paths_and_text() -> None:
    payload = {"rows": [{"label": "a", "ours": {"SR": 0.5}, "paper": {"SR": 0.7}, "spread": {}}],
               "extra": {"cells": {"x": {"wall_time_s": 3.0, "steps_per_s": 9.0, "out_dir": "/t",
                                         "history": [0.25, float("nan")], "notes": "t"}}},
               "notes": "text", "wall_time_s": 1.0}
    assert outputs(payload) == {"/extra/cells/x/history/0": 0.25,
                                "/extra/cells/x/history/1": "nan",
                                "/rows/0/label": "a", "/rows/0/ours/SR": 0.5}
    assert dict(leaves({"b": [1, {"c": 2}]})) == {"/b/0": 1, "/b/1/c": 2}


def test_first_difference_names_the_first_leaf_in_order() -> None:
    old = {"/a": 1, "/b": 0.1, "/c": 3}
    assert first_difference(old, dict(old)) is None
    assert first_difference(old, {**old, "/b": 0.2, "/c": 4}) == "/b: recorded 0.1, now 0.2"
    assert first_difference(old, {"/a": 1, "/b": 0.1}) == "/c is gone (recorded 3)"
    assert digest(old) != digest({**old, "/a": 2})


def test_changed_defaults_replay_older_files_with_the_setting_they_ran() -> None:
    """A file whose baseline predates a default's change is replayed with the old setting,
    unless its arguments name the flag; other recipes and newer baselines are untouched."""
    def entry(recipe: str, args: list[str], taken: str) -> dict:
        return {"recipe": recipe, "args": args, "baseline": {"time_utc": taken}}

    old, new = "2026-12-22T00:14:39Z", "2026-12-22T03:00:00Z"
    for name in ("", "_arch", "_checkpoint"):
        recipe = f"recipes/target_stacking_unseen{name}.py"
        assert entry_args(entry(recipe, ["--scale", "default"], old)) == [
            "--scale", "default", "--split-by", "grid"]
        assert entry_args(entry(recipe, ["--scale", "default"], new)) == ["--scale", "default"]
        assert entry_args(entry(recipe, ["--split-by=shape"], old)) == ["--split-by=shape"]
    assert entry_args(entry("recipes/target_stacking.py", ["--scale", "default"], old)) == [
        "--scale", "default", "--policy-episodes", "0"]  # its own change, not the split's
    assert entry_args(entry("recipes/stability_cam.py", ["--scale", "paper"], old)) == [
        "--scale", "paper", "--camera", "fixed"]
    baxter = "recipes/baxter_target_stacking.py"  # judged by three engines before mujoco joined
    assert entry_args(entry(baxter, [], "2026-12-22T05:00:00Z")) == [
        "--backends", "grid,pymunk,pybullet"]
    assert entry_args(entry(baxter, [], "2026-12-22T06:30:00Z")) == []
    committed = json.loads((REPO / "results" / "baxter_target_stacking.json").read_text())
    # rerun after mujoco joined (2026-12-22): replayed with its own arguments, all four engines
    assert entry_args(committed["fingerprint"]) == committed["fingerprint"]["args"]
    assert "--backends" not in entry_args(committed["fingerprint"])
    for name in ("", "_arch", "_checkpoint"):  # the committed files: made with the grid split
        data = json.loads((REPO / "results" / f"target_stacking_unseen{name}.json").read_text())
        assert entry_args(data["fingerprint"])[-2:] == ["--split-by", "grid"]


def test_replay_args_drop_the_flags_a_replay_sets_itself() -> None:
    argv = ["recipes/x.py", "--scale", "paper", "--workers", "2", "--reuse", "--data", "d",
            "--results=/tmp/r", "--no-progress", "--blocks", "4"]
    assert replay_args(argv) == ["--scale", "paper", "--blocks", "4"]


@pytest.mark.parametrize(("recipe", "taken", "args", "added"), [
    ("recipes/gridworld_navigation.py", "2026-12-22T00:11:29Z", ["--seeds", "3"], True),
    ("recipes/target_stacking.py", "2026-12-22T00:14:10Z", [], True),
    ("recipes/target_stacking_width.py", "2026-12-22T00:15:24Z", [], True),
    ("recipes/baxter_target_stacking.py", "2026-12-22T00:11:24Z", [], True),
    ("recipes/gridworld_navigation.py", "2026-12-22T03:00:00Z", [], False),  # recorded with it
    ("recipes/target_stacking.py", "2026-12-22T00:14:10Z", ["--policy-episodes=9"], False),
    ("recipes/target_stacking_unseen.py", "2026-12-22T00:14:39Z", [], False),  # no such flag
])
def test_rl_files_before_the_policy_sr_replay_without_it(recipe: str, taken: str, args: list[str],
                                                           added: bool) -> None:
    from goalrl.core.replay import entry_args

    entry = {"recipe": recipe, "args": args, "baseline": {"time_utc": taken}}
    got = [a for a in entry_args(entry)  # without the unseen split's and Baxter's engines
           if a not in ("--split-by", "grid", "--backends", "grid,pymunk,pybullet")]
    assert got == [*args, *(["--policy-episodes", "0"] if added else [])]


@pytest.fixture(scope="module")
def clone(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the checkout's code with one results file and its fingerprint baseline."""
    root = tmp_path_factory.mktemp("clone")
    for part in ("goalrl", "recipes"):
        shutil.copytree(REPO / part, root / part, ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(root)}
    subprocess.run([sys.executable, *RECIPE, "--runs", str(root / "runs")], cwd=root, env=env,
                   check=True, capture_output=True)
    assert main(["--record-fingerprint", str(RESULTS), "--root", str(root)]) == 0
    return root


def _copy(clone: Path, tmp_path: Path) -> Path:
    root = tmp_path / "repo"
    shutil.copytree(clone, root, ignore=shutil.ignore_patterns("__pycache__", "runs"))
    return root


def _check(root: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str]:
    code = main(["--check", "--root", str(root), *extra])
    return code, capsys.readouterr().out


def test_a_behaviour_preserving_edit_passes_by_replay(clone: Path, tmp_path: Path, capsys) -> None:
    root = _copy(clone, tmp_path)
    capsys.readouterr()
    path = root / ENV_FILE
    text = path.read_text()
    head, rest = text.split("    def _reward(", 1)
    body, tail = rest.split("    # ---", 1)
    renamed = head + "    def _reward(" + re.sub(r"\br\b", "score", body) + "    # ---" + tail
    assert renamed != text and "score = success.to(torch.float32)" in renamed
    path.write_text(renamed)
    code, out = _check(root, capsys, "--no-replay")
    assert code == 1 and "not replayed (--no-replay)" in out
    code, out = _check(root, capsys)
    assert code == 0, out
    assert "replayed in" in out and "recorded as verified" in out
    assert "1 verified (1 by replay)" in out
    verified = json.loads((root / RESULTS).read_text())["fingerprint"]["verified"]
    assert verified["files"][ENV_FILE.as_posix()] is not None
    code, out = _check(root, capsys, "--no-replay")  # the verified record makes it fast again
    assert code == 0 and "verified by replay" in out


def test_a_one_ulp_reward_change_fails_naming_the_file(clone: Path, tmp_path: Path, capsys) -> None:
    root = _copy(clone, tmp_path)
    capsys.readouterr()
    path = root / ENV_FILE
    text = path.read_text()
    assert SHAPING in text
    # 1.0000001 is the float32 after 1.0: the overlap shaping term's +-1 moved by one ulp
    path.write_text(text.replace(SHAPING, SHAPING + " * 1.0000001"))
    code, out = _check(root, capsys)
    assert code == 1
    assert (f"FAIL {root / RESULTS}: behaviour changed: the fingerprint replay differs at /"
            in out), out


def test_a_replay_over_its_budget_fails_saying_so(clone: Path, tmp_path: Path, capsys) -> None:
    root = _copy(clone, tmp_path)
    capsys.readouterr()
    code, out = _check(root, capsys, "--replay-all", "--budget", "0.5")
    assert code == 1
    assert f"FAIL {root / RESULTS}: the fingerprint replay ran past its 0.5 s budget" in out


def test_a_fingerprint_is_recorded_once(clone: Path, capsys) -> None:
    capsys.readouterr()
    assert main(["--record-fingerprint", str(RESULTS), "--root", str(clone)]) == 1
    assert "has a fingerprint already" in capsys.readouterr().out


def test_the_check_replays_from_the_default_root(clone: Path, tmp_path: Path, capsys,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Run from the checkout with no --root (how make and CI call it): the replay still finds
    the recipe, though it runs in a temporary folder of its own."""
    root = _copy(clone, tmp_path)
    monkeypatch.chdir(root)
    capsys.readouterr()
    assert main(["--check", "--replay-all"]) == 0, capsys.readouterr().out
    assert "1 verified (1 by replay)" in capsys.readouterr().out
