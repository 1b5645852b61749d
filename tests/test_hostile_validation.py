"""Validation before writing (issue 36): a bad ``data generate`` or ``data view`` flag is refused in
one line before any file is written, so the corrected command then runs in the same ``--out``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalrl.cli import main

GENERATE = ["data", "generate", "--groups", "4B-2D-Uni", "--per-group", "2", "--image-size", "32",
            "--workers", "1", "--no-progress"]


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.removeprefix("goalrl: error: ").rstrip("\n")


@pytest.mark.parametrize(("extra", "message"), [
    (["--seconds", "-1"], "--seconds must be a number in (0, 600.0], got -1.0"),
    (["--seconds", "nan"], "--seconds must be a number in (0, 600.0], got nan"),
    (["--seconds", "inf"], "--seconds must be a number in (0, 600.0], got inf"),
    (["--hz", "0"], "--hz must be a positive integer (at most 100000), got 0"),
    (["--max-attempts", "0"], "--max-attempts must be a positive integer (at most 1000000), got 0"),
    (["--max-attempts", "-3"], "--max-attempts must be a positive integer (at most 1000000), got -3"),
])
def test_data_generate_refuses_before_writing_metadata(tmp_path: Path, capsys, extra: list[str],
                                                       message: str) -> None:
    out = tmp_path / "ds"
    assert main([*GENERATE, "--out", str(out), *extra]) == 2
    assert _error(capsys) == message
    assert not out.exists()


def test_the_corrected_command_then_runs_in_the_same_folder(tmp_path: Path, capsys) -> None:
    out = tmp_path / "ds"
    assert main([*GENERATE, "--out", str(out), "--seconds", "-1"]) == 2
    capsys.readouterr()
    assert main([*GENERATE, "--out", str(out), "--seconds", "0.5"]) == 0
    assert json.loads((out / "metadata.json").read_text())["config"]["seconds"] == 0.5


@pytest.mark.parametrize("workers", ["0", "-4"])
def test_data_view_refuses_no_workers(tmp_path: Path, capsys, workers: str) -> None:
    (tmp_path / "src").mkdir()
    out = tmp_path / "view"
    assert main(["data", "view", str(tmp_path / "src"), "--out", str(out), "--workers", workers,
                 "--no-progress"]) == 2
    assert _error(capsys) == f"--workers must be an integer from 1 to 4096, got {workers}"
    assert not out.exists()
