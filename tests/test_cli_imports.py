"""The command line builds its parser without the heavy packages: ``goalrl --help`` stays fast,
and no handler's engine or learning stack is imported before that handler runs. A fresh
interpreter, since this test process has imported them all."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "torchrl", "tensordict", "pybullet", "pymunk", "cv2", "rerun")


def test_building_the_cli_parser_imports_no_heavy_package() -> None:
    code = ("import sys\nfrom goalrl.cli import build_parser\nbuild_parser()\n"
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == ""


def test_the_results_cli_imports_no_heavy_package() -> None:
    code = ("import sys\nfrom goalrl.results import parser\nparser()\n"
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == ""
