"""The command lines build their parsers without the heavy packages: ``goalrl --help`` stays fast,
and no handler's engine or learning stack is imported before that handler runs. A fresh
interpreter, since this test process has imported them all."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "torchrl", "tensordict", "pybullet", "pymunk", "mujoco", "cv2", "rerun")


@pytest.mark.parametrize("build", ["from goalrl.cli import build_parser as make",
                                   "from goalrl.results import parser as make"])
def test_building_a_cli_parser_imports_no_heavy_package(build: str) -> None:
    code = (f"import sys\n{build}\nmake()\n"
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == ""
