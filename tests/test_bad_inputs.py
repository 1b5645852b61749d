"""Bad input gives one line, ``goalrl: error: ...`` and exit 2, before any work, leaving nothing.

One case per input of issue 18 ("Crashes with a traceback, or a half-written result"); the
dataset cases (resume over broken scenes, two generators on one folder) are in test_dataset.py,
``Scene.load`` in test_scene.py, ``study serve`` in test_study_app.py.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from goalrl.cli import build_parser, main
from goalrl.core.recording import record_rollout
from goalrl.experiments.stability import generate_dataset

RL = ["rl", "train", "--env", "navigation", "--steps", "200", "--epochs", "2", "--n-envs", "4",
      "--no-progress"]


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    """The one stderr line of a refused command."""
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.removeprefix("goalrl: error: ").rstrip("\n")


@pytest.mark.parametrize(("extra", "message"), [
    (["--n-envs", "0"], "--n-envs must be >= 1, got 0"),
    (["--size", "0"], "--size must be >= 2, got 0"),
    (["--env", "stacking", "--blocks", "0"],
     "--blocks must be one of 2, 3, 4, 5, 6 (the target pools), got 0"),
    (["--epochs", "0"], "--epochs must be >= 1, got 0"),
    (["--gamma", "1.5"], "--gamma must be in [0.0, 1.0], got 1.5"),
    (["--record", "x.txt"], "--record x.txt: a recording file ends in .rrd"),
])
def test_rl_train_refuses_bad_flags_before_making_the_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str,
) -> None:
    out = tmp_path / "run"
    assert main([*RL, "--out", str(out), *extra]) == 2
    assert _error(capsys) == message
    assert not out.exists()


def test_rl_train_refuses_a_record_file_it_could_not_write(tmp_path: Path, capsys) -> None:
    out, rrd = tmp_path / "run", tmp_path / "nodir" / "x.rrd"
    assert main([*RL, "--out", str(out), "--record", str(rrd)]) == 2
    assert _error(capsys) == f"--record {rrd}: folder {tmp_path / 'nodir'} does not exist"
    assert not out.exists()


def test_a_run_folder_is_reused_or_replaced_only_when_asked(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main([*RL, "--out", str(out)]) == 0
    first = json.loads((out / "results.json").read_text())
    capsys.readouterr()
    assert main([*RL, "--out", str(out)]) == 2
    assert _error(capsys) == (f"--out {out} is not empty; pass --resume to reuse the run in it "
                              "or --overwrite to delete it first")
    assert main([*RL, "--out", str(out), "--resume"]) == 0  # same config: reused, not trained
    assert capsys.readouterr().out.endswith(f"reused -> {out}\n")
    assert json.loads((out / "results.json").read_text()) == first
    assert main([*RL, "--out", str(out), "--resume", "--seed", "1"]) == 2
    assert _error(capsys) == (f"--resume: {out} holds a finished run of another config (or of "
                              "changed code); pass --overwrite to replace it")
    (out / "notes.txt").write_text("mine")
    assert main([*RL, "--out", str(out), "--overwrite", "--seed", "1"]) == 0
    assert (out / "notes.txt").read_text() == "mine"  # --overwrite removes only what rl train writes
    assert json.loads((out / "results.json").read_text())["config"]["seed"] == 1


def test_overwrite_never_deletes_a_folder_that_holds_no_run(tmp_path: Path, capsys) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    assert main([*RL, "--out", str(tmp_path), "--overwrite"]) == 2
    assert _error(capsys) == (f"--overwrite: --out {tmp_path} is not empty and holds no run of "
                              "`goalrl rl train` (no goalrl-run.json); not touching it: pass a new "
                              "--out")
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_vision_train_out_checks_come_before_the_data_is_read(tmp_path: Path, capsys) -> None:
    afile, full = tmp_path / "model.txt", tmp_path / "full"
    afile.write_text("x")
    full.mkdir()
    (full / "model.pt").write_bytes(b"old")
    base = ["vision", "train", "--data", str(tmp_path / "no-data"), "--epochs", "1"]
    assert main([*base, "--out", str(afile)]) == 2
    assert _error(capsys) == f"--out {afile} exists and is not a folder"
    assert main([*base, "--out", str(full)]) == 2
    assert _error(capsys) == (f"--out {full} holds a run written before goalrl marked its run "
                              "folders (no goalrl-run.json), so goalrl leaves it alone; delete it "
                              "yourself or pass a new --out")


@pytest.fixture(scope="module")
def truncated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """(dataset with one truncated training PNG, that PNG, a run trained before it broke)."""
    data = tmp_path_factory.mktemp("bad") / "data"
    generate_dataset(data, 4, 32, seed=0, workers=1, groups=("4B-2D-Uni",), progress=False)
    run = data.parent / "run"
    assert main(["vision", "train", "--data", str(data), "--out", str(run), "--epochs", "1",
                 "--image-size", "16", "--no-progress"]) == 0
    rows = [json.loads(line) for line in (data / "images" / "metadata.jsonl").read_text().splitlines()]
    png = data / "images" / next(r["file_name"] for r in rows if r["split"] == "test")
    png.write_bytes(png.read_bytes()[: png.stat().st_size // 2])
    return data, png, run


def test_vision_train_and_eval_name_a_truncated_png(truncated, tmp_path: Path, capsys) -> None:
    data, png, run = truncated
    capsys.readouterr()
    assert main(["vision", "train", "--data", str(data), "--out", str(tmp_path / "r"),
                 "--epochs", "1", "--image-size", "16", "--no-progress"]) == 2
    message = f"{png}: not a readable image (image file is truncated)"
    assert _error(capsys) == message
    assert not (tmp_path / "r").exists()
    assert main(["vision", "eval", "--run", str(run), "--data", str(data), "--no-progress"]) == 2
    assert _error(capsys) == message


def test_vision_eval_refuses_a_record_path_first(truncated, tmp_path: Path, capsys) -> None:
    data, _, run = truncated
    rrd = tmp_path / "none" / "e.rrd"
    assert main(["vision", "eval", "--run", str(run), "--data", str(data), "--record", str(rrd),
                 "--no-progress"]) == 2
    assert _error(capsys) == f"--record {rrd}: folder {tmp_path / 'none'} does not exist"


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real RL recording (record_rollout): one successful episode of 2 steps."""
    t = 3
    obs = torch.zeros(1, t, 4, 4)
    done = torch.tensor([False, True, False]).reshape(1, t, 1)
    rollout = TensorDict({
        "observation": obs, "achieved_goal": torch.zeros(1, t, 4, 4),
        "desired_goal": torch.ones(1, t, 4, 4), "action_value": torch.rand(1, t, 2),
        "next": {"reward": torch.ones(1, t, 1), "done": done, "is_success": done.clone()},
    }, batch_size=[1, t])
    path = tmp_path_factory.mktemp("rrd") / "r.rrd"
    record_rollout(path, rollout, title="t")
    return path


