"""pybullet backend: 3D rigid-body stability in DIRECT mode, one physics client per backend object.

``load_scene(client_id, scene)`` is public: the renderer (goalrl/backends/pybullet_render.py) builds
the same bodies to draw the before / after frames.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

from goalrl.backends._monitor import (
    Monitor,
    check_every,
    default_tau,
    empty_result,
    validate_run_args,
)
from goalrl.backends.base import DEFAULT_HZ, DEFAULT_SECONDS, StabilityResult, register_backend
from goalrl.backends.engine import pybullet as p
from goalrl.scene import Block, Scene

GRAVITY = 9.81  # m/s^2
LATERAL_FRICTION = 0.6  # Coulomb coefficient (block-block and block-ground): dry wood
RESTITUTION = 0.0  # blocks do not bounce
SOLVER_ITERATIONS = 30  # sequential-impulse iterations per step (50: 1.5x slower, same labels)
GROUND_HALF_EXTENT = 50.0  # m: half side of the ground slab
GROUND_THICKNESS = 1.0  # m: the ground slab's top face is z = 0
BLOCK_RGBA = (0.72, 0.53, 0.34, 1.0)  # plain wood colour for visual shapes
GROUND_RGBA = (0.85, 0.85, 0.85, 1.0)


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` rad about z."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def add_ground(client_id: int, visual: bool = True) -> int:
    """Create the static ground (a slab whose top face is z = 0); return its body id."""
    half = (GROUND_HALF_EXTENT, GROUND_HALF_EXTENT, GROUND_THICKNESS / 2)
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client_id)
    vis = -1
    if visual:
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=GROUND_RGBA, physicsClientId=client_id
        )
    body = p.createMultiBody(0.0, shape, vis, (0, 0, -GROUND_THICKNESS / 2), physicsClientId=client_id)
    _set_contact(client_id, body)
    return body


def add_block(client_id: int, block: Block, visual: bool = True) -> int:
    """Create one dynamic box for ``block`` (mass from its volume); return its body id."""
    half = tuple(s / 2 for s in block.size)
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client_id)
    vis = -1
    if visual:
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=BLOCK_RGBA, physicsClientId=client_id
        )
    body = p.createMultiBody(
        block.mass, shape, vis, block.center, yaw_quaternion(block.yaw), physicsClientId=client_id
    )
    _set_contact(client_id, body)
    return body


def load_scene(client_id: int, scene: Scene, visual: bool = True) -> list[int]:
    """Create the ground and one box per block in ``client_id``; return the boxes' body ids.

    The ids are in the scene's block order (the ground is created first and is not in the list;
    use ``add_ground`` + ``add_block`` to get it). ``visual=False`` skips visual shapes (faster,
    for simulation only). The caller owns the client: call ``p.resetSimulation`` to clear it.
    """
    add_ground(client_id, visual)
    return [add_block(client_id, b, visual) for b in scene.blocks]


def configure(client_id: int, hz: int) -> None:
    """Gravity, fixed time step 1/hz and solver settings for a (freshly reset) client."""
    p.setGravity(0, 0, -GRAVITY, physicsClientId=client_id)
    p.setPhysicsEngineParameter(
        fixedTimeStep=1.0 / hz, numSolverIterations=SOLVER_ITERATIONS, numSubSteps=0,
        deterministicOverlappingPairs=1, physicsClientId=client_id,
    )


def read_poses(client_id: int, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Centres (N, 3) m and quaternions (N, 4) xyzw of ``bodies``."""
    poses = [p.getBasePositionAndOrientation(b, physicsClientId=client_id) for b in bodies]
    centers = np.array([pos for pos, _ in poses], dtype=np.float64).reshape(-1, 3)
    quats = np.array([q for _, q in poses], dtype=np.float64).reshape(-1, 4)
    return centers, quats


