"""The example recipe of docs/recipes.md ("Writing a recipe") is complete and runs: taken from
the page as it is, at smoke scale and under --fingerprint (twice: the same outputs)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

from goalrl.core.fingerprint import outputs

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "recipes.md"


def _example(tmp_path: Path) -> Path:
    match = re.search(r"```python\n(.*?)```", PAGE.read_text(), re.S)
    assert match, f"{PAGE} has no python example"
    path = tmp_path / "my_stacking.py"
    path.write_text(match.group(1))
    return path


def _run(script: Path, out: Path, *extra: str) -> dict:
    out.mkdir(parents=True)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    subprocess.run([sys.executable, str(script), "--scale", "smoke", "--seeds", "1",
                    "--runs", str(out / "runs"), "--results", str(out / "results"),
                    "--no-progress", *extra], check=True, env=env, cwd=out, capture_output=True)
    return json.loads((out / "results" / "my_stacking.json").read_text())


def test_the_example_recipe_is_about_60_lines(tmp_path: Path) -> None:
    assert 40 <= len(_example(tmp_path).read_text().splitlines()) <= 75


def test_the_example_recipe_runs_at_smoke_scale_and_as_a_fingerprint(tmp_path: Path) -> None:
    script = _example(tmp_path)
    smoke = _run(script, tmp_path / "smoke")
    assert [r["label"] for r in smoke["rows"]] == ["2 BLOCKS GDQN", "2 BLOCKS GDQN+DT",
                                                   "3 BLOCKS GDQN", "3 BLOCKS GDQN+DT"]
    assert smoke["rows"][0]["paper"] == {"SR": 0.72, "OR": 0.82}
    assert "fingerprint" not in smoke["config"]
    first = _run(script, tmp_path / "fp1", "--fingerprint")
    second = _run(script, tmp_path / "fp2", "--fingerprint")
    assert first["config"]["fingerprint"] is True
    assert outputs(first) == outputs(second)
    assert any(k.endswith("params_sha256") for k in outputs(first))