def test_replay_names_what_the_recording_holds(rrd: Path, capsys) -> None:
    assert main(["replay", str(rrd), "--print"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == (
        f"{rrd}: RL test episodes (goalrl-rl): 1 episodes, 2 steps, 1 successes")


def test_replay_refuses_a_truncated_recording(rrd: Path, tmp_path: Path, capsys) -> None:
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(rrd.read_bytes()[: rrd.stat().st_size // 2])
    assert main(["replay", str(cut), "--print"]) == 2
    assert _error(capsys) == (f"{cut}: the recording is truncated (no footer: its writer stopped "
                              "before closing it)")


def test_replay_refuses_a_file_that_is_no_recording(tmp_path: Path, capsys) -> None:
    text = tmp_path / "notes.rrd"
    text.write_text("# notes\n" * 20)
    assert main(["replay", str(text), "--print"]) == 2
    assert _error(capsys) == (f"{text}: not a rerun recording (.rrd): Failed to read RRD file at "
                              f"{text}: Not an RRD file: expected FourCC header \"RRF2\", got \"# no\"")


def _flags(parser: argparse.ArgumentParser, name: str):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, p in action.choices.items():
                yield from _flags(p, f"{name} {sub}")
        elif action.option_strings and action.help != argparse.SUPPRESS and not action.required:
            yield name, parser, action


def test_every_help_shows_the_default_of_each_flag() -> None:
    missing = []
    for name, parser, action in _flags(build_parser(), "goalrl"):
        if isinstance(action, argparse._HelpAction | argparse._VersionAction
                      | argparse._StoreTrueAction) or action.default is argparse.SUPPRESS:
            continue  # switches, and aliases (another flag's help shows the shared default)
        shown = parser.formatter_class(prog=name)._get_help_string(action) or ""
        if "default" not in shown:
            missing.append(f"{name} {action.option_strings[0]}")
    assert missing == []
