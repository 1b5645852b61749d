"""The quickstart at smoke scale: every stage runs and the report holds its sections."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalrl.cli import main
from goalrl.core.tables import records_table
from goalrl.experiments.quickstart_report import Report, to_html


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("quickstart")
    assert main(["quickstart", "--out", str(out), "--scale", "smoke", "--no-progress"]) == 0
    return out


def test_report_has_every_stage(demo: Path) -> None:
    text = (demo / "report.md").read_text()
    for heading in ("Physics", "Tower data", "Visual stability prediction", "Target stacking"):
        assert f"## {heading}" in text


def test_report_figures_exist(demo: Path) -> None:
    for name in ("contact_sheet.png", "episode_strip.png", "vision-run/learning_curve.png"):
        assert (demo / name).stat().st_size > 1000


def test_summary_and_recording(demo: Path) -> None:
    summary = json.loads((demo / "summary.json").read_text())
    assert 0.0 <= summary["vision_accuracy"] <= 1.0
    assert 0.0 <= summary["rl_success_rate"] <= 1.0
    assert (demo / "stacking.rrd").stat().st_size > 0


def test_html_renders_tables_and_images() -> None:
    rep = Report("T")
    rep.add("S", records_table([{"a": 1, "b": 0.5}]) + "\n\n![fig](x.png)")
    page = to_html(rep.markdown(), "T")
    assert "<th>a</th>" in page and "<td>0.500</td>" in page
    assert "<img alt='fig' src='x.png'>" in page and "<h2>S</h2>" in page
