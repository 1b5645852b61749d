"""Placement geometry: background subtraction, the stacking surface, candidates, scoring, ranking."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from goalrl.placement.candidates import (
    N_HORIZONTAL,
    N_VERTICAL,
    Surface,
    candidate_mask,
    foreground_mask,
    make_candidates,
    rank,
    score_candidates,
    square_crop,
    top_surface,
)

H, W = 120, 160


def _structure() -> np.ndarray:
    """A base block (rows 80-99, cols 20-119) and a top block (rows 60-79, cols 50-99)."""
    m = np.zeros((H, W), bool)
    m[80:100, 20:120] = True
    m[60:80, 50:100] = True
    return m


def test_foreground_mask_recovers_drawn_blocks_and_drops_specks(rng):
    background = (rng.random((H, W, 3)) * 60 + 100).astype(np.uint8)
    image = background.copy()
    truth = _structure()
    image[truth] = (40, 90, 200)
    specks = rng.integers(0, [H, W], size=(20, 2))
    image[specks[:, 0], specks[:, 1]] = 255  # isolated bright pixels: sensor noise
    mask = foreground_mask(image, background)
    iou = (mask & truth).sum() / (mask | truth).sum()
    assert iou > 0.98
    assert not mask[:50].any()  # no speck survives above the structure


def test_foreground_mask_refuses_mismatched_images():
    with pytest.raises(ValueError, match="differ in shape"):
        foreground_mask(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5, 3), np.uint8))


def test_top_surface_is_the_top_block():
    assert top_surface(_structure()) == Surface(y=60, x0=50, x1=99)


def test_top_surface_tolerates_a_jagged_edge_and_refuses_an_empty_mask():
    m = _structure()
    m[59, 60:62] = True  # a 1-px bump, narrower than MIN_SURFACE_WIDTH
    assert top_surface(m) == Surface(y=60, x0=50, x1=99)
    with pytest.raises(ValueError, match="no horizontal surface"):
        top_surface(np.zeros((H, W), bool))


def test_candidates_divide_the_surface_evenly():
    cands = make_candidates(Surface(y=60, x0=50, x1=99), block_px=(45, 9))
    horiz = [c for c in cands if c.configuration == "horizontal"]
    vert = [c for c in cands if c.configuration == "vertical"]
    assert len(horiz) == N_HORIZONTAL and len(vert) == N_VERTICAL
    np.testing.assert_allclose([c.center_x for c in horiz], 50 + (np.arange(9) + 0.5) * 50 / 9)
    np.testing.assert_allclose([c.center_x for c in vert], [55, 65, 75, 85, 95])
    assert all(c.y1 == 60 for c in cands)
    assert {(c.x1 - c.x0, c.y1 - c.y0) for c in horiz} == {(45, 9)}
    assert {(c.x1 - c.x0, c.y1 - c.y0) for c in vert} == {(9, 45)}


def test_candidate_mask_adds_exactly_the_block_on_the_surface():
    m = _structure()
    c = make_candidates(top_surface(m), block_px=(45, 9))[4]  # the centred horizontal one
    cm = candidate_mask(m, c)
    assert cm.sum() - m.sum() == 45 * 9
    assert top_surface(cm).y == 51 and not m[51].any()


def test_square_crop_keeps_everything_in_one_square_frame():
    m = _structure()
    crops = square_crop([m, candidate_mask(m, make_candidates(top_surface(m), (45, 9))[0])])
    assert crops[0].shape == crops[1].shape and crops[0].shape[0] == crops[0].shape[1]
    assert crops[0].sum() == m.sum()


def test_score_candidates_hands_written_masks_to_the_scorer(tmp_path):
    m = _structure()
    cands = make_candidates(top_surface(m), (45, 9))

    def scorer(paths):  # stand-in classifier: mean brightness of each written mask
        return [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE).mean() / 255 for p in paths]

    scores = score_candidates(m, cands, scorer, tmp_path, crop=False)
    expected = [candidate_mask(m, c).mean() for c in cands]
    np.testing.assert_allclose(scores, expected)
    assert len(list(tmp_path.glob("*.png"))) == len(cands)


def test_rank_orders_by_probability_and_keeps_ties_in_order():
    cands = make_candidates(Surface(60, 50, 99), (45, 9))[:4]
    ranked = rank(cands, [0.2, 0.9, 0.2, 0.5])
    assert [c.index for c, _ in ranked] == [1, 3, 0, 2]
    assert [s for _, s in ranked] == [0.9, 0.5, 0.2, 0.2]
    with pytest.raises(ValueError, match="4 candidates but 3 scores"):
        rank(cands, [0.1, 0.2, 0.3])


def test_metric_window_rescales_to_one_scale_and_centres_the_foreground():
    from goalrl.placement.windows import metric_window

    m = np.zeros((H, W), bool)
    m[10:30, 100:140] = True  # 40 x 20 px at 4 px/m: a 10 m x 5 m box, off centre
    win = metric_window(m, px_per_m=4.0, px_per_m_out=8.0, side=128)
    assert win.shape == (128, 128) and win.dtype == np.uint8
    ys, xs = np.nonzero(win >= 128)
    assert (xs.max() - xs.min() + 1, ys.max() - ys.min() + 1) == (80, 40)  # 10 m x 5 m at 8 px/m
    assert (xs.min(), ys.min()) == (24, 44)  # centred in the window
    same = metric_window(np.pad(m, 30), px_per_m=4.0, px_per_m_out=8.0, side=128)
    assert np.array_equal(win, same)  # where the structure sits in the photo does not matter


def test_metric_window_refuses_an_empty_mask_and_a_bad_scale():
    from goalrl.placement.windows import metric_window

    with pytest.raises(ValueError, match=r"the mask is empty at this scale \(is the structure visible\?\)"):
        metric_window(np.zeros((H, W), bool), 4.0)
    with pytest.raises(ValueError, match="pixel scales must be positive, got 0.0 and 8.0"):
        metric_window(_structure(), 0.0)


def test_score_candidates_in_the_metric_window(tmp_path):
    from goalrl.placement.windows import SIDE

    m = _structure()
    cands = make_candidates(top_surface(m), (45, 15))
    sizes = []

    def scorer(paths):  # stand-in classifier: the side of each written mask
        sizes.extend(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE).shape for p in paths)
        return [0.5] * len(paths)

    assert score_candidates(m, cands, scorer, tmp_path, px_per_m=15.0) == [0.5] * len(cands)
    assert set(sizes) == {(SIDE, SIDE)}


def test_window_dataset_brings_fixed_camera_masks_to_one_scale(tmp_path):
    from goalrl.placement.windows import PX_PER_M, SIDE, window_dataset
    from goalrl.towers.layout import image_path, read_index
    from goalrl.towers.writer import GenerateConfig, generate

    src = tmp_path / "fixed"
    generate(src, GenerateConfig(groups=("4B-2D-Uni",), per_group=2, image_size=64, seed=3),
             progress=False)
    out = window_dataset(src, tmp_path / "window", progress=False)
    rows = read_index(out)
    assert [r["id"] for r in rows] == [r["id"] for r in read_index(src)]
    assert {r["pixels_per_metre"] for r in rows} == {PX_PER_M}
    for row in rows:
        mask = cv2.imread(str(image_path(out, row, mask=True)), cv2.IMREAD_GRAYSCALE)
        assert mask.shape == (SIDE, SIDE) and (mask >= 128).any()
    fit = tmp_path / "fit"
    generate(fit, GenerateConfig(groups=("4B-2D-Uni",), per_group=1, image_size=32, seed=3,
                                 camera="fit"), progress=False)
    with pytest.raises(ValueError, match="has no pixels_per_metre"):
        window_dataset(fit, tmp_path / "fit-window", progress=False)
