"""Single-block test scenes: stable structures, mask extraction on a render, candidates, ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from goalrl.backends import make_backend
from goalrl.backends.pybullet_render import TinyRendererClient
from goalrl.placement import scenes as sb
from goalrl.placement.candidates import foreground_mask, make_candidates, top_surface

REACH_X = 0.2  # m: |x| Baxter's right arm covers in the work plane (see docs/robot.md)


@pytest.fixture(scope="module")
def scene0():
    return sb.render_test_scene(0, np.random.default_rng(7))


def test_structures_stand_and_lie_within_reach():
    backend = make_backend("pybullet")
    for i in range(len(sb.STRUCTURES)):
        s = sb.build_structure(i)
        assert 3 <= len(s) <= 6 and s.is_single_layer()
        assert backend.check_stability(s).stable, i
        lo, hi = s.bounds()
        assert lo[0] > -REACH_X and hi[0] < REACH_X
    backend.close()
    with pytest.raises(ValueError, match="0-5"):
        sb.build_structure(6)


def test_mask_from_background_subtraction_matches_the_renderer_segmentation(scene0):
    client = TinyRendererClient()
    truth = client.draw(scene0.structure, scene0.camera).mask
    client.close()
    mask = foreground_mask(scene0.image, scene0.background)
    iou = (mask & truth).sum() / (mask | truth).sum()
    assert iou > 0.9


def test_projection_round_trips_on_a_plane(scene0):
    point = np.array([0.03, 0.015, 0.07])
    px = sb.project(scene0.camera, point[None])[0]
    np.testing.assert_allclose(sb.back_project(scene0.camera, tuple(px), 0.015), point, atol=1e-9)


def test_candidates_land_on_the_top_block(scene0):
    surface = top_surface(foreground_mask(scene0.image, scene0.background))
    cands = make_candidates(surface, sb.block_pixels(scene0.camera, surface))
    top = max(scene0.structure.blocks, key=lambda b: b.top)
    xs = [sb.candidate_block(scene0.structure, scene0.camera, c).center[0] for c in cands[:9]]
    half = top.size[0] / 2
    expected = top.center[0] - half + (np.arange(9) + 0.5) * 2 * half / 9
    np.testing.assert_allclose(xs, expected, atol=0.004)  # 4 mm: about one pixel
    bottoms = [sb.candidate_block(scene0.structure, scene0.camera, c).bottom for c in cands]
    np.testing.assert_allclose(bottoms, top.top, atol=1e-12)


def test_ground_truth_left_of_a_leaning_pile_stands_right_falls(scene0):
    surface = top_surface(foreground_mask(scene0.image, scene0.background))
    cands = make_candidates(surface, sb.block_pixels(scene0.camera, surface))
    left, right = cands[0], cands[8]
    assert sb.ground_truth(scene0.structure, sb.candidate_block(scene0.structure, scene0.camera, left))
    assert not sb.ground_truth(scene0.structure,
                               sb.candidate_block(scene0.structure, scene0.camera, right))


def test_same_seed_same_pixels():
    a = sb.render_test_scene(3, np.random.default_rng(1))
    b = sb.render_test_scene(3, np.random.default_rng(1))
    assert np.array_equal(a.image, b.image) and np.array_equal(a.background, b.background)


@pytest.mark.slow
def test_baxter_places_a_stable_candidate_and_fails_an_unstable_one(scene0):
    from goalrl.robot.place import LANDING_TOLERANCE, place_block

    surface = top_surface(foreground_mask(scene0.image, scene0.background))
    cands = make_candidates(surface, sb.block_pixels(scene0.camera, surface))
    good = sb.candidate_block(scene0.structure, scene0.camera, cands[0])
    r = place_block(scene0.structure, good, np.random.default_rng(0), jitter=0.0)
    assert r.success and len(r.attempts) == 1
    assert r.attempts[0].landed_error < LANDING_TOLERANCE
    bad = sb.candidate_block(scene0.structure, scene0.camera, cands[8])
    r = place_block(scene0.structure, bad, np.random.default_rng(0), attempts=2)
    assert not r.success and len(r.attempts) == 2
    assert r.attempts[0].structure_displacement > r.tau
    assert not np.array_equal(r.attempts[0].offset, r.attempts[1].offset)


def test_evaluate_scene_prediction_only(scene0, tmp_path):
    from goalrl.placement.evaluation import evaluate_scene, summarize

    result = evaluate_scene(scene0, lambda paths: [1.0] * len(paths), tmp_path)
    summary = summarize(result)
    truth = [o.truth for o in result.outcomes]
    assert summary["horizontal"]["prediction_accuracy"] == pytest.approx(np.mean(truth[:9]))
    assert summary["horizontal"]["oracle_accuracy"] == 1.0
    assert summary["vertical"]["manipulation_success"] is None
    assert summary["horizontal"]["com_baseline_stable"] == 1


@pytest.mark.slow
def test_evaluate_scene_end_to_end_with_baxter(scene0, tmp_path):
    from goalrl.placement.evaluation import evaluate_scene, summarize

    def first_only(paths):  # predicts only the left-most horizontal candidate stable
        return [1.0] + [0.0] * (len(paths) - 1)

    result = evaluate_scene(scene0, first_only, tmp_path, rng=np.random.default_rng(0))
    summary = summarize(result)
    placed = [o for o in result.outcomes if o.placed is not None]
    assert len(placed) == 1 and placed[0].placed and placed[0].truth
    h = summary["horizontal"]
    assert h["successful_placements"] == 1
    assert h["manipulation_success"] == pytest.approx(1 / h["ground_truth_stable"])
    assert summary["vertical"]["successful_placements"] == 0


@pytest.mark.slow
def test_place_stable_tries_the_turned_down_stable_candidates_only(scene0, tmp_path):
    from goalrl.placement.evaluation import evaluate_scene, summarize

    result = evaluate_scene(scene0, lambda paths: [0.0] * len(paths), tmp_path,
                            rng=np.random.default_rng(0), max_placements=0, place_stable=True)
    tried = [o for o in result.outcomes if o.placed is not None]
    assert tried and all(o.truth and not o.predicted for o in tried)
    assert len(tried) == sum(o.truth for o in result.outcomes)
    h = summarize(result)["horizontal"]
    assert h["successful_placements"] == 0 and h["manipulation_success"] == 0.0  # none predicted
    assert h["stable_tried"] == h["ground_truth_stable"] and h["stable_placed"] >= 1
