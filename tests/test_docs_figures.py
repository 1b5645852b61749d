"""Every figure in docs/ is named in docs/figures.json with the command that redraws it (issue 18)."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = json.loads((ROOT / "docs" / "figures.json").read_text())


def test_every_docs_image_has_a_command() -> None:
    images = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*.png"))
    assert images == sorted(FIGURES), "docs/figures.json must list exactly the images under docs/"


def test_every_referenced_image_exists_and_is_listed() -> None:
    for md in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for ref in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", md.read_text()):
            path = (md.parent / ref).resolve().relative_to(ROOT)
            assert (ROOT / path).is_file(), f"{md.name}: {ref} is missing"
            if path.parts[0] == "docs":
                assert str(path) in FIGURES, f"{md.name}: {ref} has no command in docs/figures.json"


def test_each_figure_command_parses() -> None:
    """Each step of a figure's command (steps joined by ``&&``): a script of the repo, or the
    ``goalrl`` CLI, that exists and takes every flag the step gives it."""
    for command in set(FIGURES.values()):
        for step in command.split("&&"):
            words = shlex.split(step)
            if words[0].endswith("goalrl"):  # goalrl SUBCOMMAND... [RUN] --flags
                sub = [w for w in words[1:3] if not w.startswith("-") and "/" not in w]
                help_cmd, flags, what = [sys.executable, "-m", "goalrl.cli", *sub, "--help"], words[1:], words[0]
            else:
                script = words[1]
                assert (ROOT / script).is_file(), script
                help_cmd, flags, what = [sys.executable, script, "--help"], words[2:], script
            out = subprocess.run(help_cmd, cwd=ROOT, capture_output=True, text=True, timeout=120,
                                 check=True).stdout
            for flag in (w for w in flags if w.startswith("--")):
                assert flag in out, f"{what} has no {flag}"
