"""goalrl.agents.evaluate and ``goalrl rl eval``: a run's checkpoint on fresh episodes, of
stacking and of navigation (under its evaluation time limit)."""

from __future__ import annotations

import json
import math
import types
from pathlib import Path

import pytest
import torch
from tensordict import TensorDictBase

from goalrl.agents.config import TrainConfig
from goalrl.agents.evaluate import (
    Evaluation,
    eval_config,
    evaluate_checkpoint,
    navigation_time_limit,
    standard_error,
)
from goalrl.agents.policy import load_policy
from goalrl.cli import main
from goalrl.envs import make_env
from goalrl.envs.rollouts import NAVIGATION_OUTCOMES, first_outcomes
from goalrl.experiments.runs import fingerprint_cut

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
    with pytest.raises(ValueError, match="unknown checkpoint 'last'; choose best, final or epochN"):
        evaluate_checkpoint(unseen_run, which="last")
    with pytest.raises(ValueError, match="episodes must be >= 1, got 0"):
        evaluate_checkpoint(unseen_run, episodes=0)
    with pytest.raises(ValueError, match="unknown split 'val'; choose train or test"):
        evaluate_checkpoint(unseen_run, split="val")
    with pytest.raises(ValueError, match="--split picks the structures of stacking-unseen; this run "
                                         "trained on stacking"):
        eval_config(TrainConfig(env="stacking"), "test")
    with pytest.raises(ValueError, match=r"evaluation needs a stacking or navigation env "
                                         r"\(stacking, stacking-unseen, navigation\); this run "
                                         r"trained on other"):
        eval_config(types.SimpleNamespace(env="other"), None)
    with pytest.raises(ValueError, match="--split picks the structures of stacking-unseen; this run "
                                         "trained on navigation"):
        eval_config(TrainConfig(env="navigation"), "test")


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


# ----------------------------------------------------------------- navigation
def _cells(td: TensorDictBase) -> tuple[torch.Tensor, ...]:
    """(agent row, agent column, goal row, goal column) of each env, from the one-hot grids."""
    size = td.get("observation").shape[-1]
    agent = td.get("observation").flatten(1).argmax(1)
    goal = td.get("desired_goal").flatten(1).argmax(1)
    return agent // size, agent % size, goal // size, goal % size


def toward(td: TensorDictBase) -> TensorDictBase:
    """A shortest path: close the column gap (left 0 / right 1), then the row gap (up 2 / down 3)."""
    ar, ac, gr, gc = _cells(td)
    td.set("action", torch.where(gc < ac, 0, torch.where(gc > ac, 1, torch.where(gr < ar, 2, 3))))
    return td


def away(td: TensorDictBase) -> TensorDictBase:
    """Never nearer the goal: step away from it (or stay, at an edge); it never arrives."""
    ar, ac, gr, gc = _cells(td)
    td.set("action", torch.where(gc < ac, 1, torch.where(gc > ac, 0, torch.where(gr < ar, 3, 2))))
    return td


@pytest.fixture(scope="module")
def nav_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 5 x 5 GDQN run at the fingerprint's tiny budget (its checkpoints' config)."""
    from goalrl.agents.trainer import train

    out = tmp_path_factory.mktemp("nav") / "run"
    train(fingerprint_cut(TrainConfig(env="navigation", size=5, agent="gdqn")), out, progress=False)
    return out


def test_navigation_runs_under_a_time_limit_of_4_x_h_plus_w() -> None:
    assert navigation_time_limit(5) == 40 and navigation_time_limit(7) == 56
    assert eval_config(TrainConfig(env="navigation", size=7), None).max_episode_steps == 56
    own = TrainConfig(env="navigation", size=7, max_episode_steps=12)  # the run's own limit
    assert eval_config(own, None).max_episode_steps == 12
    assert all(navigation_time_limit(n) >= n * n for n in range(2, 9))  # a time-out loops forever
    with pytest.raises(ValueError, match="needs an env with a time limit"):
        first_outcomes(toward, make_env("navigation", size=5, batch_size=[2], seed=0))


@pytest.mark.parametrize(("policy", "want"), [(toward, "success"), (away, "truncated")])
def test_navigation_checkpoint_outcomes(nav_run: Path, monkeypatch: pytest.MonkeyPatch,
                                        policy, want: str) -> None:
    """The run's env and time limit with a scripted policy in place of the checkpoint's: a
    shortest path always succeeds; a policy that never reaches the goal gives SR 0, all
    time-outs."""
    monkeypatch.setattr("goalrl.agents.policy.load_policy", lambda run, which: policy)
    ev = evaluate_checkpoint(nav_run, episodes=64, seed=1)
    assert ev.outcomes == [want] * 64 and ev.names == NAVIGATION_OUTCOMES
    assert ev.counts() == {o: 64 * (o == want) for o in NAVIGATION_OUTCOMES}
    assert ev.success_rate == (want == "success") and ev.standard_error == 0.0


def test_navigation_detour_is_no_success() -> None:
    """A first move up, then a shortest path: where the goal is not above the start, that move
    is wasted and the goal is reached by a longer path, a detour, not a success (the paper's
    rule); where it is above, the path is a shortest one."""
    def bump_then_toward(td: TensorDictBase) -> TensorDictBase:
        td = toward(td)
        first = td.get("episode_steps").reshape(-1) == 0
        td.set("action", torch.where(first, 2, td.get("action")))
        return td

    env = make_env("navigation", size=5, batch_size=[200], seed=0, max_steps=40)
    outs = first_outcomes(bump_then_toward, env)
    assert set(outs) == {"success", "detour"}


def test_the_checkpoint_policy_rolls_the_navigation_env(nav_run: Path) -> None:
    ev = evaluate_checkpoint(nav_run, which="final", episodes=16, seed=3)
    env = make_env("navigation", size=5, batch_size=[16], seed=3, max_steps=40)
    assert ev.outcomes == first_outcomes(load_policy(nav_run, "final"), env)
    assert set(ev.counts()) == set(NAVIGATION_OUTCOMES) and sum(ev.counts().values()) == 16


def test_standard_error_is_binomial() -> None:
    assert standard_error(0.5, 100) == 0.05 and standard_error(0.0, 1000) == 0.0
    ev = Evaluation(["success", "truncated", "detour", "truncated"], NAVIGATION_OUTCOMES)
    assert ev.success_rate == 0.25 and ev.standard_error == math.sqrt(0.25 * 0.75 / 4)
