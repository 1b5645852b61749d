"""What every Baxter task does with a block: spawn it in the gripper, carry it, release it, check it.

``carry_block`` spawns a block already grasped (the paper: "assumed to be held in hand of robot
before the placement"), carries it through a list of block-centre waypoints by IK, lowers it until
it touches the table or a block, and releases it. ``check_by_physics`` parks the arm above the
work area and simulates; displacements are then measured against the intended poses.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from goalrl.backends.base import DEFAULT_SECONDS
from goalrl.robot.sim import HZ, BaxterSim

RETREAT = 0.05  # m: lift of the empty gripper after a release
DESCENT_STEP = 0.0005  # m: lowering increment while looking for contact before a release
DESCENT_MAX = 0.005  # m: lower at most this far below the intended pose
CONTACT_DISTANCE = 1e-4  # m: a contact point at most this far apart counts as touching
RELEASE_SETTLE = 0.2  # s: simulated after each release before the gripper retreats
CHECK_SECONDS = DEFAULT_SECONDS  # s: the paper's stability simulation

Logger = Callable[[str, int], None]  # (event, waypoint index) -> None; called after each step


@dataclass
class StepLog:
    """State after one executed step: sim time (s), what happened, robot and block poses.

    joints: every movable joint (rad / m) by name; ee: gripper position (3,) m; centers (N, 3) m
    and quaternions (N, 4) xyzw of all blocks in the order added; frame: RGB uint8 or None.
    """

    time: float
    event: str
    block: int
    cell: tuple[int, int] | None
    joints: dict[str, float]
    ee: np.ndarray
    centers: np.ndarray
    quaternions: np.ndarray
    frame: np.ndarray | None = None


def log_step(sim: BaxterSim, logs: list[StepLog], event: str, block: int,
             cell: tuple[int, int] | None, frame: bool) -> None:
    """Append the current state of ``sim`` to ``logs`` (with a camera frame when ``frame``)."""
    centers, quats = sim.block_poses()
    logs.append(StepLog(sim.steps / HZ, event, block, cell, sim.joint_positions(),
                        sim.ee_position(), centers, quats, sim.grab_frame() if frame else None))


def carry_block(sim: BaxterSim, size: Sequence[float], centers: Sequence[np.ndarray],
                travel_z: float, log: Logger | None = None) -> np.ndarray:
    """Spawn a block of ``size`` (m) in the gripper at ``centers[0]``, carry it through ``centers``
    (block centres, m, world), release it on contact; return its centre (3,) m at the release.

    The empty gripper travels at ``travel_z`` (m) to above the spawn point first.
    """
    grasp = [np.asarray(c, dtype=np.float64) + (0.0, 0.0, size[2] / 2) for c in centers]
    sim.move_to((*sim.ee_position()[:2], max(travel_z, sim.ee_position()[2])))
    sim.move_to((*grasp[0][:2], max(travel_z, grasp[0][2])))
    sim.move_to(grasp[0])
    body = sim.add_block(size, centers[0])
    sim.pick(body)
    _call(log, "spawn", 0)
    for i, xyz in enumerate(grasp[1:], start=1):
        sim.move_to(xyz)
        _call(log, "move", i)
    lower_until_contact(sim, grasp[-1])
    released = sim.block_poses()[0][sim.blocks.index(body)]
    sim.release()
    sim.step(round(RELEASE_SETTLE * HZ))
    _call(log, "release", len(grasp) - 1)
    sim.move_to(sim.ee_position() + (0.0, 0.0, RETREAT))
    return released


def lower_until_contact(sim: BaxterSim, xyz: np.ndarray) -> None:
    """Lower the held block's grasp point from ``xyz`` in small steps until the block touches."""
    if sim.held is None:
        raise RuntimeError("lower_until_contact needs a held block")
    depth = 0.0
    while not sim.touching(sim.held, CONTACT_DISTANCE) and depth < DESCENT_MAX:
        depth += DESCENT_STEP
        sim.move_to(xyz - (0.0, 0.0, depth))


def check_by_physics(sim: BaxterSim, park_z: float, seconds: float = CHECK_SECONDS) -> np.ndarray:
    """Park the gripper at height ``park_z`` (m), simulate ``seconds``; return centres (N, 3) m."""
    sim.move_to((*sim.ee_position()[:2], park_z))
    sim.step(round(seconds * HZ))
    return sim.block_poses()[0]


def _call(log: Logger | None, event: str, index: int) -> None:
    if log is not None:
        log(event, index)
