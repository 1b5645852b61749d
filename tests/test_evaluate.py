"""goalrl.agents.evaluate and ``goalrl rl eval``: a run's checkpoint on fresh episodes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalrl.agents.config import TrainConfig
from goalrl.agents.evaluate import eval_config, evaluate_checkpoint
from goalrl.agents.policy import load_policy
from goalrl.cli import main
from goalrl.envs import make_env
from goalrl.envs.rollouts import first_outcomes

TINY = {"blocks": 2, "steps": 1_000, "epochs": 5, "test_steps": 100, "n_envs": 8,
        "frames_per_batch": 32, "reward": "placement", "logger": "none"}


@pytest.fixture(scope="module")
def unseen_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from goalrl.agents.trainer import train

    out = tmp_path_factory.mktemp("unseen") / "run"
    train(TrainConfig(env="stacking-unseen", extra={"split": "train"}, **TINY), out, progress=False)
    return out


def test_it_rolls_the_checkpoint_on_the_env_the_run_trained_on(unseen_run: Path) -> None:
    ev = evaluate_checkpoint(unseen_run, which="final", episodes=8, seed=3, split="test")
    env = make_env("stacking-unseen", n_blocks=2, batch_size=[8], seed=3, extra={"split": "test"})
    assert ev.outcomes == first_outcomes(load_policy(unseen_run, "final"), env)
    assert sum(ev.counts().values()) == 8
    assert ev.success_rate == ev.counts()["success"] / 8
    assert evaluate_checkpoint(unseen_run, which="final", episodes=8, seed=3, split="test") == ev


def test_split_by_picks_the_v0_or_v1_structures(unseen_run: Path, capsys) -> None:
    """A run from before the env's v1 names no split_by (it trained on the grid split):
    ``split_by="grid"`` / ``--split-by grid`` rolls it on v0's held-out structures."""
    ev = evaluate_checkpoint(unseen_run, which="final", episodes=8, seed=3, split="test",
                             split_by="grid")
    env = make_env("stacking-unseen", n_blocks=2, batch_size=[8], seed=3,
                   extra={"split": "test", "split_by": "grid"})
    assert ev.outcomes == first_outcomes(load_policy(unseen_run, "final"), env)
    cfg = eval_config(TrainConfig(env="stacking-unseen", extra={"split": "train"}), None, "grid")
    assert cfg.extra == {"split": "train", "split_by": "grid"}
    argv = ["rl", "eval", str(unseen_run), "--episodes", "8", "--seed", "3", "--split", "test",
            "--split-by", "grid", "--checkpoint", "final"]
    assert main(argv) == 0
    assert capsys.readouterr().out.startswith(
        f"success_rate {ev.success_rate:.3f} over 8 episodes (final checkpoint, test structures, "
        "split by grid): success ")
    with pytest.raises(ValueError, match="unknown split_by 'x'; choose one of shape, grid"):
        eval_config(TrainConfig(env="stacking-unseen"), None, "x")
    with pytest.raises(ValueError, match="--split-by picks the structures of stacking-unseen"):
        eval_config(TrainConfig(env="stacking"), None, "grid")


def test_bad_requests_are_refused_with_the_reason(unseen_run: Path) -> None:
    with pytest.raises(ValueError, match="unknown checkpoint 'last'; choose best or final"):
        evaluate_checkpoint(unseen_run, which="last")
    with pytest.raises(ValueError, match="episodes must be >= 1, got 0"):
        evaluate_checkpoint(unseen_run, episodes=0)
    with pytest.raises(ValueError, match="unknown split 'val'; choose train or test"):
        evaluate_checkpoint(unseen_run, split="val")
    with pytest.raises(ValueError, match="--split picks the structures of stacking-unseen; this run "
                                         "trained on stacking"):
        eval_config(TrainConfig(env="stacking"), "test")
    with pytest.raises(ValueError, match=r"evaluation needs a stacking env \(stacking, "
                                         r"stacking-unseen\); this run trained on navigation"):
        eval_config(TrainConfig(env="navigation"), None)


def test_cli_prints_and_writes_the_numbers(unseen_run: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "ev.json"
    argv = ["rl", "eval", str(unseen_run), "--episodes", "8", "--seed", "3", "--split", "test",
            "--checkpoint", "final", "--loop-guard", "--json", str(out)]
    assert main(argv) == 0
    data = json.loads(out.read_text())
    ev = evaluate_checkpoint(unseen_run, which="final", episodes=8, seed=3, split="test", guard=True)
    assert data["counts"] == ev.counts() and data["success_rate"] == ev.success_rate
    assert capsys.readouterr().out.startswith(
        f"success_rate {ev.success_rate:.3f} over 8 episodes (final checkpoint, test structures, "
        "loop guard): success ")
    assert main(["rl", "eval", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err == f"goalrl: error: no checkpoint at {tmp_path / 'none'}/policy_best.pt\n"


def test_evaluating_a_grid_run_leaves_pybullet_unloaded(tmp_path: Path) -> None:
    """The rollouts live in goalrl.envs (no robot, no engine): ``goalrl rl eval`` of a run on the
    grid backend loads no pybullet (a fresh interpreter: this one has imported it)."""
    import subprocess
    import sys

    from goalrl.agents.trainer import train

    run = tmp_path / "grid"
    train(TrainConfig(env="stacking", **TINY), run, progress=False)
    code = ("import sys\nfrom goalrl.agents.evaluate import evaluate_checkpoint\n"
            f"ev = evaluate_checkpoint({str(run)!r}, episodes=4, seed=3)\n"
            "print(len(ev.outcomes), 'pybullet' in sys.modules, 'goalrl.robot' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[1],
                          capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["4", "False", "False"]
