"""Baxter in pybullet: the URDF of the example-robot-data package, IK and grasping by the right arm.

World frame (the goalrl convention): metres, z up, the table top is z = 0, x to the right in the
fixed camera's image, y away from the camera. The robot stands behind the table at
``ROBOT_BASE_POSITION`` facing -y (towards the camera), so its right arm works over x ~ 0 and the
vertical work plane y = 0 lies ``WORK_DEPTH`` in front of the robot's base.

Only the right arm moves (7 revolute joints, position control). The gripper fingers are NOT
simulated: a grasp is a fixed constraint between the ``right_gripper`` frame (the point between the
finger tips) and the top face of the block, and the gripper links do not collide with blocks.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from goalrl.backends.base import DEFAULT_HZ
from goalrl.backends.engine import pybullet as p
from goalrl.backends.pybullet3d import LATERAL_FRICTION, add_block, configure, read_poses
from goalrl.robot.ik import ArmIK
from goalrl.scene import Block

URDF_SUFFIX = "baxter_description/urdf/baxter.urdf"
EE_LINK = "right_gripper"
RIGHT_ARM = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")
GRIPPER_LINKS_FROM = "right_hand_link"  # this link and everything after it on the arm: no block contact
WORK_DEPTH = 0.65  # m: distance of the work plane y = 0 in front of the robot base (robot x)
WORK_CENTER_LATERAL = -0.25  # m: robot-frame y of world x = 0 (in front of the right shoulder)
TABLE_BELOW_BASE = 0.20  # m: the table top lies this far below the robot base frame
ROBOT_YAW = -math.pi / 2  # rad: the robot faces world -y
ROBOT_BASE_POSITION = (-WORK_CENTER_LATERAL, WORK_DEPTH, TABLE_BELOW_BASE)  # m, world
TABLE_HALF_EXTENTS = (0.6, 0.3, 0.36)  # m: half sizes of the table box (x, y, z)
TABLE_CENTER = (0.0, -0.1, -0.36)  # m: its top face is z = 0, its back edge clears the pedestal
HZ = DEFAULT_HZ  # Hz: the simulation rate (the stability label's rate)
JOINT_FORCE = 300.0  # N m: the motors' maximum torque (holds the arm and a block against gravity)
POSITION_GAIN = 0.1  # pybullet position-control gain (1/step)
JOINT_TOLERANCE = 1e-3  # rad: the last waypoint is reached when every arm joint is this close
PASS_TOLERANCE = 0.02  # rad: intermediate waypoints are passed this close (no stop at each)
SETTLE_STEPS_MAX = 2000  # steps: give up on a waypoint after this long (2 s)
WAYPOINT_SPACING = 0.01  # m: Cartesian spacing of the waypoints of a straight-line move
GRASP_FORCE = 2000.0  # N: the maximum force of the fixed grasp constraint
CAMERA_EYE = (0.0, -0.75, 0.35)  # m, world: the fixed camera of the frame grabber
CAMERA_TARGET = (0.0, 0.2, 0.15)  # m, world
CAMERA_FOV = 50.0  # degrees, vertical
TABLE_RGBA = (0.88, 0.88, 0.85, 1.0)  # light grey: blocks stand out

Point = Sequence[float] | np.ndarray  # a world position (m), 3 numbers


def baxter_urdf() -> Path:
    """Path of Baxter's URDF in the installed example-robot-data package."""
    files = importlib.metadata.files("example-robot-data") or []
    for f in files:
        if str(f).endswith(URDF_SUFFIX):
            return Path(str(f.locate()))
    raise FileNotFoundError(f"example-robot-data has no {URDF_SUFFIX}; reinstall the package")


def down_orientation() -> tuple[float, float, float, float]:
    """World quaternion (x, y, z, w) of the gripper pointing straight down (its z axis = -z)."""
    base = p.getQuaternionFromEuler((0.0, 0.0, ROBOT_YAW))
    flip = p.getQuaternionFromEuler((math.pi, 0.0, 0.0))
    return tuple(p.multiplyTransforms((0, 0, 0), base, (0, 0, 0), flip)[1])  # type: ignore[return-value]


