"""Scene -> images: RGB before simulation, foreground mask, and the frame after simulation.

The camera faces the tower from the front (-y, looking along +y) at a fixed elevation; its target
is the centre of the scene's bounding box and its distance is the smallest that fits the whole box
in view with a margin, so every tower is centred whatever its height. Blocks carry a procedural
wood texture made here with numpy (no downloaded assets); lighting is fixed (see
``goalrl.backends.pybullet_render``). PNG encoding is deterministic: same arrays, same bytes.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np
from PIL import Image

from goalrl.backends.pybullet_render import CameraSpec, Frame, TinyRendererClient
from goalrl.scene import Scene

MIN_IMAGE_SIZE = 32  # px
MAX_IMAGE_SIZE = 800  # px: the paper's resolution
ELEVATION_DEG = 12.0  # camera elevation above the horizontal, degrees
FOV_DEG = 35.0  # vertical field of view, degrees
FRAME_MARGIN = 1.15  # the bounding box fills 1 / margin of the image's smaller side
NEAR_CLIP = 0.1  # m
WOOD_TEXTURE_SIZE = 256  # px: side of the square wood texture
WOOD_TEXTURE_SEED = 20161  # the texture is the same for every dataset
WOOD_LIGHT = np.array([214.0, 168.0, 112.0])  # RGB of early wood
WOOD_DARK = np.array([150.0, 98.0, 52.0])  # RGB of late wood (the rings)
WOOD_RINGS = 10.0  # rings across the texture
WOOD_TURBULENCE = 0.9  # ring distortion, in ring periods
PNG_COMPRESS_LEVEL = 6  # zlib level; fixed so files are byte-identical run to run


@dataclass(frozen=True)
class RenderedScene:
    """Before frame ``rgb`` uint8 (H, W, 3), foreground ``mask`` bool (H, W), ``after`` uint8 or None."""

    rgb: np.ndarray
    mask: np.ndarray
    after: np.ndarray | None


def check_image_size(size: int) -> int:
    """Return ``size`` if it is an int in [MIN_IMAGE_SIZE, MAX_IMAGE_SIZE]; else ValueError."""
    if isinstance(size, bool) or not isinstance(size, int) or not (
        MIN_IMAGE_SIZE <= size <= MAX_IMAGE_SIZE
    ):
        raise ValueError(
            f"image size must be an integer from {MIN_IMAGE_SIZE} to {MAX_IMAGE_SIZE} px, got {size!r}"
        )
    return size


def frame_camera(scene: Scene, size: int) -> CameraSpec:
    """A front-facing camera at ``ELEVATION_DEG`` that centres the scene's bounding box."""
    lo, hi = scene.bounds()
    if not len(scene):
        lo, hi = np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 1.0])
    target = (lo + hi) / 2
    half = (hi - lo) / 2
    tan_half = math.tan(math.radians(FOV_DEG) / 2)
    # The box's half extent across and up the image; its half depth brings its front face closer.
    e = math.radians(ELEVATION_DEG)
    across = half[0]
    up = half[2] * math.cos(e) + half[1] * math.sin(e)
    depth = half[1] * math.cos(e) + half[2] * math.sin(e)
    distance = FRAME_MARGIN * max(across, up) / tan_half + depth
    eye = target + distance * np.array([0.0, -math.cos(e), math.sin(e)])
    far = distance + 10 * float(np.linalg.norm(half)) + 10.0
    return CameraSpec(tuple(eye.tolist()), tuple(target.tolist()), FOV_DEG, size, size, NEAR_CLIP, far)


def wood_texture(size: int = WOOD_TEXTURE_SIZE) -> np.ndarray:
    """Procedural wood, uint8 (size, size, 3): distorted growth rings plus fine grain along u."""
    rng = np.random.default_rng(WOOD_TEXTURE_SEED)
    v, u = np.mgrid[0:size, 0:size] / size
    turbulence = _smooth_noise(rng, size, cells=(3, 8)) + 0.5 * _smooth_noise(rng, size, cells=(6, 16))
    rings = 0.5 + 0.5 * np.sin(2 * math.pi * (WOOD_RINGS * v + 0.3 * u + WOOD_TURBULENCE * turbulence))
    rings = rings**3  # thin dark late-wood bands
    grain = _smooth_noise(rng, size, cells=(size // 2, 6))  # streaks: fast across, slow along u
    shade = np.clip(rings + 0.25 * grain, 0.0, 1.0)[..., None]
    colour = WOOD_LIGHT * (1 - shade) + WOOD_DARK * shade
    return np.clip(np.rint(colour), 0, 255).astype(np.uint8)


def _smooth_noise(rng: np.random.Generator, size: int, cells: tuple[int, int]) -> np.ndarray:
    """Value noise in [-1, 1], shape (size, size): a (rows, cols) random grid, bilinearly upsampled."""
    grid = rng.uniform(-1.0, 1.0, size=(cells[0] + 1, cells[1] + 1))
    rows = np.linspace(0, cells[0], size)
    cols = np.linspace(0, cells[1], size)
    across = np.array([np.interp(cols, np.arange(cells[1] + 1), r) for r in grid])
    return np.array([np.interp(rows, np.arange(cells[0] + 1), c) for c in across.T]).T


class Renderer:
    """Draws scenes at ``size`` x ``size`` px; holds one TinyRenderer client (call ``close``)."""

    def __init__(self, size: int) -> None:
        self.size = check_image_size(size)
        self._client = TinyRendererClient(wood_texture())

    def render(
        self, scene: Scene, final_poses: tuple[np.ndarray, np.ndarray] | None = None
    ) -> RenderedScene:
        """Before frame + mask of ``scene``; the after frame when ``final_poses`` (centres (N, 3) m,
        quaternions (N, 4) xyzw) are given. Both frames use the same camera (framed on ``scene``)."""
        camera = frame_camera(scene, self.size)
        if final_poses is None:
            before: Frame = self._client.draw(scene, camera)
            return RenderedScene(before.rgb, before.mask, None)
        before, after = self._client.draw_before_after(scene, camera, final_poses)
        return RenderedScene(before.rgb, before.mask, after)

    def close(self) -> None:
        self._client.close()


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a uint8 (H, W, 3) image or a bool / uint8 (H, W) mask (True -> 255)."""
    if image.dtype == bool:
        image = image.astype(np.uint8) * 255
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()
