"""The camera study's merge: means and stds over seeds of the views recipe's files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalrl.experiments import camera_study

GROUPS = ["4B-3D-Uni", "4B-2D-NonUni"]


def _run(seed: int, own: tuple[float, float], fixed: tuple[float, float]) -> dict:
    """A views-recipe results file of two groups and two views (the fixed camera's view is the
    recipe's 'intra-group' column)."""
    rows = [{"label": g, "ours": {"e12-own": o, "intra-group": f, "majority": 50.0},
             "paper": {"intra-group": p}, "spread": {}}
            for g, o, f, p in zip(GROUPS, own, fixed, (99.2, 93.2), strict=True)]
    return {"columns": ["e12-own", "intra-group", "majority"], "rows": rows,
            "config": {"seed": seed, "groups": GROUPS, "scale": "smoke"}, "wall_time_s": 1.0,
            "extra": {"in_view": {"e12-own": dict.fromkeys(GROUPS, 1.0 - seed / 100),
                                  "e12-full": dict.fromkeys(GROUPS, 1.0)}}}


def _write(folder: Path, runs: list[dict]) -> Path:
    for run in runs:
        out = folder / f"s{run['config']['seed']}" / "stability_views.json"
        out.parent.mkdir(parents=True)
        out.write_text(json.dumps(run))
    return folder


def test_the_study_averages_each_view_over_the_seeds(tmp_path: Path) -> None:
    folder = _write(tmp_path, [_run(0, (80.0, 90.0), (70.0, 92.0)), _run(1, (84.0, 88.0), (74.0, 94.0))])
    text, merged = camera_study.study(folder)
    assert merged["views"] == ["e12-own", "intra-group"] and merged["seeds"] == [0, 1]
    assert merged["means"]["e12-own"]["4B-3D-Uni"] == pytest.approx((82.0, 8 ** 0.5))
    assert "| 4B-3D-Uni | 82.0 ± 2.8 | 72.0 ± 2.8 | 99.2 | 50.0 |" in text
    assert "| mean of groups | 85.5 ± 0.7 | 82.5 ± 2.1 | - | - |" in text  # (85, 86) and (81, 84)
    assert "e12-full (fixed camera)" in text and "e12-own (group camera, default) 1" in text
    assert "| 4B-3D-Uni | 0.990 | 1.000 |" in text  # the lowest border share over the seeds


def test_check_says_whether_the_written_study_is_current(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = _write(tmp_path, [_run(0, (80.0, 90.0), (70.0, 92.0)), _run(1, (84.0, 88.0), (74.0, 94.0))])
    args = ["--study", str(folder)]
    assert camera_study.main([*args, "--check"]) == 1
    assert camera_study.main(args) == 0 and (folder / "study.png").stat().st_size > 0
    assert camera_study.main([*args, "--check"]) == 0
    assert "study.md: current" in capsys.readouterr().out


def test_a_study_needs_seeds_of_one_design(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="no s<seed>/stability_views.json under"):
        camera_study.study(tmp_path)
    other = _run(1, (84.0, 88.0), (74.0, 94.0))
    other["config"]["groups"] = GROUPS[:1]
    _write(tmp_path, [_run(0, (80.0, 90.0), (70.0, 92.0)), other])
    with pytest.raises(SystemExit, match="ran other groups or views"):
        camera_study.study(tmp_path)