def read_speeds(client_id: int, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Linear (m/s) and angular (rad/s) speeds of ``bodies``, each shape (N,)."""
    vels = [p.getBaseVelocity(b, physicsClientId=client_id) for b in bodies]
    lin = np.array([math.hypot(*v) for v, _ in vels])
    ang = np.array([math.hypot(*w) for _, w in vels])
    return lin, ang


@register_backend("pybullet")
class PyBulletBackend:
    """Rigid boxes on a ground slab in pybullet (DIRECT). One client, reset before every scene."""

    name = "pybullet"

    def __init__(self, planar_lock: bool = False) -> None:
        """``planar_lock``: blocks move only in the image plane (see ``PlaneLock``), so a tower that
        falls only in depth stands; for statistics, never for labels."""
        self.client = p.connect(p.DIRECT)
        self.planar_lock = planar_lock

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
        if self.client < 0:
            raise ValueError("this pybullet backend is closed")
        if not len(scene):
            return empty_result(tau)
        scene.validate()
        bodies = self._reset(scene, hz)
        monitor = Monitor.for_scene(scene, default_tau(scene) if tau is None else tau, early_exit, settle)
        steps, reason = self._run(bodies, monitor, round(seconds * hz), hz)
        centers, quats = read_poses(self.client, bodies)
        extra = {"final_centers": centers, "final_quaternions": quats, "seconds_simulated": steps / hz}
        return monitor.result(steps, reason, extra)

    def _reset(self, scene: Scene, hz: int) -> list[int]:
        p.resetSimulation(physicsClientId=self.client)
        configure(self.client, hz)
        return load_scene(self.client, scene, visual=False)

    def _run(self, bodies: list[int], monitor: Monitor, total: int, hz: int) -> tuple[int, str]:
        every = check_every(hz) if monitor.early_exit else total
        lock = PlaneLock(self.client, bodies) if self.planar_lock else None
        step = 0
        while step < total:
            n = min(every, total - step)
            for _ in range(n):
                p.stepSimulation(physicsClientId=self.client)
                if lock is not None:
                    lock.project()
            step += n
            centers, _ = read_poses(self.client, bodies)
            lin, ang = read_speeds(self.client, bodies)
            reason = monitor.observe(step / hz, centers, lin, ang)
            if reason is not None:
                return step, reason
        return step, "full_run"

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: pybullet may be gone
            self.close()


class PlaneLock:
    """Keeps bodies in the image plane: each keeps its depth y and turns only about the y axis.

    The effect of Bullet's linear factor (1, 0, 1) and angular factor (0, 1, 0), which pybullet's
    ``changeDynamics`` does not take in this build: after every step each body's pose and velocity
    are projected back onto the plane motion (depth and tilt out of the plane removed).
    """

    def __init__(self, client_id: int, bodies: list[int]) -> None:
        self.client, self.bodies = client_id, bodies
        self.start = [p.getBasePositionAndOrientation(b, physicsClientId=client_id) for b in bodies]

    def project(self) -> None:
        for body, (pos0, q0) in zip(self.bodies, self.start, strict=True):
            pos, q = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            lin, ang = p.getBaseVelocity(body, physicsClientId=self.client)
            _, turn = p.multiplyTransforms((0, 0, 0), q, (0, 0, 0), p.invertTransform((0, 0, 0), q0)[1])
            half = math.atan2(turn[1], turn[3])  # half the twist of q relative to q0 about y
            _, planar = p.multiplyTransforms((0, 0, 0), (0, math.sin(half), 0, math.cos(half)), (0, 0, 0), q0)
            p.resetBasePositionAndOrientation(
                body, (pos[0], pos0[1], pos[2]), planar, physicsClientId=self.client)
            p.resetBaseVelocity(body, (lin[0], 0.0, lin[2]), (0.0, ang[1], 0.0), physicsClientId=self.client)


def _set_contact(client_id: int, body: int) -> None:
    p.changeDynamics(
        body, -1, lateralFriction=LATERAL_FRICTION, restitution=RESTITUTION,
        physicsClientId=client_id,
    )
