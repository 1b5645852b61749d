"""The two-view stability classifier: each scene's front image and its side view (goalrl.towers.views)
stacked as channels; its checkpoint names the views; clear errors for a side view of other scenes."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from goalrl.cli import main as goalrl_main
from goalrl.experiments.stability import model_fingerprint
from goalrl.towers import layout
from goalrl.towers.views import View, render_view
from goalrl.towers.writer import GenerateConfig, generate
from goalrl.vision.cam import to_hwc
from goalrl.vision.config import TrainConfig
from goalrl.vision.data import load_split
from goalrl.vision.models import input_channels
from goalrl.vision.predict import evaluate_run, load_model, predict_images, predict_proba
from goalrl.vision.train import fit

GROUP = "4B-3D-Uni"
SIZE = 32


@pytest.fixture(scope="module")
def views(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """8 group-camera 4B-3D-Uni scenes at 32 px (4 train, 4 test, a short simulation) and their
    side view at the dataset's own scale."""
    root = tmp_path_factory.mktemp("two-views")
    data, side = root / "front", root / "side"
    generate(data, GenerateConfig(groups=(GROUP,), per_group=8, image_size=SIZE, seed=0,
                                  seconds=1.0, hz=250), workers=1, progress=False)
    render_view(data, side, View.side(), SIZE, progress=False)
    return data, side


def _config(data: Path, side: Path | None, out: Path, **more) -> TrainConfig:
    two = {} if side is None else {"views": ["front", "side"], "side_data": str(side)}
    fields = {"epochs": 2, "image_size": SIZE, "batch_size": 4, "seed": 0, "progress": False,
              **two, **more}
    return TrainConfig(data=str(data), out=str(out), **fields)


