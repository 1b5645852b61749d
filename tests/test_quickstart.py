"""The quickstart at smoke scale: what each stage reports is what its artifacts hold, the engines
agree on the physics, every linked figure is a real image, and the same seed gives the same run."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from PIL import Image

from goalrl.cli import main
from goalrl.core.recording import RL_APP, summarize_recording
from goalrl.core.tables import records_table
from goalrl.experiments.quickstart.report import Report, to_html

STAGES = ("Physics", "Tower data", "Visual stability prediction", "Target stacking")


def _run(out: Path) -> Path:
    assert main(["quickstart", "--out", str(out), "--scale", "smoke", "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _run(tmp_path_factory.mktemp("quickstart"))


def _section(text: str, heading: str) -> str:
    start = text.index(f"## {heading}")
    end = text.find("\n## ", start + 1)
    return text[start: end if end > 0 else None]


def _table(section: str) -> list[dict[str, str]]:
    lines = [ln for ln in section.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    return [dict(zip(header, (c.strip() for c in ln.strip("|").split("|")), strict=True))
            for ln in lines[2:]]


def test_the_engines_agree_on_every_physics_label(demo: Path) -> None:
    rows = _table(_section((demo / "report.md").read_text(), "Physics"))
    labels: dict[str, set[str]] = {}
    for row in rows:
        labels.setdefault(row["tower"], set()).add(row["stable"])
    assert {r["backend"] for r in rows} == {"grid", "pymunk", "pybullet"}
    assert labels == {"centred column": {"True"}, "top block past edge": {"False"},
                      "top block inside edge": {"True"}}


def test_the_tower_data_is_balanced_and_split_in_half(demo: Path) -> None:
    rows = _table(_section((demo / "report.md").read_text(), "Tower data"))
    assert [(r["group"], r["scenes"], r["stable"], r["train"]) for r in rows] == [
        ("4B-2D-Uni", "8", "4", "4")]
    index = (demo / "towers" / "images" / "metadata.jsonl").read_text().splitlines()
    assert len(index) == 8


def test_reported_numbers_are_the_artifacts_numbers(demo: Path) -> None:
    text = (demo / "report.md").read_text()
    summary = json.loads((demo / "summary.json").read_text())
    vision = json.loads((demo / "vision-run" / "eval.json").read_text())
    rl = json.loads((demo / "rl-run" / "results.json").read_text())
    assert summary["vision_accuracy"] == vision["accuracy"]
    assert summary["rl_success_rate"] == rl["success_rate"]
    assert f"Test accuracy **{vision['accuracy']:.3f}**" in _section(text, "Visual stability prediction")
    assert f"best test success rate **{rl['success_rate']:.3f}**" in _section(text, "Target stacking")
    recording = summarize_recording(demo / "stacking.rrd")
    assert recording["app"] == RL_APP and recording["episodes"] >= 1
    assert f"goalrl replay {demo / 'stacking.rrd'}" in text


def test_every_figure_the_report_links_is_a_real_image(demo: Path) -> None:
    text = (demo / "report.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert {"contact_sheet.png", "vision-run/learning_curve.png", "cam_examples.png",
            "rl-run/learning_curve.png", "episode_strip.png"} <= set(links)
    for link in links:
        with Image.open(demo / link) as img:
            img.load()  # decodes in full (a truncated or empty file raises)
            assert img.format == "PNG" and min(img.size) >= 64, link
    page = (demo / "report.html").read_text()
    assert all(f"src='{link}'" in page for link in links)
    assert all(f"<h2>{h}" in page for h in STAGES)


def test_same_seed_same_numbers(demo: Path, tmp_path: Path) -> None:
    again = _run(tmp_path / "again")
    strip = ("wall_time_s",)
    a, b = (json.loads((d / "summary.json").read_text()) for d in (demo, again))
    assert {k: v for k, v in a.items() if k not in strip} == {k: v for k, v in b.items() if k not in strip}
    for name in ("rl-run/results.json",):
        ha, hb = (json.loads((d / name).read_text())["history"] for d in (demo, again))
        assert [r["success_rate"] for r in ha] == [r["success_rate"] for r in hb]
        assert [r["loss"] for r in ha] == [r["loss"] for r in hb]
    ea, eb = (json.loads((d / "vision-run" / "eval.json").read_text()) for d in (demo, again))
    assert ea["accuracy_per_group"] == eb["accuracy_per_group"]


def test_html_renders_tables_and_images() -> None:
    rep = Report("T")
    rep.add("S", records_table([{"a": 1, "b": 0.5}]) + "\n\n![fig](x.png)")
    page = to_html(rep.markdown(), "T")
    assert "<th>a</th>" in page and "<td>0.500</td>" in page
    assert "<img alt='fig' src='x.png'>" in page and "<h2>S</h2>" in page
