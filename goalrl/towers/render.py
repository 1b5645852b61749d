"""Scene -> images: RGB before simulation, foreground mask, and the frame after simulation.

The camera faces the tower from the front (-y, looking along +y) at a fixed elevation and aims at
the centre of the scene's bounding box, so every tower is centred. Its distance is set by the
dataset's camera mode (``towers.jobs.CAMERAS``):

- ``fixed_camera`` ("fixed", the default of datasets made before the group camera): one distance for every scene group, ``FIXED_DISTANCE`` m, so a
  block has the same size in pixels in a 4-block and a 14-block image. ``pixels_per_metre`` (the
  image scale in the plane through the target, square to the view axis) is then the same for
  every tower: ``size / 2 / (FIXED_DISTANCE * tan(FOV_DEG / 2))``, 5.92 px/m at 224 px.
  ``FIXED_DISTANCE`` is the 99th percentile of the distance ``frame_camera`` picks, in the group of
  the tallest towers (14B-2D-NonUni, 1000 dropper draws), so at least 99 % of every group's towers
  fit in ``1 / FRAME_MARGIN`` of the image; the rest are cut at the top and bottom.
- ``framing.group_camera`` ("group", the default of new datasets): one distance per scene group,
  so that the group's towers fill the image (``goalrl.towers.framing``).
- ``frame_camera`` ("fit"): the smallest distance that fits the scene's box in view with a margin
  (a zoom per tower: datasets made before the fixed camera, single-block stacking's scenes).

Blocks carry a procedural wood texture made here with numpy (no downloaded assets); lighting is
fixed (see ``goalrl.backends.pybullet_render``). PNG encoding is deterministic: same arrays, same
bytes.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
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
FIXED_DISTANCE = 60.0  # m: the fixed camera's distance to the tower centre (see the docstring)
FIXED_NEAR, FIXED_FAR = 1.0, 2000.0  # m: the fixed camera's clip planes (its ground reaches far)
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
    """Before frame ``rgb`` uint8 (H, W, 3), foreground ``mask`` bool (H, W), ``after`` uint8 or
    None, and the ``camera`` that took them."""

    rgb: np.ndarray
    mask: np.ndarray
    after: np.ndarray | None
    camera: CameraSpec


# (scene, image side px, *, group=..., generator=...) -> the camera; the fixed and fit rules ignore
# the scene's group and generator, the group rule (goalrl.towers.framing) needs them
CameraRule = Callable[..., CameraSpec]


def check_image_size(size: int) -> int:
    """Return ``size`` if it is an int in [MIN_IMAGE_SIZE, MAX_IMAGE_SIZE]; else ValueError."""
    if isinstance(size, bool) or not isinstance(size, int) or not (
        MIN_IMAGE_SIZE <= size <= MAX_IMAGE_SIZE
    ):
        raise ValueError(
            f"image size must be an integer from {MIN_IMAGE_SIZE} to {MAX_IMAGE_SIZE} px, got {size!r}"
        )
    return size


def frame_camera(scene: Scene, size: int, **_context: object) -> CameraSpec:
    """The "fit" camera: front-facing at ``ELEVATION_DEG``, centred on the scene's bounding box, as
    close as fits the whole box in ``1 / FRAME_MARGIN`` of the image."""
    lo, hi = _box(scene)
    return _front_camera(lo, hi, fit_distance(lo, hi), size)


def fixed_camera(scene: Scene, size: int, **_context: object) -> CameraSpec:
    """The "fixed" camera: as ``frame_camera`` but always ``FIXED_DISTANCE`` m from the box centre,
    with fixed clip planes and the ground drawn out to the far one, so the horizon is at the same
    image row in every picture (the view direction never changes)."""
    return camera_at(scene, size, FIXED_DISTANCE)


def camera_at(
    scene: Scene, size: int, distance: float, direction: np.ndarray | None = None,
    fov_deg: float = FOV_DEG,
) -> CameraSpec:
    """The one builder of the cameras that keep a scale (fixed, group, the views): aimed at the
    centre of the scene's box from ``distance`` m along ``direction`` (None: the front at
    ``ELEVATION_DEG``, ``front_direction``), ``size`` x ``size`` px, the fixed clip planes and the
    ground drawn out to the far one."""
    lo, hi = _box(scene)
    target = (lo + hi) / 2
    unit = front_direction(math.radians(ELEVATION_DEG)) if direction is None else direction
    eye = target + distance * unit
    return CameraSpec(tuple(eye.tolist()), tuple(target.tolist()), fov_deg, size, size,
                      FIXED_NEAR, FIXED_FAR, backdrop=True)


def fit_distance(lo: np.ndarray, hi: np.ndarray, margin: float = FRAME_MARGIN) -> float:
    """Eye-to-centre distance (m) that fits the box ``lo``..``hi`` in ``1 / margin`` of a square
    image: its half extents across and up the image set it; its half depth brings its front closer."""
    half = (hi - lo) / 2
    e = math.radians(ELEVATION_DEG)
    up = half[2] * math.cos(e) + half[1] * math.sin(e)
    depth = half[1] * math.cos(e) + half[2] * math.sin(e)
    return margin * max(float(half[0]), up) / math.tan(math.radians(FOV_DEG) / 2) + depth


def pixels_per_metre(camera: CameraSpec) -> float:
    """Image scale (px per m) in the plane through the camera's target, square to its view axis."""
    focal = camera.height / 2 / math.tan(math.radians(camera.fov_deg) / 2)
    return focal / float(np.linalg.norm(np.subtract(camera.eye, camera.target)))


