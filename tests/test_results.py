"""Results files: JSON + markdown with the paper beside ours; README section regenerated."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalrl.core.results import (
    README_BEGIN,
    README_END,
    Row,
    markdown,
    update_readme,
    write_results,
)


def test_markdown_puts_paper_beside_ours() -> None:
    text = markdown([Row("2 blocks", {"SR": 0.9}, {"SR": 0.78}, {"SR": 0.01})], title="T")
    assert "| SR (ours) | SR (paper) |" in text
    assert "| 2 blocks | 0.900 ± 0.010 | 0.780 |" in text


def test_missing_paper_value_is_a_dash() -> None:
    text = markdown([Row("HER", {"SR": 1.0})], title="T")
    assert "| HER | 1.000 | - |" in text


def test_write_results_stores_provenance(tmp_path: Path) -> None:
    js, md = write_results("x", [Row("a", {"acc": 93.5}, {"acc": 93.0})], title="X",
                           config={"seed": 1}, wall_time_s=1.234, out_dir=tmp_path)
    data = json.loads(js.read_text())
    assert data["config"] == {"seed": 1}
    assert data["provenance"]["goalrl_version"]
    assert "93.5" in md.read_text()


def test_update_readme_replaces_only_the_marked_section(tmp_path: Path) -> None:
    write_results("x", [Row("a", {"acc": 50.0})], title="X", config={}, wall_time_s=0,
                  out_dir=tmp_path / "results")
    readme = tmp_path / "README.md"
    readme.write_text(f"top\n{README_BEGIN}\nold\n{README_END}\nbottom\n")
    assert update_readme(readme, tmp_path / "results")
    text = readme.read_text()
    assert text.startswith("top\n") and text.endswith("bottom\n")
    assert "### X" in text and "old" not in text
    assert not update_readme(readme, tmp_path / "results")


def test_update_readme_without_markers_is_an_error(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("no markers")
    with pytest.raises(ValueError, match="has no results section markers"):
        update_readme(readme, tmp_path)
