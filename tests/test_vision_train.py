"""Stability training end to end on a tiny real 4B-2D-Uni dataset: learning, eval.json, prediction."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from goalrl.cli import main as goalrl_main  # noqa: E402
from goalrl.towers.jobs import LEGACY
from goalrl.towers.layout import image_path, read_index  # noqa: E402
from goalrl.towers.writer import GenerateConfig, generate
from goalrl.vision.data import load_split
from goalrl.vision.predict import (
    EVAL_NAME,
    accuracy_report,
    load_model,
    predict_images,
    predict_proba,
)
from goalrl.vision.train import TrainConfig, fit  # noqa: E402

EVAL_KEYS = {
    "accuracy", "accuracy_per_group", "n", "n_per_group", "stable_fraction_per_group",
    "majority_baseline_per_group", "data", "run", "goalrl_version", "model", "masks", "image_size",
}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """64 balanced 4B-2D-Uni column towers at 32 px (32 train, 32 test), seed 0, framed by the fit
    camera (``jobs.LEGACY``): the tower fills the small frame, as the thresholds below were measured
    (under the fixed camera a 4-block tower is a few pixels wide at 32 px)."""
    root = tmp_path_factory.mktemp("vision") / "tiny-4b"
    config = GenerateConfig(groups=("4B-2D-Uni",), per_group=64, image_size=32, seed=0, **LEGACY)
    generate(root, config, workers=1, progress=False)
    return root


@pytest.fixture(scope="module")
def trained(tiny: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    run = tmp_path_factory.mktemp("runs") / "vgg"
    cfg = TrainConfig(data=str(tiny), out=str(run), epochs=20, image_size=32, batch_size=16,
                      seed=0, progress=False)
    return run, fit(cfg)


def test_smoke_training_beats_the_majority_baseline(trained: tuple[Path, dict]) -> None:
    _, report = trained
    assert report["n"] == 32
    assert report["majority_baseline_per_group"] == {"4B-2D-Uni": 0.5}
    assert report["accuracy"] >= 0.75  # held-out scenes: 0.5 is chance


def test_the_model_fits_its_own_training_data(trained: tuple[Path, dict], tiny: Path) -> None:
    loaded = load_model(trained[0])
    split = load_split(tiny, "train", None, 32, masks=False, progress=False)
    accuracy = accuracy_report(predict_proba(loaded.model, split.images), split)["accuracy"]
    assert len(split) == 32 and accuracy >= 0.9  # vs 0.5 for a constant answer


def test_history_and_learning_curve_follow_the_training(trained: tuple[Path, dict]) -> None:
    run, report = trained
    history = json.loads((run / "history.json").read_text())
    assert [row["epoch"] for row in history] == list(range(1, 21))
    assert history[-1]["train_loss"] < 0.6 * history[0]["train_loss"]  # it learned (0.36 vs 0.69)
    assert history[-1]["test_accuracy"] == report["accuracy"]  # the last epoch's model is reported
    with Image.open(run / "learning_curve.png") as img:
        img.load()
        assert img.format == "PNG" and img.width > img.height >= 200  # two panels side by side


def test_eval_json_schema(trained: tuple[Path, dict]) -> None:
    run, report = trained
    on_disk = json.loads((run / EVAL_NAME).read_text())
    assert set(on_disk) == EVAL_KEYS
    assert on_disk == report
    assert on_disk["accuracy_per_group"] == {"4B-2D-Uni": report["accuracy"]}  # one group: the same
    assert on_disk["n_per_group"] == {"4B-2D-Uni": 32}
    assert (on_disk["model"], on_disk["image_size"], on_disk["masks"]) == ("vgg", 32, False)


def test_checkpoint_holds_provenance(trained: tuple[Path, dict]) -> None:
    loaded = load_model(trained[0])
    assert loaded.checkpoint["seed"] == 0
    assert loaded.checkpoint["goalrl_version"]
    assert loaded.config["model"] == "vgg" and loaded.image_size == 32 and not loaded.masks
    assert len(loaded.checkpoint["history"]) == 20


def test_predict_images_matches_evaluation(trained: tuple[Path, dict], tiny: Path) -> None:
    run, report = trained
    rows = [r for r in read_index(tiny) if r["split"] == "test"]
    probs = predict_images(run, [image_path(tiny, r, mask=False) for r in rows])
    assert probs.shape == (32,) and probs.dtype == np.float64
    labels = np.array([int(r["stable"]) for r in rows])
    assert ((probs >= 0.5) == labels).mean() == pytest.approx(report["accuracy"])
    with pytest.raises(ValueError, match="trained on RGB images; got masks=True"):
        predict_images(run, [image_path(tiny, rows[0], mask=True)], masks=True)


@pytest.mark.parametrize("model", ["resnet", "vgg"])
def test_same_seed_same_model(tiny: Path, tmp_path: Path, model: str) -> None:
    states, evals = [], []
    for name in ("a", "b"):
        cfg = TrainConfig(data=str(tiny), out=str(tmp_path / name), epochs=1, image_size=32,
                          model=model, seed=3, progress=False)
        evals.append(fit(cfg))
        states.append(load_model(tmp_path / name).model.state_dict())
    assert all(torch.equal(states[0][k], states[1][k]) for k in states[0])
    assert evals[0]["accuracy"] == evals[1]["accuracy"]  # to the last digit, on CPU


def test_cli_train_eval_record_and_errors(tiny: Path, tmp_path: Path, capsys) -> None:
    run = tmp_path / "cli-run"
    args = ["vision", "train", "--data", str(tiny), "--out", str(run), "--epochs", "1",
            "--image-size", "32", "--masks"]
    assert goalrl_main(args) == 0
    record = tmp_path / "eval.rrd"
    assert goalrl_main(["vision", "eval", "--run", str(run), "--data", str(tiny),
                        "--record", str(record)]) == 0
    assert _recorded_steps(record) == {"vision/image": 32, "vision/cam": 32, "vision/p_stable": 32,
                                       "vision/label": 32}
    assert json.loads((run / EVAL_NAME).read_text())["masks"] is True
    capsys.readouterr()
    assert goalrl_main(["replay", str(record), "--print"]) == 0  # names what a vision recording holds
    assert capsys.readouterr().out.splitlines()[0] == (
        f"{record}: stability predictions (goalrl-vision-eval): 32 test images, each with its CAM "
        "and P(stable)")
    bad = ["vision", "train", "--data", str(tiny), "--out", str(tmp_path / "x"),
           "--train-groups", "5B-2D-Uni"]
    assert goalrl_main(bad) == 2
    assert "groups not in dataset: ['5B-2D-Uni']; present: ['4B-2D-Uni']" in capsys.readouterr().err
    assert goalrl_main(["vision", "eval", "--run", str(tmp_path / "none"), "--data", str(tiny)]) == 2
    assert f"no checkpoint at {tmp_path / 'none' / 'model.pt'}" in capsys.readouterr().err


def test_missing_dataset_is_a_clear_error(tmp_path: Path) -> None:
    cfg = TrainConfig(data=str(tmp_path / "nothing"), out=str(tmp_path / "run"), progress=False)
    with pytest.raises(FileNotFoundError, match="no dataset at .*nothing: .*metadata.jsonl is missing"):
        fit(cfg)


def _recorded_steps(path: Path) -> dict[str, int]:
    """Distinct ``step`` values per vision entity in an .rrd file."""
    import rerun as rr

    steps: dict[str, set[int]] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if "step" in batch.schema.names and chunk.entity_path.strip("/").startswith("vision"):
            col = batch.column(batch.schema.names.index("step")).to_pylist()
            steps.setdefault(chunk.entity_path.strip("/"), set()).update(col)
    return {k: len(v) for k, v in steps.items()}
