"""Bounded sizes (issue 36): every size that allocates has an upper bound, said in ``--help`` and
checked before anything is written (no run folder, no ``metrics/``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_study import make_study

from goalrl.agents.config import TrainConfig, replay_bytes
from goalrl.cli import build_parser, main

RL = ["rl", "train", "--env", "navigation", "--epochs", "2", "--n-envs", "4", "--no-progress"]


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.removeprefix("goalrl: error: ").rstrip("\n")


def _help(*command: str) -> str:
    parser = build_parser()
    sub = parser
    for name in command:
        sub = next(a for a in sub._actions if a.dest.endswith("command")).choices[name]  # type: ignore[union-attr]
    return " ".join(sub.format_help().split())


@pytest.mark.parametrize(("extra", "message"), [
    (["--size", "100000"], "--size must be <= 64, got 100000"),
    (["--steps", "99999999999999"],
     "--steps 99999999999999 implies a replay memory of 999999999999990 transitions, which would "
     "take 4.38e+08 GiB; at most 36552913 transitions (16 GiB) fit: lower --steps or set "
     "--buffer-size"),
    (["--buffer-size", "999999999"],
     "--buffer-size 999999999 would take 438 GiB; at most 36552913 transitions (16 GiB) fit: "
     "lower --buffer-size"),
])
def test_rl_train_refuses_sizes_that_do_not_fit_before_writing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str,
) -> None:
    out = tmp_path / "run"
    assert main([*RL, "--out", str(out), *extra]) == 2
    assert _error(capsys) == message
    assert list(tmp_path.iterdir()) == []  # no run folder, no metrics/


def test_the_paper_schedules_fit_the_replay_bound() -> None:
    for cfg in (TrainConfig(env="navigation", size=7), TrainConfig(env="stacking", blocks=4),
                TrainConfig(env="navigation", size=64)):
        cfg.validate()
        assert replay_bytes(cfg) < 1 << 30


def test_rl_train_help_says_the_bounds() -> None:
    text = _help("rl", "train")
    assert "at most 64: a 64 x 64 grid's replay memory is ~1 GB" in text
    assert "must fit in 16 GiB" in text


def test_rl_eval_refuses_a_billion_episodes_before_reading_the_run(tmp_path: Path, capsys) -> None:
    assert main(["rl", "eval", str(tmp_path / "no-run"), "--episodes", "1000000000"]) == 2
    assert _error(capsys) == ("--episodes must be <= 100000 (one env each, rolled as one batch), "
                              "got 1000000000")
    assert "at most 100000: about 4 KB each" in _help("rl", "eval")


@pytest.fixture
def data(tmp_path: Path) -> Path:
    make_study(tmp_path)
    return tmp_path / "data"


@pytest.mark.parametrize(("extra", "message"), [
    (["--image-size", "100000"], "image_size must be <= 800 px (the largest render), got 100000"),
    (["--max-shift", "-1"], "max_shift must be >= 0, got -1"),
])
def test_vision_train_refuses_bad_sizes_before_writing(tmp_path: Path, data: Path, capsys,
                                                       extra: list[str], message: str) -> None:
    out = tmp_path / "run"
    assert main(["vision", "train", "--data", str(data), "--out", str(out), "--no-progress",
                 *extra]) == 2
    assert _error(capsys) == message
    assert not out.exists()


def test_vision_train_refuses_splits_that_do_not_fit_in_memory(
    tmp_path: Path, data: Path, capsys, monkeypatch: pytest.MonkeyPatch,
) -> None:
    import goalrl.vision.data as vdata

    monkeypatch.setattr(vdata, "MAX_SPLIT_BYTES", 1 << 20)  # 1 MiB stands in for 16 GiB
    out = tmp_path / "run"
    n = len(vdata.split_rows(data, "train", None)) + len(vdata.split_rows(data, "test", None))
    assert main(["vision", "train", "--data", str(data), "--out", str(out), "--image-size", "800",
                 "--no-progress"]) == 2
    assert _error(capsys) == (f"--image-size 800: the {n} train and test images would take "
                              f"{n * 3 * 800 * 800 / (1 << 30):.3g} GiB in memory, more than 0.000977 "
                              "GiB; lower --image-size or --train-per-group")
    assert not out.exists()
    assert "16 to 800, the largest render" in _help("vision", "train")
