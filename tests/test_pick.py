"""``rl train --keep-every`` and goalrl.agents.pick / ``goalrl rl pick``: every kept checkpoint
rolled on validation episodes, the highest picked, the pick tested on other episodes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from goalrl.agents.config import TrainConfig
from goalrl.agents.evaluate import evaluate_checkpoint
from goalrl.agents.pick import (
    VALIDATION_SEED,
    QEnsemble,
    checkpoint_epochs,
    evaluate_ensemble,
    evaluate_pick,
    pick_checkpoint,
    run_checkpoints,
)
from goalrl.agents.policy import checkpoint_path, kept_checkpoints, load_policy, read_checkpoint
from goalrl.agents.trainer import params_sha256, train
from goalrl.cli import main

TINY = {"blocks": 2, "steps": 1_000, "epochs": 4, "test_steps": 100, "n_envs": 8,
        "frames_per_batch": 32, "reward": "placement", "logger": "none"}


@pytest.fixture(scope="module")
def kept_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("keep") / "run"
    train(TrainConfig(env="stacking", **TINY), out, progress=False, keep_every=2)
    return out


def test_keep_every_keeps_every_kth_epoch_and_trains_the_same(kept_run: Path, tmp_path: Path) -> None:
    assert kept_checkpoints(kept_run) == ["epoch1", "epoch3"]
    assert sorted(p.name for p in (kept_run / "checkpoints").iterdir()) == [
        "policy_epoch001.pt", "policy_epoch003.pt"]
    _, last = read_checkpoint(kept_run, "epoch3")
    _, final = read_checkpoint(kept_run, "final")
    assert last["epoch"] == final["epoch"] == 3
    assert all(torch.equal(last["state_dict"][k], v) for k, v in final["state_dict"].items())
    plain = train(TrainConfig(env="stacking", **TINY), tmp_path / "plain", progress=False)
    assert plain["params_sha256"] == params_sha256(load_policy(kept_run, "final"))
    assert not (tmp_path / "plain" / "checkpoints").exists()


def test_checkpoint_names_are_checked() -> None:
    assert checkpoint_path("r", "epoch7") == Path("r/checkpoints/policy_epoch007.pt")
    with pytest.raises(ValueError, match="unknown checkpoint 'epoch'; choose best, final or epochN"):
        checkpoint_path("r", "epoch")
    with pytest.raises(ValueError, match="keep_every must be >= 0"):
        train(TrainConfig(env="stacking", **TINY), "unused", progress=False, keep_every=-1)


def test_the_pick_is_the_highest_validation_sr_and_is_tested_elsewhere(kept_run: Path) -> None:
    pick = pick_checkpoint(kept_run, episodes=40)
    assert list(pick.validation) == run_checkpoints(kept_run) == ["best", "final", "epoch1", "epoch3"]
    rates = pick.rates()
    assert rates[pick.picked] == max(rates.values())
    assert list(rates).index(pick.picked) == min(i for i, r in enumerate(rates.values())
                                                 if r == max(rates.values()))
    assert rates["final"] == rates["epoch3"]  # the same weights
    ev = evaluate_checkpoint(kept_run, which="epoch1", episodes=40, seed=VALIDATION_SEED)
    assert pick.validation["epoch1"] == ev
    test = evaluate_pick(kept_run, pick, episodes=30)
    assert test == evaluate_checkpoint(kept_run, which=pick.picked, episodes=30)
    with pytest.raises(ValueError, match="the test seed 20000 is the validation seed"):
        evaluate_pick(kept_run, pick, seed=VALIDATION_SEED)


def test_a_folder_without_checkpoints_is_refused(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no checkpoint in"):
        run_checkpoints(tmp_path)


def test_rl_pick_prints_writes_and_refuses(kept_run: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "pick.json"
    assert main(["rl", "pick", str(kept_run), "--episodes", "20", "--test-episodes", "30",
                 "--json", str(out), "--plot", str(tmp_path / "pick.png"), "--no-progress",
                 "--ensemble", "2"]) == 0
    text = capsys.readouterr().out
    payload = json.loads(out.read_text())
    assert set(payload["validation"]["success_rate"]) == {"best", "final", "epoch1", "epoch3"}
    assert f"picked {payload['picked']}" in text and "over 30 fresh episodes (seed 10000)" in text
    assert payload["test"]["counts"] == evaluate_checkpoint(
        kept_run, which=payload["picked"], episodes=30).counts()
    assert (tmp_path / "pick.png").read_bytes()[:4] == b"\x89PNG"
    members = payload["ensemble"]["members"]
    assert len(members) == 2 and f"ensemble of 2 ({', '.join(members)})" in text
    assert payload["ensemble"]["test"]["counts"] == evaluate_ensemble(
        kept_run, members, episodes=30).counts()
    assert main(["rl", "pick", str(kept_run), "--test-seed", "20000"]) == 2
    assert "--test-seed 20000 is the validation --seed" in capsys.readouterr().err
    assert main(["rl", "eval", str(kept_run), "--checkpoint", "epoch3", "--episodes", "5"]) == 0
    assert "(epoch3 checkpoint)" in capsys.readouterr().out


def test_rl_train_refuses_a_negative_keep_every(tmp_path: Path, capsys) -> None:
    assert main(["rl", "train", "--env", "stacking", "--keep-every", "-1", "--out",
                 str(tmp_path / "run")]) == 2
    assert "--keep-every must be >= 0 (0: best and final only), got -1" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_an_ensemble_of_one_acts_as_its_checkpoint(kept_run: Path) -> None:
    assert evaluate_ensemble(kept_run, ["epoch1"], episodes=30, seed=5) == evaluate_checkpoint(
        kept_run, which="epoch1", episodes=30, seed=5)
    with pytest.raises(ValueError, match="an ensemble needs at least one actor"):
        QEnsemble([])


def test_the_ensemble_acts_on_the_mean_q_values(kept_run: Path) -> None:
    from goalrl.envs import make_env

    actors = [load_policy(kept_run, n) for n in ("epoch1", "epoch3")]
    td = make_env("stacking", n_blocks=2, batch_size=[16], seed=4).reset()
    mean = (actors[0](td.clone()).get("action_value") + actors[1](td.clone()).get("action_value")) / 2
    out = QEnsemble(actors)(td.clone())
    assert torch.allclose(out.get("action_value"), mean)
    assert torch.equal(out.get("action"), mean.argmax(-1))


def test_top_keeps_one_checkpoint_per_epoch(kept_run: Path) -> None:
    pick = pick_checkpoint(kept_run, episodes=40)
    epochs = checkpoint_epochs(kept_run, pick.validation)
    assert epochs["final"] == epochs["epoch3"] == 3
    top = pick.top(4, epochs)
    assert len({epochs[n] for n in top}) == len(top) == len(set(epochs.values()))
    assert top[0] == pick.picked
