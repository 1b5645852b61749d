"""Rendering: image size limits, wood texture, the fixed and the fit camera, mask, after frame."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from PIL import Image

from goalrl.backends import make_backend
from goalrl.scene import Block, Scene
from goalrl.towers.render import (
    FIXED_DISTANCE,
    FOV_DEG,
    MAX_IMAGE_SIZE,
    Renderer,
    check_image_size,
    encode_png,
    fixed_camera,
    frame_camera,
    pixels_per_metre,
    wood_texture,
)
from goalrl.towers.sampling import SCENE_GROUPS, sample_tower, scene_rng

SIZE = (3.0, 1.0, 1.0)
OVERHANG = Scene((Block((0, 0, 0.5), SIZE), Block((1.9, 0, 1.5), SIZE)))  # top block past the edge
COLUMN = Scene(tuple(Block((0, 0, 0.5 + k), SIZE) for k in range(3)))


@pytest.fixture(scope="module")
def renderer():
    """The fit camera: each tower fills the frame (appearance tests need the pixels)."""
    r = Renderer(64, frame_camera)
    yield r
    r.close()


@pytest.fixture(scope="module")
def fixed():
    r = Renderer(64)  # the default: the fixed camera
    yield r
    r.close()


@pytest.mark.parametrize("size", [0, 31, 801, 1.5, True, "224"])
def test_image_size_out_of_range_is_refused(size) -> None:
    with pytest.raises(ValueError, match=rf"^image size must be an integer from 32 to 800 px, got {size!r}$"):
        check_image_size(size)


def test_wood_texture_is_deterministic_wood_coloured_and_grained() -> None:
    tex = wood_texture()
    assert tex.shape == (256, 256, 3) and tex.dtype == np.uint8
    assert np.array_equal(tex, wood_texture())
    r, g, b = (tex[..., k].astype(float).mean() for k in range(3))
    assert r > g > b  # brown
    assert tex.astype(float).std(axis=(0, 1)).min() > 8  # rings, not a flat colour


@pytest.mark.parametrize("group", ["4B-2D-Uni", "14B-2D-NonUni", "14B-3D-Uni"])
def test_fit_camera_puts_the_whole_tower_in_view_centred_and_filling_it(renderer, group: str) -> None:
    scene = sample_tower(group, scene_rng(0, group, 0))
    mask = renderer.render(scene).mask
    ys, xs = np.nonzero(mask)
    assert mask.shape == (64, 64) and mask.dtype == bool
    assert xs.min() > 0 and xs.max() < 63 and ys.min() > 0 and ys.max() < 63  # touches no border
    assert abs((xs.min() + xs.max()) / 2 - 31.5) < 6 and abs((ys.min() + ys.max()) / 2 - 31.5) < 6
    assert max(xs.max() - xs.min(), ys.max() - ys.min()) > 0.6 * 64  # and fills the frame


def test_mask_covers_the_wood_and_nothing_else(renderer) -> None:
    out = renderer.render(COLUMN)
    rgb = out.rgb.astype(int)
    assert out.rgb.shape == (64, 64, 3) and out.rgb.dtype == np.uint8
    redness = rgb[..., 0] - rgb[..., 2]
    assert redness[out.mask].mean() > 40  # wood is brown
    assert redness[~out.mask].mean() < 10  # ground and sky are grey / white


def test_after_frame_shows_the_collapse_and_a_stable_tower_unchanged(renderer) -> None:
    backend = make_backend("pybullet")
    moved = {}
    for name, scene in (("overhang", OVERHANG), ("column", COLUMN)):
        r = backend.check_stability(scene, early_exit=False)  # final poses at t = 2 s
        out = renderer.render(scene, (r.extra["final_centers"], r.extra["final_quaternions"]))
        moved[name] = np.abs(out.after.astype(int) - out.rgb.astype(int)).mean()
    backend.close()
    assert moved["column"] < 0.5
    assert moved["overhang"] > 5


def test_rendering_and_png_encoding_are_deterministic(renderer) -> None:
    scene = sample_tower("6B-3D-NonUni", scene_rng(1, "6B-3D-NonUni", 0))
    a, b = renderer.render(scene), renderer.render(scene)
    assert encode_png(a.rgb) == encode_png(b.rgb) and encode_png(a.mask) == encode_png(b.mask)
    mask_png = Image.open(io.BytesIO(encode_png(a.mask)))
    assert mask_png.mode == "L" and set(np.unique(np.asarray(mask_png))) <= {0, 255}


def test_fixed_camera_has_one_scale_for_every_group() -> None:
    scenes = [sample_tower(g, scene_rng(0, g, 0)) for g in SCENE_GROUPS]
    fixed_ppm = [pixels_per_metre(fixed_camera(s, 224)) for s in scenes]
    want = 112 / (FIXED_DISTANCE * math.tan(math.radians(FOV_DEG) / 2))  # 5.92 px/m
    assert max(fixed_ppm) - min(fixed_ppm) < 1e-9 and abs(fixed_ppm[0] - want) < 1e-9
    fit_ppm = [pixels_per_metre(frame_camera(s, 224)) for s in scenes]
    assert max(fit_ppm) > 3 * min(fit_ppm)  # the zoom per tower the fixed camera replaces


def test_fixed_camera_draws_a_block_the_same_size_in_a_short_and_a_tall_tower() -> None:
    one = Scene((Block((0, 0, 0.5), SIZE),))
    tall = Scene(tuple(Block((0, 0, 0.5 + k), SIZE) for k in range(12)))
    r = Renderer(224)
    widths = []
    for scene in (one, tall):
        mask = r.render(scene).mask
        rows = np.nonzero(mask.any(axis=1))[0]
        widths.append(int(mask[rows[-1] - 2].sum()))  # a row through the bottom block
    r.close()
    ppm = pixels_per_metre(fixed_camera(one, 224))
    assert abs(widths[0] - widths[1]) <= 1 and abs(widths[0] - 3 * ppm) <= 2  # 3 m long: 18 px


@pytest.mark.parametrize("group", ["14B-2D-Uni", "14B-2D-NonUni", "14B-3D-NonUni"])
def test_fixed_camera_fits_the_tallest_groups_towers(fixed, group: str) -> None:
    for i in range(6):
        ys, xs = np.nonzero(fixed.render(sample_tower(group, scene_rng(3, group, i))).mask)
        assert xs.min() > 0 and xs.max() < 63 and ys.min() > 0 and ys.max() < 63  # no border
        assert abs((xs.min() + xs.max()) / 2 - 31.5) < 3  # centred across


def test_paper_resolution_800() -> None:
    r = Renderer(MAX_IMAGE_SIZE)
    out = r.render(COLUMN)
    r.close()
    assert out.rgb.shape == (800, 800, 3) and out.mask.sum() > 0.002 * 800 * 800
    assert abs(pixels_per_metre(out.camera) - 3.57 * pixels_per_metre(fixed_camera(COLUMN, 224))) < 0.1


def test_fixed_camera_puts_the_horizon_on_one_row_whatever_the_tower(fixed) -> None:
    short = Scene((Block((0, 0, 0.5), SIZE),))
    tall = Scene(tuple(Block((0, 0, 0.5 + k), SIZE) for k in range(20)))
    rows = []
    for scene in (short, tall):
        sky = (fixed.render(scene).rgb.astype(int).min(axis=2) > 240)[:, 2]  # the left column
        rows.append(int(np.nonzero(~sky)[0][0]))  # first ground row
    assert abs(rows[0] - rows[1]) <= 1 and 5 < rows[0] < 20  # 64 px: about 13 px of sky


def test_a_renderer_leaves_no_texture_file_even_when_killed(tmp_path) -> None:
    """The wood texture reaches pybullet through a temporary PNG deleted at once, so a render
    worker killed with SIGKILL mid-run leaves no /tmp/goalrl-wood-*.png behind."""
    import os
    import signal
    import subprocess
    import sys

    env = {**os.environ, "TMPDIR": str(tmp_path)}
    code = ("from goalrl.towers.render import Renderer\n"
            "from goalrl.towers.sampling import sample_tower, scene_rng\n"
            "r = Renderer(32)\nr.render(sample_tower('4B-2D-Uni', scene_rng(0, '4B-2D-Uni', 0)))\n"
            "print('drawn', flush=True)\nimport time\ntime.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "drawn"
        assert list(tmp_path.glob("goalrl-wood-*")) == []  # gone while the worker still draws
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert list(tmp_path.glob("goalrl-wood-*")) == []
