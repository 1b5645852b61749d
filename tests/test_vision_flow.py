"""Optical flow and CAM/flow agreement scores on hand-made frames with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from goalrl.vision.flow import (
    agreement,
    centre_prior,
    flow_magnitude,
    pearson,
    top_overlap,
    top_region,
)


def _frames(shift: int) -> tuple[np.ndarray, np.ndarray]:
    """A textured square at the left that moves ``shift`` px right; the rest is still."""
    rng = np.random.default_rng(0)
    before = np.full((64, 64), 120, np.uint8)
    patch = rng.integers(0, 255, (16, 16), dtype=np.uint8)
    before[24:40, 8:24] = patch
    after = np.full((64, 64), 120, np.uint8)
    after[24:40, 8 + shift : 24 + shift] = patch
    return before, after


@pytest.mark.parametrize("method", ["dis", "farneback"])
def test_flow_is_large_where_things_move(method: str) -> None:
    before, after = _frames(3)
    mag = flow_magnitude(before, after, method=method)
    assert mag.shape == (64, 64) and mag.dtype == np.float32
    assert mag[24:40, 8:27].mean() > 5 * mag[:, 44:].mean()
    assert flow_magnitude(before, before, method=method).max() < 0.5


def test_flow_errors() -> None:
    before, after = _frames(2)
    with pytest.raises(ValueError, match=r"frames differ in shape: \(64, 64\) vs \(32, 32\)"):
        flow_magnitude(before, after[:32, :32])
    with pytest.raises(ValueError, match="unknown flow method 'deepflow'; choose 'dis' or 'farneback'"):
        flow_magnitude(before, after, method="deepflow")
    with pytest.raises(ValueError, match="frames must be uint8, got float64"):
        flow_magnitude(before.astype(float), after.astype(float))


def test_agreement_scores_known_values() -> None:
    a = np.arange(100.0).reshape(10, 10)
    assert pearson(a, 2 * a + 1) == pytest.approx(1.0)
    assert pearson(a, -a) == pytest.approx(-1.0)
    assert pearson(a, np.ones_like(a)) == 0.0
    assert top_overlap(a, a) == 1.0
    assert top_overlap(a, -a) == 0.0
    assert top_region(a, 0.2).sum() == 20 and top_region(a, 0.2)[-2:].all()
    scores = agreement(a, a)
    assert scores == {"pearson": pytest.approx(1.0), "top_iou": 1.0}


def test_random_maps_score_chance(rng: np.random.Generator) -> None:
    ious = [top_overlap(rng.random((32, 32)), rng.random((32, 32))) for _ in range(50)]
    assert np.mean(ious) == pytest.approx(0.2 / 1.8, abs=0.01)


def test_centre_prior_peaks_in_the_middle() -> None:
    prior = centre_prior(9, 9)
    assert prior.shape == (9, 9) and prior.argmax() == 40
    with pytest.raises(ValueError, match=r"fraction must be in \(0, 1\), got 1.5"):
        top_region(prior, 1.5)
