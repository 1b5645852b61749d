"""Noise (issue 18 item 7): no engine banner, no colour codes off a terminal, bars end at their totals."""

from __future__ import annotations

import logging
import re
import subprocess
import sys

import pytest

from goalrl.cli import main


def test_the_pybullet_banner_is_captured_not_printed() -> None:
    code = ("import goalrl.backends.pybullet3d, goalrl.backends.pybullet_render, goalrl.robot.ik\n"
            "from goalrl.backends.engine import BANNER\nprint('banner=' + BANNER)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "build time" not in done.stderr
    assert [ln for ln in done.stdout.splitlines() if "build time" in ln] == [
        ln for ln in done.stdout.splitlines() if ln.startswith("banner=pybullet build time: ")]


def test_torchrl_log_lines_carry_no_colour_off_a_terminal() -> None:
    import torchrl  # noqa: F401  (sets up its coloured console handler)

    from goalrl.core.logs import plain_torchrl_logs

    plain_torchrl_logs()
    record = logging.LogRecord("torchrl", logging.INFO, __file__, 1, "hello", None, None)
    lines = [h.format(record) for h in logging.getLogger("torchrl").handlers]
    assert all("\x1b[" not in line for line in lines)
    assert any(line.endswith("[torchrl][INFO] hello") for line in lines)


def test_the_training_bar_ends_at_its_total(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    # 200 steps in batches of 16 (4 envs): the collector gathers 13 batches, 208 steps
    assert main(["rl", "train", "--env", "navigation", "--steps", "200", "--epochs", "2",
                 "--n-envs", "4", "--out", str(tmp_path / "run")]) == 0
    counts = re.findall(r"(\d+)/(\d+) \[", capsys.readouterr().err)
    assert counts and counts[-1] == ("208", "208")
