"""The dropper-vs-column comparison: a merge of two results folders, and the committed file is current."""

from __future__ import annotations

import json
from pathlib import Path

from goalrl.experiments.generator_tables import TABLES, comparison, main

ROOT = Path(__file__).resolve().parents[1]


def _write(folder: Path, name: str, rows: list[dict], data: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    doc = {"title": f"{name} title", "rows": rows, "config": {"scale": "smoke", "seed": 0, "data": data},
           "wall_time_s": 1.0, "notes": "", "provenance": {}}
    (folder / f"{name}.json").write_text(json.dumps(doc))


def _row(label: str, ours: float, paper: float | None, ceiling: float | None = None,
         spread: float | None = None) -> dict:
    return {"label": label, "ours": {"accuracy": ours, "front-view ceiling": ceiling},
            "paper": {"accuracy": paper}, "spread": {"accuracy": spread} if spread else {}}


def test_cells_side_by_side_with_ceilings_and_reach_counts(tmp_path: Path) -> None:
    drop, col = tmp_path / "drop", tmp_path / "col"
    _write(drop, "stability_intra_group", [_row("4B-3D-Uni", 80.0, 99.2, 81.0),
                                           _row("4B-2D-Uni", 95.0, 93.0)], "data/d")
    _write(col, "stability_intra_group", [_row("4B-3D-Uni", 99.5, None, 90.0, 0.25),
                                          _row("4B-2D-Uni", 92.0, 93.0)], "data/c")
    text = comparison(drop, col)
    assert "| 4B-3D-Uni | 99.2 | 80.0 | 99.5 ± 0.2 | 81.0 | 90.0 |" in text
    assert "| 4B-2D-Uni | 93.0 | 95.0 | 92.0 | - | - |" in text
    assert "Reach the paper: dropper 1 / 2 cells, column 1 / 2." in text
    assert "Data: `data/c`." in text
    name = "stability_cross_group.json"
    assert f"Not run yet: {drop / name}, {col / name}." in text


def test_summary_rows_are_not_counted_as_cells(tmp_path: Path) -> None:
    drop, col = tmp_path / "drop", tmp_path / "col"
    for folder, ours in ((drop, 50.0), (col, 99.0)):
        rows = [_row("4B-2D-Uni", ours, 93.0), _row("mean of groups", 99.0, 84.9)]
        _write(folder, "stability_intra_group", rows, "data/x")
    assert "Reach the paper: dropper 0 / 1 cells, column 1 / 1." in comparison(drop, col)


def test_check_fails_on_a_stale_file_and_passes_once_written(tmp_path: Path, capsys) -> None:
    drop, col = tmp_path / "drop", tmp_path / "col"
    _write(drop, "stability_intra_group", [_row("4B-2D-Uni", 95.0, 93.0)], "data/d")
    _write(col, "stability_intra_group", [_row("4B-2D-Uni", 92.0, 93.0)], "data/c")
    argv = ["--dropper", str(drop), "--column", str(col)]
    assert main([*argv, "--check"]) == 1
    assert "out of date (rerun without --check)" in capsys.readouterr().out
    assert main(argv) == 0
    assert main([*argv, "--check"]) == 0


def test_committed_comparison_is_current() -> None:
    column = ROOT / "results" / "column"
    assert all((column / f"{t.name}.json").is_file() for t in TABLES), "column tables missing"
    expected = comparison(Path("results"), Path("results/column"))
    assert (column / "comparison.md").read_text() == expected, \
        "run: python -m goalrl.experiments.generator_tables"
