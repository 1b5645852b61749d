"""pymunk backend: 2D rigid-body stability of single-layer scenes in the x-z plane.

A 3D block becomes the rectangle it shows in the x-z plane (width along x after its 90-degree yaw,
height along z) with the block's full 3D mass and the matching moment about y. A fresh
``pymunk.Space`` per scene: nothing can leak from one scene to the next.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from goalrl.backends._monitor import (
    Monitor,
    check_every,
    default_tau,
    empty_result,
    scene_scale,
    validate_run_args,
)
from goalrl.backends.base import DEFAULT_HZ, DEFAULT_SECONDS, StabilityResult, register_backend
from goalrl.scene import Block, Scene

GRAVITY = 9.81  # m/s^2
FRICTION = 0.6  # Coulomb coefficient (pymunk multiplies the two shapes' values: use sqrt)
ELASTICITY = 0.0  # no bounce
SOLVER_ITERATIONS = 10  # impulse iterations per step
COLLISION_SLOP = 1e-3  # allowed overlap, in smallest block dimensions (pymunk's default 0.1 is huge)
GROUND_HALF_WIDTH = 50.0  # m
GROUND_THICKNESS = 1.0  # m: the ground's top face is z = 0
NOT_SINGLE_LAYER = (
    "the pymunk backend simulates single-layer scenes only (every block in one depth plane, "
    "yaw a multiple of 90 degrees); use the 'pybullet' backend for 3D scenes"
)


def plane_extents(block: Block) -> tuple[float, float]:
    """(width along x, height along z) of an axis-aligned block seen in the x-z plane, m."""
    turned = round(block.yaw / (math.pi / 2)) % 2 == 1
    return (block.size[1] if turned else block.size[0], block.size[2])


def pitch_quaternions(angles: np.ndarray, scene: Scene) -> np.ndarray:
    """3D quaternions (N, 4) xyzw: each block's yaw followed by its 2D rotation ``angles`` (rad).

    A counter-clockwise rotation in the x-z plane (x towards z) is a rotation by -angle about y.
    """
    out = np.zeros((len(scene), 4))
    for i, (a, b) in enumerate(zip(angles, scene.blocks, strict=True)):
        sy, cy = math.sin(-a / 2), math.cos(-a / 2)
        sz, cz = math.sin(b.yaw / 2), math.cos(b.yaw / 2)
        out[i] = (-sy * sz, sy * cz, cy * sz, cy * cz)  # q_pitch(y) * q_yaw(z)
    return out


def build_space(scene: Scene, hz: int) -> tuple[pymunk.Space, list[pymunk.Body]]:
    """A space with the ground and one dynamic box per block; bodies in block order."""
    space = pymunk.Space()
    space.gravity = (0.0, -GRAVITY)
    space.iterations = SOLVER_ITERATIONS
    space.collision_slop = COLLISION_SLOP * scene_scale(scene)
    g, t = GROUND_HALF_WIDTH, GROUND_THICKNESS
    ground = pymunk.Poly(space.static_body, [(-g, -t), (g, -t), (g, 0.0), (-g, 0.0)])
    _set_contact(ground)
    space.add(ground)
    bodies = [_add_block(space, b) for b in scene.blocks]
    return space, bodies


def _add_block(space: pymunk.Space, block: Block) -> pymunk.Body:
    w, h = plane_extents(block)
    body = pymunk.Body(block.mass, pymunk.moment_for_box(block.mass, (w, h)))
    body.position = (block.center[0], block.center[2])
    shape = pymunk.Poly.create_box(body, (w, h))
    _set_contact(shape)
    space.add(body, shape)
    return body


def _set_contact(shape: pymunk.Shape) -> None:
    shape.friction = math.sqrt(FRICTION)
    shape.elasticity = ELASTICITY


def _state(bodies: list[pymunk.Body]) -> tuple[np.ndarray, ...]:
    """Centres in the plane (N, 2) m (x, z), linear (N,) m/s and angular (N,) rad/s speeds."""
    xz = np.array([b.position for b in bodies])
    vel = np.array([b.velocity for b in bodies])
    ang = np.abs(np.array([b.angular_velocity for b in bodies]))
    return xz, np.hypot(vel[:, 0], vel[:, 1]), ang


def _centers_3d(bodies: list[pymunk.Body], scene: Scene) -> np.ndarray:
    """Centres (N, 3) m: the plane's (x, z) with each block's depth y."""
    xz = np.array([b.position for b in bodies])
    return np.column_stack([xz[:, 0], scene.centers[:, 1], xz[:, 1]])


@register_backend("pymunk")
class PymunkBackend:
    """Rigid rectangles on a ground slab in pymunk; single-layer scenes only."""

    planar = True  # single-layer (2D) scenes only

    name = "pymunk"

    def check_stability(
        self,
        scene: Scene,
        seconds: float = DEFAULT_SECONDS,
        hz: int = DEFAULT_HZ,
        tau: float | None = None,
        early_exit: bool = True,
        settle: bool = False,
    ) -> StabilityResult:
        """Simulate ``scene`` for ``seconds`` at ``hz`` and label it (see goalrl.backends._monitor).

        extra: "final_centers" (N, 3) m, "final_quaternions" (N, 4) xyzw, "seconds_simulated".
        """
        validate_run_args(seconds, hz, tau)
        if not len(scene):
            return empty_result(tau)
        if not scene.is_single_layer():
            raise ValueError(NOT_SINGLE_LAYER)
        scene.validate()
        space, bodies = build_space(scene, hz)
        monitor = Monitor.for_scene(scene, default_tau(scene) if tau is None else tau, early_exit, settle)
        monitor.initial = scene.centers[:, [0, 2]]  # the plane's coordinates: y never changes
        steps, reason = _run(space, bodies, monitor, hz, round(seconds * hz))
        centers = _centers_3d(bodies, scene)
        quats = pitch_quaternions(np.array([b.angle for b in bodies]), scene)
        extra = {"final_centers": centers, "final_quaternions": quats, "seconds_simulated": steps / hz}
        return monitor.result(steps, reason, extra)

    def close(self) -> None:
        """Nothing to release: every scene gets its own space."""


def _run(
    space: pymunk.Space, bodies: list[pymunk.Body], monitor: Monitor, hz: int, total: int
) -> tuple[int, str]:
    every = check_every(hz) if monitor.early_exit else total
    dt, step = 1.0 / hz, 0
    while step < total:
        n = min(every, total - step)
        for _ in range(n):
            space.step(dt)
        step += n
        reason = monitor.observe(step / hz, *_state(bodies))
        if reason is not None:
            return step, reason
    return step, "full_run"