@pytest.fixture(scope="module")
def trained(views: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    data, side = views
    run = tmp_path_factory.mktemp("two-view-run") / "run"
    return run, fit(_config(data, side, run))


def test_the_split_stacks_each_scenes_side_image_after_its_front_image(views) -> None:
    data, side = views
    front = load_split(data, "test", None, SIZE, masks=False, progress=False)
    both = load_split(data, "test", None, SIZE, masks=False, progress=False, side_dir=side)
    alone = load_split(side, "test", None, SIZE, masks=False, progress=False)
    assert both.images.shape == (4, 6, SIZE, SIZE) and both.ids == front.ids == alone.ids
    assert torch.equal(both.images[:, :3], front.images) and torch.equal(both.images[:, 3:], alone.images)
    assert torch.equal(both.labels, front.labels)
    masks = load_split(data, "train", None, SIZE, masks=True, progress=False, side_dir=side)
    assert masks.images.shape == (4, 2, SIZE, SIZE)
    assert to_hwc(both.images[0]).shape == (SIZE, 2 * SIZE, 3)  # front | side, for recordings


def test_a_two_view_model_trains_and_its_checkpoint_round_trips(trained, views) -> None:
    run, report = trained
    data, side = views
    loaded = load_model(run)
    assert loaded.views == ["front", "side"] and loaded.side_data == str(side)
    assert input_channels(loaded.model) == 6
    config = json.loads((run / "config.json").read_text())
    assert config["views"] == ["front", "side"] and config["side_data"] == str(side)
    assert report["views"] == ["front", "side"] and report["side_data"] == str(side)
    assert report["n"] == 4 and 0.0 <= report["accuracy"] <= 1.0
    again = evaluate_run(run, data, progress=False)  # the side view from the checkpoint
    assert again == report
    rows = [r for r in layout.read_index(data) if r["split"] == "test"]
    probs = predict_images(run, [layout.image_path(data, r) for r in rows],
                           side_paths=[layout.image_path(side, r) for r in rows])
    split = load_split(data, "test", None, SIZE, masks=False, progress=False, side_dir=side)
    assert probs == pytest.approx(predict_proba(loaded.model, split.images), abs=1e-12)
    fingerprint = model_fingerprint(run, data, None)
    assert set(fingerprint["p_stable"]) == {r["id"] for r in rows}
    assert list(fingerprint["p_stable"].values()) == pytest.approx(list(probs), abs=1e-12)


def test_same_seed_same_two_view_model_and_masks_read_two_channels(views, tmp_path) -> None:
    data, side = views
    states = []
    for name in ("a", "b"):
        fit(_config(data, side, tmp_path / name, epochs=1, masks=True))
        states.append(load_model(tmp_path / name).model.state_dict())
    assert all(torch.equal(states[0][k], states[1][k]) for k in states[0])
    assert input_channels(load_model(tmp_path / "a").model) == 2


def test_a_front_only_run_writes_what_it_wrote_before_the_side_view(views, tmp_path) -> None:
    data, _ = views
    cfg = _config(data, None, tmp_path / "front", epochs=1)
    report = fit(cfg)
    config = json.loads((tmp_path / "front" / "config.json").read_text())
    assert "views" not in config and "side_data" not in config  # the bytes of before
    assert "views" not in load_model(tmp_path / "front").checkpoint["config"]
    assert "views" not in report and "side_data" not in report
    assert cfg.finished_in(tmp_path / "front") and TrainConfig.from_dict(config) == cfg


def test_bad_views_are_exact_errors(views, trained, tmp_path) -> None:
    data, side = views
    out = tmp_path / "x"
    cases = [
        ({"views": ["front", "side"]},
         f"--views front,side needs --side-data DIR, the side view of --data (goalrl data view "
         f"{data} --out DIR --azimuth 90 --own-scale)"),
        ({"side_data": str(side)}, "--side-data is read only with --views front,side (got --views front)"),
        ({"views": ["side"], "side_data": str(side)}, "views must be front or front,side, got side"),
    ]
    for more, message in cases:
        with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
            TrainConfig(data=str(data), out=str(out), **more).validate()
    nothing = tmp_path / "nothing"
    message = (f"no side view at {nothing}: {layout.index_path(nothing)} is missing (draw it with: "
               f"goalrl data view {data} --out {nothing} --azimuth 90 --own-scale)")
    with pytest.raises(FileNotFoundError, match=f"^{re.escape(message)}$"):
        fit(_config(data, nothing, out))
    run, _ = trained
    rows = [r for r in layout.read_index(data) if r["split"] == "test"]
    with pytest.raises(ValueError, match=f"^{re.escape(f'model in {run} reads the front and side views; give side_paths, one side image per front image')}$"):
        predict_images(run, [layout.image_path(data, rows[0])])
    with pytest.raises(ValueError, match=r"^got 1 front and 2 side images; give one side image per front image$"):
        predict_images(run, [layout.image_path(data, rows[0])],
                       side_paths=[layout.image_path(side, r) for r in rows[:2]])
    front = load_split(data, "test", None, SIZE, masks=False, progress=False)
    with pytest.raises(ValueError, match=r"^the model reads 6-channel images, got images of shape "
                                         r"\(4, 3, 32, 32\) \(a two-view model reads"):
        predict_proba(load_model(run).model, front.images)


def _other(side: Path, tmp_path: Path, change) -> Path:
    """A copy of the side view ``side`` with its index rows passed through ``change``."""
    other = tmp_path / "other-side"
    shutil.copytree(side, other)
    layout.write_index(other, change(layout.read_index(other)))
    return other


def test_a_side_view_of_other_scenes_is_an_exact_error(views, tmp_path) -> None:
    data, side = views
    test_ids = [r["id"] for r in layout.read_index(data) if r["split"] == "test"]
    short = _other(side, tmp_path / "a", lambda rows: [r for r in rows if r["id"] != test_ids[1]])
    message = (f"{short} is not a view of {data}: it has no scene {test_ids[1]} (1 of the 4 scenes "
               "asked for are missing)")
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        load_split(data, "test", None, SIZE, masks=False, progress=False, side_dir=short)
    flipped = _other(side, tmp_path / "b", lambda rows: [
        {**r, "stable": not r["stable"]} if r["id"] == test_ids[0] else r for r in rows])
    stable = next(r["stable"] for r in layout.read_index(data) if r["id"] == test_ids[0])
    message = (f"{flipped} is not a view of {data}: scene {test_ids[0]} has stable {not stable!r} "
               f"there and {stable!r} in {data}")
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        fit(_config(data, flipped, tmp_path / "run"))


def test_cli_trains_and_evaluates_two_views_and_refuses_a_missing_side_view(views, tmp_path,
                                                                            capsys) -> None:
    data, side = views
    run = tmp_path / "cli"
    base = ["vision", "train", "--data", str(data), "--epochs", "1", "--image-size", str(SIZE),
            "--batch-size", "4", "--no-progress"]
    assert goalrl_main([*base, "--out", str(run), "--views", "front,side", "--side-data", str(side)]) == 0
    assert json.loads((run / "eval.json").read_text())["side_data"] == str(side)
    assert goalrl_main(["vision", "eval", "--run", str(run), "--data", str(data), "--side-data",
                        str(side), "--no-progress"]) == 0
    capsys.readouterr()
    missing = tmp_path / "none"
    assert goalrl_main([*base, "--out", str(tmp_path / "y"), "--views", "front,side",
                        "--side-data", str(missing)]) == 2
    assert capsys.readouterr().err.startswith(f"goalrl: error: no side view at {missing}: ")
    assert not (tmp_path / "y").exists()  # refused before --out is made
    assert goalrl_main([*base, "--out", str(tmp_path / "z"), "--views", "front,side"]) == 2
    assert "--views front,side needs --side-data DIR" in capsys.readouterr().err
    front = tmp_path / "front"
    assert goalrl_main([*base, "--out", str(front)]) == 0
    assert goalrl_main(["vision", "eval", "--run", str(front), "--data", str(data),
                        "--side-data", str(side)]) == 2
    assert capsys.readouterr().err.startswith(
        "goalrl: error: this model reads the front view only; --side-data is for a model trained "
        "with --views front,side")
    assert np.isfinite(json.loads((front / "eval.json").read_text())["accuracy"])