class BaxterSim:
    """A pybullet DIRECT client holding Baxter, a table (top at z = 0) and the blocks added to it.

    ``reach`` / ``move_to`` drive the right-arm end effector ``right_gripper`` to a world position
    (m) with the fixed downward orientation; ``pick`` / ``release`` attach and detach a block.
    """

    def __init__(self, gui: bool = False) -> None:
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        configure(self.client, HZ)
        with _quiet_stdout():
            self.robot = p.loadURDF(
                str(baxter_urdf()), ROBOT_BASE_POSITION, p.getQuaternionFromEuler((0, 0, ROBOT_YAW)),
                useFixedBase=True, physicsClientId=self.client,
            )
        self.joints = self._joint_map()
        self.links = self._link_map()
        self.ee = self.links[EE_LINK]
        self.orientation = down_orientation()
        self.ik = ArmIK(self.client, self.robot, self.ee, self.orientation)
        self.table = self._add_table()
        self.blocks: list[int] = []
        self.grasp: int | None = None
        self.held: int | None = None
        self.steps = 0
        self._targets = dict(zip(self.ik.names, self.ik.rest, strict=True))
        self.ik.set_positions(self.ik.rest)
        self._command()

    # ----------------------------------------------------------------- queries
    def joint_positions(self) -> dict[str, float]:
        """Angle (rad) or offset (m) of every movable joint, by joint name."""
        return {n: p.getJointState(self.robot, self.joints[n], physicsClientId=self.client)[0]
                for n in self.ik.names}

    def ee_position(self) -> np.ndarray:
        """World position (m) of the ``right_gripper`` frame, shape (3,)."""
        return self.ik.ee_position()

    def ee_orientation(self) -> tuple[float, float, float, float]:
        """World quaternion (x, y, z, w) of the ``right_gripper`` frame."""
        state = p.getLinkState(self.robot, self.ee, computeForwardKinematics=True,
                               physicsClientId=self.client)
        return tuple(state[5])  # type: ignore[return-value]

    def block_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres (N, 3) m and quaternions (N, 4) xyzw of the blocks, in the order added."""
        return read_poses(self.client, self.blocks)

    # ----------------------------------------------------------------- motion
    def reach(self, xyz: Point) -> float:
        """Drive the end effector straight to ``xyz`` (m, world); return the final error (m)."""
        return self.move_to(xyz)

    def move_to(self, xyz: Point, spacing: float = WAYPOINT_SPACING) -> float:
        """Follow a straight Cartesian line to ``xyz`` by IK waypoints every ``spacing`` m.

        Returns the distance (m) between the end effector and ``xyz`` once the arm has settled.
        """
        start, goal = self.ee_position(), np.asarray(xyz, dtype=np.float64)
        n = max(1, math.ceil(float(np.linalg.norm(goal - start)) / spacing))
        for k in range(1, n + 1):
            self._track(start + (goal - start) * k / n, JOINT_TOLERANCE if k == n else PASS_TOLERANCE)
        return float(np.linalg.norm(self.ee_position() - goal))

    def step(self, n: int = 1) -> None:
        """Advance the simulation ``n`` steps of 1/HZ s, holding the current joint targets."""
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
        self.steps += n

    # ----------------------------------------------------------------- grasping
    def add_block(self, size: Point, center: Point) -> int:
        """Create a wooden box (full ``size`` m, axis aligned) at ``center`` (m); return its id."""
        body = add_block(self.client, Block(center=tuple(center), size=tuple(size)))  # type: ignore[arg-type]
        for link in self._gripper_links():
            p.setCollisionFilterPair(self.robot, body, link, -1, 0, physicsClientId=self.client)
        self.blocks.append(body)
        return body

    def pick(self, block_id: int) -> None:
        """Grasp ``block_id``: fix its top-face centre to the gripper frame, block axis-aligned."""
        if self.grasp is not None:
            raise RuntimeError("already holding a block; release it first")
        half_h = self._half_height(block_id)
        rel = p.invertTransform((0, 0, 0), self.orientation)[1]
        self.grasp = p.createConstraint(
            self.robot, self.ee, block_id, -1, p.JOINT_FIXED, (0, 0, 0),
            parentFramePosition=(0, 0, 0), childFramePosition=(0, 0, half_h),
            parentFrameOrientation=rel, physicsClientId=self.client,
        )
        p.changeConstraint(self.grasp, maxForce=GRASP_FORCE, physicsClientId=self.client)
        self.held = block_id

    def release(self) -> None:
        """Let go of the held block (no-op when nothing is held)."""
        if self.grasp is not None:
            p.removeConstraint(self.grasp, physicsClientId=self.client)
        self.grasp = self.held = None

    def touching(self, block_id: int, max_distance: float = 0.0) -> bool:
        """True when ``block_id`` is within ``max_distance`` (m) of the table or another block."""
        others = [self.table, *[b for b in self.blocks if b != block_id]]
        for other in others:
            points = p.getContactPoints(block_id, other, physicsClientId=self.client)
            if any(pt[8] <= max_distance for pt in points):
                return True
        return False

    # ----------------------------------------------------------------- camera
    def grab_frame(self, width: int = 320, height: int = 240) -> np.ndarray:
        """RGB image (height, width, 3) uint8 from the fixed camera (TinyRenderer)."""
        view = p.computeViewMatrix(CAMERA_EYE, CAMERA_TARGET, (0, 0, 1))
        proj = p.computeProjectionMatrixFOV(CAMERA_FOV, width / height, 0.05, 5.0)
        img = p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER,
                               physicsClientId=self.client)[2]
        return np.reshape(np.asarray(img, dtype=np.uint8), (height, width, 4))[:, :, :3].copy()

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> BaxterSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: pybullet may be gone
            self.close()

    # ----------------------------------------------------------------- internals
    def _track(self, xyz: np.ndarray, tolerance: float) -> None:
        """Solve IK for one waypoint and step under position control until the arm is there."""
        self._targets.update(self.ik.solve(xyz))
        self._command()
        goal = np.array([self._targets[n] for n in RIGHT_ARM])
        for _ in range(SETTLE_STEPS_MAX // 10):
            self.step(10)
            now = np.array([self.joint_positions()[n] for n in RIGHT_ARM])
            if np.abs(now - goal).max() < tolerance:
                return

    def _command(self) -> None:
        """Send the joint targets to the position controllers of every movable joint."""
        ids = [self.joints[n] for n in self._targets]
        p.setJointMotorControlArray(
            self.robot, ids, p.POSITION_CONTROL, targetPositions=list(self._targets.values()),
            forces=[JOINT_FORCE] * len(ids), positionGains=[POSITION_GAIN] * len(ids),
            physicsClientId=self.client,
        )

    def _joint_map(self) -> dict[str, int]:
        n = p.getNumJoints(self.robot, physicsClientId=self.client)
        return {p.getJointInfo(self.robot, i, physicsClientId=self.client)[1].decode(): i
                for i in range(n)}

    def _link_map(self) -> dict[str, int]:
        n = p.getNumJoints(self.robot, physicsClientId=self.client)
        return {p.getJointInfo(self.robot, i, physicsClientId=self.client)[12].decode(): i
                for i in range(n)}

    def _gripper_links(self) -> list[int]:
        first = self.links[GRIPPER_LINKS_FROM]
        return [i for name, i in self.links.items()
                if i >= first and name.startswith(("right_", "r_gripper"))]

    def _half_height(self, block_id: int) -> float:
        lo, hi = p.getAABB(block_id, -1, physicsClientId=self.client)
        return (hi[2] - lo[2]) / 2

    def _add_table(self) -> int:
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS,
                                       physicsClientId=self.client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS, rgbaColor=TABLE_RGBA,
                                  physicsClientId=self.client)
        body = p.createMultiBody(0.0, shape, vis, TABLE_CENTER, physicsClientId=self.client)
        p.changeDynamics(body, -1, lateralFriction=LATERAL_FRICTION, physicsClientId=self.client)
        return body


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence the C-level stdout (pybullet's URDF warnings) inside the block."""
    fd = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)
