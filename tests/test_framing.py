"""The group camera: one scale per group, the towers filling the image, whole in view, centred."""

from __future__ import annotations

import numpy as np
import pytest

from goalrl.towers import framing
from goalrl.towers.jobs import CAMERAS, GenerateConfig
from goalrl.towers.render import Renderer, fixed_camera, pixels_per_metre
from goalrl.towers.sampling import SCENE_GROUPS, sample_tower, scene_rng


@pytest.fixture(scope="module")
def renderer():
    r = Renderer(64)
    yield r
    r.close()


def _mask(renderer: Renderer, group: str, i: int) -> np.ndarray:
    scene = sample_tower(group, scene_rng(0, group, i))
    return renderer.render(scene, camera=framing.group_camera(scene, 64, group=group)).mask


def test_the_group_camera_is_the_default_of_new_datasets() -> None:
    assert GenerateConfig(groups=("4B-2D-Uni",), per_group=2).camera == "group"
    assert CAMERAS.get("group") is framing.group_camera


def test_every_group_of_the_default_generator_is_calibrated() -> None:
    assert set(framing.CALIBRATED["dropper"]) == set(SCENE_GROUPS)


def test_one_scale_within_a_group_and_closer_for_short_towers() -> None:
    for group in ("4B-3D-Uni", "14B-2D-Uni"):
        scales = {round(pixels_per_metre(framing.group_camera(
            sample_tower(group, scene_rng(0, group, i)), 224, group=group)), 9) for i in range(5)}
        assert len(scales) == 1
        assert abs(scales.pop() - framing.group_pixels_per_metre(group, 224)) < 1e-6
    fixed = pixels_per_metre(fixed_camera(sample_tower("4B-3D-Uni", scene_rng(0, "4B-3D-Uni", 0)), 224))
    assert framing.group_pixels_per_metre("4B-3D-Uni", 224) > 3 * fixed


@pytest.mark.parametrize("group", ["4B-2D-Uni", "4B-3D-NonUni", "6B-3D-Uni", "14B-2D-NonUni"])
def test_the_towers_fill_the_image_whole_and_centred(renderer, group: str) -> None:
    sides = []
    for i in range(8):
        ys, xs = np.nonzero(_mask(renderer, group, i))
        assert xs.min() > 0 and xs.max() < 63 and ys.min() > 0 and ys.max() < 63  # no border
        sides.append(max(ys.max() - ys.min() + 1, xs.max() - xs.min() + 1) / 64)
    assert np.median(sides) >= 0.35  # the fixed camera: 0.15 for 4B groups


def test_the_calibration_is_what_the_table_says() -> None:
    assert framing.calibrate("4B-2D-Uni", "dropper") == framing.CALIBRATED["dropper"]["4B-2D-Uni"]


def test_the_group_camera_needs_the_group() -> None:
    scene = sample_tower("4B-2D-Uni", scene_rng(0, "4B-2D-Uni", 0))
    with pytest.raises(ValueError, match=r"^the group camera needs the scene's group \(group=\.\.\.\)$"):
        framing.group_camera(scene, 64)
    with pytest.raises(ValueError):
        framing.group_distance("5B-2D-Uni")
