"""Rating study report: binarized scores, per-group table in the paper's a/b format, CLI errors."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest
from test_study import make_study

from goalrl.cli import main
from goalrl.study.catalog import Study
from goalrl.study.report import PAPER, human_score


def rate_all(study: Study, subject: str, rating_for: dict[bool, int]) -> None:
    """Rate the subject's whole sample: ``rating_for[label]`` for each image."""
    item = study.next(subject)
    while not item["done"]:
        stable = study.catalog.images[item["image_id"]].stable
        item = study.rate({"subject": subject, "image_id": item["image_id"],
                           "rating": rating_for[stable]})["next"]


def test_binarization_follows_the_paper() -> None:
    assert [human_score(r, True) for r in (1, 2, 3, 4, 5)] == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert [human_score(r, False) for r in (1, 2, 3, 4, 5)] == [1.0, 1.0, 0.5, 0.0, 0.0]


def test_paper_table_is_complete() -> None:
    assert len(PAPER) == 16
    assert PAPER["4B-2D-Uni"] == (79.1, 91.7) and PAPER["14B-3D-NonUni"] == (59.3, 60.4)
    assert PAPER["10B-3D-Uni"] == (72.9, 72.9) and PAPER["6B-2D-NonUni"] == (71.9, 87.5)


@pytest.fixture(scope="module")
def rated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Alice is always right, Bob always says 'cannot tell'; returns their folder (read-only)."""
    tmp_path = tmp_path_factory.mktemp("rated")
    study = make_study(tmp_path)
    rate_all(study, "alice", {True: 5, False: 1})
    rate_all(study, "bob", {True: 3, False: 3})
    # the model calls everything stable: right on the even (stable) images only
    (tmp_path / "p.json").write_text(json.dumps(dict.fromkeys(study.catalog.images, 0.9)))
    return tmp_path


def report(tmp: Path, out: Path, *extra: str) -> int:
    return main(["study", "report", "--db", str(tmp / "study.sqlite"), "--data", str(tmp / "data"),
                 "--out", str(out), *extra])


def test_report_scores_humans_and_model_on_the_same_pairs(rated: Path, tmp_path: Path) -> None:
    assert report(rated, tmp_path, "--predictions", str(rated / "p.json")) == 0
    data = json.loads((tmp_path / "human_vs_model.json").read_text())
    groups = {g["group"]: g for g in data["groups"]}
    assert list(groups) == ["4B-2D-Uni", "4B-3D-NonUni", "14B-3D-Uni"]  # the paper's order
    with sqlite3.connect(rated / "study.sqlite") as conn:
        pairs = [r[0] for r in conn.execute("SELECT image_id FROM ratings")]
    for name, g in groups.items():
        stable_pairs = sum(i.startswith(name + "-") and int(i[-3:]) % 2 == 0 for i in pairs)
        assert g["ratings"] == 12 and g["subjects"] == 2
        assert g["human"] == pytest.approx(75.0)  # (6 right + 6 halves) / 12
        assert g["model"] == pytest.approx(100.0 * stable_pairs / 12)  # it says stable always
    assert groups["4B-2D-Uni"]["paper_human"] == 79.1
    assert data["overall"]["human"] == pytest.approx(75.0)


def test_report_markdown_uses_the_a_b_format(rated: Path, tmp_path: Path) -> None:
    report(rated, tmp_path, "--predictions", str(rated / "p.json"))
    md = (tmp_path / "human_vs_model.md").read_text()
    row_4b = next(line for line in md.splitlines() if line.startswith("| 4B |"))
    cells = [c.strip() for c in row_4b.strip("|").split("|")]
    assert cells[1].startswith("75.0/") and cells[2] == "79.1/91.7"
    assert cells[3:5] == ["-", "93.8/100.0"]  # 4B-3D-Uni: not in the fixture, paper only
    assert (tmp_path / "human_vs_model.png").read_bytes()[:4] == b"\x89PNG"


def test_report_without_a_model_shows_humans_only(rated: Path, tmp_path: Path) -> None:
    assert report(rated, tmp_path) == 0
    data = json.loads((tmp_path / "human_vs_model.json").read_text())
    assert [g["model"] for g in data["groups"]] == [None, None, None]
    assert "75.0/-" in (tmp_path / "human_vs_model.md").read_text()


@pytest.mark.parametrize(
    ("content", "message"),
    [("{", "not valid JSON"), ("[0.5]", "expected a JSON object {image id: P(stable)}"),
     ("{}", "no prediction for "),
     ("BAD", "must be a number in [0, 1], got 1.5")],
)
def test_bad_prediction_files_are_clear_errors(rated: Path, tmp_path: Path, content: str,
                                               message: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    if content == "BAD":
        preds = json.loads((rated / "p.json").read_text())
        content = json.dumps(dict.fromkeys(preds, 1.5))
    (tmp_path / "bad.json").write_text(content)
    assert report(rated, tmp_path, "--predictions", str(tmp_path / "bad.json")) == 2
    assert message in capsys.readouterr().err


def test_report_input_errors(tmp_path: Path, rated: Path,
                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", "report", "--db", str(tmp_path / "none.sqlite"),
                 "--data", str(rated / "data")]) == 2
    assert "goalrl: error: study database not found:" in capsys.readouterr().err
    assert report(rated, tmp_path, "--run", str(rated / "no-run")) == 2
    assert "goalrl: error: model run folder not found:" in capsys.readouterr().err


def test_report_with_a_trained_mask_model_feeds_it_the_masks(rated: Path, tmp_path: Path) -> None:
    from goalrl.vision.train import TrainConfig, fit, predict_images

    run = tmp_path / "run"
    fit(TrainConfig(data=str(rated / "data"), out=str(run), epochs=1, image_size=16, masks=True,
                    progress=False))
    assert report(rated, tmp_path, "--run", str(run)) == 0
    data = json.loads((tmp_path / "human_vs_model.json").read_text())
    ids = sorted(data["model_p_stable"])
    masks = [rated / "data" / "masks" / f"{i}.png" for i in ids]
    expected = predict_images(run, masks, masks=True)
    assert [data["model_p_stable"][i] for i in ids] == pytest.approx(list(expected), abs=1e-12)
    assert data["model_source"] == f"run {run} (foreground masks)"
    assert all(g["model"] is not None for g in data["groups"])
