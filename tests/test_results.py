"""Results files: JSON + markdown with the paper beside ours, notes and provenance with every
table; the README section regenerated; ``--check`` fails naming results whose code changed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from goalrl.core.provenance import code_changes, digest, hash_files, note_code
from goalrl.core.results import (
    LEGACY_FILE,
    NO_PROVENANCE,
    README_BEGIN,
    README_END,
    Row,
    render,
    render_md,
    summary,
    table,
    update_readme,
    write_results,
)
from goalrl.results import main

REPO = Path(__file__).resolve().parents[1]


def _write(out: Path, name: str = "x", notes: str = "a caveat") -> Path:
    js, _ = write_results(name, [Row("a", {"acc": 93.5}, {"acc": 93.0})], title="X",
                          config={"scale": "smoke", "seeds": [0, 1]}, wall_time_s=1.234,
                          notes=notes, out_dir=out)
    return js


def test_table_puts_paper_beside_ours() -> None:
    text = table([Row("2 blocks", {"SR": 0.9}, {"SR": 0.78}, {"SR": 0.01})])
    assert "| SR (ours) | SR (paper) | final SR (ours) | last-10 SR (ours) |" in text
    assert "| 2 blocks | 0.900 ± 0.010 | 0.780 | - | - |" in text  # not recorded: '-'


def test_paper_column_only_where_the_paper_reports_the_metric() -> None:
    text = table([Row("HER", {"acc": 1.0, "new": 0.5}, {"acc": None}), Row("B", {"acc": 0.5}, {"acc": 0.7})])
    assert text.splitlines()[0] == "|  | acc (ours) | acc (paper) | new (ours) |"
    assert "| HER | 1.000 | - | 0.500 |" in text and "| B | 0.500 | 0.700 | - |" in text


def test_a_percent_column_keeps_one_decimal_for_small_values() -> None:
    text = table([Row("a", {"m": 0.0}, {"m": 25.0}), Row("b", {"m": 50.0}, {"m": 1.0}, {"m": 2.5})])
    assert "| a | 0.0 | 25.0 |" in text and "| b | 50.0 ± 2.5 | 1.0 |" in text


def test_write_results_stores_provenance_and_renders_the_json(tmp_path: Path) -> None:
    js = _write(tmp_path)
    data = json.loads(js.read_text())
    assert data["config"] == {"scale": "smoke", "seeds": [0, 1]}
    prov = data["provenance"]
    assert prov["goalrl_version"] and set(prov["git"]) == {"commit", "dirty", "dirty_code"}
    files = prov["code"]["files"]
    assert "goalrl/core/results.py" in files and "goalrl/core/provenance.py" in files
    assert all(p.startswith(("goalrl/", "recipes/")) for p in files)
    assert prov["code"]["sha256"] == digest(files) and code_changes(prov["code"], REPO) == []
    md = js.with_suffix(".md").read_text()
    assert md == render(data)
    assert "Scale smoke, seeds 0, 1; wall time 1.2 s." in md and "\na caveat\n" in md
    assert f"code sha256 {prov['code']['sha256'][:12]} over {len(files)} files" in md


def test_a_results_file_names_the_code_its_cells_ran_elsewhere(tmp_path: Path) -> None:
    files = hash_files(["goalrl/study/static/study.js"], REPO)  # a record no import here makes
    note_code({"sha256": digest(files), "files": files})
    first = json.loads(_write(tmp_path, "a").read_text())["provenance"]["code"]["files"]
    second = json.loads(_write(tmp_path, "b").read_text())["provenance"]["code"]["files"]
    assert first["goalrl/study/static/study.js"] == files["goalrl/study/static/study.js"]
    assert "goalrl/study/static/study.js" not in second  # taken by the first file only
    with pytest.raises(ValueError, match="does not match its 'files'"):
        note_code({"sha256": "0" * 64, "files": files})


def test_summary_shows_each_tables_notes_and_provenance(tmp_path: Path) -> None:
    _write(tmp_path, "a", notes="PL: the placement reward")
    legacy = json.loads((tmp_path / "a.json").read_text())
    del legacy["provenance"]["code"]
    (tmp_path / "b.json").write_text(json.dumps({**legacy, "title": "Old", "notes": "cells not run: 4"}))
    text = summary(tmp_path)
    assert text.index("### X") < text.index("PL: the placement reward") < text.index("### Old")
    assert text.index("### Old") < text.index("cells not run: 4") < text.index(NO_PROVENANCE)


def test_render_md_rewrites_markdown_and_leaves_json(tmp_path: Path) -> None:
    js = _write(tmp_path)
    before = js.read_bytes()
    js.with_suffix(".md").write_text("stale")
    assert render_md(tmp_path) == [js.with_suffix(".md")]
    assert js.read_bytes() == before
    assert js.with_suffix(".md").read_text() == render(json.loads(before))
    assert render_md(tmp_path) == []


def test_committed_markdown_is_rendered_from_its_json() -> None:
    for js in sorted((REPO / "results").glob("*.json")):
        assert js.with_suffix(".md").read_text() == render(json.loads(js.read_text())), (
            f"{js.with_suffix('.md')} is stale: python -m goalrl.results --render-md")


def _repo_copy(tmp_path: Path) -> tuple[Path, Path]:
    """A repo-like folder: results/x.json written by write_results, and a copy of every file its
    provenance hashed."""
    root = tmp_path / "repo"
    js = _write(root / "results")
    for rel in json.loads(js.read_text())["provenance"]["code"]["files"]:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(REPO / rel, root / rel)
    return root, js


def _check(root: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(["--check", "--root", str(root)])
    return code, capsys.readouterr().out


def test_check_fails_naming_the_results_whose_code_changed(tmp_path: Path, capsys) -> None:
    root, js = _repo_copy(tmp_path)
    assert _check(root, capsys) == (0, f"ok {js} (code "
                                       f"{json.loads(js.read_text())['provenance']['code']['sha256'][:12]})\n"
                                       "results check: 1 verified (0 by replay), 0 without provenance (allowed by "
                                       f"{LEGACY_FILE}, NOT verified), 0 failed\n")
    edited = root / "goalrl" / "core" / "results.py"
    edited.write_text(edited.read_text() + "\n# an edit\n")
    code, out = _check(root, capsys)
    assert code == 1
    assert (f"FAIL {js}: code changed since it was written: goalrl/core/results.py; it has no "
            "behaviour fingerprint to replay (rerun its recipe)\n") in out
    assert out.endswith("1 failed\n")
    edited.unlink()
    assert "goalrl/core/results.py (missing)" in _check(root, capsys)[1]


def test_check_refuses_a_malformed_code_record(tmp_path: Path, capsys) -> None:
    root, js = _repo_copy(tmp_path)
    data = json.loads(js.read_text())
    data["provenance"]["code"]["files"]["goalrl/core/results.py"] = "0" * 64  # hash not redone
    js.write_text(json.dumps(data))
    code, out = _check(root, capsys)
    assert code == 1 and "'sha256' does not match its 'files'" in out


def test_legacy_results_pass_only_while_listed(tmp_path: Path, capsys) -> None:
    root, js = _repo_copy(tmp_path)
    old = json.loads(js.read_text())
    del old["provenance"]["code"]
    (root / "results" / "old.json").write_text(json.dumps(old))
    code, out = _check(root, capsys)
    assert code == 1 and f"old.json: {NO_PROVENANCE}, and not listed in" in out
    (root / "results" / LEGACY_FILE).write_text("# why\nold.json\n")
    code, out = _check(root, capsys)
    assert code == 0 and f"legacy {root / 'results' / 'old.json'}: {NO_PROVENANCE}" in out
    assert "1 verified (0 by replay), 1 without provenance" in out
    (root / "results" / LEGACY_FILE).write_text("old.json\nx.json\ngone.json\n")
    code, out = _check(root, capsys)
    assert code == 1 and "x.json has provenance now: remove x.json from" in out
    assert "lists gone.json, but there is no" in out


def test_update_readme_replaces_only_the_marked_section(tmp_path: Path) -> None:
    _write(tmp_path / "results")
    readme = tmp_path / "README.md"
    readme.write_text(f"top\n<!-- results:begin (an older marker) -->\nold\n{README_END}\nbottom\n")
    assert update_readme(readme, tmp_path / "results")
    text = readme.read_text()
    assert text.startswith(f"top\n{README_BEGIN}\n") and text.endswith("bottom\n")
    assert "### X" in text and "a caveat" in text and "old" not in text
    assert not update_readme(readme, tmp_path / "results")


def test_update_readme_without_markers_is_an_error(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("no markers")
    with pytest.raises(ValueError, match="has no results section markers"):
        update_readme(readme, tmp_path)


def test_the_table_keeps_the_recipes_column_order(tmp_path: Path) -> None:
    """The JSON's keys are sorted; the recorded ``columns`` keep the order the recipe wrote."""
    rows = [Row("a", {"tables' camera": 74.4, "16 m window": 81.4, "ceiling": 79.2},
                {"tables' camera": 99.2})]
    js, md = write_results("cols", rows, title="C", config={"scale": "smoke"}, wall_time_s=1.0,
                           out_dir=tmp_path)
    assert json.loads(js.read_text())["columns"] == ["tables' camera", "16 m window", "ceiling"]
    assert ("|  | tables' camera (ours) | tables' camera (paper) | 16 m window (ours) | "
            "ceiling (ours) |") in md.read_text()


def test_an_annotation_corrects_the_notes_and_keeps_the_run(tmp_path: Path, capsys) -> None:
    js = _write(tmp_path, notes="the ceiling is a bound")
    before = json.loads(js.read_text())
    assert main(["--annotate", str(js), "the ceiling is no bound", "--root", "/"]) == 0
    after = json.loads(js.read_text())
    assert after["annotations"][0]["text"] == "the ceiling is no bound"
    assert {k: v for k, v in after.items() if k != "annotations"} == before  # the run's record
    md = js.with_suffix(".md").read_text()
    assert "the ceiling is a bound" in md
    assert "Annotations, added after the run (they correct its notes; the numbers are the run's): (1, " in md
    assert md.index("the ceiling is a bound") < md.index("the ceiling is no bound")
    with pytest.raises(SystemExit):
        main(["--annotate", str(js), "  ", "--root", "/"])
    assert "an annotation needs a text" in capsys.readouterr().err
