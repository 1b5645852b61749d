"""Single-block stacking test scenes: six single-layer structures, a "real-world" look, ground truth.

The paper's real-world table has six single-layer structures of wooden blocks photographed by a
fixed camera. Here they are built in pybullet at robot scale (the training towers' 3 x 1 x 1
blocks scaled by ``UNIT`` m, so Baxter can reach them) and rendered with a look unlike the training
data, to imitate the domain gap: painted blocks instead of wood, a camera of another aspect ratio
with jittered pose and field of view, a global lighting change (per-channel gain, offset, gamma)
and sensor noise. The empty scene is rendered by the same camera for background subtraction.

Ground truth of a candidate: the block put at the candidate's world position, resting on the
highest block under it, labelled by the pybullet stability backend (2 s at 1000 Hz, tau).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from goalrl.backends import make_backend
from goalrl.backends.pybullet_render import CameraSpec, TinyRendererClient
from goalrl.placement.candidates import Candidate, Surface
from goalrl.scene import Block, Scene
from goalrl.towers.render import frame_camera

UNIT = 0.03  # m: one training-block unit; blocks are 3 x 1 x 1 units (0.09 x 0.03 x 0.03 m)
LYING = (3.0, 1.0, 1.0)  # units: the block of the training towers, long side along x
STANDING = (1.0, 1.0, 3.0)  # units: the same block turned upright ("vertical" placement)
# Six structures: each block is (x offset of its centre in units, "on" = index of the block below
# it, or -1 for the ground). Shapes vary like the paper's: piles, bridges, offsets, 3-6 blocks.
STRUCTURES: tuple[tuple[tuple[float, int], ...], ...] = (
    ((0.0, -1), (1.0, 0), (1.8, 1)),
    ((-1.6, -1), (1.6, -1), (0.0, 0)),
    ((0.0, -1), (-0.9, 0), (-0.3, 1), (0.6, 2)),
    ((-1.7, -1), (1.7, -1), (-0.8, 0), (0.6, 2)),
    ((0.0, -1), (3.2, -1), (1.6, 0), (2.8, 2), (3.2, 3)),
    ((-3.2, -1), (0.0, -1), (3.2, -1), (-1.6, 0), (1.6, 1), (0.0, 3)),
)
IMAGE_SIZE = (320, 240)  # px (width, height): a 4:3 camera, unlike the square training renders
HEADROOM = 4.0  # units above the structure kept in view (room for a standing block)
CAMERA_JITTER = 0.03  # fraction of the camera distance: eye and target jitter (uniform, per axis)
FOV_JITTER = 2.0  # degrees: field-of-view jitter (uniform)
GAIN_RANGE = (0.75, 1.25)  # per-channel lighting gain (uniform)
OFFSET_RANGE = (-20.0, 20.0)  # grey levels: global lighting offset (uniform)
GAMMA_RANGE = (0.8, 1.25)  # tone curve exponent (uniform)
NOISE_STD = 3.0  # grey levels: sensor noise (Gaussian, independent per image)
PAINT_COLOURS = ((196, 64, 52), (58, 110, 180), (230, 190, 60), (90, 160, 90))  # RGB
STRUCTURE_TOUCH = 1e-9  # m: x-overlap that counts as resting on a block


@dataclass(frozen=True)
class TestScene:
    """One rendered test scene: the structure, the camera, the RGB of it and of the empty scene."""

    index: int
    structure: Scene
    camera: CameraSpec
    image: np.ndarray
    background: np.ndarray


def build_structure(index: int, unit: float = UNIT) -> Scene:
    """Structure ``index`` (0-5) as a Scene of lying blocks (m), in the plane y = 0."""
    if not 0 <= index < len(STRUCTURES):
        raise ValueError(f"test scene index must be 0-{len(STRUCTURES) - 1}, got {index}")
    size = _scaled(LYING, unit)
    blocks: list[Block] = []
    for x, on in STRUCTURES[index]:
        bottom = 0.0 if on < 0 else blocks[on].top
        blocks.append(Block(center=(x * unit, 0.0, bottom + size[2] / 2), size=size))
    return Scene(tuple(blocks), meta={"test_scene": index, "unit_m": unit}).validate()


def render_test_scene(index: int, rng: np.random.Generator, unit: float = UNIT) -> TestScene:
    """Structure ``index`` and the empty scene photographed by one jittered camera, new look."""
    structure = build_structure(index, unit)
    camera = jittered_camera(structure, unit, rng)
    look = _Look.sample(rng)
    client = TinyRendererClient(texture=painted_texture(rng))
    try:
        image = client.draw(structure, camera, with_mask=False).rgb
        background = client.draw(Scene(()), camera, with_mask=False).rgb
    finally:
        client.close()
    return TestScene(index, structure, camera, look.apply(image, rng), look.apply(background, rng))


def jittered_camera(structure: Scene, unit: float, rng: np.random.Generator) -> CameraSpec:
    """The front camera framing the structure plus ``HEADROOM``, with its pose and fov jittered."""
    lo, hi = structure.bounds()
    room = Block(center=((lo[0] + hi[0]) / 2, 0.0, hi[2] + HEADROOM * unit / 2),
                 size=(hi[0] - lo[0], hi[1] - lo[1], HEADROOM * unit))
    base = frame_camera(Scene((*structure.blocks, room)), IMAGE_SIZE[1])
    eye, target = np.array(base.eye), np.array(base.target)
    scale = CAMERA_JITTER * float(np.linalg.norm(eye - target))
    return dataclasses.replace(
        base, eye=tuple((eye + rng.uniform(-scale, scale, 3)).tolist()),
        target=tuple((target + rng.uniform(-scale, scale, 3)).tolist()),
        fov_deg=base.fov_deg + rng.uniform(-FOV_JITTER, FOV_JITTER),
        width=IMAGE_SIZE[0], height=IMAGE_SIZE[1],
    )


def painted_texture(rng: np.random.Generator, size: int = 64) -> np.ndarray:
    """A painted-block texture, uint8 (size, size, 3): one paint colour with brush-stroke noise."""
    colour = np.array(PAINT_COLOURS[rng.integers(len(PAINT_COLOURS))], dtype=np.float64)
    strokes = rng.normal(0.0, 12.0, size=(size, 1, 1)) + rng.normal(0.0, 4.0, size=(size, size, 1))
    return np.clip(colour + strokes, 0, 255).astype(np.uint8)


def project(camera: CameraSpec, points: np.ndarray) -> np.ndarray:
    """Pixel coordinates (x, y) (N, 2) of world points (N, 3) m; y grows downwards."""
    forward, right, up = _basis(camera)
    d = np.atleast_2d(points) - np.array(camera.eye)
    focal = camera.height / 2 / math.tan(math.radians(camera.fov_deg) / 2)
    depth = d @ forward
    return np.stack([camera.width / 2 + focal * (d @ right) / depth,
                     camera.height / 2 - focal * (d @ up) / depth], axis=1)


def back_project(camera: CameraSpec, pixel: tuple[float, float], plane_y: float) -> np.ndarray:
    """World point (3,) m where the ray through ``pixel`` meets the vertical plane y = ``plane_y``."""
    forward, right, up = _basis(camera)
    focal = camera.height / 2 / math.tan(math.radians(camera.fov_deg) / 2)
    ray = (forward * focal + right * (pixel[0] - camera.width / 2)
           - up * (pixel[1] - camera.height / 2))
    eye = np.array(camera.eye)
    return eye + ray * (plane_y - eye[1]) / ray[1]


def block_pixels(camera: CameraSpec, surface: Surface, unit: float = UNIT) -> tuple[float, float]:
    """(long, short) side in px of a block seen on ``surface`` (on the structure's back plane)."""
    at = back_project(camera, ((surface.x0 + surface.x1) / 2, surface.y), unit * LYING[1] / 2)
    long_ = at + (LYING[0] * unit, 0.0, 0.0)
    short = at + (0.0, 0.0, LYING[2] * unit)
    px = project(camera, np.stack([at, long_, short]))
    return float(np.linalg.norm(px[1] - px[0])), float(np.linalg.norm(px[2] - px[0]))


def candidate_block(structure: Scene, camera: CameraSpec, candidate: Candidate,
                    unit: float = UNIT) -> Block:
    """The world block of ``candidate``: x from its pixel centre, resting on the highest block."""
    at = back_project(camera, (candidate.center_x, candidate.y1), unit * LYING[1] / 2)
    size = _scaled(LYING if candidate.configuration == "horizontal" else STANDING, unit)
    lo, hi = at[0] - size[0] / 2, at[0] + size[0] / 2
    tops = [b.top for b in structure.blocks
            if min(hi, b.center[0] + b.size[0] / 2) - max(lo, b.center[0] - b.size[0] / 2)
            > STRUCTURE_TOUCH]
    bottom = max(tops, default=0.0)
    return Block(center=(float(at[0]), 0.0, bottom + size[2] / 2), size=size)


def ground_truth(structure: Scene, block: Block) -> bool:
    """True when the structure with ``block`` added stays within tau for 2 s (pybullet)."""
    backend = make_backend("pybullet")
    try:
        return backend.check_stability(Scene((*structure.blocks, block))).stable
    finally:
        backend.close()


@dataclass(frozen=True)
class _Look:
    gain: np.ndarray
    offset: float
    gamma: float

    @classmethod
    def sample(cls, rng: np.random.Generator) -> _Look:
        return cls(rng.uniform(*GAIN_RANGE, size=3), float(rng.uniform(*OFFSET_RANGE)),
                   float(rng.uniform(*GAMMA_RANGE)))

    def apply(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        x = (image.astype(np.float64) / 255.0) ** self.gamma * 255.0 * self.gain + self.offset
        x += rng.normal(0.0, NOISE_STD, size=x.shape)
        return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def _scaled(units: tuple[float, float, float], unit: float) -> tuple[float, float, float]:
    return (units[0] * unit, units[1] * unit, units[2] * unit)


def _basis(camera: CameraSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    forward = np.array(camera.target) - np.array(camera.eye)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, camera.up)
    right /= np.linalg.norm(right)
    return forward, right, np.cross(right, forward)
