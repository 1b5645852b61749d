"""Checkpoints are data (issue 36): a planted pickle, a truncated or garbage file is one line, exit 2,
through every command that loads a checkpoint, and nothing in the file runs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch
from test_study import make_study

from goalrl.agents.evaluate import checkpoint_config
from goalrl.agents.networks import make_qvalue_actor
from goalrl.agents.policy import load_policy, save_checkpoint
from goalrl.cli import main
from goalrl.core.checkpoints import CheckpointError, load_checkpoint, plain
from goalrl.core.folders import write_marker
from goalrl.vision.predict import load_model
from goalrl.vision.train import TrainConfig, save_run


class Payload:
    """What a hostile checkpoint holds: unpickling it runs a shell command."""

    def __init__(self, flag: Path) -> None:
        self.flag = flag

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (os.system, (f"touch {self.flag}",))


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.removeprefix("goalrl: error: ").rstrip("\n")


PLANTED = ("it holds a pickled posix.system, which could run code; goalrl loads tensors and "
           "plain values only")


def _plant(path: Path, flag: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"config": Payload(flag), "state_dict": {}}, path)


def _truncated(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": {"w": torch.zeros(64)}, "config": {}}, path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


BAD_FILES = {  # name -> (writer, the reason in the message)
    "truncated": (_truncated, "truncated or corrupt: RuntimeError"),
    "garbage": (lambda p: p.write_text("hello world\n"), "truncated or corrupt: KeyError"),
    "empty": (lambda p: p.write_bytes(b""), "truncated or corrupt: EOFError"),
    "a list": (lambda p: torch.save([1, 2], p), "it holds a list, not a dict"),
    "no state_dict": (lambda p: torch.save({"config": {}, "grid_shape": [2], "n_actions": 1}, p),
                      "no 'state_dict' in it"),
}


def test_a_planted_pickle_is_refused_and_never_runs(tmp_path: Path) -> None:
    flag = tmp_path / "ran"
    _plant(tmp_path / "x.pt", flag)
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(tmp_path / "x.pt")
    assert str(exc.value) == f"{tmp_path / 'x.pt'}: not a goalrl checkpoint ({PLANTED})"
    assert not flag.exists()


def test_rl_eval_refuses_a_planted_policy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run, flag = tmp_path / "run", tmp_path / "ran"
    _plant(run / "policy_best.pt", flag)
    assert main(["rl", "eval", str(run), "--episodes", "2"]) == 2
    assert _error(capsys) == f"{run / 'policy_best.pt'}: not a goalrl checkpoint ({PLANTED})"
    assert not flag.exists()
    assert sorted(p.name for p in run.iterdir()) == ["policy_best.pt"]


def test_vision_eval_refuses_a_planted_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run, flag = tmp_path / "run", tmp_path / "ran"
    _plant(run / "model.pt", flag)
    assert main(["vision", "eval", "--run", str(run), "--data", str(tmp_path / "data"),
                 "--no-progress"]) == 2
    assert _error(capsys) == f"{run / 'model.pt'}: not a goalrl checkpoint ({PLANTED})"
    assert not flag.exists()
    assert sorted(p.name for p in run.iterdir()) == ["model.pt"]


def test_vision_train_resume_refuses_a_planted_model(tmp_path: Path, capsys) -> None:
    """``--resume`` of a finished run of the same config evaluates its model.pt: refused too."""
    data, run, flag = tmp_path / "data", tmp_path / "run", tmp_path / "ran"
    make_study(tmp_path)  # a small dataset in tmp_path/data
    cfg = TrainConfig(data=str(data), out=str(run), epochs=1, image_size=16, progress=False)
    run.mkdir()
    write_marker(run, "vision train")  # a shared run folder carries its marker too
    (run / "config.json").write_text(__import__("json").dumps(plain(cfg)))
    _plant(run / "model.pt", flag)
    assert main(["vision", "train", "--data", str(data), "--out", str(run), "--epochs", "1",
                 "--image-size", "16", "--no-progress", "--resume"]) == 2
    assert _error(capsys) == f"{run / 'model.pt'}: not a goalrl checkpoint ({PLANTED})"
    assert not flag.exists()


def test_study_report_refuses_a_planted_model(tmp_path: Path, capsys) -> None:
    study = make_study(tmp_path)
    item = study.next("alice")
    study.rate({"subject": "alice", "image_id": item["image_id"], "rating": 5})
    run, flag, out = tmp_path / "run", tmp_path / "ran", tmp_path / "report"
    _plant(run / "model.pt", flag)
    assert main(["study", "report", "--db", str(tmp_path / "study.sqlite"), "--data",
                 str(tmp_path / "data"), "--run", str(run), "--out", str(out)]) == 2
    assert _error(capsys) == f"{run / 'model.pt'}: not a goalrl checkpoint ({PLANTED})"
    assert not flag.exists() and not out.exists()


@pytest.mark.parametrize("kind", list(BAD_FILES))
def test_bad_checkpoint_files_are_one_line(tmp_path: Path, capsys, kind: str) -> None:
    write, why = BAD_FILES[kind]
    for name, command in (("policy_best.pt", ["rl", "eval"]), ("model.pt", None)):
        run = tmp_path / name.split(".")[0]
        run.mkdir()
        write(run / name)
        argv = ([*command, str(run)] if command else
                ["vision", "eval", "--run", str(run), "--data", str(tmp_path), "--no-progress"])
        assert main(argv) == 2
        assert _error(capsys) == f"{run / name}: not a goalrl checkpoint ({why})"
        assert sorted(p.name for p in run.iterdir()) == [name]


def test_a_checkpoint_whose_config_is_garbage_is_one_line(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"config": {"model": "vgg", "masks": False, "image_size": "x"}, "state_dict": {}},
               run / "model.pt")
    assert main(["vision", "eval", "--run", str(run), "--data", str(tmp_path)]) == 2
    assert _error(capsys) == (f"{run / 'model.pt'}: not a goalrl checkpoint (config['image_size'] "
                              "is a str, expected int)")
    torch.save({"config": {"model": "vgg", "masks": False, "image_size": 32},
                "state_dict": {"nope": torch.zeros(1)}}, run / "model.pt")
    assert main(["vision", "eval", "--run", str(run), "--data", str(tmp_path)]) == 2
    assert _error(capsys) == (f"{run / 'model.pt'}: not a goalrl checkpoint (its config or "
                              "state_dict does not make a 'vgg' model: RuntimeError)")


def test_checkpoints_written_by_goalrl_load_as_data(tmp_path: Path) -> None:
    """What the savers write (and wrote before: the same dicts) loads with ``weights_only=True``."""
    from goalrl.agents.config import TrainConfig as RLConfig
    from goalrl.vision.models import make_model

    cfg = RLConfig(env="navigation", size=5)
    actor = make_qvalue_actor((5, 5), 4, use_goal=True, arch=cfg.arch, hidden=cfg.hidden)
    save_checkpoint(tmp_path / "policy_best.pt", actor, config=cfg.to_dict(), grid_shape=(5, 5),
                    n_actions=4, epoch=0)
    payload = torch.load(tmp_path / "policy_best.pt", weights_only=True)
    assert payload["config"] == cfg.to_dict()
    loaded = load_policy(tmp_path)
    for a, b in zip(loaded.state_dict().values(), actor.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert checkpoint_config(tmp_path) == cfg

    import numpy as np

    vcfg = TrainConfig(data="d", out=str(tmp_path / "v"), image_size=16, progress=False)
    model = make_model(vcfg.model, in_channels=3)
    history = [{"epoch": 1, "train_loss": np.float64(0.5)}]  # json writes it; torch pickles numpy
    save_run(tmp_path / "v", model, vcfg, history, n_train=3)
    ckpt = torch.load(tmp_path / "v" / "model.pt", weights_only=True)
    assert ckpt["history"] == [{"epoch": 1, "train_loss": 0.5}]
    assert type(ckpt["history"][0]["train_loss"]) is float
    assert load_model(tmp_path / "v").image_size == 16


def test_plain_refuses_objects_it_cannot_store() -> None:
    import numpy as np

    assert plain({"a": np.float32(0.5), "b": np.arange(2), "c": (1, Path("x"))}) == {
        "a": 0.5, "b": [0, 1], "c": (1, "x")}
    with pytest.raises(TypeError, match=r"checkpoint\['f'\]: a function is not a tensor"):
        plain({"f": lambda: 0})
