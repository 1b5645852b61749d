"""One image, one preprocessing: every consumer of a dataset sees the same pixels, RGB and mask.

A tiny generated dataset (64 px renders, read at 32 px so the resize rule is exercised): the
training loader, evaluation / prediction, CAM/flow loading, the study's image serving and the
placement scorer's masks all give the same uint8 arrays for the same scene.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
import torch
from fastapi.testclient import TestClient
from PIL import Image

from goalrl.placement.candidates import write_masks
from goalrl.study.app import create_app
from goalrl.study.catalog import Catalog, Study
from goalrl.study.store import RatingStore
from goalrl.towers import layout
from goalrl.towers.writer import GenerateConfig, generate
from goalrl.vision.cam_flow import load_frames
from goalrl.vision.data import TensorSplit, load_split
from goalrl.vision.predict import load_model, predict_images, predict_proba
from goalrl.vision.train import TrainConfig, fit

RENDER = 64  # px on disk
SIZE = 32  # px the models read


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("pixels") / "data"
    generate(root, GenerateConfig(groups=("4B-2D-Uni",), per_group=4, image_size=RENDER),
             workers=1, progress=False)
    return root


def _test_split(data: Path, size: int, masks: bool) -> TensorSplit:
    return load_split(data, "test", None, size, masks, progress=False)


@pytest.fixture(scope="module")
def runs(data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[bool, Path]:
    """One-epoch models on RGB (False) and on masks (True): real checkpoints to predict with."""
    out = {}
    for masks in (False, True):
        out[masks] = tmp_path_factory.mktemp("run")
        fit(TrainConfig(data=str(data), out=str(out[masks]), epochs=1, image_size=SIZE,
                        masks=masks, batch_size=2, progress=False))
    return out


@pytest.mark.parametrize("masks", [False, True], ids=["rgb", "mask"])
def test_eval_and_prediction_see_the_training_pixels(data: Path, runs: dict[bool, Path],
                                                     masks: bool) -> None:
    run = runs[masks]
    split = _test_split(data, SIZE, masks)
    paths = [layout.image_path(data, r, mask=masks) for r in split.rows]
    from_files = predict_images(run, paths)
    from_split = predict_proba(load_model(run).model, split.images)
    assert np.array_equal(from_files, from_split)


def test_cam_flow_frames_are_the_training_pixels(data: Path) -> None:
    rgb, mask = _test_split(data, SIZE, masks=False), _test_split(data, SIZE, masks=True)
    for i, row in enumerate(rgb.rows):
        before, after, fg = load_frames(data, row, SIZE)
        assert np.array_equal(before.transpose(2, 0, 1), rgb.images[i].numpy())
        assert np.array_equal(fg, mask.images[i, 0].numpy())
        want_after = layout.load_image(layout.after_path(data, row), SIZE, mask=False)
        assert np.array_equal(after.transpose(2, 0, 1), want_after)


def test_the_study_serves_and_scores_the_training_pixels(data: Path, tmp_path: Path) -> None:
    catalog = Catalog.load(data)
    app = create_app(Study(catalog, RatingStore(tmp_path / "study.sqlite")))
    client = TestClient(app, base_url="http://127.0.0.1")  # a loopback Host, as the app expects
    native = _test_split(data, RENDER, masks=False)
    masks = _test_split(data, SIZE, masks=True)
    assert sorted(catalog.images) == sorted(native.ids)
    for i, image_id in enumerate(native.ids):
        response = client.get(f"/images/{image_id}.png")
        assert response.status_code == 200
        with Image.open(io.BytesIO(response.content)) as served:
            pixels = np.asarray(served.convert("RGB")).transpose(2, 0, 1)
        assert np.array_equal(pixels, native.images[i].numpy())
        mask = layout.load_image(catalog.get(image_id).mask_path, SIZE, mask=True)
        assert np.array_equal(mask, masks.images[i].numpy())


def test_placement_masks_reach_the_scorer_as_the_training_pixels(
    data: Path, runs: dict[bool, Path], tmp_path: Path
) -> None:
    native = _test_split(data, RENDER, masks=True)
    assert set(torch.unique(native.images).tolist()) == {0, 255}  # masks on disk are binary
    structures = [m[0].numpy() > 127 for m in native.images]  # what placement works on: bool masks
    written = write_masks(structures, tmp_path / "candidates")  # what its scorer is handed
    want = _test_split(data, SIZE, masks=True)
    for i, path in enumerate(written):
        assert np.array_equal(layout.load_image(path, SIZE, mask=True), want.images[i].numpy())
    scores = predict_images(runs[True], written, masks=True)  # the scorer placement is given
    assert np.array_equal(scores, predict_proba(load_model(runs[True]).model, want.images))
