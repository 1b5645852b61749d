"""All pybullet rendering calls: TinyRenderer (CPU, deterministic) in a DIRECT client.

The scene's bodies are built with ``goalrl.backends.pybullet3d.load_scene`` so the picture shows
exactly what the stability check simulates. Everything engine-free (camera placement, textures,
PNG files) lives in ``goalrl.towers.render``.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np
from PIL import Image

from goalrl.backends.engine import pybullet as p
from goalrl.backends.pybullet3d import load_scene
from goalrl.scene import Scene

LIGHT_DIRECTION = (-0.6, -1.0, 1.6)  # from the scene towards the light: front-left, above
LIGHT_COLOR = (1.0, 1.0, 1.0)
LIGHT_DISTANCE = 30.0  # m: distance of the (directional) light used for shadows
SHADOWS = 0  # TinyRenderer's shadow map gives moire "acne" on the ground at our scale: off
LIGHT_AMBIENT = 0.55  # TinyRenderer lighting coefficients (dimensionless)
LIGHT_DIFFUSE = 0.45
LIGHT_SPECULAR = 0.05
BLOCK_RGBA_TEXTURED = (1.0, 1.0, 1.0, 1.0)  # white: the texture carries the wood colour
GROUND_RGBA = (0.80, 0.80, 0.78, 1.0)
BACKDROP_DEPTH = 1e-3  # m: the backdrop ground's top lies this far below the slab's (no z-fighting)


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera: eye and target (m, world), vertical field of view (deg), image size (px)."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_deg: float
    width: int
    height: int
    near: float
    far: float
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    backdrop: bool = False
    """draw the ground out to the far plane (a horizon at a fixed image row for a fixed view
    direction) instead of ending at the physics slab's edge"""


@dataclass(frozen=True)
class Frame:
    """One rendered frame: ``rgb`` uint8 (H, W, 3) and ``mask`` bool (H, W), True on blocks."""

    rgb: np.ndarray
    mask: np.ndarray


class TinyRendererClient:
    """A DIRECT pybullet client that draws scenes with TinyRenderer; one per process.

    ``texture`` (uint8 (h, w, 3)) is put on every block; None draws plain coloured blocks.
    """

    def __init__(self, texture: np.ndarray | None = None) -> None:
        self.client = p.connect(p.DIRECT)
        self._texture_path: str | None = None
        if texture is not None:
            self._texture_path = _load_texture_once(self.client, texture)

    def draw(
        self,
        scene: Scene,
        camera: CameraSpec,
        poses: tuple[np.ndarray, np.ndarray] | None = None,
        with_mask: bool = True,
    ) -> Frame:
        """Render ``scene`` (or its blocks moved to ``poses`` = centres (N, 3), quats (N, 4) xyzw)."""
        bodies = self._build(scene, camera)
        if poses is not None:
            self._move(bodies, poses)
        return self._capture(camera, bodies, with_mask)

    def draw_before_after(
        self, scene: Scene, camera: CameraSpec, poses: tuple[np.ndarray, np.ndarray]
    ) -> tuple[Frame, np.ndarray]:
        """The before frame (with mask) and the after frame's RGB, building the bodies once."""
        bodies = self._build(scene, camera)
        before = self._capture(camera, bodies, with_mask=True)
        self._move(bodies, poses)
        return before, self._capture(camera, bodies, with_mask=False).rgb

    def _move(self, bodies: list[int], poses: tuple[np.ndarray, np.ndarray]) -> None:
        for body, c, q in zip(bodies, poses[0], poses[1], strict=True):
            p.resetBasePositionAndOrientation(body, c.tolist(), q.tolist(), physicsClientId=self.client)

    def _build(self, scene: Scene, camera: CameraSpec) -> list[int]:
        p.resetSimulation(physicsClientId=self.client)
        bodies = load_scene(self.client, scene, visual=True)
        p.changeVisualShape(0, -1, rgbaColor=GROUND_RGBA, physicsClientId=self.client)
        if camera.backdrop:
            self._add_backdrop(camera.far)
        if self._texture_path is not None:
            tex = p.loadTexture(self._texture_path, physicsClientId=self.client)
            for body in bodies:
                p.changeVisualShape(
                    body, -1, textureUniqueId=tex, rgbaColor=BLOCK_RGBA_TEXTURED,
                    physicsClientId=self.client,
                )
        return bodies

    def _add_backdrop(self, half: float) -> None:
        """A visual-only ground slab of half side ``half`` m, just under the physics slab."""
        shape = p.createVisualShape(p.GEOM_BOX, halfExtents=(half, half, 0.5), rgbaColor=GROUND_RGBA,
                                    physicsClientId=self.client)
        p.createMultiBody(0.0, -1, shape, (0, 0, -0.5 - BACKDROP_DEPTH), physicsClientId=self.client)

    def _capture(self, camera: CameraSpec, bodies: list[int], with_mask: bool) -> Frame:
        view = p.computeViewMatrix(camera.eye, camera.target, camera.up, physicsClientId=self.client)
        aspect = camera.width / camera.height
        proj = p.computeProjectionMatrixFOV(
            camera.fov_deg, aspect, camera.near, camera.far, physicsClientId=self.client
        )
        flags = 0 if with_mask else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, _, seg = p.getCameraImage(
            camera.width, camera.height, view, proj,
            lightDirection=LIGHT_DIRECTION, lightColor=LIGHT_COLOR, lightDistance=LIGHT_DISTANCE,
            shadow=SHADOWS, lightAmbientCoeff=LIGHT_AMBIENT, lightDiffuseCoeff=LIGHT_DIFFUSE,
            lightSpecularCoeff=LIGHT_SPECULAR, renderer=p.ER_TINY_RENDERER, flags=flags,
            physicsClientId=self.client,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)[..., :3]
        mask = np.zeros((camera.height, camera.width), dtype=bool)
        if with_mask:
            seg = np.asarray(seg, dtype=np.int64).reshape(camera.height, camera.width)
            mask = np.isin(seg & 0xFFFFFF, np.array(bodies))  # low 24 bits: the body id
        return Frame(np.ascontiguousarray(rgb), mask)

    def close(self) -> None:
        """Disconnect (idempotent)."""
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1
        self._texture_path = None

    def __del__(self) -> None:
        try:  # noqa: SIM105 (at interpreter shutdown contextlib, os or pybullet may be gone)
            self.close()
        except Exception:
            pass


def _load_texture_once(client: int, texture: np.ndarray) -> str:
    """Load ``texture`` into pybullet's texture cache through a temporary PNG that is deleted at
    once; the name it had (the key later ``loadTexture`` calls find the cached image under).

    pybullet reads textures from files only and keeps each one it read, by name, for the life of
    the process, through ``resetSimulation``: so no file is left behind, even by a worker killed
    with SIGKILL later (the file lives only between these lines).
    """
    path = _write_texture_file(texture)
    try:
        p.loadTexture(path, physicsClientId=client)
    finally:
        os.unlink(path)
    return path


def _write_texture_file(texture: np.ndarray) -> str:
    """pybullet loads textures from files only: write a PNG to a private temporary file."""
    if texture.dtype != np.uint8 or texture.ndim != 3 or texture.shape[2] != 3:
        raise ValueError(f"texture must be uint8 (h, w, 3), got {texture.dtype} {texture.shape}")
    fd, path = tempfile.mkstemp(prefix="goalrl-wood-", suffix=".png")
    with os.fdopen(fd, "wb") as fh:
        Image.fromarray(texture).save(fh, format="PNG")
    return path