def _box(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    if not len(scene):
        return np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 1.0])
    return scene.bounds()


def _front_camera(lo: np.ndarray, hi: np.ndarray, distance: float, size: int) -> CameraSpec:
    target = (lo + hi) / 2
    e = math.radians(ELEVATION_DEG)
    eye = target + distance * front_direction(e)
    far = distance + 10 * float(np.linalg.norm((hi - lo) / 2)) + 10.0
    return CameraSpec(tuple(eye.tolist()), tuple(target.tolist()), FOV_DEG, size, size, NEAR_CLIP, far)


def front_direction(elevation: float) -> np.ndarray:
    """Unit vector from a front camera's target to its eye at ``elevation`` radians."""
    return np.array([0.0, -math.cos(elevation), math.sin(elevation)])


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
    """Draws scenes at ``size`` x ``size`` px with the ``camera`` rule (``fixed_camera`` or
    ``frame_camera``); holds one TinyRenderer client (call ``close``)."""

    def __init__(self, size: int, camera: CameraRule = fixed_camera) -> None:
        self.size = check_image_size(size)
        self.camera = camera
        self._client = TinyRendererClient(wood_texture())

    def render(
        self, scene: Scene, final_poses: tuple[np.ndarray, np.ndarray] | None = None,
        camera: CameraSpec | None = None,
    ) -> RenderedScene:
        """Before frame + mask of ``scene``; the after frame when ``final_poses`` (centres (N, 3) m,
        quaternions (N, 4) xyzw) are given. Both frames use the same camera: ``camera``, or the
        renderer's rule placed for ``scene``."""
        camera = self.camera(scene, self.size) if camera is None else camera
        if final_poses is None:
            before: Frame = self._client.draw(scene, camera)
            return RenderedScene(before.rgb, before.mask, None, camera)
        before, after = self._client.draw_before_after(scene, camera, final_poses)
        return RenderedScene(before.rgb, before.mask, after, camera)

    def close(self) -> None:
        self._client.close()


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a uint8 (H, W, 3) image or a bool / uint8 (H, W) mask (True -> 255)."""
    if image.dtype == bool:
        image = image.astype(np.uint8) * 255
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()
